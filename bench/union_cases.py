"""The union rule on layered cases, in float64, against a ray-traced union (no GL, no Cycles).

    .venv/bin/python bench/union_cases.py [--rays 128,256,512] [--trials 12]

Per case (a tessellated wall behind a moulding; four stacked tiles; the wall alone) and falloff:
the RMS error over random rotations of the case about a receiver at the origin of the sum S, and of
S·U/B with 128, 256 and 512 rays (``core/raymask.py``; the engine uses 256), against the union a
ray sees: the nearest hit of 100,000 random cosine-distributed rays per rotation (step: a hit
within δ; linear: 1 − t/δ of the nearest hit; their own noise is about 0.0015). Writes
bench/union_cases.md.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from aov_addon.core import kernel, raymask  # noqa: E402


def traced_union(tris, n, falloff, rays, seed):
    """The union by Möller–Trumbore: the nearest hit of ``rays`` random cosine-distributed rays."""
    rng = np.random.default_rng(seed)
    u1, u2 = rng.random(rays), rng.random(rays)
    r, phi = np.sqrt(u1), 2 * np.pi * u2
    local = np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(1 - u1)], 1)
    t, b = raymask.tangent_frame(n[None])
    d = local @ np.stack([t[0], b[0], n])
    nearest = np.full(rays, np.inf)
    for tri in tris:
        e1, e2 = tri[1] - tri[0], tri[2] - tri[0]
        pv = np.cross(d, e2)
        det = pv @ e1
        ok = np.abs(det) > 1e-12
        inv = 1 / np.where(ok, det, 1)
        tv = -tri[0]
        u = (pv @ tv) * inv
        qv = np.cross(tv, e1)
        v = (d @ qv) * inv
        dist = (qv @ e2) * inv
        hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (dist > 0)
        nearest = np.where(hit, np.minimum(nearest, dist), nearest)
    return float((nearest < 1).mean() if falloff == "step" else np.clip(1 - nearest, 0, None).mean())


def grid(x0, x1, y0, y1, z, nx, ny, wall=False):
    """(2 nx ny, 3, 3) a tessellated rectangle at height z (wall: the plane x = z instead)."""
    xs, ys = np.linspace(x0, x1, nx + 1), np.linspace(y0, y1, ny + 1)
    out = []
    for i in range(nx):
        for j in range(ny):
            a, b, c, d = (xs[i], ys[j]), (xs[i + 1], ys[j]), (xs[i + 1], ys[j + 1]), (xs[i], ys[j + 1])
            out += [[(p[0], p[1], z) for p in tri] for tri in ((a, b, c), (a, c, d))]
    out = np.array(out, float)
    return out[..., [2, 0, 1]] if wall else out


def cases():
    wall = grid(-1, 1, 0, 1, 0.3, 8, 8, wall=True)
    moulding = grid(-1, 1, 0.02, 0.25, 0.15, 6, 2, wall=True)
    tiles = np.concatenate([grid(-0.5, 0.5, -0.5 + 0.2 * k, 0.2 * k, 0.3 + 0.08 * k, 3, 3) for k in range(4)])
    return {"wall behind a moulding": np.concatenate([wall, moulding]), "four stacked tiles": tiles,
            "the wall alone (no overlap)": wall}


def rotation(rng):
    q = rng.normal(size=4)
    a, b, c, d = q / np.linalg.norm(q)
    return np.array([[a*a + b*b - c*c - d*d, 2*(b*c - a*d), 2*(b*d + a*c)],
                     [2*(b*c + a*d), a*a - b*b + c*c - d*d, 2*(c*d - a*b)],
                     [2*(b*d - a*c), 2*(c*d + a*b), a*a - b*b - c*c + d*d]])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--rays", default="128,256,512")
    ap.add_argument("--trials", type=int, default=12)
    ap.add_argument("--out", default=str(ROOT / "bench" / "union_cases.md"))
    args = ap.parse_args(argv)
    counts = [int(c) for c in args.rays.split(",")]
    lines = ["| case | falloff | sum | " + " | ".join(f"union, {c} rays" for c in counts) + " |",
             "| --- | --- | ---: | " + " | ".join("---:" for _ in counts) + " |"]
    rng = np.random.default_rng(1)
    for name, tris in cases().items():
        for falloff in ("step", "linear"):
            err = {c: [] for c in ["sum"] + counts}
            for trial in range(args.trials):
                rot = rotation(rng)
                p, n = tris @ rot.T, rot @ np.array([0.0, 0.0, 1.0])
                truth = traced_union(p, n, falloff, 100_000, trial)
                nn = np.broadcast_to(n, (len(p), 3))
                values = kernel.occlusion(p, nn, True, falloff)
                err["sum"].append(values.sum() - truth)
                for c in counts:
                    masks = raymask.polygon_masks(p, nn, falloff, c)
                    err[c].append(raymask.union_occlusion(values, masks, falloff) - truth)
            rms = {k: float(np.sqrt(np.mean(np.square(v)))) for k, v in err.items()}
            lines.append(f"| {name} | {falloff} | {rms['sum']:.4f} | "
                         + " | ".join(f"{rms[c]:.4f}" for c in counts) + " |")
            print(lines[-1], flush=True)
    Path(args.out).write_text("RMS error against the traced union over random rotations "
                              "(`bench/union_cases.py`; the traced union's own noise ≈ 0.0015):\n\n"
                              + "\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
