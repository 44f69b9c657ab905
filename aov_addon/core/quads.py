"""Coplanar triangle pairs drawn as one quad prism: half the prisms of a triangulated quad mesh.

bpy cannot be imported here. A convex planar quad's occlusion is exactly the sum of its two
triangles' (each kernel term is an integral over the polygon), so the camera pass draws such a pair
as one prism with one kernel call of 5 contour edges instead of two of 4 (shaders/aov_kernel.glsl
``aov_occlusion_quad``). Pairs are found once per soup from shared corner positions and cached by
the soup's digest; a pair is only made where the result stays exact to float32 rounding: same
object, same sidedness, both casting, opposite traversal of the shared edge (one orientation), the
fourth corner within ``TOL.quad_planarity`` of the first triangle's plane, and a strictly convex
quad (the kernel's closed-form clip needs the kept corners to be one run).
"""
from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from .tolerance import TOL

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


def _mix64(x: np.ndarray) -> np.ndarray:
    """splitmix64's finalizer: every input bit reaches every output bit."""
    x = x ^ (x >> np.uint64(30))
    x = x * np.uint64(0xBF58476D1CE4E5B9)
    x = x ^ (x >> np.uint64(27))
    x = x * np.uint64(0x94D049BB133111EB)
    return x ^ (x >> np.uint64(31))


def _corner_ids(positions: np.ndarray) -> np.ndarray:
    """(n, 3) int64: the same id for bitwise equal corners (and, rarely, for a hash collision:
    ``find_pairs`` checks the shared corners' positions)."""
    flat = np.ascontiguousarray(positions.reshape(-1, 3), dtype=np.float64) + 0.0  # -0.0 is 0.0
    words = flat.view(np.uint64)
    key = np.zeros(len(flat), np.uint64)
    for column in range(3):
        key = _mix64(key ^ words[:, column])
    _, ids = np.unique(key, return_inverse=True)
    return ids.reshape(len(positions), 3).astype(np.int64)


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
    """Disjoint pairs of eligible triangles (positions (n, 3, 3) float64, eligible (n,) bool) that
    make exact convex quads; a triangle with several candidates pairs along its longest shared edge
    (the diagonal of a triangulated quad), mutual choices first."""
    n = len(positions)
    empty = QuadPairs(*(np.zeros(0, np.int64),) * 2, *(np.zeros(0, np.int8),) * 2)
    rows = np.nonzero(eligible)[0]
    if len(rows) < 2:
        return empty
    pos = np.asarray(positions[rows], dtype=np.float64)
    ids = _corner_ids(pos)
    start, end = ids, np.roll(ids, -1, axis=1)
    lo, hi = np.minimum(start, end).ravel(), np.maximum(start, end).ravel()
    key = lo * (int(ids.max()) + 1) + hi
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    same = sorted_key[1:] == sorted_key[:-1]
    # an edge shared by exactly two triangles (not a fan of three or more around one edge)
    single = same.copy()
    single[1:] &= ~same[:-1]
    single[:-1] &= ~same[1:]
    i, j = order[:-1][single], order[1:][single]  # corner-edge ids: triangle * 3 + corner
    ti, tj = i // 3, j // 3
    ok = (ti != tj) & (object_index[rows][ti] == object_index[rows][tj])
    ok &= two_sided[rows][ti] == two_sided[rows][tj]
    i, j, ti, tj = i[ok], j[ok], ti[ok], tj[ok]
    # corner ids of triangle t's corner k + s, as flat rows t * 3 + (k + s) % 3
    def after(corner_edge, t, step):
        return t * 3 + (corner_edge - t * 3 + step) % 3
    flat_ids, flat_pos = ids.ravel(), pos.reshape(-1, 3)
    # one orientation: the second triangle runs the shared edge the other way (the positions
    # themselves are compared: corner ids come from a hash)
    ok = flat_ids[i] == flat_ids[after(j, tj, 1)]
    i, j, ti, tj = i[ok], j[ok], ti[ok], tj[ok]
    ok = (flat_pos[i] == flat_pos[after(j, tj, 1)]).all(axis=1)
    ok &= (flat_pos[after(i, ti, 1)] == flat_pos[j]).all(axis=1)
    i, j, ti, tj = i[ok], j[ok], ti[ok], tj[ok]
    if not len(ti):
        return empty
    ei, apex = i - ti * 3, (j - tj * 3 + 2) % 3
    quad = np.stack([flat_pos[i], flat_pos[tj * 3 + apex], flat_pos[after(i, ti, 1)],
                     flat_pos[after(i, ti, 2)]], axis=1)
    sides = np.roll(quad, -1, axis=1) - quad
    size2 = np.einsum("kij,kij->ki", sides, sides).max(axis=1)
    normal = np.cross(quad[:, 2] - quad[:, 0], quad[:, 3] - quad[:, 1])
    normal /= np.maximum(np.linalg.norm(normal, axis=1), 1e-300)[:, None]
    planar = np.ones(len(ti), bool)
    for corner in range(4):
        off = np.einsum("ki,ki->k", normal, quad[:, corner] - quad[:, 0])
        planar &= np.abs(off) <= TOL.quad_planarity * np.sqrt(size2)
    convex = np.ones(len(ti), bool)
    for corner in range(4):
        turn = np.einsum("ki,ki->k", np.cross(sides[:, corner], sides[:, (corner + 1) % 4]), normal)
        convex &= turn > TOL.quad_convexity * size2
    ok = planar & convex
    ti, ei, tj, apex = ti[ok], ei[ok], tj[ok], apex[ok]
    shared = np.linalg.norm(quad[ok, 2] - quad[ok, 0], axis=1)

    # greedy mutual matching: each round, every free triangle picks its longest free candidate
    # edge (ties by candidate order); a candidate both ends pick is taken
    partner = np.full(len(rows), -1, np.int64)
    chosen = []
    candidates = np.arange(len(ti))
    rank = np.lexsort((candidates, -shared))  # best first
    position_in_rank = np.empty(len(ti), np.int64)
    position_in_rank[rank] = np.arange(len(ti))
    for _ in range(8):
        candidates = candidates[(partner[ti[candidates]] < 0) & (partner[tj[candidates]] < 0)]
        if not len(candidates):
            break
        best = np.full(len(rows), np.iinfo(np.int64).max)
        np.minimum.at(best, ti[candidates], position_in_rank[candidates])
        np.minimum.at(best, tj[candidates], position_in_rank[candidates])
        mine = position_in_rank[candidates]
        won = candidates[(best[ti[candidates]] == mine) & (best[tj[candidates]] == mine)]
        if not len(won):
            break
        partner[ti[won]] = tj[won]
        partner[tj[won]] = ti[won]
        chosen.append(won)
    if not chosen:
        return empty
    won = np.sort(np.concatenate(chosen))
    return QuadPairs(rows[ti[won]], rows[tj[won]], ei[won].astype(np.int8), apex[won].astype(np.int8))


_PAIRS: OrderedDict = OrderedDict()
_PAIRS_LOCK = threading.Lock()


def soup_pairs(soup, digest: bytes) -> QuadPairs:
    """The pairs of a TriangleSoup's valid casting triangles, kept for the last PAIRS_KEEP soups
    by their digest (``camera_pass._soup_digest``)."""
    with _PAIRS_LOCK:
        if digest in _PAIRS:
            _PAIRS.move_to_end(digest)
            return _PAIRS[digest]
    pairs = find_pairs(soup.positions, soup.valid & soup.casts, soup.object_index, soup.two_sided)
    with _PAIRS_LOCK:
        _PAIRS[digest] = pairs
        while len(_PAIRS) > PAIRS_KEEP:
            _PAIRS.popitem(last=False)
    return pairs


def clear_pairs() -> None:
    with _PAIRS_LOCK:
        _PAIRS.clear()
