"""How far a camera bake is from Cycles: ``bake --check-cycles SPP`` (and the panel's *Check
against Cycles*) renders Cycles AO of the same view at SPP samples a pixel, adaptive sampling and
denoising off (``cycles_ao``), and compares.

The truth of each falloff (README › Accuracy): ``step`` = the AO pass at distance δ; ``linear`` =
the mean of the pass over K = min(16, SPP/2) distances δ(k − ½)/K. SPP samples a pixel in all, in
two renders of SPP/2 with other seeds (each distance likewise), so that Cycles' own noise can be
measured and taken out, as the tests do: ``rmse`` = √(MSE − MSE(a, b)/4) against their mean,
``rmse_raw`` without that (core/metrics.py).

The error map is a float32 RGBA OpenEXR: R = AOV − Cycles (signed: negative where AOV is darker),
G = Cycles, B = AOV, A = 1 on the compared pixels (``metrics.compared_pixels``: both cover it, every
Cycles sample hit, and all on one smooth surface).
"""
from __future__ import annotations

import time

import numpy as np

from ..core.errors import BakeError
from ..core.metrics import compared_pixels, error_stats
from . import cycles_ao

MAX_DISTANCES = 16


def truth_distances(settings, samples: int) -> tuple[list, int]:
    """(the AO distances of the falloff's truth, the samples of each) for ``samples`` a pixel in
    two halves (the camera check and the bake targets' alike)."""
    if samples < 2:
        raise BakeError(f"--check-cycles needs at least 2 samples a pixel (two half renders), got {samples}")
    half = samples // 2
    if settings.falloff == "step":
        return [settings.delta], half
    k = min(MAX_DISTANCES, half)
    return list(cycles_ao.linear_distances(settings.delta, k)), half // k


def cycles_truth(scene, camera, width: int, height: int, settings, samples: int, scene_materials: bool = False):
    """(a, b, alpha (H, W), seconds, footprint (H, W)): two Cycles truths of the view, samples/2
    each, the least alpha of their renders (``metrics.compared_pixels``: a pixel that some samples
    of some render missed holds no AO) and ``cycles_ao.footprint`` (where its samples straddle an
    edge of the normal, Cycles' AO mixes two surfaces); scene_materials: with the scene's own
    materials (their alpha), not a plain diffuse."""
    distances, per = truth_distances(settings, samples)
    t0 = time.perf_counter()
    truths, alpha = [], None
    for seed in (1, 2):
        total = 0.0
        for i, distance in enumerate(distances):
            result = cycles_ao.render(scene, distance=float(distance), samples=per,
                                      seed=cycles_ao._linear_seed(seed, i, len(distances)),
                                      width=width, height=height, camera=camera,
                                      override_materials=not scene_materials)
            total = total + result.ao.astype(np.float64)
            alpha = result.alpha if alpha is None else np.minimum(alpha, result.alpha)
        truths.append(total / len(distances))
    seconds = time.perf_counter() - t0
    footprint = cycles_ao.footprint(scene, distance=float(settings.delta), width=width, height=height,
                                    camera=camera, override_materials=not scene_materials)
    return truths[0], truths[1], alpha, seconds, footprint


def compare(accessibility, coverage, a, b, truth_alpha, footprint=None) -> tuple[dict, np.ndarray]:
    """(stats, error map (H, W, 4) float32) of AOV's ``accessibility`` against Cycles' two
    half renders ``a``, ``b`` over the pixels both cover (``metrics.compared_pixels``; footprint:
    ``cycles_truth``'s, None for texels)."""
    mask = compared_pixels(coverage, truth_alpha, footprint)
    if not mask.any():
        raise BakeError("no pixel is covered in both the bake and the Cycles render; nothing to compare")
    acc = np.asarray(accessibility, np.float64)
    truth = 0.5 * (a + b)
    stats = error_stats(acc, a, b, mask)
    diff = np.where(mask, acc - truth, 0.0)
    error_map = np.stack([diff, np.where(mask, truth, 0.0), np.where(mask, acc, 0.0), mask], axis=-1)
    return stats, error_map.astype(np.float32)
