"""The float64 numpy kernel against an independent high-precision evaluation (mpmath quadrature in
tests/reference_integrals.py, cached in tests/references/kernel_cases.npz)."""
from pathlib import Path

import numpy as np
import pytest

import claims
from aov_addon.core import kernel

CASES = Path(__file__).resolve().parent / "references" / "kernel_cases.npz"


@pytest.fixture(scope="module")
def cases():
    data = np.load(CASES, allow_pickle=False)
    return {k: data[k] for k in data.files}


def ours(cases, falloff, rule, nodes=kernel.DEFAULT_NODES, scale=1.0):
    p = (cases["tri"] - cases["x"][:, None, :]) / cases["delta"][:, None, None]
    return kernel.occlusion(p * scale, cases["n"], True, falloff, rule, nodes)


def test_step_is_exact(cases):
    err = np.abs(ours(cases, "step", "exact") - cases["step"])
    worst = int(np.argmax(err))
    assert err.max() <= claims.limit("kernel.step"), (err.max(), str(cases["label"][worst]))


@pytest.mark.parametrize("falloff,key", [("step", "paper_step"), ("linear", "paper_linear")])
def test_paper_rule(cases, falloff, key):
    err = np.abs(ours(cases, falloff, "paper") - cases[key])
    worst = int(np.argmax(err))
    assert err.max() <= claims.limit("kernel.paper"), (err.max(), str(cases["label"][worst]))


def test_linear_is_exact(cases):
    err = np.abs(ours(cases, "linear", "exact") - cases["linear"])
    worst = int(np.argmax(err))
    assert err.max() <= claims.limit("kernel.linear"), (err.max(), str(cases["label"][worst]))


def test_linear_quadrature_converges(cases):
    errors = {nodes: np.abs(ours(cases, "linear", "quadrature", nodes) - cases["linear"]).max()
              for nodes in (2, 4, 8, 16)}
    # measured: 2.4e-3 (4 nodes), 8.3e-4 (8), 1.4e-4 (16); the kinks of step(s) where the sphere
    # starts to cut an edge or passes a corner limit the order
    assert errors[16] <= 2e-4, errors
    assert errors[kernel.DEFAULT_NODES] <= claims.limit("kernel.quadrature"), errors
    assert errors[16] < errors[4] < errors[2], errors


def test_results_are_finite_and_bounded(cases):
    for falloff in kernel.FALLOFFS:
        for rule in kernel.RULES:
            value = ours(cases, falloff, rule)
            assert np.isfinite(value).all() and (value >= 0).all() and (value <= 1).all()


def test_one_sided_sees_only_its_front():
    tri = np.array([[[-1.0, -1.0, 0.5], [1.0, -1.0, 0.5], [0.0, 1.0, 0.5]]])  # normal +z
    n = np.array([[0.0, 0.0, 1.0]])
    two = kernel.occlusion(tri, n, True, "step")
    assert two[0] > 0.1
    assert kernel.occlusion(tri, n, False, "step")[0] == 0.0            # receiver behind it
    assert kernel.occlusion(tri[:, ::-1], n, False, "step")[0] == pytest.approx(two[0], abs=1e-12)


def test_plane_analytic():
    """A huge plane at height h over the receiver: step = 1 − h², linear = (1 − h)² (units of δ)."""
    for h in (0.01, 0.3, 0.9):
        tri = np.array([[[-1e4, -1e4, h], [3e4, -1e4, h], [-1e4, 3e4, h]]])
        n = np.array([[0.0, 0.0, 1.0]])
        assert kernel.occlusion(tri, n, True, "step")[0] == pytest.approx(1 - h * h, abs=1e-9)
        assert kernel.occlusion(tri, n, True, "linear")[0] == pytest.approx((1 - h) ** 2, abs=1e-9)
        assert kernel.occlusion(tri, n, True, "linear", "quadrature", nodes=16)[0] == pytest.approx((1 - h) ** 2, abs=5e-6)
        assert kernel.occlusion(tri, n, True, "linear", "quadrature")[0] == pytest.approx((1 - h) ** 2, abs=1e-3)


def test_degenerate_pairs_never_nan():
    rng = np.random.default_rng(7)
    base = rng.normal(size=(200, 3, 3))
    hard = [
        np.zeros((1, 3, 3)),                                              # a point at the receiver
        np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]]], float),              # receiver at a vertex, coplanar
        np.array([[[-1, 0, 0], [1, 0, 0], [0, 1, 0.3]]], float),           # receiver on an edge
        np.array([[[0, 0, 0.5], [1e-12, 0, 0.5], [0, 1e-12, 0.5]]], float),  # tiny
        np.array([[[-1, 0, 0.2], [1, 0, 0.2], [0, 1e-8, 0.2]]], float),    # sliver
        np.array([[[0, 0, 1e-20], [1, 0, 1e-20], [0, 1, 1e-20]]], float),  # all but coplanar
        np.array([[[-1, -1, -0.5], [1, -1, 0.5], [0, 1, 0]]], float),      # straddles the tangent plane
        np.array([[[0, 0, 1.0], [1, 0, 1.0], [0, 1, 1.0]]], float),        # touches the ball
    ]
    p = np.concatenate([base] + hard)
    for n in (np.array([0.0, 0.0, 1.0]), np.array([0.6, 0.0, 0.8]), np.array([1.0, 0.0, 0.0])):
        for falloff in kernel.FALLOFFS:
            for rule in kernel.RULES:
                v = kernel.occlusion(p, np.broadcast_to(n, (len(p), 3)), True, falloff, rule)
                assert np.isfinite(v).all() and (v >= 0).all() and (v <= 1).all()
