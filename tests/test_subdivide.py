"""The split rule's longest-edge bisection (core/subdivide.py): pieces within the edge limit that
tile their parent exactly (area, plane, winding, every point covered once), so the exact kernel,
additive over a partition, gives the parent's occlusion."""
import numpy as np
import pytest

from aov_addon.core import kernel, subdivide


def random_triangles(rng, n=40):
    tris = rng.normal(size=(n, 3, 3)) * rng.choice([0.1, 1.0, 5.0], n)[:, None, None]
    tris[0] = [[0, 0, 0], [8, 0, 0], [0, 0.01, 0]]          # a long sliver
    return tris


def edges(p):
    return np.linalg.norm(p - np.roll(p, -1, axis=1), axis=2)


def test_every_edge_within_the_limit_and_small_triangles_kept():
    rng = np.random.default_rng(1)
    tris = random_triangles(rng)
    pieces, parent = subdivide.split_long_edges(tris, 0.5)
    assert edges(pieces).max() <= 0.5 and len(pieces) > 10 * len(tris)
    assert np.all(np.diff(parent) >= 0) and set(parent) == set(range(len(tris)))
    small = tris[edges(tris).max(axis=1) <= 0.5]
    kept, kept_parent = subdivide.split_long_edges(small, 0.5)
    assert np.array_equal(kept, small) and np.array_equal(kept_parent, np.arange(len(small)))


def test_pieces_tile_their_parent():
    rng = np.random.default_rng(2)
    tris = random_triangles(rng, 12)
    pieces, parent = subdivide.split_long_edges(tris, 0.7)
    area = lambda p: 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    normal = lambda p: np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    sums = np.bincount(parent, weights=area(pieces), minlength=len(tris))
    np.testing.assert_allclose(sums, area(tris), rtol=1e-12)
    # same plane, same winding
    n = normal(tris)[parent]
    n /= np.linalg.norm(n, axis=1)[:, None]
    off = np.einsum("pkc,pc->pk", pieces - tris[parent][:, :1], n)
    assert np.abs(off).max() <= 1e-12 * np.abs(tris).max()
    assert (np.einsum("pc,pc->p", normal(pieces), n) > 0).all()
    # every random point of a parent lies in exactly one of its pieces
    for t in range(len(tris)):
        u = rng.random((200, 2))
        u = np.where(u.sum(axis=1, keepdims=True) > 1, 1 - u, u)
        pts = tris[t, 0] + u[:, :1] * (tris[t, 1] - tris[t, 0]) + u[:, 1:] * (tris[t, 2] - tris[t, 0])
        mine = pieces[parent == t]
        inside = np.zeros(len(pts), dtype=int)
        for q in mine:
            m = np.stack([q[1] - q[0], q[2] - q[0]], axis=1)           # (3, 2)
            coef, *_ = np.linalg.lstsq(m, (pts - q[0]).T, rcond=None)
            a, b = coef
            inside += (a >= -1e-12) & (b >= -1e-12) & (a + b <= 1 + 1e-12)
        assert (inside >= 1).all() and (inside == 1).mean() > 0.95, t


@pytest.mark.parametrize("falloff", ["step", "linear"])
def test_the_exact_kernel_of_the_pieces_is_the_parents(falloff):
    """The exact kernel integrates over the triangle, so a partition sums to the parent."""
    rng = np.random.default_rng(3)
    tri = np.array([[[-1.5, -1.2, 0.3], [1.8, -0.6, 0.45], [0.2, 1.7, 0.2]]])
    pieces, parent = subdivide.split_long_edges(tri, 0.4)
    assert len(pieces) > 20
    for n in rng.normal(size=(5, 3)) * [0.3, 0.3, 1.0] + [0, 0, 1]:
        n = n / np.linalg.norm(n)
        whole = kernel.occlusion(tri, n[None], True, falloff)[0]
        parts = kernel.occlusion(pieces, np.repeat(n[None], len(pieces), axis=0), True, falloff).sum()
        assert whole > 0.05 and abs(parts - whole) <= 1e-12, (whole, parts)


def test_a_split_that_would_exceed_the_budget_is_refused(monkeypatch):
    monkeypatch.setattr(subdivide, "MAX_TRIANGLES", 1000)
    with pytest.raises(MemoryError, match="1000"):
        subdivide.split_long_edges(np.array([[[0, 0, 0], [100, 0, 0], [0, 100, 0]]], float), 0.5)
