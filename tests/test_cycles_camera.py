"""The camera pass against Cycles on the sample scenes and a real scene (committed references made by
tests/references/make_cycles_refs.py). Thresholds are the measured errors (docs/accuracy.md's
table) with small headroom; the reference's own noise is removed (two seeds)."""
from pathlib import Path

import numpy as np
import pytest

import claims
import needs
from aov_addon.core.metrics import compared_pixels, error_stats, reference_footprint
from aov_addon.core.settings import BakeSettings
from aov_addon.core.tolerance import TOL
from scenes import needs_scene

REFS = Path(__file__).resolve().parent / "references"
ROOT = Path(__file__).resolve().parents[1]

# "scene.falloff.rmse" / ".bias" (every covered pixel) / ".trusted" (the pixels where the BVH
# referee does not contradict Cycles): the defaults (exact rule, union compensation),
# docs/accuracy.md's measurements with ~15% headroom (tests/claims.py)
LIMITS = claims.group("cycles.camera")
pytestmark = needs.bpy   # every scene is loaded through Blender


def load(name):
    import bpy

    from aov_addon.blender.extract import camera_params, extract_soup
    if name == "sibenik":
        import scenes
        scene = scenes.load_sibenik()
    else:  # boxes, room, layers
        bpy.ops.wm.open_mainfile(filepath=str(ROOT / "sample_blends" / f"{name}.blend"), load_ui=False)
        scene = bpy.context.scene
    soup = extract_soup(bpy.context.evaluated_depsgraph_get())
    return soup, camera_params(scene), float(scene["aov_delta"])


@pytest.fixture(scope="module")
def scene_cache():
    return {}


def cycles_artifacts(name, falloff, shape):
    """(H, W) bool: pixels where Blender's BVH referee (tests/references/make_referee.py) differs
    from Cycles by more than its threshold: Cycles' AO rays hitting a coincident twin face."""
    mask = np.zeros(shape, dtype=bool)
    ref = referee(name)
    bad = np.abs(ref[falloff] - ref[f"cycles_{falloff}"]) > float(ref["threshold"])
    mask[ref["y"][bad], ref["x"][bad]] = True
    return mask


def referee(name):
    path = REFS / f"referee_{name}.npz"
    needs.need(path.is_file(), f"the BVH referee {path.name} (tests/references/make_referee.py)")
    return np.load(path)


def bake_and_compare(renderer, scene_cache, name, falloff, trusted_only=False, **settings):
    ref_path = REFS / f"cycles_{name}.npz"
    needs.need(ref_path.is_file(), f"the Cycles reference {ref_path.name} (tests/references/make_cycles_refs.py)")
    if name not in scene_cache:
        scene_cache[name] = load(name)
    soup, cam, delta = scene_cache[name]
    ref = np.load(ref_path)
    assert float(ref["delta"]) == delta and ref["coverage"].shape == (cam.height, cam.width)
    result = renderer.render(soup, cam, BakeSettings(delta, falloff, **settings))
    mask = compared_pixels(result.coverage, ref["coverage"], reference_footprint(ref))
    if trusted_only:
        mask &= ~cycles_artifacts(name, falloff, mask.shape)
    # the G-buffer and Cycles agree on which pixels hold geometry
    assert (result.coverage != (ref["coverage"] > 0.5)).mean() < 0.01
    return error_stats(result.accessibility, ref[f"{falloff}_a"], ref[f"{falloff}_b"], mask)


@pytest.mark.parametrize("falloff", ["linear", "step"])
@pytest.mark.parametrize("name", ["boxes", "room", "layers", pytest.param("sibenik", marks=needs_scene("sibenik"))])
def test_matches_cycles(renderer, scene_cache, name, falloff):
    """Every covered pixel, and (the ".trusted" limits) the pixels where Cycles is not
    contradicted by the BVH referee."""
    stats = bake_and_compare(renderer, scene_cache, name, falloff)
    print(f"{name} {falloff} all: {stats}")
    rmse_limit, bias_limit = LIMITS[f"{name}.{falloff}.rmse"], LIMITS[f"{name}.{falloff}.bias"]
    assert stats["reference_noise_rmse"] < 0.006  # the references were made to this noise
    assert stats["rmse"] <= rmse_limit, stats
    assert abs(stats["bias"]) <= bias_limit, stats
    trusted = bake_and_compare(renderer, scene_cache, name, falloff, trusted_only=True)
    print(f"{name} {falloff} trusted: {trusted}")
    assert trusted["pixels"] >= 0.99 * stats["pixels"]
    assert trusted["rmse"] <= LIMITS[f"{name}.{falloff}.trusted"], trusted


@pytest.mark.parametrize("name", ["boxes", "layers"])
def test_pixels_some_cycles_samples_miss_are_not_compared(renderer, scene_cache, name):
    """Where some of a pixel's Cycles samples miss every surface (0 < alpha < 1: its centre within
    0.005 px of a silhouette) Cycles' AO pass is alpha times an AO: there AOV times alpha matches
    it and AOV alone does not, so those pixels are left out of every comparison
    (metrics.compared_pixels), and each of them would move the RMSE by far more than its share."""
    if name not in scene_cache:
        scene_cache[name] = load(name)
    soup, cam, delta = scene_cache[name]
    ref = np.load(REFS / f"cycles_{name}.npz")
    result = renderer.render(soup, cam, BakeSettings(delta, "step"))
    alpha = ref["coverage"].astype(np.float64)
    partial = result.coverage & (alpha > 0.0) & (alpha < 1.0)
    assert partial.sum() >= 5
    truth = 0.5 * (ref["step_a"].astype(np.float64) + ref["step_b"])
    plain = np.abs(result.accessibility - truth)[partial].mean()
    premultiplied = np.abs(result.accessibility * alpha - truth)[partial].mean()
    print(f"{name}: {partial.sum()} partial pixels, |AOV − Cycles| {plain:.4f}, |AOV·alpha − Cycles| {premultiplied:.4f}")
    assert premultiplied <= 0.25 * plain and plain > 0.01
    compared = compared_pixels(result.coverage, ref["coverage"])
    assert not compared[partial].any()
    assert compared.sum() == (result.coverage & (alpha == 1.0)).sum()


@pytest.mark.parametrize("name", ["room", "layers", pytest.param("sibenik", marks=needs_scene("sibenik"))])
def test_pixels_whose_cycles_samples_straddle_an_edge_are_not_compared(renderer, scene_cache, name):
    """Where a pixel's Cycles samples (within 0.005 px of its centre) straddle an edge where the
    normal jumps (a crease, a silhouette over another surface), Cycles' AO mixes both sides': it lies
    within the range of AOV's over the pixel's 3×3 neighbourhood (both sides) as it does elsewhere,
    while AOV at the centre, one side, is several times further off than on the other pixels. The
    reference's footprint (Cycles' Normal passes, ``cycles_ao.footprint``) finds them, the same
    again when rendered now, and ``compared_pixels`` leaves them out."""
    import cycles_reference as cr
    soup, cam, delta = load(name)   # the scene itself: Cycles renders it again here
    scene_cache[name] = soup, cam, delta
    ref = np.load(REFS / f"cycles_{name}.npz")
    again = cr.footprint(distance=delta, width=cam.width, height=cam.height)
    straddles = ref["footprint"] > TOL.cycles_footprint_degrees
    assert ((again > TOL.cycles_footprint_degrees) != straddles).sum() <= 0.001 * straddles.size
    result = renderer.render(soup, cam, BakeSettings(delta, "step"))
    acc = result.accessibility.astype(np.float64)
    truth = 0.5 * (ref["step_a"].astype(np.float64) + ref["step_b"])
    alpha_only = compared_pixels(result.coverage, ref["coverage"])
    kept = compared_pixels(result.coverage, ref["coverage"], ref["footprint"])
    out = alpha_only & ~kept
    assert out.sum() >= 5 and not (kept & straddles).any()
    np.testing.assert_array_equal(out, alpha_only & straddles)
    err = np.abs(acc - truth)
    lo, hi = np.full(acc.shape, np.inf), np.full(acc.shape, -np.inf)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            shifted = np.roll(acc, (dy, dx), (0, 1))
            covered = np.roll(result.coverage, (dy, dx), (0, 1))
            lo, hi = np.where(covered, np.minimum(lo, shifted), lo), np.where(covered, np.maximum(hi, shifted), hi)
    within = (truth >= lo - 0.01) & (truth <= hi + 0.01)   # 0.01: twice the references' noise
    ratio = err[out].mean() / err[kept].mean()
    print(f"{name}: {out.sum()} straddling pixels, |AOV − Cycles| {err[out].mean():.4f} against {err[kept].mean():.4f} "
          f"({ratio:.1f}x); Cycles within AOV's 3x3 range at {within[out].mean():.2f} of them")
    assert ratio >= 5.0
    assert within[out].mean() >= 0.75


def test_a_ladder_rung_below_the_references_resolution_leaves_out_its_own_straddling_pixels(renderer, scene_cache):
    """The benchmark renders Cycles' high rungs at a quarter of the reference's width: there the
    0.01 px filter spans four times as much of the scene and straddles edges the reference's does
    not, and the rung mixes two surfaces' AO where the reference holds one's, a floor under its
    error that is not its noise. ``run_bench.ladder_smooth`` (the rung's own footprint) leaves those
    pixels out: the room's 1024 spp at 80×45, step, goes from 0.0032 to 0.0019 (bench of
    2026-12-18), and the pixels it leaves out are ones the reference's footprint keeps."""
    import sys
    sys.path.insert(0, str(ROOT / "bench"))
    import run_bench as rb
    soup, cam, delta = load("room")   # the scene itself: Cycles renders it here
    scene_cache["room"] = soup, cam, delta
    import bpy
    scene = bpy.context.scene
    ref = rb.load_reference("room", REFS / "cycles_room.npz")
    alignment = rb.align(cam.width, cam.height, 80 / cam.width)
    smooth = rb.ladder_smooth(scene, alignment, delta)
    with rb.shifted_camera(scene, alignment):
        rung, _ = rb.cycles_once(scene, "step", delta, 1024, 1000, alignment.width, alignment.height)
    everywhere = rb.errors(rung, np.ones_like(smooth), alignment, ref, "step")
    own = rb.errors(rung, smooth, alignment, ref, "step")
    reference_smooth = alignment.ref(ref["footprint"]) <= TOL.cycles_footprint_degrees
    print(f"room 80x45 1024 spp: {everywhere['rmse']:.4f} over the reference's compared pixels, {own['rmse']:.4f} "
          f"without the rung's own {int((~smooth).sum())} straddling ones")
    assert (~smooth & reference_smooth).sum() >= 5
    assert own["rmse"] <= 0.75 * everywhere["rmse"]


def rms(values) -> float:
    return float(np.sqrt(np.mean(np.square(values, dtype=np.float64)))) if len(values) else 0.0


def twin_flags(soup, cam, result, ys, xs, delta) -> np.ndarray:
    """(k,) bool: the float64 twin of the camera pass's twin rule (``gather.camera_twin``) at the
    pixels (ys, xs) of its result."""
    from aov_addon.core.gather import camera_twins
    from aov_addon.core.view import to_camera_space
    view = to_camera_space(soup, cam)
    return camera_twins(view.positions[view.casts].astype(np.float64), result.position[ys, xs],
                        result.normal[ys, xs], result.face_behind[ys, xs], delta)


@pytest.mark.parametrize("falloff", ["linear", "step"])
@pytest.mark.parametrize("name", ["boxes", "room", "layers", pytest.param("sibenik", marks=needs_scene("sibenik"))])
def test_the_referee_backs_the_pixels_it_drops(renderer, scene_cache, name, falloff):
    """The trusted RMSE leaves out the pixels where Blender's BVH referee overrules Cycles (its AO
    rays hitting a coincident face at t ≈ 0, in about half of the samples). There the camera pass
    takes Cycles' expected value, TWIN_OPEN of the open one, wherever its twin rule finds a
    coincident face: there AOV must be nearer Cycles than the referee is; and everywhere AOV's open
    value (÷ TWIN_OPEN where the rule's float64 twin says it applies) must agree with the referee
    (the kernel's value is backed, the rule only halves). At random covered pixels, chosen without
    AOV, the referee agrees with Cycles (it is a faithful tracer) and so does AOV."""
    from aov_addon.core.kernel_program import TWIN_OPEN
    if name not in scene_cache:
        scene_cache[name] = load(name)
    soup, cam, delta = scene_cache[name]
    ref = referee(name)
    result = renderer.render(soup, cam, BakeSettings(delta, falloff))
    aov = result.accessibility.astype(np.float64)
    bvh, cycles = ref[falloff], ref[f"cycles_{falloff}"]
    dropped = np.abs(bvh - cycles) > float(ref["threshold"])
    ys, xs = ref["y"][dropped], ref["x"][dropped]
    at = aov[ys, xs]
    halved = twin_flags(soup, cam, result, ys, xs, delta)
    opened = np.where(halved, at / TWIN_OPEN, at)
    near = (at - cycles[dropped])[halved]
    print(f"{name} {falloff}: {dropped.sum()} dropped, AOV open vs BVH {rms(opened - bvh[dropped]):.4f}, "
          f"Cycles vs BVH {rms(cycles[dropped] - bvh[dropped]):.4f}; {halved.sum()} halved: AOV vs Cycles "
          f"{rms(near):.4f}, BVH vs Cycles {rms((bvh - cycles)[dropped][halved]):.4f}")
    assert rms(opened - bvh[dropped]) <= LIMITS[f"{name}.{falloff}.dropped"]
    assert rms(near) <= LIMITS[f"{name}.{falloff}.halved"]
    assert rms(near) <= 0.25 * rms((bvh - cycles)[dropped][halved]) or not halved.any()
    control = ref[f"control_{falloff}"]
    at = aov[ref["control_y"], ref["control_x"]]
    print(f"{name} {falloff} control: BVH vs Cycles {rms(control - ref[f'control_cycles_{falloff}']):.4f}, "
          f"AOV vs BVH {rms(at - control):.4f}")
    assert len(control) == 256
    assert rms(control - ref[f"control_cycles_{falloff}"]) <= LIMITS[f"{name}.{falloff}.control"]
    assert rms(at - control) <= LIMITS[f"{name}.{falloff}.control_aov"]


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


@pytest.mark.parametrize("falloff", ["linear", "step"])
def test_union_counts_layers_of_one_mesh_once(renderer, scene_cache, falloff):
    """Layered detail in one joined mesh (sample_blends/layers.blend: a wall with a moulding and a
    shelf, stacked tiles): the union rule against Cycles, and measurably better than the per-object
    rule, which cannot tell the layers of one object apart (step: 8×, measured)."""
    union = bake_and_compare(renderer, scene_cache, "layers", falloff)
    objects = bake_and_compare(renderer, scene_cache, "layers", falloff, compensation="objects")
    assert union["rmse"] <= LIMITS[f"layers.{falloff}.rmse"]
    assert objects["rmse"] > (1.3 if falloff == "linear" else 5.0) * union["rmse"]


@pytest.mark.parametrize("name", ["boxes", "room"])
def test_joined_objects_bake_as_the_separate_ones(renderer, name):
    """Every mesh of the sample joined into one object (Blender's Join, as an artist would): the
    union default gives the separate objects' image (RMSE ≤ 0.005, measured ~1e-7) and meets the
    same limits against Cycles; the per-object rule it replaced changes (its compensation needs
    the objects)."""
    import bpy

    from aov_addon.blender.extract import camera_params, extract_soup
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "sample_blends" / f"{name}.blend"), load_ui=False)
    scene = bpy.context.scene
    cam, delta = camera_params(scene), float(scene["aov_delta"])
    separate = extract_soup(bpy.context.evaluated_depsgraph_get())
    meshes = [o for o in scene.objects if o.type == "MESH"]
    with bpy.context.temp_override(active_object=meshes[0], selected_objects=meshes,
                                   selected_editable_objects=meshes):
        bpy.ops.object.join()
    joined = extract_soup(bpy.context.evaluated_depsgraph_get())
    assert len(separate.object_names) > 5 and len(joined.object_names) == 1
    ref = np.load(REFS / f"cycles_{name}.npz")
    for falloff in ("linear", "step"):
        for compensation in ("union", "objects"):
            settings = BakeSettings(delta, falloff, compensation=compensation)
            a, b = renderer.render(separate, cam, settings), renderer.render(joined, cam, settings)
            cover = a.coverage & b.coverage
            rmse = float(np.sqrt(np.mean((a.accessibility - b.accessibility)[cover].astype(np.float64) ** 2)))
            if compensation == "union":
                assert rmse <= 0.005, rmse
                stats = error_stats(b.accessibility, ref[f"{falloff}_a"], ref[f"{falloff}_b"],
                                    compared_pixels(b.coverage, ref["coverage"], reference_footprint(ref)))
                assert stats["rmse"] <= LIMITS[f"{name}.{falloff}.rmse"], stats
            else:
                assert rmse > 0.002, rmse   # the test can tell: joining changes the per-object rule
