"""Generate ``kernel_cases.npz``: fixed occlusion cases with their high-precision reference values.

    .venv/bin/python tests/references/make_kernel_cases.py            # writes the npz (~1 min)
    .venv/bin/python tests/references/make_kernel_cases.py --check    # also cross-checks every
                                                                      # case with the second method

The values come from ``tests/reference_integrals.py`` (mpmath, independent of the engine). The npz
holds, for k cases:

    x (k,3), n (k,3), tri (k,3,3), delta (k,)     float64 inputs (n is unit)
    step, linear, paper_step, paper_linear (k,)   float64 reference occlusions
    dist (k,)                                     point-triangle distance from x to tri
    label (k,)                                    unicode: 'generic_07', 'floor_facing', ...

Cases whose label starts with ``scale_`` are one configuration scaled by 1e-3 .. 1e4 (delta with
it): their values must agree with each other. ``winding_`` cases repeat another case with the
corners reordered. Labels are unique.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from reference_integrals import (  # noqa: E402
    crosscheck_occlusion,
    point_triangle_distance,
    reference_occlusion,
)

SEED = 20100601
OUT = HERE / "kernel_cases.npz"


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def _random_unit(rng):
    return _unit(rng.normal(size=3))


def _min_angle_deg(tri):
    angs = []
    for i in range(3):
        a = tri[(i + 1) % 3] - tri[i]
        b = tri[(i + 2) % 3] - tri[i]
        c = a @ b / (np.linalg.norm(a) * np.linalg.norm(b))
        angs.append(math.degrees(math.acos(max(-1.0, min(1.0, c)))))
    return min(angs)


def _plane_height(x, tri):
    m = _unit(np.cross(tri[1] - tri[0], tri[2] - tri[0]))
    return abs(m @ (x - tri[0]))


def generic_cases(rng, count=40):
    """Random configurations: triangles of size 0.05..5 delta at distance 0..1.5 delta."""
    cases = []
    while len(cases) < count:
        delta = 10.0 ** rng.uniform(-1.0, 1.0)
        x = rng.uniform(-2.0, 2.0, size=3) * delta
        size = delta * 10.0 ** rng.uniform(math.log10(0.05), math.log10(5.0))
        dist = delta * rng.uniform(0.0, 1.5)
        centre = x + dist * _random_unit(rng)
        tri = np.array([centre + size * rng.uniform(0.3, 1.0) * _random_unit(rng)
                        for _ in range(3)])
        n = _random_unit(rng)
        if rng.uniform() < 0.8 and n @ (tri.mean(axis=0) - x) < 0:
            n = -n  # most cases face their occluder, some see it from behind
        if _min_angle_deg(tri) < 8.0 or _plane_height(x, tri) < 1e-3 * delta:
            continue  # generic: no slivers, not near the occluder's plane
        trivially_zero = (point_triangle_distance(x, tri) >= delta
                          or np.all((tri - x) @ n <= 0.0))
        if trivially_zero and rng.uniform() < 0.85:
            continue  # keep only a few cases that are zero for an obvious reason
        cases.append((f"generic_{len(cases):02d}", x, n, tri, delta))
    return cases


def _tri_plane(p0, p1, p2, z=0.0):
    return np.array([[p0[0], p0[1], z], [p1[0], p1[1], z], [p2[0], p2[1], z]], dtype=np.float64)


def _rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def hard_cases(rng):
    C = []

    def add(label, x, n, tri, delta=1.0):
        C.append((label, np.asarray(x, float), _unit(n), np.asarray(tri, float), float(delta)))

    up, down = np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -1.0])
    base = _tri_plane((-0.4, -0.3), (0.7, -0.2), (0.1, 0.8))

    # --- receiver in the occluder's plane: 0 by the edge-on convention ----------------------
    add("coplanar_inside", [0.1, 0.1, 0.0], up, base)
    add("coplanar_inside_tilted_n", [0.1, 0.1, 0.0], [0.3, -0.2, 0.9], base)
    add("coplanar_outside", [1.2, 0.9, 0.0], [-0.6, -0.5, 0.3], base)
    add("on_edge", 0.5 * (base[0] + base[1]), [0.2, 0.5, 0.8], base)
    add("at_vertex", base[2], [0.0, -0.6, 0.8], base)
    add("on_edge_line_outside", base[0] + 1.7 * (base[1] - base[0]), [-0.7, 0.2, 0.7], base)
    add("coplanar_within_tolerance", [0.1, 0.1, 3e-6], up, base)
    R0 = _rotation(rng)  # a generic orientation: h is ~1e-17, not exactly 0
    add("coplanar_rotated", (0.2 * base[0] + 0.5 * base[1] + 0.3 * base[2]) @ R0.T,
        R0 @ _unit([0.3, 0.1, 0.9]), base @ R0.T)

    # --- receiver just above an edge / a vertex / the interior (near-singular) -------------
    big = _tri_plane((-3.0, -2.0), (4.0, -2.5), (0.5, 3.5))
    mid01 = 0.5 * (big[0] + big[1])
    add("above_edge_h1e-4_facing", mid01 - [0, 0, 1e-4], up, big)
    add("above_edge_h1e-3_tilted", mid01 - [0, 0, 1e-3], [0.3, 0.4, 0.85], big)
    add("above_vertex_h1e-3_facing", big[2] - [0, 0, 1e-3], up, big)
    add("above_vertex_h1e-4_tilted", big[0] - [0, 0, 1e-4], [0.5, 0.2, 0.6], big)
    add("above_interior_h1e-4_tilted", [0.2, 0.1, -1e-4], [0.6, -0.3, 0.5], big)
    add("beside_edge_h1e-3", mid01 - [0, 0.01, 1e-3], [0.0, 0.7, 0.7], big)

    # --- tangent plane of the receiver: x at the origin, n = +z ----------------------------
    add("straddle_tangent_plane", [0, 0, 0], up,
        [[-0.5, 0.3, -0.3], [0.6, 0.4, 0.5], [0.1, -0.6, 0.2]])
    add("straddle_tangent_plane_ball", [0, 0, 0], up,
        [[-1.5, 0.3, -0.6], [1.6, 0.4, 0.9], [0.1, -1.2, 0.4]])
    add("straddle_two_below", [0, 0, 0], up,
        [[-0.5, 0.3, -0.3], [0.6, 0.4, -0.2], [0.1, -0.6, 0.4]])
    add("below_tangent_plane", [0, 0, 0], up,
        [[-0.5, 0.3, -0.3], [0.6, 0.4, -0.1], [0.1, -0.6, -0.2]])
    add("below_touching_tangent_plane", [0, 0, 0], up,
        [[-0.5, 0.3, 0.0], [0.6, 0.4, -0.1], [0.1, -0.6, -0.2]])
    add("wall_perpendicular_occluder", [0, 0, 0], [1.0, 0.0, 0.0],
        [[-0.4, -0.5, 0.3], [0.8, -0.2, 0.3], [0.2, 0.7, 0.3]])

    # --- the sphere |y - x| = delta -----------------------------------------------------------
    add("sphere_three_inside", [0, 0, 0], up, [[-0.5, -0.3, 0.4], [0.5, -0.2, 0.3], [0.0, 0.5, 0.6]])
    add("sphere_two_inside", [0, 0, 0], up, [[-0.5, -0.3, 0.4], [0.5, -0.2, 0.3], [0.2, 1.4, 0.6]])
    add("sphere_one_inside", [0, 0, 0], up, [[-0.5, -0.3, 0.4], [1.5, -0.2, 0.5], [0.2, 1.4, 0.6]])
    add("sphere_none_inside_edge_crosses", [0, 0, 0], up,
        [[-1.5, 0.3, 0.5], [1.5, 0.2, 0.6], [0.1, 1.9, 0.7]])
    add("sphere_none_inside_contains_disk", [0, 0, 0], [0.2, 0.1, 0.95],
        [[-2.0, -1.5, 0.6], [2.5, -1.2, 0.7], [0.1, 2.4, 0.5]])
    add("beyond_delta", [0, 0, 0], up, [[-0.5, -0.3, 1.2], [0.5, -0.2, 1.3], [0.0, 0.5, 1.25]])
    add("just_within_delta", [0, 0, 0], up, _tri_plane((-0.5, -0.3), (0.5, -0.2), (0.0, 0.5), 0.98))
    add("just_within_delta_tilted", [0, 0, 0], [0.4, 0.0, 0.9],
        [[0.1, -0.1, 0.95], [0.6, -0.2, 1.3], [0.1, 0.5, 1.2]])
    add("height_0.999_delta", [0, 0, 0], up, _tri_plane((-5, -5), (10, -5), (-5, 10), 0.999))
    # circle (plane cut by the sphere, radius 0.8 at height 0.6) tangent to an edge from inside
    add("circle_tangent_edge_inside", [0, 0, 0], up,
        _tri_plane((-0.8, -0.8), (3.0, -0.8), (-0.8, 3.0), 0.6))
    # ... and tangent to an edge of a triangle not containing the foot
    add("circle_tangent_edge_far", [0, 0, 0], [0.3, 0.0, 0.95],
        _tri_plane((0.8, -1.0), (0.8, 1.0), (-0.3, 0.1), 0.6))

    # --- a 10 delta floor 0.05 delta below x (the disk lies inside it) ----------------------
    s3 = math.sqrt(3.0)
    floor = _tri_plane((-5.0, -5.0 / s3), (5.0, -5.0 / s3), (0.0, 10.0 / s3), -0.05)
    add("floor_facing", [0, 0, 0], down, floor)
    add("floor_wall", [0, 0, 0], [1.0, 0.0, 0.0], floor)
    add("floor_tilted_45", [0, 0, 0], [0.0, 1.0, -1.0], floor)
    add("floor_receiver_up", [0, 0, 0], up, floor)

    # --- extreme shapes and sizes ------------------------------------------------------------
    add("sliver_1e-4", [0, 0, 0], up, [[-0.5, 0.1, 0.3], [0.5, 0.1, 0.3], [0.0, 0.1 + 1e-4, 0.3]])
    add("sliver_1e-4_grazing", [0, 0, 0], [0.0, 1.0, 0.2],
        [[-0.4, 0.3, 0.05], [0.6, 0.3, 0.05], [0.1, 0.3, 0.05 + 1e-4]])
    add("tiny_1e-4_close", [0, 0, 0], [0.1, 0.2, 0.97],
        np.array([[0.0, 0.0, 0.0], [1e-4, 0.0, 0.0], [0.3e-4, 0.8e-4, 0.0]]) + [2e-4, -3e-4, 1e-3])
    add("tiny_1e-4_far", [0, 0, 0], up,
        np.array([[0.0, 0.0, 0.0], [1e-4, 0.0, 1e-5], [0.3e-4, 0.8e-4, 0.0]]) + [0.2, 0.1, 0.6])
    add("huge_1e3", [0, 0, 0], [0.3, -0.2, 0.93],
        _tri_plane((-400.0, -300.0), (700.0, -250.0), (100.0, 650.0), 0.2))
    add("huge_1e3_low_grazing", [0, 0, 0], [0.0, 0.8, 0.6],
        _tri_plane((-400.0, -300.0), (700.0, -250.0), (100.0, 650.0), 1e-3))

    # --- invariances ---------------------------------------------------------------------------
    cfg_x = np.array([0.05, -0.1, 0.02])
    cfg_n = _unit([0.2, 0.3, 0.9])
    cfg_t = np.array([[-0.9, -0.2, 0.5], [0.8, -0.6, -0.1], [0.3, 0.9, 0.35]])
    for e in (-3, -1, 0, 2, 4):
        s = 10.0 ** e
        add(f"scale_1e{e:+d}", s * cfg_x, cfg_n, s * cfg_t, s)
    shift = np.array([1e3, -2e3, 5e2])
    add("translate_1e3", cfg_x + shift, cfg_n, cfg_t + shift)
    add("winding_scale_1e+0", cfg_x, cfg_n, cfg_t[[0, 2, 1]])
    return C


def evaluate(case):
    label, x, n, tri, delta = case
    return dict(
        step=reference_occlusion(x, n, tri, delta, "step", "exact"),
        linear=reference_occlusion(x, n, tri, delta, "linear", "exact"),
        paper_step=reference_occlusion(x, n, tri, delta, "step", "paper"),
        paper_linear=reference_occlusion(x, n, tri, delta, "linear", "paper"),
        dist=point_triangle_distance(x, tri),
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="cross-check with the second method")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)

    rng = np.random.default_rng(SEED)
    cases = generic_cases(rng) + hard_cases(rng)
    labels = [c[0] for c in cases]
    assert len(set(labels)) == len(labels), "labels must be unique"

    keys = ("step", "linear", "paper_step", "paper_linear")
    cols = {k: [] for k in keys + ("dist",)}
    worst = 0.0
    t0 = time.time()
    for case in cases:
        t = time.time()
        vals = evaluate(case)
        for k, v in vals.items():
            cols[k].append(v)
        line = f"{case[0]:36s} " + " ".join(f"{vals[k]:.12f}" for k in keys)
        if args.check:
            diffs = []
            for k, (fo, ru) in zip(keys, (("step", "exact"), ("linear", "exact"),
                                          ("step", "paper"), ("linear", "paper"))):
                diffs.append(abs(crosscheck_occlusion(*case[1:], fo, ru) - vals[k]))
            worst = max(worst, max(diffs))
            line += f"  xcheck {max(diffs):.1e}"
        print(line + f"  ({time.time() - t:.1f}s)", flush=True)

    np.savez_compressed(
        args.out,
        x=np.array([c[1] for c in cases]),
        n=np.array([c[2] for c in cases]),
        tri=np.array([c[3] for c in cases]),
        delta=np.array([c[4] for c in cases]),
        label=np.array(labels, dtype=str),
        **{k: np.array(v, dtype=np.float64) for k, v in cols.items()},
    )
    print(f"{len(cases)} cases -> {args.out} in {time.time() - t0:.0f}s"
          + (f"; worst cross-check difference {worst:.1e}" if args.check else ""))


if __name__ == "__main__":
    main()
