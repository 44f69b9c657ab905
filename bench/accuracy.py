"""Accuracy of every kernel rule and compensation against the committed Cycles references.

    .venv/bin/python bench/accuracy.py [--scenes boxes,room,sibenik] [--runs 3]

Writes bench/accuracy.md and bench/accuracy.json: per scene, falloff, rule, nodes and compensation
the median seconds of the camera pass (after the scene is loaded and extracted) over --runs runs,
and RMSE (Cycles' own noise removed), p99, max and bias against the truth of the falloff: Cycles AO
at distance δ for step, the mean of Cycles AO over distances in (0, δ] for linear.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from aov_addon.core.camera_pass import CameraPassRenderer  # noqa: E402
from aov_addon.core.metrics import compared_pixels, error_stats, reference_footprint  # noqa: E402
from aov_addon.core.settings import BakeSettings  # noqa: E402
from test_cycles_camera import cycles_artifacts  # noqa: E402

CONFIGS = [
    # (falloff, rule, nodes, compensation)
    ("linear", "exact", 4, "union"),
    ("linear", "exact", 4, "objects"),
    ("linear", "exact", 4, "none"),
    ("linear", "quadrature", 2, "objects"),
    ("linear", "quadrature", 4, "objects"),
    ("linear", "quadrature", 8, "objects"),
    ("linear", "paper", 4, "objects"),
    ("linear", "paper", 4, "none"),
    ("linear", "split", 4, "objects"),
    ("step", "exact", 4, "union"),
    ("step", "exact", 4, "objects"),
    ("step", "exact", 4, "none"),
    ("step", "paper", 4, "objects"),
    ("step", "split", 4, "objects"),
]


def load_scene(name: str):
    import bpy

    if name in ("boxes", "room", "layers"):
        bpy.ops.wm.open_mainfile(filepath=str(ROOT / "sample_blends" / f"{name}.blend"), load_ui=False)
        return bpy.context.scene
    import scenes
    return {"sibenik": scenes.load_sibenik, "bunny": scenes.load_bunny_on_floor}[name]()


def scene_inputs(name: str):
    import bpy

    from aov_addon.blender.extract import camera_params, extract_soup
    scene = load_scene(name)
    soup = extract_soup(bpy.context.evaluated_depsgraph_get())
    return soup, camera_params(scene), float(scene["aov_delta"])


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--scenes", default="boxes,room,layers,sibenik")
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--out", default=str(ROOT / "bench" / "accuracy"))
    args = parser.parse_args()
    renderer = CameraPassRenderer()
    rows = []
    for name in args.scenes.split(","):
        ref_path = ROOT / "tests" / "references" / f"cycles_{name}.npz"
        if not ref_path.is_file():
            print(f"skip {name}: no {ref_path.name}", file=sys.stderr)
            continue
        ref = np.load(ref_path)
        soup, cam, delta = scene_inputs(name)
        for falloff, rule, nodes, compensation in CONFIGS:
            settings = BakeSettings(delta, falloff, rule, nodes, compensation)
            renderer.render(soup, cam, settings)  # warm-up: shader compilation
            times = []
            for _ in range(args.runs):
                t = time.perf_counter()
                result = renderer.render(soup, cam, settings)
                times.append(time.perf_counter() - t)
            mask = compared_pixels(result.coverage, ref["coverage"], reference_footprint(ref))
            stats = error_stats(result.accessibility, ref[f"{falloff}_a"], ref[f"{falloff}_b"], mask)
            trusted = error_stats(result.accessibility, ref[f"{falloff}_a"], ref[f"{falloff}_b"],
                                  mask & ~cycles_artifacts(name, falloff, mask.shape))
            stats["rmse_trusted"] = trusted["rmse"]
            row = dict(scene=name, triangles=int(soup.valid.sum()), image_pixels=int(cam.width * cam.height),
                       delta=delta, falloff=falloff, rule=rule, nodes=nodes, compensation=compensation,
                       seconds=statistics.median(times), **stats)
            rows.append(row)
            print(f"{name:8s} {falloff:6s} {rule:5s} n={nodes} {compensation:7s} {row['seconds']:7.3f}s "
                  f"rmse {stats['rmse']:.4f} trusted {stats['rmse_trusted']:.4f} p99 {stats['p99']:.3f} max {stats['max']:.3f} bias {stats['bias']:+.4f}",
                  flush=True)
    Path(args.out + ".json").write_text(json.dumps(rows, indent=1))
    lines = ["| scene | falloff | rule | nodes | compensation | seconds | RMSE | RMSE (trusted) | p99 | max | bias |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        lines.append(f"| {r['scene']} | {r['falloff']} | {r['rule']} | {r['nodes'] if r['rule'] == 'quadrature' else '–'} "
                     f"| {r['compensation']} | {r['seconds']:.3f} | {r['rmse']:.4f} | {r['rmse_trusted']:.4f} | {r['p99']:.3f} | {r['max']:.3f} | {r['bias']:+.4f} |")
    Path(args.out + ".md").write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
