"""Intensity and contrast (core/grading.py) against their formula in float64, the identity bit for
bit, their limits, and the command line's graded bakes against the ungraded ones."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import needs
from aov_addon.core.grading import check_grading, grade
from aov_addon.core.settings import SettingsError

ROOT = Path(__file__).resolve().parents[1]
BOXES = ROOT / "sample_blends" / "boxes.blend"


def test_grade_is_its_formula_and_the_identity_keeps_the_bits():
    rng = np.random.default_rng(4)
    a = rng.random(10000).astype(np.float32)
    a[:3] = [0.0, 1.0, 0.5]
    assert grade(a) is a
    for intensity, contrast in ((2.0, 1.0), (0.5, 1.0), (1.0, 2.2), (3.0, 0.4), (0.0, 5.0)):
        want = (1.0 - np.minimum(1.0, intensity * (1.0 - a.astype(np.float64)))) ** contrast
        got = grade(a, intensity, contrast)
        assert got.dtype == np.float32 and np.abs(got - want).max() <= 1e-7
        assert got[1] == 1.0          # open stays open
        assert (got >= 0).all() and (got <= 1).all() and np.isfinite(got).all()


@pytest.mark.parametrize("intensity,contrast", [(-1, 1), (1, 0), (float("nan"), 1), (1, float("inf")), (17, 1)])
def test_grading_out_of_range_is_refused(intensity, contrast):
    with pytest.raises(SettingsError):
        check_grading(intensity, contrast)


def _bake(tmp_path, name, *args):
    out = tmp_path / f"{name}.exr"
    proc = subprocess.run([sys.executable, "-m", "aov_addon", "bake", str(BOXES), "--delta", "1.0", "--width", "48",
                           "--height", "27", "--out", str(out), "--quiet", *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    from aov_addon.core.image_io import read_image
    return json.loads(proc.stdout.strip().splitlines()[-1]), read_image(out)


@needs.bpy
def test_the_command_line_writes_the_graded_bake(tmp_path):
    """--intensity 2 --contrast 1.5 writes grade() of the plain bake; the JSON's numbers stay the
    plain bake's, with the grading named; a bad value is one line."""
    plain_report, plain = _bake(tmp_path, "plain")
    graded_report, graded = _bake(tmp_path, "graded", "--intensity", 2, "--contrast", 1.5)
    want = grade(plain[..., 0], 2.0, 1.5)
    assert np.abs(graded[..., 0] - want).max() <= 1e-7 and np.array_equal(graded[..., 3], plain[..., 3])
    assert (graded[..., 0] < plain[..., 0] - 0.05).sum() > 50   # really darker
    assert graded_report["grading"] == {"intensity": 2.0, "contrast": 1.5} and "grading" not in plain_report
    assert graded_report["mean_accessibility"] == plain_report["mean_accessibility"]
    proc = subprocess.run([sys.executable, "-m", "aov_addon", "bake", str(BOXES), "--out", str(tmp_path / "x.exr"),
                           "--contrast", "0"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "contrast must be 0.05 to 16" in proc.stderr and not (tmp_path / "x.exr").exists()
