"""Outputs (issue 12, files): the permissions any tool gives them, nothing left half-written or
beside them, never an input overwritten, one rule for every output name, and SIGINT/SIGTERM ending
a bake with one line and nothing left behind."""
import os
import shutil
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

import needs

from aov_addon.core import files

ROOT = Path(__file__).resolve().parents[1]
BOXES = ROOT / "sample_blends" / "boxes.blend"


def cli(*args, umask=None, **kw):
    def child():
        if umask is not None:
            os.umask(umask)
    return subprocess.run([sys.executable, "-m", "aov_addon", *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300, preexec_fn=child, **kw)


def mode(path):
    return stat.S_IMODE(os.stat(path).st_mode)


def leftovers(folder):
    return sorted(p.name for p in Path(folder).iterdir() if p.name.startswith(".aov-"))


@needs.bpy
def test_outputs_honour_the_umask_and_keep_an_existing_files_mode(tmp_path):
    """New outputs get 0666 less the umask (mkstemp's 0600 used to survive the rename); an output
    that replaces a file keeps that file's mode; a saved .blend leaves no .blend1 beside it."""
    out, png, saved = tmp_path / "a.exr", tmp_path / "a.png", tmp_path / "saved.blend"
    proc = cli("bake", BOXES, "--target", "camera", "--width", "32", "--height", "18", "--out", out,
               "--preview", png, umask=0o022)
    assert proc.returncode == 0, proc.stderr
    assert mode(out) == 0o644 and mode(png) == 0o644
    os.chmod(out, 0o640)
    assert cli("bake", BOXES, "--target", "camera", "--width", "32", "--height", "18", "--out", out,
               umask=0o077).returncode == 0
    assert mode(out) == 0o640
    proc = cli("bake", BOXES, "--target", "vertex", "--objects", "BoxBase", "--save", saved, umask=0o002)
    assert proc.returncode == 0, proc.stderr
    assert mode(saved) == 0o664
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.exr", "a.png", "saved.blend"]


@pytest.mark.parametrize("name,why", [("o", "give a .exr"), ("o.txt", "give a .exr"), ("x.jpg", "give a .exr")])
def test_output_names_are_checked_before_the_bake(tmp_path, name, why):
    for target in (["--target", "camera"], ["--target", "texture", "--objects", "Floor", "--uv", "UVMap",
                                            "--size", "8"]):
        proc = cli("bake", BOXES, *target, "--out", tmp_path / name)
        assert proc.returncode == 2 and why in proc.stderr and str(tmp_path / name) in proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1 and ".aov-" not in proc.stderr
    proc = cli("bake", BOXES, "--target", "camera", "--out", tmp_path / "a.exr", "--preview", tmp_path / "p.exr")
    assert proc.returncode == 2 and "--preview" in proc.stderr and ".png" in proc.stderr
    assert not any(tmp_path.iterdir())


def test_a_device_is_not_an_output(tmp_path):
    needs.need(os.path.exists("/dev/full"), "/dev/full")
    proc = cli("bake", BOXES, "--target", "camera", "--out", "/dev/full")
    assert proc.returncode == 2 and "/dev/full" in proc.stderr and "not a regular file" in proc.stderr


def test_an_output_is_never_the_scene(tmp_path):
    """A scene whose name looks like an image: --out or --preview naming it is refused, the scene
    is left bit for bit."""
    scene = tmp_path / "scene.png"
    shutil.copy(BOXES, scene)
    before = scene.read_bytes()
    proc = cli("bake", scene, "--target", "camera", "--out", tmp_path / "a.exr", "--preview", scene)
    assert proc.returncode == 2 and "is the scene being baked" in proc.stderr
    scene2 = tmp_path / "scene.exr"
    shutil.copy(BOXES, scene2)
    proc = cli("bake", scene2, "--target", "camera", "--out", scene2)
    assert proc.returncode == 2 and "is the scene being baked" in proc.stderr
    assert scene.read_bytes() == before and scene2.read_bytes() == before


@needs.bpy
@pytest.mark.parametrize("signum,code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_ends_the_bake_with_one_line_and_nothing_left(tmp_path, signum, code):
    out = tmp_path / "big.exr"
    proc = subprocess.Popen([sys.executable, "-m", "aov_addon", "bake", str(BOXES), "--target", "camera",
                             "--width", "4096", "--height", "2304", "--out", str(out)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(3.0)
    proc.send_signal(signum)
    _stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == code, stderr
    *progress, last = stderr.strip().splitlines()
    assert last == f"aov: interrupted by {signal.Signals(signum).name}; nothing was written"
    assert all(line.startswith("aov: boxes.blend: ") and "left" in line for line in progress), progress
    assert list(tmp_path.iterdir()) == []


def test_replacing_leaves_nothing_when_the_write_stops(tmp_path):
    target = tmp_path / "x.exr"
    target.write_bytes(b"old")

    class Stop(BaseException):
        pass

    with pytest.raises(Stop):
        with files.replacing(target) as tmp:
            Path(tmp).write_bytes(b"half")
            assert files.remove_partial() == 1 and not Path(tmp).exists()   # what a signal handler does
            raise Stop()
    assert target.read_bytes() == b"old" and leftovers(tmp_path) == []
    with files.replacing(target) as tmp:
        Path(tmp).write_bytes(b"new")
    assert target.read_bytes() == b"new" and leftovers(tmp_path) == []


@needs.bpy
def test_messages_say_what_to_change(tmp_path):
    """A folder as the scene, a non-numeric aov_delta, empty names, a supersample of 0, an object
    that is not a camera, a name with a comma: one line each that names the user's input."""
    proc = cli("bake", tmp_path, "--target", "camera", "--out", tmp_path / "a.exr")
    assert proc.returncode == 2 and "is a folder; give the .blend file" in proc.stderr
    for flag, value, target in (("--attribute", "", "vertex"), ("--image", " ", "texture"),
                                ("--supersample", "0", "texture")):
        proc = cli("bake", BOXES, "--target", target, "--objects", "Floor", flag, value)
        assert proc.returncode == 2 and flag in proc.stderr, proc.stderr
    proc = cli("bake", BOXES, "--target", "camera", "--camera", "BoxBase", "--out", tmp_path / "a.exr")
    assert proc.returncode == 2 and "'BoxBase' is a mesh object, not a camera" in proc.stderr
    assert "camera_object" not in proc.stderr
    proc = cli("bake", BOXES, "--target", "camera", "--width", "4", "--height", "2", "--sparse", "8",
               "--out", tmp_path / "a.exr")
    assert proc.returncode == 2 and "use --sparse 4 or less" in proc.stderr
    scene = tmp_path / "odd.blend"
    script = f"""
import bpy
bpy.ops.wm.open_mainfile(filepath={str(BOXES)!r})
bpy.context.scene["aov_delta"] = "abc"
bpy.data.objects["BoxBase"].name = "Box,Base"
bpy.ops.wm.save_as_mainfile(filepath={str(scene)!r})
"""
    subprocess.run([sys.executable, "-c", script], check=True, capture_output=True, timeout=120)
    proc = cli("bake", scene, "--target", "camera", "--out", tmp_path / "a.exr")
    assert proc.returncode == 2 and "aov_delta property is 'abc', not a distance" in proc.stderr
    proc = cli("bake", scene, "--target", "vertex", "--delta", "1", "--objects", r"Box\,Base", "--objects", "Floor",
               "--save", tmp_path / "out.blend")
    assert proc.returncode == 0, proc.stderr
    assert '"objects": ["Box,Base", "Floor"]' in proc.stdout


@needs.bpy
def test_a_full_disk_says_so(tmp_path):
    needs.need(os.geteuid() == 0, "root, to mount a tiny tmpfs")
    full = tmp_path / "full"
    full.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(full)]).returncode == 0
    needs.need(mounted, "a tmpfs mount")
    try:
        proc = cli("bake", BOXES, "--target", "vertex", "--objects", "Floor", "--save", full / "out.blend")
        assert proc.returncode != 0
        assert proc.stderr.strip().splitlines()[-1].startswith(f"aov: error: cannot save {full / 'out.blend'}")
        assert "Success" not in proc.stderr and leftovers(full) == []
    finally:
        subprocess.run(["umount", str(full)])
