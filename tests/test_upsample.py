"""Edge-aware upsampling of the sparse camera pass (aov_addon/core/upsample.py): against a plain
float64 loop on tiny arrays, no halos across a depth edge, and the coarse camera's frame."""
import dataclasses

import numpy as np
import pytest

from aov_addon.core import upsample
from aov_addon.core.camera import view_plane
from aov_addon.core.soup import CameraParams
from aov_addon.core.upsample import Coarse, coarse_camera, joint_bilateral_upsample


def reference_upsample(coarse: Coarse, position, normal, receives, delta):
    """The weights of the module docstring, one pixel and one candidate at a time, in float64."""
    H, W = receives.shape
    h, w = coarse.valid.shape
    px, py = coarse.pitch
    r = upsample.RADIUS
    out = np.ones((H, W))
    for y in range(H):
        for x in range(W):
            if not receives[y, x]:
                continue
            u, v = (x + 0.5) / px - 0.5, (y + 0.5) / py - 0.5
            p = position[y, x].astype(np.float64)
            n = normal[y, x].astype(np.float64)
            total = value = 0.0
            best, best_d = None, np.inf
            for i in range(int(np.floor(v)) - (r - 1), int(np.floor(v)) + r + 1):
                for j in range(int(np.floor(u)) - (r - 1), int(np.floor(u)) + r + 1):
                    if not (0 <= i < h and 0 <= j < w) or not coarse.valid[i, j]:
                        continue
                    q = coarse.position[i, j].astype(np.float64)
                    m = coarse.normal[i, j].astype(np.float64)
                    s = max(0.0, 1 - abs(u - j) / r) * max(0.0, 1 - abs(v - i) / r)
                    t = np.dot(n, q - p) / (upsample.SIGMA_PLANE * delta)
                    wgt = s * np.exp(-t * t) * max(0.0, np.dot(n, m)) ** upsample.NORMAL_POWER
                    total += wgt
                    value += wgt * coarse.accessibility[i, j]
                    d = np.dot(q - p, q - p)
                    if d < best_d:
                        best, best_d = coarse.accessibility[i, j], d
            if total > upsample.WEIGHT_FLOOR:
                out[y, x] = value / total
            elif best is not None:
                out[y, x] = best
    return np.clip(out, 0.0, 1.0)


def scene_gbuffer(H, W, edge_x, near_z=-2.0, far_z=-6.0, far_normal=(0.0, 1.0, 0.0)):
    """A camera-space G-buffer: left of column edge_x a wall facing the camera at z = near_z
    (tilted a little), right of it a surface far behind with normal far_normal; rows top to
    bottom."""
    ys, xs = np.mgrid[0:H, 0:W] + 0.5
    pos = np.zeros((H, W, 3))
    nrm = np.zeros((H, W, 3))
    left = xs < edge_x
    pos[..., 0] = (xs - W / 2) * 0.01 * np.where(left, -near_z, -far_z)
    pos[..., 1] = (H / 2 - ys) * 0.01 * np.where(left, -near_z, -far_z)
    pos[..., 2] = np.where(left, near_z + 0.001 * xs, far_z)
    nrm[left] = (0.0, 0.0, 1.0)
    nrm[~left] = far_normal
    return pos, nrm, left


def sample_coarse(pos, nrm, values, k):
    """Coarse samples at every k-th fine pixel centre (k odd: centres coincide)."""
    off = (k - 1) // 2
    sl = (slice(off, None, k), slice(off, None, k))
    return Coarse(values[sl].copy(), pos[sl].copy(), nrm[sl].copy(),
                  np.ones(values[sl].shape, dtype=bool), (float(k), float(k)))


def test_matches_float64_reference():
    rng = np.random.default_rng(3)
    H, W, k = 9, 12, 3
    pos, nrm, left = scene_gbuffer(H, W, edge_x=5.0)
    # a curved bump on the wall and random normals' jitter, so every weight term matters
    pos[..., 2] += 0.02 * np.sin(pos[..., 0] * 3)
    nrm = nrm + 0.2 * rng.standard_normal(nrm.shape)
    nrm /= np.linalg.norm(nrm, axis=2, keepdims=True)
    values = rng.random((H, W))
    coarse = sample_coarse(pos, nrm, values, k)
    coarse.valid[1, 2] = False
    receives = np.ones((H, W), dtype=bool)
    receives[0, 0] = False
    got = joint_bilateral_upsample(coarse, pos.astype(np.float32), nrm.astype(np.float32), receives,
                                   delta=0.5, rows_per_chunk=4)
    want = reference_upsample(coarse, pos, nrm, receives, delta=0.5)
    assert got.dtype == np.float32 and got.shape == (H, W)
    assert np.abs(got - want).max() < 1e-5
    assert got[0, 0] == 1.0


@pytest.mark.parametrize("far_normal", [(0.0, 1.0, 0.0), (0.0, 0.0, 1.0)], ids=["crease", "parallel"])
@pytest.mark.parametrize("k", [2, 3, 5])
def test_no_halo_at_a_depth_edge(k, far_normal):
    """Wall (accessibility 0.2) in front of a far surface (0.9), at an angle to it (the normal
    term separates them) or parallel to it (only the plane term does): every upsampled pixel keeps
    its own surface's value, where a plain bilinear upsampling blends the two across the edge."""
    H, W = 20, 30
    pos, nrm, left = scene_gbuffer(H, W, edge_x=13.0, far_normal=far_normal)
    values = np.where(left, 0.2, 0.9)
    coarse = sample_coarse(pos, nrm, values, k) if k % 2 else Coarse(
        values[::k, ::k].copy(), pos[::k, ::k].copy(), nrm[::k, ::k].copy(),
        np.ones(values[::k, ::k].shape, dtype=bool), (float(k), float(k)))
    got = joint_bilateral_upsample(coarse, pos, nrm, np.ones((H, W), dtype=bool), delta=0.3)
    assert np.abs(got - values).max() < 1e-6
    # what the edge-awareness removes: the same samples without the geometric terms
    flat = Coarse(coarse.accessibility, np.zeros_like(coarse.position), coarse.normal * 0 + (0, 0, 1),
                  coarse.valid, coarse.pitch)
    blurred = joint_bilateral_upsample(flat, np.zeros_like(pos), nrm * 0 + (0, 0, 1),
                                       np.ones((H, W), dtype=bool), delta=0.3)
    assert np.abs(blurred - values).max() > 0.1


def test_smooth_field_is_interpolated():
    """On one plane the filter is a normalized tent interpolation: a linear ramp stays close."""
    H, W, k = 15, 15, 3
    pos, nrm, left = scene_gbuffer(H, W, edge_x=1e9)   # all wall
    values = 0.3 + 0.02 * np.arange(W)[None, :] * np.ones((H, 1))
    got = joint_bilateral_upsample(sample_coarse(pos, nrm, values, k), pos, nrm,
                                   np.ones((H, W), dtype=bool), delta=1.0)
    inner = (slice(3, -3), slice(3, -3))
    assert np.abs(got - values)[inner].max() < 0.01


def test_isolated_pixel_takes_the_nearest_sample():
    """A fine pixel whose surface no coarse sample saw (a thin pole) gets the nearest candidate."""
    H, W, k = 9, 9, 3
    pos, nrm, left = scene_gbuffer(H, W, edge_x=-1.0)  # all floor
    values = np.full((H, W), 0.7)
    coarse = sample_coarse(pos, nrm, values, k)
    pos2, nrm2 = pos.copy(), nrm.copy()
    pos2[4, 2] = (0.0, 0.0, -1.0)
    nrm2[4, 2] = (1.0, 0.0, 0.0)   # faces sideways, in front of everything
    got = joint_bilateral_upsample(coarse, pos2, nrm2, np.ones((H, W), dtype=bool), delta=0.3)
    assert got[4, 2] == pytest.approx(0.7)


def test_coarse_camera_keeps_the_frame():
    cam = CameraParams(np.eye(4), width=1280, height=720, lens=24.0, shift_x=0.1, shift_y=-0.05)
    for k in (2, 3, 5):
        small = coarse_camera(cam, k)
        assert (small.width, small.height) == (round(1280 / k), round(720 / k))
        assert np.allclose(view_plane(small), view_plane(cam))
    tall = dataclasses.replace(cam, width=300, height=700, sensor_fit="VERTICAL")
    assert np.allclose(view_plane(coarse_camera(tall, 3)), view_plane(tall))
