"""The default on the shared scenes no setting was tuned on (tests/scenes.UNTUNED: the teapot,
Suzanne and the Tudor house on a floor, the Cornell box from inside, the Sponza ivy's leaf cards),
against the Cycles truths bench/untuned.py saved (tests/references/untuned_<scene>.npz: two half
renders of 1024 samples a pixel, noise removed), and split into loose parts against joined.
Limits: docs/accuracy.md's measurements with ~15% headroom (tests/claims.py)."""
from pathlib import Path

import numpy as np
import pytest

import claims
import needs
from aov_addon.core.metrics import compared_pixels, error_stats, reference_footprint
from aov_addon.core.settings import BakeSettings
from scenes import UNTUNED, needs_scene

REFS = Path(__file__).resolve().parent / "references"
LIMITS = claims.group("untuned")
pytestmark = needs.bpy


@pytest.fixture(scope="module")
def untuned_cache():
    return {}


@pytest.fixture
def baked(renderer, untuned_cache):
    """name -> (joined results, loose-parts results, reference) per falloff, made once a module."""
    cache = untuned_cache

    def bake(name):
        if name not in cache:
            import bpy

            import scenes
            from aov_addon.blender.extract import camera_params, extract_soup
            path = REFS / f"untuned_{name}.npz"
            needs.need(path.is_file(), f"the Cycles truth {path.name} (bench/untuned.py --save)")
            ref = np.load(path)
            scene = scenes.load_untuned(name)
            delta = float(scene["aov_delta"])
            assert float(ref["delta"]) == delta
            cam = camera_params(scene)
            joined = {f: renderer.render(extract_soup(bpy.context.evaluated_depsgraph_get()), cam,
                                         BakeSettings(delta, f)) for f in ("linear", "step")}
            scenes.split_loose_parts()
            soup = extract_soup(bpy.context.evaluated_depsgraph_get())
            parts = {f: renderer.render(soup, cam, BakeSettings(delta, f)) for f in ("linear", "step")}
            cache[name] = joined, parts, ref
        return cache[name]
    return bake


def against_cycles(result, ref, falloff):
    mask = compared_pixels(result.coverage, ref[f"{falloff}_alpha"], reference_footprint(ref))
    return error_stats(result.accessibility, ref[f"{falloff}_a"], ref[f"{falloff}_b"], mask)


@pytest.mark.parametrize("falloff", ["linear", "step"])
@pytest.mark.parametrize("name", [pytest.param(n, marks=needs_scene(n)) for n in UNTUNED])
def test_untuned_scene_matches_cycles(baked, name, falloff):
    """Every compared pixel, joined as it comes and split into loose parts (one object each)."""
    joined, parts, ref = baked(name)
    stats = against_cycles(joined[falloff], ref, falloff)
    print(f"{name} {falloff}: {stats}")
    assert stats["reference_noise_rmse"] < 0.006
    assert stats["rmse"] <= LIMITS[f"{name}.{falloff}.rmse"], stats
    split = against_cycles(parts[falloff], ref, falloff)
    assert split["rmse"] <= LIMITS[f"{name}.{falloff}.rmse"], split


@pytest.mark.parametrize("name", [pytest.param(n, marks=needs_scene(n)) for n in UNTUNED])
def test_untuned_scene_split_into_loose_parts_bakes_as_joined(baked, name):
    """Cycles does not care how geometry is split into objects: neither may AOV (the union counts
    each direction once whichever object it belongs to; what is left is the per-object rules: a
    receiver on another object's face)."""
    joined, parts, _ = baked(name)
    for falloff in ("linear", "step"):
        a, b = joined[falloff], parts[falloff]
        both = a.coverage.astype(bool) & b.coverage.astype(bool)
        assert both.sum() >= 0.999 * a.coverage.sum()
        d = (a.accessibility - b.accessibility)[both].astype(np.float64)
        rmse = float(np.sqrt(np.mean(d * d)))
        print(f"{name} {falloff}: parts vs joined {rmse:.5f}")
        assert rmse <= LIMITS["parts"], (falloff, rmse)
