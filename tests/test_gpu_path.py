"""The bake on Blender's own gpu module (blender/gpu_gl.py) against the moderngl path and the float64
gather, in a bpy that has ``gpu.init()`` (pip bpy 5.x: scripts/test.sh's .venv313 stage; the
fast suite's bpy 4.5 skips these, and lists them).

Each path runs in a process of its own: a standalone moderngl context made current on a thread
takes Blender's GPU context away from it, so one process never holds both.
"""
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import claims
import needs

ROOT = Path(__file__).resolve().parents[1]
ROOM = ROOT / "sample_blends" / "room.blend"
MESHES = "Floor,Ceiling,SofaSeat,SofaBack,TableTop,WallBack,ShelfBoard0"
bpy = needs.module("bpy")
pytestmark = needs.bpy


@pytest.fixture(autouse=True)
def _gpu_init():
    import gpu
    needs.need(hasattr(gpu, "init"), f"bpy {bpy.app.version_string} has no gpu.init() (the bpy 5.x stage "
               "runs these)", strict=False)


def _python(script: str, env=None) -> str:
    """Run ``script`` in a fresh Python of this interpreter; its stdout's last line."""
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(script)], cwd=ROOT, capture_output=True,
                          text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout.strip().splitlines()[-1]


def _bake(*args, device: str, env=None) -> dict:
    proc = subprocess.run([sys.executable, "-m", "aov_addon", "bake", *map(str, args), "--device", device,
                           "--quiet"], cwd=ROOT, capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_integer_textures_keep_every_bit():
    """Integer tables go up as float bits and come back through a draw: every bit survives, NaN
    patterns and the sign bit included (the gpu module uploads and reads only floats right)."""
    got = _python("""
        import bpy, gpu, numpy as np
        gpu.init()
        from aov_addon.blender.gpu_gl import GpuContext
        ctx = GpuContext()
        rng = np.random.default_rng(1)
        u = rng.integers(0, 2**32, size=(5, 7, 4), dtype=np.uint64).astype(np.uint32)
        u[0, 0] = [0xFFFFFFFF, 0x7FC00001, 0x7F800001, 0x80000000]
        i = rng.integers(-2**31, 2**31, size=(5, 7, 2), dtype=np.int64).astype(np.int32)
        tu = ctx.texture((7, 5), 4, u.tobytes(), dtype="u4")
        ti = ctx.texture((7, 5), 2, i.tobytes(), dtype="i4")
        ok_u = np.array_equal(np.frombuffer(tu.read(), np.uint32).reshape(u.shape), u)
        ok_i = np.array_equal(np.frombuffer(ti.read(), np.int32).reshape(i.shape), i)
        print(int(ok_u), int(ok_i))
    """)
    assert got == "1 1"


@pytest.mark.parametrize("compensation", ["union", "objects", "none"])
def test_gather_on_the_gpu_module_matches_float64(compensation):
    """The gather pass through gpu_gl equals the float64 emulation (boxes, 160 receivers)."""
    got = _python(f"""
        import sys; sys.path.insert(0, "tests")
        import bpy, gpu, numpy as np
        gpu.init()
        from aov_addon.blender.gpu_gl import GpuContext
        from aov_addon.core.gather import GatherRenderer, gather_numpy
        from aov_addon.core.gather_plan import Occluders
        from aov_addon.core.settings import BakeSettings
        from geometry import boxes_soup
        from test_gather import boxes_receivers
        settings = BakeSettings(1.0, "linear", "exact", compensation={compensation!r})
        occ = Occluders.from_soup(boxes_soup(), settings)
        pos, nrm = boxes_receivers()
        got = GatherRenderer(GpuContext()).run(pos, nrm, occ, settings, max_receivers=40, max_work=3000)
        want = gather_numpy(pos, nrm, occ, settings)
        print(float(np.abs(got.accessibility - want).max()), int((want < 0.9).sum()))
    """)
    worst, dark = map(float, got.split())
    from aov_addon.core.tolerance import TOL
    assert worst <= TOL.gl_vs_numpy and dark > 20


def _uv_room(path: Path) -> Path:
    """room.blend with a planar UV map on its floor, saved to ``path``."""
    bpy.ops.wm.open_mainfile(filepath=str(ROOM))
    me = bpy.data.objects["Floor"].data
    layer = me.uv_layers.new(name="UVMap")
    corner = np.array([loop.vertex_index for loop in me.loops])
    co = np.array([v.co[:] for v in me.vertices])[corner][:, :2]
    layer.uv.foreach_set("vector", ((co - co.min(0)) / (co.max(0) - co.min(0))).astype(np.float32).ravel())
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def read_image(path: Path) -> np.ndarray:
    """An EXR's pixels (h, w, 4) through Blender (this Python may lack OpenImageIO)."""
    image = bpy.data.images.load(str(path))
    try:
        px = np.empty(image.size[0] * image.size[1] * 4, dtype=np.float32)
        image.pixels.foreach_get(px)
        return px.reshape(image.size[1], image.size[0], 4)
    finally:
        bpy.data.images.remove(image)


def _attribute(path: Path, objects=tuple(MESHES.split(",")), name="AOV") -> np.ndarray:
    bpy.ops.wm.open_mainfile(filepath=str(path))
    out = []
    for obj in (bpy.data.objects[n] for n in objects):
        attr = obj.data.color_attributes[name]
        values = np.empty(len(attr.data) * 4, dtype=np.float32)
        attr.data.foreach_get("color", values)
        out.append(values.reshape(-1, 4)[:, 0])
    return np.concatenate(out)


def test_every_target_equals_the_moderngl_path(tmp_path):
    """Camera, vertex and texture bakes of the room on both paths, bit for bit: the gather is the
    same, and the camera pass ORs the union rule's masks with image atomics on both (the gpu path's
    depth clamp through the OpenGL library, its barrier a compute dispatch, its instances pulled
    from a texture); the camera's bent normals too (the masks read back layer by layer). The JSON
    says which path and which route ran. With AOV_GPU_ATOMICS=0 (a Blender without them) the gpu
    path's camera runs its receivers through the gather, equal to moderngl on that route."""
    scene = _uv_room(tmp_path / "room_uv.blend")
    reports, images, attributes = {}, {}, {}
    for device in ("gpu", "moderngl"):
        cam = tmp_path / f"cam_{device}.exr"
        tex = tmp_path / f"tex_{device}.exr"
        saved = tmp_path / f"vertex_{device}.blend"
        reports[device] = [_bake(scene, "--width", 160, "--height", 90, "--out", cam, "--bent-normals",
                                 device=device),
                           _bake(scene, "--target", "texture", "--objects", "Floor", "--size", 128,
                                 "--out", tex, device=device),
                           _bake(scene, "--target", "vertex", "--objects", MESHES, "--save", saved, device=device)]
        images[device] = (read_image(cam)[..., 0], read_image(tex)[..., 0],
                          read_image(tmp_path / f"cam_{device}_bent.exr"))
        attributes[device] = _attribute(saved)
    assert [r["gl_path"] for r in reports["gpu"]] == ["gpu"] * 3
    assert [r["gl_path"] for r in reports["moderngl"]] == ["moderngl"] * 3
    assert all("Blender gpu module" in r["gl_renderer"] for r in reports["gpu"])
    assert reports["gpu"][0]["union"]["path"] == reports["moderngl"][0]["union"]["path"] == "atomics"
    camera = np.abs(images["gpu"][0] - images["moderngl"][0])
    assert camera.max() <= claims.limit("gpu_path_camera")
    assert np.array_equal(images["gpu"][0], images["moderngl"][0])
    assert np.array_equal(images["gpu"][2], images["moderngl"][2])
    assert np.array_equal(images["gpu"][1], images["moderngl"][1])
    assert np.array_equal(attributes["gpu"], attributes["moderngl"])
    assert 0.3 < attributes["gpu"].mean() < 0.95      # a real bake, not all open
    assert 0.3 < images["gpu"][0][images["gpu"][0] > 0].mean() < 0.99
    # a gpu module without image atomics (a Vulkan backend, say): the camera's receivers go through
    # the gather, within the routes' float32 rounding of the atomics (bench/gl_paths.md)
    out = tmp_path / "cam_gather_gpu.exr"
    report = _bake(scene, "--width", 160, "--height", 90, "--out", out, device="gpu",
                   env={**os.environ, "AOV_GPU_ATOMICS": "0"})
    assert report["union"]["path"] == "gather"
    routes = np.abs(read_image(out)[..., 0] - images["moderngl"][0])
    assert 0.0 < routes.max() <= claims.limit("gpu_path_camera_gather") and routes.mean() < 1e-6


def test_without_moderngl_auto_runs_on_the_gpu_module(tmp_path):
    """The wheel-free install: moderngl does not import, --device auto bakes on Blender's gpu
    module and equals --device gpu bit for bit; --device moderngl says so in one line."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT / "tests" / "without_moderngl"),
                                                                     os.environ.get("PYTHONPATH")]))}
    auto = _bake(ROOM, "--width", 96, "--height", 54, "--out", tmp_path / "auto.exr", device="auto", env=env)
    gpu = _bake(ROOM, "--width", 96, "--height", 54, "--out", tmp_path / "gpu.exr", device="gpu")
    assert auto["gl_path"] == "gpu" and gpu["gl_path"] == "gpu"
    assert np.array_equal(read_image(tmp_path / "auto.exr"), read_image(tmp_path / "gpu.exr"))
    proc = subprocess.run([sys.executable, "-m", "aov_addon", "bake", str(ROOM), "--width", "8", "--height", "8",
                           "--out", str(tmp_path / "m.exr"), "--device", "moderngl", "--quiet"], cwd=ROOT,
                          capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 2 and not (tmp_path / "m.exr").exists()
    assert proc.stderr.strip().splitlines()[-1].startswith("aov: error: the moderngl path needs moderngl")


@pytest.mark.parametrize("compensation", ["union", "objects", "none"])
def test_twin_rule_on_the_gpu_module(compensation):
    """The camera pass through gpu_gl halves the pixels on coincident faces as moderngl does: the
    sums' third and fourth channels blend on the gpu module too (tests/test_camera_twins.py)."""
    got = _python(f"""
        import sys; sys.path.insert(0, "tests")
        import bpy, gpu
        gpu.init()
        from aov_addon.blender.gpu_gl import GpuContext
        from aov_addon.core.camera_pass import CameraPassRenderer
        from test_camera_twins import halving
        print(*halving(CameraPassRenderer(GpuContext()), {compensation!r}))
    """)
    pixels, worst = got.split()
    assert int(pixels) > 60 and float(worst) <= 1e-3, got


@pytest.mark.parametrize("compensation", ["objects", "none"])
def test_per_object_and_sum_camera_bakes_equal_the_moderngl_path(tmp_path, compensation):
    """The Per object and Sum rules' camera pass on the gpu module (its prisms under depth clamp,
    their front and back sums): auto runs it there and it equals the moderngl path bit for bit."""
    reports, images = {}, {}
    for device in ("auto", "moderngl"):
        out = tmp_path / f"{device}.exr"
        reports[device] = _bake(ROOM, "--width", 96, "--height", 54, "--out", out, "--compensation", compensation,
                                device=device)
        images[device] = read_image(out)[..., 0]
    assert reports["auto"]["gl_path"] == "gpu" and reports["moderngl"]["gl_path"] == "moderngl"
    assert np.abs(images["auto"] - images["moderngl"]).max() <= claims.limit("gpu_path_camera")
    assert np.array_equal(images["auto"], images["moderngl"])
    assert 0.3 < images["auto"][images["auto"] > 0].mean() < 0.99


def test_without_depth_clamp_the_per_object_camera_bake_is_refused_in_one_line(tmp_path):
    """Where the gpu module cannot draw the prisms under depth clamp (Vulkan, Metal: the one-pixel
    try says no), --device gpu refuses the Per object camera bake in one line and writes nothing;
    auto runs it on moderngl; the Union camera bake takes the gather route."""
    script = textwrap.dedent("""
        import sys
        import bpy
        from aov_addon.blender import gpu_gl
        gpu_gl._PROBED.append(False)
        from aov_addon import cli
        sys.exit(cli.main(sys.argv[1:]))
    """)

    def bake(*args):
        return subprocess.run([sys.executable, "-c", script, "bake", str(ROOM), "--width", "8", "--height", "8",
                               *map(str, args), "--quiet"], cwd=ROOT, capture_output=True, text=True, timeout=120)

    refused = bake("--out", tmp_path / "o.exr", "--device", "gpu", "--compensation", "objects")
    assert refused.returncode == 2 and not (tmp_path / "o.exr").exists()
    last = refused.stderr.strip().splitlines()[-1]
    assert last.startswith("aov: error: the 'objects' overlap rule's camera bake needs depth clamp"), last
    auto = bake("--out", tmp_path / "a.exr", "--device", "auto", "--compensation", "objects")
    union = bake("--out", tmp_path / "u.exr", "--device", "gpu")
    assert auto.returncode == 0 and union.returncode == 0, auto.stderr[-2000:] + union.stderr[-2000:]
    assert json.loads(auto.stdout.strip().splitlines()[-1])["gl_path"] == "moderngl"
    report = json.loads(union.stdout.strip().splitlines()[-1])
    assert report["gl_path"] == "gpu" and report["union"]["path"] == "gather"


def _sphere_scene(path: Path, overrides: str = "") -> Path:
    """A finely tessellated icosphere (edges about δ/9) on a plane, with a camera: levels of detail;
    overrides: Python lines run before saving (objects' own settings)."""
    _python(f"""
        import bpy, mathutils
        bpy.ops.wm.read_factory_settings(use_empty=True)
        scene = bpy.context.scene
        bpy.ops.mesh.primitive_plane_add(size=4.0)
        bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=4, radius=0.5, location=(0, 0, 0.52))
        bpy.ops.object.camera_add(location=(1.6, -1.3, 1.1))
        cam = bpy.context.object
        cam.rotation_euler = (mathutils.Vector((0, 0, 0.35)) - cam.location).to_track_quat('-Z', 'Y').to_euler()
        scene.camera = cam
        scene["aov_delta"] = 1.0
        scene.render.resolution_x, scene.render.resolution_y = 96, 54
        {overrides}
        bpy.ops.wm.save_as_mainfile(filepath={str(path)!r})
        print("ok")
    """)
    return path


def test_levels_of_detail_on_the_gpu_module(tmp_path):
    """--lod on both paths: the vertex bake bit for bit (the same gather with the same levels), the
    camera within the paths' claim; the JSON reports the levels' prisms."""
    scene = _sphere_scene(tmp_path / "sphere.blend")
    images, attributes, reports = {}, {}, {}
    for device in ("gpu", "moderngl"):
        cam = tmp_path / f"cam_{device}.exr"
        saved = tmp_path / f"vertex_{device}.blend"
        reports[device] = _bake(scene, "--lod", "--out", cam, device=device)
        _bake(scene, "--lod", "--target", "vertex", "--objects", "Plane,Icosphere", "--save", saved, device=device)
        images[device] = read_image(cam)[..., 0]
        attributes[device] = _attribute(saved, ("Plane", "Icosphere"))
    assert reports["gpu"]["lod"]["prisms_levels"] > 100
    assert np.abs(images["gpu"] - images["moderngl"]).max() <= claims.limit("gpu_path_camera")
    assert np.array_equal(attributes["gpu"], attributes["moderngl"])
    assert 0.3 < attributes["gpu"].mean() < 0.98


def test_objects_own_distance_and_falloff_on_the_gpu_module(tmp_path):
    """An object's aov_distance_scale and aov_falloff on both paths: the vertex bake bit for bit,
    the camera within the paths' claim, the JSON lists them."""
    scene = _sphere_scene(tmp_path / "own.blend", "bpy.data.objects['Icosphere']['aov_distance_scale'] = 1.7; "
                          "bpy.data.objects['Icosphere']['aov_falloff'] = 'STEP'")
    images, attributes, reports = {}, {}, {}
    for device in ("gpu", "moderngl"):
        cam = tmp_path / f"cam_{device}.exr"
        saved = tmp_path / f"vertex_{device}.blend"
        reports[device] = _bake(scene, "--out", cam, device=device)
        _bake(scene, "--target", "vertex", "--objects", "Icosphere", "--save", saved, device=device)
        images[device] = read_image(cam)[..., 0]
        attributes[device] = _attribute(saved, ("Icosphere",))
    assert reports["gpu"]["distance_scales"] == {"Icosphere": 1.7}
    assert reports["gpu"]["falloffs"] == {"Icosphere": "step"}
    assert np.abs(images["gpu"] - images["moderngl"]).max() <= claims.limit("gpu_path_camera")
    assert np.array_equal(attributes["gpu"], attributes["moderngl"])
    assert attributes["gpu"].min() < 0.9


def test_alpha_masked_occluders_on_the_gpu_module(tmp_path):
    """The leaf card of tests/alpha_scenes.py (an image's alpha) on both paths: the floor's texture
    bake bit for bit (the same gather with the same alpha tables), the camera (G-buffer seeing
    through the card) within the paths' claim; the JSON counts the masked triangles."""
    import alpha_scenes
    alpha_scenes.leaf_card()
    bpy.context.scene["aov_delta"] = alpha_scenes.AO_DISTANCE
    scene = tmp_path / "leaf.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(scene))
    images, reports = {}, {}
    for device in ("gpu", "moderngl"):
        cam, tex = tmp_path / f"cam_{device}.exr", tmp_path / f"tex_{device}.exr"
        reports[device] = _bake(scene, "--out", cam, device=device)
        _bake(scene, "--target", "texture", "--objects", "Floor", "--size", 64, "--out", tex, device=device)
        images[device] = (read_image(cam)[..., 0], read_image(tex)[..., 0])
    assert reports["gpu"]["alpha_masked_triangles"] == reports["moderngl"]["alpha_masked_triangles"] == 2
    assert np.abs(images["gpu"][0] - images["moderngl"][0]).max() <= claims.limit("gpu_path_camera")
    assert np.array_equal(images["gpu"][1], images["moderngl"][1])
    assert 0.5 < images["gpu"][1].mean() < 0.99     # the card's shadow, let through where it is clear
