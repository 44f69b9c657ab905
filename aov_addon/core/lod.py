"""Occluder levels of detail: a finely tessellated surface costs what its shape needs.

bpy cannot be imported here. A triangle's volume holds every receiver within δ, so a surface of
triangles much smaller than δ puts (δ / size)² prisms on each receiver. Seen from farther away,
fewer, larger triangles give nearly the same occlusion. So the distances (0, δ] are cut into shells
[0, r₀), [r₀, r₁) … [r_{K−1}, 1) (units of δ, ``RADII``): the exact triangles stand for the
directions that meet them nearer than r₀, and level k, the surface clustered on a grid of cells
``CELL``·r_{k−1}·δ, for the directions that meet it at a distance in [r_{k−1}, r_k). Each shell's
kernel is exact for its geometry (``kernel.shell_occlusion``; the union rule's masks keep only the
hits in the shell, ``raymask.polygon_masks``), and the shells of one triangle add up to its
occlusion, so where a level's surface is the exact one (a plane) nothing changes; elsewhere the
error is the surface's displacement seen from at least r_{k−1}·δ.

A triangle larger than a level's cells (``BIG``·cell) is not clustered there: it stays exact up to
the first level whose cells are larger than it, as one shell [0, r) (``Levels.exact_outer``), so
a triangle over a quarter of δ (the last level's cells) is drawn as without levels: the large
triangles of walls and floors. A level clusters the level below with the triangles that join there,
and a corner shared with a triangle still exact in the level's shell keeps its place, so the
clustered surface meets it without a crack.

Clustering (Lindstrom's vertex clustering with quadrics): the corners of a level's triangles are
binned into grid cells, each cell's corners move to the point that minimises the squared distances
to the planes of its triangles (area-weighted quadric, pseudo-inverse truncated to the directions
the planes constrain, about the corners' mean), and triangles with two corners in one cell vanish.
Cells of one-sided and two-sided triangles are kept apart. Built once per soup and δ and kept by
their digest (``levels_of``).

Arrays: ``Levels.positions`` (m, 3, 3) float64 world, ``two_sided`` (m,) bool, ``object_index``
(m,) int32 (of a source triangle), ``shell`` (m, 2) float32 (inner, outer) in units of δ;
``exact_outer`` (n,) float32 per soup row.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .cache import BoundedCache
from .digest import digest
from .precision import longest_edges
from .soup import TriangleSoup, face_cross
from .topology import corner_keys, weld

RADII = (1.0 / 16.0, 1.0 / 8.0, 1.0 / 4.0, 1.0 / 2.0, 1.0)  # shell edges, units of δ
CELL = 0.5     # a level's cell edge, in units of the inner radius of its shell
BIG = 1.0      # a triangle whose longest edge is at least this many cells stays exact there
# auto counts the triangles whose longest edge is under this fraction of δ: a prism's screen area
# goes as (size + 2δ)², so a triangle near δ's size gains little from a shorter reach, and the
# levels' own triangles cost about as much as the ones they replace there (bench/lod.md); all that
# take part join the levels where those run, or the clustered surface cracks where they border
SMALL = 1.0 / 8.0
# auto: levels where at least this share of the casting triangles is under SMALL·δ (a finely
# tessellated scene); where fewer are, the levels' build costs about what they save (bench/lod.md)
AUTO_SHARE = 0.5
_EIGEN_KEEP = 0.01  # quadric directions weaker than this fraction of the strongest are left free
# _mixed_corners welds only the corners of the triangles that join at another level than most of
# their object's where those are under this share (else the look-up costs more than it spares)
ODD_SHARE = 0.25
LEVELS_KEEP = 2
LEVELS_MAX_BYTES = 256 << 20

_LEVELS = BoundedCache(LEVELS_KEEP, LEVELS_MAX_BYTES)


@dataclass
class Levels:
    """The clustered occluders of a soup and the exact shell of its own triangles (module doc)."""

    exact_outer: np.ndarray
    positions: np.ndarray
    two_sided: np.ndarray
    object_index: np.ndarray
    shell: np.ndarray

    def __len__(self) -> int:
        return len(self.positions)

    @property
    def nbytes(self) -> int:
        return int(sum(a.nbytes for a in (self.exact_outer, self.positions, self.two_sided,
                                           self.object_index, self.shell)))


def wanted(soup: TriangleSoup, settings, longest: np.ndarray | None = None) -> bool:
    """Whether a bake with ``settings`` (``BakeSettings``) draws levels of detail for ``soup``:
    ``lod`` True, or "auto" with the exact rule and the union where at least AUTO_SHARE of the
    casting valid triangles are under SMALL·δ and can take part (``taking_part``). longest (n,):
    the soup's ``precision.longest_edges`` where the caller has them."""
    if settings.lod != "auto":
        return settings.lod is True
    if settings.rule != "exact" or settings.compensation != "union":
        return False
    total = int((soup.casts & soup.valid).sum())
    if total == 0:
        return False
    part = taking_part(soup)
    longest = longest_edges(soup.positions[part]) if longest is None else longest[part]
    small = int((longest < SMALL * float(settings.delta)).sum())
    return small >= AUTO_SHARE * total


def taking_part(soup: TriangleSoup) -> np.ndarray:
    """(n,) bool: the casting valid triangles that levels may stand for. An object with a distance
    scale or falloff of its own stays exact (its shells would be its own); a level's surface has
    no UVs, so alpha-masked triangles stay exact too."""
    scales = soup.triangle_scales
    occludes = soup.casts & soup.valid & (True if scales is None else scales == 1.0)
    if soup.object_falloffs is not None:
        occludes &= soup.per_triangle(soup.object_falloffs) == 0
    return occludes & ~soup.alpha_masked


def levels_of(soup: TriangleSoup, delta: float, longest: np.ndarray | None = None) -> Levels:
    """``build_levels`` of the soup's casting valid triangles, kept by the digest of what they
    read and δ. longest (n,): the soup's ``precision.longest_edges`` where the caller has them."""
    occludes = taking_part(soup)
    key = (digest(soup.positions, soup.two_sided, soup.object_index, occludes), float(delta))
    kept = _LEVELS.get(key)
    if kept is None:
        kept = build_levels(soup.positions, soup.two_sided, soup.object_index, occludes, float(delta), longest)
        _LEVELS.put(key, kept, kept.nbytes)
    return kept


def clear_levels() -> None:
    _LEVELS.clear()


def shell_codes(shell: np.ndarray) -> np.ndarray:
    """(k,) int: each shell (k, 2) as 8·i + j with i its inner edge's index in (0,) + RADII and j
    its outer edge's in RADII (the gather's triangle table packs it beside the sidedness)."""
    edges = np.asarray((0.0,) + RADII, dtype=np.float32)
    inner = np.searchsorted(edges, shell[:, 0].astype(np.float32))
    outer = np.searchsorted(edges, shell[:, 1].astype(np.float32)) - 1
    return (8 * inner + outer).astype(np.int64)


def glsl_defines() -> dict:
    """The #defines of the shells' edges for the gather (shaders/gather.frag: AOV_LOD)."""
    edges = ", ".join(repr(float(r)) for r in (0.0,) + RADII)
    return {"AOV_LOD": True, "AOV_LOD_EDGES": len(RADII) + 1, "AOV_LOD_RADII": f"float[]({edges})"}



def build_levels(positions: np.ndarray, two_sided: np.ndarray, object_index: np.ndarray,
                 occludes: np.ndarray, delta: float, longest: np.ndarray | None = None) -> Levels:
    """The levels of the triangles ``occludes`` (n,) bool of positions (n, 3, 3) world (longest
    (n,): their ``precision.longest_edges``, None: computed here)."""
    p = np.asarray(positions, dtype=np.float64)
    n = len(p)
    radii = np.asarray(RADII, dtype=np.float64)
    cells = CELL * radii[:-1] * delta                    # level k = 1 … K: cells[k − 1]
    if longest is None:
        longest = longest_edges(p) if n else np.zeros(0)
    # the first level whose cells are larger than the triangle: it is clustered from there on
    small = longest[:, None] < BIG * cells[None, :]      # (n, K)
    first = np.where(small.any(axis=1), np.argmax(small, axis=1) + 1, len(radii))
    first = np.where(occludes, first, len(radii))
    exact_outer = radii[first - 1].astype(np.float32)
    parts = []
    # a corner shared with a triangle that is still exact in a level's shell keeps its place there,
    # so the clustered surface meets that triangle's edges without a crack; the triangles that are
    # still exact only get fewer from level to level, so a corner kept at level k is still where it
    # was when level k + 1 clusters level k's triangles with those that join there (each corner
    # carries its vertex's id + 1 while it is kept, 0 once it is a cell's point). Only the objects
    # whose triangles join at different levels can have such corners: the others are not welded.
    corner_ids, last_join = _mixed_corners(p, first, object_index)
    prev, prev_src, prev_ids = np.zeros((0, 3, 3)), np.zeros(0, np.int64), np.zeros((0, 3), np.int64)
    for k in range(1, len(radii)):
        joining = np.nonzero(occludes & (first == k))[0]
        members = np.concatenate([prev_src, joining])
        if len(members) == 0:
            continue
        ids = np.concatenate([prev_ids, corner_ids[joining]])
        pinned = np.where(last_join[ids] > k, ids, 0)
        tri, keep, kept_ids = cluster(np.concatenate([prev, p[joining]]), two_sided[members],
                                      cells[k - 1], pinned)
        src = members[keep]
        shell = np.tile(np.array([radii[k - 1], radii[k]], dtype=np.float32), (len(tri), 1))
        parts.append((tri, two_sided[src], object_index[src], shell))
        prev, prev_src, prev_ids = tri, src, kept_ids
    if not parts:
        return Levels(exact_outer, np.zeros((0, 3, 3)), np.zeros(0, bool), np.zeros(0, np.int32),
                      np.zeros((0, 2), np.float32))
    return Levels(exact_outer, *(np.concatenate(a) for a in zip(*parts)))


def _mixed_corners(p: np.ndarray, first: np.ndarray, object_index: np.ndarray):
    """The corners of the triangles p (n, 3, 3) in objects whose triangles join the levels at
    different ones (``first`` (n,)), welded: (their vertex id + 1, 0 elsewhere (n, 3); per id + 1,
    the last level its vertex's triangles join (v + 1,), 0 at 0)."""
    n = len(p)
    ids = np.zeros((n, 3), np.int64)
    if n == 0:
        return ids, np.zeros(1, np.int64)
    objects = np.asarray(object_index, dtype=np.int64)
    span = int(objects.max()) + 1
    lo = np.full(span, np.iinfo(np.int64).max)
    hi = np.full(span, -1)
    np.minimum.at(lo, objects, first)
    np.maximum.at(hi, objects, first)
    rows = np.nonzero((lo != hi)[objects])[0]
    # a vertex whose triangles join at different levels has one that joins at another level than
    # most of its object's: only the corners where such a triangle has one need an id (the others
    # are never pinned), which spares welding every corner of a mesh with a few odd triangles
    levels = int(first.max()) + 1
    per_object = np.bincount(objects * levels + first, minlength=span * levels).reshape(span, levels)
    odd = first[rows] != np.argmax(per_object, axis=1)[objects[rows]]
    mixed = p[rows]
    keys = corner_keys(mixed)                                     # (r, 3)
    if len(rows) and odd.mean() < ODD_SHARE:
        odd_keys = np.unique(keys[odd])
        # a bit table of the keys' low bits first (a random look-up into a few MB, where a sorted
        # search takes ~17), then the exact key among the few that pass
        bits = np.uint64((1 << 22) - 1)
        table = np.zeros(1 << 22, bool)
        table[odd_keys & bits] = True
        maybe = np.nonzero(table[(keys & bits).reshape(-1)])[0]
        at = np.minimum(np.searchsorted(odd_keys, keys.reshape(-1)[maybe]), len(odd_keys) - 1)
        wanted = np.zeros(keys.size, bool)
        wanted[maybe] = odd_keys[at] == keys.reshape(-1)[maybe]  # hash matches; weld compares positions
        wanted = np.nonzero(wanted)[0]
    else:
        wanted = slice(None)
    vertex = weld(mixed.reshape(-1, 3)[wanted], keys.reshape(-1)[wanted])
    corner_ids = np.zeros(keys.size, np.int64)
    corner_ids[wanted] = vertex + 1
    ids[rows] = corner_ids.reshape(keys.shape)
    last_join = np.zeros(len(vertex) + 1, np.int64)
    np.maximum.at(last_join, vertex + 1, np.repeat(first[rows], 3)[wanted])
    return ids, last_join


def cluster(p: np.ndarray, two_sided: np.ndarray, cell: float, pinned: np.ndarray | None = None):
    """Vertex clustering of triangles p (m, 3, 3) on a grid of edge ``cell`` (module doc): (the
    clustered triangles (q, 3, 3), the rows of p (q,) they come from). Triangles that collapse
    (two corners in one cell) and repeats of one triangle (the same cells, the same orientation
    where one-sided) are dropped. pinned (m, 3) int64: 0, or the id of a corner that stays where it
    is (its own cell, shared by the corners of that id); the third result is its value at the
    clustered triangles' corners (q, 3)."""
    m = len(p)
    corners = p.reshape(-1, 3)
    pinned = np.zeros((m, 3), np.int64) if pinned is None else pinned
    pin = pinned.reshape(-1) > 0
    labels = [np.repeat(two_sided.astype(np.int64), 3)] + ([pinned.reshape(-1)] if pin.any() else [])
    cell_of = _cell_ids(corners, cell, labels)
    cells = int(cell_of.max()) + 1 if m else 0
    points = _cell_points(p, cell_of.reshape(m, 3), cells, cell)
    points[cell_of[pin]] = corners[pin]     # a pinned corner keeps its place
    cell_pin = np.zeros(cells, np.int64)
    cell_pin[cell_of] = pinned.reshape(-1)
    cell_of = cell_of.reshape(m, 3)
    a, b, c = cell_of[:, 0], cell_of[:, 1], cell_of[:, 2]
    alive = np.nonzero((a != b) & (b != c) & (c != a))[0]
    ids = cell_of[alive]
    # one copy of each triangle: two-sided ones by their set of cells, one-sided by their cycle
    rot = np.argmin(ids, axis=1)
    cyc = np.stack([ids[np.arange(len(ids)), (rot + j) % 3] for j in range(3)], axis=1)
    canon = np.where(two_sided[alive][:, None], np.sort(ids, axis=1), cyc)
    first = np.sort(_unique_rows(canon)[0])
    rows = alive[first]
    return points[cell_of[rows]], rows, cell_pin[cell_of[rows]]


def _cell_ids(corners: np.ndarray, cell: float, labels: list) -> np.ndarray:
    """(k,) int64: a dense id of each corner's (k, 3) grid cell of edge ``cell`` and labels (each
    (k,) int64; a cell of one label is not one of another), in the order of (x, y, z, labels…).
    One packed int64 key per corner where the ranges fit (a large soup's first level bins millions
    of corners: the key's temporaries, not the sort, were most of its time)."""
    if not len(corners):
        return np.zeros(0, np.int64)
    # one coordinate at a time, arrays of length k: numpy's loops over a (k, 3) array run 3
    # elements at a time
    grid = np.empty((len(corners), 3))
    for j in range(3):
        np.divide(corners[:, j], cell, out=grid[:, j])
        np.floor(grid[:, j], out=grid[:, j])
    lo = np.array([grid[:, j].min() for j in range(3)])
    span = np.array([grid[:, j].max() for j in range(3)]) - lo + 1.0
    label_lo = [int(c.min()) for c in labels]
    label_span = [int(c.max()) - low + 1 for c, low in zip(labels, label_lo)]
    total = float(np.prod(span)) * float(np.prod(np.asarray(label_span, dtype=np.float64)))
    if not (total < 2.0 ** 62 and span.max() < 2.0 ** 53):    # also NaN; else not exact as floats
        rows = np.concatenate([grid.astype(np.int64), np.stack(labels, axis=1)], axis=1)
        return _unique_rows(rows)[1]
    packed = np.zeros(len(grid), np.int64)
    for j in range(3):
        packed *= int(span[j])
        packed += (grid[:, j] - lo[j]).astype(np.int64)
    for column, low, width in zip(labels, label_lo, label_span):
        packed *= width
        packed += column - low
    return _ranks(packed, total)


def _ranks(keys: np.ndarray, span: float) -> np.ndarray:
    """(k,) int64: each key's rank among the distinct keys (k,) int64 in [0, span), which it
    overwrites. Where the position fits beside the key in one int64, a sort of the values (several
    times faster than the argsort np.unique does) gives the order; two buffers of k are all it adds."""
    bits = max(int(len(keys) - 1).bit_length(), 1)
    if not len(keys) or span * 2.0 ** bits >= 2.0 ** 63:
        return np.unique(keys, return_inverse=True)[1].reshape(-1)
    keyed = np.left_shift(keys, bits, out=keys)
    order = np.arange(len(keys), dtype=np.int64)
    keyed |= order
    keyed.sort()
    np.bitwise_and(keyed, (1 << bits) - 1, out=order)
    keyed >>= bits
    rank = np.zeros(len(keys), np.int64)
    np.not_equal(keyed[1:], keyed[:-1], out=rank[1:])
    np.cumsum(rank, out=rank)
    keyed[order] = rank
    return keyed


def _unique_rows(rows: np.ndarray):
    """(index of each distinct row's first occurrence, inverse (k,)) of integer rows (k, c): the
    rows packed into one int64 where their ranges fit (a sort of k numbers, not of k rows)."""
    lo = rows.min(axis=0) if len(rows) else np.zeros(rows.shape[1], np.int64)
    span = (rows.max(axis=0) - lo + 1) if len(rows) else np.ones(rows.shape[1], np.int64)
    if float(np.prod(span.astype(np.float64))) < 2.0 ** 62:
        packed = np.zeros(len(rows), np.int64)
        for j in range(rows.shape[1]):
            packed = packed * span[j] + (rows[:, j] - lo[j])
        _, first, inverse = np.unique(packed, return_index=True, return_inverse=True)
    else:
        _, first, inverse = np.unique(rows, axis=0, return_index=True, return_inverse=True)
    return first, inverse.reshape(-1)


def _cell_points(p: np.ndarray, cell_of: np.ndarray, cells: int, cell: float) -> np.ndarray:
    """(cells, 3): each cell's point, the minimiser of its triangles' area-weighted plane quadric
    about the mean of its corners (directions the planes do not constrain stay at the mean); the
    mean where the minimiser would leave the cell's neighbourhood."""
    normal = face_cross(p)                                        # length = 2 × area
    area2 = np.sqrt(normal[0] * normal[0] + normal[1] * normal[1] + normal[2] * normal[2])
    floor = np.maximum(area2, 1e-300)
    unit = np.stack([c / floor for c in normal], axis=1)
    offset = np.einsum("mi,mi->m", unit, p[:, 0])
    # each corner slot's cells as its own contiguous array (a strided index is copied by every
    # bincount that reads it)
    slots = [np.ascontiguousarray(cell_of[:, k]) for k in range(3)]

    def per_cell(weights):
        """(cells,) the sum of a per-triangle value over each cell's corners (a triangle counts
        once for each of its corners in the cell): one bincount per corner slot, no repeated copies."""
        return sum(np.bincount(slot, weights=weights, minlength=cells) for slot in slots)

    count = sum(np.bincount(slot, minlength=cells) for slot in slots).astype(np.float64)
    mean = np.stack([sum(np.bincount(slots[k], weights=p[:, k, i], minlength=cells) for k in range(3))
                     for i in range(3)], axis=1)
    mean /= np.maximum(count, 1.0)[:, None]
    wu = np.stack([area2 * unit[:, i] for i in range(3)], axis=1)   # (m, 3) area-weighted normals
    quad = np.zeros((cells, 3, 3))
    lin = np.zeros((cells, 3))
    for i in range(3):
        lin[:, i] = per_cell(wu[:, i] * offset)
        for j in range(i, 3):
            quad[:, i, j] = quad[:, j, i] = per_cell(wu[:, i] * unit[:, j])
    vals, vecs = np.linalg.eigh(quad)
    keep = vals > _EIGEN_KEEP * np.maximum(vals[:, -1:], 1e-300)
    # x = mean + Σ_kept v (v·(b − A mean)) / λ
    residual = lin - np.einsum("cij,cj->ci", quad, mean)
    coef = np.einsum("cji,cj->ci", vecs, residual) / np.where(keep, vals, 1.0)
    coef = np.where(keep, coef, 0.0)
    point = mean + np.einsum("cij,cj->ci", vecs, coef)
    far = np.linalg.norm(point - mean, axis=1) > cell
    point[far] = mean[far]
    return point
