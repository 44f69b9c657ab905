"""``bake --check-cycles SPP``: Cycles AO of the bake's own view at SPP samples, compared. Checked
against the committed two-seed reference of the same view (tests/references/cycles_boxes.npz,
made with far more samples): the check's Cycles image is that view up to its own noise, which it
measures right; its noise-removed RMSE is the README's; the error map is AOV − Cycles exactly."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import claims
import needs
from aov_addon.core.image_io import read_image

ROOT = Path(__file__).resolve().parents[1]
BOXES = ROOT / "sample_blends" / "boxes.blend"
REFERENCE = ROOT / "tests" / "references" / "cycles_boxes.npz"
LIMITS = claims.group("check_cycles")


def bake(*args):
    return subprocess.run([sys.executable, "-m", "aov_addon", "bake", str(BOXES), "--quiet", *map(str, args)],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)


def rms(x) -> float:
    return float(np.sqrt(np.mean(np.square(x, dtype=np.float64))))


@needs.bpy
@pytest.mark.parametrize("falloff", ["step", "linear"])
def test_the_check_is_the_reference_view_up_to_its_noise(tmp_path, falloff):
    ref = np.load(REFERENCE)
    proc = bake("--falloff", falloff, "--width", 320, "--height", 180, "--out", tmp_path / "a.exr",
                "--check-cycles", 128)
    assert proc.returncode == 0, proc.stderr
    check = json.loads(proc.stdout.strip().splitlines()[-1])["check_cycles"]
    print(falloff, check)
    error_map, aov = read_image(check["error_map"]), read_image(tmp_path / "a.exr")
    mask = error_map[..., 3] > 0.5
    assert mask.sum() == check["pixels"] and check["pixels"] >= 0.99 * (ref["coverage"] > 0.5).sum()
    # the error map: R = AOV − Cycles, G = Cycles, B = AOV, on the compared pixels
    assert np.array_equal(error_map[..., 2][mask], aov[..., 0][mask])
    assert np.abs(error_map[..., 0] - (error_map[..., 2] - error_map[..., 1]))[mask].max() <= 1e-6
    # Cycles' image is the reference's view: their difference is the two renders' noise, as measured
    truth = 0.5 * (ref[f"{falloff}_a"].astype(np.float64) + ref[f"{falloff}_b"])
    ref_noise = np.sqrt(np.mean((ref[f"{falloff}_a"] - ref[f"{falloff}_b"])[mask] ** 2.0) / 4)
    predicted = np.hypot(check["reference_noise_rmse"] / np.sqrt(2), ref_noise)
    assert 0.8 <= rms((error_map[..., 1] - truth)[mask]) / predicted <= 1.25
    # AOV's error with Cycles' noise taken out is the README's (tests/test_cycles_camera.py's)
    assert check["rmse"] <= LIMITS[f"boxes.{falloff}.rmse"]
    assert abs(check["bias"]) <= LIMITS[f"boxes.{falloff}.bias"]
    assert check["rmse_raw"] > check["rmse"] and check["cycles_seconds"] > 0 and check["samples"] == 128


@needs.bpy
def test_the_check_says_what_it_cannot_do(tmp_path):
    for args, needle in [(["--target", "vertex", "--objects", "Floor", "--save", tmp_path / "x.blend",
                           "--check-cycles", 16, "--error-map", tmp_path / "e.exr"], "numbers only"),
                         (["--out", tmp_path / "a.exr", "--error-map", tmp_path / "e.exr"], "goes with --check-cycles"),
                         (["--out", tmp_path / "a.exr", "--check-cycles", 1], "at least 2 samples"),
                         (["--out", tmp_path / "a.exr", "--check-cycles", 8, "--error-map", tmp_path / "a.exr"],
                          "different files"),
                         (["--out", tmp_path / "a.exr", "--check-cycles", 8, "--error-map", tmp_path / "e.png"],
                          "--error-map")]:
        size = [] if "vertex" in args else ["--width", 32, "--height", 18]
        proc = bake("--delta", 1.0, *size, *args)
        assert proc.returncode == 2 and needle in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert not (tmp_path / "a.exr").exists() and not (tmp_path / "e.exr").exists()


SLAB = """
import bpy, sys
bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
bpy.ops.mesh.primitive_grid_add(x_subdivisions=6, y_subdivisions=6, size=2.0)
bpy.context.object.name = "Floor"
bpy.ops.mesh.primitive_plane_add(size=40.0, location=(0, 0, 1.0))
bpy.context.object.name = "Ceiling"
bpy.ops.wm.save_as_mainfile(filepath=sys.argv[-1])
"""


@needs.bpy
@pytest.mark.parametrize("target", ["vertex", "texture"])
def test_the_bake_targets_check_against_cycles_own_bake(tmp_path, target):
    """A floor under a wide ceiling 1 above it, δ = 2, step: Cycles' AO bake there is h²/D² = 1/4
    (tests/test_cycles_semantics.py), so is AOV's; the check measures them equal up to its noise,
    and (texture) writes the error map as AOV − Cycles."""
    scene = tmp_path / "slab.blend"
    subprocess.run([sys.executable, "-c", SLAB, str(scene)], check=True, capture_output=True, cwd=ROOT)
    common = ["--target", target, "--objects", "Floor", "--delta", 2.0, "--falloff", "step", "--check-cycles", 256]
    out = ["--save", tmp_path / "v.blend"] if target == "vertex" else ["--size", 16, "--out", tmp_path / "t.exr"]
    proc = subprocess.run([sys.executable, "-m", "aov_addon", "bake", str(scene), "--quiet", *map(str, common + out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    check = report["check_cycles"]
    print(target, check)
    assert check["pixels"] == (49 if target == "vertex" else report["covered_texels"])
    assert check["rmse"] <= 0.01 and abs(check["bias"]) <= 0.01 and check["reference_noise_rmse"] > 0
    assert abs(report["mean_accessibility"] - 0.25) <= 0.005
    if target == "texture":
        error_map, aov = read_image(check["error_map"]), read_image(tmp_path / "t.exr")
        mask = error_map[..., 3] > 0.5
        assert np.array_equal(error_map[..., 2][mask], aov[..., 0][mask])
        assert abs(float(error_map[..., 1][mask].mean()) - 0.25) <= 0.01
