"""The default on scenes no setting was tuned on, against Cycles, joined and split into loose parts.

    .venv/bin/python bench/untuned.py            # writes bench/untuned.md and bench/untuned.json
    .venv/bin/python bench/untuned.py teapot     # only the scenes named
    .venv/bin/python bench/untuned.py --save     # also tests/references/untuned_<scene>.npz

Every tolerance, radius and default of AOV was chosen on the bench's scenes (boxes, room, layers,
Sibenik, the bunny, the curtains). These are the other shared scenes (``tests/scenes.UNTUNED``:
the teapot, Suzanne and the Tudor house on a floor, the Cornell box from inside, the Sponza ivy's
leaf cards on a floor), each as it comes, δ about a sixth of its height, the camera pass at
320×180 with the default settings (exact rule, union, levels auto) as a new user gets it.

* RMSE against Cycles AO (its two half renders of SPP samples a pixel, ``cycles_check.cycles_truth``:
  noise removed) over every pixel both cover whose Cycles samples all hit one smooth surface
  (``compared_pixels``).
* Speed: Cycles' time to reach AOV's RMSE (one seed at LADDER samples, log-log between the rungs
  that bracket it; beyond the top rung a lower bound), divided by AOV's (median of RUNS cold runs).
* Joined vs loose parts: the scene's meshes split into their loose parts, one object each (Cycles
  does not care how geometry is split); RMSE of that image against the joined one, and against
  Cycles.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

BENCH = Path(__file__).resolve().parent
ROOT = BENCH.parent
sys.path[:0] = [str(ROOT), str(ROOT / "tests"), str(ROOT / "tests" / "references"), str(BENCH)]

import bpy  # noqa: E402

import report  # noqa: E402
import run_bench as rb  # noqa: E402

SPP = 1024               # Cycles' truth: two halves of SPP / 2
LADDER = (16, 64, 256, 1024)   # Cycles' samples a pixel for the speed comparison
RUNS = 3
WIDTH, HEIGHT = 320, 180
REFEREE_RAYS = 1024      # BVH rays a disputed pixel (tests/references/make_referee.py's rule)


def log(*args):
    print(time.strftime("%H:%M:%S"), *args, flush=True)


def cycles_artifacts(scene, cam, result, truth, mask, delta: float, falloff: str) -> np.ndarray:
    """(H, W) bool: the compared pixels where AOV and Cycles differ by more than the referee's
    threshold and Blender's BVH, from AOV's own receiver, differs from Cycles by more than it too
    (Cycles' AO rays hitting a coincident twin face: make_referee.py)."""
    from make_referee import THRESHOLD, bvh_accessibility, directions

    from aov_addon.core import camera as camera_model
    ys, xs = np.nonzero(mask & (np.abs(result.accessibility - truth) > THRESHOLD))
    bvh = bvh_accessibility(scene, bpy.context.evaluated_depsgraph_get(), result,
                            camera_model.normalized_world_from_camera(cam), ys, xs, delta,
                            directions(REFEREE_RAYS))[falloff]
    out = np.zeros(mask.shape, dtype=bool)
    bad = np.abs(bvh - truth[ys, xs]) > THRESHOLD
    out[ys[bad], xs[bad]] = True
    return out


def cycles_rung(scene, settings, samples: int):
    """(image (H, W) float64, seconds) of one Cycles estimate of the falloff's truth at ``samples``
    a pixel, one seed (the truth's distances, ``cycles_check.truth_distances``)."""
    from aov_addon.blender import cycles_ao
    from aov_addon.blender.cycles_check import truth_distances
    distances, per = truth_distances(settings, 2 * samples)
    total, seconds = 0.0, 0.0
    for i, distance in enumerate(distances):
        res = cycles_ao.render(scene, distance=float(distance), samples=per, seed=7000 + i,
                               width=WIDTH, height=HEIGHT, camera=scene.camera)
        total = total + res.ao.astype(np.float64)
        seconds += res.seconds
    return total / len(distances), seconds


REFERENCES = ROOT / "tests" / "references"


def save_truths(name: str, delta: float, truths: dict) -> Path:
    """The Cycles truths of a scene (per falloff: halves a, b, their least alpha and the view's
    footprint) as tests/references/untuned_<name>.npz, float16 like the camera references
    (test_untuned.py)."""
    arrays = {}
    for falloff, (a, b, alpha, footprint) in truths.items():
        arrays.update({f"{falloff}_a": a.astype(np.float16), f"{falloff}_b": b.astype(np.float16),
                       f"{falloff}_alpha": alpha.astype(np.float16), "footprint": footprint.astype(np.float16)})
    path = REFERENCES / f"untuned_{name}.npz"
    np.savez_compressed(path, **arrays, delta=np.float64(delta), width=np.int32(WIDTH), height=np.int32(HEIGHT),
                        samples=np.int32(SPP), blender_version=np.str_(bpy.app.version_string),
                        source=np.str_(f"bench/untuned.py: tests/scenes.py load_untuned({name!r})"))
    return path


def scene_rows(renderer, name: str, save: bool = False) -> list:
    import scenes
    from aov_addon.blender.cycles_check import compare, cycles_truth
    from aov_addon.blender.extract import camera_params, extract_soup
    from aov_addon.core.metrics import compared_pixels, error_stats
    from aov_addon.core.settings import BakeSettings
    scene = scenes.load_untuned(name, WIDTH, HEIGHT)
    delta = float(scene["aov_delta"])
    soup = extract_soup(bpy.context.evaluated_depsgraph_get())
    cam = camera_params(scene)
    rows, joined, truths = [], {}, {}
    for falloff in ("linear", "step"):
        settings = BakeSettings(delta, falloff)
        seconds, _, result = rb.time_aov(renderer, soup, cam, settings, 1, RUNS)
        a, b, alpha, truth_s, footprint = cycles_truth(scene, scene.camera, WIDTH, HEIGHT, settings, SPP)
        stats, _ = compare(result.accessibility, result.coverage, a, b, alpha, footprint)
        mask = compared_pixels(result.coverage, alpha, footprint)
        rungs = []
        for n in LADDER:
            img, sec = cycles_rung(scene, settings, n)
            rungs.append((n, sec, error_stats(img, a, b, mask)["rmse"]))
        c_s, relation, c_spp = report.reach(stats["rmse"], [(e, sec, n) for n, sec, e in rungs])
        reached = relation != ">"
        artifacts = cycles_artifacts(scene, cam, result, 0.5 * (a + b), mask, delta, falloff)
        trusted = error_stats(result.accessibility, a, b, mask & ~artifacts)
        joined[falloff], truths[falloff] = result, (a, b, alpha, footprint)
        rows.append(dict(scene=name, falloff=falloff, delta=delta, triangles=int(soup.valid.sum()),
                         objects=int(len(set(soup.object_index.tolist()))), pixels=int(mask.sum()),
                         seconds=seconds, rmse=stats["rmse"], bias=stats["bias"], p99=stats["p99"],
                         rmse_trusted=trusted["rmse"], artifacts=int(artifacts.sum()),
                         lod=bool(result.stats.get("lod")), truth_seconds=truth_s, rungs=rungs,
                         cycles_seconds=c_s, cycles_spp=c_spp, reached=reached, speedup=c_s / seconds))
        log(f"{name:10s} {falloff:6s} AOV {seconds:.3f}s rmse {stats['rmse']:.4f} (trusted {trusted['rmse']:.4f}, {int(artifacts.sum())} left out) bias {stats['bias']:+.4f}; "
            f"Cycles {c_spp:.0f} spp {c_s:.2f}s for it: {c_s / seconds:.1f}x")
    if save:
        log(f"{name}: wrote {save_truths(name, delta, truths)}")
    parts = scenes.split_loose_parts()
    soup_parts = extract_soup(bpy.context.evaluated_depsgraph_get())
    for row in rows:
        settings = BakeSettings(delta, row["falloff"])
        _, _, result = rb.time_aov(renderer, soup_parts, cam, settings, 1, RUNS)
        base = joined[row["falloff"]]
        both = base.coverage.astype(bool) & result.coverage.astype(bool)
        d = (result.accessibility - base.accessibility)[both].astype(np.float64)
        stats, _ = compare(result.accessibility, result.coverage, *truths[row["falloff"]])
        row.update(parts=parts, parts_vs_joined=float(np.sqrt(np.mean(d * d))), parts_rmse=stats["rmse"])
        log(f"{name:10s} {row['falloff']:6s} {parts} loose parts: against joined {row['parts_vs_joined']:.4f}, "
            f"against Cycles {stats['rmse']:.4f}")
    return rows


def markdown(rows: list, machine: str, missing: list) -> str:
    out = ["# The default on scenes nobody tuned it on", "",
           f"`.venv/bin/python bench/untuned.py` ({time.strftime('%Y-%m-%d', time.gmtime())}, {machine}): "
           f"the camera pass at {WIDTH}×{HEIGHT}, default settings, against Cycles AO at {SPP} samples a pixel "
           "in two halves (noise removed), over every pixel both cover whose Cycles samples all hit one "
           "smooth surface (`compared_pixels`). *Cycles s "
           f"for it*: one seed at {', '.join(map(str, LADDER))} samples, log-log between the rungs that bracket "
           f"AOV's RMSE (> : not reached at {LADDER[-1]}, a lower bound). AOV: median of {RUNS} cold runs. "
           "*Loose parts*: the meshes split into their loose parts, one object each. *RMSE ᵗ*: without the "
           f"pixels (*left out*) where Blender's BVH ({REFEREE_RAYS} rays from AOV's receiver, "
           "tests/references/make_referee.py's rule) contradicts Cycles.", "",
           "| scene | triangles | δ | falloff | levels | pixels | AOV s | RMSE | RMSE ᵗ | left out | bias | p99 | "
           "Cycles spp for it | Cycles s | speed-up | loose parts | parts vs joined | parts RMSE |",
           "| --- | ---: | ---: | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for r in rows:
        bound = "" if r["reached"] else "> "
        out.append(f"| {r['scene']} | {r['triangles']:,} | {r['delta']:g} | {r['falloff']} | "
                   f"{'on' if r['lod'] else 'off'} | {r['pixels']:,} | {r['seconds']:.3f} | {r['rmse']:.4f} | "
                   f"{r['rmse_trusted']:.4f} | {r['artifacts']} | "
                   f"{r['bias']:+.4f} | {r['p99']:.3f} | {bound}{r['cycles_spp']:.0f} | {bound}{r['cycles_seconds']:.2f} | "
                   f"{bound}{r['speedup']:.1f}× | {r.get('parts', '–')} | {r.get('parts_vs_joined', float('nan')):.4f} | "
                   f"{r.get('parts_rmse', float('nan')):.4f} |")
    if missing:
        out += ["", "Not in this run (no scene file here): " + ", ".join(missing) + "."]
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    import scenes
    from aov_addon.core.camera_pass import CameraPassRenderer
    args = list(argv if argv is not None else sys.argv[1:])
    save = "--save" in args
    names = [a for a in args if a != "--save"] or list(scenes.UNTUNED)
    renderer = CameraPassRenderer()
    machine = f"{renderer.ctx.info['GL_RENDERER']}, Blender {bpy.app.version_string} Cycles on the CPU"
    rows, missing = [], []
    for name in names:
        if not scenes.scene_available(name):
            missing.append(name)
            continue
        rows += scene_rows(renderer, name, save)
    (BENCH / "untuned.json").write_text(json.dumps(dict(rows=rows, missing=missing), indent=1) + "\n")
    (BENCH / "untuned.md").write_text(markdown(rows, machine, missing))
    print(markdown(rows, machine, missing))
    return 0


if __name__ == "__main__":
    sys.exit(main())
