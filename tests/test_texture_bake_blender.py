"""Texture bakes in Blender (pip bpy): images, UV maps, save and reload, the command line, and the
bakes against Cycles' AO bakes of the same meshes."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import claims
import needs
from aov_addon.core.image_io import read_image
from aov_addon.core.settings import BakeSettings

ROOT = Path(__file__).resolve().parents[1]
bpy = needs.module("bpy")


def uv_grid(name, n=4, half=2.0, uv_name="UVMap"):
    xs = np.linspace(-half, half, n + 1)
    verts = [(float(x), float(y), 0.0) for y in xs for x in xs]
    faces = [(j * (n + 1) + i, j * (n + 1) + i + 1, (j + 1) * (n + 1) + i + 1, (j + 1) * (n + 1) + i)
             for j in range(n) for i in range(n)]
    me = bpy.data.meshes.new(name)
    me.from_pydata(verts, [], faces)
    me.update()
    if uv_name:
        layer = me.uv_layers.new(name=uv_name)
        corner_vertex = np.array([l.vertex_index for l in me.loops])
        co = np.array(verts)[corner_vertex]
        layer.uv.foreach_set("vector", ((co[:, :2] + half) / (2 * half)).astype(np.float32).ravel())
    obj = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def prepare(objects, settings, **kw):
    from aov_addon.blender.texture_bake import prepare_texture_bake
    from aov_addon.core.options import TextureTarget
    return prepare_texture_bake(bpy.context.evaluated_depsgraph_get(), TextureTarget(tuple(objects), **kw), settings)


def test_blender_texture_bake_into_image(empty_scene, gl_renderer, tmp_path):
    from aov_addon.core.prepared import run as run_prepared
    floor = uv_grid("Floor")
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=(0, 0, 0.5))
    settings = BakeSettings(2.0, "step")   # more than the cube's diagonal: dark all under it
    out = tmp_path / "floor.exr"
    stats = run_prepared(prepare([floor], settings, size=32, margin=2, image="AOV floor", out=out),
                         gl_renderer.ctx)
    image = bpy.data.images["AOV floor"]
    assert image.is_float and image.colorspace_settings.name == "Non-Color" and tuple(image.size) == (32, 32)
    px = np.empty(32 * 32 * 4, dtype=np.float32)
    image.pixels.foreach_get(px)
    px = px.reshape(32, 32, 4)[::-1]                     # Blender's rows go bottom to top
    exr = read_image(out)
    assert np.abs(px - exr).max() < 1e-6 and (exr[..., 3] == 1).all()
    # the texels under the cube (its footprint is the middle quarter) are dark: no light leak
    assert exr[14:18, 14:18, 0].max() < 0.1 and exr[0, 0, 0] > 0.9
    assert stats["receivers"] == 32 * 32 and not stats["warnings"]


def test_baked_image_survives_save_and_reload(empty_scene, gl_renderer, tmp_path):
    """A baked image has no user until a material uses it; Blender drops such images on save. It
    gets a fake user, so the saved .blend holds it, with its pixels (packed)."""
    from aov_addon.core.prepared import run as run_prepared
    floor = uv_grid("Floor")
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=(0, 0, 0.5))
    run_prepared(prepare([floor], BakeSettings(2.0, "step"), size=16, margin=1, image="AOV saved"),
                 gl_renderer.ctx)
    image = bpy.data.images["AOV saved"]
    assert image.use_fake_user and image.packed_file is not None
    before = np.empty(16 * 16 * 4, dtype=np.float32)
    image.pixels.foreach_get(before)
    assert before[0::4].min() < 0.1 < 0.9 < before[0::4].max()   # a real bake: dark under the cube
    path = tmp_path / "saved.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    assert "AOV saved" not in bpy.data.images
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    image = bpy.data.images["AOV saved"]
    assert tuple(image.size) == (16, 16) and image.is_float
    after = np.empty(16 * 16 * 4, dtype=np.float32)
    image.pixels.foreach_get(after)
    assert np.array_equal(after, before)


def test_missing_uv_map_and_existing_image(empty_scene, gl_renderer):
    from aov_addon.blender.receivers import TargetError
    from aov_addon.core.prepared import run as run_prepared
    bare = uv_grid("Bare", uv_name=None)
    with pytest.raises(TargetError, match="no UV map"):
        prepare([bare], BakeSettings(1.0), size=8, image="x")
    floor = uv_grid("Floor")
    with pytest.raises(TargetError, match="no UV map 'Nope'.*UVMap"):
        prepare([floor], BakeSettings(1.0), size=8, image="x", uv="Nope")
    old = bpy.data.images.new("Mine", 4, 4)
    old.pixels.foreach_set(np.full(64, 0.5, dtype=np.float32))
    before = np.empty(64, dtype=np.float32)
    old.pixels.foreach_get(before)
    with pytest.raises(Exception, match="exists"):
        prepare([floor], BakeSettings(1.0), size=8, image="Mine")
    # cancelled: the image keeps its pixels
    job = prepare([floor], BakeSettings(1.0), size=8, image="Mine", replace=True)
    steps = job.make_steps(gl_renderer.ctx)
    next(steps)
    steps.close()
    px = np.empty(64, dtype=np.float32)
    bpy.data.images["Mine"].pixels.foreach_get(px)
    assert np.array_equal(px, before) and tuple(bpy.data.images["Mine"].size) == (4, 4)
    run_prepared(job, gl_renderer.ctx)
    assert tuple(bpy.data.images["Mine"].size) == (8, 8)


def test_cli_texture_target(tmp_path):
    script = f"""
import bpy, numpy as np
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.mesh.primitive_plane_add(size=4)
bpy.context.object.name = 'Floor'
bpy.ops.mesh.primitive_cube_add(size=1, location=(0.5, 0.5, 0.5))
bpy.context.scene['aov_delta'] = 0.75
me = bpy.data.meshes.new('Bare'); me.from_pydata([(3, 3, 0), (4, 3, 0), (4, 4, 0)], [], [(0, 1, 2)])
bpy.context.scene.collection.objects.link(bpy.data.objects.new('Bare', me))
bpy.ops.wm.save_as_mainfile(filepath={str(tmp_path / 'scene.blend')!r})
"""
    subprocess.run([sys.executable, "-c", script], check=True, capture_output=True, timeout=120)
    scene = tmp_path / "scene.blend"
    out = tmp_path / "floor.exr"
    save = tmp_path / "baked.blend"
    proc = subprocess.run([sys.executable, "-m", "aov_addon", "bake", scene, "--target", "texture",
                           "--objects", "Floor", "--uv", "UVMap", "--size", "48", "--margin", "3",
                           "--supersample", "2", "--falloff", "linear", "--out", out, "--save", save],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert report["target"] == "texture" and report["receivers"] == 96 * 96
    assert report["pixels"] == 48 * 48 and report["delta"] == 0.75 and "gl_renderer" in report
    img = read_image(out)
    assert img.shape == (48, 48, 4) and (img[..., 3] == 1).all()
    assert np.array_equal(img[..., 0], img[..., 1]) and 0.0 <= img.min() and img.max() <= 1.0
    assert img[..., 0].min() < 0.5
    check = subprocess.run([sys.executable, "-c", f"""
import bpy, numpy as np
bpy.ops.wm.open_mainfile(filepath={str(save)!r})
im = bpy.data.images['AOV_Floor']
px = np.empty(48 * 48 * 4, np.float32); im.pixels.foreach_get(px)
print(im.packed_file is not None, float(px.reshape(48, 48, 4)[..., 0].min()))
"""], capture_output=True, text=True, timeout=120)
    packed, low = check.stdout.strip().splitlines()[-1].split()
    assert packed == "True" and abs(float(low) - img[..., 0].min()) < 1e-5
    for args, needle in [(["--uv", "Nope"], "Nope"), (["--size", "0"], "size"),
                         (["--objects", "Bare", "--size", "8"], "UV map"), ([], "--size")]:
        base = ["bake", scene, "--target", "texture", "--out", tmp_path / "x.exr"]
        if "--objects" not in args:
            base += ["--objects", "Floor"]
        if "--size" not in args and args:
            base += ["--size", "8"]
        proc = subprocess.run([sys.executable, "-m", "aov_addon", *map(str, base), *map(str, args)],
                              cwd=ROOT, capture_output=True, text=True, timeout=120)
        assert proc.returncode != 0 and needle in proc.stderr, (args, proc.stderr)
        assert len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.exr").exists()


# -- against Cycles AO bakes ---------------------------------------------------------------------

REFS = ROOT / "tests" / "references"
# "scene.falloff.rmse" (Cycles' noise removed) and ".bias" of the defaults (union rule): the
# table of docs/accuracy.md ("Vertex and texture bakes", from bench/bake_targets.py) with headroom
# (tests/claims.py); issue 3's targets are 0.02 (linear), 0.04 (step)
LIMITS = claims.group("bake.texture")
CASES = sorted({tuple(key.split(".")[:2]) for key in LIMITS})
SUPERSAMPLE = 1     # Cycles bakes texel centres; over the texels both baked


@pytest.mark.parametrize("name,falloff", CASES)
def test_texture_bake_against_cycles(name, falloff, gl_renderer):
    import bake_scenes
    from aov_addon.core.metrics import error_stats
    path = REFS / f"cycles_bake_{name}.npz"
    needs.need(path.exists(), f"{path.name} (tests/references/make_cycles_bake_refs.py)")
    if name == "bunny":
        needs.shared_scene("bunny")
    ref = np.load(path)
    info = bake_scenes.prepare(name)
    tex, covered, _ = bake_scenes.aov_texture_values(info, BakeSettings(info.delta, falloff), gl_renderer.ctx,
                                                     SUPERSAMPLE)
    both = covered & ref["texture_covered"]
    # the two rasterizers agree on which texels a face covers (a few at island borders may differ)
    assert both.sum() >= 0.99 * max(covered.sum(), ref["texture_covered"].sum())
    a = ref[f"texture_{falloff}_a"].astype(np.float64)
    b = ref[f"texture_{falloff}_b"].astype(np.float64)
    stats = error_stats(tex, a, b, both)
    assert stats["rmse"] <= LIMITS[f"{name}.{falloff}.rmse"], stats
    assert abs(stats["bias"]) <= LIMITS[f"{name}.{falloff}.bias"] < LIMITS[f"{name}.{falloff}.rmse"], stats
