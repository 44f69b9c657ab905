"""Vertex and texture bakes: accuracy against the committed Cycles bake references, and Sibenik
timings beside Cycles AO bakes of the same targets, measured in the same run on the same machine.

    .venv/bin/python bench/bake_targets.py [--accuracy] [--sibenik] [--samples 16,64,256]
        [--size 1024] [--out bench/bake_targets] [--cycles-cache out/bake_targets_cache]
        [--cycles-only]

Writes bench/bake_targets.md and .json.

``--accuracy``: per scene of tests/bake_scenes.py (boxes, room, bunny), target (vertex: per-vertex
values in point mode; texture: the UV bake at supersample 1 and 2, texels Cycles baked too) and
falloff: RMSE with Cycles' own noise removed (core/metrics.error_stats over the two seeds), p99,
max and bias (ours − Cycles) against ``tests/references/cycles_bake_<scene>.npz``.

``--sibenik``: the Sibenik cathedral (tests/scenes.py) with its floor (the faces at z = 0 facing
up) split off into the object ``Floor`` with a planar UV map. Vertex bake of every vertex of both
objects and a size² texture bake of the floor, falloff ``step`` (Cycles AO at δ is its truth):
seconds (the bake after the scene is loaded: extraction, receivers, GPU work; Cycles: one bake)
and RMSE. Cycles at each of ``--samples`` bakes twice (seeds 1, 2): it converges to the truth, so
its RMSE is its noise, RMSE(a − b)/√2; ours is measured against the pair at the highest count,
that pair's noise removed (core/metrics.error_stats). Cycles' Sibenik bakes (values, per-corner
values, seconds) are kept in ``--cycles-cache`` and reused by later runs (the report says when
they were made); ``--cycles-only`` fills the cache and writes no report.
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "tests" / "references"))

import bpy  # noqa: E402

import bake_scenes  # noqa: E402
from aov_addon.core.gather_plan import clear_plans  # noqa: E402
from aov_addon.core.gl_context import create_context, renderer_string  # noqa: E402
from aov_addon.core.metrics import error_stats  # noqa: E402
from aov_addon.core.settings import BakeSettings  # noqa: E402

REFS = ROOT / "tests" / "references"


def _round(stats):
    return {k: (round(v, 5) if isinstance(v, float) else v) for k, v in stats.items()}


def accuracy(ctx) -> list[dict]:
    rows = []
    for name in bake_scenes.SCENES:
        path = REFS / f"cycles_bake_{name}.npz"
        if not path.exists():
            print(f"skip {name}: {path} missing", flush=True)
            continue
        ref = np.load(path)
        meta = json.loads(str(ref["meta"]))
        info = bake_scenes.prepare(name)
        for falloff in ("step", "linear"):
            settings = BakeSettings(info.delta, falloff)
            clear_plans()  # cold: each bake bins its grid
            t0 = time.perf_counter()
            values, stats = bake_scenes.aov_vertex_values(info, settings, ctx)
            seconds = time.perf_counter() - t0
            part = info.reference_slice(meta["vertex_counts"])
            a = ref[f"vertex_{falloff}_a"].astype(np.float64)[part]
            b = ref[f"vertex_{falloff}_b"].astype(np.float64)[part]
            err = error_stats(values, a, b, np.ones(len(values), bool))
            rows.append({"scene": name, "target": "vertex " + "+".join(info.compared_objects()),
                         "falloff": falloff, "receivers": stats["receivers"],
                         "values": len(values), "seconds": round(seconds, 4), **_round(err)})
            print(rows[-1], flush=True)
            for supersample in (1, 2):
                clear_plans()
                t0 = time.perf_counter()
                tex, covered, stats = bake_scenes.aov_texture_values(info, settings, ctx, supersample)
                seconds = time.perf_counter() - t0
                mask = covered & ref["texture_covered"]
                a = ref[f"texture_{falloff}_a"].astype(np.float64)
                b = ref[f"texture_{falloff}_b"].astype(np.float64)
                err = error_stats(tex, a, b, mask)
                rows.append({"scene": name, "target": f"texture {info.size}² S={supersample}",
                             "falloff": falloff, "receivers": stats["receivers"], "values": int(mask.sum()),
                             "seconds": round(seconds, 4), **_round(err)})
                print(rows[-1], flush=True)
        rows[-1]["reference"] = meta
    return rows


# -- Sibenik ------------------------------------------------------------------------------------

def split_floor():
    """Move Sibenik's floor faces (at z ≈ 0, facing up) into their own object with a planar UV
    map; returns (cathedral, floor) objects."""
    import bmesh

    (cathedral,) = [o for o in bpy.data.objects if o.type == "MESH"]
    me = cathedral.data
    m = np.array(cathedral.matrix_world, dtype=np.float64)
    bm = bmesh.new()
    bm.from_mesh(me)
    bm.faces.ensure_lookup_table()
    floor_faces = []
    for f in bm.faces:
        zs = [(m @ np.r_[v.co[:], 1.0])[2] for v in f.verts]
        n = m[:3, :3] @ np.array(f.normal[:])
        if max(abs(z) for z in zs) < 0.01 and n[2] > 0.99:
            floor_faces.append(f)
    verts, faces, index = [], [], {}
    for f in floor_faces:
        loop = []
        for v in f.verts:
            if v.index not in index:
                index[v.index] = len(verts)
                verts.append(tuple((m @ np.r_[v.co[:], 1.0])[:3]))
            loop.append(index[v.index])
        faces.append(loop)
    bmesh.ops.delete(bm, geom=floor_faces, context="FACES")
    bm.to_mesh(me)
    bm.free()
    floor_me = bpy.data.meshes.new("Floor")
    floor_me.from_pydata(verts, [], faces)
    floor_me.update()
    co = np.array(verts)
    lo, span = co[:, :2].min(axis=0), float((co[:, :2].max(axis=0) - co[:, :2].min(axis=0)).max())
    layer = floor_me.uv_layers.new(name="UVMap")
    loops = np.empty(len(floor_me.loops), dtype=np.int32)
    floor_me.loops.foreach_get("vertex_index", loops)
    uv = (co[loops, :2] - lo) / span * 0.998 + 0.001
    layer.uv.foreach_set("vector", uv.astype(np.float32).ravel())
    floor = bpy.data.objects.new("Floor", floor_me)
    bpy.context.scene.collection.objects.link(floor)
    bpy.context.view_layer.update()
    return cathedral, floor


class CyclesCache:
    """Cycles' Sibenik bakes, kept in ``cache_dir`` (one npz per bake, float32; not committed:
    ``out/`` is ignored) so that a rerun of our side reuses them. A bake is keyed by samples, seed,
    δ, size, the vertex/corner/floor counts, the meshes' digest and Blender's version; its recorded seconds come back
    with it (``cached`` is set in the rows that reused one). Vertex bakes keep the per-corner
    values too (``corners_<n>_<seed>``: what Cycles baked at each face corner)."""

    def __init__(self, cache_dir, delta, size, objects):
        self.dir = Path(cache_dir) if cache_dir else None
        import scenes

        counts = "-".join(f"{len(o.data.vertices)}.{len(o.data.loops)}" for o in objects)
        # the meshes' digest too: an import that came out otherwise (tests/scenes.py) never reads
        # another mesh's bakes corner for corner
        self.key = (f"d{delta:g}_s{size}_{counts}_m{scenes.mesh_digest(objects)[:8]}"
                    f"_b{bpy.app.version_string.split()[0]}")
        self.objects = objects
        self.used = False
        self.made = []          # when the reused bakes were made (UTC)
        if self.dir:
            self.dir.mkdir(parents=True, exist_ok=True)

    def path(self, kind, n, seed):
        return self.dir / f"cycles_sibenik_{kind}_{n}_{seed}_{self.key}.npz" if self.dir else None

    def _load(self, path):
        """The stored bake at ``path`` (None: not stored)."""
        if path is None or not path.exists():
            return None
        self.used = True
        self.made.append(time.strftime("%Y-%m-%d %H:%M", time.gmtime(path.stat().st_mtime)))
        return np.load(path)

    def vertices(self, n, seed, bake):
        path = self.path("vertex", n, seed)
        d = self._load(path)
        if d is not None:
            return d["values"].astype(np.float64), float(d["seconds"])
        values, seconds = bake()
        if path is not None:
            corners = []
            for ob in self.objects:
                attr = ob.data.color_attributes["CyclesAO"]
                rgba = np.empty(len(attr.data) * 4, dtype=np.float32)
                attr.data.foreach_get("color", rgba)
                corners.append(rgba.reshape(-1, 4)[:, 0])
            np.savez(path, values=values.astype(np.float32), seconds=seconds,
                     corners=np.concatenate(corners))
        return values, seconds

    def texture(self, n, seed, bake):
        path = self.path("texture", n, seed)
        d = self._load(path)
        if d is not None:
            return d["values"].astype(np.float64), d["covered"], float(d["seconds"])
        values, covered, seconds = bake()
        if path is not None:
            np.savez(path, values=values.astype(np.float32), covered=covered, seconds=seconds)
        return values, covered, seconds


def sibenik(ctx, samples: list[int], size: int, cache_dir=None, cycles_only: bool = False) -> dict:
    import make_cycles_bake_refs as cyc
    import scenes

    scene = scenes.load_sibenik()
    delta = float(scene["aov_delta"])
    cathedral, floor = split_floor()
    info = bake_scenes.BakeScene("sibenik", delta, [cathedral.name, floor.name], floor.name, "UVMap", size)
    out = {"delta": delta, "vertices": sum(len(o.data.vertices) for o in (cathedral, floor)),
           "corners": sum(len(o.data.loops) for o in (cathedral, floor)),
           "triangles": sum(len(o.data.loop_triangles) for o in (cathedral, floor)), "size": size,
           "floor_triangles": len(floor.data.loop_triangles), "rows": []}
    objects = [cathedral, floor]
    # Cycles at each sample count, two seeds: Cycles converges to the truth, so its RMSE at N
    # samples is its noise, measured from the two seeds (RMSE(a − b)/√2); the pair at the highest
    # count is the reference for ours (its noise removed by error_stats)
    pairs_v, pairs_t = {}, {}
    cache = CyclesCache(cache_dir, delta, size, objects)
    for n in samples:
        pairs_v[n] = [cache.vertices(n, seed, lambda n=n, seed=seed: cyc.bake_vertices(objects, n, seed, delta))
                      for seed in (1, 2)]
        pairs_t[n] = [cache.texture(n, seed, lambda n=n, seed=seed: cyc.bake_texture(floor, size, n, seed, delta))
                      for seed in (1, 2)]
        (va, tva), (vb, _) = pairs_v[n]
        (ta, ca, tta), (tb, cb, _) = pairs_t[n]
        for target, seconds, a, b, mask in (("vertex", tva, va, vb, np.ones(len(va), bool)),
                                            (f"texture {size}²", tta, ta, tb, ca & cb)):
            d = (a - b)[mask]
            out["rows"].append({"method": f"Cycles {n} samples", "target": target,
                                "seconds": round(seconds, 3), "rmse": float(np.sqrt(np.mean(d * d) / 2)),
                                "values": int(mask.sum())})
        print(out["rows"][-2:], flush=True)
    out["cycles_cached"] = [min(cache.made), max(cache.made)] if cache.used else None
    if cycles_only:
        return out
    top = max(samples)
    ref_v = [(v, t) for v, t in pairs_v[top]]
    ref_t = pairs_t[top]
    covered = ref_t[0][1] & ref_t[1][1]
    everyone = np.ones(len(ref_v[0][0]), bool)
    # ours (the scene has Cycles' bake attributes and material now; they change nothing here)
    for falloff in ("step", "linear"):
        s = BakeSettings(delta, falloff)
        clear_plans()
        t0 = time.perf_counter()
        v, stats_v = bake_scenes.aov_vertex_values(info, s, ctx)
        tv = time.perf_counter() - t0
        clear_plans()
        t0 = time.perf_counter()
        t, cov, stats_t = bake_scenes.aov_texture_values(info, s, ctx)
        tt = time.perf_counter() - t0
        row_v = {"method": f"AOV {falloff}", "target": "vertex", "seconds": round(tv, 3),
                 "receivers": stats_v["receivers"], "pairs": stats_v["pairs"],
                 "gpu_mb_peak": round(stats_v["gpu_bytes_peak"] / 2**20, 1)}
        row_t = {"method": f"AOV {falloff}", "target": f"texture {size}²", "seconds": round(tt, 3),
                 "receivers": stats_t["receivers"], "pairs": stats_t["pairs"],
                 "gpu_mb_peak": round(stats_t["gpu_bytes_peak"] / 2**20, 1)}
        if falloff == "step":
            row_v.update(_round(error_stats(v, ref_v[0][0], ref_v[1][0], everyone)))
            row_t.update(_round(error_stats(t, ref_t[0][0], ref_t[1][0], covered & cov)))
        out["rows"] += [row_v, row_t]
        print(out["rows"][-2:], flush=True)
    out["reference_samples"] = top
    return out


def write(report: dict, base: Path):
    base.with_suffix(".json").write_text(json.dumps(report, indent=1))
    lines = ["# Vertex and texture bakes", "",
             f"Machine: {report['machine']}; GL: {report['gl_renderer']}; Blender {bpy.app.version_string}.",
             f"Written by `bench/bake_targets.py` on {report['date']}.", ""]
    if report.get("accuracy"):
        lines += ["## Against Cycles AO bakes (sample scenes and the bunny)", "",
                  "RMSE with Cycles' noise removed (two seeds), ours − Cycles for the bias; vertex: every "
                  "vertex of the receivers (point mode); texture: texels both baked (no margin).", "",
                  "| scene | target | falloff | values | seconds | RMSE | p99 | max | bias | Cycles noise |",
                  "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
        for r in report["accuracy"]:
            lines.append(f"| {r['scene']} | {r['target']} | {r['falloff']} | {r['values']} | {r['seconds']:.3f} | "
                         f"{r['rmse']:.4f} | {r['p99']:.4f} | {r['max']:.4f} | {r['bias']:+.4f} | "
                         f"{r['reference_noise_rmse']:.4f} |")
        lines.append("")
    if report.get("sibenik"):
        s = report["sibenik"]
        lines += [f"## Sibenik: {s['vertices']} vertices ({s['corners']} corners), {s['triangles']} triangles, "
                  f"δ = {s['delta']}", "",
                  f"Vertex bake of every vertex (cathedral and floor), texture bake of the floor "
                  f"({s['floor_triangles']} triangles) at {s['size']}², falloff step. Cycles' RMSE is its "
                  "noise (two seeds); ours is against Cycles at "
                  f"{s['reference_samples']} samples × 2 seeds, their noise removed. Seconds: one bake "
                  "after the scene is loaded (AOV: extraction, receivers and GPU work)."
                  + (f" Cycles' bakes were made by this script on this machine between "
                     f"{s['cycles_cached'][0]} and {s['cycles_cached'][1]} UTC and reused from its cache "
                     "(`--cycles-cache`)." if s.get("cycles_cached") else "")
                  + " Vertex point mode bakes a corner at a crease at the limit from inside its face "
                  "(as Cycles does); `bench/vertex_referee.md` separates the residual's causes.", "",
                  "| method | target | seconds | RMSE | p99 | max | bias |",
                  "| --- | --- | ---: | ---: | ---: | ---: | ---: |"]
        for r in s["rows"]:
            fmt = (lambda k: f"{r[k]:.4f}" if k in r else "–")
            bias = f"{r['bias']:+.4f}" if "bias" in r else "–"
            lines.append(f"| {r['method']} | {r['target']} | {r['seconds']:.2f} | {fmt('rmse')} | {fmt('p99')} | "
                         f"{fmt('max')} | {bias} |")
        lines.append("")
    base.with_suffix(".md").write_text("\n".join(lines))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--accuracy", action="store_true")
    parser.add_argument("--sibenik", action="store_true")
    parser.add_argument("--samples", default="16,64,256")
    parser.add_argument("--size", type=int, default=1024)
    parser.add_argument("--out", default=str(ROOT / "bench" / "bake_targets"))
    parser.add_argument("--cycles-cache", default=str(ROOT / "out" / "bake_targets_cache"),
                        help="folder for Cycles' Sibenik bakes, reused on a rerun ('' for none)")
    parser.add_argument("--cycles-only", action="store_true",
                        help="only bake (and cache) Cycles' Sibenik targets; writes no report")
    args = parser.parse_args(argv)
    if not (args.accuracy or args.sibenik):
        args.accuracy = args.sibenik = True
    ctx = create_context()
    base = Path(args.out)
    report = json.loads(base.with_suffix(".json").read_text()) if base.with_suffix(".json").exists() else {}
    report.update({"machine": f"{platform.processor() or platform.machine()}, "
                              f"{__import__('os').cpu_count()} CPUs", "gl_renderer": renderer_string(ctx),
                   "date": time.strftime("%Y-%m-%d")})
    if args.accuracy:
        report["accuracy"] = accuracy(ctx)
    if args.cycles_only:
        sibenik(ctx, [int(x) for x in args.samples.split(",")], args.size, args.cycles_cache, True)
        return
    if args.sibenik:
        report["sibenik"] = sibenik(ctx, [int(x) for x in args.samples.split(",")], args.size,
                                    args.cycles_cache)
    write(report, base)


if __name__ == "__main__":
    main()
