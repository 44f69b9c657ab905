"""Coplanar triangle pairs drawn as one quad prism: half the prisms of a triangulated quad mesh.

bpy cannot be imported here. A convex planar quad's occlusion is exactly the sum of its two
triangles' (each kernel term is an integral over the polygon), so the camera pass draws such a pair
as one prism with one kernel call of 5 contour edges instead of two of 4 (shaders/aov_kernel.glsl
``aov_occlusion_quad``). Pairs are found once per soup among consecutive triangles sharing an edge
and cached by the soup's digest; a pair is only made where the result stays exact to float32
rounding: same object, same sidedness, both casting, opposite traversal of the shared edge (one
orientation), every corner within ``TOL.quad_planarity`` of the quad's plane, and a strictly
convex quad (the kernel's closed-form clip needs the kept corners to be one run).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .cache import BoundedCache
from .tolerance import TOL
from .topology import corner_keys

# soups whose pairs are kept (a bake, then the next frame or preview of the same geometry)
PAIRS_KEEP = 2


@dataclass
class QuadPairs:
    """first, second : (q,) int64 soup rows of the two triangles; edge : (q,) int8, the corner k of
    ``first`` whose edge k → k+1 is shared; apex : (q,) int8, the corner of ``second`` that is not
    on it. The quad's corners in ``first``'s orientation are (first[k], second[apex],
    first[k+1], first[k+2])."""

    first: np.ndarray
    second: np.ndarray
    edge: np.ndarray
    apex: np.ndarray

    def __len__(self) -> int:
        return len(self.first)


def quad_corners(positions: np.ndarray, pairs: QuadPairs, first_rows: np.ndarray | None = None,
                 second_rows: np.ndarray | None = None) -> np.ndarray:
    """(q, 4, 3) corners of each pair's quad, taken from ``positions`` (n, 3, 3) (any dtype) at the
    pairs' rows (or at first_rows / second_rows, the same triangles' rows in another array)."""
    f = pairs.first if first_rows is None else first_rows
    s = pairs.second if second_rows is None else second_rows
    k = pairs.edge.astype(np.int64)
    return np.stack([positions[f, k], positions[s, pairs.apex.astype(np.int64)],
                     positions[f, (k + 1) % 3], positions[f, (k + 2) % 3]], axis=1)


def find_pairs(positions: np.ndarray, eligible: np.ndarray, object_index: np.ndarray,
               two_sided: np.ndarray) -> QuadPairs:
    """Disjoint pairs of consecutive eligible triangles (positions (n, 3, 3) float64, eligible
    (n,) bool) that make exact convex quads. Only neighbours in the soup are tried: a polygon's
    triangles are consecutive in Blender's loop triangles (and in most exporters'), which finds
    26,492 pairs on Sibenik, 96 % of what a matching over all shared edges finds, in O(n) with no
    sort (that matching: 0.16 s there, seconds at 2M triangles). In a run of consecutive
    candidates (a strip) every other pair is taken from the run's start."""
    n = len(positions)
    empty = QuadPairs(*(np.zeros(0, np.int64),) * 2, *(np.zeros(0, np.int8),) * 2)
    if n < 2:
        return empty
    p = np.asarray(positions, dtype=np.float64)
    a, b = p[:-1], p[1:]
    candidate = eligible[:-1] & eligible[1:] & (object_index[:-1] == object_index[1:])
    candidate &= two_sided[:-1] == two_sided[1:]
    # corners compared by a 64-bit hash of their coordinates' bits (one comparison instead of 3; a
    # collision only costs a pair: the positions of the shared corners are compared below)
    key = corner_keys(p)
    same = key[:-1, :, None] == key[1:, None, :]  # (n - 1, 3, 3): corner k of a is corner j of b
    rows = np.nonzero(candidate & same.any(axis=(1, 2)))[0]
    a, b, same = a[rows], b[rows], same[rows]
    # the shared edge a[k] -> a[k+1] is b[j+1] -> b[j] (one orientation)
    edge = np.full(len(rows), -1, np.int64)
    apex = np.zeros(len(rows), np.int64)
    for k in range(3):
        for j in range(3):
            hit = np.nonzero(same[:, k, (j + 1) % 3] & same[:, (k + 1) % 3, j] & (edge < 0))[0]
            exact = ((a[hit, k] == b[hit, (j + 1) % 3]).all(axis=1)
                     & (a[hit, (k + 1) % 3] == b[hit, j]).all(axis=1))
            edge[hit[exact]] = k
            apex[hit[exact]] = (j + 2) % 3
    keep = edge >= 0
    rows, a, b, edge, apex = rows[keep], a[keep], b[keep], edge[keep], apex[keep]
    if not len(rows):
        return empty
    at = np.arange(len(rows))
    quad = np.stack([a[at, edge], b[at, apex], a[at, (edge + 1) % 3], a[at, (edge + 2) % 3]], axis=1)
    sides = np.roll(quad, -1, axis=1) - quad
    size2 = np.einsum("kij,kij->ki", sides, sides).max(axis=1)
    normal = np.cross(quad[:, 2] - quad[:, 0], quad[:, 3] - quad[:, 1])
    normal /= np.maximum(np.linalg.norm(normal, axis=1), 1e-300)[:, None]
    ok = np.ones(len(rows), bool)
    for corner in range(4):
        off = np.einsum("ki,ki->k", normal, quad[:, corner] - quad[:, 0])
        ok &= np.abs(off) <= TOL.quad_planarity * np.sqrt(size2)
        turn = np.einsum("ki,ki->k", np.cross(sides[:, corner], sides[:, (corner + 1) % 4]), normal)
        ok &= turn > TOL.quad_convexity * size2
    rows, edge, apex = rows[ok], edge[ok], apex[ok]
    # strips: candidates i and i + 1 share triangle i + 1; take every other from each run's start
    run_start = np.ones(len(rows), bool)
    run_start[1:] = rows[1:] != rows[:-1] + 1
    start_of = np.maximum.accumulate(np.where(run_start, np.arange(len(rows)), 0))
    take = (np.arange(len(rows)) - start_of) % 2 == 0
    rows, edge, apex = rows[take], edge[take], apex[take]
    return QuadPairs(rows.astype(np.int64), rows.astype(np.int64) + 1, edge.astype(np.int8), apex.astype(np.int8))


_PAIRS = BoundedCache(PAIRS_KEEP)


def soup_pairs(soup, digest: bytes) -> QuadPairs:
    """The pairs of a TriangleSoup's valid casting triangles, kept for the last PAIRS_KEEP soups
    by their digest (``prepared_view.soup_digest``)."""
    pairs = _PAIRS.get(digest)
    if pairs is None:
        pairs = find_pairs(soup.positions, soup.valid & soup.casts & ~soup.alpha_masked, soup.object_index,
                           soup.two_sided)   # an alpha-masked triangle's rays read its own UVs
        _PAIRS.put(digest, pairs)
    return pairs


def clear_pairs() -> None:
    _PAIRS.clear()
