"""Several distances in one image (``--delta 0.25,0.5,1,2``): channel i is, bit for bit, the bake at
the i-th δ alone (camera and texture targets); A stays the coverage for fewer than four; the JSON
and the EXR metadata name the distances; the vertex target and a fifth δ are refused."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import needs
from aov_addon.core.image_io import accessibility_rgba, packed_rgba, read_image

ROOT = Path(__file__).resolve().parents[1]
BOXES = ROOT / "sample_blends" / "boxes.blend"


def bake(*args):
    proc = subprocess.run([sys.executable, "-m", "aov_addon", "bake", *map(str, args), "--quiet"], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)
    return proc, (json.loads(proc.stdout.strip().splitlines()[-1]) if proc.returncode == 0 else None)


def test_the_packed_layout():
    rng = np.random.default_rng(1)
    accs = [rng.random((3, 5)).astype(np.float32) for _ in range(4)]
    coverage = rng.random((3, 5)) > 0.3
    assert np.array_equal(packed_rgba(accs[:1], coverage), accessibility_rgba(accs[0], coverage))
    two = packed_rgba(accs[:2], coverage)
    single = [accessibility_rgba(a, coverage)[..., 0] for a in accs]
    assert np.array_equal(two[..., 0], single[0]) and np.array_equal(two[..., 1], single[1])
    assert (two[..., 2] == 1).all() and np.array_equal(two[..., 3], coverage.astype(np.float32))
    four = packed_rgba(accs, coverage)
    assert all(np.array_equal(four[..., i], single[i]) for i in range(4))
    with pytest.raises(ValueError):
        packed_rgba(accs + accs[:1], coverage)


@needs.bpy
@pytest.mark.parametrize("deltas", [(0.25, 0.5, 1.0, 2.0), (0.5, 1.5)])
def test_camera_channels_are_the_single_bakes(tmp_path, deltas):
    size = ["--width", 64, "--height", 36]
    proc, report = bake(BOXES, "--delta", ",".join(map(str, deltas)), *size, "--out", tmp_path / "p.exr")
    assert proc.returncode == 0, proc.stderr
    packed = read_image(tmp_path / "p.exr")
    assert report["deltas"] == list(deltas) and report["channels"] == "RGBA"[:len(deltas)]
    for i, delta in enumerate(deltas):
        proc, single = bake(BOXES, "--delta", delta, *size, "--out", tmp_path / f"s{i}.exr")
        image = read_image(tmp_path / f"s{i}.exr")
        assert packed[..., i].tobytes() == image[..., 0].tobytes(), delta
        assert report["mean_accessibility_per_delta"][i] == single["mean_accessibility"]
        if len(deltas) < 4:
            assert np.array_equal(packed[..., 3], image[..., 3])
    assert (packed[..., len(deltas):3] == 1).all()
    import OpenImageIO as oiio
    spec = oiio.ImageInput.open(str(tmp_path / "p.exr")).spec()
    assert spec.getattribute("aov:deltas") == ",".join(f"{d:g}" for d in deltas)


@needs.bpy
def test_texture_channels_are_the_single_bakes(tmp_path):
    from test_cli import make_blend
    scene = make_blend(tmp_path / "plane.blend")
    base = [scene, "--target", "texture", "--objects", "Plane", "--size", 32]
    proc, report = bake(*base, "--delta", "0.5,1", "--out", tmp_path / "p.exr")
    assert proc.returncode == 0, proc.stderr
    packed = read_image(tmp_path / "p.exr")
    for i, delta in enumerate((0.5, 1.0)):
        assert bake(*base, "--delta", delta, "--out", tmp_path / f"s{i}.exr")[0].returncode == 0
        single = read_image(tmp_path / f"s{i}.exr")
        assert packed[..., i].tobytes() == single[..., 0].tobytes()
        assert np.array_equal(packed[..., 3], single[..., 3]) and (single[..., 0] < 0.99).any()
    assert report["deltas"] == [0.5, 1.0]


@needs.bpy
def test_what_does_not_pack_says_so(tmp_path):
    proc, _ = bake(BOXES, "--target", "vertex", "--objects", "Floor", "--delta", "0.5,1", "--save", tmp_path / "v.blend")
    assert proc.returncode == 2 and "not --target vertex" in proc.stderr and not (tmp_path / "v.blend").exists()
    proc, _ = bake(BOXES, "--delta", "0.1,0.2,0.3,0.4,0.5", "--out", tmp_path / "a.exr")
    assert proc.returncode == 2 and "one to four distances" in proc.stderr
    proc, _ = bake(BOXES, "--delta", "0.5,-1", "--out", tmp_path / "a.exr")
    assert proc.returncode == 2 and "delta" in proc.stderr.lower() and not (tmp_path / "a.exr").exists()
