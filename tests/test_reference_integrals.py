"""Tests of the independent occlusion oracle (``tests/reference_integrals.py``) on its own.

No engine code is imported: these tests establish that the ground truth used by the kernel's
tests is right (closed-form values, a point-source limit, Lambert's polygon formula, a second
integration method, invariances) and that the cached ``references/kernel_cases.npz`` is current.
"""
from __future__ import annotations

import math
from pathlib import Path

import mpmath as mp
import numpy as np
import pytest

from reference_integrals import (
    crosscheck_occlusion,
    point_triangle_distance,
    reference_occlusion,
)

NPZ = Path(__file__).resolve().parent / "references" / "kernel_cases.npz"
RULES = [("step", "exact"), ("linear", "exact"), ("step", "paper"), ("linear", "paper")]
NPZ_KEY = {("step", "exact"): "step", ("linear", "exact"): "linear",
           ("step", "paper"): "paper_step", ("linear", "paper"): "paper_linear"}


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def _huge_plane(h, size=1e4, down=True):
    """A triangle of legs ``4 size`` in the plane z = h whose interior contains (0, 0, h)."""
    tri = np.array([[-size, -size, h], [3 * size, -size, h], [-size, 3 * size, h]])
    return tri[[0, 2, 1]] if down else tri  # [0, 2, 1]: the normal points to -z


# ---------------------------------------------------------------------------------------------
# closed forms
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("h", [0.05, 0.3, 0.7, 0.95])
def test_parallel_plane_closed_form(h):
    """A (practically infinite) plane at height h above x, parallel to the tangent plane:
    O_step = 1 - h^2/delta^2 (the disk of radius sqrt(delta^2 - h^2) lies inside the triangle)
    and O_lin = (1/delta) Int_h^delta (1 - h^2/s^2) ds = (1 - h/delta)^2."""
    delta = 2.5
    hh = h * delta
    x, n = np.array([0.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    tri = _huge_plane(hh)
    step = 1.0 - h * h
    lin = (1.0 - h) ** 2
    # the closed form of the s-integral, double-checked numerically
    with mp.workdps(30):
        lin_num = mp.quad(lambda s: 1 - hh * hh / s ** 2, [hh, delta]) / delta
    assert abs(float(lin_num) - lin) < 1e-14
    assert abs(reference_occlusion(x, n, tri, delta, "step") - step) < 1e-13
    assert abs(reference_occlusion(x, n, tri, delta, "linear") - lin) < 1e-13
    # paper rule: the unclipped form factor of the (huge) plane is 1 up to ~(h/size)^2, and
    # d = h: paper_step = F, paper_linear = (1 - h/delta) F
    assert abs(reference_occlusion(x, n, tri, delta, "step", "paper") - 1.0) < 1e-7
    assert abs(reference_occlusion(x, n, tri, delta, "linear", "paper") - (1.0 - h)) < 1e-7


def test_parallel_plane_either_winding_and_facing():
    """Two-sided: the winding does not matter; a receiver facing away sees nothing."""
    x, n = np.zeros(3), np.array([0.0, 0.0, 1.0])
    for down in (True, False):
        tri = _huge_plane(0.4, down=down)
        assert abs(reference_occlusion(x, n, tri, 1.0, "step") - (1 - 0.16)) < 1e-13
        assert reference_occlusion(x, -n, tri, 1.0, "step") == 0.0
        assert reference_occlusion(x, -n, tri, 1.0, "linear", "paper") == 0.0


@pytest.mark.parametrize("h", [0.05, 0.4])
def test_wall_receiver_over_floor_closed_form(h):
    """A receiver on a wall (n horizontal) at height h over a (practically infinite) floor.
    In polar coordinates about the foot, n.(y-x) = rho cos(phi) > 0 for |phi| < pi/2, so with
    R = sqrt(delta^2 - h^2):
        O_step = (1/pi) [atan(R/h) - h R / delta^2]
        O_lin  = (1/pi) [atan(R/h) - h R / delta^2 - (2h/delta) (asinh(R/h) - R/delta)]
    (the second also checked against (1/delta) Int_h^delta O_step(s) ds)."""
    delta = 1.0
    x, n = np.zeros(3), np.array([1.0, 0.0, 0.0])
    tri = _huge_plane(-h, size=1e3)
    with mp.workdps(30):
        hh = mp.mpf(h)

        def step_of(s):
            R = mp.sqrt(s * s - hh * hh)
            return (mp.atan(R / hh) - hh * R / s ** 2) / mp.pi

        R = mp.sqrt(1 - hh * hh)
        lin = (mp.atan(R / hh) - hh * R - 2 * hh * (mp.asinh(R / hh) - R)) / mp.pi
        assert abs(mp.quad(step_of, [hh, 1]) - lin) < mp.mpf(10) ** -25
        step, lin = float(step_of(mp.mpf(1))), float(lin)
    assert abs(reference_occlusion(x, n, tri, delta, "step") - step) < 1e-13
    assert abs(reference_occlusion(x, n, tri, delta, "linear") - lin) < 1e-13
    assert abs(crosscheck_occlusion(x, n, tri, delta, "linear") - lin) < 1e-9


def _lambert(x, n, tri):
    """Lambert's closed form of the point-to-polygon cosine form factor (whole polygon above
    the tangent plane): F = |sum_i angle(p_i, p_i+1) n . unit(p_i x p_i+1)| / (2 pi)."""
    with mp.workdps(30):
        X = [mp.mpf(float(c)) for c in x]
        N = [mp.mpf(float(c)) for c in _unit(n)]
        P = [[mp.mpf(float(c)) - X[k] for k, c in enumerate(v)] for v in tri]
        total = mp.mpf(0)
        for i in range(3):
            a, b = P[i], P[(i + 1) % 3]
            cr = [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
            ncr = mp.sqrt(sum(c * c for c in cr))
            ang = mp.atan2(ncr, sum(p * q for p, q in zip(a, b)))
            total += ang * sum(nn * c for nn, c in zip(N, cr)) / ncr
        return float(abs(total) / (2 * mp.pi))


@pytest.mark.parametrize("case", [
    (np.zeros(3), [0.0, 0.0, 1.0], [[-0.3, -0.2, 0.4], [0.5, -0.1, 0.5], [0.1, 0.6, 0.7]]),
    (np.zeros(3), [0.3, -0.4, 0.8], [[0.1, 0.1, 0.1], [0.6, 0.0, 0.3], [0.2, 0.5, 0.2]]),
    ([0.2, 0.1, -0.3], [0.1, 0.1, 1.0], [[0.9, 0.4, 0.2], [0.4, 0.2, -0.1], [0.3, 0.7, 0.1]]),
])
def test_lambert_polygon_formula(case):
    """Triangles wholly above the tangent plane and inside the ball: the clipped and unclipped
    integrals are both the cosine form factor, which Lambert's formula gives in closed form."""
    x, n, tri = case
    x, n, tri = np.asarray(x, float), _unit(n), np.asarray(tri, float)
    assert np.all((tri - x) @ n > 0) and np.all(np.linalg.norm(tri - x, axis=1) < 1.0)
    F = _lambert(x, n, tri)
    assert F > 1e-3
    assert abs(reference_occlusion(x, n, tri, 1.0, "step") - F) < 1e-13
    assert abs(reference_occlusion(x, n, tri, 1.0, "step", "paper") - F) < 1e-13


def test_small_far_triangle_is_a_point_source():
    """A triangle of size eps at distance r: O ~ A cos(theta_x) cos(theta_y) / (pi r^2), to
    relative O((eps/r)^2) when the triangle is centred on the sample direction."""
    rng = np.random.default_rng(7)
    for r, eps in ((0.5, 1e-3), (0.8, 3e-4)):
        n = _unit([0.2, -0.3, 0.9])
        dirn = _unit(n + 0.5 * _unit(rng.normal(size=3)))
        x = np.array([0.3, -0.2, 0.1])
        y0 = x + r * dirn
        m = _unit(rng.normal(size=3))
        e1 = _unit(np.cross(m, [1.0, 0.0, 0.0]))
        e2 = np.cross(m, e1)
        corners = np.array([[1.0, 0.0], [-0.5, 0.8], [-0.5, -0.8]])  # centroid at the origin
        tri = y0 + eps * (corners[:, :1] * e1 + corners[:, 1:] * e2)
        area = 0.5 * np.linalg.norm(np.cross(tri[1] - tri[0], tri[2] - tri[0]))
        point = area * (n @ dirn) * abs(m @ dirn) / (math.pi * r * r)
        tol = 5 * (eps / r) ** 2
        step = reference_occlusion(x, n, tri, 1.0, "step")
        lin = reference_occlusion(x, n, tri, 1.0, "linear")
        assert abs(step / point - 1.0) < tol
        assert abs(lin / (point * (1.0 - r)) - 1.0) < tol
        assert reference_occlusion(x, n, tri, 1.0, "step", "paper") == pytest.approx(step, rel=1e-12)


# ---------------------------------------------------------------------------------------------
# a second, independent method
# ---------------------------------------------------------------------------------------------
def _generic(seed):
    rng = np.random.default_rng(seed)
    while True:
        x = rng.normal(size=3) * 0.3
        n = _unit(rng.normal(size=3))
        tri = rng.normal(size=(3, 3)) * 0.7
        if n @ (tri.mean(axis=0) - x) < 0:
            n = -n
        if reference_occlusion(x, n, tri, 1.0, "step") > 0.01:
            return x, n, tri


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_two_methods_agree(seed):
    """Area integral in polar coordinates (mpmath) vs hemisphere of directions with exact ray
    hits (float64/scipy): every rule and falloff."""
    x, n, tri = _generic(seed)
    for falloff, rule in RULES:
        a = reference_occlusion(x, n, tri, 1.0, falloff, rule)
        b = crosscheck_occlusion(x, n, tri, 1.0, falloff, rule)
        assert abs(a - b) < 1e-9, (falloff, rule, a, b)


def test_two_methods_agree_straddling_and_clipped():
    """The tangent plane and the sphere both cut the triangle."""
    x, n = np.zeros(3), _unit([0.1, 0.2, 0.95])
    tri = np.array([[-1.5, 0.3, -0.6], [1.6, 0.4, 0.9], [0.1, -1.2, 0.4]])
    for falloff, rule in RULES:
        a = reference_occlusion(x, n, tri, 1.0, falloff, rule)
        b = crosscheck_occlusion(x, n, tri, 1.0, falloff, rule)
        assert a > 0.1 and abs(a - b) < 1e-9, (falloff, rule, a, b)


def test_linear_is_the_mean_of_step_over_delta():
    """O_lin(delta) = (1/delta) Int_0^delta O_step(s) ds, the s-integral done by Gauss-Legendre
    (cosine-graded nodes) between the radii where the sphere meets the plane, edges and
    vertices; O_step(s) from the second method (fast), O_lin from the oracle."""
    x, n = np.zeros(3), _unit([0.2, 0.1, 0.97])
    tri = np.array([[-0.3, -0.2, 0.4], [0.5, -0.1, 0.5], [0.1, 0.6, 0.7]])
    delta = 1.0
    m = _unit(np.cross(tri[1] - tri[0], tri[2] - tri[0]))
    h = abs(m @ (x - tri[0]))
    c = x - (m @ (x - tri[0])) * m
    bps = [h] + [float(np.linalg.norm(v - x)) for v in tri]
    for i in range(3):
        a, b = tri[i], tri[(i + 1) % 3]
        e = _unit(b - a)
        foot = a + ((c - a) @ e) * e
        bps.append(math.hypot(h, float(np.linalg.norm(foot - c))))
    bps = sorted(b for b in set(bps) if 0 < b < delta) + [delta]
    nodes, weights = np.polynomial.legendre.leggauss(8)
    total = 0.0
    for a, b in zip(bps[:-1], bps[1:]):
        for t, w in zip(nodes, weights):
            u = 0.5 * math.pi * (t + 1)
            s = a + 0.5 * (b - a) * (1 - math.cos(u))
            ds = 0.25 * math.pi * (b - a) * math.sin(u)
            total += w * ds * crosscheck_occlusion(x, n, tri, s, "step")
    lin = reference_occlusion(x, n, tri, delta, "linear")
    assert lin > 0.05
    assert abs(total / delta - lin) < 1e-7


# ---------------------------------------------------------------------------------------------
# invariances and conventions
# ---------------------------------------------------------------------------------------------
CFG_X = np.array([0.05, -0.1, 0.02])
CFG_N = _unit([0.2, 0.3, 0.9])
CFG_T = np.array([[-0.9, -0.2, 0.5], [0.8, -0.6, -0.1], [0.3, 0.9, 0.35]])


def test_scale_translation_winding_invariance():
    ref = {f: reference_occlusion(CFG_X, CFG_N, CFG_T, 1.0, f) for f in ("step", "linear")}
    assert ref["step"] > 0.5 and ref["linear"] > 0.3
    variants = [(s * CFG_X, CFG_N, s * CFG_T, s) for s in (1e-3, 1e4)]
    shift = np.array([1e3, -2e3, 5e2])
    variants.append((CFG_X + shift, CFG_N, CFG_T + shift, 1.0))
    variants.append((CFG_X, 3.7 * CFG_N, CFG_T[[1, 0, 2]], 1.0))  # non-unit n, other winding
    for x, n, tri, delta in variants:
        for f in ("step", "linear"):
            # translation by 1e3 rounds the float64 inputs at ~1e-13: allow that much
            assert abs(reference_occlusion(x, n, tri, delta, f) - ref[f]) < 1e-11


def test_conventions():
    x, n = np.zeros(3), np.array([0.0, 0.0, 1.0])
    base = np.array([[-0.4, -0.3, 0.0], [0.7, -0.2, 0.0], [0.1, 0.8, 0.0]])
    for falloff, rule in RULES:
        # receiver in the occluder's plane (inside, on an edge, at a vertex, within 1e-5 delta)
        for xx in (x, 0.5 * (base[0] + base[1]), base[2], np.array([0.0, 0.0, 9e-6])):
            assert reference_occlusion(xx, n, base, 1.0, falloff, rule) == 0.0
        assert reference_occlusion(x, n, base + [0, 0, 2e-5], 1.0, falloff, rule) > 0.4
        # zero-area triangles
        line = np.array([[0.0, 0.0, 0.5], [0.3, 0.1, 0.6], [0.6, 0.2, 0.7]])
        point = np.array([[0.1, 0.1, 0.5]] * 3)
        assert reference_occlusion(x, n, line, 1.0, falloff, rule) == 0.0
        assert reference_occlusion(x, n, point, 1.0, falloff, rule) == 0.0
        # entirely below the tangent plane / beyond delta
        assert reference_occlusion(x, n, base - [0, 0, 0.3], 1.0, falloff, rule) == 0.0
        assert reference_occlusion(x, n, base + [0, 0, 1.01], 1.0, falloff, rule) == 0.0
    with pytest.raises(ValueError):
        reference_occlusion(x, n, base + [0, 0, 0.2], 1.0, "cubic")
    with pytest.raises(ValueError):
        reference_occlusion([np.nan, 0, 0], n, base + [0, 0, 0.2], 1.0)


def test_orderings():
    """0 <= linear <= step <= paper_step (the ball only removes area), paper_linear <= paper_step."""
    x, n, tri = _generic(4)
    v = {k: reference_occlusion(x, n, tri, 1.0, *k) for k in RULES}
    assert 0.0 < v[("linear", "exact")] < v[("step", "exact")] <= v[("step", "paper")] <= 1.0
    assert v[("linear", "paper")] <= v[("step", "paper")]


def test_point_triangle_distance():
    tri = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    assert point_triangle_distance([0.3, 0.3, 0.7], tri) == pytest.approx(0.7, abs=1e-15)
    assert point_triangle_distance([1.0, -0.4, 0.3], tri) == pytest.approx(0.5, abs=1e-15)
    assert point_triangle_distance([-0.3, -0.4, 0.0], tri) == pytest.approx(0.5, abs=1e-15)
    assert point_triangle_distance([0.5, 0.2, 0.0], tri) == 0.0
    # against dense sampling of the triangle (an upper bound that converges)
    rng = np.random.default_rng(3)
    g = np.linspace(0.0, 1.0, 401)
    s, t = np.meshgrid(g, g)
    keep = s + t <= 1.0
    s, t = s[keep], t[keep]
    for _ in range(5):
        tr = rng.normal(size=(3, 3))
        p = rng.normal(size=3) * 1.5
        pts = tr[0] + s[:, None] * (tr[1] - tr[0]) + t[:, None] * (tr[2] - tr[0])
        brute = np.min(np.linalg.norm(pts - p, axis=1))
        d = point_triangle_distance(p, tr)
        assert d <= brute + 1e-12 and brute - d < 2e-2


def test_vectorised_point_triangle_distance_is_the_mpmath_one():
    """tests/geometry.py's float64 twin (used by the gather's and the quads' set checks) against
    the mpmath distance, on triangles of every size, slivers and a degenerate one."""
    from geometry import point_triangle_distance as vectorised
    rng = np.random.default_rng(8)
    tris = rng.normal(size=(40, 3, 3)) * rng.choice([0.01, 1.0, 30.0], 40)[:, None, None]
    tris[0, 2] = tris[0, 0] + 1e-7 * (tris[0, 1] - tris[0, 0])          # a sliver
    tris[1, 2] = tris[1, 1]                                              # no area
    points = rng.normal(size=(25, 3)) * 3.0
    got = vectorised(points, tris)
    want = np.array([[point_triangle_distance(p, t) for t in tris] for p in points])
    assert got.shape == (25, 40)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


# ---------------------------------------------------------------------------------------------
# the cached cases used by the kernel's tests
# ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def cases():
    with np.load(NPZ) as z:
        return {k: z[k] for k in z.files}


def test_npz_layout(cases):
    k = len(cases["label"])
    assert k >= 70 and len(set(cases["label"].tolist())) == k
    shapes = {"x": (k, 3), "n": (k, 3), "tri": (k, 3, 3), "delta": (k,), "step": (k,),
              "linear": (k,), "paper_step": (k,), "paper_linear": (k,), "dist": (k,)}
    for name, shape in shapes.items():
        assert cases[name].shape == shape and cases[name].dtype == np.float64, name
    assert cases["label"].dtype.kind == "U"
    for name in ("step", "linear", "paper_step", "paper_linear"):
        v = cases[name]
        assert np.all(np.isfinite(v)) and np.all(v >= 0.0) and np.all(v <= 1.0), name
    assert np.all(cases["linear"] <= cases["step"] + 1e-15)
    assert np.all(cases["paper_linear"] <= cases["paper_step"] + 1e-15)
    assert np.allclose(np.linalg.norm(cases["n"], axis=1), 1.0, atol=1e-15)
    assert sum(lab.startswith("generic_") for lab in cases["label"]) >= 40
    assert np.count_nonzero(cases["step"]) >= 50


def test_npz_closed_forms_and_groups(cases):
    val = {lab: {k: cases[k][i] for k in ("step", "linear", "paper_step", "paper_linear")}
           for i, lab in enumerate(cases["label"])}
    closed = {  # label: (step, linear) known exactly
        "floor_facing": (1 - 0.05 ** 2, 0.95 ** 2),
        "circle_tangent_edge_inside": (1 - 0.6 ** 2, 0.4 ** 2),
        "height_0.999_delta": (1 - 0.999 ** 2, 0.001 ** 2),
        "just_within_delta": (1 - 0.98 ** 2, 0.02 ** 2),
        "above_edge_h1e-4_facing": (0.5 * (1 - 1e-8), 0.5 * (1 - 1e-4) ** 2),
    }
    for lab, (s, lin) in closed.items():
        assert abs(val[lab]["step"] - s) < 1e-12, lab
        assert abs(val[lab]["linear"] - lin) < 1e-12, lab
    zero = ["coplanar_inside", "coplanar_inside_tilted_n", "coplanar_outside", "on_edge",
            "at_vertex", "on_edge_line_outside", "coplanar_within_tolerance", "coplanar_rotated",
            "below_tangent_plane", "below_touching_tangent_plane", "beyond_delta",
            "floor_receiver_up"]
    for lab in zero:
        assert all(v == 0.0 for v in val[lab].values()), lab
    group = [lab for lab in val if lab.startswith("scale_")] + ["translate_1e3", "winding_scale_1e+0"]
    assert len(group) == 7
    for lab in group:
        for k in val[lab]:
            assert abs(val[lab][k] - val["scale_1e+0"][k]) < 1e-11, (lab, k)


@pytest.mark.parametrize("label", ["generic_07", "sphere_one_inside", "above_vertex_h1e-4_tilted"])
def test_npz_is_current(cases, label):
    """Recompute a few cached cases: the npz matches this module's evaluator."""
    i = cases["label"].tolist().index(label)
    args = cases["x"][i], cases["n"][i], cases["tri"][i], cases["delta"][i]
    for falloff, rule in RULES:
        got = reference_occlusion(*args, falloff, rule)
        assert abs(got - cases[NPZ_KEY[(falloff, rule)]][i]) < 1e-13, (falloff, rule)
    assert abs(point_triangle_distance(cases["x"][i], cases["tri"][i]) - cases["dist"][i]) < 1e-15
