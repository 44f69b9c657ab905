"""Occluder levels of detail on and off, every bench scene, both falloffs, and the bakes, one run.

    .venv/bin/python bench/lod.py          # writes bench/lod.md and bench/lod.json

The camera pass of each scene at the bench's table resolution (bench/run_bench.py: its references,
alignment and error measure; the bunny at 160 px wide), with and without ``--lod``, interleaved run
by run (RUNS, median), cold (no prepared view or levels kept between runs: the levels' build is in
*prepare*). RMSE against Cycles over every covered pixel, and over the trusted ones where the scene
has a BVH referee; *max diff* is the largest pixel difference against the same pass without levels.
Scenes missing from ../shared/scenes are left out (and listed).
"""
from __future__ import annotations

import dataclasses
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

BENCH = Path(__file__).resolve().parent
ROOT = BENCH.parent
sys.path[:0] = [str(ROOT), str(ROOT / "tests"), str(BENCH)]

import run_bench as rb  # noqa: E402

RUNS = 3
SCENES = ("boxes", "room", "layers", "sibenik", "bunny", "curtains")


def reference(name: str):
    refp = rb.find_reference(name, False)
    if refp is None:
        return None
    ref = {k: np.asarray(v) for k, v in np.load(refp).items()}
    for key in ("step_a", "step_b", "linear_a", "linear_b", "coverage"):
        ref[key] = ref[key].astype(np.float64)
    ref["artifacts"] = {f: rb.cycles_artifacts(name, f, ref["coverage"].shape) for f in ("step", "linear")}
    return ref


def scene_rows(renderer, name: str) -> list:
    from aov_addon.core.settings import BakeSettings
    ref = reference(name)
    if ref is None:
        return []
    _, soup, cam, delta, _ = rb.inputs(name)
    if (cam.width, cam.height) != tuple(ref["coverage"].shape[::-1]):
        cam = dataclasses.replace(cam, width=int(ref["width"]), height=int(ref["height"]))
    width = min(rb.make_config(False, SCENES).eval_width.get(name, cam.width), cam.width)
    alignment = rb.align(cam.width, cam.height, width / cam.width)
    view = rb.aligned_camera(cam, alignment)
    rows = []
    for falloff in ("linear", "step"):
        cells = {}
        for lod in (False, True):
            settings = BakeSettings(delta, falloff, lod=lod)
            rb.time_aov(renderer, soup, dataclasses.replace(view, width=8, height=8), settings, 1, 1)
        times = {False: [], True: []}
        for _ in range(RUNS):
            for lod in (False, True):
                _, [seconds], result = rb.time_aov(renderer, soup, view, BakeSettings(delta, falloff, lod=lod), 1, 1)
                times[lod].append(seconds)
                cells[lod] = result
        base = cells[False].accessibility
        for lod in (False, True):
            result = cells[lod]
            err = rb.aov_error(result, alignment, ref, falloff)
            st = result.stats
            rows.append(dict(scene=name, falloff=falloff, lod=lod, width=view.width, height=view.height,
                             triangles=int(soup.valid.sum()), seconds=statistics.median(times[lod]),
                             seconds_all=times[lod], seconds_prepare=st["seconds_prepare"],
                             seconds_volumes=st["seconds_volumes"], prisms=st["prisms"],
                             lod_prisms=st.get("lod"), rmse=err["rmse"], rmse_trusted=err["rmse_trusted"],
                             bias=err["bias"],
                             max_diff=float(np.abs(result.accessibility - base)[result.coverage].max())))
            rb.log(f"{name:8s} {falloff:6s} lod={lod!s:5s} {rows[-1]['seconds']:.3f}s rmse {err['rmse']:.4f}")
    return rows


def bake_rows(ctx) -> list:
    """The vertex and 128² texture bakes of tests/bake_scenes.py (their Cycles references) with and
    without levels: seconds (after one bake that compiles the programs; cold: no grid or levels
    kept), receiver–triangle pairs, RMSE."""
    import bake_scenes
    from aov_addon.core.gather_plan import clear_plans
    from aov_addon.core.lod import clear_levels
    from aov_addon.core.metrics import error_stats
    from aov_addon.core.settings import BakeSettings
    rows = []
    for name in bake_scenes.SCENES:
        path = ROOT / "tests" / "references" / f"cycles_bake_{name}.npz"
        if not path.exists():
            continue
        ref = np.load(path)
        meta = json.loads(str(ref["meta"]))
        info = bake_scenes.prepare(name)
        part = info.reference_slice(meta["vertex_counts"])
        for falloff in ("linear", "step"):
            for lod in (False, True):
                settings = BakeSettings(info.delta, falloff, lod=lod)
                bake_scenes.aov_vertex_values(info, settings, ctx)   # compiles its programs
                for target in ("vertex", "texture"):
                    clear_plans()
                    clear_levels()
                    t0 = time.perf_counter()
                    if target == "vertex":
                        values, stats = bake_scenes.aov_vertex_values(info, settings, ctx)
                        a, b = (ref[f"vertex_{falloff}_{s}"].astype(np.float64)[part] for s in "ab")
                        mask = np.ones(len(values), bool)
                    else:
                        values, covered, stats = bake_scenes.aov_texture_values(info, settings, ctx, 1)
                        a, b = (ref[f"texture_{falloff}_{s}"].astype(np.float64) for s in "ab")
                        mask = covered & ref["texture_covered"]
                    seconds = time.perf_counter() - t0
                    err = error_stats(values, a, b, mask)
                    rows.append(dict(scene=name, target=target if target == "vertex" else f"texture {info.size}²",
                                     falloff=falloff, lod=lod, seconds=seconds, pairs=int(stats["pairs"]),
                                     rmse=err["rmse"]))
                    rb.log(f"bake {name} {target} {falloff} lod={lod} {seconds:.3f}s pairs {stats['pairs']} "
                           f"rmse {err['rmse']:.4f}")
    return rows


def markdown(rows: list, missing: list, machine: str, bakes: list = ()) -> str:
    out = ["# Occluder levels of detail on and off", "",
           f"`.venv/bin/python bench/lod.py` ({time.strftime('%Y-%m-%d', time.gmtime())}, {machine}); "
           f"the camera pass, median of {RUNS} cold runs interleaved on/off; RMSE against the bench's Cycles "
           "references (noise removed; ᵗ: the trusted pixels where the scene has a referee).", "",
           "| scene | triangles | pixels | falloff | levels | seconds | × without | prepare s | volumes s | "
           "prisms (of them levels) | RMSE | RMSE ᵗ | Δ RMSE | bias | max diff |",
           "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for row in rows:
        off = next(r for r in rows if r["scene"] == row["scene"] and r["falloff"] == row["falloff"] and not r["lod"])
        lodp = row["lod_prisms"]["prisms_levels"] if row["lod_prisms"] else 0
        out.append(f"| {row['scene']} | {row['triangles']:,} | {row['width']}×{row['height']} | {row['falloff']} | "
                   f"{'on' if row['lod'] else 'off'} | {row['seconds']:.3f} | {off['seconds'] / row['seconds']:.2f}× | "
                   f"{row['seconds_prepare']:.3f} | {row['seconds_volumes']:.3f} | {row['prisms']:,} ({lodp:,}) | "
                   f"{row['rmse']:.4f} | {row['rmse_trusted']:.4f} | {row['rmse'] - off['rmse']:+.4f} | "
                   f"{row['bias']:+.4f} | {row['max_diff']:.4f} |")
    if bakes:
        out += ["", "Vertex and texture bakes (the gather, tests/bake_scenes.py against its Cycles bake "
                "references; one cold run each, after one that compiles the programs):", "",
                "| scene | target | falloff | levels | seconds | × without | pairs | pairs ÷ | RMSE | Δ RMSE |",
                "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for row in bakes:
            off = next(r for r in bakes if r["scene"] == row["scene"] and r["target"] == row["target"]
                       and r["falloff"] == row["falloff"] and not r["lod"])
            out.append(f"| {row['scene']} | {row['target']} | {row['falloff']} | {'on' if row['lod'] else 'off'} | "
                       f"{row['seconds']:.3f} | {off['seconds'] / row['seconds']:.2f}× | {row['pairs']:,} | "
                       f"{off['pairs'] / max(row['pairs'], 1):.2f} | {row['rmse']:.4f} | "
                       f"{row['rmse'] - off['rmse']:+.4f} |")
    if missing:
        out += ["", "Not in this run (no scene file or reference here): " + ", ".join(missing) + "."]
    return "\n".join(out) + "\n"


def main() -> int:
    from aov_addon.core.camera_pass import CameraPassRenderer
    renderer = CameraPassRenderer()
    rows, missing = [], []
    for name in SCENES:
        if not rb.scene_available(name) or rb.find_reference(name, False) is None:
            missing.append(name)
            continue
        rows += scene_rows(renderer, name)
    bakes = bake_rows(renderer.ctx)
    machine = f"{renderer.ctx.info['GL_RENDERER']}, 2 cores"
    (BENCH / "lod.json").write_text(json.dumps(dict(rows=rows, bakes=bakes, missing=missing), indent=1) + "\n")
    (BENCH / "lod.md").write_text(markdown(rows, missing, machine, bakes))
    return 0


if __name__ == "__main__":
    sys.exit(main())
