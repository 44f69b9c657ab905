"""bench/REPORT.md and bench/speed_vs_error.png from the results of bench/run_bench.py. No bpy.

    .venv/bin/python bench/run_bench.py --report-only [--out DIR]
"""
from __future__ import annotations

import json

import math
from pathlib import Path

import numpy as np

import plot

SCENE_TITLES = {"boxes": "Boxes", "room": "Room", "sibenik": "Sibenik", "bunny": "Bunny on a floor",
                "curtains": "Sponza curtains", "layers": "Layers (one mesh)"}
DEFAULT = "union"        # the default compensation (aov_addon.core.settings.DEFAULT_COMPENSATION)
BEFORE = "objects"       # ... and the one it replaced


# ----------------------------------------------------------------------------- Cycles time model

def fit_cycles_model(points):
    """Relative least squares fit of t = K·(a + b·P) + c·P·S over points (pixels P, renders K,
    samples per pixel S in all, seconds t): a per-render overhead (scene sync, BVH, file), a
    per-pixel cost of each render and a cost per sample. dict(a, b, c, max_rel_residual)."""
    if len(points) < 3:
        return None
    A = np.array([[p["renders"], p["renders"] * p["pixels"], p["pixels"] * p["samples"]] for p in points], float)
    t = np.array([p["seconds"] for p in points], float)
    w = 1.0 / t
    coef, *_ = np.linalg.lstsq(A * w[:, None], t * w, rcond=None)
    if (coef < 0).any():  # refit without the negative terms
        keep = coef >= 0
        sub, *_ = np.linalg.lstsq((A * w[:, None])[:, keep], t * w, rcond=None)
        coef = np.zeros(3)
        coef[keep] = np.maximum(sub, 0.0)
    pred = A @ coef
    rel = np.abs(pred - t) / t
    return dict(a=float(coef[0]), b=float(coef[1]), c=float(coef[2]), max_rel_residual=float(rel.max()),
                median_rel_residual=float(np.median(rel)), points=len(points))


def model_seconds(model, pixels, renders, samples):
    return renders * (model["a"] + model["b"] * pixels) + model["c"] * pixels * samples


def scene_model(results, name):
    entry = results["scenes"][name]
    pts = [dict(pixels=r["width"] * r["height"], renders=r.get("renders", 1), samples=r["samples"],
                seconds=r["seconds"])
           for r in entry["rows"] if r["kind"] in ("cycles", "cycles_probe")]
    if name == "sibenik":
        pts += [dict(pixels=r["pixels"], renders=1, samples=r["samples"], seconds=r["seconds"])
                for r in results.get("cycles_scaling") or []]
    return fit_cycles_model(pts)


def uses_trusted(entry, falloff) -> bool:
    """Scenes with a BVH referee: errors are compared on the pixels where Cycles is trusted."""
    return bool((entry.get("artifact_pixels") or {}).get(falloff))


def score(entry, r):
    """The RMSE the headline and the plot use (trusted pixels where the scene has a referee)."""
    return r.get("rmse_trusted", r["rmse"]) if uses_trusted(entry, r["falloff"]) else r["rmse"]


def cycles_curve(entry, falloff):
    rows = sorted((r for r in entry["rows"] if r["kind"] == "cycles" and r["falloff"] == falloff),
                  key=lambda r: r["samples"])
    return rows


def time_to_reach(target, curve, model, pixels, entry=None):
    """Cycles seconds at ``pixels`` to reach RMSE ``target`` along the measured curve, interpolated
    in log-log between the two rungs that bracket it. Returns (seconds, relation, samples):
    relation '=' (interpolated), '<=' (1 sample already does better) or '>' (not reached by the
    last rung: seconds is that rung's time, a lower bound)."""
    if not curve or model is None:
        return None, "?", None
    return reach(target, [(max(score(entry, r) if entry else r["rmse"], 1e-9),
                           model_seconds(model, pixels, r["renders"], r["samples"]), r["samples"])
                          for r in curve])


def reach(target, pts):
    """``time_to_reach`` along measured points [(rmse, seconds, samples)], fewest samples first."""
    if target >= pts[0][0]:
        return pts[0][1], "<=", pts[0][2]
    for (e0, t0, s0), (e1, t1, s1) in zip(pts, pts[1:]):
        if e0 >= target >= e1:
            if e0 == e1:
                return t0, "=", s0
            f = (math.log(target) - math.log(e0)) / (math.log(e1) - math.log(e0))
            return (math.exp(math.log(t0) + f * (math.log(t1) - math.log(t0))), "=",
                    math.exp(math.log(s0) + f * (math.log(s1) - math.log(s0))))
    return pts[-1][1], ">", pts[-1][2]


# ----------------------------------------------------------------------------- formatting

def f3(v):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    if abs(v) >= 100:
        return f"{v:.0f}"
    if abs(v) >= 10:
        return f"{v:.1f}"
    return f"{v:.3f}"


def ms(v):
    return "–" if v is None else f"{v * 1000:.0f}"


def ratio_text(ratio, rel, top=None):
    if ratio is None:
        return "–"
    if rel == ">":
        return f"> {ratio:.1f}× (not reached at {top or 'the top'} spp)"
    if rel == "<=":
        return f"≤ {ratio:.2f}× (1 spp is already as good)"
    return f"{ratio:.2f}×" if ratio < 10 else f"{ratio:.0f}×"


def headline_rows(results, compensation=DEFAULT):
    out = []
    for name, entry in results["scenes"].items():
        model = scene_model(results, name)
        for r in entry["rows"]:
            if r["kind"] != "aov" or r["rule"] != "exact" or r["compensation"] != compensation:
                continue
            if r["sparse"] != 1 and r["resolution"] != "hd":
                continue
            curve = cycles_curve(entry, r["falloff"])
            pixels = r["width"] * r["height"]
            t_cyc, rel, spp = time_to_reach(score(entry, r), curve, model, pixels, entry)
            out.append(dict(scene=name, row=r, rmse=score(entry, r), trusted=uses_trusted(entry, r["falloff"]),
                            cycles_seconds=t_cyc, relation=rel, samples=spp,
                            ratio=(t_cyc / r["seconds"]) if t_cyc else None))
    return out


# ----------------------------------------------------------------------------- the report

def write(results, out: Path):
    out = Path(out)
    lines = []
    m = results["machine"]
    cfg = results["config"]
    quick = cfg["quick"]
    add = lines.append
    add("# Speed against error" + (" (QUICK smoke run: tiny resolutions, 1 run; not the numbers)" if quick else ""))
    add("")
    add("Generated by `make bench` (`.venv/bin/python bench/run_bench.py`; code in `bench/`). "
        "Do not edit by hand: rerun, or `bench/run_bench.py --report-only` to rewrite this file "
        "from `results.json`.")
    add("")
    add("| machine | |")
    add("| --- | --- |")
    add(f"| CPU | {m['cpu']}, {m['cores']} cores |")
    add(f"| GL | {m['gl_renderer']} (AOV runs here; Cycles runs on the same CPU) |")
    add(f"| Blender / bpy | {m['blender']} (Cycles CPU), Python {m['python']}, numpy {m['numpy']} |")
    add(f"| commit | `{m['commit']}`{' + uncommitted changes' if m.get('dirty') else ''} |")
    add(f"| date | {m['date']}; load average at start {fmt_load(m.get('load_at_start'))} |")
    add(f"| run | {results.get('seconds_total', 0) / 60:.1f} min in all; phases: "
        + ", ".join(f"{k} {v / 60:.1f} min" for k, v in results.get("phases", {}).items()) + " |")
    add("")

    heads = headline_rows(results)
    add("## Headline: Cycles' time to reach AOV's error, divided by AOV's time")
    add("")
    add("Per scene and falloff, the default AOV (exact rule, union compensation, levels of detail auto: "
        "on where most triangles are under δ/8; *(levels)* marks where they ran) against Cycles AO "
        "of the same falloff. *Cycles s* is the time Cycles needs for AOV's RMSE, interpolated in log-log "
        "between the two ladder rungs that bracket it (never extrapolated; beyond the top rung it says *not "
        "reached* and the ratio is a lower bound), at the same pixel count as AOV (see *How* for the "
        "time model). Both on this CPU: AOV through " + m["gl_renderer"].split("|")[0].strip() + ". "
        "ᵗ: RMSE over the pixels where Cycles is trusted (scenes with a BVH referee, "
        "`tests/references/referee_<scene>.npz`: pixels where Cycles' own AO rays hit a coincident twin "
        "face are left out, for AOV and Cycles alike; the all-pixel numbers are in the scene's table).")
    add("")
    add("| scene | triangles | pixels | falloff | method | AOV s | AOV RMSE | Cycles spp for it | Cycles s | speed-up |")
    add("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for h in sorted(heads, key=lambda h: (list(results["scenes"]).index(h["scene"]), h["row"]["resolution"],
                                          h["row"]["falloff"], h["row"]["sparse"])):
        r = h["row"]
        add(f"| {SCENE_TITLES.get(h['scene'], h['scene'])} | {results['scenes'][h['scene']]['triangles']:,} | "
            f"{r['width']}×{r['height']} | {r['falloff']} | {r['label']}{' (levels)' if r.get('levels') else ''} | {f3(r['seconds'])} | {h['rmse']:.4f}{'ᵗ' if h['trusted'] else ''} | "
            f"{'–' if h['samples'] is None else ('%.0f' % h['samples'])} | {f3(h['cycles_seconds'])} | "
            f"**{ratio_text(h['ratio'], h['relation'], results['config']['ladder'][-1])}** |")
    add("")
    target = [h for h in heads if h["scene"] == "sibenik" and h["row"]["resolution"] == "hd"
              and h["row"]["sparse"] == 1 and h["row"]["falloff"] == "linear"]
    if target and target[0]["ratio"]:
        t = target[0]
        verdict = "met" if (t["relation"] != "<=" and t["ratio"] >= 50) else "NOT met"
        add(f"Target ≥ 50× on Sibenik at 1280×720 (linear, full resolution): **{verdict}** "
            f"({ratio_text(t['ratio'], t['relation'], results['config']['ladder'][-1])}) in this run. "
            "On a shared 2-core machine AOV's and Cycles' times each move by about ±20 % between runs, "
            "so one run's ratio carries that uncertainty (the README lists the runs of the day). "
            + sparse_sentence(heads))
        add("")
    union_section(add, results, heads)
    add("![speed against error](speed_vs_error.png)")
    add("")
    add("`speed_vs_error.png`: seconds against RMSE, log-log, per scene at its table resolution and "
        "at 1280×720: Cycles' ladder (1…1024 spp, times from the scene's time model at that "
        "pixel count), AOV's methods as points, sparse sampling as a curve from full resolution to 1/5².")
    add("")
    how_section(add, results)
    scene_sections(add, results)
    scaling_sections(add, results)
    limit_section(add, results)
    bakes_section(add, results)
    perf_section(add, results)
    gl_paths_section(add)
    lod_section(add)
    add("## On a GPU")
    add("")
    add("Not measured: the `device` tool lent no GPU machine to this task (its status: not drawn), so "
        "there is no GPU table and the issue's absolute target (Sibenik's camera pass at 1280×720 in "
        "under 10 ms) is untested. Where one is lent, `AOV_GL_BACKEND=egl make bench` on it gives the "
        "same report with the card in the GL row.")
    add("")
    if results.get("notes"):
        add("## Notes from this run")
        add("")
        for n in results["notes"]:
            add(f"* {n}")
        add("")
    (out / "REPORT.md").write_text("\n".join(lines) + "\n")
    write_plot(results, out / "speed_vs_error.png")


def gl_paths_section(add):
    """Blender's gpu module against moderngl, from bench/gl_paths.json (its own run)."""
    path = Path(__file__).resolve().parent / "gl_paths.json"
    if not path.is_file():
        return
    rows = json.loads(path.read_text())
    add("## The two GL paths: Blender's gpu module and moderngl")
    add("")
    add("`.venv313/bin/python bench/gl_paths.py` (pip bpy 5.3.1, llvmpipe; 5 runs after one that compiles the "
        "shaders, median; each path in a process of its own; table in `bench/gl_paths.md`). The camera runs "
        "both union routes on both paths: image atomics (the default wherever they run, Blender's OpenGL "
        "backend included) and the gather (a gpu module without them: Vulkan, Metal).")
    add("")
    add("| case | gpu module s | moderngl s | gpu ÷ moderngl | max \\|Δ\\|, same route | "
        "max \\|Δ\\| against moderngl's default |")
    add("| --- | ---: | ---: | ---: | ---: | ---: |")
    for r in rows:
        add(f"| {r['case']} | {r['gpu']:.3f} | {r['moderngl']:.3f} | {r['gpu'] / r['moderngl']:.2f} | "
            f"{r['max_diff']:.1e} | {r['vs_default_max_diff']:.1e} |")
    add("")
    add("Same route, same bits. The gather route differs from the atomics route only in float32 rounding: "
        "single rays of the 256-ray mask on the other side of an edge, with the same RMSE against Cycles to "
        "four decimals.")
    add("")


def lod_section(add):
    """Occluder levels of detail on and off, from bench/lod.json (``bench/lod.py``, its own run)."""
    path = Path(__file__).resolve().parent / "lod.json"
    if not path.is_file():
        return
    data = json.loads(path.read_text())
    add("## Occluder levels of detail (`--lod`), on and off")
    add("")
    add("`.venv/bin/python bench/lod.py` (its own run; the full tables, bakes included, in `bench/lod.md`): "
        "the camera pass at the method tables' resolution, median of 3 cold runs interleaved on/off, the "
        "levels' build in the time. *Δ RMSE*: against Cycles, with levels minus without.")
    add("")
    add("| scene | falloff | seconds off | seconds on | × | RMSE off | RMSE on | Δ RMSE | "
        "Cycles at AOV's error ÷ AOV, off | on |")
    add("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    rows = data["rows"]

    def headline(r):
        return "–" if r.get("speed_up") is None else ratio_text(r["speed_up"], r["cycles_relation"])
    for on in (r for r in rows if r["lod"]):
        off = next(r for r in rows if r["scene"] == on["scene"] and r["falloff"] == on["falloff"] and not r["lod"])
        add(f"| {on['scene']} | {on['falloff']} | {f3(off['seconds'])} | {f3(on['seconds'])} | "
            f"{off['seconds'] / on['seconds']:.2f}× | {off['rmse']:.4f} | {on['rmse']:.4f} | "
            f"{on['rmse'] - off['rmse']:+.4f} | {headline(off)} | {headline(on)} |")
    add("")
    add("The last two columns are the headline's measure, with Cycles' times from this report's ladders.")
    tess = data.get("tessellation") or []
    if tess:
        add("")
        add("The bunny tessellated finer at fixed δ (Simple subdivision; step, 160×90, seconds with the "
            "levels' build / the volumes alone): "
            + "; ".join(f"{r['triangles']:,} triangles {'with' if r['lod'] else 'without'} levels "
                        f"{f3(r['seconds'])} / {f3(r['seconds_volumes'])} s" for r in tess) + ".")
    others = data.get("others") or []
    if others:
        add("")
        add("The other bakes and the preview, linear, seconds without / with levels (`bench/lod.py "
            "--sibenik-bakes`; cold, the levels' build in the time): "
            + "; ".join(f"{on['scene']} {on['target']} {f3(off['seconds'])} / {f3(on['seconds'])} s"
                        + ("" if on["pairs"] is None else f" (pairs ÷{off['pairs'] / max(on['pairs'], 1):.2f})")
                        for on in others if on["lod"]
                        for off in [next(r for r in others if r["scene"] == on["scene"]
                                         and r["target"] == on["target"] and not r["lod"])])
            + ". Sibenik has few triangles under δ/8 (`lod.SMALL`), so auto leaves its levels off: on, "
            "its triangles under δ/4 join them and add prisms and the build; the bunny's preview gains "
            "what its camera pass does.")
    add("")


def trusted_text(r):
    return f"{r['rmse_trusted']:.4f}" if "rmse_trusted" in r else "–"


def fmt_load(v):
    return "–" if not v else " / ".join(f"{x:.2f}" for x in v)


def sparse_sentence(heads):
    sp = [h for h in heads if h["scene"] == "sibenik" and h["row"]["resolution"] == "hd"
          and h["row"]["sparse"] != 1 and h["ratio"]]
    if not sp:
        return ""
    best = max(sp, key=lambda h: h["ratio"])
    return (f"With sparse sampling the best is {best['row']['label']}: "
            f"{ratio_text(best['ratio'], best['relation'])} at RMSE {best['rmse']:.4f}.")


def how_section(add, results):
    cfg = results["config"]
    add("## How it is measured")
    add("")
    add(f"* **Cells.** Each cell is the median of {cfg['runs']} runs (AOV; {cfg['hd_runs']} at "
        f"{cfg['hd'][0]}×{cfg['hd'][1]}) or {cfg['cycles_runs']} runs with different seeds (Cycles; its RMSE, "
        "p99 and bias are the medians over the runs too). AOV seconds are the whole camera pass after the "
        "scene is loaded and extracted (camera space and culling, G-buffer, prisms + kernel + compensation, "
        "readback; sparse adds the full-resolution G-buffer and the upsampling), after one 8×8 warm-up "
        "that compiles the programs. Cycles seconds are the render call (scene sync, BVH, sampling, "
        "writing a tiny EXR).")
    add("* **Error.** RMSE, p99 |error| and bias (mean signed error) of accessibility against the truth "
        "of the falloff: Cycles AO at distance δ (step), the mean of Cycles AO at the 16 midpoint distances "
        "δ(k − ½)/16 (linear), from the two-seed high-sample references (`tests/references/cycles_*.npz`; "
        "bunny and curtains in `bench/references/`, made the same way). The reference's noise is removed: "
        "MSE against the mean of the two seeds minus MSE(ref₁, ref₂)/4, i.e. "
        "MSE − MSE(ref₁, ref₂)/2 for one seed's noise (`core/metrics.error_stats`). Pixels covered "
        "in both: AOV covers the pixel and every Cycles sample of it hit a surface (alpha 1; "
        "`core/metrics.compared_pixels`). Cycles' AO pass is premultiplied by alpha, so a pixel whose centre "
        "lies within 0.005 px of a silhouette holds its hit fraction times an AO and no AO of one point "
        "matches it: the references have 0–233 such pixels (curtains 233 of 38,098 covered), and before "
        "they were left out a single one of them held a quarter of the bunny's step error. Nor where its "
        "samples straddle an edge where the normal jumps (a crease, a silhouette over another surface): "
        "there the AO pass mixes both sides' AO; the reference's *footprint* (Cycles' Normal pass of 1 "
        "sample against one of 16, over 1° apart: `cycles_ao.footprint`) finds them, 8–372 pixels of "
        "57,600, and they held up to half a scene's error (docs/accuracy.md).")
    add("* **Any resolution against one reference.** A pixel's AOV value, and a Cycles pixel's estimate at N "
        "samples, depend only on the surface point under the pixel centre (and that pixel's own samples). "
        "So renders at ½×, ¼× or 4× the reference resolution use a camera shifted by a fraction of a pixel "
        "(`bench/align.py`) so that their pixel centres are exactly a subset of the reference's (or the "
        "reference's a subset of theirs), and the error is computed on those pixels: the 1280×720 rows "
        "are compared on the 57,600 of their pixels that fall on the 320×180 reference's pixel centres. "
        "Checked: AOV at ½, ¼, 2 and 4× agrees with AOV at 1× on the shared pixels to 1e-5 (silhouette "
        "pixels aside), and Cycles' coverage at ½× matches the reference's on every pixel "
        "(48 mismatches without the shift). Sparse sampling is not a per-pixel function (its upsampling "
        "spans pixels), so its rows are measured at their own resolution the same way: the upsampled "
        "1280×720 image on the reference's pixels.")
    add(f"* **Cycles ladders** at {cfg['cycles_width']} px wide (aligned with the references; "
        f"rungs from {cfg['high_from']} spp on at {cfg['cycles_width_high']} px wide, to fit the run in "
        "its budget: their RMSE is over fewer pixels, their time is scaled by the time model), "
        f"{', '.join(str(s) for s in cfg['ladder'])} samples per pixel, adaptive sampling, denoising and "
        "light paths off, 0.01 px filter, plain diffuse override, terminator offset 0 "
        "(`tests/cycles_reference.py`). A rung's error is over the reference's compared pixels whose "
        "samples in the rung lie on one smooth surface too (`run_bench.ladder_smooth`: the rung's own "
        "footprint; at a quarter of the reference's width its 0.01 px filter spans four times as much of "
        "the scene, and the edges it then straddles put a floor under its error, 0.0039 for Sibenik's "
        "1024 spp at 80×45 where its pixels on one surface give 0.0019). Linear at N samples = the mean of K = min(16, N) renders at the "
        "K midpoint distances with N/K samples each: the same samples per pixel as step, K times the "
        "per-render overhead, and at N < 16 the midpoint rule's bias is part of its error.")
    add("* **Cycles at other pixel counts.** Cycles' time is fitted per scene as t = K·(a + b·P) + c·P·S "
        "(K renders, P pixels, S samples per pixel in all) to every Cycles render of that scene: the ladder, "
        "two probes at twice the width and height (1 and 16 spp), and for Sibenik the pixel-scaling "
        "series up to 1280×720 (section *Scaling*), which is what justifies scaling by pixel count. "
        "Headline and plot times of Cycles at a pixel count other than the ladder's come from that fit; "
        "its residuals are in each scene's section.")
    if cfg["quick"]:
        add("* **QUICK run**: every resolution, ladder and repeat count is cut to a smoke test; "
            "the numbers only show that the pipeline works.")
    add("")
    add("### What was scaled down to fit the run in an hour on 2 cores, and why")
    add("")
    add("AOV runs on Mesa llvmpipe here (the CPU), at about 1 M kernel pairs per second (*The limit*), "
        "so its passes take seconds, not milliseconds, and the run is planned around them:")
    add("")
    ew = cfg["eval_width"]
    small = [f"{SCENE_TITLES.get(k, k)} at {v} px wide" for k, v in ew.items() if v < 320 and k in results["scenes"]]
    add(f"* Method tables at the references' 320×180, except {', '.join(small) or 'none'} (aligned, "
        "a subset of the reference's pixels): the bunny's 69k small triangles put about 3,000 prism "
        "fragments on each pixel, about 50 s per linear pass at 320×180.")
    add(f"* 1280×720 passes only for {', '.join(SCENE_TITLES.get(s, s) for s in cfg['hd_scenes'])}: the "
        "bunny would take about a quarter of an hour per linear pass there.")
    add(f"* Cycles ladders at {cfg['cycles_width']} px wide, the {', '.join(str(n) for n in cfg['ladder'] if n >= cfg['high_from'])} "
        f"spp rungs at {cfg['cycles_width_high']} px wide (a Cycles pixel's error at N samples does not "
        "depend on the resolution, but on the pixels its samples straddle an edge on, which the rung's "
        "own footprint leaves out; its time is scaled by the measured time model).")
    add(f"* Pixel scaling with {cfg['pixel_runs']} run per point (a pass at 8 MP is about two minutes); "
        f"triangle scaling with {cfg['tri_runs']} runs at {cfg['tri_width']} px wide, step falloff.")
    add(f"* Texture bakes: errors at {cfg['texture_eval_size']}² (the size of their references); "
        f"{cfg['texture_size']}² timed with 1 run, linear only.")
    add("* The curtains' linear reference hit its 240 s budget: one seed's noise 0.010 (the others "
        "≤ 0.006); the noise removal accounts for it, but its RMSEs are less certain (±~0.001).")
    add("")


def scene_sections(add, results):
    add("## Per scene")
    add("")
    for name, e in results["scenes"].items():
        model = scene_model(results, name)
        add(f"### {SCENE_TITLES.get(name, name)}")
        add("")
        add(f"{e['triangles']:,} triangles in {e['objects']} object(s), δ = {e['delta']:g}; reference "
            f"`{e['reference']}` ({e['ref_width']}×{e['ref_height']}, noise of one seed: step "
            f"{e['reference_noise_step']:.4f}, linear {e['reference_noise_linear']:.4f}); load "
            f"{e['seconds_load']:.2f} s, extract {e['seconds_extract']:.2f} s (not in the cells).")
        art = e.get("artifact_pixels") or {}
        if any(art.values()):
            add(f" BVH referee: {art.get('step', 0)} (step) and {art.get('linear', 0)} (linear) reference "
                "pixels where Cycles is contradicted; *RMSE trusted* leaves them out.")
        add("")
        add("| method | pixels | seconds | prepare | G-buffer | volumes | readback | upsample | prisms | RMSE | RMSE trusted | p99 | bias |")
        add("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
        for r in e["rows"]:
            if r["kind"] != "aov":
                continue
            add(f"| {r['label']} | {r['width']}×{r['height']} | {f3(r['seconds'])} | {ms(r['seconds_prepare'])} ms "
                f"| {ms(r['seconds_gbuffer'])} ms | {ms(r['seconds_volumes'])} ms | {ms(r['seconds_readback'])} ms "
                f"| {ms(r['seconds_upsample'])} ms | {r['prisms']:,} | {r['rmse']:.4f} | {trusted_text(r)} | {r['p99']:.3f} | {r['bias']:+.4f} |")
        add("")
        add("| Cycles | spp | renders | pixels | seconds (measured) | RMSE | RMSE trusted | p99 | bias | runs' RMSE |")
        add("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
        for r in e["rows"]:
            if r["kind"] != "cycles":
                continue
            add(f"| {r['falloff']} | {r['samples']} | {r['renders']} | {r['width']}×{r['height']} | {f3(r['seconds'])} "
                f"| {r['rmse']:.4f} | {trusted_text(r)} | {r['p99']:.3f} | {r['bias']:+.4f} | "
                + ", ".join(f"{x:.4f}" for x in r.get("rmse_all", [])) + " |")
        add("")
        if model:
            add(f"Cycles time model: a = {model['a']:.3f} s per render, b = {model['b'] * 1e6:.3f} µs per pixel "
                f"per render, c = {model['c'] * 1e6:.4f} µs per sample; over {model['points']} renders the "
                f"residual is {100 * model['median_rel_residual']:.0f} % median, {100 * model['max_rel_residual']:.0f} % max.")
            probes = [r for r in e["rows"] if r["kind"] == "cycles_probe"]
            if probes:
                add(" Probes (step, measured vs model): " + "; ".join(
                    f"{p['width']}×{p['height']} {p['samples']} spp {p['seconds']:.3f} s vs "
                    f"{model_seconds(model, p['width'] * p['height'], 1, p['samples']):.3f} s" for p in probes) + ".")
        add("")


def scaling_sections(add, results):
    add("## Scaling")
    add("")
    ts = results.get("triangle_scaling")
    if ts:
        rows = ts["rows"]
        slope = slope_of([r["triangles"] for r in rows], [r["seconds"] for r in rows])
        add(f"**Triangles.** The bunny decimated to {ts['bunny_triangles']:,} triangles (Blender's Decimate "
            f"modifier on the {ts['full_bunny']:,}-face original), instanced n×n on one floor "
            "(a TriangleSoup built from arrays, one object per copy, 2.2 m apart), the camera pulled back n× "
            f"along its line of sight so that the grid fills the same frame; δ = {ts['delta']} fixed, "
            f"{ts['falloff']} falloff, {rows[0]['width']}×{rows[0]['height']}. Fitted log-log slope of "
            f"seconds against triangles: **{slope:.2f}**.")
        add("")
        add("| grid | triangles | prisms drawn | seconds | prepare | G-buffer | volumes |")
        add("| --- | --- | --- | --- | --- | --- | --- |")
        for r in rows:
            add(f"| {r['grid']}×{r['grid']} | {r['triangles']:,} | {r['prisms']:,} | {f3(r['seconds'])} "
                f"| {ms(r['seconds_prepare'])} ms | {ms(r['seconds_gbuffer'])} ms | {ms(r['seconds_volumes'])} ms |")
        add("")
        first, last = rows[0], rows[-1]
        add(f"Reading: {verdict(slope, 'independent of triangle count', 'linear in the triangle count')}. "
            f"From {first['triangles']:,} to {last['triangles']:,} triangles the volumes went from "
            f"{first['seconds_volumes']:.2f} s to {last['seconds_volumes']:.2f} s and *prepare* (camera space, "
            f"culling, upload: CPU work per triangle) from {first['seconds_prepare']:.2f} s to "
            f"{last['seconds_prepare']:.2f} s. Each copy is smaller on screen, so its prisms cover less, but "
            "a prism's depth test rejects the receivers on one side of it only (in front, with entry "
            "faces): the rows of bunnies seen through the nearer rows' prisms are shaded by them too, and "
            "that depth complexity grows with the grid. The other reading of 'more triangles' (the same surface tessellated finer at the same "
            "δ) costs in proportion: every triangle's prism covers at least the δ-ball around it, so the pairs "
            "per pixel grow as (δ / triangle size)²: compare the pairs per pixel of Sibenik and the bunny "
            "under *The limit*.")
        add("")
    ps = results.get("pixel_scaling")
    if ps:
        rows = ps["rows"]
        slope = slope_of([r["pixels"] for r in rows], [r["seconds"] for r in rows])
        slope_v = slope_of([r["pixels"] for r in rows], [r["seconds_volumes"] for r in rows])
        add(f"**Pixels.** {SCENE_TITLES.get(ps['scene'], ps['scene'])}, {ps['falloff']} falloff, 16:9 from "
            f"{rows[0]['pixels'] / 1e6:.2f} to {rows[-1]['pixels'] / 1e6:.2f} MP. Fitted log-log slope: "
            f"**{slope:.2f}** for the whole pass, {slope_v:.2f} for the volumes alone. The paper's claim, "
            f"linear in pixels: {'confirmed' if abs(slope - 1) < 0.1 else ('sublinear here' if slope < 1 else 'superlinear here')}"
            + ("; likely because llvmpipe shades fragments in 4×4 blocks and at a low resolution each "
               "prism covers few pixels, so more of its blocks are partly empty (and each prism's "
               "vertex processing and setup is paid whatever its size); not measured separately"
               if slope < 0.9 else "") + ".")
        add("")
        add("| pixels | MP | seconds | volumes | G-buffer | prepare | readback |")
        add("| --- | --- | --- | --- | --- | --- | --- |")
        for r in rows:
            add(f"| {r['width']}×{r['height']} | {r['pixels'] / 1e6:.2f} | {f3(r['seconds'])} | {ms(r['seconds_volumes'])} ms "
                f"| {ms(r['seconds_gbuffer'])} ms | {ms(r['seconds_prepare'])} ms | {ms(r['seconds_readback'])} ms |")
        add("")
    cs = results.get("cycles_scaling")
    if cs:
        add("**Cycles against pixels** (Sibenik, step, the justification for scaling Cycles' times by "
            "pixel count):")
        add("")
        add("| spp | " + " | ".join(f"{r['width']}×{r['height']}" for r in cs if r["samples"] == cs[0]["samples"]) + " | log-log slope |")
        add("| --- | " + " | ".join("---" for r in cs if r["samples"] == cs[0]["samples"]) + " | --- |")
        for n in sorted({r["samples"] for r in cs}):
            rr = [r for r in cs if r["samples"] == n]
            add(f"| {n} | " + " | ".join(f"{r['seconds']:.3f} s" for r in rr)
                + f" | {slope_of([r['pixels'] for r in rr], [r['seconds'] for r in rr]):.2f} |")
        add("")
        add("The slope tends to 1 as the sampling work dominates the per-render overhead: the time model's "
            "split into a per-render constant, a per-pixel term and a per-sample term is what the "
            "headline uses (fit and residuals per scene above).")
        add("")


def verdict(slope, flat_claim, linear):
    if slope < 0.15:
        return f"slope {slope:.2f}: {flat_claim}, as the paper claims"
    if slope < 0.85:
        return f"slope {slope:.2f}: neither {flat_claim} (the paper's claim) nor {linear}"
    return f"slope {slope:.2f}: {linear}; the paper's claim ({flat_claim}) does not hold here"


def slope_of(x, y):
    x, y = np.log(np.asarray(x, float)), np.log(np.asarray(y, float))
    return float(np.polyfit(x, y, 1)[0]) if len(x) >= 2 else float("nan")


def limit_section(add, results):
    lim = results.get("limit")
    others = results.get("limit_other") or []
    if not lim:
        return
    add("## The limit: the bare kernel on this GL")
    add("")
    for falloff in ("linear", "step"):
        mk = lim.get(f"micro_{falloff}")
        if mk:
            add(f"* Microbenchmark, {falloff}: a full-screen pass over {lim['scene']}'s {lim['width']}×{lim['height']} "
                f"G-buffer where each of its {lim['covered_pixels']:,} covered pixels evaluates the same "
                f"{mk['triangles_per_pixel']} triangles within δ (the full kernel path, no divergence): "
                f"**{mk['pairs_per_second'] / 1e6:.2f} M pairs/s**.")
    skip = lim.get("micro_skip")
    if skip:
        add("* SIMD branches (`kernel_limit.skip_rates`: the step microbenchmark's loop of 16 triangles "
            "under a test, full screen): "
            + ", ".join(f"{label} {1000 * seconds:.1f} ms" for label, seconds in skip.items())
            + ". A branch that no lane of a block of fragments takes is skipped, so a test saves where "
            "whole blocks agree; where the lanes of every block disagree it saves nothing.")
    add("")
    add("The table measures the triangle kernel: the scenes' triangles each as its own prism (quad pairs "
        "off; the default pass draws coplanar pairs as one quad prism, *Performance work*).")
    add("")
    add("| scene | pixels | prisms | pairs (fragments on covered pixels) | per pixel | raster+blend only | "
        "falloff | pass (volumes) | pairs/s | of the bare kernel | contributing pairs | contributing pairs/s "
        "| of the bare kernel |")
    add("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for L in [lim] + others:
        for falloff in ("linear", "step"):
            p = L.get(f"pass_{falloff}")
            mk = lim.get(f"micro_{falloff}")
            if not p:
                continue
            frac = p["pairs_per_second"] / mk["pairs_per_second"] if mk else None
            useful = (f"{100 * p['contributing'] / p['seconds'] / mk['pairs_per_second']:.0f} %"
                      if mk else "–")
            add(f"| {SCENE_TITLES.get(L['scene'], L['scene'])} | {L['width']}×{L['height']} | {L['prisms']:,} | "
                f"{L['pairs']:,.0f} | {L['pairs_per_covered_pixel']:.0f} | {L['count_seconds']:.3f} s | {falloff} | "
                f"{p['seconds']:.3f} s | {p['pairs_per_second'] / 1e6:.2f} M | "
                f"{'–' if frac is None else f'{100 * frac:.0f} %'} | "
                f"{100 * p['contributing'] / max(1, L['pairs']):.0f} % | "
                f"{p['contributing'] / p['seconds'] / 1e6:.2f} M | "
                f"{useful} |")
    add("")
    add("*Of the bare kernel*: the pass's rate over the microbenchmark's. Over all pairs it can pass "
        "100 %, since most pairs return early; over the contributing pairs (the useful work) it says how "
        "much of the kernel's throughput the pass turns into occlusion.")
    add("")
    lines = []
    for L in [lim] + others:
        dp = L.get("default_pairs") or {}
        parts = []
        for kind, words in (("exact", "without levels of detail"), ("levels", "with levels of detail")):
            d = dp.get(kind)
            if not d:
                continue
            useful = ", ".join(f"{100 * d[f'contributing_{f}'] / max(1.0, d['pairs']):.0f} % {f}"
                               for f in ("linear", "step") if f"contributing_{f}" in d)
            parts.append(f"{d['pairs_per_covered_pixel']:,.0f} pairs per covered pixel {words} "
                         f"({d['prisms']:,} prisms; contributing: {useful})")
        if dp.get("exact") and dp.get("levels"):
            parts.append(f"÷{dp['exact']['pairs'] / max(1.0, dp['levels']['pairs']):.1f} with levels")
        if parts:
            lines.append(f"{L['scene'].capitalize()} at {L['width']}×{L['height']}: " + "; ".join(parts) + ".")
    if lines:
        add("**The default pass's pairs** (`kernel_limit.default_pairs`: the prisms as the pass draws them, "
            "quad pairs and each prism with the box of its shell, counted as above; *contributing*: the "
            "fragments of the real pass that add anything, by an occlusion query around its prism draws, "
            "`PassOptions.count_fragments`):")
        add("")
        for line in lines:
            add(f"* {line}")
        add("")
    add("Where the rest goes: the prisms are boxes around each triangle's δ-neighbourhood drawn with "
        "a depth test that rejects the receivers on one side of them only (in front: entry faces; "
        "behind: exit faces, chosen per prism where the pixels are many, *Performance work*), so "
        "most fragments the kernel is run on are receivers seen through a prism, in a box "
        "corner outside the δ-ball, or with the triangle below their tangent plane; they return 0 (*contributing pairs* is the fraction that adds "
        "anything). On llvmpipe such fragments are not free: the shader runs as SIMD over blocks of "
        "fragments, and a branch, an early return or a `discard` skips code only where no lane of "
        "the block needs it (*SIMD branches* above). The kernel's early-outs (the polygon beyond δ, "
        "nothing above the tangent plane) already skip so where whole blocks agree; at a box's "
        "outline and where receivers of different surfaces meet, a block's lanes disagree and run "
        "the whole path. Measured on Sibenik at 1280×720 (linear, entry faces "
        "only; shaders with parts removed, one process each): of the volumes' 3.7 s, rasterizing the "
        "boxes with every fragment rejected by the depth test takes 0.25 s, a shader that only reads "
        "the G-buffer and adds 0 takes 0.42 s, the kernel about 1.75 s, the masks 1.16 s and their "
        "atomics 0.35 s. "
        "Of the 37 M fragments the depth test passes (40 a pixel), 52 % are receivers behind the box, "
        "5 % in a corner outside the ball, 28 % inside it with nothing to add, 15 % contribute. So "
        "the time follows the fragments the depth test passes; a test inside the shader (the point "
        "inside the box, the ball, the tangent plane) saves nothing measurable. Rasterization and "
        "blending alone (*raster+blend only*: the same prisms with a shader that adds 1) are a small "
        "part; the pass's G-buffer, preparation and readback are in each scene's table.")
    add("")


def union_section(add, results, heads):
    """The union rule against the per-object rule it replaced: error, time, and speed-up against
    Cycles, from the same run's rows."""
    before = {(h["scene"], h["row"]["resolution"], h["row"]["falloff"]): h
              for h in headline_rows(results, BEFORE) if h["row"]["sparse"] == 1}
    pairs = [(h, before.get((h["scene"], h["row"]["resolution"], h["row"]["falloff"]))) for h in heads
             if h["row"]["sparse"] == 1]
    pairs = [(a, b) for a, b in pairs if b is not None]
    if not pairs:
        return
    add("### The union rule against the per-object rule it replaced")
    add("")
    add("Same run, same cells: *per object* is the default before the union rule (per-object sums, "
        "front or back, combined as independent occluders); *union* counts each direction once "
        "(`core/raymask.py`). Its cost is the time ratio; its gain the error's and the speed-up's.")
    add("")
    add("| scene | pixels | falloff | per object s | union s | cost | per object RMSE | union RMSE | "
        "per object speed-up | union speed-up |")
    add("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for a, b in sorted(pairs, key=lambda p: (list(results["scenes"]).index(p[0]["scene"]),
                                             p[0]["row"]["resolution"], p[0]["row"]["falloff"])):
        ra, rb = a["row"], b["row"]
        t = "ᵗ" if a["trusted"] else ""
        add(f"| {SCENE_TITLES.get(a['scene'], a['scene'])} | {ra['width']}×{ra['height']} | {ra['falloff']} | "
            f"{f3(rb['seconds'])} | {f3(ra['seconds'])} | {ra['seconds'] / rb['seconds']:.2f}× | "
            f"{b['rmse']:.4f}{t} | {a['rmse']:.4f}{t} | "
            f"{ratio_text(b['ratio'], b['relation'], results['config']['ladder'][-1])} | "
            f"**{ratio_text(a['ratio'], a['relation'], results['config']['ladder'][-1])}** |")
    add("")


def sibenik_bakes(add):
    """Sibenik's every-vertex and 1024² texture bakes beside Cycles (bench/bake_targets.py writes
    them: a Cycles bake of every vertex at 256 samples takes minutes, so it has its own script)."""
    path = Path(__file__).resolve().parent / "bake_targets.json"
    if not path.is_file():
        return
    data = json.loads(path.read_text())
    sib = data.get("sibenik")
    if not sib or not sib.get("rows"):
        return
    add(f"Sibenik (`bench/bake_targets.py`, run {data.get('date', '?')} on this machine, "
        f"{data.get('gl_renderer', '?')}; its own table and method in `bench/bake_targets.md`): "
        f"every vertex ({sib.get('vertices', 0):,}) and the floor's {sib.get('size', 1024)}² texture, "
        f"δ = {sib.get('delta')}, against Cycles at {sib.get('reference_samples', '?')} samples × 2 seeds "
        "(noise removed), beside Cycles bakes of the same targets:")
    add("")
    add("| method | target | seconds | RMSE |")
    add("| --- | --- | --- | --- |")
    for r in sib["rows"]:
        rmse = r.get("rmse")
        add(f"| {r.get('method')} | {r.get('target')} | {f3(r.get('seconds'))} | "
            + (f"{rmse:.4f} |" if isinstance(rmse, (int, float)) and rmse == rmse else "– |"))
    add("")


def bakes_section(add, results):
    add("## Vertex and texture bakes")
    add("")
    sibenik_bakes(add)
    b = results.get("bakes")
    if not b or not b.get("rows"):
        add("TODO: not measured in this run" + (f" ({b['missing']})" if b and b.get("missing") else "") + ".")
        add("")
        return
    add("Issue 3's bakes (`core/bake_targets.py` through `tests/bake_scenes.py`, the scenes of its "
        "references): every vertex of the listed objects, and the texture of one object through its UV "
        "map. Seconds are the whole bake after the scene is prepared (receivers, occluders from the "
        "soup, the gather); error against `tests/references/cycles_bake_<scene>.npz` where it exists "
        "(its texture reference is 128², so error is given at 128² and the larger texture is timed once, "
        "linear, without error: TODO, a 1024² reference).")
    add("")
    add("| scene | target | falloff | receivers | seconds | RMSE | p99 | bias |")
    add("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in b["rows"]:
        if r.get("failed"):
            add(f"| {r['scene']} | {r['target']} | – | – | FAILED: {r['failed']} | | | |")
            continue
        e = r.get("error")
        add(f"| {r['scene']} | {r['target']} | {r['falloff']} | {r['receivers']:,} | {f3(r['seconds'])} | "
            + (f"{e['rmse']:.4f} | {e['p99']:.3f} | {e['bias']:+.4f} |" if e else "TODO: no reference | | |"))
    add("")


def perf_section(add, results):
    add("## Performance work: each optimisation on and off, same run")
    add("")
    rows = results.get("optimisations") or []
    if not rows:
        add("Not measured in this run (phase `optimisations` skipped or failed).")
        add("")
        return
    r0 = rows[0]
    add(f"{r0['scene'].capitalize()}'s camera pass at {r0['width']}×{r0['height']}, median of "
        f"{len(r0['seconds_all'])} runs, the variants interleaved run by run (`run_optimisations`); "
        "every variant is exact (its image against its rule's default's: *max diff*, float32 "
        "rounding; the per-object rows against the per-object default, the union rows against the "
        "union default); the before rows and the arctangents row use kernels kept in `bench/baseline/`. The union rows "
        "show the union rule's cost against the per-object default in the same interleaved run.")
    add("")
    add("| falloff | variant | seconds | × before | prepare | G-buffer | volumes | readback | prisms | triangles drawn | GPU MB | max diff |")
    add("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        label = r["label"] + (" **(default)**" if r.get("default") else "")
        add(f"| {r['falloff']} | {label} | {f3(r['seconds'])} | {r['speedup_vs_before']:.2f}× | "
            f"{f3(r['seconds_prepare'])} | {f3(r['seconds_gbuffer'])} | {f3(r['seconds_volumes'])} | "
            f"{f3(r['seconds_readback'])} | {r['prisms']:,}"
            + (f" ({r['quad_prisms']:,} quads)" if r.get("quad_prisms") else "")
            + (f", {r['prisms_reaching']:,} drawn" if r.get("prisms_reaching", r["prisms"]) < r["prisms"] else "")
            + f" | {r['triangles_drawn']:,} | "
            f"{r['gpu_bytes'] / 2**20:.0f} | {r['max_diff_vs_now']:.1e} |")
    add("")
    add("What each one is:")
    add("")
    add("* **Union rule, masks by the edge table** (`core/raymask.py`, `shaders/aov_mask.glsl`): each "
        "contributing fragment also finds which of the receiver's 256 fixed rays its polygon blocks and "
        "ORs them into the pixel's mask with image atomics; the resolve takes S·U/B. The edge table "
        "(per direction of a hemisphere map, the rays surely and maybe inside a plane of that normal) "
        "leaves only the rays that may pass all of a polygon's edges to the exact test: the same bits "
        "as testing every ray (*every ray tested*), several times faster on llvmpipe.")
    add("* **The kernel's own arctangent** (`aov_atan2` in `shaders/aov_kernel.glsl`; off: "
        "*defaults with GLSL's atan*): its octant reduction and a least-squares odd polynomial of "
        "atan on [0, 1] (4e-8 rad, under float32's ulp of π/4; Mesa's lowering of `atan(y, x)` "
        "divides twice and is 3e-6 rad off), and one arctangent for each edge's two circle arcs (they "
        "turn the same way by less than π together, so their angles add as the argument of their "
        "product). The kernel spends a quarter of its time in arctangents; see *The limit* for the "
        "bare kernel's rate. Sibenik's pass without compensation is 12 times closer to the float64 "
        "kernel with it (5e-7 against 6e-6 at worst, 52 pixels at 320×180); its *max diff* here is "
        "larger than rounding at a few pixels where a triangle's occlusion is 0 in one kernel and a "
        "hair above it in the other: only then are its rays added to the union's masks (S·U/B).")
    add("* **Exit faces where the G-buffer sees the receivers behind a prism** "
        "(`prisms.prisms_seen_through`, the `face_choice` option): entry faces reject the receivers in "
        "front of a prism, exit faces those behind it; after the G-buffer, nine points of each box "
        "(its corners and centre) are looked up in it, and a prism with more receivers behind it than "
        "in front (a column's triangle seen against the far wall) is drawn by its exit faces. Either "
        "is exact (the same image to float32 rounding: the order of the additions changes). On "
        "llvmpipe a fragment the depth test rejects costs only its rasterization, while one it "
        "passes costs the kernel's whole path (see *The limit*). The choice costs about 3 µs of CPU "
        "a prism and saves in proportion to the pixels a prism covers, so the pass makes it only "
        "where the pixels are at least `pass_options.FACE_CHOICE_PIXELS` (8) times the prisms "
        "(here: Sibenik at 1280×720; not at the headline's 320×180, nor on the bunny's 160×90).")
    add("* **Entry faces** (`prisms.prisms_containing_eye`): a prism that does not contain the eye "
        "is drawn by its front faces with the depth test *face in front of the receiver*, so the "
        "hardware rejects the receivers in front of it (before: back faces behind the receiver, which "
        "shades every receiver in front of the prism, e.g. a column hiding it). Prisms around the eye "
        "keep the back faces; depth clamp keeps faces cut by the near or far plane.")
    add("* **Closed-form clip, branch-free arcs** (`shaders/aov_kernel.glsl`): the tangent-plane clip "
        "writes its polygon without run-time array indices, and each edge of the ball contour is one "
        "chord and two arc angles whatever its case; the arcs' angles are taken from directions (no "
        "point of the circle is normalized) and their vectors telescope around the closed contour "
        "into the chords'. On llvmpipe a store at a run-time index is a per-lane scatter and every "
        "branch of a SIMD block runs, so both shorten the path every fragment pays; the results are "
        "the same within float32 rounding.")
    add("* **Coplanar pairs as quad prisms** (`core/quads.py`, `aov_occlusion_quad` in "
        "`shaders/aov_kernel.glsl`): two consecutive triangles of the soup that share an edge and make "
        "a planar (to 1e-6 of their size) convex quad are drawn as one prism, whose kernel clips the "
        "quad as one polygon (up to 5 corners) and integrates its 5 contour edges instead of twice 4. "
        "Exact, as every term of the kernel is an integral over the polygon (the float64 twin is the "
        "sum over the two triangles, `kernel.quad_occlusion`); one prologue, one rasterization and "
        "fewer edges per covered pixel. Only neighbours are tried (a polygon's loop triangles are "
        "consecutive): O(n), no sort, the pairs cached by the soup's digest and timed in *prepare*.")
    add("* **One-sided boxes stop behind their plane** (the back-facing cull, `prism_box.glsl`): a "
        "one-sided triangle (closed meshes) occludes only receivers in front of it, so its box ends "
        "just behind its plane (by the frame's rounding) instead of δ behind it; the receivers behind "
        "are never rasterized. Same bits (the kernel returned 0 there). Sibenik is 98 % two-sided, so "
        "this shows on the sample scenes (boxes, room: 15–18 % less volume time).")
    add("* **Receiver bounds cull** (`prisms.prisms_reaching_receivers`): after the G-buffer, "
        "the bounding box of the receiving pixels (camera space, grown by δ) bounds where an occluder "
        "can matter; a triangle outside it is 0 at every receiver and its prism is not drawn. The "
        "δ-expanded frustum bounds the same from the camera's side (on in every row); this bounds it "
        "from the scene's (the wall closing the view, the floor under it). The G-buffer's positions "
        "are read back before the volumes instead of after, so it costs one min/max over the pixels. "
        "Off by default (`pass_options.RECEIVER_CULLING`, the `receiver_culling` option): on these "
        "scenes it culls under 1 % of the prisms the frustum keeps (its row's *drawn* count), as the "
        "nave's far wall and floor are in the frustum anyway, and it costs more than that saves.")
    add("* **Prepared view and GPU buffers reused** (`prepared_view.prepare`, "
        "`CameraPassRenderer._vertex_buffer`): the camera-space triangles, culling, quad pairs, "
        "occluder arrays and groups are kept by a digest of the soup and the view, and the renderer "
        "keeps the view's vertex buffers (G-buffer triangle chunks, prism instances; at most 256 MB), "
        "so another bake or frame of unchanged geometry from the same view (another falloff, the "
        "viewport redrawing, a sparse pass's fine G-buffer) skips both; the row after it uploads the "
        "buffers again (on llvmpipe an upload is a memory copy: tens of ms). Every other table of "
        "this report is timed cold.")
    add("* **Frustum culling** (`view.cull_for_camera`, on in every other row): triangles outside the "
        "view are not rasterized and prisms more than δ outside it are not drawn.")
    add("* **Bounded memory**: prisms go to the GPU in draws of 8,192 at 1280×720 and above (more below, "
        "next item) and G-buffer triangles in draws of 262,144, so vertex buffers stay under 32 MB at "
        "any triangle count; the pass's textures take 48 bytes a pixel (*GPU MB*: the peak of both; "
        "8 MP: ~390 MB).")
    add("* **Draws as large as the pixels allow** (`pass_options.prisms_per_draw`): a draw's time goes "
        "with the pixels its prisms cover, so below 1280×720 a draw takes 8,192 prisms times how many "
        "times fewer pixels the pass has (at most 131,072), and the time between progress steps stays "
        "about what it is at 1280×720. llvmpipe spends ~3 ms on a draw apart from its prisms (its "
        "vertex work runs on the calling thread): the bunny subdivided to 1.7M triangles (1.9M "
        "prisms) at 160×90 took 237 draws and 5.7–5.9 s of volumes, 15 draws 4.2 s; at 320×180 "
        "Sibenik's pass 0.77 → 0.71 s and the curtains' 1.47 → 1.41 s (A/B, 3 runs each). At "
        "1280×720 nothing changes (the draws' size made no difference there, below). "
        "**Boxes as one triangle strip** (`prisms.BOX_STRIP`, 14 corners): the vertex shader runs 14 "
        "times an instance instead of 36 (llvmpipe shades every index of an instanced draw): the "
        "boxes' fixed cost (the pass at 16×9) 0.22 → 0.16 s for the bunny's 91k prisms, 2.64 → "
        "2.45 s for 1.9M; together, the bunny's default pass 1.40 → 1.31 s (step, 160×90).")
    add("* **Preparation on two cores, per coordinate** (`core/beside.py`, `view`, `lod`, "
        "`gather_plan`): with levels of detail the mesh's levels (a function of the soup alone) are "
        "built on a second thread while the caller's does the view's camera space, culling, depth "
        "range and quad pairs (numpy leaves the interpreter lock in its loops; without levels the "
        "quad pairs go beside); the per-triangle arithmetic runs on arrays of length n, one "
        "coordinate at a time (numpy's loops over an (n, 3) array run 3 elements at a time: a "
        "subtraction or reduction there is 3-10x slower), in pieces of 131,072 triangles; the "
        "longest edges are measured once. Same bits (the prepared views' fingerprints and the "
        "vertex bake's values unchanged). Cold *prepare*, interleaved A/B against the commit "
        "before (median of 15 runs; 4 for the 1.7M bunny): the bunny 0.26 → 0.16 s, Sibenik 0.18 "
        "→ 0.10 s, the curtains 0.14 → 0.10 s, the bunny subdivided to 1.7M triangles 6.9 → 3.4 s; "
        "the gather's cell keys by shifts and its candidate filter per coordinate: Sibenik's "
        "every-vertex bake 14.4 → 13.3 s (2 runs each).")
    add("* **Early-outs only where exact**: the kernel returns 0 for a triangle whose bounding ball "
        "(about its centroid) lies outside the δ-ball (the corners of its box; 2–6 % less CPU in three "
        "interleaved A/B runs, same bits), farther than δ from the "
        "receiver's plane, seen from behind when one-sided, entirely below the tangent plane, or with "
        "its clipped polygon outside the ball: each is a case where the integral is exactly 0.")
    add("* **Gather**: one kernel call per list entry with the corners swapped by selects (a `?:` "
        "between two calls ran both on SIMD lanes): the bunny's 128² texture bake 1.3× less CPU, same bits.")
    add("* Measured and not kept (A/B in one process, CPU time): the triangle's normal computed once "
        "per instance in the vertex shader (±1 %), `inversesqrt` normalizing (4 %, in the noise), "
        "the fan's solid angles as the argument of one complex product (slower), dropping the exact "
        "near-distance early-out (slower: a SIMD block whose lanes all return skips the rest); "
        "octagons in front of each triangle's bounding ball instead of boxes "
        "for small triangles (5 % fewer fragments on Sibenik, slower overall); a fast path for polygons whose "
        "corners are all inside the δ-ball (no roots, no arcs; an early return): Sibenik 1280×720 "
        "linear volumes 2.32 → 2.84 s, slower; the distance to the unclipped polygon tested before the "
        "clip: 2.68 → 3.89 s, slower (llvmpipe pays for every path a SIMD block may take); 8,192, "
        "65,536 or 1,048,576 prisms per draw: the same time (2.56 / 2.64 / 2.57 s) at 1280×720, so the finish "
        "between draws that keeps a cancel responsive costs nothing measurable there (below it, "
        "where prisms cover few pixels each, larger draws pay: *Draws as large as the pixels allow*); the receiver bounds cull "
        "on a grid instead of one box (a prism kept where a visible receiver's cell of a grid of half its "
        "reach, grown by 2 cells, meets its triangle's cells): it culls 10 % of the bunny's prisms "
        "(38 % with levels of detail), 8–13 % of Sibenik's and the curtains', and saves 1–10 % of the "
        "volumes' time (the culled prisms are the far sides', whose fragments the entry faces' depth "
        "test already rejects) for 0.1–1.5 s of CPU: not kept; again, each two-sided prism no larger than its reach drawn as the octagon in the tangent plane of its "
        "ball that faces the eye (0.57 of the box's screen area on the bunny; the same bits): the bunny's "
        "volumes 2.56 → 2.26 s (1.02 s with levels of detail, from 1.06), the curtains' 1.14 → 1.22 s "
        "and Sibenik's 0.43 → 0.49 s, as a tangent plane rejects fewer receivers in front than a box's "
        "faces: not kept. The union's masks (shaders with parts removed, bunny 160×90 step with levels: "
        "volumes ≈ 0.95 s, of which rasterizing, the G-buffer fetch and blending 0.21 s, the kernel "
        "≈ 0.49 s, the masks ≈ 0.27 s, their candidate loop 0.1 s of it; Sibenik 1280×720 linear: masks "
        "≈ 1.3 s, the loop ≈ 0.8 s): skipping the loop for rays surely blocked (surely inside every edge "
        "plane by the table's sure sets, the farthest corner within 98 % of the ray's length and the "
        "shell): Sibenik 3.1 → 3.7 s, the bunny no better (few of Sibenik's triangles end inside the "
        "δ-ball, and the fetches cost more than the loop saves); dropping the linear rays shorter than "
        "the plane's distance (rank masks from two delta swaps, no fetches): 28 % fewer candidates on "
        "Sibenik, the same time; two candidates a loop turn: 3.0 → 3.25 s. Levels of detail with cells of "
        "a whole inner radius on the nearer levels, or BIG 1.5–2: more prisms (88–136k) or more error "
        "(levels against exact 0.0025–0.0035 step), none faster at the same error; shells overlapping "
        "by 10–20 % of their inner radius (the union then counting the overlap once): the bias halves "
        "and the RMSE against exact grows (step 0.0023 → 0.0025–0.0026), not kept. The CPU's "
        "preparation of the 1.7M-triangle bunny is about half page faults on this VM (fresh large "
        "numpy temporaries: `GLIBC_TUNABLES=glibc.malloc.mmap_max=0` cuts its 18–21 s to 9–12.5 s, the "
        "70k bunny's 0.25 s to 0.23 s): a setting of the process, not of the add-on (Blender's own "
        "allocator is not glibc's), so not set. A second depth bound on every prism (each receiver's "
        "view depth in 255 slabs in the stencil buffer, one bit-plane pass each, and each prism drawn "
        "with the stencil test against its box's farthest slab, or its nearest for exit faces, in "
        "draws of one slab each through the GL library, as moderngl has no stencil state): it "
        "rejects the 25–41 % of the fragments the depth test passes that lie behind the box "
        "(curtains, bunny, Sibenik), but those are the kernel's cheapest, the near-distance "
        "early-out: without levels the bunny's volumes 2.74 → 2.60 s, with them 1.07 → 1.40 s "
        "(60 draws; 1.04 → 1.11 s with draws of at least 4,096 prisms), the curtains 1.24 → 1.25 s, "
        "Sibenik 1280×720 3.48 → 3.81 s: not kept.")
    add("* Measured and not kept, with the cost model of *The limit* (Sibenik 1280×720 linear unless "
        "said): a test inside the shader that discards the receivers outside the box before the "
        "kernel (the same image, the same time); each box drawn as one screen rectangle at its "
        "nearest depth (2 triangles instead of 12: the bunny's volumes 1.10 → 1.14–1.24 s, more "
        "fragments pass); hexaprisms (the triangle grown by δ as a hexagon): 11 % less screen area "
        "than the boxes (measured in numpy) for 20 triangles instead of 12, not built; sparse "
        "sampling with refinement (the pixels whose upsampled value is in doubt, 29 % at 1/2², "
        "computed exactly by a pass whose G-buffer keeps only them: 0.0020 RMSE from the full pass): "
        "the refinement alone took 2.4–2.6 s of the full pass's 3.7 s, as those pixels touch 44 % "
        "of the 4×4 blocks and the prisms crowd at the edges they lie on; alpha-masked triangles "
        "drawn apart from the opaque (whose program then skips the alpha lookups): no bench scene "
        "has alpha, and the order of the additions breaks the alpha-1-is-opaque bit-for-bit test; "
        "a level's kernel within its inner distance taken off by a second draw of its triangles in "
        "boxes of that reach (one kernel a fragment instead of two): the bunny's volumes the same "
        "(1.02 / 1.13 s step / linear against 1.01 / 1.15 s), as the smaller boxes' fragments cost "
        "what the second kernel did; 27 points of each box looked up for the face choice instead "
        "of 9: 1 % fewer fragments for three times its CPU; depth slabs in the stencil buffer (the "
        "receivers' depths cut into 32–200 slabs, each prism drawn with a stencil test that rejects "
        "the receivers beyond its box's far slab, entry faces, or nearer than its near slab, exit "
        "faces: both sides of the box rejected before shading, exact): Sibenik's volumes the same or "
        "slower (320×180: 0.50 → 0.64–0.75 s; 1280×720: 3.52 → 3.63–3.98 s), as the receivers a box "
        "passes lie just behind it (the surface it stands on, seen at a grazing angle), in its own "
        "slab; the stencil is early (a test that never passes leaves 0.37 s of 3.3 s); receivers on "
        "a prism's own plane (where its kernel is exactly 0) rejected by the stencil (254 plane ids "
        "from the G-buffer; 52 % of Sibenik's pixels, 23 % of its prisms): at most 10 % of the "
        "volumes' GPU time for 1.2 s of CPU at 1280×720, not kept; a fence instead of the finish "
        "after each draw (one draw in flight): the same time; the gather route for the bunny's "
        "camera pass (no prisms: each receiver loops over the triangles near it): 1.26–1.78 s of "
        "volumes against 1.08–1.16 s (69k triangles), 9.1–13.3 s against 6.4 s (1.7M).")
    add("")


# ----------------------------------------------------------------------------- the plot

def write_plot(results, path):
    panels = []
    colours = {"Cycles step": "grey", "Cycles linear": "blue"}
    for name, e in results["scenes"].items():
        model = scene_model(results, name)
        for tag in ("eval", "hd"):
            aov = [r for r in e["rows"] if r["kind"] == "aov" and r["resolution"] == tag]
            if not aov:
                continue
            w, h = aov[0]["width"], aov[0]["height"]
            series = []
            for falloff in ("step", "linear"):
                curve = cycles_curve(e, falloff)
                if curve and model:
                    series.append(plot.Series(f"CYCLES {falloff} 1-{curve[-1]['samples']} SPP",
                                              [model_seconds(model, w * h, r["renders"], r["samples"]) for r in curve],
                                              [score(e, r) for r in curve], colours[f"Cycles {falloff}"], "o"))
            sparse = sorted((r for r in aov if r["falloff"] == "linear" and r["rule"] == "exact"
                             and r["compensation"] == DEFAULT), key=lambda r: r["sparse"])
            if len(sparse) > 1:
                series.append(plot.Series("AOV LINEAR SPARSE 1,2,3,5", [r["seconds"] for r in sparse],
                                          [score(e, r) for r in sparse], "green", "+"))
            marks = {("linear", "exact", "union"): ("AOV LINEAR", "red", "x"),
                     ("step", "exact", "union"): ("AOV STEP", "orange", "x"),
                     ("linear", "exact", "objects"): ("LINEAR, PER OBJECT", "darkred", "o"),
                     ("step", "exact", "objects"): ("STEP, PER OBJECT", "olive", "o"),
                     ("linear", "exact", "none"): ("LINEAR, NO COMPENSATION", "purple", "o"),
                     ("step", "exact", "none"): ("STEP, NO COMPENSATION", "pink", "o"),
                     ("linear", "paper", "objects"): ("PAPER RULE LINEAR", "brown", "+"),
                     ("step", "paper", "objects"): ("PAPER RULE STEP", "cyan", "+")}
            for key, (label, colour, marker) in marks.items():
                rr = [r for r in aov if (r["falloff"], r["rule"], r["compensation"]) == key and r["sparse"] == 1]
                if rr:
                    series.append(plot.Series(label, [rr[0]["seconds"]], [score(e, rr[0])], colour, marker, False))
            panels.append(plot.Panel(f"{SCENE_TITLES.get(name, name)} {w}×{h}", series))
    plot.write_png(path, panels or [plot.Panel("NO DATA", [])], columns=3)
