"""Alpha-masked occluders against Cycles: a leaf card (an image's soft-edged alpha) over a floor,
and a clipped fence (Math Greater Than on the image's alpha), both falloffs, the camera pass over
every covered pixel, against Cycles AO of the scenes' own materials with a transparent bounce limit
(at 0 Cycles' AO rays stop at every transparent surface: the first assertion)."""
import dataclasses

import needs

bpy = needs.module("bpy")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import alpha_scenes  # noqa: E402
import claims  # noqa: E402
import cycles_reference as cr  # noqa: E402
from aov_addon.blender.cycles_ao import TRANSPARENT_BOUNCES  # noqa: E402
from aov_addon.blender.extract import camera_params, extract_soup  # noqa: E402
from aov_addon.core.settings import BakeSettings  # noqa: E402

SAMPLES = {"step": 256, "linear": 32}   # linear: per distance, 16 distances
CLAIM = {("leaf_card", "step"): "alpha.cycles.leaf_card.step", ("leaf_card", "linear"): "alpha.cycles.leaf_card.linear",
         ("fence", "step"): "alpha.cycles.fence.step", ("fence", "linear"): "alpha.cycles.fence.linear"}


def test_cycles_needs_a_transparent_bounce_limit():
    alpha_scenes.leaf_card()
    bpy.context.view_layer.update()
    d = alpha_scenes.AO_DISTANCE
    kept = cr.render_ao(distance=d, samples=64, seed=1, override_materials=False)
    blocked = cr.render_ao(distance=d, samples=64, seed=1, override_materials=False,
                           extra_settings={"cycles.transparent_max_bounces": 0})
    opaque = cr.render_ao(distance=d, samples=64, seed=1)
    assert TRANSPARENT_BOUNCES > 0
    # at 0 the transparent parts stop the AO rays and the camera's rays alike (those pixels are
    # 0): darker than an opaque card; within the limit light comes through it: brighter
    assert float(blocked.mean()) < float(opaque.mean()) - 0.03
    assert float(kept.mean()) > float(opaque.mean()) + 0.005


@pytest.mark.parametrize("scene", ["leaf_card", "fence"])
@pytest.mark.parametrize("falloff", ["step", "linear"])
def test_alpha_masked_against_cycles(renderer, scene, falloff):
    getattr(alpha_scenes, scene)()
    bpy.context.view_layer.update()
    soup = extract_soup(bpy.context.evaluated_depsgraph_get())
    assert soup.alpha is not None and soup.alpha.masked.sum() == 2
    cam = camera_params(bpy.context.scene)
    d = alpha_scenes.AO_DISTANCE
    a, b = cr.render_pair(bpy.context.scene, falloff=falloff, delta=d, samples=SAMPLES[falloff],
                          override_materials=False)
    truth = (a + b) / 2
    result = renderer.render(soup, cam, BakeSettings(d, falloff))
    opaque = renderer.render(dataclasses.replace(soup, alpha=None), cam, BakeSettings(d, falloff))
    cov = result.coverage

    def rmse(x):
        return float(np.sqrt(np.mean((x[cov] - truth[cov]) ** 2)))
    assert np.isfinite(result.accessibility).all()
    assert rmse(result.accessibility) <= claims.limit(CLAIM[scene, falloff])
    # the alpha is what brings it there: the card taken as opaque is several times farther off
    assert rmse(opaque.accessibility) >= 3.0 * rmse(result.accessibility)


def test_check_against_cycles_renders_the_alpha(tmp_path):
    """``bake --check-cycles`` of a scene with alpha-masked materials renders Cycles with them (not
    the plain diffuse it uses elsewhere) and the transparent bounce limit: the leaf card's check
    is within its claim (a check against opaque cards would be off by ~0.09)."""
    import json
    import subprocess
    import sys
    from pathlib import Path
    alpha_scenes.leaf_card()
    bpy.context.scene["aov_delta"] = alpha_scenes.AO_DISTANCE
    scene = tmp_path / "leaf.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(scene))
    root = Path(__file__).resolve().parents[1]
    proc = subprocess.run([sys.executable, "-m", "aov_addon", "bake", str(scene), "--falloff", "step",
                           "--out", str(tmp_path / "a.exr"), "--check-cycles", "256"], cwd=root,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    check = json.loads(proc.stdout.strip().splitlines()[-1])["check_cycles"]
    assert check["rmse"] <= claims.limit("alpha.cycles.leaf_card.step")


@pytest.mark.parametrize("target", [[], ["--target", "vertex", "--objects", "Floor"]])
def test_other_rules_say_the_alpha_is_left_out(tmp_path, target):
    """Under the per-object rule a bake of the leaf card treats the card as opaque and says so once
    in the JSON's warnings, the camera target as well as the gather's."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    from aov_addon.core.alpha import ALPHA_NEEDS_UNION
    alpha_scenes.leaf_card()
    bpy.context.scene["aov_delta"] = alpha_scenes.AO_DISTANCE
    scene = tmp_path / "leaf.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(scene))
    out = ["--save", str(tmp_path / "v.blend")] if target else ["--out", str(tmp_path / "a.exr")]
    proc = subprocess.run([sys.executable, "-m", "aov_addon", "bake", str(scene), *target, "--compensation",
                           "objects", *out], cwd=Path(__file__).resolve().parents[1], capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    warnings = json.loads(proc.stdout.strip().splitlines()[-1])["warnings"]
    assert warnings.count(ALPHA_NEEDS_UNION) == 1
