"""The picture of the bent normals for the README: `bake --bent-normals` of room.blend, the
accessibility beside its bent normals (world space, drawn as 0.5 + 0.5·xyz) and beside how far
each bends from the shading normal (white 0°, black 45° and more).

    .venv/bin/python bench/bent_normals_picture.py   (writes docs/bent_normals.png)
"""
from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from aov_addon.core.image_io import read_image, write_png  # noqa: E402

FULL_TILT = 45.0   # degrees drawn black


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "room.exr"
        subprocess.run([sys.executable, "-m", "aov_addon", "bake", str(ROOT / "sample_blends" / "room.blend"),
                        "--width", "320", "--height", "180", "--out", str(out), "--bent-normals", "--quiet"],
                       cwd=ROOT, capture_output=True, text=True, check=True)
        aov, bent = read_image(out), read_image(Path(tmp) / "room_bent.exr")
        flat = Path(tmp) / "flat.exr"   # the shading normals: the bent normals with nothing to block
        subprocess.run([sys.executable, "-m", "aov_addon", "bake", str(ROOT / "sample_blends" / "room.blend"),
                        "--width", "320", "--height", "180", "--out", str(flat), "--bent-normals", "--delta",
                        "1e-6", "--quiet"], cwd=ROOT, capture_output=True, text=True, check=True)
        normal = read_image(Path(tmp) / "flat_bent.exr")
    mask = aov[..., 3] > 0.5
    colour = np.where(mask[..., None], 0.5 + 0.5 * bent[..., :3], 0.5)
    tilt = np.degrees(np.arccos(np.clip(np.sum(bent[..., :3] * normal[..., :3], axis=-1), -1, 1)))
    shade = np.where(mask, 1.0 - np.clip(tilt / FULL_TILT, 0, 1), 0.5)
    grey = np.repeat(np.where(mask, aov[..., 0], 0.5)[..., None], 3, axis=-1)
    gap = np.ones((aov.shape[0], 4, 3), np.float32)
    rgb = np.concatenate([grey, gap, colour, gap, np.repeat(shade[..., None], 3, axis=-1)], axis=1)
    rgba = np.concatenate([rgb, np.ones(rgb.shape[:2] + (1,), np.float32)], axis=-1).astype(np.float32)
    write_png(ROOT / "docs" / "bent_normals.png", rgba)
    print(f"mean tilt {tilt[mask].mean():.2f}°, 95th percentile {np.percentile(tilt[mask], 95):.1f}°")
    return 0


if __name__ == "__main__":
    sys.exit(main())
