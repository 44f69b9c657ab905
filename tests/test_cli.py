"""The ``python -m aov_addon bake`` contract: arguments, EXR layout, last-line JSON, clear errors."""
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import needs

import claims

from aov_addon.core.image_io import read_image

ROOT = Path(__file__).resolve().parents[1]
BOXES = ROOT / "sample_blends" / "boxes.blend"


def run_cli(*args):
    proc = subprocess.run([sys.executable, "-m", "aov_addon", *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    return proc


def make_blend(path, *, camera=True, mesh="box", nan_vertex=False):
    """A small .blend written by bpy in a child process (keeps this process's bpy state clean)."""
    script = f"""
import bpy, math
bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.render.resolution_x, scene.render.resolution_y = 40, 24
if {mesh!r} == "box":
    bpy.ops.mesh.primitive_plane_add(size=6)
    bpy.ops.mesh.primitive_cube_add(size=1, location=(0, 0, 0.5))
    if {nan_vertex!r}:
        bpy.context.object.data.vertices[0].co = (float('nan'), 0.0, 0.0)
elif {mesh!r} == "sphere":   # a finely tessellated sphere (edges about δ/12 at δ 1) on a plane
    bpy.ops.mesh.primitive_plane_add(size=6)
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=4, radius=0.7, location=(0, 0, 0.72))
elif {mesh!r} == "empty":
    me = bpy.data.meshes.new("empty")
    scene.collection.objects.link(bpy.data.objects.new("empty", me))
if {camera!r}:
    cam = bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam"))
    scene.collection.objects.link(cam)
    cam.location = (4, -4, 3)
    cam.rotation_euler = (math.radians(63), 0, math.radians(45))
    scene.camera = cam
bpy.ops.wm.save_as_mainfile(filepath={str(path)!r})
"""
    subprocess.run([sys.executable, "-c", script], check=True, capture_output=True, timeout=120)
    return path


@needs.bpy
def test_bake_camera_contract(tmp_path):
    out = tmp_path / "boxes.exr"
    proc = run_cli("bake", BOXES, "--target", "camera", "--delta", "1.0", "--falloff", "linear",
                   "--width", "64", "--height", "36", "--out", out, "--preview", tmp_path / "p.png")
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    for key in ("seconds", "triangles", "pixels", "gl_renderer"):
        assert key in report
    # the boxes and the floor are triangulated quads: each pair is one prism
    assert 0 < report["quad_prisms"] <= report["prisms"] < report["triangles"]
    assert report["pixels"] == 64 * 36 and report["triangles"] == 74
    # the union rule (default): its rays, how the masks were combined, and their GPU memory
    assert report["compensation"] == "union"
    assert report["union"] == {"rays": 256, "path": "atomics", "mask_bytes": 64 * 36 * 32, "bands": 1}
    assert report["gpu_bytes"] >= report["union"]["mask_bytes"] + 64 * 36 * 48
    img = read_image(out)
    assert img.shape == (36, 64, 4)
    assert np.array_equal(img[..., 0], img[..., 1]) and np.array_equal(img[..., 0], img[..., 2])
    assert set(np.unique(img[..., 3])) <= {0.0, 1.0}
    assert (img[..., 0][img[..., 3] == 0] == 1.0).all()          # no geometry: accessibility 1
    assert 0.0 <= img[..., 0].min() and img[..., 0].max() <= 1.0
    assert img[..., 0][img[..., 3] == 1].min() < 0.7               # contact shadows exist
    # the camera pass looks down on a floor: the top rows of the image are farther away, so the
    # floor fills the bottom rows (rows go top to bottom)
    assert img[-1, :, 3].mean() >= img[0, :, 3].mean()
    assert (tmp_path / "p.png").stat().st_size > 0


@needs.bpy
def test_sparse_sampling_is_close_to_every_pixel(tmp_path):
    """--sparse 2: a quarter of the pixels computed, the EXR at full size, within the upsampling's
    error of the full pass (measured: RMSE 0.020, mean |diff| 0.0044 on the boxes at 160×90)."""
    reports, images = {}, {}
    for k in (1, 2):
        out = tmp_path / f"s{k}.exr"
        proc = run_cli("bake", BOXES, "--delta", "1.0", "--falloff", "linear", "--width", "160",
                       "--height", "90", "--sparse", k, "--out", out)
        assert proc.returncode == 0, proc.stderr
        reports[k] = json.loads(proc.stdout.strip().splitlines()[-1])
        images[k] = read_image(out)
    assert reports[2]["sparse"] == 2 and reports[1]["sparse"] == 1
    assert images[2].shape == images[1].shape == (90, 160, 4)
    assert np.array_equal(images[2][..., 3], images[1][..., 3])
    covered = images[1][..., 3] == 1
    diff = images[2][..., 0][covered] - images[1][..., 0][covered]
    assert np.sqrt(np.mean(diff ** 2)) <= claims.limit("sparse.half") and np.abs(diff).mean() < 0.01
    assert np.abs(diff).max() > 0  # it is not the full pass


@needs.bpy
def test_scene_resolution_is_the_default(tmp_path):
    out = tmp_path / "a.exr"
    proc = run_cli("bake", BOXES, "--delta", "0.5", "--falloff", "step", "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert read_image(out).shape[:2] == (180, 320)


@pytest.mark.parametrize("args,needle", [
    (["--delta", "0"], "delta"),
    (["--delta", "-1"], "delta"),
    (["--delta", "nan"], "delta"),
    (["--delta", "inf"], "delta"),
    (["--delta", "1", "--width", "0", "--height", "10"], "resolution"),
    (["--delta", "1", "--width", "100000", "--height", "100000"], "resolution"),
    (["--delta", "1", "--width", "10"], "--height"),
    (["--delta", "1", "--falloff", "cubic"], "falloff"),
    (["--delta", "1", "--sparse", "0"], "sparse"),
    (["--delta", "1", "--sparse", "17"], "sparse"),
    (["--delta", "1", "--width", "8", "--height", "2", "--sparse", "5"], "sparse"),
])
def test_bad_arguments(tmp_path, args, needle):
    out = tmp_path / "x.exr"
    proc = run_cli("bake", BOXES, *args, "--out", out)
    assert proc.returncode != 0
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], proc.stderr
    assert not out.exists()


def test_unwritable_output_keeps_nothing(tmp_path):
    proc = run_cli("bake", BOXES, "--delta", "1", "--out", tmp_path / "missing" / "x.exr")
    assert proc.returncode != 0 and "does not exist" in proc.stderr
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    if os.access(ro, os.W_OK):  # root ignores permissions: use a path under /proc instead
        target = Path("/proc/aov-not-writable.exr")
    else:
        target = ro / "x.exr"
    proc = run_cli("bake", BOXES, "--delta", "1", "--out", target)
    assert proc.returncode != 0 and len(proc.stderr.strip().splitlines()) == 1
    assert not target.exists()


@needs.bpy
def test_existing_output_is_replaced_atomically(tmp_path):
    out = tmp_path / "x.exr"
    out.write_bytes(b"old")
    proc = run_cli("bake", BOXES, "--delta", "1", "--width", "16", "--height", "9", "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert read_image(out).shape == (9, 16, 4)
    assert [p.name for p in tmp_path.iterdir()] == ["x.exr"]  # no temporary left behind


@needs.bpy
def test_missing_scene_and_camera_and_meshes(tmp_path):
    proc = run_cli("bake", tmp_path / "nope.blend", "--delta", "1", "--out", tmp_path / "x.exr")
    assert proc.returncode != 0 and "not found" in proc.stderr
    nocam = make_blend(tmp_path / "nocam.blend", camera=False)
    proc = run_cli("bake", nocam, "--delta", "1", "--out", tmp_path / "x.exr")
    assert proc.returncode != 0 and "camera" in proc.stderr.splitlines()[-1]
    proc = run_cli("bake", BOXES, "--delta", "1", "--camera", "NoSuchCamera", "--out", tmp_path / "x.exr")
    assert proc.returncode != 0 and "NoSuchCamera" in proc.stderr
    empty = make_blend(tmp_path / "empty.blend", mesh="empty")
    proc = run_cli("bake", empty, "--delta", "1", "--out", tmp_path / "x.exr")
    assert proc.returncode != 0 and "no visible mesh" in proc.stderr
    nomesh = make_blend(tmp_path / "nomesh.blend", mesh="none")
    proc = run_cli("bake", nomesh, "--delta", "1", "--out", tmp_path / "x.exr")
    assert proc.returncode != 0 and "no visible mesh" in proc.stderr
    assert not (tmp_path / "x.exr").exists()


@needs.bpy
def test_nan_vertex_is_skipped_not_propagated(tmp_path):
    """Documented behaviour: triangles with a non-finite corner are left out (valid mask)."""
    bad = make_blend(tmp_path / "nan.blend", nan_vertex=True)
    good = make_blend(tmp_path / "good.blend")
    results = []
    for scene in (bad, good):
        out = tmp_path / (scene.stem + ".exr")
        proc = run_cli("bake", scene, "--delta", "1", "--out", out)
        assert proc.returncode == 0, proc.stderr
        results.append((read_image(out), json.loads(proc.stdout.splitlines()[-1])))
    (img_bad, rep_bad), (img_good, rep_good) = results
    assert np.isfinite(img_bad).all()
    assert rep_bad["triangles"] < rep_good["triangles"]
    assert math.isfinite(rep_bad["mean_accessibility"])
    # never a silent drop: the JSON and stderr say how many and where
    lost = rep_bad["dropped_triangles"]
    assert lost > 0 and rep_good["dropped_triangles"] == 0   # every triangle at the NaN vertex
    assert rep_bad["warnings"] == [f"{lost} triangles of 'Cube' have non-finite corners (a NaN or "
                                   "infinite vertex or transform) and are left out"]
    assert rep_good["warnings"] == []


@needs.bpy
def test_a_camera_scaled_to_zero_and_a_missing_library_are_said(tmp_path):
    """A camera scaled to 0 is refused with one line; a linked library that is missing is named
    in stderr and the JSON's warnings (its objects are empty placeholders, baked as nothing)."""
    lib, scene, zero = tmp_path / "lib.blend", tmp_path / "linking.blend", tmp_path / "zero.blend"
    script = f"""
import bpy
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.mesh.primitive_cube_add(size=1, location=(0, 0, 0.5))
bpy.context.object.name = "Linked"
bpy.ops.wm.save_as_mainfile(filepath={str(lib)!r})
bpy.ops.wm.open_mainfile(filepath={str(BOXES)!r})
with bpy.data.libraries.load({str(lib)!r}, link=True) as (src, dst):
    dst.objects = ["Linked"]
bpy.context.scene.collection.objects.link(bpy.data.objects["Linked"])
bpy.ops.wm.save_as_mainfile(filepath={str(scene)!r})
bpy.ops.wm.open_mainfile(filepath={str(BOXES)!r})
bpy.context.scene.camera.scale = (0.0, 0.0, 0.0)
bpy.ops.wm.save_as_mainfile(filepath={str(zero)!r})
"""
    subprocess.run([sys.executable, "-c", script], check=True, capture_output=True, timeout=120)
    lib.unlink()
    proc = run_cli("bake", scene, "--delta", "1", "--width", "32", "--height", "18", "--out", tmp_path / "a.exr")
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert any("lib.blend" in w and "is missing" in w for w in report["warnings"])
    assert "aov: warning: the linked library" in proc.stderr
    proc = run_cli("bake", zero, "--delta", "1", "--out", tmp_path / "b.exr")
    assert proc.returncode == 2 and "zero or non-finite scale" in proc.stderr
    assert not (tmp_path / "b.exr").exists()


@needs.bpy
def test_same_bits_in_two_processes(tmp_path):
    """Two processes, each with cold caches, bake the same bits: the camera pass (union rule and
    per object) and a UV texture of a plane under a cube; the files are the same bytes too (no
    time of writing in them), seconds apart."""
    scene = make_blend(tmp_path / "plane.blend")
    jobs = {"camera": [BOXES, "--width", "64", "--height", "36"],
            "objects": [BOXES, "--width", "64", "--height", "36", "--compensation", "objects",
                        "--falloff", "step"],
            "texture": [scene, "--target", "texture", "--objects", "Plane", "--size", "32", "--delta", "1.0"]}
    for name, args in jobs.items():
        images = []
        for run in ("a", "b"):
            out = tmp_path / f"{name}_{run}.exr"
            proc = run_cli("bake", *args, "--out", out)
            assert proc.returncode == 0, proc.stderr
            images.append(read_image(out))
            if run == "a":
                time.sleep(1.1)  # a time stamp would now differ
        assert images[0].dtype == np.float32 and (images[0][..., 0] < 0.95).any(), name
        assert images[0].tobytes() == images[1].tobytes(), name
        assert (tmp_path / f"{name}_a.exr").read_bytes() == (tmp_path / f"{name}_b.exr").read_bytes(), name



def _lod_modes(scene, tmp_path) -> dict:
    """{flags: (image, JSON)} of the camera bake of ``scene`` at δ 1 under the default --lod
    (auto), --lod alone and --lod off."""
    outs = {}
    for flag in ((), ("--lod",), ("--lod", "off")):
        out = tmp_path / f"lod{len(flag)}.exr"
        proc = run_cli("bake", scene, "--delta", "1.0", "--width", "64", "--height", "36", "--out", out,
                       "--quiet", *flag)
        assert proc.returncode == 0, proc.stderr
        outs[flag] = (read_image(out), json.loads(proc.stdout.strip().splitlines()[-1]))
    return outs


@needs.bpy
def test_lod_changes_nothing_without_small_triangles_and_reports_its_prisms(tmp_path):
    """--lod on the boxes (no triangle under δ/8): the same image bit for bit, and the JSON's lod
    says so (no level prisms); on a vertex bake it reports true. The default (auto) resolves to
    off there, as --lod off does, and the JSON says both the mode and what it resolved to."""
    outs = _lod_modes(BOXES, tmp_path)
    assert np.array_equal(outs[()][0], outs[("--lod",)][0])
    assert np.array_equal(outs[()][0], outs[("--lod", "off")][0])
    assert outs[()][1]["lod"] is False and outs[()][1]["lod_mode"] == "auto"
    assert outs[("--lod", "off")][1]["lod"] is False and outs[("--lod", "off")][1]["lod_mode"] == "off"
    assert outs[("--lod",)][1]["lod_mode"] == "on"
    assert outs[("--lod",)][1]["lod"]["prisms_levels"] == 0 and outs[("--lod",)][1]["lod"]["prisms_whole"] > 0
    proc = run_cli("bake", BOXES, "--target", "vertex", "--objects", "Floor", "--delta", "1.0", "--lod",
                   "--save", tmp_path / "v.blend", "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1])["lod"] is True
    proc = run_cli("bake", BOXES, "--delta", "1.0", "--lod", "--rule", "paper", "--out", tmp_path / "p.exr")
    assert proc.returncode == 2 and "levels of detail need the exact rule" in proc.stderr.strip().splitlines()[-1]
    assert not (tmp_path / "p.exr").exists()


@needs.bpy
def test_auto_levels_on_a_finely_tessellated_mesh(tmp_path):
    """The default (--lod auto) on a sphere of triangles under δ/8: the levels run, the same bits
    as --lod on, and the JSON says so; --lod off bakes without them."""
    scene = make_blend(tmp_path / "sphere.blend", mesh="sphere")
    outs = _lod_modes(scene, tmp_path)
    auto, on, off = outs[()], outs[("--lod",)], outs[("--lod", "off")]
    assert auto[1]["lod_mode"] == "auto" and auto[1]["lod"]["prisms_levels"] > 100
    assert np.array_equal(auto[0], on[0]) and auto[1]["lod"] == on[1]["lod"]
    assert off[1]["lod"] is False and not np.array_equal(auto[0], off[0])
    covered = off[0][..., 3] > 0.5
    assert (off[0][..., 0][covered] < 0.9).any()
    assert np.abs(auto[0][..., 0] - off[0][..., 0])[covered].max() < 0.1   # levels, not another scene


@needs.bpy
def test_distance_scale_stored_on_an_object(tmp_path):
    """An object's aov_distance_scale (the panel's Distance Scale) changes the bake, and the JSON
    lists it; every object at 2 with δ = 0.5 is the bake at δ = 1 bit for bit; a bad value is
    one line and writes nothing."""
    def with_scales(path, scales):
        script = (f"import bpy\nbpy.ops.wm.open_mainfile(filepath={str(BOXES)!r})\n"
                  + "".join(f"bpy.data.objects[{n!r}]['aov_distance_scale'] = {s!r}\n" for n, s in scales.items())
                  + f"bpy.ops.wm.save_as_mainfile(filepath={str(path)!r})\n")
        proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr
        return path

    import bpy
    bpy.ops.wm.open_mainfile(filepath=str(BOXES))
    meshes = [o.name for o in bpy.data.objects if o.type == "MESH"]
    everyone = with_scales(tmp_path / "all.blend", {n: 2.0 for n in meshes})
    one = with_scales(tmp_path / "one.blend", {meshes[-1]: 0.25})
    bad = with_scales(tmp_path / "bad.blend", {meshes[-1]: -1.0})
    outs = {}
    for name, scene, delta in (("all", everyone, "0.5"), ("plain", BOXES, "1.0"), ("one", one, "1.0")):
        out = tmp_path / f"{name}.exr"
        proc = run_cli("bake", scene, "--delta", delta, "--width", "64", "--height", "36", "--out", out, "--quiet")
        assert proc.returncode == 0, proc.stderr
        outs[name] = (read_image(out), json.loads(proc.stdout.strip().splitlines()[-1]))
    assert np.array_equal(outs["all"][0], outs["plain"][0])
    assert outs["one"][1]["distance_scales"] == {meshes[-1]: 0.25}
    assert "distance_scales" not in outs["plain"][1]
    assert np.abs(outs["one"][0] - outs["plain"][0]).max() > 0.02
    proc = run_cli("bake", bad, "--delta", "1.0", "--out", tmp_path / "bad.exr")
    assert proc.returncode != 0 and "aov_distance_scale is -1.0" in proc.stderr.strip().splitlines()[-1]
    assert not (tmp_path / "bad.exr").exists()


@needs.bpy
def test_falloff_stored_on_an_object(tmp_path):
    """aov_falloff 'STEP' on every object of a linear bake gives the step bake bit for bit, the
    JSON lists the overrides; a bad value is one line."""
    import bpy
    bpy.ops.wm.open_mainfile(filepath=str(BOXES))
    meshes = [o.name for o in bpy.data.objects if o.type == "MESH"]

    def with_falloff(path, value):
        script = (f"import bpy\nbpy.ops.wm.open_mainfile(filepath={str(BOXES)!r})\n"
                  + "".join(f"bpy.data.objects[{n!r}]['aov_falloff'] = {value!r}\n" for n in meshes)
                  + f"bpy.ops.wm.save_as_mainfile(filepath={str(path)!r})\n")
        proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr
        return path

    outs = {}
    for name, scene, falloff in (("override", with_falloff(tmp_path / "s.blend", "STEP"), "linear"),
                                 ("step", BOXES, "step")):
        out = tmp_path / f"{name}.exr"
        proc = run_cli("bake", scene, "--delta", "1.0", "--falloff", falloff, "--width", "64", "--height", "36",
                       "--out", out, "--quiet")
        assert proc.returncode == 0, proc.stderr
        outs[name] = (read_image(out), json.loads(proc.stdout.strip().splitlines()[-1]))
    assert np.array_equal(outs["override"][0], outs["step"][0])
    assert outs["override"][1]["falloffs"] == {n: "step" for n in meshes}
    proc = run_cli("bake", with_falloff(tmp_path / "bad.blend", "CUBIC"), "--delta", "1.0", "--out", tmp_path / "b.exr")
    assert proc.returncode != 0 and "aov_falloff is 'CUBIC'" in proc.stderr.strip().splitlines()[-1]
