"""Huge triangles cut down to what float32 can hold near the receivers that see them.

bpy cannot be imported here. The GL passes take corners relative to the camera (or to a gather
chunk) in float32 and the kernel solves |a + t d|² = δ² per edge: a corner thousands of δ away
loses the δ² against |a|² (a 10 km floor at δ = 1: speckles, the contact shadow gone; 1e7 units:
nonsense). Only the part of a triangle within δ of a receiver matters, so a triangle larger than
``SIZE``·δ whose nearest receiver is close is bisected on its longest edge (in float64) until each
piece is at most max(SIZE·δ, SLOPE·d) across, d the piece's distance from the receivers: a piece
within reach of a receiver is then at most a few SIZE·δ from it, and far pieces, which only far
receivers can see (whose own float32 positions are no better than SLOPE·d), stay large. The
analytic integral over the pieces is the integral over the triangle; nothing else changes. The
gather, whose receivers each lie in a cell, clips each huge triangle to the box of every cell it
reaches instead (``clip_to_boxes``: a few δ across, whatever δ and the triangle).

Arrays: positions (n, 3, 3) float64 world; the receivers are a callable (centres (k, 3), radii (k,))
-> (d (k,) float64, away (k,) bool): a lower bound of each piece's distance from the receivers that
set its precision (the camera's eye, ``from_camera``), and whether it lies beyond reach of every
receiver (outside the δ-grown frustum): such pieces are dropped, as the culling would drop them.
"""
from __future__ import annotations

import numpy as np

from .errors import AOVError

# pieces near a receiver: at most this many δ across. The edge–ball roots lose about ε·|a|² (a the
# corner's offset in δ, ε = 2⁻²⁴): 64 δ keeps that near 1e-4 δ; the 1e3 δ that still looked fine
# is 0.06 δ
SIZE = 64.0
# ... and far from the eye or the receivers at most this fraction of their distance, where float32
# positions are no better than that distance's rounding either
SLOPE = 1.0 / 32.0
MAX_PIECES = 4_000_000


class PrecisionError(AOVError, MemoryError):
    """Cutting the huge triangles down would need more than MAX_PIECES pieces."""


def split_far_triangles(positions: np.ndarray, delta: float, receivers,
                        longest: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(pieces (m, 3, 3) float64, parent (m,) int64, barycentric (m, 3, 3) float64 of each piece's
    corners in its parent) of the triangles that need cutting (see the module), without the pieces
    beyond reach of every receiver; the other triangles are not in the result (callers keep them
    as they are, and drop those that were cut). Winding is kept. longest (n,): the triangles'
    ``longest_edges`` where the caller has them."""
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 3, 3)
    size = SIZE * float(delta)
    longest = longest_edges(p) if longest is None else longest
    with np.errstate(invalid="ignore"):
        todo = np.nonzero(np.isfinite(longest) & (longest > size))[0]
    done_b, done_parent = [], []
    bary = np.broadcast_to(np.eye(3), (len(todo), 3, 3)).copy()
    parent = todo
    total = 0
    while len(parent):
        q = np.einsum("kij,kjx->kix", bary, p[parent])
        edges = np.stack([q[:, 1] - q[:, 0], q[:, 2] - q[:, 1], q[:, 0] - q[:, 2]], axis=1)
        l2 = np.einsum("kij,kij->ki", edges, edges)
        centre = q.mean(axis=1)
        radius = np.sqrt(np.max(np.einsum("kij,kij->ki", q - centre[:, None], q - centre[:, None]), axis=1))
        d, away = receivers(centre, radius)
        limit = np.maximum(size, SLOPE * np.maximum(np.asarray(d, np.float64), 0.0))
        big = np.sqrt(l2.max(axis=1)) > limit
        final = ~big & ~away
        done_b.append(bary[final])
        done_parent.append(parent[final])
        total += int(final.sum())
        big &= ~away
        bary, parent, l2 = bary[big], parent[big], l2[big]
        if total + 2 * len(parent) > MAX_PIECES:
            raise PrecisionError(
                f"triangles over {SIZE:g}·δ across would need more than {MAX_PIECES:,} pieces to stay "
                "exact in float32 near every receiver; raise δ or cut the largest faces")
        # bisect each longest edge (corners rotated so that it is 0 -> 1)
        longest_edge = np.argmax(l2, axis=1)
        order = (longest_edge[:, None] + np.arange(3)) % 3
        b = np.take_along_axis(bary, order[:, :, None], axis=1)
        mid = 0.5 * (b[:, 0] + b[:, 1])
        bary = np.concatenate([np.stack([b[:, 0], mid, b[:, 2]], axis=1), np.stack([mid, b[:, 1], b[:, 2]], axis=1)])
        parent = np.concatenate([parent, parent])
    if not done_parent:
        return np.zeros((0, 3, 3)), np.zeros(0, np.int64), np.zeros((0, 3, 3))
    bary, parent = np.concatenate(done_b), np.concatenate(done_parent)
    order = np.argsort(parent, kind="stable")
    bary, parent = bary[order], parent[order]
    return np.einsum("kij,kjx->kix", bary, p[parent]), parent.astype(np.int64), bary


def longest_edges(p: np.ndarray) -> np.ndarray:
    """(n,) the longest edge of each triangle (n, 3, 3)."""
    p = np.asarray(p, dtype=np.float64).reshape(-1, 3, 3)
    if not len(p):
        return np.zeros(0)
    # one (n, 3) edge buffer reused: on a large soup the temporaries, not the arithmetic, cost
    edge = np.empty((len(p), 3))
    longest = None
    with np.errstate(invalid="ignore", over="ignore"):
        for i, j in ((0, 1), (1, 2), (2, 0)):
            np.subtract(p[:, i], p[:, j], out=edge)
            length2 = np.einsum("ni,ni->n", edge, edge)
            longest = length2 if longest is None else np.maximum(longest, length2, out=longest)
        return np.sqrt(longest, out=longest)


def needs_split(positions: np.ndarray, delta: float, longest: np.ndarray | None = None) -> bool:
    """Whether any finite triangle is larger than SIZE·δ (the cheap test before the real work);
    longest: the triangles' ``longest_edges`` where the caller has them."""
    longest = longest_edges(positions) if longest is None else longest
    with np.errstate(invalid="ignore"):
        return bool((np.isfinite(longest) & (longest > SIZE * float(delta))).any())


def from_camera(cam, delta: float):
    """The receivers of a camera pass: every one is seen from the eye (float32 camera-relative
    positions are as good as their distance from it) and lies inside the view frustum, so a piece
    beyond δ (with the prism margin) of the frustum is away."""
    from . import camera as camera_model
    from .tolerance import TOL
    world = camera_model.normalized_world_from_camera(cam)
    rot, eye = world[:3, :3], world[:3, 3]
    planes = camera_model.frustum_planes(cam)            # camera space, inside ≥ 0
    reach = float(delta) * (1.0 + TOL.prism_margin)

    def receivers(centres, radii):
        local = (centres - eye) @ rot                     # world to camera space
        side = local @ planes[:, :3].T + planes[:, 3]
        norms = np.linalg.norm(planes[:, :3], axis=1)
        away = (side / norms < -(radii[:, None] + reach)).any(axis=1)
        return np.linalg.norm(centres - eye, axis=1) - radii, away
    return receivers


def cut_soup(soup, delta: float, receivers, longest: np.ndarray | None = None):
    """``soup`` with its triangles that need it cut into pieces (``split_far_triangles``): the
    others in their order, then the pieces with their parents' object, material, flags and the
    parents' shading normals interpolated; the soup itself where nothing needs cutting. longest
    (n,): the soup's ``longest_edges`` where the caller has them."""
    from .soup import TriangleSoup, valid_triangles
    if not needs_split(soup.valid_positions, delta, None if longest is None else longest[soup.valid]):
        return soup
    positions = np.where(soup.valid[:, None, None], soup.positions, np.nan)
    pieces, parent, bary = split_far_triangles(positions, delta, receivers,
                                               None if longest is None else np.where(soup.valid, longest, np.nan))
    keep = np.ones(len(soup), dtype=bool)
    keep[parent] = False
    normals = np.einsum("kij,kjx->kix", bary, soup.normals[parent].astype(np.float64))
    normals /= np.maximum(np.linalg.norm(normals, axis=2, keepdims=True), 1e-30)

    def both(a, b):
        return np.concatenate([a[keep], b])

    return TriangleSoup(both(soup.positions, pieces), both(soup.normals, normals.astype(np.float32)),
                        both(soup.object_index, soup.object_index[parent]),
                        both(soup.material_index, soup.material_index[parent]),
                        both(soup.two_sided, soup.two_sided[parent]), both(soup.casts, soup.casts[parent]),
                        both(soup.receives, soup.receives[parent]), list(soup.object_names),
                        valid=both(soup.valid, valid_triangles(pieces)),   # the kept rows' as they were
                        object_scales=soup.object_scales, object_falloffs=soup.object_falloffs,
                        alpha=None if soup.alpha is None else soup.alpha.take_with_pieces(keep, parent, bary))


def clip_to_boxes(tris: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each triangle (k, 3, 3) float64 clipped to its axis-aligned box [lo, hi] (k, 3) in float64
    (Sutherland–Hodgman, one plane at a time: a crossing is formed only between corners on opposite
    sides), as a fan: (pieces (k, 7, 3, 3), valid (k, 7) bool). Winding is kept; a triangle that
    misses its box gives no piece."""
    tris = np.asarray(tris, dtype=np.float64).reshape(-1, 3, 3)
    k = len(tris)
    poly = np.zeros((k, 9, 3))
    poly[:, :3] = tris
    count = np.full(k, 3)
    rows = np.arange(k)
    for axis in range(3):
        for sign, bound in ((1.0, lo[:, axis]), (-1.0, hi[:, axis])):
            d = sign * (poly[:, :, axis] - bound[:, None])          # ≥ 0: inside
            out = np.zeros_like(poly)
            n_out = np.zeros(k, dtype=np.int64)
            for i in range(9):
                j = (i + 1) % 9
                live = i < count
                nxt = np.where(j < count, j, 0)
                di, dj = d[rows, i], d[rows, nxt]
                pi, pj = poly[rows, i], poly[rows, nxt]
                keep = live & (di >= 0.0)
                out[rows[keep], n_out[keep]] = pi[keep]
                n_out += keep
                cross = live & ((di >= 0.0) != (dj >= 0.0))
                denom = np.where(cross, di - dj, 1.0)
                q = (di[:, None] * pj - dj[:, None] * pi) / denom[:, None]
                out[rows[cross], n_out[cross]] = q[cross]
                n_out += cross
            poly, count = out, np.minimum(n_out, 9)
    pieces = np.stack([np.stack([poly[:, 0], poly[:, f + 1], poly[:, f + 2]], axis=1) for f in range(7)], axis=1)
    valid = np.arange(7)[None, :] + 3 <= count[:, None]
    return pieces, valid
