"""The committed Cycles references say how they were made: each records the Cycles settings that
make it a reference (CPU, adaptive sampling and denoising off, no time limit, fixed seed), its two
seeds' noise is that of plain sampling (a denoised pair would agree far better than 1/√N of its
pilot predicts), and tests/references/README.md lists their current samples and timings."""
import json
import re
from pathlib import Path

import numpy as np
import pytest

REFS = Path(__file__).resolve().parent / "references"
CAMERA = sorted(REFS.glob("cycles_[!b]*.npz"))
BAKES = sorted(REFS.glob("cycles_bake_*.npz"))


def info(path):
    with np.load(path, allow_pickle=False) as z:
        return json.loads(str(z["meta"] if "meta" in z.files else z["info_json"]))


@pytest.mark.parametrize("path", CAMERA + BAKES, ids=lambda p: p.stem)
def test_the_settings_of_a_reference_are_recorded(path):
    settings = info(path)["cycles_settings"]
    assert settings["device"] == "CPU" and settings["use_adaptive_sampling"] is False
    assert settings["use_denoising"] is False and settings["use_animated_seed"] is False
    assert settings["time_limit"] == 0.0
    if path in CAMERA:
        assert settings["use_sample_subset"] is False and settings["sample_offset"] == 0


@pytest.mark.parametrize("path", CAMERA, ids=lambda p: p.stem)
def test_the_noise_is_that_of_plain_sampling(path):
    """noise ∝ N^-½ from the pilot (Cycles' QMC does a little better, ≈ N^-0.6), never the several
    times less a denoiser leaves."""
    meta = info(path)
    for falloff in ("step", "linear"):
        per = "" if falloff == "step" else "_per_distance"
        predicted = meta[f"pilot_{falloff}_noise"] * np.sqrt(meta[f"pilot_{falloff}_samples"] / meta[f"samples_{falloff}{per}"])
        assert 0.6 * predicted <= meta[f"noise_{falloff}"] <= 1.1 * predicted, (falloff, meta[f"noise_{falloff}"], predicted)
        assert meta[f"noise_{falloff}"] < 0.006             # the references' requirement


def test_the_readme_lists_the_current_files():
    text = (REFS / "README.md").read_text(encoding="utf-8")
    for path in CAMERA:
        meta = info(path)
        row = re.search(rf"^\| {meta['scene']} \|.*$", text, re.M)
        assert row, f"{path.name} is not in tests/references/README.md"
        cells = [c.strip() for c in row.group(0).strip("|").split("|")]
        assert cells[2] == str(meta["samples_step"]) and cells[3] == f"{meta['noise_step']:.4f}", cells
        assert cells[4] == f"{meta['samples_linear_per_distance']} × 16", cells
        assert cells[6] == f"{meta['seconds_step']:.0f} s / {meta['seconds_linear']:.0f} s", cells
