"""End to end in real Blenders: Debian trixie's Blender 4.3 (Python 3.13) and Debian sid's 5.2
(Python 3.14), each in a chroot (scripts/blender_root.sh, cached in /var/cache/aov-blender-root
and …-root-sid), run `-b` and, under Xvfb, with its full UI on Mesa's llvmpipe.

* the extension zip, built by scripts/build_extension.sh for this Blender's Python line, installs
  with `blender --command extension install-file --enable`;
* `blender -b SCENE.blend -c aov bake …` gives what the pip bpy's `python -m aov_addon bake` gives
  (max difference ≤ 1e-4: the chroot's Mesa is newer), and `blender -c aov --help` documents it;
* in the GUI each bake operator runs with INVOKE_DEFAULT (modal, progress), one is cancelled with
  Esc and leaves nothing, no Python error is printed, and the panel's screenshot is written to the
  test's artifacts (and to docs/panel.png with AOV_UPDATE_DOCS=1).

Marked ``e2e``: the fast suite runs first (pytest -m "not e2e"), then this one (pytest -m e2e).
Needs root (debootstrap, chroot, mounts); skipped without it.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import claims

import needs

from aov_addon.core.image_io import read_image

pytestmark = pytest.mark.e2e

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "sample_blends"
# inside the repository (bound at the same path in the chroot); one per run, as runs may overlap
WORK = ROOT / "build" / "e2e" / f"run-{os.getpid()}"
HOME = f"/tmp/aov-e2e-home-{os.getpid()}"   # the chroot's HOME for this run (fresh preferences)
TOLERANCE = claims.limit("e2e.pip_bpy")
# Blender's own harmless lines (the .blend files are from 4.5, a newer Blender than 4.3)
HARMLESS = re.compile(r"File written by newer Blender binary|could not get a list of mounted|"
                      r"^Color management: |^Read blend:|ALSA|^Warning: Unable to open|XDG_RUNTIME_DIR|"
                      r"^Writing: |^Info: ")
PYTHON_ERROR = re.compile(r"Traceback \(most recent call last\)|^Error|^[A-Za-z]*Error: |Exception", re.M)


# Debian's Blenders: trixie's 4.3 on Python 3.13, sid's 5.2 on Python 3.14 (a distribution build
# on the system's Python, with its own zip); the module's tests run once in each, one after the other
SUITES = ("trixie", "sid")
_suite = {"name": SUITES[0]}


def in_root(*args, env=None, timeout=600, check=True, background=False):
    cmd = ["bash", str(ROOT / "scripts" / "in_blender_root.sh"), *map(str, args)]
    full_env = {**os.environ, "AOV_HOME": HOME, "AOV_BLENDER_SUITE": _suite["name"], **(env or {})}
    if background:
        return subprocess.Popen(cmd, cwd=ROOT, env=full_env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True)
    proc = subprocess.run(cmd, cwd=ROOT, env=full_env, capture_output=True, text=True, timeout=timeout)
    if check:
        assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc


def python_errors(text: str) -> list[str]:
    lines = [line for line in text.splitlines() if not HARMLESS.search(line)]
    return [line for line in lines if PYTHON_ERROR.search(line)]


@pytest.fixture(scope="module", params=SUITES)
def blender_root(request):
    needs.need(os.geteuid() == 0, "root, for the end-to-end suite (debootstrap, chroot, mounts)")
    _suite["name"] = request.param
    proc = subprocess.run(["bash", str(ROOT / "scripts" / "blender_root.sh")], capture_output=True,
                          text=True, timeout=3000, env={**os.environ, "AOV_BLENDER_SUITE": request.param})
    assert proc.returncode == 0, proc.stderr[-4000:]
    return Path(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def installed(blender_root):
    """The zip of this Blender's Python line, installed and enabled in a fresh HOME."""
    shutil.rmtree(WORK, ignore_errors=True)
    WORK.mkdir(parents=True)
    home = blender_root / HOME.lstrip("/")
    shutil.rmtree(home, ignore_errors=True)
    home.mkdir(parents=True)
    version = in_root("python3", "-c", "import sys; print('%d.%d' % sys.version_info[:2])").stdout.strip()
    build = subprocess.run(["bash", str(ROOT / "scripts" / "build_extension.sh"), "--python", version,
                            "--blender-min", "4.2.0", "--out", str(WORK)], cwd=ROOT,
                           capture_output=True, text=True, timeout=900)
    assert build.returncode == 0, build.stderr[-4000:]
    zip_path = Path(build.stdout.strip().splitlines()[-1])
    proc = in_root("blender", "-b", "--command", "extension", "install-file", "--enable",
                   "-r", "user_default", zip_path)
    assert "Installed" in proc.stdout + proc.stderr
    yield zip_path
    shutil.rmtree(WORK, ignore_errors=True)
    shutil.rmtree(home, ignore_errors=True)


def pip_bake(out, scene, *args):
    proc = subprocess.run([sys.executable, "-m", "aov_addon", "bake", str(scene), *map(str, args),
                           "--out", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


CAMERA_CASES = [("boxes.blend", ["--delta", "1.0", "--falloff", "linear", "--width", "96", "--height", "54"]),
                ("room.blend", ["--falloff", "step", "--width", "80", "--height", "45"])]


@pytest.mark.parametrize("scene,args", CAMERA_CASES)
def test_blender_command_line_matches_pip_bpy(installed, scene, args):
    out_blender = WORK / f"blender_{scene}.exr"
    proc = in_root("blender", "-b", SAMPLES / scene, "-c", "aov", "bake", *args, "--out", out_blender)
    assert not python_errors(proc.stdout + proc.stderr), proc.stdout + proc.stderr
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    reference = pip_bake(WORK / f"pip_{scene}.exr", SAMPLES / scene, *args)
    for key in ("triangles", "pixels", "width", "height", "delta", "prisms", "covered_pixels"):
        assert report[key] == reference[key], key
    got, expected = read_image(out_blender), read_image(WORK / f"pip_{scene}.exr")
    assert got.shape == expected.shape
    assert np.array_equal(got[..., 3], expected[..., 3])
    assert np.abs(got - expected).max() <= TOLERANCE


UV_SCENE = """
import bpy, math, sys
bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.render.resolution_x, scene.render.resolution_y = 48, 32
scene["aov_delta"] = 1.0
bpy.ops.mesh.primitive_plane_add(size=6)
bpy.context.object.name = "Floor"
bpy.ops.mesh.primitive_cube_add(size=1, location=(0, 0, 0.5))
bpy.context.object.name = "Box"
cam = bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam"))
scene.collection.objects.link(cam)
cam.location = (4, -4, 3)
cam.rotation_euler = (math.radians(63), 0, math.radians(45))
scene.camera = cam
bpy.ops.wm.save_as_mainfile(filepath=sys.argv[-1])
"""

DUMP_ATTRIBUTE = """
import bpy, sys, numpy as np
out = {}
for i, path in enumerate(sys.argv[sys.argv.index("--") + 1:-1]):
    bpy.ops.wm.open_mainfile(filepath=path)
    for obj in bpy.data.objects:
        if obj.type == "MESH":
            attr = obj.data.color_attributes["AOV"]
            v = np.empty(len(attr.data) * 4, dtype=np.float32)
            attr.data.foreach_get("color", v)
            out[f"{i}_{obj.name}"] = v
np.savez(sys.argv[-1], **out)
"""


def test_blender_command_line_vertex_and_texture_match_pip_bpy(installed):
    scene = WORK / "uv_scene.blend"
    subprocess.run([sys.executable, "-c", UV_SCENE, str(scene)], check=True, capture_output=True, timeout=300)
    common = ["--delta", "1.0", "--falloff", "linear"]
    # texture
    tex_args = ["--target", "texture", "--objects", "Box", "--size", "32", *common]
    proc = in_root("blender", "-b", scene, "-c", "aov", "bake", *tex_args, "--out", WORK / "blender_tex.exr")
    assert not python_errors(proc.stdout + proc.stderr), proc.stdout + proc.stderr
    pip_bake(WORK / "pip_tex.exr", scene, *tex_args)
    got, expected = read_image(WORK / "blender_tex.exr"), read_image(WORK / "pip_tex.exr")
    assert got.shape == expected.shape and np.abs(got - expected).max() <= TOLERANCE
    # vertex colours, saved to new .blend files
    vert_args = ["--target", "vertex", "--objects", "Floor,Box", *common]
    for who, out in (("blender", WORK / "blender_vertex.blend"), ("pip", WORK / "pip_vertex.blend")):
        if who == "blender":
            proc = in_root("blender", "-b", scene, "-c", "aov", "bake", *vert_args, "--save", out)
            assert not python_errors(proc.stdout + proc.stderr), proc.stdout + proc.stderr
        else:
            proc = subprocess.run([sys.executable, "-m", "aov_addon", "bake", str(scene), *vert_args,
                                   "--save", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=600)
            assert proc.returncode == 0, proc.stderr
    dump = WORK / "vertex.npz"
    subprocess.run([sys.executable, "-c", DUMP_ATTRIBUTE, "--", str(WORK / "blender_vertex.blend"),
                    str(WORK / "pip_vertex.blend"), str(dump)], check=True, capture_output=True, timeout=300)
    values = np.load(dump)
    for name in ("Floor", "Box"):
        a, b = values[f"0_{name}"], values[f"1_{name}"]
        assert a.shape == b.shape and np.abs(a - b).max() <= TOLERANCE, name


LEAF_SCENE = """
import sys
sys.path.insert(0, sys.argv[-2])
import bpy, alpha_scenes
alpha_scenes.leaf_card()
bpy.context.scene["aov_delta"] = alpha_scenes.AO_DISTANCE
bpy.ops.wm.save_as_mainfile(filepath=sys.argv[-1])
"""


def test_blender_command_line_bakes_alpha_masked_occluders(installed):
    """The leaf card (an Image Texture's alpha on the card's Principled Alpha, tests/alpha_scenes.py)
    read from the material by this Blender: the camera and the floor's texture bake equal the pip
    bpy's, and the JSON counts the card's two masked triangles."""
    scene = WORK / "leaf.blend"
    subprocess.run([sys.executable, "-c", LEAF_SCENE, str(ROOT / "tests"), str(scene)], check=True,
                   capture_output=True, timeout=300)
    for args, name in ((["--width", "48", "--height", "48"], "cam"),
                       (["--target", "texture", "--objects", "Floor", "--size", "32"], "tex")):
        proc = in_root("blender", "-b", scene, "-c", "aov", "bake", *args, "--out", WORK / f"blender_leaf_{name}.exr")
        assert not python_errors(proc.stdout + proc.stderr), proc.stdout + proc.stderr
        report = json.loads(proc.stdout.strip().splitlines()[-1])
        reference = pip_bake(WORK / f"pip_leaf_{name}.exr", scene, *args)
        assert report["alpha_masked_triangles"] == reference["alpha_masked_triangles"] == 2
        got, expected = read_image(WORK / f"blender_leaf_{name}.exr"), read_image(WORK / f"pip_leaf_{name}.exr")
        assert got.shape == expected.shape and np.abs(got - expected).max() <= TOLERANCE, name


def test_blender_command_line_frames_and_batches(installed):
    out = WORK / "batch"
    out.mkdir(exist_ok=True)
    proc = in_root("blender", "-b", "-c", "aov", "bake", SAMPLES / "boxes.blend", SAMPLES / "room.blend",
                   "--frames", "1-2", "--width", "32", "--height", "18", "--out", f"{out}/{{name}}_##.exr")
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert len(summary["bakes"]) == 4
    assert sorted(p.name for p in out.iterdir()) == ["boxes_01.exr", "boxes_02.exr", "room_01.exr", "room_02.exr"]


def test_blender_command_help(installed):
    proc = in_root("blender", "-c", "aov", "--help")
    assert "bake" in proc.stdout
    proc = in_root("blender", "-c", "aov", "bake", "--help")
    for option in ("--frames", "--delta", "--falloff", "--out"):
        assert option in proc.stdout


def test_blender_command_errors_are_one_line(installed):
    proc = in_root("blender", "-b", SAMPLES / "boxes.blend", "-c", "aov", "bake", "--delta", "-1",
                   "--out", WORK / "bad.exr", check=False)
    assert proc.returncode != 0
    assert "aov: error: delta must be a finite distance" in proc.stderr
    assert not (WORK / "bad.exr").exists()


def xwd_to_rgb(data: bytes) -> np.ndarray:
    """(H, W, 3) uint8 from an `xwd -root` dump (ZPixmap, 24/32 bits per pixel)."""
    header = np.frombuffer(data[:100], dtype=">u4")
    header_size, _version, pixmap_format, _depth, width, height = header[:6]
    byte_order, bits_per_pixel, bytes_per_line = header[7], header[11], header[12]
    masks = header[14:17]
    ncolors = header[19]
    assert pixmap_format == 2 and bits_per_pixel == 32, "expected a 32-bit ZPixmap"
    start = int(header_size) + 12 * int(ncolors)
    rows = np.frombuffer(data[start:start + int(height) * int(bytes_per_line)], dtype=np.uint8)
    rows = rows.reshape(int(height), int(bytes_per_line))[:, :int(width) * 4]
    words = rows.view("<u4" if byte_order == 0 else ">u4").reshape(int(height), int(width))
    channels = []
    for mask in masks:
        shift = (int(mask) & -int(mask)).bit_length() - 1
        channels.append(((words & int(mask)) >> shift).astype(np.uint8))
    return np.stack(channels, axis=-1)


def start_xvfb():
    """(process, display) of an Xvfb 1600×900 screen on a free display number."""
    read_fd, write_fd = os.pipe()
    xvfb = subprocess.Popen(["Xvfb", "-displayfd", str(write_fd), "-screen", "0", "1600x900x24",
                             "-nolisten", "tcp"], pass_fds=(write_fd,),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write_fd)
    with os.fdopen(read_fd) as pipe:
        return xvfb, ":" + pipe.readline().strip()


def run_gui_driver(gui_dir: Path, env=None) -> tuple:
    """(the driver's report, Blender's output, the screenshot's xwd process) of
    tests/e2e_gui_driver.py in this Blender's UI under Xvfb."""
    xvfb, display = start_xvfb()
    shutil.rmtree(gui_dir, ignore_errors=True)
    gui_dir.mkdir(parents=True)
    blender = None
    try:
        blender = in_root("blender", "--enable-event-simulate", "-p", "0", "0", "1600", "900",
                          SAMPLES / "boxes.blend", "--python", ROOT / "tests" / "e2e_gui_driver.py", "--",
                          gui_dir, env={"DISPLAY": display, **(env or {})}, background=True)
        deadline = time.time() + 900
        while not (gui_dir / "gui.json").exists():
            assert blender.poll() is None, blender.stdout.read()
            assert time.time() < deadline, "the GUI driver did not report"
            time.sleep(0.5)
        time.sleep(1.5)  # a redraw after the last bake
        shot = subprocess.run(["xwd", "-root", "-silent", "-display", display], capture_output=True, timeout=60)
        (gui_dir / "shot.done").write_text("")
        output, _ = blender.communicate(timeout=120)
    finally:
        if blender is not None and blender.poll() is None:
            blender.kill()
        xvfb.terminate()
        xvfb.wait(30)
    return json.loads((gui_dir / "gui.json").read_text()), output, shot


def test_gui_modal_bakes_cancel_and_screenshot(installed):
    from aov_addon.core import image_io

    gui_dir = WORK / "gui"
    report, output, shot = run_gui_driver(gui_dir)
    assert report["errors"] == [], "\n".join(report["errors"]) + output[-6000:]
    assert report["camera_backend"] == "gpu"  # --device auto in the UI: Blender's gpu module
    assert not python_errors(output), output
    steps = {s["label"]: s for s in report["steps"]}
    assert steps["camera"]["invoke"] == ["RUNNING_MODAL"] and steps["cancel"]["invoke"] == ["RUNNING_MODAL"]
    assert "seconds" in steps["cancel"]  # checked in the driver: no image, no running bake

    # the modal camera bake equals the pip bpy's command line bake of the same settings
    reference = WORK / "pip_gui_camera.exr"
    pip_bake(reference, SAMPLES / "boxes.blend", "--delta", "1.0", "--falloff", "linear",
             "--width", "64", "--height", "36")
    gui = np.load(gui_dir / "gui_camera.npy")
    assert np.abs(gui - read_image(reference)).max() <= TOLERANCE
    # the panel's Bent Normals: the image equals the pip bpy's --bent-normals (its other GL path)
    pip_bake(WORK / "pip_gui.exr", SAMPLES / "boxes.blend", "--delta", "1.0", "--falloff", "linear",
             "--width", "64", "--height", "36", "--bent-normals")
    bent, want = np.load(gui_dir / "gui_camera_bent.npy"), read_image(WORK / "pip_gui_bent.exr")
    covered = want[..., 3] > 0.5
    assert np.array_equal(bent[..., 3] > 0.5, covered)
    cosine = np.clip(np.sum(bent[covered, :3] * want[covered, :3], axis=1), -1.0, 1.0)
    assert np.degrees(np.arccos(cosine)).max() <= claims.limit("bent.paths_degrees")
    # the object panel's Distance Scale and Falloff and the scene's Levels of Detail, clicked in
    # the UI: the pip bpy's bake of the same custom properties with --lod
    own = WORK / "own.blend"
    script = (f"import bpy\nbpy.ops.wm.open_mainfile(filepath={str(SAMPLES / 'boxes.blend')!r})\n"
              "o = bpy.data.objects['BoxLarge']\no['aov_distance_scale'] = 1.6\no['aov_falloff'] = 'STEP'\n"
              f"bpy.ops.wm.save_as_mainfile(filepath={str(own)!r})\n")
    subprocess.run([sys.executable, "-c", script], check=True, capture_output=True, timeout=120)
    pip_bake(WORK / "pip_gui_own.exr", own, "--delta", "1.0", "--falloff", "linear", "--width", "64",
             "--height", "36", "--lod")
    gui_own = np.load(gui_dir / "gui_own.npy")
    assert np.abs(gui_own - read_image(WORK / "pip_gui_own.exr")).max() <= TOLERANCE
    assert np.abs(gui_own - gui).max() > 0.02   # the settings changed the bake

    assert shot.returncode == 0, shot.stderr
    rgb = xwd_to_rgb(shot.stdout)
    assert rgb.std() > 5, "the screenshot is blank"
    rgba = np.concatenate([rgb.astype(np.float32) / 255, np.ones(rgb.shape[:2] + (1,), np.float32)], axis=-1)
    image_io.write_png(gui_dir / "panel.png", rgba)
    if os.environ.get("AOV_UPDATE_DOCS"):  # the README's screenshot, refreshed only when asked
        docs = ROOT / "docs"
        docs.mkdir(exist_ok=True)
        shutil.copyfile(gui_dir / "panel.png", docs / "panel.png")


GPU_HOME = HOME + "-gpu"  # the wheel-free zip's own preferences and extensions


def test_the_wheel_free_zip_bakes_on_blenders_gpu_module(installed, blender_root):
    """sid's Blender 5.2 (gpu.init() in background): the wheel-free zip installs, each target's
    `-b -c aov bake` runs on Blender's gpu module (gl_path), on its OpenGL and its Vulkan backend
    (lavapipe), and equals the pip bpy's moderngl bake, and the UI's modal bakes run there too, and
    its viewport preview of the Union rule (the camera pass on the gpu module). trixie's 4.3 (no gpu.init()): --device gpu says why in
    one line and writes nothing."""
    if _suite["name"] == "trixie":
        proc = in_root("blender", "-b", SAMPLES / "boxes.blend", "-c", "aov", "bake", "--device", "gpu",
                       "--width", "8", "--height", "8", "--out", WORK / "gpu.exr", check=False)
        assert proc.returncode == 2 and not (WORK / "gpu.exr").exists()
        assert "aov: error: --device gpu cannot run here: Blender 4.3" in proc.stderr.strip().splitlines()[-1]
        return
    home = blender_root / GPU_HOME.lstrip("/")
    shutil.rmtree(home, ignore_errors=True)
    home.mkdir(parents=True)
    env = {"AOV_HOME": GPU_HOME}
    try:
        build = subprocess.run(["bash", str(ROOT / "scripts" / "build_extension.sh"), "--python", "none",
                                "--blender-min", "5.2.0", "--out", str(WORK)], cwd=ROOT,
                               capture_output=True, text=True, timeout=900)
        assert build.returncode == 0, build.stderr[-4000:]
        zip_path = Path(build.stdout.strip().splitlines()[-1])
        proc = in_root("blender", "-b", "--command", "extension", "install-file", "--enable",
                       "-r", "user_default", zip_path, env=env)
        assert "Installed" in proc.stdout + proc.stderr
        scene = WORK / "uv_scene_gpu.blend"
        subprocess.run([sys.executable, "-c", UV_SCENE, str(scene)], check=True, capture_output=True, timeout=300)
        for name, args in (("camera", ["--delta", "1.0", "--width", "48", "--height", "32"]),
                           ("texture", ["--delta", "1.0", "--target", "texture", "--objects", "Box", "--size", "32"])):
            pip_bake(WORK / f"pip_gpu_{name}.exr", scene, *args)
            expected = read_image(WORK / f"pip_gpu_{name}.exr")
            images, routes = {}, {}
            # Blender's GPU backends (Vulkan: Mesa's lavapipe); the camera's union route is image
            # atomics on OpenGL, the gather on Vulkan, so OpenGL also runs the gather to compare
            runs = [("opengl", {}), ("vulkan", {})] + ([("opengl_gather", {"AOV_GPU_ATOMICS": "0"})]
                                                       if name == "camera" else [])
            for run, extra in runs:
                backend = run.split("_")[0]
                out = WORK / f"gpu_{name}_{run}.exr"
                proc = in_root("blender", "-b", "--gpu-backend", backend, scene, "-c", "aov", "bake", *args,
                               "--out", out, env={**env, **extra})
                assert not python_errors(proc.stdout + proc.stderr), proc.stdout + proc.stderr
                report = json.loads(proc.stdout.strip().splitlines()[-1])
                assert report["gl_path"] == "gpu" and f"(Blender gpu module, {backend.upper()})" in report["gl_renderer"]
                routes[run] = report.get("union", {}).get("path")
                images[run] = got = read_image(out)
                assert got.shape == expected.shape and np.abs(got - expected).max() <= TOLERANCE, (name, run)
            if name == "camera":
                assert routes == {"opengl": "atomics", "vulkan": "gather", "opengl_gather": "gather"}, routes
            same = images.get("opengl_gather", images["opengl"])
            assert np.abs(images["vulkan"] - same).max() <= claims.limit("gpu_path_vulkan"), name
        vert_args = ["--delta", "1.0", "--target", "vertex", "--objects", "Floor,Box"]
        for backend in ("opengl", "vulkan"):
            proc = in_root("blender", "-b", "--gpu-backend", backend, scene, "-c", "aov", "bake", *vert_args,
                           "--save", WORK / f"gpu_vertex_{backend}.blend", env=env)
            assert json.loads(proc.stdout.strip().splitlines()[-1])["gl_path"] == "gpu"
        subprocess.run([sys.executable, "-m", "aov_addon", "bake", str(scene), *vert_args, "--save",
                        str(WORK / "pip_gpu_vertex.blend")], cwd=ROOT, check=True, capture_output=True, timeout=600)
        dump = WORK / "gpu_vertex.npz"
        subprocess.run([sys.executable, "-c", DUMP_ATTRIBUTE, "--", *(str(WORK / f"{who}_vertex{tail}.blend")
                        for who, tail in (("gpu", "_opengl"), ("gpu", "_vulkan"), ("pip_gpu", ""))), str(dump)],
                       check=True, capture_output=True, timeout=300)
        values = np.load(dump)
        for name in ("Floor", "Box"):
            gl, vk, pip = (values[f"{i}_{name}"] for i in range(3))
            assert np.abs(gl - pip).max() <= TOLERANCE and np.abs(vk - gl).max() <= claims.limit("gpu_path_vulkan")
        # the UI: the modal bakes on the gpu module (steps on the main thread between redraws)
        gui, output, _shot = run_gui_driver(WORK / "gui_gpu", env=env)
        assert gui["errors"] == [], "\n".join(gui["errors"]) + output[-6000:]
        assert not python_errors(output), output
        assert gui["camera_backend"] == "gpu"
        steps = {s["label"]: s for s in gui["steps"]}
        assert steps["cancel"]["invoke"] == ["RUNNING_MODAL"] and "seconds" in steps["cancel"]
        # the Union preview without moderngl: the camera pass on the gpu module, in the viewport
        xvfb, display = start_xvfb()
        try:
            proc = in_root("blender", "-p", "0", "0", "1600", "900", SAMPLES / "boxes.blend", "--python",
                           ROOT / "tests" / "e2e_wheel_free_preview_driver.py", "--", WORK / "preview.json",
                           env={**env, "DISPLAY": display}, timeout=600, check=False)
        finally:
            xvfb.terminate()
            xvfb.wait(30)
        assert not python_errors(proc.stdout + proc.stderr), proc.stdout + proc.stderr
        preview = json.loads((WORK / "preview.json").read_text())
        assert preview["results"] >= 1 and preview["last_path"] == "gpu-gather" and not preview["last_error"], preview
        reference = WORK / "pip_gui_camera_gpu.exr"
        pip_bake(reference, SAMPLES / "boxes.blend", "--delta", "1.0", "--falloff", "linear",
                 "--width", "64", "--height", "36")
        assert np.abs(np.load(WORK / "gui_gpu" / "gui_camera.npy") - read_image(reference)).max() <= TOLERANCE
    finally:
        shutil.rmtree(home, ignore_errors=True)


def test_every_python_line_has_a_validated_zip(tmp_path):
    """scripts/build_extension.sh with no arguments: the 3.11, 3.13 and 3.14 zips and the wheel-free
    one, each validated
    by Blender's `extension validate`, with wheels of its own Python for every platform it lists
    (3.14 lists no macOS x86_64: moderngl has no cp314 wheel there)."""
    import zipfile
    build = subprocess.run(["bash", str(ROOT / "scripts" / "build_extension.sh"), "--out", str(tmp_path)],
                           cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert build.returncode == 0, build.stderr[-4000:]
    zips = [Path(line) for line in build.stdout.split()]
    assert [z.name.rsplit("-", 1)[-1] for z in zips] == ["python3.11.zip", "python3.13.zip", "python3.14.zip",
                                                         "gpu.zip"]
    with zipfile.ZipFile(zips.pop()) as archive:  # the wheel-free one: every platform, Blender 5.2+
        manifest = archive.read("blender_manifest.toml").decode()
        assert not [n for n in archive.namelist() if n.endswith(".whl")]
    assert "platforms" not in manifest and "wheels" not in manifest
    assert 'blender_version_min = "5.2.0"' in manifest
    tags = {"linux-x64": "x86_64", "windows-x64": "win_amd64", "macos-arm64": "arm64", "macos-x64": "macosx_10"}
    for z in zips:
        with zipfile.ZipFile(z) as archive:
            manifest = archive.read("blender_manifest.toml").decode()
            wheels = [n for n in archive.namelist() if n.endswith(".whl")]
        platforms = re.findall(r'"([a-z]+-[a-z0-9]+)"', re.search(r"platforms = \[(.*)\]", manifest).group(1))
        cp = "cp" + z.stem.rsplit("python", 1)[1].replace(".", "")
        assert all(f"-{cp}-" in w for w in wheels), (z.name, wheels)
        for platform in platforms:
            names = [w for w in wheels if tags[platform] in w]
            assert {w.split("/")[-1].split("-")[0] for w in names} == {"moderngl", "glcontext"}, (z.name, platform)
        assert ("macos-x64" in platforms) == (cp != "cp314"), (z.name, platforms)


def test_the_openjd_job_runs_with_blender(installed):
    """farm/openjd/aov_bake with BakeCommand blender: each task is `blender -b SCENE -c aov bake`
    in this Blender (the extension installed), the last step `blender -b -c aov collect`; the
    images equal the pip bpy's python-command run of the same job."""
    wrapper = WORK / "blender.sh"   # the Blender executable the job names: this chroot's
    # from the repository (bound in the chroot at the same path), not the session's own folder
    wrapper.write_text(f"#!/bin/sh\ncd {ROOT} && AOV_HOME={HOME} AOV_BLENDER_SUITE={_suite['name']} "
                       f"exec bash {ROOT / 'scripts' / 'in_blender_root.sh'} blender \"$@\"\n")
    wrapper.chmod(0o755)
    template = ROOT / "farm" / "openjd" / "aov_bake" / "template.yaml"
    outs = {}
    for command in ("blender", "python"):
        out = WORK / f"farm_{command}"
        params = {"Scenes": json.dumps([str(SAMPLES / "boxes.blend")]), "Frames": "1-3", "ChunkSize": "2",
                  "OutDir": str(out), "Width": "48", "Height": "27", "Delta": "1.0", "BakeCommand": command,
                  "Blender": str(wrapper), "Python": sys.executable, "AddonPath": str(ROOT)}
        proc = subprocess.run([str(Path(sys.executable).parent / "openjd"), "run", str(template), "--step", "Collect",
                               "--run-dependencies", *[a for k, v in params.items() for a in ("-p", f"{k}={v}")]],
                              cwd=ROOT, capture_output=True, text=True, timeout=900)
        assert proc.returncode == 0, proc.stdout[-4000:]
        assert json.loads((out / "manifest.json").read_text())["bakes"][2]["frame"] == 3
        outs[command] = {p.name: read_image(p) for p in sorted(out.glob("*.exr"))}
    assert sorted(outs["blender"]) == ["boxes_0001.exr", "boxes_0002.exr", "boxes_0003.exr"] == sorted(outs["python"])
    for name, image in outs["blender"].items():
        assert np.abs(image - outs["python"][name]).max() <= TOLERANCE, name


def test_check_against_cycles_in_this_blender(installed):
    """`-c aov bake --check-cycles`: this Blender renders Cycles AO of the view and compares, where
    it can read Cycles' multilayer EXR (OpenImageIO in its Python); where it cannot (a distribution
    build without it), one clear line after the bake, which is kept."""
    out = WORK / "check.exr"
    proc = in_root("blender", "-b", SAMPLES / "boxes.blend", "-c", "aov", "bake", "--delta", "1.0", "--falloff", "step",
                   "--width", "48", "--height", "27", "--out", out, "--check-cycles", "32", "--quiet", check=False)
    has_oiio = in_root("blender", "-b", "--python-expr",
                       "import sys, bpy\ntry:\n    bpy.utils.expose_bundled_modules()\nexcept AttributeError:\n    pass\n"
                       "try:\n    import OpenImageIO\nexcept ImportError:\n    sys.exit(3)\n", check=False).returncode == 0
    if has_oiio:
        assert proc.returncode == 0, proc.stdout + proc.stderr
        check = json.loads(proc.stdout.strip().splitlines()[-1])["check_cycles"]
        assert check["samples"] == 32 and check["rmse"] <= 0.02 and Path(check["error_map"]).is_file()
    else:
        assert proc.returncode == 1 and "needs OpenImageIO" in proc.stderr, proc.stdout + proc.stderr
        assert out.is_file()
