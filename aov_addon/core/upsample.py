"""Sparse sampling: the camera pass at 1/k² of the pixels, upsampled edge-aware to full resolution.

bpy cannot be imported here. The paper's "sparse sampling": occlusion is low-frequency on a surface,
so it is computed on a coarse grid (the same camera at width/k × height/k) and brought to every
pixel by a joint bilateral filter guided by the full-resolution G-buffer (camera-space position and
shading normal, which is cheap: one rasterization of the scene).

Weights of coarse sample q for fine pixel p (positions x, normals n, camera space):

    w = s(|u_p − u_q|) · exp(−(n_p·(x_q − x_p) / (σ_plane δ))²) · max(0, n_p·n_q)^NORMAL_POWER

with s a tent of radius ``radius`` coarse pixels in each axis (u: continuous coarse pixel
coordinates). The plane term is the distance of q from p's tangent plane in units of δ: zero along
the surface p lies on, however grazing the view, and large across a depth edge, so samples of
another surface get no weight and no halo forms. Where no candidate has weight (a thin feature seen
by no coarse sample), p takes the candidate nearest to it in 3D. Uncovered or non-receiving pixels
are 1, as in the camera pass.
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np

from .camera import view_plane
from .camera_pass import CameraPassRenderer, CameraResult, read_rows
from .errors import BakeError
from .prepared_view import prepare
from .settings import BakeSettings, check_resolution
from .soup import CameraParams, TriangleSoup
from .steps import drive, rescaled
from .view import cull_for_camera, depth_projection, depth_range, to_camera_space

SIGMA_PLANE = 0.05     # plane distance scale, in units of δ
NORMAL_POWER = 8.0
RADIUS = 1             # tent radius in coarse pixels (support: 2·RADIUS candidates per axis);
                       # 2 was no better on Sibenik (RMSE against the full pass 0.061 vs 0.062 at
                       # 1/2², 0.065 vs 0.065 at 1/3²) at three times the cost
WEIGHT_FLOOR = 1e-6    # below this total weight, the nearest candidate in 3D is taken
ROWS_PER_CHUNK = 64    # fine rows per vectorized block (bounds memory at 8 MP)


@dataclasses.dataclass
class Coarse:
    """The coarse pass: accessibility (h, w), position and normal (h, w, 3), valid (h, w) bool
    (covered and receiving); pitch (px, py): fine pixels per coarse pixel along x and y."""

    accessibility: np.ndarray
    position: np.ndarray
    normal: np.ndarray
    valid: np.ndarray
    pitch: tuple


def _candidates(coord: np.ndarray, pitch: float, size: int, radius: int):
    """For fine pixel centres ``coord`` (continuous fine coordinates), the coarse indices (n, 2r)
    around them and their tent weights."""
    u = coord / pitch - 0.5                      # continuous coarse coordinate
    base = np.floor(u).astype(np.int64) - (radius - 1)
    idx = base[:, None] + np.arange(2 * radius)[None, :]
    tent = np.maximum(0.0, 1.0 - np.abs(u[:, None] - idx) / radius)
    inside = (idx >= 0) & (idx < size)
    return np.clip(idx, 0, size - 1), np.where(inside, tent, 0.0)


def joint_bilateral_upsample(coarse: Coarse, position: np.ndarray, normal: np.ndarray,
                             receives: np.ndarray, delta: float, *, sigma_plane: float = SIGMA_PLANE,
                             normal_power: float = NORMAL_POWER, radius: int = RADIUS,
                             rows_per_chunk: int = ROWS_PER_CHUNK) -> np.ndarray:
    """(H, W) float32 accessibility at every fine pixel.

    position, normal : (H, W, 3) fine G-buffer (camera space); receives : (H, W) bool (covered and
    receiving). Coarse pixel (i, j) has its centre at fine continuous coordinates
    ((j + ½)·pitch_x, (i + ½)·pitch_y), fine pixel (y, x) at (x + ½, y + ½)."""
    H, W = receives.shape
    h, w = coarse.valid.shape
    px, py = coarse.pitch
    cx, tx = _candidates(np.arange(W) + 0.5, px, w, radius)     # (W, 2r)
    out = np.ones((H, W), dtype=np.float32)
    inv_sigma = np.float32(1.0 / (sigma_plane * delta))
    c_acc = coarse.accessibility.astype(np.float32)
    c_pos = coarse.position.astype(np.float32)
    c_nrm = coarse.normal.astype(np.float32)
    for y0 in range(0, H, rows_per_chunk):
        y1 = min(H, y0 + rows_per_chunk)
        cy, ty = _candidates(np.arange(y0, y1) + 0.5, py, h, radius)   # (R, 2r)
        n = 2 * radius
        # candidate grids: (R, W, n, n) over (row candidate a, column candidate b)
        iy = cy[:, None, :, None]
        ix = cx[None, :, None, :]
        spatial = (ty[:, None, :, None] * tx[None, :, None, :]).astype(np.float32)
        valid = coarse.valid[iy, ix]
        qx = c_pos[iy, ix]                                   # (R, W, n, n, 3)
        qn = c_nrm[iy, ix]
        px_ = position[y0:y1].astype(np.float32)[:, :, None, None, :]
        pn = normal[y0:y1].astype(np.float32)[:, :, None, None, :]
        diff = qx - px_
        plane = (diff * pn).sum(axis=-1) * inv_sigma
        cosine = np.maximum((qn * pn).sum(axis=-1), np.float32(0.0))
        weight = spatial * np.exp(-plane * plane) * cosine ** np.float32(normal_power)
        weight = np.where(valid, weight, np.float32(0.0))
        acc = c_acc[iy, ix]
        total = weight.sum(axis=(2, 3))
        value = (weight * acc).sum(axis=(2, 3)) / np.maximum(total, np.float32(1e-30))
        # fallback where no candidate has weight: the valid candidate nearest in 3D (or 1 if none)
        lost = (total <= WEIGHT_FLOOR) & receives[y0:y1]
        if lost.any():
            dist = np.where(valid[lost], (diff[lost] * diff[lost]).sum(axis=-1), np.float32(np.inf))
            flat = dist.reshape(-1, n * n)
            pick = np.take_along_axis(acc[lost].reshape(-1, n * n), flat.argmin(axis=1)[:, None], axis=1)[:, 0]
            value[lost] = np.where(np.isfinite(flat.min(axis=1)), pick, np.float32(1.0))
        out[y0:y1] = np.where(receives[y0:y1], value, np.float32(1.0))
    return np.clip(out, 0.0, 1.0).astype(np.float32)


def coarse_camera(cam: CameraParams, k: int) -> CameraParams:
    """The same view at about width/k × height/k, its pixel aspect set so that its frame is exactly
    the fine camera's (when k does not divide the resolution the coarse pixels are not square)."""
    w, h = max(1, round(cam.width / k)), max(1, round(cam.height / k))
    # Blender's view plane: the frame's aspect is (width·pixel_aspect_x) : (height·pixel_aspect_y)
    ycor = (cam.pixel_aspect_y / cam.pixel_aspect_x) * (cam.height * w) / (cam.width * h)
    coarse = dataclasses.replace(cam, width=w, height=h, pixel_aspect_x=1.0, pixel_aspect_y=ycor)
    if not np.allclose(view_plane(coarse), view_plane(cam), rtol=1e-9, atol=1e-12):
        raise ValueError("the coarse camera does not cover the fine camera's frame")
    return coarse


MAX_SPARSE = 16


def check_sparse(k, width: int, height: int) -> int:
    """k as an int, or BakeError (a ValueError) with what to change: 1 ≤ k ≤ MAX_SPARSE and the
    coarse pass keeps at least one pixel in each axis."""
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 1 <= int(k) <= MAX_SPARSE:
        raise BakeError(f"sparse sampling takes one pixel in k×k, k an integer from 1 to {MAX_SPARSE}; got {k!r}")
    if round(width / k) < 1 or round(height / k) < 1:
        most = max(1, 2 * min(width, height))
        raise BakeError(f"{width}×{height} pixels is too small for sparse sampling 1/{k}²: use --sparse "
                        f"{min(most, MAX_SPARSE)} or less, or more pixels")
    return int(k)


def render_sparse(renderer: CameraPassRenderer, soup: TriangleSoup, cam: CameraParams,
                  settings: BakeSettings, k: int) -> CameraResult:
    """The camera pass at 1/k² of the pixels, upsampled to cam's resolution (``k`` = 1: the plain
    pass). Stats: the coarse pass's (prefixed ``coarse_``), ``seconds_gbuffer_full`` (the fine
    G-buffer), ``seconds_upsample`` and ``seconds`` (all of it)."""
    return drive(sparse_steps(renderer, soup, cam, settings, k))


def sparse_steps(renderer: CameraPassRenderer, soup: TriangleSoup, cam: CameraParams,
                 settings: BakeSettings, k: int):
    """render_sparse as a generator of (fraction, text), like CameraPassRenderer.steps (a modal
    operator advances it; closing it early leaves nothing behind); returns the CameraResult."""
    k = check_sparse(k, cam.width, cam.height)
    if k == 1:
        return (yield from renderer.steps(soup, cam, settings))
    W, H = check_resolution(cam.width, cam.height)
    t0 = time.perf_counter()
    small = coarse_camera(cam, k)
    low = yield from rescaled(renderer.steps(soup, small, settings), 0.0, 0.9)
    yield 0.9, "upsampling"
    t1 = time.perf_counter()
    position, normal, coverage, receives = full_gbuffer(renderer, soup, cam, settings.delta, settings)
    t2 = time.perf_counter()
    # coarse pixels of non-receiving surfaces (accessibility 1) lie on other surfaces than the
    # receivers around them: the plane and normal weights keep them out like any other surface
    coarse = Coarse(low.accessibility, low.position, low.normal, low.coverage,
                    (W / small.width, H / small.height))
    acc = joint_bilateral_upsample(coarse, position, normal, coverage & receives, settings.delta)
    t3 = time.perf_counter()
    stats = {f"coarse_{key}": value for key, value in low.stats.items()}
    stats.update(triangles=low.stats["triangles"], prisms=low.stats["prisms"], pixels=W * H,
                 coarse_pixels=small.width * small.height, sparse=k,
                 seconds_prepare=low.stats["seconds_prepare"],
                 seconds_gbuffer=low.stats["seconds_gbuffer"] + (t2 - t1),
                 seconds_volumes=low.stats["seconds_volumes"],
                 seconds_readback=low.stats["seconds_readback"],
                 seconds_coarse=t1 - t0, seconds_gbuffer_full=t2 - t1, seconds_upsample=t3 - t2,
                 seconds=t3 - t0)
    return CameraResult(acc, coverage, position, normal, stats)


def full_gbuffer(renderer: CameraPassRenderer, soup: TriangleSoup, cam: CameraParams, delta: float,
                 settings: BakeSettings | None = None):
    """The fine G-buffer alone: position, normal (H, W, 3) float32, coverage and receives (H, W)
    bool, rows top to bottom. With the pass's settings, the view the coarse pass prepared is
    reused (the same frustum: ``prepared_view.prepare``)."""
    W, H = check_resolution(cam.width, cam.height)
    if settings is not None:
        prepared, _ = prepare(soup, cam, settings)
        view, drawn, depth = prepared.view, prepared.drawn, prepared.depth
    else:
        view = to_camera_space(soup, cam)
        drawn, _ = cull_for_camera(view, cam, delta)
        depth = depth_range(view, drawn, cam)
    made = renderer.render_gbuffer(view, drawn, depth_projection(cam, *depth), (W, H))
    try:
        renderer.ctx.finish()
        pos = read_rows(made[1], W, H)
        nrm = read_rows(made[2], W, H)
    finally:
        renderer.release(made)
    coverage = nrm[:, :, 3] > 0.5
    receives = pos[:, :, 3] > 0.5
    return (np.ascontiguousarray(pos[:, :, :3]), np.ascontiguousarray(nrm[:, :, :3]), coverage,
            receives)
