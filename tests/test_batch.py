"""Batches of the bake command: several .blend files and --frames, numbered as Blender numbers frames."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import needs

from aov_addon import batch

try:  # bpy 5.x has no OpenImageIO on PyPI's side: read files with Blender's bundled copy
    import OpenImageIO  # noqa: F401
except ImportError:
    __import__("bpy").utils.expose_bundled_modules()
from aov_addon.core.image_io import read_image

ROOT = Path(__file__).resolve().parents[1]
BOXES = ROOT / "sample_blends" / "boxes.blend"
ROOM = ROOT / "sample_blends" / "room.blend"


@pytest.mark.parametrize("text,frames", [("1-3", [1, 2, 3]), ("7", [7]), ("-2-1", [-2, -1, 0, 1]),
                                         ("10:11", [10, 11]), (None, None),
                                         # Flamenco's chunks
                                         ("1,2", [1, 2]), ("5", [5]), ("3-8,13", [3, 4, 5, 6, 7, 8, 13]),
                                         # Open Job Description's range expressions
                                         ("5-5", [5]), ("1-3,5,7-20:2", [1, 2, 3, 5, 7, 9, 11, 13, 15, 17, 19]),
                                         (" 2 - 4 , 3", [2, 3, 4]), ("-3--1", [-3, -2, -1])])
def test_parse_frames(text, frames):
    assert batch.parse_frames(text) == frames


@pytest.mark.parametrize("text", ["3-1", "a-b", "1-", "1.5", "1,,2", "1-5:0", "1-5:-1", "", "0-200000"])
def test_parse_frames_rejects(text):
    with pytest.raises(batch.BatchError, match="frames"):
        batch.parse_frames(text)


@pytest.mark.parametrize("path,frame,expected", [
    ("out/shot_####.exr", 1, "out/shot_0001.exr"),
    ("out/shot_##.exr", 123, "out/shot_123.exr"),
    ("out/#/a_###_v.exr", 5, "out/#/a_005_v.exr"),       # the file name's last run only
    ("out/shot.exr", 12, "out/shot_0012.exr"),
    ("out/shot.exr", -1, "out/shot_-001.exr"),
])
def test_frame_path(path, frame, expected):
    assert batch.frame_path(path, frame) == expected


def args(scene=("a.blend",), frames=None, **paths):
    from aov_addon.core.options import CameraTarget
    return list(scene), frames, CameraTarget(**{"out": "o.exr", **paths})


def test_expand_several_files(tmp_path):
    jobs = batch.expand(*args(scene=["x/a.blend", "y/b.blend"], out=str(tmp_path) + "/", frames="1-2",
                              preview=str(tmp_path / "{name}_####.png")))
    assert [(j.scene, j.frame, j.target.out.name, j.target.preview.name) for j in jobs] == [
        ("x/a.blend", 1, "a_0001.exr", "a_0001.png"), ("x/a.blend", 2, "a_0002.exr", "a_0002.png"),
        ("y/b.blend", 1, "b_0001.exr", "b_0001.png"), ("y/b.blend", 2, "b_0002.exr", "b_0002.png")]


def test_expand_refuses_shared_outputs():
    with pytest.raises(batch.BatchError, match="names one file"):
        batch.expand(*args(scene=["a.blend", "b.blend"]))
    with pytest.raises(batch.BatchError, match="both write"):
        batch.expand(*args(scene=["x/a.blend", "y/a.blend"], out="{name}.exr"))


def make_animated(path):
    """A box that moves over a floor: frame 1 touches it, frame 3 floats 2 m above."""
    script = f"""
import bpy, math
bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.render.resolution_x, scene.render.resolution_y = 32, 24
scene["aov_delta"] = 0.5
bpy.ops.mesh.primitive_plane_add(size=6)
bpy.ops.mesh.primitive_cube_add(size=1, location=(0, 0, 0.5))
cube = bpy.context.object
cube.keyframe_insert("location", frame=1)
cube.location.z = 2.5
cube.keyframe_insert("location", frame=3)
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
def test_frames_and_several_files_in_one_call(tmp_path):
    anim = make_animated(tmp_path / "anim.blend")
    out = tmp_path / "out"
    out.mkdir()
    proc = subprocess.run([sys.executable, "-m", "aov_addon", "bake", str(anim), str(BOXES),
                           "--frames", "1-3", "--width", "32", "--height", "24", "--delta", "0.5",
                           "--out", str(out / "{name}.####.exr")],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    lines = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]
    summary = lines[-1]
    assert len(summary["bakes"]) == 6 and lines[:-1] == summary["bakes"]
    assert [(Path(b["scene"]).name, b["frame"]) for b in summary["bakes"]] == [
        ("anim.blend", 1), ("anim.blend", 2), ("anim.blend", 3),
        ("boxes.blend", 1), ("boxes.blend", 2), ("boxes.blend", 3)]
    assert summary["triangles"] == sum(b["triangles"] for b in summary["bakes"])
    assert sorted(p.name for p in out.iterdir()) == [
        "anim.0001.exr", "anim.0002.exr", "anim.0003.exr", "boxes.0001.exr", "boxes.0002.exr",
        "boxes.0003.exr"]
    first, last = read_image(out / "anim.0001.exr"), read_image(out / "anim.0003.exr")
    assert first[..., 0].min() < 0.8 and not np.array_equal(first, last)   # the box moved away
    assert np.array_equal(read_image(out / "boxes.0001.exr"), read_image(out / "boxes.0003.exr"))


def test_batch_checks_every_file_before_baking(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "aov_addon", "bake", str(BOXES), str(tmp_path / "missing.blend"),
                           "--delta", "1", "--out", str(tmp_path)], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 2 and "missing.blend" in proc.stderr
    assert list(tmp_path.iterdir()) == []
