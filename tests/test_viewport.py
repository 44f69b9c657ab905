"""The viewport preview's engine side (no bpy): matrices → CameraParams, and the worker."""
from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest

import claims

from aov_addon.core import camera as camera_model
from aov_addon.core.soup import CameraParams
from aov_addon.core.viewport import camera_from_matrices


def _rig():
    m = np.eye(4)
    angle = np.radians(35)
    m[:3, :3] = [[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]]
    m[:3, 3] = (3.0, -2.0, 5.0)
    return m


CASES = [
    dict(projection="PERSP", lens=35.0, width=640, height=360),
    dict(projection="PERSP", lens=50.0, width=300, height=500, shift_x=0.1, shift_y=-0.2,
         sensor_fit="VERTICAL"),
    dict(projection="ORTHO", ortho_scale=8.0, width=400, height=300, shift_x=-0.05,
         clip_start=-50.0, clip_end=50.0),
    dict(projection="PERSP", lens=20.0, width=320, height=180, pixel_aspect_y=1.3),
]


@pytest.mark.parametrize("case", CASES)
def test_matrices_give_back_the_same_view(case):
    cam = CameraParams(world_from_camera=_rig(), **case)
    p = camera_model.projection_matrix(cam)
    view = camera_model.camera_from_world(cam)
    got = camera_from_matrices(view, p.astype(np.float32), cam.width, cam.height,
                               clip_end=cam.clip_end)
    assert np.allclose(camera_model.projection_matrix(got), p, rtol=1e-5, atol=1e-5)
    assert np.allclose(camera_model.camera_from_world(got), view, atol=1e-9)
    assert np.allclose(camera_model.frustum_planes(got), camera_model.frustum_planes(cam), atol=1e-4)


def test_worker_renders_the_newest_job_and_stops():
    from aov_addon.core.settings import BakeSettings
    from aov_addon.core.viewport import PreviewJob, PreviewWorker
    from tests.geometry import boxes_camera, boxes_soup
    soup, cam = boxes_soup(), boxes_camera(64, 36)
    worker = PreviewWorker()
    try:
        for i in range(3):
            worker.submit(PreviewJob(i, soup, cam, BakeSettings(1.0), 2))
        deadline = time.time() + 120
        result = None
        while time.time() < deadline:
            result = worker.take() or result
            if result is not None and result.key == 2 and worker.pending_key() is None:
                break
            time.sleep(0.05)
        assert result is not None and result.key == 2 and not result.error, result
        assert result.accessibility.shape == (36, 64)
        assert result.accessibility.min() < 0.9
    finally:
        worker.stop()
    assert not worker.alive


def test_preview_of_the_camera_matrices_is_the_camera_bake(renderer):
    from aov_addon.core.settings import BakeSettings
    from aov_addon.core.viewport import render_preview
    from tests.geometry import boxes_camera, boxes_soup
    soup, cam = boxes_soup(), boxes_camera(96, 54)
    settings = BakeSettings(1.0)
    bake = renderer.render(soup, cam, settings).accessibility
    view = camera_from_matrices(camera_model.camera_from_world(cam),
                                camera_model.projection_matrix(cam).astype(np.float32),
                                cam.width, cam.height, clip_end=cam.clip_end)
    full, _ = render_preview(renderer, soup, view, settings, 1)
    # one pass of the same matrices, rebuilt from the view (measured max 6e-8)
    assert np.abs(full - bake).max() <= claims.limit("preview.camera_bake")
    for scale in (2, 4):
        low, stats = render_preview(renderer, soup, view, settings, scale)
        assert low.shape == bake.shape and stats["sparse"] == scale
        # (96×54 is 24×14 coarse pixels at 1/4: a coarse test of the upsampling, not of its quality)
        assert np.corrcoef(low.ravel(), bake.ravel())[0, 1] > {2: 0.95, 4: 0.9}[scale]


@pytest.mark.parametrize("scale", [2, 4])
def test_gpu_upsampling_equals_the_numpy_upsampling(renderer, scale):
    from aov_addon.core.settings import BakeSettings
    from aov_addon.core.upsample import render_sparse
    from aov_addon.core.viewport import render_preview
    from tests.geometry import boxes_camera, boxes_soup
    soup, cam = boxes_soup(), boxes_camera(160, 90)
    settings = BakeSettings(1.0)
    gpu, stats = render_preview(renderer, soup, cam, settings, scale)
    cpu = render_sparse(renderer, soup, cam, settings, scale).accessibility
    assert stats["sparse"] == scale and gpu.shape == cpu.shape
    diff = np.abs(gpu - cpu)
    assert diff.mean() <= claims.limit("upsample.numpy") and np.mean(diff > 1e-3) < 1e-3, (diff.mean(), diff.max())
