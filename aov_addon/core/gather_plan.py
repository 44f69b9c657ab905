"""The gather's CPU side: the occluders, and the receivers binned with them into chunks.

bpy cannot be imported here. ``plan_chunks`` lays a uniform grid of cells (``CELL_FACTOR``·δ) over
the receivers' bounds, taken tile by tile (``TILE_CELLS``³ cells, so a chunk spans at most 32 δ and
its float32 positions, relative to its centre, stay within a few 1e-6 δ). Only cells that hold
receivers exist; a triangle is listed in every such cell that its δ-bounds reach (axis-aligned box
grown by δ, then the slab |m·y − h| ≤ δ around its plane), so triangles farther than δ from every
receiver never reach the GPU. Cells are taken in order and cut into chunks of at most
``MAX_CHUNK_RECEIVERS`` receivers and ``MAX_CHUNK_REFS`` cell entries, so GPU memory is bounded
whatever the bake's size (``GatherChunk.gpu_bytes``). ``kept_plan_chunks`` keeps the last plans.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import lod, precision
from .alpha import TriangleAlpha, barycentric
from .beside import beside
from .cache import BoundedCache
from .digest import digest
from .enclosure import surface_labels
from .errors import GPUMemoryError
from .settings import SPLIT_EDGE, BakeSettings
from .soup import TriangleSoup
from .subdivide import split_long_edges
from .tolerance import TOL

GATHER_WIDTH = 2048            # every table texture is this wide
CELL_FACTOR = 0.5              # cell edge in units of δ
MAX_CHUNK_RECEIVERS = 1 << 18  # receivers per GPU upload
MAX_CHUNK_REFS = 1 << 22       # cell entries (triangle references) per GPU upload
MAX_CHUNK_BYTES = 128 << 20    # GPU memory of one upload's textures (GatherChunk.gpu_bytes)
TILE_CELLS = 64                # a chunk's receivers lie in one tile of TILE_CELLS³ cells (32 δ)
_TILE_BITS = TILE_CELLS.bit_length() - 1
assert TILE_CELLS == 1 << _TILE_BITS
PLANS_KEEP = 2                 # grids (chunk plans) kept for unchanged receivers and geometry
PLANS_MAX_BYTES = 512 << 20    # ... and the CPU memory they may hold together
_ENUMERATE_BATCH = 1 << 22     # candidate (triangle, cell) pairs tested at once on the CPU

_PLANS = BoundedCache(PLANS_KEEP, PLANS_MAX_BYTES)


@dataclass
class Occluders:
    """Triangles that occlude, world space.

    positions : (k, 3, 3) float64; two_sided : (k,) bool; object_index : (k,) int32;
    surface : (k,) int64 connected closed surface of a one-sided triangle, −1 for two-sided ones
    (and for levels of detail); shell : (k, 2) float32 the distances (inner, outer) in units of δ
    each stands for with levels of detail (``lod``), None without; scale : (k,) float64 its
    object's distance scale (it occludes within δ times it), None where every one is 1; step :
    (k,) bool whether it occludes with the step falloff, None where every one has the bake's;
    alpha : ``alpha.TriangleAlpha`` (k rows) each one's material alpha, None where every one is opaque.
    """

    positions: np.ndarray
    two_sided: np.ndarray
    object_index: np.ndarray
    surface: np.ndarray
    shell: np.ndarray | None = None
    scale: np.ndarray | None = None
    step: np.ndarray | None = None
    alpha: TriangleAlpha | None = None

    def __len__(self) -> int:
        return len(self.positions)

    @classmethod
    def from_soup(cls, soup: TriangleSoup, settings: BakeSettings | None = None) -> "Occluders":
        """The casting, valid triangles (bisected for the split rule), each with its object and, for
        one-sided ones, its connected closed surface (``enclosure.surface_labels``); with levels of
        detail (``settings.lod``) each for its exact shell, and the levels' triangles after them."""
        keep = np.nonzero(soup.casts & soup.valid)[0]
        positions = soup.positions[keep]
        two_sided = soup.two_sided[keep]
        obj = soup.object_index[keep]
        use_levels = settings is not None and lod.wanted(soup, settings)
        # the levels are built beside the closed surfaces' labels (each a pure function of the soup)
        with beside(lod.levels_of if use_levels else None, soup, None if settings is None else settings.delta) \
                as levels_job:
            surface = surface_labels(positions, obj, ~two_sided)
            levels = None if levels_job is None else levels_job.result()
        scale = None if soup.triangle_scales is None else soup.triangle_scales[keep]
        steps = None if settings is None else soup.triangle_steps(settings.falloff)
        step = None if steps is None else steps[keep]
        alpha = None if soup.alpha is None else soup.alpha.take(keep)
        if settings is not None and settings.rule == "split":
            whole = positions
            positions, parent = split_long_edges(positions, SPLIT_EDGE * settings.delta)
            two_sided, obj, surface = two_sided[parent], obj[parent], surface[parent]
            scale = None if scale is None else scale[parent]
            step = None if step is None else step[parent]
            alpha = None if alpha is None else alpha.take(parent, barycentric(whole[parent], positions))
        shell = None
        # without a triangle small enough for levels the gather runs its program without them
        if levels is not None and (len(levels) or (levels.exact_outer[keep] < 1.0).any()):
            shell = np.zeros((len(keep), 2), np.float32)
            shell[:, 1] = levels.exact_outer[keep]
            positions = np.concatenate([positions, levels.positions])
            two_sided = np.concatenate([two_sided, levels.two_sided])
            obj = np.concatenate([obj, levels.object_index])
            surface = np.concatenate([surface, np.full(len(levels), -1, np.int64)])
            shell = np.concatenate([shell, levels.shell])
            scale = None if scale is None else np.concatenate([scale, np.ones(len(levels))])
            step = None if step is None else np.concatenate([step, np.full(len(levels), settings.falloff == "step")])
            alpha = None if alpha is None else TriangleAlpha.concatenate([(alpha, len(alpha)), (None, len(levels))])
        return cls(np.asarray(positions, dtype=np.float64), np.asarray(two_sided, dtype=bool),
                   np.asarray(obj, dtype=np.int32), np.asarray(surface, dtype=np.int64), shell, scale, step,
                   alpha)

    def without_levels(self) -> "Occluders":
        """The exact triangles alone, each for all of δ (what ``from_soup`` makes without levels)."""
        if self.shell is None:
            return self
        exact = self.shell[:, 0] == 0.0

        def pick(a):
            return None if a is None else a[exact]
        return Occluders(self.positions[exact], self.two_sided[exact], self.object_index[exact],
                         self.surface[exact], None, pick(self.scale), pick(self.step),
                         None if self.alpha is None else self.alpha.take(exact))

    def reach_scale(self) -> np.ndarray:
        """(k,) how far each triangle is looked for, in units of ``reach``: its shell's outer
        distance, but a whole δ for the exact one-sided triangles, whose closed surface's solid
        angle within δ the inside test sums (ones without levels)."""
        scale = np.ones(len(self)) if self.scale is None else self.scale
        if self.shell is None:
            return scale
        exact_one_sided = ~self.two_sided & (self.shell[:, 0] == 0.0)
        return scale * np.where(exact_one_sided, 1.0, self.shell[:, 1].astype(np.float64))


def reach(settings: BakeSettings) -> float:
    """How far from a receiver a triangle is looked for: δ, grown by the float32 margin and the
    inside test's offset."""
    return float(settings.delta) * (1.0 + TOL.prism_margin + TOL.inside_offset)


@dataclass
class GatherChunk:
    """One GPU upload: receivers sorted by cell, each cell's triangle list.

    receivers : (r,) int64 rows of the receiver arrays; receiver_cell : (r,) int32 local cell;
    cell_start, cell_count : (c,) int32 into ``refs``; refs : (m,) int32 local triangle;
    run_end : (m,) int32 one past the last entry of each entry's run (same cell, object, surface);
    triangles : (t,) int64 rows of the occluders; origin : (3,) float64 (positions are uploaded
    relative to it); pieces : (q, 3, 3) float64 the chunk's pieces of huge triangles (each clipped to
    the box of a cell it reaches, ``precision.clip_to_boxes``), local triangles t … t + q − 1, and
    piece_parent : (q,) their occluder rows.
    """

    receivers: np.ndarray
    receiver_cell: np.ndarray
    cell_start: np.ndarray
    cell_count: np.ndarray
    refs: np.ndarray
    triangles: np.ndarray
    origin: np.ndarray
    run_end: np.ndarray | None = None
    pieces: np.ndarray | None = None
    piece_parent: np.ndarray | None = None

    def __post_init__(self):
        if self.pieces is None:
            self.pieces = np.zeros((0, 3, 3))
            self.piece_parent = np.zeros(0, np.int64)

    @property
    def sources(self) -> np.ndarray:
        """(t + q,) the occluder row of every local triangle (a piece's parent)."""
        return np.concatenate([self.triangles, self.piece_parent])

    @property
    def work(self) -> int:
        """Receiver–triangle pairs the chunk evaluates."""
        return int(self.cell_count[self.receiver_cell].astype(np.int64).sum())

    @property
    def gpu_bytes(self) -> int:
        """Bytes of the textures the chunk needs on the GPU (tables rounded up to whole rows)."""
        def table(entries, texel_bytes):
            return -(-max(int(entries), 1) // GATHER_WIDTH) * GATHER_WIDTH * texel_bytes
        r = len(self.receivers)
        return (table(r, 16) * 6 + table(len(self.cell_start), 8)
                + table(len(self.refs), 8) + table(3 * len(self.sources), 16))

    @property
    def nbytes(self) -> int:
        """Bytes of its arrays in CPU memory (what a kept plan holds)."""
        arrays = (self.receivers, self.receiver_cell, self.cell_start, self.cell_count, self.refs,
                  self.triangles, self.origin, self.pieces, self.piece_parent, self.run_end)
        return sum(a.nbytes for a in arrays if a is not None)

    def receiver_part(self, part: slice) -> "GatherChunk":
        """The chunk with only the receivers ``part`` (the same cell lists)."""
        return GatherChunk(self.receivers[part], self.receiver_cell[part], self.cell_start,
                           self.cell_count, self.refs, self.triangles, self.origin, self.run_end,
                           self.pieces, self.piece_parent)


def kept_plan_chunks(receiver_positions, occ: Occluders, settings: BakeSettings, *limits):
    """(chunks, reused): ``plan_chunks`` of these receivers and occluders, kept (the last
    PLANS_KEEP grids, PLANS_MAX_BYTES together) so that another bake of unchanged geometry and
    receivers (the other falloff, a re-bake) skips the binning; a plan over the budget is made
    lazily and not kept."""
    key = digest(receiver_positions, occ.positions, occ.two_sided, occ.object_index, occ.surface,
                 np.zeros(0) if occ.shell is None else occ.shell, np.zeros(0) if occ.scale is None else occ.scale,
                 np.zeros(0) if occ.step is None else occ.step,
                 (float(settings.delta), limits))
    kept = _PLANS.get(key)
    if kept is not None:
        return iter(kept), True

    def recording():
        kept, size = [], 0
        for chunk in plan_chunks(receiver_positions, occ, settings, *limits):
            if kept is not None:
                size += chunk.nbytes
                if _PLANS.fits(size):
                    kept.append(chunk)
                else:
                    kept = None
            yield chunk
        if kept is not None:
            _PLANS.put(key, kept, size)

    return recording(), False


def clear_plans() -> None:
    """Forget every kept grid (benchmarks time cold bakes)."""
    _PLANS.clear()


def plan_chunks(receiver_positions: np.ndarray, occ: Occluders, settings: BakeSettings,
                max_receivers: int = MAX_CHUNK_RECEIVERS, max_refs: int = MAX_CHUNK_REFS,
                cell_factor: float = CELL_FACTOR, max_bytes: int = MAX_CHUNK_BYTES):
    """Yield the ``GatherChunk``s of a bake, in cell order (lazily: CPU memory stays bounded too).

    receiver_positions : (r, 3) float64 world, finite. Every triangle within ``reach(settings)``
    of a receiver is in that receiver's cell list (tests check it against brute force). A chunk
    holds at most ``max_receivers`` receivers and, unless it is a single cell, at most
    ``max_refs`` cell entries and ``max_bytes`` of GPU memory; a single cell over the byte budget
    is an error (δ is too large for the scene's density, or the budget too small).
    """
    pos = np.asarray(receiver_positions, dtype=np.float64).reshape(-1, 3)
    if len(pos) == 0:
        return
    planner = _Planner(pos, occ, settings, float(settings.delta) * float(cell_factor),
                       (max_receivers, max_refs, max_bytes))
    # consecutive cells up to max_receivers receivers (a cell with more is a chunk by itself)
    cum = np.cumsum(planner.counts)
    c0 = 0
    while c0 < len(planner.cell_keys):
        base = cum[c0 - 1] if c0 else 0
        c1 = int(np.searchsorted(cum, base + max_receivers, side="right"))
        # a chunk stays within one tile: its positions relative to its origin stay small in float32
        c1 = min(c1, int(np.searchsorted(planner.cell_tile, planner.cell_tile[c0], side="right")))
        c1 = max(c1, c0 + 1)
        yield from planner.split(c0, c1)
        c0 = c1


def _sort_rank(occ: Occluders) -> np.ndarray:
    """(k,) int64 position of each triangle in the (object, surface, index) order."""
    order = np.lexsort((np.arange(len(occ)), occ.surface, occ.object_index))
    rank = np.empty(len(occ), dtype=np.int64)
    rank[order] = np.arange(len(occ))
    return rank


def _too_dense(chunk: GatherChunk, max_bytes: int) -> str:
    return (f"one gather cell lists {len(chunk.sources)} triangles ({chunk.gpu_bytes / 2**20:.0f} MB "
            f"of GPU memory, over the {max_bytes / 2**20:.0f} MB allowed); lower δ or raise the GPU "
            "memory limit")


class _Planner:
    """One plan's grid and triangles. The cells that hold receivers, sorted by ``cell_key``:
    cell_keys, first (index into ``order``, the receivers sorted by cell), counts, cell_xyz and
    cell_tile; each triangle's cell range tlo…thi grown by the reach, its plane (nrm, off), its
    rank in the (object, surface) order, and whether it is too large for float32 in a chunk."""

    def __init__(self, pos: np.ndarray, occ: Occluders, settings: BakeSettings, size: float, limits: tuple):
        self.pos, self.occ, self.size = pos, occ, size
        self.max_receivers, self.max_refs, self.max_bytes = limits
        self.grow = reach(settings) * occ.reach_scale()   # (k,) per triangle
        self.lo = pos.min(axis=0)
        rc = np.floor((pos - self.lo) / size).astype(np.int64)
        self.dims = rc.max(axis=0) + 1
        self.tiles = -(-self.dims // TILE_CELLS)
        key = self.cell_key(rc)
        self.order = np.argsort(key, kind="stable")
        self.cell_keys, self.first, self.counts = np.unique(key[self.order], return_index=True,
                                                            return_counts=True)
        self.cell_xyz = rc[self.order][self.first]
        self.cell_tile = self.cell_keys // TILE_CELLS ** 3
        self._bound_triangles(settings)

    def _bound_triangles(self, settings: BakeSettings) -> None:
        tri = self.occ.positions
        grow = self.grow[:, None]
        self.tlo = np.floor((tri.min(axis=1) - grow - self.lo) / self.size).astype(np.int64)
        self.thi = np.floor((tri.max(axis=1) + grow - self.lo) / self.size).astype(np.int64)
        keep = np.all((self.thi >= 0) & (self.tlo < self.dims), axis=1)
        # the plane of each triangle: unit normal and offset, for the slab test
        nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        nrm /= np.maximum(np.linalg.norm(nrm, axis=1), 1e-300)[:, None]
        self.nrm = nrm
        self.off = np.einsum("ij,ij->i", nrm, tri[:, 0])
        self.candidates = np.nonzero(keep)[0]
        # the candidates' cell ranges per coordinate, contiguous (every chunk filters them)
        self.cand_lo = [np.ascontiguousarray(self.tlo[self.candidates, j]) for j in range(3)]
        self.cand_hi = [np.ascontiguousarray(self.thi[self.candidates, j]) for j in range(3)]
        self.rank = _sort_rank(self.occ) if len(self.occ) else np.zeros(0, dtype=np.int64)
        # triangles too large for float32 relative to a chunk are clipped to each cell they reach
        self.huge = (precision.longest_edges(tri) > precision.SIZE * float(settings.delta) if len(tri)
                     else np.zeros(0, bool))

    def cell_key(self, c: np.ndarray) -> np.ndarray:
        """Cells (n, 3) ordered tile by tile (TILE_CELLS³ cells each), then within the tile."""
        return self.key_of(c[:, 0], c[:, 1], c[:, 2])

    def key_of(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        """``cell_key`` of the cells given by their coordinates, each (n,) (arrays of length n:
        numpy's loops over an (n, 3) array run 3 elements at a time)."""
        # TILE_CELLS is a power of two: // and % of int64 by it are a shift and a mask (for negative
        # values too), several times faster than numpy's integer division
        b, low = _TILE_BITS, TILE_CELLS - 1
        tile = ((x >> b) * self.tiles[1] + (y >> b)) * self.tiles[2] + (z >> b)
        return (((tile << b) + (x & low)) << 2 * b) + ((y & low) << b) + (z & low)

    # -- chunks ------------------------------------------------------------------------------
    def split(self, c0: int, c1: int):
        """The chunks of cells c0…c1 − 1: halved until each is within max_refs and max_bytes."""
        cell, tri_idx = self.pairs(c0, c1)
        if c1 - c0 > 1 and len(cell) > self.max_refs:
            yield from self._halves(c0, c1)
            return
        chunk = self.chunk(c0, c1, cell, tri_idx)
        if chunk.gpu_bytes > self.max_bytes:
            if c1 - c0 > 1:
                yield from self._halves(c0, c1)
            else:
                yield from self._halve_receivers(chunk)  # one cell: its receivers a part at a time
            return
        # a single cell may hold more receivers than a chunk: the same lists, receivers in parts
        for r0 in range(0, len(chunk.receivers), self.max_receivers):
            yield (chunk if len(chunk.receivers) <= self.max_receivers else
                   chunk.receiver_part(slice(r0, r0 + self.max_receivers)))

    def _halves(self, c0: int, c1: int):
        mid = (c0 + c1) // 2
        yield from self.split(c0, mid)
        yield from self.split(mid, c1)

    def _halve_receivers(self, chunk: GatherChunk):
        half = len(chunk.receivers) // 2
        for part in (slice(0, half), slice(half, None)):
            sub = chunk.receiver_part(part)
            if sub.gpu_bytes > self.max_bytes:
                if len(sub.receivers) == 1:
                    raise GPUMemoryError(_too_dense(sub, self.max_bytes))
                yield from self._halve_receivers(sub)
            else:
                yield sub

    def chunk(self, c0: int, c1: int, cell: np.ndarray, tri_idx: np.ndarray) -> GatherChunk:
        """The chunk of cells c0…c1 − 1 and their (cell, triangle) pairs, each cell's list sorted by
        (object, surface, triangle) with the runs of one (object, surface) marked."""
        occ = self.occ
        cell, tri_idx, pieces, piece_parent = self._clip_huge(c0, cell, tri_idx)
        source = np.where(tri_idx < len(occ), tri_idx, piece_parent[np.maximum(tri_idx - len(occ), 0)]
                          if len(piece_parent) else 0)
        sort = np.lexsort((self.rank[source], cell))
        cell, tri_idx, source = cell[sort], tri_idx[sort], source[sort]
        triangles, local = np.unique(tri_idx, return_inverse=True)
        triangles = triangles[triangles < len(occ)]
        ncell = c1 - c0
        cell_count = np.bincount(cell, minlength=ncell).astype(np.int32)
        cell_start = (np.cumsum(cell_count) - cell_count).astype(np.int32)
        r0, r1 = self.first[c0], self.first[c1 - 1] + self.counts[c1 - 1]
        receivers = self.order[r0:r1]
        receiver_cell = np.repeat(np.arange(ncell, dtype=np.int32), self.counts[c0:c1])
        p = self.pos[receivers]
        origin = 0.5 * (p.min(axis=0) + p.max(axis=0))
        # runs: consecutive entries of one cell with one (object, surface)
        m = len(cell)
        new = np.ones(m, dtype=bool)
        if m:
            o, su = occ.object_index[source], occ.surface[source]
            new[1:] = (cell[1:] != cell[:-1]) | (o[1:] != o[:-1]) | (su[1:] != su[:-1])
        starts = np.nonzero(new)[0]
        ends = np.r_[starts[1:], m].astype(np.int32)
        run_end = ends[np.cumsum(new) - 1] if m else np.zeros(0, dtype=np.int32)
        return GatherChunk(receivers, receiver_cell, cell_start, cell_count,
                           local.astype(np.int32), triangles, origin, run_end.astype(np.int32),
                           pieces, piece_parent)

    def _clip_huge(self, c0: int, cell: np.ndarray, tri_idx: np.ndarray):
        """The (cell, triangle) pairs with each huge triangle's pair replaced by its pieces clipped
        to that cell's box grown by the reach: (cells, triangles, pieces (q, 3, 3), parents (q,));
        a piece's triangle id is len(occ) + its index."""
        big = self.huge[tri_idx]
        if not big.any():
            return cell, tri_idx, np.zeros((0, 3, 3)), np.zeros(0, np.int64)
        bc, bt = cell[big], tri_idx[big]
        grow = self.grow[bt][:, None]
        box_lo = self.lo + self.cell_xyz[c0 + bc] * self.size - grow
        pc, valid = precision.clip_to_boxes(self.occ.positions[bt], box_lo, box_lo + self.size + 2 * grow)
        which, slot = np.nonzero(valid)
        pieces = pc[which, slot]
        ids = len(self.occ) + np.arange(len(pieces))
        return (np.concatenate([cell[~big], bc[which]]), np.concatenate([tri_idx[~big], ids]),
                pieces, bt[which].astype(np.int64))

    # -- (cell, triangle) pairs ----------------------------------------------------------------
    def pairs(self, c0: int, c1: int):
        """(local cell, triangle) pairs for the cells c0..c1 of the sorted cell list: the triangles
        whose grown box reaches the cell and whose slab holds its centre's neighbourhood."""
        keys = self.cell_keys[c0:c1]
        coords = self.cell_xyz[c0:c1]
        blo, bhi = coords.min(axis=0), coords.max(axis=0)
        reach = np.ones(len(self.candidates), dtype=bool)
        for j in range(3):
            reach &= (self.cand_hi[j] >= blo[j]) & (self.cand_lo[j] <= bhi[j])
        cand = self.candidates[reach]
        if len(cand) == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        a = np.maximum(self.tlo[cand], blo)
        b = np.minimum(self.thi[cand], bhi)
        ext = b - a + 1
        total = ext.prod(axis=1)
        big = total > len(keys)
        # triangles whose box covers more cells than the chunk has: tested against every cell
        out_cell, out_tri = self._pairs_by_cells(cand[big], coords, blo, bhi)
        small = np.nonzero(~big)[0]
        cells, tris = self._pairs_by_boxes(cand[small], a[small], ext[small], total[small], keys)
        cell = np.concatenate(out_cell + cells) if out_cell + cells else np.zeros(0, np.int64)
        tri_idx = np.concatenate(out_tri + tris) if out_tri + tris else np.zeros(0, np.int64)
        if len(cell):
            cell, tri_idx = self._near_planes(cell, tri_idx, coords)
        return cell, tri_idx

    def _pairs_by_cells(self, bigs: np.ndarray, coords: np.ndarray, blo, bhi):
        """([local cells], [triangles]) of the triangles ``bigs``, each tested against every cell."""
        out_cell, out_tri = [], []
        per = max(1, _ENUMERATE_BATCH // len(coords))
        for s0 in range(0, len(bigs), per):
            bt = bigs[s0:s0 + per]
            inside = np.all((coords[None] >= np.maximum(self.tlo[bt], blo)[:, None])
                            & (coords[None] <= np.minimum(self.thi[bt], bhi)[:, None]), axis=2)
            ti, ci = np.nonzero(inside)
            out_cell.append(ci)
            out_tri.append(bt[ti])
        return out_cell, out_tri

    def _pairs_by_boxes(self, tris: np.ndarray, a: np.ndarray, ext: np.ndarray, total: np.ndarray,
                        keys: np.ndarray):
        """([local cells], [triangles]): every cell of each triangle's box (first corner a (t, 3),
        extent ext (t, 3), total cells (t,)) that is among ``keys``, in batches of cells."""
        out_cell, out_tri = [], []
        cum = np.cumsum(total)
        start = 0
        while start < len(tris):
            base = cum[start - 1] if start else 0
            stop = int(np.searchsorted(cum, base + _ENUMERATE_BATCH, side="right"))
            stop = max(stop, start + 1)
            sel = slice(start, stop)
            n = total[sel]
            which = np.repeat(np.arange(stop - start), n)
            offs = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
            # per coordinate, arrays of the batch's length
            ez, ey = ext[sel, 2][which], ext[sel, 1][which]
            cz = offs % ez
            cy = (offs // ez) % ey
            cx = offs // (ez * ey)
            k = self.key_of(a[sel, 0][which] + cx, a[sel, 1][which] + cy, a[sel, 2][which] + cz)
            at = np.searchsorted(keys, k)
            hit = (at < len(keys)) & (keys[np.minimum(at, len(keys) - 1)] == k)
            out_cell.append(at[hit])
            out_tri.append(tris[sel][which[hit]])
            start = stop
        return out_cell, out_tri

    def _near_planes(self, cell: np.ndarray, tri_idx: np.ndarray, coords: np.ndarray):
        """The pairs whose triangle's plane passes within the reach of the cell's box (the slab)."""
        centre = self.lo + (coords[cell] + 0.5) * self.size
        m = self.nrm[tri_idx]
        slab = self.grow[tri_idx] + 0.5 * self.size * np.abs(m).sum(axis=1)
        near = np.abs(np.einsum("ij,ij->i", m, centre) - self.off[tri_idx]) <= slab
        return cell[near], tri_idx[near]
