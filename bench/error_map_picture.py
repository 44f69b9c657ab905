"""The picture of a Check against Cycles for the docs: `bake --check-cycles` of room.blend, its
error map drawn red where AOV is darker than Cycles and blue where lighter (±0.05 full scale), beside
the bake and Cycles' image.

    .venv/bin/python bench/error_map_picture.py   (writes docs/check_cycles.png)
"""
from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from aov_addon.core.image_io import read_image, write_png  # noqa: E402

SCALE = 0.05


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "room.exr"
        proc = subprocess.run([sys.executable, "-m", "aov_addon", "bake", str(ROOT / "sample_blends" / "room.blend"),
                               "--falloff", "step", "--width", "320", "--height", "180", "--out", str(out),
                               "--check-cycles", "256", "--quiet"], cwd=ROOT, capture_output=True, text=True, check=True)
        check = json.loads(proc.stdout.strip().splitlines()[-1])["check_cycles"]
        error = read_image(check["error_map"])
    diff, cycles, aov, mask = error[..., 0], error[..., 1], error[..., 2], error[..., 3] > 0.5
    t = np.clip(diff / SCALE, -1, 1)
    heat = np.ones(diff.shape + (3,), np.float32)
    heat[..., 1] = heat[..., 2] = np.where(t < 0, 1 + t, 1)      # darker than Cycles: red
    heat[..., 0] = np.minimum(heat[..., 0], np.where(t > 0, 1 - t, 1))
    heat[..., 1] = np.minimum(heat[..., 1], np.where(t > 0, 1 - t, 1))  # lighter: blue
    heat[~mask] = 0.5
    grey = lambda v: np.repeat(np.where(mask, v, 0.5)[..., None], 3, axis=-1)  # noqa: E731
    row = np.concatenate([grey(aov), grey(cycles), heat], axis=1)
    rgba = np.concatenate([row, np.ones(row.shape[:2] + (1,), np.float32)], axis=-1)
    write_png(ROOT / "docs" / "check_cycles.png", rgba)
    print(f"docs/check_cycles.png: RMSE {check['rmse']:.4f} (raw {check['rmse_raw']:.4f}), bias {check['bias']:+.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
