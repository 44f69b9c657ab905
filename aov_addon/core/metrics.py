"""Error of a bake against a two-seed reference (Cycles). bpy cannot be imported here.

With references a and b of the same truth under independent noise of variance σ² per pixel, their
mean has noise σ²/2 and E[(a − b)²] = 2σ², so the noise-free MSE of a result x is estimated as
MSE(x, (a + b)/2) − MSE(a, b)/4. ``rmse`` is that (clamped at 0); ``rmse_raw`` is without it.
"""
from __future__ import annotations

import numpy as np

from .tolerance import TOL


def compared_pixels(covered: np.ndarray, alpha: np.ndarray, footprint: np.ndarray | None = None) -> np.ndarray:
    """(H, W) bool: the pixels a bake covers (``covered``) that every Cycles sample hit as well
    (``alpha``, its coverage, at least TOL.cycles_full_alpha): elsewhere Cycles' AO is the hit
    fraction times an AO (the pass is premultiplied), which no AO of one point can match; and,
    given ``footprint`` (H, W) (degrees between Cycles' mean normal over the pixel's samples and
    the normal at its centre, ``footprint_degrees``), whose samples all hit one smooth surface
    (at most TOL.cycles_footprint_degrees): elsewhere they straddle a crease or a silhouette over
    another surface, and Cycles' AO is a mix of both sides'."""
    mask = np.asarray(covered, dtype=bool) & (np.asarray(alpha, dtype=np.float64) >= TOL.cycles_full_alpha)
    if footprint is not None:
        mask &= np.asarray(footprint, dtype=np.float64) <= TOL.cycles_footprint_degrees
    return mask


def footprint_degrees(centre: np.ndarray, mean: np.ndarray) -> np.ndarray:
    """(H, W) float32 the angle in degrees between the normal at each pixel's centre (a Normal pass
    of one sample, (H, W, 3)) and the mean of its samples' normals (a pass of many); 0 where
    either is zero (no surface)."""
    a = np.asarray(centre, dtype=np.float64)
    b = np.asarray(mean, dtype=np.float64)
    la, lb = np.linalg.norm(a, axis=-1), np.linalg.norm(b, axis=-1)
    ok = (la > 0) & (lb > 0)
    cosine = np.where(ok, (a * b).sum(-1) / np.where(ok, la * lb, 1.0), 1.0)
    return np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0))).astype(np.float32)


def reference_footprint(reference):
    """A Cycles reference's ``footprint`` array (a mapping such as an npz), None where it has none."""
    return reference["footprint"] if "footprint" in reference else None


def error_stats(result: np.ndarray, ref_a: np.ndarray, ref_b: np.ndarray, mask: np.ndarray) -> dict:
    """result, ref_a, ref_b : (H, W) float; mask : (H, W) bool pixels to compare."""
    x = np.asarray(result, dtype=np.float64)[mask]
    a = np.asarray(ref_a, dtype=np.float64)[mask]
    b = np.asarray(ref_b, dtype=np.float64)[mask]
    ref = 0.5 * (a + b)
    err = x - ref
    mse = float(np.mean(err * err))
    noise = float(np.mean((a - b) ** 2)) / 4.0
    return {
        "rmse": float(np.sqrt(max(mse - noise, 0.0))),
        "rmse_raw": float(np.sqrt(mse)),
        "max": float(np.max(np.abs(err))),
        "p99": float(np.percentile(np.abs(err), 99)),
        "bias": float(np.mean(err)),
        "reference_noise_rmse": float(np.sqrt(np.mean((a - b) ** 2) / 2.0)),
        "pixels": int(mask.sum()),
    }
