"""The gather pass: accessibility at receivers that are not pixels (vertices, corners, texels).

bpy cannot be imported here. A receiver is a world position and a unit shading normal; its result
depends on nothing else (AOV is viewer independent), so the kernel, falloff and compensation are
the camera pass's, evaluated in a different loop:

1. ``gather_plan.Occluders.from_soup``: the casting, valid triangles (bisected for the split rule),
   each with its object and, for one-sided ones, its connected closed surface.
2. ``gather_plan.plan_chunks``: the receivers binned into a grid of cells, each cell listing the
   triangles within δ of it, cut into chunks of bounded GPU memory.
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
from dataclasses import dataclass, field, replace

import numpy as np

from . import kernel as kernel_np
from . import lod, raymask, shader_source
from .enclosure import ball_solid_angle
from .errors import BakeError, GPUMemoryError
from .gather_plan import (CELL_FACTOR, GATHER_WIDTH, MAX_CHUNK_BYTES, MAX_CHUNK_RECEIVERS, MAX_CHUNK_REFS,
                          GatherChunk, Occluders, kept_plan_chunks)
from .gl_context import check_errors
from .gl_renderer import GLRenderer
from .alpha import (ALPHA_NEEDS_UNION, TriangleAlpha, barycentric, centroid_alpha, image_table, record_rows,
                    records, scaled_occlusion)
from .kernel_program import (COINCIDENT, alpha_defines, alpha_textures, kernel_defines, set_alpha_units,
                             set_kernel_uniforms)
from .settings import BakeSettings, extent_of, for_extent
from .steps import drive
from .tolerance import TOL

__all__ = ["GatherRenderer", "GatherResult", "Occluders", "gather_numpy", "limits_for_memory",
           "walk_steps_per_draw"]

MAX_DRAW_WORK = 1 << 23        # receiver-triangle pairs per draw call (time between steps)
CONTACT = 2 * TOL.corner_inset  # units of δ: closer to another object's face is "in contact"


def limits_for_memory(limit_bytes: int | None) -> dict:
    """Chunk limits (keyword arguments of ``GatherRenderer.steps``) for a GPU memory budget."""
    if limit_bytes is None:
        return {}
    limit = int(limit_bytes)
    if limit < 4 << 20:
        raise GPUMemoryError(f"a GPU memory limit of {limit / 2**20:.1f} MB is too small for a bake; "
                             "allow at least 4 MB")
    return {"max_bytes": limit // 2, "max_receivers": int(min(MAX_CHUNK_RECEIVERS, limit // 256)),
            "max_refs": int(min(MAX_CHUNK_REFS, limit // 64))}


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


def _row_bands(walk: np.ndarray, work: np.ndarray, rows: int, steps_per_draw: int, max_work: int) -> list:
    """[(y0, y1, draws)]: bands of whole rows of the chunk's tables, each at most max_work pairs per
    draw (a long row is one band), and the draws its longest walk (walk (r,) steps, work (r,)
    pairs per receiver) takes at steps_per_draw a draw."""
    row_steps = np.zeros(rows * GATHER_WIDTH, dtype=np.int64)
    row_steps[:len(walk)] = walk
    row_steps = row_steps.reshape(rows, GATHER_WIDTH).max(axis=1)
    row_work = np.zeros(rows * GATHER_WIDTH, dtype=np.int64)
    row_work[:len(work)] = np.minimum(work, steps_per_draw)
    row_work = row_work.reshape(rows, GATHER_WIDTH).sum(axis=1)
    cum = np.cumsum(row_work)
    bands = []
    y0 = 0
    while y0 < rows:
        base = cum[y0 - 1] if y0 else 0
        y1 = max(int(np.searchsorted(cum, base + max_work, side="right")), y0 + 1)
        bands.append((y0, y1, max(1, -(-int(row_steps[y0:y1].max()) // steps_per_draw))))
        y0 = y1
    return bands


@dataclass
class GatherResult:
    """accessibility : (r,) float32 in [0, 1] per receiver; contact : (r,) bool, the receiver is
    within CONTACT·δ of another object's face or of a twin of its own (only with
    ``receiver_object``); unblocked : (r, 3)
    float64 ``raymask.mean_unblocked`` of each receiver's union mask in world space (only with
    ``bent=True``; receivers that do not receive: their normal); stats."""

    accessibility: np.ndarray
    stats: dict = field(default_factory=dict)
    contact: np.ndarray | None = None
    unblocked: np.ndarray | None = None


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


def _face_behind(receiver_face, nrm: np.ndarray) -> np.ndarray:
    """(r,) bool: the receiver's shading normal points behind the face it lies on (receiver_face
    (r, 3), its geometric normal; None: never)."""
    if receiver_face is None:
        return np.zeros(len(nrm), dtype=bool)
    face = np.asarray(receiver_face, dtype=np.float64).reshape(len(nrm), 3)
    return np.einsum("ij,ij->i", face, nrm) < 0.0


def _table(ctx, values: np.ndarray, components: int, dtype: str):
    """A GATHER_WIDTH-wide texture holding ``values`` (entries × components), zero padded."""
    values = np.asarray(values).reshape(-1, components)
    rows = max(1, -(-len(values) // GATHER_WIDTH))
    data = np.zeros((rows * GATHER_WIDTH, components), dtype=np.float32 if dtype == "f4" else np.int32)
    data[:len(values)] = values
    tex = ctx.texture((GATHER_WIDTH, rows), components, data.tobytes(), dtype=dtype)
    tex.filter = (ctx.NEAREST, ctx.NEAREST)
    return tex


@dataclass
class _Bake:
    """What every chunk of one gather reads: receivers (pos, nrm (r, 3) float64; own (r,) their
    object, or None; behind (r,) bool, ``_face_behind``), the occluders, settings (δ as used), the
    program and its vertex array, the draw limits, how many receivers are live, the stats it adds
    to, and the eye of a camera's G-buffer receivers (or None)."""

    pos: np.ndarray
    nrm: np.ndarray
    own: np.ndarray | None
    behind: np.ndarray
    occluders: Occluders
    settings: BakeSettings
    inside_test: bool
    program: object
    vao: object
    max_work: int
    live: int
    stats: dict
    eye: np.ndarray | None = None
    alpha_table: tuple | None = None   # the occluders' ``alpha.image_table``, made once a bake


class GatherRenderer(GLRenderer):
    """GL program and state of gather passes; reuse one for many bakes (one GL context)."""

    def __init__(self, ctx=None):
        super().__init__(ctx)
        self._programs: dict = {}
        self._vaos: dict = {}

    def _gather_program(self, settings: BakeSettings, inside_test: bool, eye: bool = False,
                        shells: bool = False, scales: bool = False, steps: bool = False, alpha: bool = False):
        """(program, its vertex array) of gather.frag for these settings, with its uniforms set;
        eye: the receivers come from a camera's G-buffer (the camera pass's edge-on threshold);
        shells: the occluders have levels of detail (``lod``); scales: distance scales of their own;
        steps: falloffs of their own; alpha: alpha-masked occluders (the union rule's)."""
        defines = dict(kernel_defines(settings))
        defines["AOV_SCALE"] = bool(scales)
        defines["AOV_FALLOFF_MIXED"] = bool(steps)
        defines["AOV_TRIANGLE_TEXELS"] = 4 if scales or steps or alpha else 3
        if alpha:
            defines.update(alpha_defines())
        if shells:
            defines.update(lod.glsl_defines())
        defines["AOV_COPLANAR_PER_DISTANCE"] = float(TOL.gather_coplanar_per_distance)
        defines["AOV_GATHER_WIDTH"] = GATHER_WIDTH
        defines["AOV_CONTACT"] = float(CONTACT)
        defines["AOV_CONTACT_PARALLEL"] = float(TOL.contact_parallel)
        defines["AOV_GATHER_STEPS"] = walk_steps_per_draw(settings)
        defines["AOV_COMPENSATION_OBJECTS"] = settings.compensation == "objects"
        defines["AOV_UNION"] = settings.compensation == "union"
        defines["AOV_INSIDE_TEST"] = bool(inside_test)
        defines["AOV_INSIDE_OFFSET"] = float(TOL.inside_offset)
        defines["AOV_INSIDE_THRESHOLD"] = float(TOL.inside_threshold)
        defines["AOV_GATHER_EYE"] = bool(eye)
        defines["AOV_EYE_COPLANAR_PER_DISTANCE"] = float(TOL.coplanar_per_distance)
        key = tuple(sorted(defines.items()))
        if key not in self._programs:
            prog = self.ctx.program(vertex_shader=shader_source.load("fullscreen.vert"),
                                    fragment_shader=shader_source.load("gather.frag", defines))
            self._programs[key] = prog
            self._vaos[key] = self.ctx.vertex_array(prog, [])
        prog = self._programs[key]
        set_kernel_uniforms(prog, settings)
        prog["inv_delta"].value = float(1.0 / settings.delta)
        units = [("receiver_position", 0), ("receiver_normal", 1), ("triangles", 2), ("cells", 3),
                 ("refs", 4), ("state0_in", 5), ("state1_in", 6)]
        if settings.compensation == "union":
            units += [("mask0_in", 7), ("mask1_in", 8), ("aov_edge_table", 9)]
            self.edge_table()
        for name, unit in units:
            prog[name].value = unit
        if alpha:
            set_alpha_units(prog)
        return prog, self._vaos[key]

    def run(self, positions, normals, occluders: Occluders, settings: BakeSettings, active=None,
            inside_test: bool = True, progress=None, receiver_object=None, eye=None, bent: bool = False,
            receiver_face=None, **limits) -> GatherResult:
        """The whole gather (``steps``), blocking; ``progress(fraction, text)`` between steps."""
        return drive(self.steps(positions, normals, occluders, settings, active, inside_test,
                                receiver_object=receiver_object, eye=eye, bent=bent,
                                receiver_face=receiver_face, **limits), progress)

    def steps(self, positions, normals, occluders: Occluders, settings: BakeSettings, active=None,
              inside_test: bool = True, max_receivers: int = MAX_CHUNK_RECEIVERS,
              max_refs: int = MAX_CHUNK_REFS, max_work: int = MAX_DRAW_WORK,
              cell_factor: float = CELL_FACTOR, max_bytes: int = MAX_CHUNK_BYTES,
              receiver_object=None, eye=None, bent: bool = False, receiver_face=None):
        """The gather as a generator: yields (fraction, text) after each draw, returns a
        ``GatherResult``. positions : (r, 3) float64 world; normals : (r, 3) unit shading normals;
        active : optional (r,) bool (False: accessibility 1, e.g. objects that do not receive);
        receiver_object : optional (r,) int, the occluders' object index each receiver belongs to
        (−1: none): a receiver lying on a face of *another* object is fully occluded by it, and so
        is one inside a twin of its face (faces of its own object in its plane facing against its
        own: strictly inside one of their triangles, or on two at once) (None: no such rules; with
        ``eye``, camera G-buffer receivers, every object's faces against its own are twins, which
        leave it ``kernel_program.TWIN_OPEN``, as in the camera pass); receiver_face : optional (r, 3)
        the geometric normal of the face each receiver lies on, which tells a twin (None: its
        shading normal stands in); eye : optional (3,) world position of
        the camera whose G-buffer the receivers come from (float32 interpolated there: the camera
        pass's edge-on threshold at their distance from it applies); bent : the union rule's masks
        come back as ``GatherResult.unblocked`` (bent normals). The chunk limits go to
        ``gather_plan.plan_chunks``; max_work bounds the pairs of one draw.
        Closing it early releases every GL object it made."""
        t0 = time.perf_counter()
        pos, nrm, ok = _valid_receivers(positions, normals, active)
        own = (None if receiver_object is None
               else np.asarray(receiver_object, dtype=np.int64).reshape(len(pos)))
        if bent and settings.compensation != "union":
            raise ValueError("bent normals come from the union rule's ray masks")
        out = np.ones(len(pos), dtype=np.float32)
        contact = np.zeros(len(pos), dtype=bool)
        masks = np.zeros((len(pos), raymask.WORDS), dtype=np.uint32) if bent else None
        stats = {"receivers": int(len(pos)), "receivers_active": int(ok.sum()), "chunks": 0,
                 "draws": 0, "refs": 0, "cells": 0, "pairs": 0, "gpu_bytes_peak": 0,
                 "occluders": int(len(occluders)), "occluders_used": 0}
        live = np.nonzero(ok)[0]
        used = for_extent(settings, extent_of(pos[live], occluders.positions))
        if used != settings:
            stats["settings_used"] = {"delta": used.delta, "falloff": used.falloff}
            # a δ beyond the scene reaches everything: no levels of detail (as the camera pass)
            settings, occluders = replace(used, lod=False), occluders.without_levels()
        if len(live) == 0 or len(occluders) == 0:
            stats["seconds_gather"] = time.perf_counter() - t0
            return GatherResult(out, stats, contact, _unblocked(masks, nrm, ok))
        if occluders.step is not None and settings.rule != "exact":
            raise BakeError("objects with a falloff of their own need the exact rule (--rule exact)")
        if occluders.alpha is not None and settings.compensation != "union":
            stats.setdefault("warnings", []).append(ALPHA_NEEDS_UNION)
            occluders = replace(occluders, alpha=None)
        prog, vao = self._gather_program(settings, inside_test, eye is not None, occluders.shell is not None,
                                         occluders.scale is not None, occluders.step is not None,
                                         occluders.alpha is not None)
        bake = _Bake(pos, nrm, own, _face_behind(receiver_face, nrm), occluders, settings, inside_test, prog,
                     vao, max_work, len(live), stats,
                     None if eye is None else np.asarray(eye, dtype=np.float64).reshape(3),
                     None if occluders.alpha is None else image_table(occluders.alpha.images))
        used = np.zeros(len(occluders), dtype=bool)
        done = 0
        yield 0.0, "gather: binning occluders"
        chunks, stats["plan_reused"] = kept_plan_chunks(pos[live], occluders, settings, max_receivers,
                                                         max_refs, cell_factor, max_bytes)
        for chunk in chunks:
            rows_idx = live[chunk.receivers]
            stats["chunks"] += 1
            stats["refs"] += int(len(chunk.refs))
            stats["cells"] += int(len(chunk.cell_start))
            stats["gpu_bytes_peak"] = max(stats["gpu_bytes_peak"], chunk.gpu_bytes)
            used[chunk.sources] = True
            stats["pairs"] += chunk.work
            if len(chunk.refs):  # else nothing is within reach of any receiver of the chunk
                acc, touch, chunk_masks = yield from self._chunk_steps(bake, chunk, rows_idx, done, bent)
                out[rows_idx] = acc
                contact[rows_idx] = touch > 0.5
                if bent:
                    masks[rows_idx] = chunk_masks
            done += len(rows_idx)
        check_errors(self.ctx, "after the gather pass")
        stats["occluders_used"] = int(used.sum())
        out = np.where(np.isfinite(out), out, 1.0).clip(0.0, 1.0).astype(np.float32)
        stats["seconds_gather"] = time.perf_counter() - t0
        return GatherResult(out, stats, contact, _unblocked(masks, nrm, ok))

    def _chunk_steps(self, bake: _Bake, chunk: GatherChunk, rows_idx: np.ndarray, done: int, bent: bool = False):
        """One chunk's tables uploaded, its bands of rows drawn (a step each draw), read back:
        returns (accessibility (r,), contact flags (r,), union masks (r, words) or None without
        ``bent``). Its GL objects are released when it ends or is closed."""
        ctx = self.ctx
        r = len(rows_idx)
        made = []
        try:
            alpha = None if bake.occluders.alpha is None else _chunk_alpha(bake.occluders, chunk)
            textures = self._upload(bake, chunk, rows_idx, alpha)
            made += textures
            rows = textures[0].size[1]
            union = bake.settings.compensation == "union"
            if union:  # the masks' state: two sets of two RGBA32UI targets
                bake.stats["gpu_bytes_peak"] = max(bake.stats["gpu_bytes_peak"],
                                                   chunk.gpu_bytes + rows * GATHER_WIDTH * 64)
            states, fbos = self._state_targets(rows, union, made)
            for unit, tex in enumerate(textures):
                tex.use(unit)
            if alpha is not None:
                made += alpha_textures(ctx, records(alpha, np.nonzero(alpha.masked)[0]), bake.alpha_table)
            if union:
                self.edge_table().use(9)
            bake.program["receiver_count"].value = r
            if bake.eye is not None:
                bake.program["eye"].value = tuple(float(v) for v in bake.eye - chunk.origin)
            ctx.disable(ctx.DEPTH_TEST | ctx.BLEND | ctx.CULL_FACE)
            # steps each receiver's walk takes (a head per run, its entries, again for the
            # solid angle of one-sided runs, one to finish), and the draws that makes
            walk = _walk_steps(chunk, bake.occluders, bake.inside_test)[chunk.receiver_cell]
            work = chunk.cell_count[chunk.receiver_cell].astype(np.int64)
            bands = _row_bands(walk, work, rows, walk_steps_per_draw(bake.settings), bake.max_work)
            final = np.zeros(rows, dtype=np.int64)      # the state set holding each row's result
            for y0, y1, draws in bands:
                for d in range(draws):
                    self._draw(bake, states[d % 2], fbos[(d + 1) % 2], (rows, y0, y1), d == 0)
                    part = min(r, y0 * GATHER_WIDTH + int((y1 - y0) * GATHER_WIDTH * (d + 1) / draws))
                    yield (done + part) / bake.live, f"gather: {done + part}/{bake.live} receivers"
                final[y0:y1] = draws % 2
                fbos[draws % 2].scissor = None
            acc, touch = _read_states(states, final, r)
            return acc, touch, (_read_masks(states, final, r) if bent else None)
        finally:
            self.release(made)

    def _upload(self, bake: _Bake, chunk: GatherChunk, rows_idx: np.ndarray, alpha=None) -> list:
        """The chunk's five tables (receiver positions and normals, triangles, cells, refs; layout
        in shaders/gather.frag), positions relative to its origin; alpha: its triangles'
        (``_chunk_alpha``), or None."""
        occ, r = bake.occluders, len(rows_idx)
        sources = chunk.sources
        rp = np.empty((r, 4), dtype=np.float32)
        rp[:, :3] = bake.pos[rows_idx] - chunk.origin
        rp[:, 3] = chunk.receiver_cell
        fourth = occ.scale is not None or occ.step is not None or occ.alpha is not None
        tri = np.zeros((len(sources), 4 if fourth else 3, 4), dtype=np.float32)
        tri[:, :3, :3] = np.concatenate([occ.positions[chunk.triangles], chunk.pieces]) - chunk.origin
        tri[:, 0, 3] = occ.two_sided[sources]
        if occ.shell is not None:  # the shell beside the sidedness (gather.frag, AOV_LOD)
            tri[:, 0, 3] += 2.0 * lod.shell_codes(occ.shell[sources])
        if occ.scale is not None:  # a fourth texel: the distance scale (AOV_SCALE)
            tri[:, 3, 0] = occ.scale[sources]
        if occ.step is not None:   # ... and whether it is step (AOV_FALLOFF_MIXED)
            tri[:, 3, 1] = occ.step[sources]
        if fourth and occ.scale is None:
            tri[:, 3, 0] = 1.0
        if alpha is not None:      # ... and its alpha record (AOV_ALPHA)
            tri[:, 3, 2] = record_rows(alpha.masked)
        objects, local_obj = np.unique(occ.object_index[sources], return_inverse=True)
        rn = np.empty((r, 4), dtype=np.float32)
        rn[:, :3] = bake.nrm[rows_idx]
        if bake.own is None:
            rn[:, 3] = np.where(bake.behind[rows_idx], -1.0, 1.0)
        else:
            own = bake.own[rows_idx]
            at = np.searchsorted(objects, own)
            hit = (at < len(objects)) & (objects[np.minimum(at, len(objects) - 1)] == own)
            rn[:, 3] = (3.0 + np.where(hit, at, -1)) * np.where(bake.behind[rows_idx], -1.0, 1.0)
        surf_key = np.stack([occ.object_index[sources], occ.surface[sources]], axis=1)
        _, local_surf = np.unique(surf_key, axis=0, return_inverse=True)
        tri[:, 1, 3] = local_obj.ravel()
        tri[:, 2, 3] = local_surf.ravel()
        cells = np.stack([chunk.cell_start, chunk.cell_count], axis=1)
        ctx = self.ctx
        return [_table(ctx, rp, 4, "f4"), _table(ctx, rn, 4, "f4"), _table(ctx, tri.reshape(-1, 4), 4, "f4"),
                _table(ctx, cells, 2, "i4"), _table(ctx, np.stack([chunk.refs, chunk.run_end], axis=1), 2, "i4")]

    def _state_targets(self, rows: int, union: bool, made: list):
        """Two sets of state targets (state0, state1; the union rule's mask0, mask1), ping-pong
        between draws, and their framebuffers (all in ``made``)."""
        ctx = self.ctx
        states = [[ctx.texture((GATHER_WIDTH, rows), 4, dtype="f4") for _ in range(2)]
                  + [ctx.texture((GATHER_WIDTH, rows), 4, dtype="u4") for _ in range(2 * union)]
                  for _ in range(2)]
        for tex in (t for pair in states for t in pair):
            tex.filter = (ctx.NEAREST, ctx.NEAREST)
        fbos = [ctx.framebuffer(color_attachments=pair) for pair in states]
        made += fbos + [t for pair in states for t in pair]
        return states, fbos

    def _draw(self, bake: _Bake, source: list, target, band: tuple, first: bool) -> None:
        """One draw of the band (rows, y0, y1) of rows: the walks continue from the ``source``
        state into the ``target`` framebuffer (``first``: they start)."""
        rows, y0, y1 = band
        for unit, tex in zip((5, 6, 7, 8), source):
            tex.use(unit)
        bake.program["first_draw"].value = 1 if first else 0
        target.use()
        target.viewport = (0, 0, GATHER_WIDTH, rows)
        target.scissor = (0, y0, GATHER_WIDTH, y1 - y0)
        bake.vao.render(self.ctx.TRIANGLES, vertices=3)
        self.ctx.finish()
        bake.stats["draws"] += 1


def _chunk_alpha(occ: Occluders, chunk: GatherChunk) -> TriangleAlpha:
    """The alpha of the chunk's local triangles: its occluders', then its pieces' (their parents'
    UVs at the pieces' corners, their seeds)."""
    return occ.alpha.take_with_pieces(chunk.triangles, chunk.piece_parent,
                                      barycentric(occ.positions[chunk.piece_parent], chunk.pieces))


def _read_states(states: list, final: np.ndarray, r: int):
    """(accessibility (r,), contact flags (r,)) from each row's final state set."""
    rows = len(final)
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
    return acc, touch


def _read_masks(states: list, final: np.ndarray, r: int) -> np.ndarray:
    """(r, words) uint32: each receiver's union mask from its row's final state set."""
    rows = len(final)
    words = [np.concatenate([np.frombuffer(states[i][j].read(), dtype=np.uint32).reshape(rows, GATHER_WIDTH, 4)
                             for j in (2, 3)], axis=-1) for i in range(2)]
    pick = (final == 1)[:, None, None]
    return np.where(pick, words[1], words[0]).reshape(-1, raymask.WORDS)[:r]


def _unblocked(masks, normals: np.ndarray, ok: np.ndarray):
    """``raymask.mean_unblocked`` of the gather's masks (None where none were asked for); receivers
    that are not valid get their normal (nothing blocked is not claimed for them)."""
    if masks is None:
        return None
    out = np.zeros((len(normals), 3))
    if ok.any():
        out[ok] = raymask.mean_unblocked(masks[ok], normals[ok])
    out[~ok] = normals[~ok]
    return out


def _face_offsets(p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the origin lies against each triangle p (k, 3, 3) (units of δ): (k,) its plane
    distance, (k,) how far its foot is outside the extent (negative inside), (k, 3) the unit
    normals (the GLSL aov_face_offsets; degenerate triangles: inf, inf, 0)."""
    a, b, c = p[:, 0], p[:, 1], p[:, 2]
    cr = np.cross(b - a, c - a)
    length = np.linalg.norm(cr, axis=1)
    m = cr / np.maximum(length, 1e-300)[:, None]
    h = np.einsum("ij,ij->i", m, a)
    f = m * h[:, None]
    out = np.full(len(p), -np.inf)
    for u, v in ((a, b), (b, c), (c, a)):
        edge = np.linalg.norm(v - u, axis=1)
        outside = -np.einsum("ij,ij->i", m, np.cross(v - u, f - u)) / np.maximum(edge, 1e-300)
        out = np.maximum(out, outside)
    ok = length > 0
    return np.where(ok, np.abs(h), np.inf), np.where(ok, out, np.inf), np.where(ok[:, None], m, 0.0)


def plane_cover(p: np.ndarray, n: np.ndarray, behind: bool, on: float) -> tuple[float, float]:
    """How the triangles p (k, 3, 3) (relative to a camera receiver at the origin, in units of
    their reach) cover it as faces in its plane (within on), summed (shaders/aov_faces.glsl):
    (as twins: facing against its face (behind: its normal n points behind that face), 1 each
    where it lies strictly inside, ½ on the border (within on); as its own face or copies: facing
    along it, 1 each where it lies strictly inside); only those within ``kernel_program.COINCIDENT``
    · on of it count."""
    h, outside, m = _face_offsets(p)
    near = h <= COINCIDENT * on
    against = ((m @ n) * (-1.0 if behind else 1.0) < 0.0)
    inside = outside < -on
    twin = np.where(inside, 1.0, np.where(outside <= on, 0.5, 0.0))[near & against].sum()
    return float(twin), float((near & ~against & inside).sum())


def camera_twin(p: np.ndarray, n: np.ndarray, behind: bool, on: float) -> bool:
    """Whether a camera receiver (``plane_cover``'s arguments) lies inside a twin or inside its own
    face and a copy of it: the camera pass leaves it ``kernel_program.TWIN_OPEN`` of its
    accessibility."""
    twin, along = plane_cover(p, n, behind, on)
    return twin >= 1.0 or along >= 2.0


def camera_twins(tris: np.ndarray, positions: np.ndarray, normals: np.ndarray, behind: np.ndarray,
                 delta: float) -> np.ndarray:
    """(k,) bool ``camera_twin`` at k camera receivers: positions, normals (k, 3) and behind (k,)
    of a G-buffer (``CameraResult`` at its pixels), tris (n, 3, 3) the casting triangles, all in
    camera space; the edge-on threshold the camera pass uses at each receiver's distance."""
    out = np.zeros(len(positions), dtype=bool)
    for i, (x, n) in enumerate(zip(np.asarray(positions, np.float64), np.asarray(normals, np.float64))):
        on = max(float(kernel_np.coplanar_threshold(np.linalg.norm(x), delta)), TOL.coplanar)
        out[i] = camera_twin((tris - x) / delta, n, bool(behind[i]), on)
    return out


def _blocked_by_faces(p: np.ndarray, n: np.ndarray, other: np.ndarray, own: np.ndarray,
                      behind: bool) -> tuple[np.ndarray, bool]:
    """((k,) bool the triangles that block it, whether it is in contact) for a receiver at the
    origin with shading normal n and the triangles p (k, 3, 3) (units of δ) of other objects (other
    (k,) bool) and of its own (own (k,) bool): it lies on another object's face, or inside a twin of
    its own (a face of its object facing against its face; behind: its normal points behind that
    face): strictly inside one of its triangles or on two at once. Contact: within CONTACT of
    either, or of a face of its own that crosses its tangent plane (``TOL.contact_parallel``)."""
    h, outside, m = _face_offsets(p)
    away = np.maximum(h, np.maximum(0.0, outside))
    facing = m @ n
    twin = own & (facing * (-1.0 if behind else 1.0) < 0.0)
    crossing = own & (np.abs(facing) < TOL.contact_parallel)
    on_twin = twin & (away <= TOL.coplanar)
    blocked = (other & (away <= TOL.coplanar)) | (on_twin & (outside < -TOL.coplanar))
    if on_twin.sum() >= 2:
        blocked |= on_twin
    return blocked, bool(((other | twin | crossing) & (away <= CONTACT)).any())


def _shell_occlusion(q, n, two_sided, falloff: str, shell, shells: list) -> np.ndarray:
    """(k,) the exact rule's occlusion of each triangle q (k, 3, 3) for its own shell (k, 2)."""
    out = np.zeros(len(q))
    for inner, outer in shells:
        rows = (shell[:, 0] == inner) & (shell[:, 1] == outer)
        out[rows] = kernel_np.shell_occlusion(q[rows], np.broadcast_to(n, (int(rows.sum()), 3)), two_sided[rows],
                                              falloff, 0.0, inner, outer)
    return out


def _masks(q, n, live, falloff: str, shell, shells) -> np.ndarray:
    """The ray masks of the triangles q[live], each for its shell (without levels: all of δ)."""
    if shells is None:
        return raymask.polygon_masks(q[live], np.broadcast_to(n, (int(live.sum()), 3)), falloff)
    out = np.zeros((len(q), raymask.WORDS), np.uint32)
    for inner, outer in shells:
        rows = live & (shell[:, 0] == inner) & (shell[:, 1] == outer)
        out[rows] = raymask.polygon_masks(q[rows], np.broadcast_to(n, (int(rows.sum()), 3)), falloff,
                                          shell=(inner, outer))
    return out[live]


def _alpha_masks(q, n, rows, falloff: str, occluders: Occluders, images: tuple, occ, masks) -> None:
    """The alpha-masked triangles q[rows] (each exact for its shell [0, outer)): their masks with
    alpha and their occlusion scaled by it (``alpha.scaled_occlusion``), written into occ, masks;
    images: the occluders' ``alpha.image_table``."""
    if not rows.any():
        return
    texels, table = images
    rec = records(occluders.alpha, np.nonzero(rows)[0])
    outer = np.ones(int(rows.sum())) if occluders.shell is None else occluders.shell[rows, 1].astype(np.float64)
    for r in np.unique(outer):
        pick = outer == r
        idx = np.nonzero(rows)[0][pick]
        m, met = raymask.polygon_masks(q[idx], np.broadcast_to(n, (len(idx), 3)), falloff, shell=(0.0, float(r)),
                                       alpha=(rec[pick], texels, table))
        masks[idx] = m
        occ[idx] = scaled_occlusion(occ[idx], met, raymask.popcount(m), centroid_alpha(rec[pick], texels, table))


def gather_numpy(positions, normals, occluders: Occluders, settings: BakeSettings, active=None,
                 inside_test: bool = True, receiver_object=None, return_contact: bool = False,
                 receiver_face=None):
    """(r,) float64 accessibility by the float64 kernel, brute force over every occluder: the
    reference of the GL gather (tiny inputs only). Same rules: per-object sums combined as
    1 − min(1, Σ) products (compensation 'objects') or one clamped sum ('none'); one-sided
    triangles of a closed surface occlude from behind for a receiver inside it; a receiver on a
    face of another object than ``receiver_object`` (when given) is fully occluded by it, and so
    is one inside a twin of its face (``receiver_face``: as ``GatherRenderer.steps``);
    'union' combines every occluder by ``raymask.union_occlusion``; a δ far beyond the scene runs
    as the GL gather runs it (``settings.for_extent``). ``return_contact``: also the (r,) bool contact flags of GatherResult."""
    pos, nrm, ok = _valid_receivers(positions, normals, active)
    used = for_extent(settings, extent_of(pos[ok], occluders.positions))
    if used != settings:
        settings, occluders = replace(used, lod=False), occluders.without_levels()
    own = (None if receiver_object is None
           else np.asarray(receiver_object, dtype=np.int64).reshape(len(pos)))
    behind = _face_behind(receiver_face, nrm)
    out = np.ones(len(pos))
    contact = np.zeros(len(pos), dtype=bool)
    tri = occluders.positions
    objects = np.unique(occluders.object_index)
    surfaces = np.unique(occluders.surface[occluders.surface >= 0])
    shells = None if occluders.shell is None else sorted(set(map(tuple, occluders.shell.tolist())))
    images = None if occluders.alpha is None else image_table(occluders.alpha.images)
    if occluders.step is None:
        groups = [(settings.falloff, np.ones(len(tri), dtype=bool))]
    else:
        groups = [("step", occluders.step), ("linear", ~occluders.step)]
    # each triangle in units of its own reach: δ times its object's distance scale
    reach = settings.delta * (np.ones(len(tri)) if occluders.scale is None else occluders.scale)[:, None, None]
    for i in np.nonzero(ok)[0]:
        x, n = pos[i], nrm[i]
        p = (tri - x) / reach
        flip = np.zeros(len(tri), dtype=bool)
        if inside_test and len(surfaces):
            xi = x + TOL.inside_offset * settings.delta * n
            omega = ball_solid_angle((tri - xi) / reach)
            for s in surfaces:
                member = occluders.surface == s
                if omega[member].sum() > TOL.inside_threshold * 4.0 * np.pi:
                    flip |= member
        q = np.where(flip[:, None, None], p[:, [0, 2, 1]], p)
        occ = np.zeros(len(p))
        for falloff, rows in groups:   # each occluder with its own falloff
            if shells is None:
                occ[rows] = kernel_np.occlusion(q[rows], np.broadcast_to(n, (int(rows.sum()), 3)),
                                                (occluders.two_sided & ~flip)[rows], falloff,
                                                {"split": "paper"}.get(settings.rule, settings.rule), settings.nodes)
            else:
                occ[rows] = _shell_occlusion(q[rows], n, (occluders.two_sided & ~flip)[rows], falloff,
                                             occluders.shell[rows], shells)
        if own is None:
            on = np.zeros(len(p), bool)
        else:
            # a level's triangle is an approximation, never a face a receiver lies on
            exact = np.ones(len(p), bool) if shells is None else occluders.shell[:, 0] == 0.0
            mine = occluders.object_index == own[i]
            on, contact[i] = _blocked_by_faces(p, n, exact & ~mine, exact & mine, bool(behind[i]))
        if settings.compensation == "union":
            live = occ > 0.0
            masks = np.zeros((len(p), raymask.WORDS), np.uint32)
            for falloff, rows in groups:
                masks[live & rows] = _masks(q, n, live & rows, falloff, occluders.shell, shells)
                if occluders.alpha is not None:
                    _alpha_masks(q, n, live & rows & occluders.alpha.masked, falloff, occluders, images, occ, masks)
            # with both falloffs there is no step-only rule for a fully blocked hemisphere
            combine_as = settings.falloff if occluders.step is None else "linear"
            acc = 0.0 if on.any() else 1.0 - min(1.0, raymask.union_occlusion(occ[live], masks[live], combine_as))
        elif settings.compensation == "objects":
            acc = 1.0
            for o in objects:
                member = occluders.object_index == o
                acc *= 0.0 if on[member].any() else 1.0 - min(1.0, occ[member].sum())
        else:
            acc = 0.0 if on.any() else 1.0 - min(1.0, occ.sum())
        out[i] = min(max(acc, 0.0), 1.0)
    return (out, contact) if return_contact else out
