"""The gather pass: accessibility at receivers that are not pixels (vertices, corners, texels).

bpy cannot be imported here. A receiver is a world position and a unit shading normal; its result
depends on nothing else (AOV is viewer independent), so the kernel, falloff and compensation are
the camera pass's, evaluated in a different loop:

1. ``Occluders.from_soup``: the casting, valid triangles (bisected for the split rule), each with
   its object and, for one-sided ones, its connected closed surface (``enclosure.surface_labels``).
2. ``plan_chunks``: a uniform grid of cells (``CELL_FACTOR``·δ) over the receivers' bounds, taken
   tile by tile (``TILE_CELLS``³ cells, so a chunk spans at most 32 δ and its float32 positions,
   relative to its centre, stay within a few 1e-6 δ). Only cells that hold receivers exist; a triangle is listed in every such cell that its δ-bounds
   reach (axis-aligned box grown by δ, then the slab |m·y − h| ≤ δ around its plane), so triangles
   farther than δ from every receiver never reach the GPU. Cells are taken in order and cut into
   chunks of at most ``MAX_CHUNK_RECEIVERS`` receivers and ``MAX_CHUNK_REFS`` cell entries, so GPU
   memory is bounded whatever the bake's size (``GatherChunk.gpu_bytes``).
3. ``GatherRenderer.steps``: per chunk, tables in 2D textures (layout in ``shaders/gather.frag``)
   and one fragment per receiver; each receiver loops over its cell's triangles, sorted by
   (object, surface, triangle): per object the occlusions are summed, objects combine as
   1 − min(1, Σ) products (compensation 'objects', or one plain sum for 'none'); per closed
   surface the inside test decides whether its triangles occlude from the front (the receiver is
   outside, back faces never count twice) or from behind (the receiver is enclosed: no light leaks).
   Draws are cut into bands of at most ``MAX_DRAW_WORK`` receiver–triangle pairs, each a step of
   the generator (progress, cancel).

``gather_numpy`` is the float64 emulation, brute force over every triangle (no grid), that tests
hold the GL pass to (TOL.gl_vs_numpy).
"""
from __future__ import annotations

import hashlib
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from . import kernel as kernel_np
from . import precision, raymask, shader_source
from .camera_pass import edge_table_texture, kernel_defines, set_kernel_uniforms
from .enclosure import ball_solid_angle, surface_labels
from .gl_context import check_errors, create_context, renderer_string
from .settings import SPLIT_EDGE, BakeSettings, extent_of, for_extent
from .soup import TriangleSoup
from .subdivide import split_long_edges
from .tolerance import TOL

GATHER_WIDTH = 2048            # every table texture is this wide
CELL_FACTOR = 0.5              # cell edge in units of δ
MAX_CHUNK_RECEIVERS = 1 << 18  # receivers per GPU upload
MAX_CHUNK_REFS = 1 << 22       # cell entries (triangle references) per GPU upload
MAX_DRAW_WORK = 1 << 23        # receiver-triangle pairs per draw call (time between steps)
MAX_CHUNK_BYTES = 128 << 20    # GPU memory of one upload's textures (GatherChunk.gpu_bytes)
CONTACT = 2 * TOL.corner_inset  # units of δ: closer to another object's face is "in contact"
TILE_CELLS = 64                # a chunk's receivers lie in one tile of TILE_CELLS³ cells (32 δ)
PLANS_KEEP = 2                 # grids (chunk plans) kept for unchanged receivers and geometry
PLANS_MAX_BYTES = 512 << 20    # ... and the CPU memory they may hold together
_ENUMERATE_BATCH = 1 << 22     # candidate (triangle, cell) pairs tested at once on the CPU


@dataclass
class Occluders:
    """Triangles that occlude, world space.

    positions : (k, 3, 3) float64; two_sided : (k,) bool; object_index : (k,) int32;
    surface : (k,) int64 connected closed surface of a one-sided triangle, −1 for two-sided ones.
    """

    positions: np.ndarray
    two_sided: np.ndarray
    object_index: np.ndarray
    surface: np.ndarray

    def __len__(self) -> int:
        return len(self.positions)

    @classmethod
    def from_soup(cls, soup: TriangleSoup, settings: BakeSettings | None = None) -> "Occluders":
        keep = np.nonzero(soup.casts & soup.valid)[0]
        positions = soup.positions[keep]
        two_sided = soup.two_sided[keep]
        obj = soup.object_index[keep]
        surface = surface_labels(positions, obj, ~two_sided)
        if settings is not None and settings.rule == "split":
            positions, parent = split_long_edges(positions, SPLIT_EDGE * settings.delta)
            two_sided, obj, surface = two_sided[parent], obj[parent], surface[parent]
        return cls(np.asarray(positions, dtype=np.float64), np.asarray(two_sided, dtype=bool),
                   np.asarray(obj, dtype=np.int32), np.asarray(surface, dtype=np.int64))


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


def _sort_rank(occ: Occluders) -> np.ndarray:
    """(k,) int64 position of each triangle in the (object, surface, index) order."""
    order = np.lexsort((np.arange(len(occ)), occ.surface, occ.object_index))
    rank = np.empty(len(occ), dtype=np.int64)
    rank[order] = np.arange(len(occ))
    return rank


_PLANS: OrderedDict = OrderedDict()
_PLANS_LOCK = threading.Lock()


def _chunk_bytes(chunk: GatherChunk) -> int:
    return sum(a.nbytes for a in (chunk.receivers, chunk.receiver_cell, chunk.cell_start, chunk.cell_count,
                                  chunk.refs, chunk.triangles, chunk.origin, chunk.pieces, chunk.piece_parent)
               if a is not None) + (0 if chunk.run_end is None else chunk.run_end.nbytes)


def _plan_key(receiver_positions, occ: Occluders, settings: BakeSettings, *limits) -> bytes:
    """A digest of everything ``plan_chunks`` reads."""
    h = hashlib.sha256()  # SHA extensions make it about twice as fast as blake2b here
    for array in (receiver_positions, occ.positions, occ.two_sided, occ.object_index, occ.surface):
        a = np.ascontiguousarray(array)
        h.update(str((a.dtype, a.shape)).encode())
        h.update(a.data)
    h.update(repr((float(settings.delta), limits)).encode())
    return h.digest()[:20]


def kept_plan_chunks(receiver_positions, occ: Occluders, settings: BakeSettings, *limits):
    """(chunks, reused): ``plan_chunks`` of these receivers and occluders, kept (the last
    PLANS_KEEP grids, PLANS_MAX_BYTES together) so that another bake of unchanged geometry and
    receivers (the other falloff, a re-bake) skips the binning; a plan over the budget is made
    lazily and not kept."""
    key = _plan_key(receiver_positions, occ, settings, *limits)
    with _PLANS_LOCK:
        if key in _PLANS:
            _PLANS.move_to_end(key)
            return iter(_PLANS[key]), True

    def recording():
        kept, size = [], 0
        for chunk in plan_chunks(receiver_positions, occ, settings, *limits):
            if kept is not None:
                size += _chunk_bytes(chunk)
                if size <= PLANS_MAX_BYTES:
                    kept.append(chunk)
                else:
                    kept = None
            yield chunk
        if kept is not None:
            with _PLANS_LOCK:
                _PLANS[key] = kept
                while (len(_PLANS) > PLANS_KEEP
                       or sum(_chunk_bytes(c) for v in _PLANS.values() for c in v) > PLANS_MAX_BYTES):
                    _PLANS.popitem(last=False)

    return recording(), False


def clear_plans() -> None:
    """Forget every kept grid (benchmarks time cold bakes)."""
    with _PLANS_LOCK:
        _PLANS.clear()


def limits_for_memory(limit_bytes: int | None) -> dict:
    """Chunk limits (keyword arguments of ``GatherRenderer.steps``) for a GPU memory budget."""
    if limit_bytes is None:
        return {}
    limit = int(limit_bytes)
    if limit < 4 << 20:
        raise MemoryError(f"a GPU memory limit of {limit / 2**20:.1f} MB is too small for a bake; "
                          "allow at least 4 MB")
    return {"max_bytes": limit // 2, "max_receivers": int(min(MAX_CHUNK_RECEIVERS, limit // 256)),
            "max_refs": int(min(MAX_CHUNK_REFS, limit // 64))}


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
    size = float(settings.delta) * float(cell_factor)
    grow = reach(settings)
    lo = pos.min(axis=0)
    rc = np.floor((pos - lo) / size).astype(np.int64)
    dims = rc.max(axis=0) + 1
    tiles = -(-dims // TILE_CELLS)

    def cell_key(c):
        """Cells ordered tile by tile (TILE_CELLS³ cells each), then within the tile."""
        t, l = c // TILE_CELLS, c % TILE_CELLS
        tile = (t[:, 0] * tiles[1] + t[:, 1]) * tiles[2] + t[:, 2]
        return (tile * TILE_CELLS + l[:, 0]) * TILE_CELLS ** 2 + l[:, 1] * TILE_CELLS + l[:, 2]

    key = cell_key(rc)
    order = np.argsort(key, kind="stable")
    cell_keys, first, counts = np.unique(key[order], return_index=True, return_counts=True)
    cell_xyz = rc[order][first]
    cell_tile = cell_keys // TILE_CELLS ** 3

    tri = occ.positions
    if len(tri):
        tlo = np.floor((tri.min(axis=1) - grow - lo) / size).astype(np.int64)
        thi = np.floor((tri.max(axis=1) + grow - lo) / size).astype(np.int64)
        keep = np.all((thi >= 0) & (tlo < dims), axis=1)
        # the plane of each triangle: unit normal and offset, for the slab test
        nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        nrm /= np.maximum(np.linalg.norm(nrm, axis=1), 1e-300)[:, None]
        off = np.einsum("ij,ij->i", nrm, tri[:, 0])
    else:
        keep = np.zeros(0, dtype=bool)
    cand_all = np.nonzero(keep)[0]
    rank = _sort_rank(occ) if len(occ) else np.zeros(0, dtype=np.int64)
    # triangles too large for float32 relative to a chunk are clipped to each cell they reach
    huge = precision.longest_edges(tri) > precision.SIZE * float(settings.delta) if len(tri) else np.zeros(0, bool)

    def pairs_for(c0, c1):
        """(local cell, triangle) pairs for the cells c0..c1 of the sorted cell list."""
        keys = cell_keys[c0:c1]
        coords = cell_xyz[c0:c1]
        blo, bhi = coords.min(axis=0), coords.max(axis=0)
        cand = cand_all[np.all((thi[cand_all] >= blo) & (tlo[cand_all] <= bhi), axis=1)]
        if len(cand) == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        a = np.maximum(tlo[cand], blo)
        b = np.minimum(thi[cand], bhi)
        ext = b - a + 1
        total = ext.prod(axis=1)
        big = total > len(keys)
        out_cell, out_tri = [], []
        # triangles whose box covers more cells than the chunk has: test them against every cell
        bigs = cand[big]
        per = max(1, _ENUMERATE_BATCH // len(keys))
        for s0 in range(0, len(bigs), per):
            bt = bigs[s0:s0 + per]
            inside = np.all((coords[None] >= np.maximum(tlo[bt], blo)[:, None])
                            & (coords[None] <= np.minimum(thi[bt], bhi)[:, None]), axis=2)
            ti, ci = np.nonzero(inside)
            out_cell.append(ci)
            out_tri.append(bt[ti])
        small = np.nonzero(~big)[0]
        cum = np.cumsum(total[small])
        start = 0
        while start < len(small):
            base = cum[start - 1] if start else 0
            stop = int(np.searchsorted(cum, base + _ENUMERATE_BATCH, side="right"))
            stop = max(stop, start + 1)
            sel = small[start:stop]
            n = total[sel]
            which = np.repeat(np.arange(len(sel)), n)
            offs = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
            e = ext[sel][which]
            cz = offs % e[:, 2]
            cy = (offs // e[:, 2]) % e[:, 1]
            cx = offs // (e[:, 2] * e[:, 1])
            cc = a[sel][which] + np.stack([cx, cy, cz], axis=1)
            k = cell_key(cc)
            at = np.searchsorted(keys, k)
            hit = (at < len(keys)) & (keys[np.minimum(at, len(keys) - 1)] == k)
            out_cell.append(at[hit])
            out_tri.append(cand[sel][which[hit]])
            start = stop
        cell = np.concatenate(out_cell) if out_cell else np.zeros(0, np.int64)
        tri_idx = np.concatenate(out_tri) if out_tri else np.zeros(0, np.int64)
        if len(cell):
            centre = lo + (coords[cell] + 0.5) * size
            m = nrm[tri_idx]
            slab = grow + 0.5 * size * np.abs(m).sum(axis=1)
            near = np.abs(np.einsum("ij,ij->i", m, centre) - off[tri_idx]) <= slab
            cell, tri_idx = cell[near], tri_idx[near]
        return cell, tri_idx

    def make(c0, c1, cell, tri_idx):
        cell, tri_idx, pieces, piece_parent = clip_huge(c0, cell, tri_idx)
        source = np.where(tri_idx < len(occ), tri_idx, piece_parent[np.maximum(tri_idx - len(occ), 0)]
                          if len(piece_parent) else 0)
        sort = np.lexsort((rank[source], cell))
        cell, tri_idx, source = cell[sort], tri_idx[sort], source[sort]
        triangles, local = np.unique(tri_idx, return_inverse=True)
        triangles = triangles[triangles < len(occ)]
        ncell = c1 - c0
        cell_count = np.bincount(cell, minlength=ncell).astype(np.int32)
        cell_start = (np.cumsum(cell_count) - cell_count).astype(np.int32)
        r0, r1 = first[c0], first[c1 - 1] + counts[c1 - 1]
        receivers = order[r0:r1]
        receiver_cell = np.repeat(np.arange(ncell, dtype=np.int32), counts[c0:c1])
        p = pos[receivers]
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

    def clip_huge(c0, cell, tri_idx):
        """The (cell, triangle) pairs with each huge triangle's pair replaced by its pieces clipped
        to that cell's box grown by the reach: (cells, triangles, pieces (q, 3, 3), parents (q,));
        a piece's triangle id is len(occ) + its index."""
        big = huge[tri_idx]
        if not big.any():
            return cell, tri_idx, np.zeros((0, 3, 3)), np.zeros(0, np.int64)
        bc, bt = cell[big], tri_idx[big]
        box_lo = lo + cell_xyz[c0 + bc] * size - grow
        pc, valid = precision.clip_to_boxes(tri[bt], box_lo, box_lo + size + 2 * grow)
        which, slot = np.nonzero(valid)
        pieces = pc[which, slot]
        ids = len(occ) + np.arange(len(pieces))
        return (np.concatenate([cell[~big], bc[which]]), np.concatenate([tri_idx[~big], ids]),
                pieces, bt[which].astype(np.int64))

    def split(c0, c1):
        cell, tri_idx = pairs_for(c0, c1)
        if c1 - c0 > 1 and len(cell) > max_refs:
            mid = (c0 + c1) // 2
            yield from split(c0, mid)
            yield from split(mid, c1)
            return
        chunk = make(c0, c1, cell, tri_idx)
        if chunk.gpu_bytes > max_bytes:
            if c1 - c0 > 1:
                mid = (c0 + c1) // 2
                yield from split(c0, mid)
                yield from split(mid, c1)
                return
            yield from _halve(chunk)  # one cell: its receivers a part at a time
            return
        # a single cell may hold more receivers than a chunk: the same lists, receivers in parts
        for r0 in range(0, len(chunk.receivers), max_receivers):
            part = slice(r0, r0 + max_receivers)
            yield (chunk if len(chunk.receivers) <= max_receivers else
                   GatherChunk(chunk.receivers[part], chunk.receiver_cell[part], chunk.cell_start,
                               chunk.cell_count, chunk.refs, chunk.triangles, chunk.origin, chunk.run_end,
                               chunk.pieces, chunk.piece_parent))

    def _halve(chunk):
        half = len(chunk.receivers) // 2
        for part in (slice(0, half), slice(half, None)):
            sub = GatherChunk(chunk.receivers[part], chunk.receiver_cell[part], chunk.cell_start,
                              chunk.cell_count, chunk.refs, chunk.triangles, chunk.origin, chunk.run_end,
                              chunk.pieces, chunk.piece_parent)
            if sub.gpu_bytes > max_bytes:
                if len(sub.receivers) == 1:
                    raise MemoryError(_too_dense(sub, max_bytes))
                yield from _halve(sub)
            else:
                yield sub

    # consecutive cells up to max_receivers receivers (a cell with more is a chunk by itself)
    cum = np.cumsum(counts)
    c0 = 0
    while c0 < len(cell_keys):
        base = cum[c0 - 1] if c0 else 0
        c1 = int(np.searchsorted(cum, base + max_receivers, side="right"))
        # a chunk stays within one tile: its positions relative to its origin stay small in float32
        c1 = min(c1, int(np.searchsorted(cell_tile, cell_tile[c0], side="right")))
        c1 = max(c1, c0 + 1)
        yield from split(c0, c1)
        c0 = c1


def walk_steps_per_draw(settings: BakeSettings) -> int:
    """List entries a receiver advances per draw. Mesa's llvmpipe stops an invocation's loops after
    65535 iterations in all, nested ones included; one kernel call runs about 30 (the exact rule:
    clip, nearest point, 4 edges with up to 2 arcs each) or 15 + 5 per Gauss node (quadrature),
    so a draw stays under half of that budget. It also bounds a draw's time on any GPU."""
    per_call = 30 + (5 * int(settings.nodes) if settings.rule == "quadrature" else 0)
    if settings.compensation == "union":
        per_call += raymask.RAYS + 2 * raymask.WORDS  # the mask: at most every ray tested
    return int(max(64, 32768 // per_call))


def _walk_steps(chunk: GatherChunk, occ: Occluders, inside_test: bool) -> np.ndarray:
    """(c,) int64 steps of each cell's walk in gather.frag: one per run head, one per entry, one
    more per entry of a one-sided run (its solid angle, with the inside test), one to finish."""
    m = len(chunk.refs)
    if m == 0:
        return np.ones(len(chunk.cell_start), dtype=np.int64)
    cell_of = np.repeat(np.arange(len(chunk.cell_start)), chunk.cell_count)
    heads = np.ones(m, dtype=bool)
    heads[1:] = chunk.run_end[1:] != chunk.run_end[:-1]
    per = 1 + heads.astype(np.int64)
    if inside_test:
        per += ~occ.two_sided[chunk.sources[chunk.refs]]
    return np.bincount(cell_of, weights=per, minlength=len(chunk.cell_start)).astype(np.int64) + 1


def _too_dense(chunk: GatherChunk, max_bytes: int) -> str:
    return (f"one gather cell lists {len(chunk.sources)} triangles ({chunk.gpu_bytes / 2**20:.0f} MB "
            f"of GPU memory, over the {max_bytes / 2**20:.0f} MB allowed); lower δ or raise the GPU "
            "memory limit")


@dataclass
class GatherResult:
    """accessibility : (r,) float32 in [0, 1] per receiver; contact : (r,) bool, the receiver is
    within CONTACT·δ of another object's face (only with ``receiver_object``); stats."""

    accessibility: np.ndarray
    stats: dict = field(default_factory=dict)
    contact: np.ndarray | None = None


def _valid_receivers(positions, normals, active):
    pos = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    nrm = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    length = np.linalg.norm(nrm, axis=1)
    ok = np.isfinite(pos).all(axis=1) & np.isfinite(nrm).all(axis=1) & (length > 1e-12)
    if active is not None:
        ok &= np.asarray(active, dtype=bool).reshape(-1)
    with np.errstate(invalid="ignore"):
        nrm = np.where(ok[:, None], nrm / np.where(ok, length, 1.0)[:, None], 0.0)
    return pos, nrm, ok


def _table(ctx, values: np.ndarray, components: int, dtype: str):
    """A GATHER_WIDTH-wide texture holding ``values`` (entries × components), zero padded."""
    values = np.asarray(values).reshape(-1, components)
    rows = max(1, -(-len(values) // GATHER_WIDTH))
    data = np.zeros((rows * GATHER_WIDTH, components), dtype=np.float32 if dtype == "f4" else np.int32)
    data[:len(values)] = values
    tex = ctx.texture((GATHER_WIDTH, rows), components, data.tobytes(), dtype=dtype)
    tex.filter = (ctx.NEAREST, ctx.NEAREST)
    return tex


class GatherRenderer:
    """GL program and state of gather passes; reuse one for many bakes (one GL context)."""

    def __init__(self, ctx=None):
        self.ctx = ctx or create_context()
        self._programs: dict = {}
        self._vaos: dict = {}
        self._edge_table = None
        self._idle_fbo = self.ctx.framebuffer(color_attachments=[self.ctx.renderbuffer((1, 1))])

    @property
    def renderer(self) -> str:
        return renderer_string(self.ctx)

    def _program(self, settings: BakeSettings, inside_test: bool):
        defines = dict(kernel_defines(settings))
        defines["AOV_COPLANAR_PER_DISTANCE"] = float(TOL.gather_coplanar_per_distance)
        defines["AOV_GATHER_WIDTH"] = GATHER_WIDTH
        defines["AOV_CONTACT"] = float(CONTACT)
        defines["AOV_GATHER_STEPS"] = walk_steps_per_draw(settings)
        defines["AOV_COMPENSATION_OBJECTS"] = settings.compensation == "objects"
        defines["AOV_UNION"] = settings.compensation == "union"
        defines["AOV_INSIDE_TEST"] = bool(inside_test)
        defines["AOV_INSIDE_OFFSET"] = float(TOL.inside_offset)
        defines["AOV_INSIDE_THRESHOLD"] = float(TOL.inside_threshold)
        key = tuple(sorted(defines.items()))
        if key not in self._programs:
            prog = self.ctx.program(vertex_shader=shader_source.load("fullscreen.vert"),
                                    fragment_shader=shader_source.load("gather.frag", defines))
            self._programs[key] = prog
            self._vaos[key] = self.ctx.vertex_array(prog, [])
        return self._programs[key], self._vaos[key]

    def run(self, positions, normals, occluders: Occluders, settings: BakeSettings, active=None,
            inside_test: bool = True, progress=None, receiver_object=None, **limits) -> GatherResult:
        """The whole gather, blocking; ``progress(fraction, text)`` between steps."""
        steps = self.steps(positions, normals, occluders, settings, active, inside_test,
                           receiver_object=receiver_object, **limits)
        while True:
            try:
                fraction, text = next(steps)
            except StopIteration as done:
                return done.value
            if progress:
                progress(fraction, text)

    def steps(self, positions, normals, occluders: Occluders, settings: BakeSettings, active=None,
              inside_test: bool = True, max_receivers: int = MAX_CHUNK_RECEIVERS,
              max_refs: int = MAX_CHUNK_REFS, max_work: int = MAX_DRAW_WORK,
              cell_factor: float = CELL_FACTOR, max_bytes: int = MAX_CHUNK_BYTES,
              receiver_object=None):
        """The gather as a generator: yields (fraction, text) after each draw, returns a
        ``GatherResult``. positions : (r, 3) float64 world; normals : (r, 3) unit shading normals;
        active : optional (r,) bool (False: accessibility 1, e.g. objects that do not receive);
        receiver_object : optional (r,) int, the occluders' object index each receiver belongs to
        (−1: none): a receiver lying on a face of *another* object is fully occluded by it (None:
        no such rule, e.g. for camera G-buffer receivers).
        Closing it early releases every GL object it made."""
        ctx = self.ctx
        t0 = time.perf_counter()
        pos, nrm, ok = _valid_receivers(positions, normals, active)
        own_known = receiver_object is not None
        own = (np.full(len(pos), -1, dtype=np.int64) if receiver_object is None
               else np.asarray(receiver_object, dtype=np.int64).reshape(len(pos)))
        out = np.ones(len(pos), dtype=np.float32)
        contact = np.zeros(len(pos), dtype=bool)
        stats = {"receivers": int(len(pos)), "receivers_active": int(ok.sum()), "chunks": 0,
                 "draws": 0, "refs": 0, "cells": 0, "pairs": 0, "gpu_bytes_peak": 0,
                 "occluders": int(len(occluders)), "occluders_used": 0}
        live = np.nonzero(ok)[0]
        used = for_extent(settings, extent_of(pos[live], occluders.positions))
        if used != settings:
            stats["settings_used"] = {"delta": used.delta, "falloff": used.falloff}
            settings = used
        if len(live) == 0 or len(occluders) == 0:
            stats["seconds_gather"] = time.perf_counter() - t0
            return GatherResult(out, stats, contact)
        prog, vao = self._program(settings, inside_test)
        set_kernel_uniforms(prog, settings)
        prog["inv_delta"].value = float(1.0 / settings.delta)
        union = settings.compensation == "union"
        units = [("receiver_position", 0), ("receiver_normal", 1), ("triangles", 2), ("cells", 3),
                 ("refs", 4), ("state0_in", 5), ("state1_in", 6)]
        if union:
            units += [("mask0_in", 7), ("mask1_in", 8), ("aov_edge_table", 9)]
            self._edge_table = self._edge_table or edge_table_texture(ctx)
        for name, unit in units:
            prog[name].value = unit
        steps_per_draw = walk_steps_per_draw(settings)
        used = np.zeros(len(occluders), dtype=bool)
        done = 0
        yield 0.0, "gather: binning occluders"
        chunks, stats["plan_reused"] = kept_plan_chunks(pos[live], occluders, settings, max_receivers,
                                                         max_refs, cell_factor, max_bytes)
        for chunk in chunks:
            rows_idx = live[chunk.receivers]
            r = len(rows_idx)
            stats["chunks"] += 1
            stats["refs"] += int(len(chunk.refs))
            stats["cells"] += int(len(chunk.cell_start))
            stats["gpu_bytes_peak"] = max(stats["gpu_bytes_peak"], chunk.gpu_bytes)
            sources = chunk.sources
            used[sources] = True
            work = chunk.cell_count[chunk.receiver_cell].astype(np.int64)
            stats["pairs"] += int(work.sum())
            if len(chunk.refs) == 0:  # nothing within reach of any receiver of the chunk
                done += r
                continue
            made = []
            try:
                rp = np.empty((r, 4), dtype=np.float32)
                rp[:, :3] = pos[rows_idx] - chunk.origin
                rp[:, 3] = chunk.receiver_cell
                tri = np.empty((len(sources), 3, 4), dtype=np.float32)
                tri[:, :, :3] = np.concatenate([occluders.positions[chunk.triangles], chunk.pieces]) - chunk.origin
                tri[:, 0, 3] = occluders.two_sided[sources]
                objects, local_obj = np.unique(occluders.object_index[sources], return_inverse=True)
                at = np.searchsorted(objects, own[rows_idx])
                hit = (at < len(objects)) & (objects[np.minimum(at, len(objects) - 1)] == own[rows_idx])
                rn = np.empty((r, 4), dtype=np.float32)
                rn[:, :3] = nrm[rows_idx]
                rn[:, 3] = 3.0 + np.where(hit, at, -1) if own_known else 1.0
                surf_key = np.stack([occluders.object_index[sources], occluders.surface[sources]], axis=1)
                _, local_surf = np.unique(surf_key, axis=0, return_inverse=True)
                tri[:, 1, 3] = local_obj.ravel()
                tri[:, 2, 3] = local_surf.ravel()
                cells = np.stack([chunk.cell_start, chunk.cell_count], axis=1)
                textures = [_table(ctx, rp, 4, "f4"), _table(ctx, rn, 4, "f4"),
                            _table(ctx, tri.reshape(-1, 4), 4, "f4"),
                            _table(ctx, cells, 2, "i4"),
                            _table(ctx, np.stack([chunk.refs, chunk.run_end], axis=1), 2, "i4")]
                made += textures
                rows = textures[0].size[1]
                if union:  # the masks' state: two sets of two RGBA32UI targets
                    stats["gpu_bytes_peak"] = max(stats["gpu_bytes_peak"], chunk.gpu_bytes + rows * GATHER_WIDTH * 64)
                # two sets of state targets (state0, state1; the union rule's mask0, mask1), ping-pong
                # between draws
                states = [[ctx.texture((GATHER_WIDTH, rows), 4, dtype="f4") for _ in range(2)]
                          + [ctx.texture((GATHER_WIDTH, rows), 4, dtype="u4") for _ in range(2 * union)]
                          for _ in range(2)]
                for tex in (t for pair in states for t in pair):
                    tex.filter = (ctx.NEAREST, ctx.NEAREST)
                fbos = [ctx.framebuffer(color_attachments=pair) for pair in states]
                made += fbos + [t for pair in states for t in pair]
                for unit, tex in enumerate(textures):
                    tex.use(unit)
                if union:
                    self._edge_table.use(9)
                prog["receiver_count"].value = r
                ctx.disable(ctx.DEPTH_TEST | ctx.BLEND | ctx.CULL_FACE)
                # steps each receiver's walk takes (a head per run, its entries, again for the
                # solid angle of one-sided runs, one to finish), and the draws that makes
                walk = _walk_steps(chunk, occluders, inside_test)[chunk.receiver_cell]
                row_steps = np.zeros(rows * GATHER_WIDTH, dtype=np.int64)
                row_steps[:r] = walk
                row_steps = row_steps.reshape(rows, GATHER_WIDTH).max(axis=1)
                # bands of whole rows, each at most max_work pairs per draw (a long row is one band)
                row_work = np.zeros(rows * GATHER_WIDTH, dtype=np.int64)
                row_work[:r] = np.minimum(work, steps_per_draw)
                row_work = row_work.reshape(rows, GATHER_WIDTH).sum(axis=1)
                cum = np.cumsum(row_work)
                final = np.zeros(rows, dtype=np.int64)      # the state set holding each row's result
                y0 = 0
                while y0 < rows:
                    base = cum[y0 - 1] if y0 else 0
                    y1 = max(int(np.searchsorted(cum, base + max_work, side="right")), y0 + 1)
                    draws = max(1, -(-int(row_steps[y0:y1].max()) // steps_per_draw))
                    for d in range(draws):
                        src, dst = d % 2, (d + 1) % 2
                        for unit, tex in zip((5, 6, 7, 8), states[src]):
                            tex.use(unit)
                        prog["first_draw"].value = 1 if d == 0 else 0
                        fbos[dst].use()
                        fbos[dst].viewport = (0, 0, GATHER_WIDTH, rows)
                        fbos[dst].scissor = (0, y0, GATHER_WIDTH, y1 - y0)
                        vao.render(ctx.TRIANGLES, vertices=3)
                        ctx.finish()
                        stats["draws"] += 1
                        part = min(r, y0 * GATHER_WIDTH + int((y1 - y0) * GATHER_WIDTH * (d + 1) / draws))
                        yield (done + part) / len(live), f"gather: {done + part}/{len(live)} receivers"
                    final[y0:y1] = draws % 2
                    fbos[dst].scissor = None
                    y0 = y1
                result = [np.frombuffer(states[i][0].read(), dtype=np.float32).reshape(rows, GATHER_WIDTH, 4)
                          for i in range(2)]
                flags = [np.frombuffer(states[i][1].read(), dtype=np.float32).reshape(rows, GATHER_WIDTH, 4)
                         for i in range(2)]
                pick = final[:, None] == 1
                acc = np.where(pick, result[1][..., 0], result[0][..., 0]).reshape(-1)[:r]
                touch = np.where(pick, flags[1][..., 3], flags[0][..., 3]).reshape(-1)[:r]
                phase = np.where(pick, flags[1][..., 2], flags[0][..., 2]).reshape(-1)[:r].astype(int) & 3
                if not (phase == 3).all():
                    raise RuntimeError(f"gather: {(phase != 3).sum()} receivers did not finish their walk")
                out[rows_idx] = acc
                contact[rows_idx] = touch > 0.5
                done += r
            finally:
                self._idle_fbo.use()
                for obj in made:
                    obj.release()
        check_errors(ctx, "after the gather pass")
        stats["occluders_used"] = int(used.sum())
        out = np.where(np.isfinite(out), out, 1.0).clip(0.0, 1.0).astype(np.float32)
        stats["seconds_gather"] = time.perf_counter() - t0
        return GatherResult(out, stats, contact)


def _face_distance(p: np.ndarray) -> np.ndarray:
    """(k,) how far the origin is from lying on the triangle p (k, 3, 3) (units of δ): the larger of
    its plane distance and of how far its foot is outside the extent (the GLSL aov_face_distance)."""
    a, b, c = p[:, 0], p[:, 1], p[:, 2]
    cr = np.cross(b - a, c - a)
    length = np.linalg.norm(cr, axis=1)
    m = cr / np.maximum(length, 1e-300)[:, None]
    h = np.einsum("ij,ij->i", m, a)
    f = m * h[:, None]
    out = np.abs(h)
    for u, v in ((a, b), (b, c), (c, a)):
        edge = np.linalg.norm(v - u, axis=1)
        outside = -np.einsum("ij,ij->i", m, np.cross(v - u, f - u)) / np.maximum(edge, 1e-300)
        out = np.maximum(out, outside)
    return np.where(length > 0, out, np.inf)


def gather_numpy(positions, normals, occluders: Occluders, settings: BakeSettings, active=None,
                 inside_test: bool = True, receiver_object=None, return_contact: bool = False):
    """(r,) float64 accessibility by the float64 kernel, brute force over every occluder: the
    reference of the GL gather (tiny inputs only). Same rules: per-object sums combined as
    1 − min(1, Σ) products (compensation 'objects') or one clamped sum ('none'); one-sided
    triangles of a closed surface occlude from behind for a receiver inside it; a receiver on a
    face of another object than ``receiver_object`` (when given) is fully occluded by it;
    'union' combines every occluder by ``raymask.union_occlusion``; a δ far beyond the scene runs
    as the GL gather runs it (``settings.for_extent``). ``return_contact``: also the (r,) bool contact flags of GatherResult."""
    pos, nrm, ok = _valid_receivers(positions, normals, active)
    settings = for_extent(settings, extent_of(pos[ok], occluders.positions))
    own = (None if receiver_object is None
           else np.asarray(receiver_object, dtype=np.int64).reshape(len(pos)))
    out = np.ones(len(pos))
    contact = np.zeros(len(pos), dtype=bool)
    tri = occluders.positions
    objects = np.unique(occluders.object_index)
    surfaces = np.unique(occluders.surface[occluders.surface >= 0])
    for i in np.nonzero(ok)[0]:
        x, n = pos[i], nrm[i]
        p = (tri - x) / settings.delta
        flip = np.zeros(len(tri), dtype=bool)
        if inside_test and len(surfaces):
            xi = x + TOL.inside_offset * settings.delta * n
            omega = ball_solid_angle((tri - xi) / settings.delta)
            for s in surfaces:
                member = occluders.surface == s
                if omega[member].sum() > TOL.inside_threshold * 4.0 * np.pi:
                    flip |= member
        q = np.where(flip[:, None, None], p[:, [0, 2, 1]], p)
        occ = kernel_np.occlusion(q, np.broadcast_to(n, (len(p), 3)), occluders.two_sided & ~flip,
                                  settings.falloff, {"split": "paper"}.get(settings.rule, settings.rule),
                                  settings.nodes)
        if own is None:
            on = np.zeros(len(p), bool)
        else:
            away = np.where(occluders.object_index != own[i], _face_distance(p), np.inf)
            on = away <= TOL.coplanar
            contact[i] = bool((away <= CONTACT).any())
        if settings.compensation == "union":
            live = occ > 0.0
            masks = raymask.polygon_masks(q[live], np.broadcast_to(n, (int(live.sum()), 3)), settings.falloff)
            acc = 0.0 if on.any() else 1.0 - min(1.0, raymask.union_occlusion(occ[live], masks, settings.falloff))
        elif settings.compensation == "objects":
            acc = 1.0
            for o in objects:
                member = occluders.object_index == o
                acc *= 0.0 if on[member].any() else 1.0 - min(1.0, occ[member].sum())
        else:
            acc = 0.0 if on.any() else 1.0 - min(1.0, occ.sum())
        out[i] = min(max(acc, 0.0), 1.0)
    return (out, contact) if return_contact else out
