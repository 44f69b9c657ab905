"""Each object's distance scale as an occluder (``TriangleSoup.object_scales``; the panel's
*Distance Scale*, the custom property ``aov_distance_scale``): an object with scale s occludes as
if δ were s·δ for it alone. Against invariants (every object scaled is δ scaled), the float64
twins of the camera pass and the gather, and between the passes."""
import dataclasses

import numpy as np
import pytest

from aov_addon.core import camera as camera_model
from aov_addon.core import kernel, raymask
from aov_addon.core.gather import GatherRenderer, gather_numpy
from aov_addon.core.gather_plan import Occluders
from aov_addon.core.pass_options import PassOptions
from aov_addon.core.settings import BakeSettings
from aov_addon.core.soup import CameraParams
from aov_addon.core.tolerance import TOL
from aov_addon.core.view import to_camera_space
from geometry import boxes_camera, boxes_soup, look_at


def scaled(soup, scales):
    return dataclasses.replace(soup, object_scales=np.asarray(scales, float))


@pytest.mark.parametrize("falloff", ["linear", "step"])
def test_every_object_scaled_is_delta_scaled(renderer, falloff):
    """Every object at scale 2 with δ = 1 is the bake at δ = 2, on the camera pass (both routes)
    and the gather."""
    soup = boxes_soup()
    twice = scaled(soup, [2.0] * len(soup.object_names))
    cam = boxes_camera(40, 24)
    a = renderer.render(twice, cam, BakeSettings(1.0, falloff))
    b = renderer.render(soup, cam, BakeSettings(2.0, falloff))
    g = renderer.render(twice, cam, BakeSettings(1.0, falloff), PassOptions(union_path="gather"))
    assert (b.accessibility[b.coverage] < 0.9).sum() > 50
    assert np.abs(a.accessibility - b.accessibility).max() <= 1e-6
    assert np.abs(a.accessibility - g.accessibility).max() <= TOL.gather_vs_camera


def mixed():
    """The boxes with the floor at 1, the boxes at 0.5, 2 and 1.3."""
    soup = boxes_soup()
    return scaled(soup, [1.0, 0.5, 2.0, 1.3][:len(soup.object_names)])


def emulation(result, soup, cam, settings):
    """The float64 union camera pass with each triangle in units of its own reach."""
    view = to_camera_space(soup, cam)
    tris = view.positions[view.casts].astype(np.float64)
    two = view.two_sided[view.casts]
    reach = settings.delta * view.scales[view.casts].astype(np.float64)[:, None, None]
    rot = camera_model.normalized_world_from_camera(cam)[:3, :3]
    out = np.ones(result.coverage.shape)
    for y, x in zip(*np.nonzero(result.coverage)):
        rx, rn = result.position[y, x].astype(np.float64), result.normal[y, x].astype(np.float64)
        p = (tris - rx) / reach
        nn = np.broadcast_to(rn, (len(p), 3))
        occ = kernel.occlusion(p, nn, two, settings.falloff, "exact", settings.nodes,
                               kernel.coplanar_threshold(np.linalg.norm(rx), reach[:, 0, 0]))
        live = occ > 0
        masks = raymask.polygon_masks(p[live], nn[live], settings.falloff, to_world=rot)
        out[y, x] = 1 - min(1.0, raymask.union_occlusion(occ[live], masks, settings.falloff))
    return out


@pytest.mark.parametrize("falloff", ["linear", "step"])
def test_mixed_scales_camera_pass_matches_float64(renderer, falloff):
    soup, cam = mixed(), boxes_camera(32, 20)
    settings = BakeSettings(1.0, falloff)
    result = renderer.render(soup, cam, settings)
    want = emulation(result, soup, cam, settings)
    plain = renderer.render(boxes_soup(), cam, settings)
    assert np.abs(result.accessibility - want)[result.coverage].max() <= TOL.gl_vs_numpy
    assert np.abs(result.accessibility - plain.accessibility).max() > 0.05   # the scales matter


@pytest.mark.parametrize("falloff", ["linear", "step"])
def test_mixed_scales_gather_matches_float64_and_the_camera_routes_agree(renderer, falloff):
    soup = mixed()
    settings = BakeSettings(1.0, falloff)
    occ = Occluders.from_soup(soup, settings)
    rng = np.random.default_rng(4)
    pos = np.c_[rng.uniform(-3, 3, (300, 2)), np.zeros(300)]
    nrm = np.tile((0.0, 0.0, 1.0), (300, 1))
    got = GatherRenderer(renderer.ctx).run(pos, nrm, occ, settings).accessibility
    want = gather_numpy(pos, nrm, occ, settings)
    assert (want < 0.9).sum() > 30
    assert np.abs(got - want).max() <= TOL.gl_vs_numpy
    cam = boxes_camera(40, 24)
    atomics = renderer.render(soup, cam, settings, PassOptions(union_path="atomics"))
    gather = renderer.render(soup, cam, settings, PassOptions(union_path="gather"))
    assert np.abs(atomics.accessibility - gather.accessibility).max() <= TOL.gather_vs_camera


def test_a_scaled_occluder_outside_the_view_still_reaches_it(renderer):
    """A box 1.5 δ outside the frustum with scale 2 shades the floor in view: the frustum cull
    keeps occluders by their own reach."""
    soup = mixed()
    cam = CameraParams(look_at((0.0, -2.0, 3.0), (0.0, -1.0, 0.0)), width=24, height=16, lens=80.0)
    settings = BakeSettings(1.0, "step")
    culled = renderer.render(soup, cam, settings)
    every = renderer.render(soup, cam, settings, PassOptions(frustum_culling=False))
    assert np.abs(culled.accessibility - every.accessibility).max() <= 1e-6
