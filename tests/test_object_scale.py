"""Each object's distance scale as an occluder (``TriangleSoup.object_scales``; the panel's
*Distance Scale*, the custom property ``aov_distance_scale``): an object with scale s occludes as
if δ were s·δ for it alone. Against invariants (every object scaled is δ scaled), the float64
twins of the camera pass and the gather, and between the passes."""
import dataclasses

import numpy as np
import pytest

from aov_addon.core.gather import GatherRenderer, gather_numpy
from aov_addon.core.gather_plan import Occluders
from aov_addon.core.pass_options import PassOptions
from aov_addon.core.settings import BakeSettings
from aov_addon.core.soup import CameraParams
from aov_addon.core.tolerance import TOL
from aov_addon.core.view import to_camera_space
from geometry import boxes_camera, boxes_soup, look_at
from union_emulation import emulate


def scaled(soup, scales):
    return dataclasses.replace(soup, object_scales=np.asarray(scales, float))


def assert_bakes_as(renderer, overridden, settings, plain_settings):
    """The boxes with every object overridden bake (camera pass, both routes) as the plain boxes
    with ``plain_settings``."""
    cam = boxes_camera(40, 24)
    a = renderer.render(overridden, cam, settings)
    b = renderer.render(boxes_soup(), cam, plain_settings)
    g = renderer.render(overridden, cam, settings, PassOptions(union_path="gather"))
    assert (b.accessibility[b.coverage] < 0.9).sum() > 50
    assert np.abs(a.accessibility - b.accessibility).max() <= 1e-6
    assert np.abs(a.accessibility - g.accessibility).max() <= TOL.gather_vs_camera


def floor_receivers(seed):
    """300 receivers on the floor under the boxes, facing up."""
    rng = np.random.default_rng(seed)
    return np.c_[rng.uniform(-3, 3, (300, 2)), np.zeros(300)], np.tile((0.0, 0.0, 1.0), (300, 1))


@pytest.mark.parametrize("falloff", ["linear", "step"])
def test_every_object_scaled_is_delta_scaled(renderer, falloff):
    """Every object at scale 2 with δ = 1 is the bake at δ = 2."""
    soup = boxes_soup()
    assert_bakes_as(renderer, scaled(soup, [2.0] * len(soup.object_names)), BakeSettings(1.0, falloff),
                    BakeSettings(2.0, falloff))


def mixed():
    """The boxes with the floor at 1, the boxes at 0.5, 2 and 1.3."""
    soup = boxes_soup()
    return scaled(soup, [1.0, 0.5, 2.0, 1.3][:len(soup.object_names)])


def emulation(result, soup, cam, settings):
    """The float64 union camera pass with each triangle in units of its own reach."""
    view = to_camera_space(soup, cam)
    occ = view.casts
    return emulate(result, cam, view.positions[occ], view.two_sided[occ], settings.delta,
                   reach=settings.delta * view.scales[occ].astype(np.float64),
                   falloff=np.full(int(occ.sum()), settings.falloff), combine_as=settings.falloff)


def assert_matches_twins(renderer, soup, settings, emulation_of, seed):
    """The camera pass against ``emulation_of`` (and different from the plain boxes), the gather
    against gather_numpy, the camera pass's two routes against each other."""
    cam = boxes_camera(32, 20)
    result = renderer.render(soup, cam, settings)
    want = emulation_of(result, soup, cam, settings)
    assert np.abs(result.accessibility - want)[result.coverage].max() <= TOL.gl_vs_numpy
    plain = renderer.render(boxes_soup(), cam, settings)
    assert np.abs(result.accessibility - plain.accessibility).max() > 0.02   # the overrides matter
    occ = Occluders.from_soup(soup, settings)
    pos, nrm = floor_receivers(seed)
    got = GatherRenderer(renderer.ctx).run(pos, nrm, occ, settings).accessibility
    assert np.abs(got - gather_numpy(pos, nrm, occ, settings)).max() <= TOL.gl_vs_numpy
    gather = renderer.render(soup, cam, settings, PassOptions(union_path="gather"))
    assert np.abs(result.accessibility - gather.accessibility).max() <= TOL.gather_vs_camera


@pytest.mark.parametrize("falloff", ["linear", "step"])
def test_mixed_scales_match_the_float64_twins(renderer, falloff):
    assert_matches_twins(renderer, mixed(), BakeSettings(1.0, falloff), emulation, 4)


def test_a_scaled_occluder_outside_the_view_still_reaches_it(renderer):
    """A box 1.5 δ outside the frustum with scale 2 shades the floor in view: the frustum cull
    keeps occluders by their own reach."""
    soup = mixed()
    cam = CameraParams(look_at((0.0, -2.0, 3.0), (0.0, -1.0, 0.0)), width=24, height=16, lens=80.0)
    settings = BakeSettings(1.0, "step")
    culled = renderer.render(soup, cam, settings)
    every = renderer.render(soup, cam, settings, PassOptions(frustum_culling=False))
    assert np.abs(culled.accessibility - every.accessibility).max() <= 1e-6


# -- an object's own falloff ---------------------------------------------------------------------

def with_falloffs(soup, codes):
    """codes per object: 0 the bake's, 1 linear, 2 step (soup.OBJECT_FALLOFFS)."""
    return dataclasses.replace(soup, object_falloffs=np.asarray(codes, np.int8))


@pytest.mark.parametrize("scene_falloff", ["linear", "step"])
def test_every_object_with_the_other_falloff_is_that_falloff(renderer, scene_falloff):
    """Every object overriding the bake's falloff with the other one bakes as that falloff."""
    soup = boxes_soup()
    other = "step" if scene_falloff == "linear" else "linear"
    overridden = with_falloffs(soup, [{"linear": 1, "step": 2}[other]] * len(soup.object_names))
    assert_bakes_as(renderer, overridden, BakeSettings(1.0, scene_falloff), BakeSettings(1.0, other))


def mixed_falloffs():
    """The boxes: the floor with the bake's falloff, one box step, one linear, one the bake's."""
    soup = boxes_soup()
    return with_falloffs(soup, [0, 2, 1, 0][:len(soup.object_names)])


def falloff_emulation(result, soup, cam, settings):
    """The float64 union camera pass with each triangle's own falloff."""
    view = to_camera_space(soup, cam)
    occ = view.casts
    step = soup.triangle_steps(settings.falloff)[view.source_index[occ]]
    return emulate(result, cam, view.positions[occ], view.two_sided[occ], settings.delta,
                   falloff=np.where(step, "step", "linear"))


@pytest.mark.parametrize("scene_falloff", ["linear", "step"])
def test_mixed_falloffs_match_the_float64_twins(renderer, scene_falloff):
    assert_matches_twins(renderer, mixed_falloffs(), BakeSettings(1.0, scene_falloff), falloff_emulation, 6)
