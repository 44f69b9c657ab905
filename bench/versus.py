"""The bake command's own seconds (the JSON's ``seconds``) at two commits, interleaved run by run,
median of each: a change that should not move the speed (a refactor) is checked with it.

    .venv/bin/python bench/versus.py BEFORE_COMMIT [--runs 5]   (writes bench/versus.md)

BEFORE_COMMIT is checked out into a temporary worktree; "after" is this working tree. Each case
also compares the two results' mean accessibility (they must agree exactly).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CASES = {
    "room camera 1280×720 linear": ["sample_blends/room.blend", "--width", "1280", "--height", "720", "--out", "{tmp}/a.exr"],
    "room camera 1280×720 step": ["sample_blends/room.blend", "--falloff", "step", "--width", "1280", "--height", "720",
                                  "--out", "{tmp}/a.exr"],
    "room vertex Floor, WallBack, TableTop": ["sample_blends/room.blend", "--target", "vertex", "--objects",
                                              "Floor,WallBack,TableTop", "--save", "{tmp}/a.blend"],
}


def bake(tree: Path, args: list[str], tmp: str) -> dict:
    proc = subprocess.run([sys.executable, "-m", "aov_addon", "bake", *[a.format(tmp=tmp) for a in args]], cwd=tree,
                          capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(tree)})
    if proc.returncode:
        raise SystemExit(f"{tree}: {proc.stderr.strip()}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("before")
    parser.add_argument("--runs", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as work:
        old = Path(work) / "before"
        subprocess.run(["git", "worktree", "add", "-q", "-f", str(old), args.before], cwd=ROOT, check=True)
        try:
            rows = []
            for name, case in CASES.items():
                seconds, means = {"before": [], "after": []}, {}
                for _ in range(args.runs):
                    for label, tree in (("before", old), ("after", ROOT)):
                        report = bake(tree, case, work)
                        seconds[label].append(report["seconds"])
                        means[label] = report["mean_accessibility"]
                b, a = statistics.median(seconds["before"]), statistics.median(seconds["after"])
                rows.append(f"| {name} | {b:.3f} | {a:.3f} | {a / b:.2f} | {means['before'] == means['after']} |")
                print(rows[-1], flush=True)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(old)], cwd=ROOT, check=False)
    text = (f"Seconds of `bake` (the JSON's `seconds`, median of {args.runs} interleaved runs, this machine) "
            f"at `{args.before}` and at the working tree: `.venv/bin/python bench/versus.py {args.before}`\n\n"
            "| case | before s | after s | after/before | same result |\n| --- | ---: | ---: | ---: | --- |\n"
            + "\n".join(rows) + "\n")
    (ROOT / "bench" / "versus.md").write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
