"""The gather pass: accessibility at receivers that are not pixels (vertices, corners, texels).

bpy cannot be imported here. A receiver is a world position and a unit shading normal; its result
depends on nothing else (AOV is viewer independent), so the kernel, falloff and compensation are
the camera pass's, evaluated in a different loop:

1. ``Occluders.from_soup``: the casting, valid triangles (bisected for the split rule), each with
   its object and, for one-sided ones, its connected closed surface (``enclosure.surface_labels``).
2. ``plan_chunks``: a uniform grid of cells (``CELL_FACTOR``·δ) over the receivers' bounds. Only
   cells that hold receivers exist; a triangle is listed in every such cell that its δ-bounds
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

import time
from dataclasses import dataclass, field

import numpy as np

from . import kernel as kernel_np
from . import shader_source
from .camera_pass import kernel_defines, set_kernel_uniforms
from .enclosure import ball_solid_angle, surface_labels
from .gl_context import check_errors, create_context, renderer_string
from .settings import SPLIT_EDGE, BakeSettings
from .soup import TriangleSoup
from .subdivide import split_long_edges
from .tolerance import TOL

GATHER_WIDTH = 2048            # every table texture is this wide
CELL_FACTOR = 0.5              # cell edge in units of δ
MAX_CHUNK_RECEIVERS = 1 << 18  # receivers per GPU upload
MAX_CHUNK_REFS = 1 << 22       # cell entries (triangle references) per GPU upload
MAX_DRAW_WORK = 1 << 23        # receiver-triangle pairs per draw call (time between steps)
MAX_CHUNK_BYTES = 128 << 20    # GPU memory of one upload's textures (GatherChunk.gpu_bytes)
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
    triangles : (t,) int64 rows of the occluders; origin : (3,) float64 (positions are uploaded
    relative to it).
    """

    receivers: np.ndarray
    receiver_cell: np.ndarray
    cell_start: np.ndarray
    cell_count: np.ndarray
    refs: np.ndarray
    triangles: np.ndarray
    origin: np.ndarray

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
        return (table(r, 16) * 2 + table(r, 4) + table(len(self.cell_start), 8)
                + table(len(self.refs), 4) + table(3 * len(self.triangles), 16))


def _sort_rank(occ: Occluders) -> np.ndarray:
    """(k,) int64 position of each triangle in the (object, surface, index) order."""
    order = np.lexsort((np.arange(len(occ)), occ.surface, occ.object_index))
    rank = np.empty(len(occ), dtype=np.int64)
    rank[order] = np.arange(len(occ))
    return rank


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
    key = (rc[:, 0] * dims[1] + rc[:, 1]) * dims[2] + rc[:, 2]
    order = np.argsort(key, kind="stable")
    cell_keys, first, counts = np.unique(key[order], return_index=True, return_counts=True)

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

    def cells_coords(keys):
        z = keys % dims[2]
        y = (keys // dims[2]) % dims[1]
        x = keys // (dims[1] * dims[2])
        return np.stack([x, y, z], axis=1)

    def pairs_for(c0, c1):
        """(local cell, triangle) pairs for the cells c0..c1 of the sorted cell list."""
        keys = cell_keys[c0:c1]
        coords = cells_coords(keys)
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
        for t in cand[big]:
            inside = np.all((coords >= np.maximum(tlo[t], blo)) & (coords <= np.minimum(thi[t], bhi)), axis=1)
            cells = np.nonzero(inside)[0]
            out_cell.append(cells)
            out_tri.append(np.full(len(cells), t, dtype=np.int64))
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
            k = (cc[:, 0] * dims[1] + cc[:, 1]) * dims[2] + cc[:, 2]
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
        sort = np.lexsort((rank[tri_idx], cell))
        cell, tri_idx = cell[sort], tri_idx[sort]
        triangles, local = np.unique(tri_idx, return_inverse=True)
        ncell = c1 - c0
        cell_count = np.bincount(cell, minlength=ncell).astype(np.int32)
        cell_start = (np.cumsum(cell_count) - cell_count).astype(np.int32)
        r0, r1 = first[c0], first[c1 - 1] + counts[c1 - 1]
        receivers = order[r0:r1]
        receiver_cell = np.repeat(np.arange(ncell, dtype=np.int32), counts[c0:c1])
        p = pos[receivers]
        origin = 0.5 * (p.min(axis=0) + p.max(axis=0))
        return GatherChunk(receivers, receiver_cell, cell_start, cell_count,
                           local.astype(np.int32), triangles, origin)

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
                               chunk.cell_count, chunk.refs, chunk.triangles, chunk.origin))

    def _halve(chunk):
        half = len(chunk.receivers) // 2
        for part in (slice(0, half), slice(half, None)):
            sub = GatherChunk(chunk.receivers[part], chunk.receiver_cell[part], chunk.cell_start,
                              chunk.cell_count, chunk.refs, chunk.triangles, chunk.origin)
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
        c1 = max(c1, c0 + 1)
        yield from split(c0, c1)
        c0 = c1


def _too_dense(chunk: GatherChunk, max_bytes: int) -> str:
    return (f"one gather cell lists {len(chunk.triangles)} triangles ({chunk.gpu_bytes / 2**20:.0f} MB "
            f"of GPU memory, over the {max_bytes / 2**20:.0f} MB allowed); lower δ or raise the GPU "
            "memory limit")


@dataclass
class GatherResult:
    """accessibility : (r,) float32 in [0, 1] per receiver; stats : counts and seconds."""

    accessibility: np.ndarray
    stats: dict = field(default_factory=dict)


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
        self._idle_fbo = self.ctx.framebuffer(color_attachments=[self.ctx.renderbuffer((1, 1))])

    @property
    def renderer(self) -> str:
        return renderer_string(self.ctx)

    def _program(self, settings: BakeSettings, inside_test: bool):
        defines = dict(kernel_defines(settings))
        defines["AOV_GATHER_WIDTH"] = GATHER_WIDTH
        defines["AOV_COMPENSATION_OBJECTS"] = settings.compensation == "objects"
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
            inside_test: bool = True, progress=None, **limits) -> GatherResult:
        """The whole gather, blocking; ``progress(fraction, text)`` between steps."""
        steps = self.steps(positions, normals, occluders, settings, active, inside_test, **limits)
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
              cell_factor: float = CELL_FACTOR, max_bytes: int = MAX_CHUNK_BYTES):
        """The gather as a generator: yields (fraction, text) after each draw, returns a
        ``GatherResult``. positions : (r, 3) float64 world; normals : (r, 3) unit shading normals;
        active : optional (r,) bool (False: accessibility 1, e.g. objects that do not receive).
        Closing it early releases every GL object it made."""
        ctx = self.ctx
        t0 = time.perf_counter()
        pos, nrm, ok = _valid_receivers(positions, normals, active)
        out = np.ones(len(pos), dtype=np.float32)
        stats = {"receivers": int(len(pos)), "receivers_active": int(ok.sum()), "chunks": 0,
                 "draws": 0, "refs": 0, "cells": 0, "pairs": 0, "gpu_bytes_peak": 0,
                 "occluders": int(len(occluders)), "occluders_used": 0}
        live = np.nonzero(ok)[0]
        if len(live) == 0 or len(occluders) == 0:
            stats["seconds_gather"] = time.perf_counter() - t0
            return GatherResult(out, stats)
        prog, vao = self._program(settings, inside_test)
        set_kernel_uniforms(prog, settings)
        prog["inv_delta"].value = float(1.0 / settings.delta)
        for name, unit in (("receiver_position", 0), ("receiver_normal", 1), ("triangles", 2),
                           ("cells", 3), ("refs", 4)):
            prog[name].value = unit
        used = np.zeros(len(occluders), dtype=bool)
        done = 0
        yield 0.0, "gather: binning occluders"
        for chunk in plan_chunks(pos[live], occluders, settings, max_receivers, max_refs, cell_factor,
                                 max_bytes):
            rows_idx = live[chunk.receivers]
            r = len(rows_idx)
            stats["chunks"] += 1
            stats["refs"] += int(len(chunk.refs))
            stats["cells"] += int(len(chunk.cell_start))
            stats["gpu_bytes_peak"] = max(stats["gpu_bytes_peak"], chunk.gpu_bytes)
            used[chunk.triangles] = True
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
                rn = np.empty((r, 4), dtype=np.float32)
                rn[:, :3] = nrm[rows_idx]
                rn[:, 3] = 1.0
                tri = np.empty((len(chunk.triangles), 3, 4), dtype=np.float32)
                tri[:, :, :3] = occluders.positions[chunk.triangles] - chunk.origin
                tri[:, 0, 3] = occluders.two_sided[chunk.triangles]
                _, local_obj = np.unique(occluders.object_index[chunk.triangles], return_inverse=True)
                surf_key = np.stack([occluders.object_index[chunk.triangles],
                                     occluders.surface[chunk.triangles]], axis=1)
                _, local_surf = np.unique(surf_key, axis=0, return_inverse=True)
                tri[:, 1, 3] = local_obj.ravel()
                tri[:, 2, 3] = local_surf.ravel()
                cells = np.stack([chunk.cell_start, chunk.cell_count], axis=1)
                textures = [_table(ctx, rp, 4, "f4"), _table(ctx, rn, 4, "f4"),
                            _table(ctx, tri.reshape(-1, 4), 4, "f4"),
                            _table(ctx, cells, 2, "i4"), _table(ctx, chunk.refs, 1, "i4")]
                made += textures
                rows = textures[0].size[1]
                target = ctx.texture((GATHER_WIDTH, rows), 1, dtype="f4")
                fbo = ctx.framebuffer(color_attachments=[target])
                made += [fbo, target]
                for unit, tex in enumerate(textures):
                    tex.use(unit)
                prog["receiver_count"].value = r
                fbo.use()
                fbo.viewport = (0, 0, GATHER_WIDTH, rows)
                ctx.disable(ctx.DEPTH_TEST | ctx.BLEND | ctx.CULL_FACE)
                # bands of whole rows, each at most max_work pairs (one long row is one band)
                row_work = np.zeros(rows * GATHER_WIDTH, dtype=np.int64)
                row_work[:r] = work
                row_work = row_work.reshape(rows, GATHER_WIDTH).sum(axis=1)
                cum = np.cumsum(row_work)
                y0 = 0
                while y0 < rows:
                    base = cum[y0 - 1] if y0 else 0
                    y1 = max(int(np.searchsorted(cum, base + max_work, side="right")), y0 + 1)
                    fbo.scissor = (0, y0, GATHER_WIDTH, y1 - y0)
                    vao.render(ctx.TRIANGLES, vertices=3)
                    ctx.finish()
                    stats["draws"] += 1
                    frac_rows = min(y1, rows) * GATHER_WIDTH
                    yield ((done + min(r, frac_rows)) / len(live),
                           f"gather: {done + min(r, frac_rows)}/{len(live)} receivers")
                    y0 = y1
                fbo.scissor = None
                values = np.frombuffer(target.read(), dtype=np.float32)[:r]
                out[rows_idx] = values
                done += r
            finally:
                self._idle_fbo.use()
                for obj in made:
                    obj.release()
        check_errors(ctx, "after the gather pass")
        stats["occluders_used"] = int(used.sum())
        out = np.where(np.isfinite(out), out, 1.0).clip(0.0, 1.0).astype(np.float32)
        stats["seconds_gather"] = time.perf_counter() - t0
        return GatherResult(out, stats)


def gather_numpy(positions, normals, occluders: Occluders, settings: BakeSettings, active=None,
                 inside_test: bool = True) -> np.ndarray:
    """(r,) float64 accessibility by the float64 kernel, brute force over every occluder: the
    reference of the GL gather (tiny inputs only). Same rules: per-object sums combined as
    1 − min(1, Σ) products (compensation 'objects') or one clamped sum ('none'); one-sided
    triangles of a closed surface occlude from behind for a receiver inside it."""
    pos, nrm, ok = _valid_receivers(positions, normals, active)
    out = np.ones(len(pos))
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
                                  settings.falloff, "paper" if settings.rule != "exact" else "exact",
                                  settings.nodes)
        if settings.compensation == "objects":
            acc = 1.0
            for o in objects:
                acc *= 1.0 - min(1.0, occ[occluders.object_index == o].sum())
        else:
            acc = 1.0 - min(1.0, occ.sum())
        out[i] = min(max(acc, 0.0), 1.0)
    return out
