"""Referee for the Sibenik vertex bake: where and why the AOV vertex bake and Cycles disagree.

    .venv/bin/python bench/vertex_referee.py [--cache out/bake_targets_cache] [--size 1024] [--rays 256]
        [--random 400] [--worst 200] [--out bench/vertex_referee]

Needs Cycles' per-corner Sibenik bakes at 256 samples, seeds 1 and 2, from
``bench/bake_targets.py`` (its Cycles cache). Picks ``--random`` face corners at random (seed 0)
and the ``--worst`` corners where our point-mode bake differs most from Cycles, and traces each
corner's receiver again with Blender's own BVH (``Scene.ray_cast``, an independent tracer), from
the point we bake (the corner ``TOL.corner_inset``·δ inside its face), ``--rays`` stratified
cosine-weighted directions about its shading normal, each from 1e-5 δ off the surface along the
face's geometric normal on the side the ray leaves to (as Cycles' rays start on the surface and
never hit it again), step falloff at δ:

* ``first hit``: 1 − the fraction of rays that hit anything within δ: the true accessibility at
  the point, what Cycles estimates (Cycles bakes a corner at a point nudged towards its
  triangle's centre, intern/cycles/kernel/integrator/init_from_bake.h, so the same one-sided
  limit up to the nudge's size).
* ``all crossings``: per object, the cosine-weighted mean number of surfaces each ray crosses
  within δ (re-cast 1e-5 δ past every hit, at most 16 per ray), combined as the engine combines objects,
  Π (1 − min(1, mean crossings)). That is what the kernel computes exactly: it adds up every
  triangle's clipped solid angle within an object, whether or not a nearer one hides it.

Our bake against each tells the kernel's error (ours vs all crossings) apart from the compensation's
(all crossings vs first hit: layers of one object behind each other, counted each time), and
Cycles against first hit tells Cycles' own artifacts (coincident twin faces hit at t ≈ 0).
Writes ``--out``.json and .md.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "bench"), str(ROOT / "tests"), str(ROOT / "tests" / "references")]

import bpy  # noqa: E402
from mathutils import Vector  # noqa: E402


MAX_CROSSINGS = 16      # surfaces counted per ray at most (a ray along a face could hit it forever)
STEP_PAST = 1e-5        # units of δ: how far past a hit the ray goes on


def main(argv=None) -> int:
    import bake_targets as bt
    import scenes
    from make_referee import directions, ray_origin

    from aov_addon.blender.extract import extract_soup
    from aov_addon.blender.receivers import link_to_soup
    from aov_addon.blender.vertex_bake import read_vertex_receivers
    from aov_addon.core.bake_targets import vertex_bake_steps, vertex_receivers
    from aov_addon.core.gather import GatherRenderer, Occluders
    from aov_addon.core.gl_context import create_context
    from aov_addon.core.settings import BakeSettings
    from aov_addon.core.steps import drive
    from aov_addon.core.tolerance import TOL

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cache", default=str(ROOT / "out" / "bake_targets_cache"))
    parser.add_argument("--size", type=int, default=1024, help="the texture size of the cached bakes' key")
    parser.add_argument("--rays", type=int, default=256)
    parser.add_argument("--random", type=int, default=400)
    parser.add_argument("--worst", type=int, default=200)
    parser.add_argument("--out", default=str(ROOT / "bench" / "vertex_referee"))
    args = parser.parse_args(argv)

    scene = scenes.load_sibenik()
    delta = float(scene["aov_delta"])
    cathedral, floor = bt.split_floor()
    dg = bpy.context.evaluated_depsgraph_get()
    meshes = read_vertex_receivers(dg, [cathedral, floor])
    soup = extract_soup(dg)
    link_to_soup(meshes, soup)
    settings = BakeSettings(delta, "step")
    occ = Occluders.from_soup(soup, settings)
    t0 = time.perf_counter()
    results, stats = drive(vertex_bake_steps(GatherRenderer(create_context()), meshes, occ, settings, "point"))
    seconds = time.perf_counter() - t0
    ours = np.concatenate([r.corner for r in results]).astype(np.float64)
    cache = bt.CyclesCache(args.cache, delta, args.size, [cathedral, floor])
    pairs = []
    for seed in (1, 2):
        path = cache.path("vertex", 256, seed)
        if not path.exists():
            raise SystemExit(f"{path} is missing: run bench/bake_targets.py --sibenik --cycles-only first")
        pairs.append(np.load(path)["corners"].astype(np.float64))
    cycles = 0.5 * (pairs[0] + pairs[1])
    # the point and normal each corner was baked at
    parts = [vertex_receivers(m, "point", inset=TOL.corner_inset * delta) for m in meshes]
    points = np.concatenate([p.positions[p.sample_receiver] for p in parts])
    normals = np.concatenate([p.normals[p.sample_receiver] for p in parts])
    geometric = np.concatenate([m.corner_face_normals()[p.sample_corner] for m, p in zip(meshes, parts)])
    rng = np.random.default_rng(0)
    random = rng.choice(len(ours), args.random, replace=False)
    worst = np.argsort(-np.abs(ours - cycles), kind="stable")[:args.worst]
    chosen = np.unique(np.r_[random, worst])
    local = directions(args.rays)
    names = [cathedral.name, floor.name]
    first = np.empty(len(chosen))
    crossings = np.empty((len(chosen), len(names)))
    t1 = time.perf_counter()
    for i, c in enumerate(chosen):
        n = normals[c] / np.linalg.norm(normals[c])
        t = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
        t /= np.linalg.norm(t)
        b = np.cross(n, t)
        g = geometric[c] if geometric[c] @ n >= 0.0 else -geometric[c]
        hit_any = 0
        count = np.zeros(len(names))
        for lx, ly, lz in local:
            d = lx * t + ly * b + lz * n
            origin = ray_origin(points[c], d, g, delta)
            travelled, o, hit_first = 0.0, origin, True
            for _ in range(MAX_CROSSINGS):
                if travelled >= delta:
                    break
                ok, loc, _nrm, _face, ob, _m = scene.ray_cast(dg, Vector(o), Vector(d), distance=delta - travelled)
                if not ok:
                    break
                step = (np.array(loc) - o) @ d
                travelled += step + STEP_PAST * delta
                o = np.array(loc) + STEP_PAST * delta * d
                if hit_first:
                    hit_any += 1
                    hit_first = False
                count[names.index(ob.name)] += 1
        first[i] = 1.0 - hit_any / len(local)
        crossings[i] = count / len(local)
    all_crossings = np.prod(1.0 - np.minimum(1.0, crossings), axis=1)
    t_ref = time.perf_counter() - t1

    def row(label, mask):
        o, cy, f, a = ours[chosen][mask], cycles[chosen][mask], first[mask], all_crossings[mask]

        def st(x, y):
            e = x - y
            return {"rmse": float(np.sqrt(np.mean(e * e))), "bias": float(e.mean()),
                    "over_0.1": int(np.sum(np.abs(e) > 0.1))}
        return {"corners": label, "count": int(mask.sum()), "ours_vs_cycles": st(o, cy),
                "cycles_vs_first_hit": st(cy, f), "ours_vs_first_hit": st(o, f),
                "ours_vs_all_crossings": st(o, a), "all_crossings_vs_first_hit": st(a, f)}

    rows = [row(f"random {args.random}", np.isin(chosen, random)),
            row(f"worst {args.worst} (largest |ours − Cycles|)", np.isin(chosen, worst))]
    report = {"delta": delta, "rays": args.rays, "corners_total": len(ours), "bake_seconds": round(seconds, 2),
              "referee_seconds": round(t_ref, 1), "stats": {k: stats[k] for k in ("receivers", "pairs")},
              "rows": rows}
    base = Path(args.out)
    base.with_suffix(".json").write_text(json.dumps(report, indent=1))
    lines = ["# Sibenik vertex bake: referee", "",
             f"Written by `bench/vertex_referee.py`: {args.random} random and the {args.worst} worst of "
             f"{len(ours)} face corners, point mode, step, δ = {delta}, Cycles = the mean of its 256-sample "
             f"seeds 1 and 2; BVH referee: {args.rays} cosine-weighted rays per corner from the point we "
             "bake. RMSE (bias) of the first minus the second.", "",
             "| corners | ours − Cycles | Cycles − first hit | ours − first hit | ours − all crossings | "
             "all crossings − first hit |", "| --- | ---: | ---: | ---: | ---: | ---: |"]
    for r in rows:
        cells = [f"{r[k]['rmse']:.4f} ({r[k]['bias']:+.4f})" for k in
                 ("ours_vs_cycles", "cycles_vs_first_hit", "ours_vs_first_hit", "ours_vs_all_crossings",
                  "all_crossings_vs_first_hit")]
        lines.append(f"| {r['corners']} | " + " | ".join(cells) + " |")
    base.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
