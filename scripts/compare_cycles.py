"""Print the error of a camera-pass EXR against a committed Cycles reference (tests/references)."""
import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from aov_addon.core.image_io import read_image  # noqa: E402
from aov_addon.core.metrics import compared_pixels, error_stats, reference_footprint  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("exr")
    parser.add_argument("reference")
    parser.add_argument("--falloff", choices=("linear", "step"), required=True)
    parser.add_argument("--report", help="the bake's JSON line, for its time")
    args = parser.parse_args()
    img = read_image(args.exr)
    ref = np.load(args.reference)
    a, b = ref[f"{args.falloff}_a"], ref[f"{args.falloff}_b"]
    if a.shape != img.shape[:2]:
        print(f"reference is {a.shape[1]}×{a.shape[0]}, the bake {img.shape[1]}×{img.shape[0]}", file=sys.stderr)
        return 1
    mask = compared_pixels(img[..., 3] > 0.5, ref["coverage"], reference_footprint(ref))
    stats = error_stats(img[..., 0], a, b, mask)
    seconds = json.loads(Path(args.report).read_text())["seconds"] if args.report else float("nan")
    print(f"{Path(args.exr).name}: {args.falloff:6s} bake {seconds:.3f} s | vs Cycles: RMSE {stats['rmse']:.4f} "
          f"(raw {stats['rmse_raw']:.4f}, Cycles noise {stats['reference_noise_rmse']:.4f}), "
          f"max {stats['max']:.3f}, bias {stats['bias']:+.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
