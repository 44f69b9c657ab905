"""Occluder levels of detail on and off, every bench scene, both falloffs, and the bakes, one run.

    .venv/bin/python bench/lod.py          # writes bench/lod.md and bench/lod.json
    .venv/bin/python bench/lod.py --sibenik-bakes   # only Sibenik's bakes and the previews, into them
    .venv/bin/python bench/lod.py --tessellation    # only the bunny tessellated finer, into them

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
    return None if refp is None else rb.load_reference(name, refp)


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


def tessellation_rows(renderer, levels=(0, 1, 2)) -> list:
    """The same surface tessellated finer at fixed δ: the bunny on its floor with a Simple
    subdivision of each level (69k, 417k, 1.7M triangles; its shape unchanged, so the bench's
    Cycles reference still holds), the step camera pass at 160 px wide, with and without levels
    (one run each after one that compiles; without levels only up to 417k: 1.7M takes a minute)."""
    import bpy

    import scenes
    from aov_addon.blender.extract import camera_params, extract_soup
    from aov_addon.core.settings import BakeSettings
    ref = reference("bunny")
    rows = []
    for level in levels:
        scene = scenes.load_bunny_on_floor()
        if level:
            mod = bpy.data.objects["Bunny"].modifiers.new("Subdivision", "SUBSURF")
            mod.subdivision_type = "SIMPLE"
            mod.levels = mod.render_levels = level
        bpy.context.view_layer.update()
        soup = extract_soup(bpy.context.evaluated_depsgraph_get())
        cam = camera_params(scene)
        alignment = rb.align(cam.width, cam.height, 160 / cam.width)
        view = rb.aligned_camera(cam, alignment)
        for lod in (False, True) if level < 2 else (True,):
            settings = BakeSettings(scenes.BUNNY_DELTA, "step", lod=lod)
            rb.time_aov(renderer, soup, dataclasses.replace(view, width=8, height=8), settings, 1, 1)
            _, [seconds], result = rb.time_aov(renderer, soup, view, settings, 1, 1)
            err = rb.aov_error(result, alignment, ref, "step")
            rows.append(dict(subdivision=level, triangles=int(soup.valid.sum()), lod=lod, seconds=seconds,
                             seconds_volumes=result.stats["seconds_volumes"],
                             seconds_prepare=result.stats["seconds_prepare"], prisms=result.stats["prisms"],
                             rmse=err["rmse"]))
            rb.log(f"tessellation {level} {rows[-1]['triangles']} lod={lod} {seconds:.3f}s rmse {err['rmse']:.4f}")
    return rows


def sibenik_rows(renderer) -> list:
    """What the levels do to Sibenik's other bakes: the vertex bake of every vertex and the floor's
    1024² texture bake (bench/bake_targets.py's scene: the floor split off with a planar UV map; one
    cold run each after one that compiles), and the viewport preview's seconds per update at
    1280×720 and scales 1/2 and 1/4 (core.viewport.render_preview, median of 3 after one; the
    bunny on its floor too, at 1/4), linear, with and without levels; *max diff* against the bake
    without levels."""
    import bpy

    import bake_scenes
    import bake_targets
    import scenes
    from aov_addon.blender.extract import camera_params, extract_soup
    from aov_addon.core.gather_plan import clear_plans
    from aov_addon.core.lod import clear_levels
    from aov_addon.core.prepared_view import clear_prepared
    from aov_addon.core.settings import BakeSettings
    from aov_addon.core.viewport import render_preview
    rows = []
    scene = scenes.load_sibenik()
    delta = float(scene["aov_delta"])
    cathedral, floor = bake_targets.split_floor()
    info = bake_scenes.BakeScene("sibenik", delta, [cathedral.name, floor.name], floor.name, "UVMap", 1024)
    def bake(target, settings):
        clear_plans()
        clear_levels()
        t0 = time.perf_counter()
        if target == "vertex":
            values, stats = bake_scenes.aov_vertex_values(info, settings, renderer.ctx)
        else:
            values, _, stats = bake_scenes.aov_texture_values(info, settings, renderer.ctx, 1)
        return values, stats, time.perf_counter() - t0

    for target in ("vertex", "texture"):
        base = None
        for lod in (False, True):
            settings = BakeSettings(delta, "linear", lod=lod)
            bake(target, settings)   # compiles its programs
            values, stats, seconds = bake(target, settings)
            base = values if base is None else base
            rows.append(dict(scene="sibenik", target="vertex" if target == "vertex" else "texture 1024²",
                             lod=lod, seconds=seconds, pairs=int(stats["pairs"]),
                             max_diff=float(np.abs(np.asarray(values) - base).max())))
            rb.log(f"sibenik {target} lod={lod} {seconds:.3f}s pairs {stats['pairs']}")
    for name, load, views in (("sibenik", scenes.load_sibenik, (2, 4)), ("bunny", scenes.load_bunny_on_floor, (4,))):
        scene = load()
        soup = extract_soup(bpy.context.evaluated_depsgraph_get())
        cam = dataclasses.replace(camera_params(scene), width=1280, height=720)
        delta = float(scene.get("aov_delta", scenes.BUNNY_DELTA if name == "bunny" else 1.0))
        for scale in views:
            base = None
            for lod in (False, True):
                settings = BakeSettings(delta, "linear", lod=lod)
                times = []
                for run in range(4):
                    clear_prepared()
                    t0 = time.perf_counter()
                    acc, _ = render_preview(renderer, soup, cam, settings, scale)
                    times.append(time.perf_counter() - t0)
                base = acc if base is None else base
                rows.append(dict(scene=name, target=f"viewport 1280×720 at 1/{scale}", lod=lod,
                                 seconds=statistics.median(times[1:]), pairs=None,
                                 max_diff=float(np.abs(acc - base).max())))
                rb.log(f"{name} viewport 1/{scale} lod={lod} {rows[-1]['seconds']:.3f}s")
    return rows


def slope(rows: list, lod: bool, key: str = "seconds") -> float | None:
    """The log-log slope of the rows' ``key`` (seconds) against triangles with/without levels."""
    pts = [(r["triangles"], r[key]) for r in rows if r["lod"] == lod and key in r]
    if len(pts) < 2:
        return None
    x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.polyfit(x, y, 1)[0])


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


def _cycles_text(row) -> str:
    """'seconds | speed-up' of ``against_cycles`` (> where the ladder's top rung does not reach it)."""
    if row.get("cycles_seconds") is None:
        return "– | –"
    mark = {">": "> ", "<=": "≤ "}.get(row["cycles_relation"], "")
    return f"{mark}{row['cycles_seconds']:.3f} | {mark}{row['speed_up']:.2f}×"


def against_cycles(rows: list) -> None:
    """Adds to each camera row Cycles' seconds at its RMSE and the speed-up (the bench's headline
    measure), from the Cycles ladders of the bench's last run (bench/results.json, report.py)."""
    import report
    path = BENCH / "results.json"
    results = json.loads(path.read_text()) if path.is_file() else {"scenes": {}}
    for row in rows:
        entry = results["scenes"].get(row["scene"])
        if entry is None:
            continue
        trusted = report.uses_trusted(entry, row["falloff"])
        error = row["rmse_trusted"] if trusted else row["rmse"]
        seconds, relation, _ = report.time_to_reach(error, report.cycles_curve(entry, row["falloff"]),
                                                    report.scene_model(results, row["scene"]),
                                                    row["width"] * row["height"], entry)
        row["cycles_seconds"], row["cycles_relation"] = seconds, relation
        row["speed_up"] = None if seconds is None else seconds / row["seconds"]
        row["bench_date"] = results.get("machine", {}).get("date")


def markdown(rows: list, missing: list, machine: str, bakes: list = (), tess: list = (), others: list = ()) -> str:
    out = ["# Occluder levels of detail on and off", "",
           f"`.venv/bin/python bench/lod.py` ({time.strftime('%Y-%m-%d', time.gmtime())}, {machine}); "
           f"the camera pass, median of {RUNS} cold runs interleaved on/off; RMSE against the bench's Cycles "
           "references (noise removed; ᵗ: the trusted pixels where the scene has a referee). *Cycles s at its "
           "RMSE* and *speed-up*: the bench's headline measure, Cycles' time for that RMSE (the trusted one where "
           "there is a referee) from the Cycles ladders of the bench's last run (bench/results.json, "
           f"{(rows[0].get('bench_date') or '–') if rows else '–'}), over this run's seconds.", "",
           "| scene | triangles | pixels | falloff | levels | seconds | × without | prepare s | volumes s | "
           "prisms (of them levels) | RMSE | RMSE ᵗ | Δ RMSE | bias | max diff | Cycles s at its RMSE | speed-up |",
           "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for row in rows:
        off = next(r for r in rows if r["scene"] == row["scene"] and r["falloff"] == row["falloff"] and not r["lod"])
        lodp = row["lod_prisms"]["prisms_levels"] if row["lod_prisms"] else 0
        out.append(f"| {row['scene']} | {row['triangles']:,} | {row['width']}×{row['height']} | {row['falloff']} | "
                   f"{'on' if row['lod'] else 'off'} | {row['seconds']:.3f} | {off['seconds'] / row['seconds']:.2f}× | "
                   f"{row['seconds_prepare']:.3f} | {row['seconds_volumes']:.3f} | {row['prisms']:,} ({lodp:,}) | "
                   f"{row['rmse']:.4f} | {row['rmse_trusted']:.4f} | {row['rmse'] - off['rmse']:+.4f} | "
                   f"{row['bias']:+.4f} | {row['max_diff']:.4f} | {_cycles_text(row)} |")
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
    if others:
        out += ["", "Sibenik's vertex and 1024² floor texture bakes and the viewport preview (`sibenik_rows`; "
                "linear; the preview median of 3 updates after one, cold):", "",
                "| scene | what | levels | seconds | × without | pairs | max diff |", "| --- | --- | --- | --- | --- | --- | --- |"]
        for row in others:
            off = next(r for r in others if r["scene"] == row["scene"] and r["target"] == row["target"] and not r["lod"])
            pairs = "–" if row["pairs"] is None else f"{row['pairs']:,}"
            out.append(f"| {row['scene']} | {row['target']} | {'on' if row['lod'] else 'off'} | {row['seconds']:.3f} | "
                       f"{off['seconds'] / row['seconds']:.2f}× | {pairs} | {row['max_diff']:.4f} |")
    if tess:
        with_l, without = slope(tess, True), slope(tess, False)
        out += ["", "The same surface tessellated finer at fixed δ (the bunny with a Simple subdivision, "
                "step, 160×90, one run each after one that compiles; RMSE against the bench's reference):", "",
                "| triangles | levels | seconds | prepare s | volumes s | prisms | RMSE |",
                "| --- | --- | --- | --- | --- | --- | --- |"]
        for row in tess:
            prepare = f"{row['seconds_prepare']:.3f}" if "seconds_prepare" in row else "–"
            out.append(f"| {row['triangles']:,} | {'on' if row['lod'] else 'off'} | {row['seconds']:.3f} | "
                       f"{prepare} | {row['seconds_volumes']:.3f} | {row['prisms']:,} | {row['rmse']:.4f} |")
        volumes = slope(tess, True, "seconds_volumes")
        out += ["", f"Log-log slope of seconds against triangles: with levels {with_l:.2f}"
                + ("" if without is None else f", without {without:.2f}")
                + ("" if volumes is None else f"; of the volumes alone with levels {volumes:.2f}") + "."]
    if missing:
        out += ["", "Not in this run (no scene file or reference here): " + ", ".join(missing) + "."]
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    from aov_addon.core.camera_pass import CameraPassRenderer
    renderer = CameraPassRenderer()
    machine = f"{renderer.ctx.info['GL_RENDERER']}, 2 cores"
    args = argv if argv is not None else sys.argv[1:]
    if args in (["--sibenik-bakes"], ["--tessellation"]):
        # only Sibenik's bakes and the previews, or the tessellation rows, into the last full run's lod.json
        data = json.loads((BENCH / "lod.json").read_text())
        if args == ["--sibenik-bakes"]:
            data["others"] = sibenik_rows(renderer) if rb.scene_available("sibenik") else []
        else:
            data["tessellation"] = tessellation_rows(renderer) if rb.scene_available("bunny") else []
        (BENCH / "lod.json").write_text(json.dumps(data, indent=1) + "\n")
        (BENCH / "lod.md").write_text(markdown(data["rows"], data["missing"], machine, data["bakes"],
                                               data["tessellation"], data["others"]))
        return 0
    rows, missing = [], []
    for name in SCENES:
        if not rb.scene_available(name) or rb.find_reference(name, False) is None:
            missing.append(name)
            continue
        rows += scene_rows(renderer, name)
    against_cycles(rows)
    bakes = bake_rows(renderer.ctx)
    tess = tessellation_rows(renderer) if "bunny" not in missing else []
    others = sibenik_rows(renderer) if "sibenik" not in missing else []
    (BENCH / "lod.json").write_text(json.dumps(dict(rows=rows, bakes=bakes, tessellation=tess, missing=missing,
                                                    others=others), indent=1) + "\n")
    (BENCH / "lod.md").write_text(markdown(rows, missing, machine, bakes, tess, others))
    return 0


if __name__ == "__main__":
    sys.exit(main())
