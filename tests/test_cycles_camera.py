"""The camera pass against Cycles on the sample scenes and a real scene (committed references made by
tests/references/make_cycles_refs.py). Thresholds are the measured errors (README table) with small
headroom; the reference's own noise is removed (two seeds)."""
from pathlib import Path

import numpy as np
import pytest

from aov_addon.core.metrics import error_stats
from aov_addon.core.settings import BakeSettings
from scenes import skip_unless

REFS = Path(__file__).resolve().parent / "references"
ROOT = Path(__file__).resolve().parents[1]

# scene -> falloff -> (RMSE, |bias|) limits for the defaults (exact rule, object compensation)
LIMITS = {
    "boxes": {"linear": (0.005, 0.002), "step": (0.010, 0.003)},
    "room": {"linear": (0.010, 0.005), "step": (0.020, 0.008)},
    "sibenik": {"linear": (0.020, 0.010), "step": (0.040, 0.015)},
}


def load(name):
    import bpy

    from aov_addon.blender.extract import camera_params, extract_soup
    if name == "sibenik":
        import scenes
        scene = scenes.load_sibenik()
    else:
        bpy.ops.wm.open_mainfile(filepath=str(ROOT / "sample_blends" / f"{name}.blend"), load_ui=False)
        scene = bpy.context.scene
    soup = extract_soup(bpy.context.evaluated_depsgraph_get())
    return soup, camera_params(scene), float(scene["aov_delta"])


@pytest.fixture(scope="module")
def scene_cache():
    return {}


def bake_and_compare(renderer, scene_cache, name, falloff, **settings):
    ref_path = REFS / f"cycles_{name}.npz"
    if not ref_path.is_file():
        pytest.skip(f"no Cycles reference {ref_path.name}")
    if name not in scene_cache:
        scene_cache[name] = load(name)
    soup, cam, delta = scene_cache[name]
    ref = np.load(ref_path)
    assert float(ref["delta"]) == delta and ref["coverage"].shape == (cam.height, cam.width)
    result = renderer.render(soup, cam, BakeSettings(delta, falloff, **settings))
    mask = result.coverage & (ref["coverage"] > 0.5)
    # the G-buffer and Cycles agree on which pixels hold geometry
    assert (result.coverage != (ref["coverage"] > 0.5)).mean() < 0.01
    return error_stats(result.accessibility, ref[f"{falloff}_a"], ref[f"{falloff}_b"], mask)


@pytest.mark.parametrize("falloff", ["linear", "step"])
@pytest.mark.parametrize("name", ["boxes", "room", pytest.param("sibenik", marks=skip_unless("sibenik"))])
def test_matches_cycles(renderer, scene_cache, name, falloff):
    stats = bake_and_compare(renderer, scene_cache, name, falloff)
    rmse_limit, bias_limit = LIMITS[name][falloff]
    print(f"{name} {falloff}: {stats}")
    assert stats["reference_noise_rmse"] < rmse_limit
    assert stats["rmse"] <= rmse_limit, stats
    assert abs(stats["bias"]) <= bias_limit, stats


def test_exact_rule_beats_the_paper_rule(renderer, scene_cache):
    """The paper's g(d)·form factor is measurably worse than the ball-clipped kernel on boxes."""
    exact = bake_and_compare(renderer, scene_cache, "boxes", "linear")
    paper = bake_and_compare(renderer, scene_cache, "boxes", "linear", rule="paper")
    assert paper["rmse"] > 3 * exact["rmse"]
    assert paper["bias"] < -0.01  # the paper's rule is too dark


def test_compensation_reduces_error(renderer, scene_cache):
    on = bake_and_compare(renderer, scene_cache, "boxes", "linear", compensation="objects")
    off = bake_and_compare(renderer, scene_cache, "boxes", "linear", compensation="none")
    assert on["rmse"] < off["rmse"]
