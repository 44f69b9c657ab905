"""The camera accessibility pass: G-buffer, then occlusion volumes, then compensation.

bpy cannot be imported here. Pipeline (each stage testable alone):
extract (blender/) → ``view.to_camera_space`` → ``render_gbuffer`` → ``accumulate_volumes`` →
``resolve`` → image rows top to bottom.
"""
from __future__ import annotations

import hashlib
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import camera as camera_model
from . import precision, quads, raymask, shader_source
from .gl_context import check_errors, create_context, renderer_string
from .kernel import LOG_SPAN, gauss_legendre_01, split_nodes
from .settings import SPLIT_EDGE, BakeSettings, check_resolution, extent_of, for_extent
from .subdivide import split_long_edges
from .soup import CameraParams, TriangleSoup
from .tolerance import TOL
from .view import ViewGeometry, cull_for_camera, to_camera_space

# prisms per draw call: bounds GPU memory and the time between progress steps
PRISM_CHUNK = 8192
# G-buffer triangles per draw call (120 bytes each): the vertex buffer stays under 32 MB however
# many triangles the scene has
GBUFFER_CHUNK = 262144
# bytes of GPU memory per pixel: G-buffer position and normal (RGBA32F), depth (32 bit),
# accessibility (R32F), front/back sums (RG32F)
BYTES_PER_PIXEL = 16 + 16 + 4 + 4 + 8
# prepared views kept for unchanged geometry and camera (see ``prepare``), and the CPU memory
# they may hold together
PREPARED_KEEP = 2
PREPARED_MAX_BYTES = 512 << 20
# GPU memory the renderer may keep in vertex buffers for the view it drew last (G-buffer triangle
# chunks, prism instances): a bake or frame that reuses the prepared view uploads nothing
KEPT_GPU_MAX_BYTES = 256 << 20
# draw only the prisms within reach of the visible receivers' bounds (``prisms_reaching_receivers``):
# off by default, as on the benchmark's scenes it culls under 1 % of the prisms beyond the
# δ-expanded frustum and its readback and min/max cost more than that saves (bench/REPORT.md)
RECEIVER_CULLING = False
# the union rule's ray masks (raymask.WORDS words of 4 bytes a pixel) are drawn in bands of rows
# that hold at most this many bytes: its GPU memory stays bounded at any resolution
UNION_MASK_MAX_BYTES = 128 << 20
# GL version of the image atomics the union rule's camera pass ORs its masks with (GL 4.2); below
# it (macOS's 4.1) the union camera pass runs its G-buffer's receivers through the gather
UNION_ATOMICS_GL = 420

# the 12 triangles of a box whose corner id is x + 2y + 4z, wound counter-clockwise seen from outside
BOX_INDICES = np.array([
    0, 2, 1, 1, 2, 3,   # z = 0 (outward −z)
    4, 5, 6, 5, 7, 6,   # z = 1
    0, 1, 4, 1, 5, 4,   # y = 0
    2, 6, 3, 3, 6, 7,   # y = 1
    0, 4, 2, 2, 4, 6,   # x = 0
    1, 3, 5, 3, 7, 5,   # x = 1
], dtype=np.int32)


@dataclass
class CameraResult:
    """accessibility : (H, W) float32 in [0, 1], rows top to bottom; coverage : (H, W) bool;
    position, normal : (H, W, 3) float32 camera-space G-buffer (rows top to bottom);
    stats : timings (seconds) and counts."""

    accessibility: np.ndarray
    coverage: np.ndarray
    position: np.ndarray
    normal: np.ndarray
    stats: dict = field(default_factory=dict)


def union_bands(width: int, height: int, max_bytes: int | None = None) -> list:
    """[(y0, y1)] bands of rows (GL order) whose ray masks fit in max_bytes each (default
    UNION_MASK_MAX_BYTES)."""
    budget = UNION_MASK_MAX_BYTES if max_bytes is None else max_bytes
    rows = max(1, min(height, budget // (4 * raymask.WORDS * width)))
    return [(y, min(height, y + rows)) for y in range(0, height, rows)]


def edge_table_texture(ctx):
    """``raymask.edge_table`` as the RGBA32UI texture the union rule's shaders read."""
    table = raymask.edge_table()
    tex = ctx.texture((table.shape[1], table.shape[0]), 4, table.tobytes(), dtype="u4")
    tex.filter = (ctx.NEAREST, ctx.NEAREST)
    return tex


def kernel_defines(settings: BakeSettings) -> dict:
    union = {"AOV_EDGE_RES": raymask.EDGE_RES} if settings.compensation == "union" else {}
    return {**union,
        "AOV_FALLOFF_LINEAR" if settings.falloff == "linear" else "AOV_FALLOFF_STEP": True,
        {"exact": "AOV_RULE_EXACT", "quadrature": "AOV_RULE_QUADRATURE"}.get(
            settings.rule, "AOV_RULE_PAPER"): True,  # split: paper
        "AOV_NODES_LOG": split_nodes(settings.nodes)[0],
        "AOV_NODES_LIN": split_nodes(settings.nodes)[1],
        "AOV_LOG_SPAN": float(LOG_SPAN),
        "AOV_COPLANAR": float(TOL.coplanar),
        "AOV_EDGE_ON_PER_SIZE": float(TOL.edge_on_per_size),
        "AOV_CUT_SIZE": float(precision.SIZE),
        "AOV_COPLANAR_PER_DISTANCE": float(TOL.coplanar_per_distance),
        "AOV_CROSS_FLOOR": float(TOL.cross_floor),
        "AOV_PRISM_MARGIN_SIZE": float(TOL.prism_margin_size),
        "AOV_PRISM_MARGIN": float(TOL.prism_margin),
        "AOV_DEGENERATE_AREA": float(TOL.degenerate_area_rel),
    }


def set_kernel_uniforms(prog, settings: BakeSettings) -> None:
    """The kernel's uniforms (Gauss–Legendre nodes of the exact linear falloff) on any program that
    includes aov_kernel.glsl; programs without them (step, paper) are left alone."""
    for part, count in zip(("log", "lin"), split_nodes(settings.nodes)):
        if prog.get(f"aov_{part}_x", None) is not None:
            xs, ws = gauss_legendre_01(count)
            prog[f"aov_{part}_x"].write(xs.astype("f4").tobytes())
            prog[f"aov_{part}_w"].write(ws.astype("f4").tobytes())


def occluder_arrays(view: ViewGeometry, occluders: np.ndarray, settings: BakeSettings):
    """Positions (k, 3, 3) float32, two_sided (k,) and object_index (k,) of the prisms to draw;
    the split rule bisects them first so that no edge is longer than SPLIT_EDGE·δ."""
    idx = np.nonzero(occluders)[0]
    positions = view.positions[idx]
    if settings.rule == "split":
        positions, parent = split_long_edges(positions, SPLIT_EDGE * settings.delta)
        idx = idx[parent]
        positions = positions.astype(np.float32)
    return positions, view.two_sided[idx], view.object_index[idx]


def prisms_containing_eye(positions: np.ndarray, reach: float, projection: str,
                          two_sided: np.ndarray | None = None, widen: float = 0.0) -> np.ndarray:
    """(k,) bool: the prisms (oriented boxes of prism_box.glsl around triangles (k, 3, 3) or convex
    quads (k, 4, 3), camera space; two_sided (k,) bool, None: all, one-sided boxes stop behind the
    plane), grown by ``widen`` on every side, that may contain a perspective camera's eye, in
    float64 with a margin for the shader's float32 box. Those are drawn by their exit faces; every
    other prism by its entry faces, so that the depth test rejects the receivers in front of it (the
    eye outside, each view ray enters the box through a face that faces the camera; depth clamp
    keeps faces cut by the near plane). An orthographic eye is at infinity: no prism contains it."""
    inside = np.zeros(len(positions), dtype=bool)
    if projection == "ORTHO" or len(positions) == 0:
        return inside
    # only boxes whose bounding ball about their first corner holds the eye need the exact test:
    # the box reaches at most √3 (corner spread + grow) from that corner (1 % margin for float32)
    first = positions[:, :1].astype(np.float32)
    spread = np.sqrt(((positions - first) ** 2).sum(axis=2).max(axis=1))
    bound = 1.01 * np.sqrt(3.0) * (spread * (1.0 + 2 * TOL.prism_margin_size) + reach + widen)
    bound += 1e-4 * np.sqrt((first[:, 0] ** 2).sum(axis=1)) + 1e-6
    near = np.nonzero((first[:, 0] ** 2).sum(axis=1) <= bound ** 2)[0]
    if len(near) == 0:
        return inside
    inside[near] = _eye_in_boxes(positions[near], reach, None if two_sided is None else two_sided[near],
                                 widen)
    return inside


def _eye_in_boxes(positions: np.ndarray, reach: float, two_sided, widen: float) -> np.ndarray:
    """The exact float64 test of ``prisms_containing_eye``."""
    p = positions.astype(np.float64)
    a = p[:, 0]
    # sides in the shader's order (a→b, b→c, ...); its frame: the longest side (first of equals)
    edges = np.roll(p, -1, axis=1) - p
    lengths2 = np.einsum("kij,kij->ki", edges, edges)
    longest = np.argmax(lengths2, axis=1)
    along = edges[np.arange(len(p)), longest]
    size = np.sqrt(lengths2.max(axis=1))
    e = along / np.maximum(size, 1e-300)[:, None]
    if p.shape[1] == 4:
        m = np.cross(p[:, 2] - a, p[:, 3] - p[:, 1])
    else:
        m = np.cross(p[:, 1] - a, p[:, 2] - a)
    m /= np.maximum(np.linalg.norm(m, axis=1), 1e-300)[:, None]
    w = np.cross(m, e)
    grow = reach + TOL.prism_margin_size * size
    # the float32 box may be larger than the float64 one by rounding relative to its size
    slack = grow * 1e-3 + 1e-5 * (size + np.linalg.norm(a, axis=1))
    back = grow if two_sided is None else np.where(two_sided, grow, (grow - reach) + TOL.prism_margin * reach)
    height = np.einsum("ki,ki->k", -a, m)
    inside = (height <= grow + widen + slack) & (height >= -back - widen - slack)
    relative = p - a[:, None, :]
    for axis in (e, w):
        corners = np.einsum("kvi,ki->kv", relative, axis)  # corner a gives 0
        eye = np.einsum("ki,ki->k", -a, axis)
        side = grow + widen + slack
        inside &= (eye >= corners.min(axis=1) - side) & (eye <= corners.max(axis=1) + side)
    return inside


def prisms_reaching_receivers(occ_pos: np.ndarray, gbuffer_position: np.ndarray, settings: BakeSettings):
    """((k,) bool, bounds bytes): the prisms (occ_pos (k, 4, 3) camera space) whose triangle comes
    within δ (with the prism margin) of the bounding box of the receiving pixels of the G-buffer
    (gbuffer_position (H, W, 4), w = receives); the others are exactly 0 at every receiver. The
    δ-expanded frustum bounds the same from the camera's side; this bounds it from the scene's
    (the wall at the end of the view, the floor under it)."""
    receivers = gbuffer_position[..., 3] > 0.5
    if not receivers.any():
        return np.zeros(len(occ_pos), dtype=bool), b""
    xyz = gbuffer_position[..., :3][receivers]
    reach = settings.delta * (1.0 + TOL.prism_margin)
    lo = xyz.min(axis=0).astype(np.float64) - reach
    hi = xyz.max(axis=0).astype(np.float64) + reach
    # float32 corners and receivers: a margin relative to their distance from the camera
    slack = 1e-5 * (np.abs(lo).max() + np.abs(hi).max())
    tri_lo, tri_hi = occ_pos.min(axis=1), occ_pos.max(axis=1)
    reaches = ((tri_hi >= lo - slack) & (tri_lo <= hi + slack)).all(axis=1)
    return reaches, np.concatenate([lo, hi]).tobytes()


@dataclass
class PreparedView:
    """What a camera pass needs before the GPU, for one soup, camera and δ: the camera-space view,
    the masks of the triangles drawn into the G-buffer and of the occluders, the prisms' arrays
    (positions (k, 4, 3) float32: a quad's corners, or a triangle's with its last corner repeated;
    is_quad (k,) bool; two_sided (k,); object index (k,)), which boxes contain the eye, and the
    prism groups of the per-object compensation."""

    view: ViewGeometry
    drawn: np.ndarray
    occluders: np.ndarray
    occ_pos: np.ndarray
    occ_two: np.ndarray
    occ_obj: np.ndarray
    eye_inside: np.ndarray
    groups: list
    occ_quad: np.ndarray = None

    def __post_init__(self):
        if self.occ_quad is None:
            self.occ_quad = np.zeros(len(self.occ_pos), dtype=bool)

    @property
    def nbytes(self) -> int:
        arrays = [self.drawn, self.occluders, self.occ_pos, self.occ_two, self.occ_obj, self.eye_inside,
                  self.occ_quad]
        arrays += [getattr(self.view, f) for f in ("positions", "normals", "face_normals", "two_sided",
                                                   "casts", "receives", "object_index", "source_index")]
        return int(sum(a.nbytes for a in arrays) + sum(g.nbytes for g in self.groups))


_PREPARED: OrderedDict = OrderedDict()
_PREPARED_LOCK = threading.Lock()  # the viewport's worker thread prepares too


def _soup_digest(soup: TriangleSoup) -> bytes:
    """A digest of everything in the soup the camera pass reads: a re-extracted, unchanged scene
    gives the same digest (hashing is ~100× cheaper than preparing)."""
    h = hashlib.sha256()  # SHA extensions make it about twice as fast as blake2b here
    for array in (soup.positions, soup.normals, soup.valid, soup.casts, soup.receives,
                  soup.two_sided, soup.object_index):
        a = np.ascontiguousarray(array)
        h.update(str((a.dtype, a.shape)).encode())
        h.update(a.data)
    return h.digest()[:20]


def quad_prisms(soup: TriangleSoup, view: ViewGeometry, occluders: np.ndarray, digest: bytes):
    """The soup's coplanar pairs (``quads.soup_pairs``) with a triangle among the occluders, as
    quads of the view: (corners (q, 4, 3) float32, view rows (q,) of their first triangles, mask
    (n,) of the view rows they cover)."""
    pairs = quads.soup_pairs(soup, digest)
    row_of = np.full(len(soup), -1, np.int64)
    row_of[view.source_index] = np.arange(len(view.source_index))
    first, second = row_of[pairs.first], row_of[pairs.second]
    use = (first >= 0) & (second >= 0)
    use[use] = occluders[first[use]] | occluders[second[use]]
    used = quads.QuadPairs(pairs.first[use], pairs.second[use], pairs.edge[use], pairs.apex[use])
    corners = quads.quad_corners(view.positions, used, first[use], second[use])
    covered = np.zeros(len(view.positions), dtype=bool)
    covered[first[use]] = True
    covered[second[use]] = True
    return corners.astype(np.float32), first[use], covered


def prepare(soup: TriangleSoup, cam: CameraParams, settings: BakeSettings,
            frustum_culling: bool = True, reuse: bool = True,
            quad_pairs: bool = True) -> tuple[PreparedView, bool]:
    """The CPU side of a camera pass, and whether it was reused: the last PREPARED_KEEP results
    are kept by the soup's digest, the camera (its matrix, projection and frustum, not its pixel
    count, so a sparse pass's coarse and fine cameras share one) and δ, rule and compensation, so
    that bakes and frames of unchanged geometry from the same view skip it (the paper's "precompute
    volumes for static geometry"). quad_pairs: draw coplanar triangle pairs as one quad prism
    (``quads``; the exact rule only, the others are studies of the paper's triangles)."""
    key = None
    quad_pairs = quad_pairs and settings.rule == "exact"
    digest = _soup_digest(soup) if (reuse or quad_pairs) else None
    if reuse:
        frustum = camera_model.frustum_planes(cam) if frustum_culling else None
        key = (digest, np.asarray(cam.world_from_camera, np.float64).tobytes(),
               cam.projection, None if frustum is None else np.round(frustum, 12).tobytes(),
               float(settings.delta), settings.rule, settings.nodes, settings.compensation, quad_pairs)
        with _PREPARED_LOCK:
            if key in _PREPARED:
                _PREPARED.move_to_end(key)
                return _PREPARED[key], True
    # triangles hundreds of δ across, cut so that float32 holds them near the receivers (precision)
    cut = precision.cut_soup(soup, settings.delta, precision.from_camera(cam, settings.delta))
    if cut is not soup:
        soup, digest = cut, _soup_digest(cut)
    view = to_camera_space(soup, cam)
    if frustum_culling:
        drawn, occluders = cull_for_camera(view, cam, settings.delta)
    else:
        drawn, occluders = np.ones(len(view.positions), dtype=bool), view.casts.copy()
    reach = settings.delta * (1.0 + TOL.prism_margin)
    if quad_pairs:
        quad_pos, quad_rows, covered = quad_prisms(soup, view, occluders, digest)
    else:
        quad_pos, quad_rows, covered = np.zeros((0, 4, 3), np.float32), np.zeros(0, np.int64), None
    tri_pos, tri_two, tri_obj = occluder_arrays(
        view, occluders if covered is None else occluders & ~covered, settings)
    occ_pos = np.concatenate([tri_pos[:, [0, 1, 2, 2]], quad_pos]).astype(np.float32)
    occ_two = np.concatenate([tri_two, view.two_sided[quad_rows]])
    occ_obj = np.concatenate([tri_obj, view.object_index[quad_rows]])
    occ_quad = np.arange(len(occ_pos)) >= len(tri_pos)
    eye_inside = np.concatenate([prisms_containing_eye(tri_pos, reach, cam.projection, tri_two),
                                 prisms_containing_eye(quad_pos, reach, cam.projection,
                                                       view.two_sided[quad_rows])])
    if settings.compensation == "objects":
        order = np.argsort(occ_obj, kind="stable")
        groups = np.split(order, np.nonzero(np.diff(occ_obj[order]))[0] + 1) if len(order) else []
    else:
        groups = [np.arange(len(occ_pos))] if len(occ_pos) else []
    prepared = PreparedView(view, drawn, occluders, occ_pos, occ_two, occ_obj, eye_inside, groups, occ_quad)
    if key is not None and prepared.nbytes <= PREPARED_MAX_BYTES:
        with _PREPARED_LOCK:
            _PREPARED[key] = prepared
            while (len(_PREPARED) > PREPARED_KEEP
                   or sum(v.nbytes for v in _PREPARED.values()) > PREPARED_MAX_BYTES):
                _PREPARED.popitem(last=False)
    return prepared, False


def clear_prepared() -> None:
    """Forget every kept PreparedView and the soups' quad pairs (benchmarks time cold passes)."""
    with _PREPARED_LOCK:
        _PREPARED.clear()
    quads.clear_pairs()


class CameraPassRenderer:
    """GL programs and targets for camera passes; reuse one for many bakes of the same size."""

    def __init__(self, ctx=None, shader_dir: Path | None = None):
        """shader_dir: load the GLSL from there instead of shaders/ (benchmarks compare kernels)."""
        self.ctx = ctx or create_context()
        self.shader_dir = shader_dir
        self._programs: dict = {}
        self._box = self.ctx.buffer(BOX_INDICES.tobytes())
        self._kept_for = None  # the ViewGeometry whose buffers are kept
        self._kept: dict = {}
        self._kept_bytes = 0
        self._empty_vao = None
        self._edge_table = None
        self._gather = None
        # a framebuffer that outlives every pass: bound before a pass's own ones are released, as
        # moderngl rebinds the last used framebuffer and a deleted one is a GL error
        self._idle_fbo = self.ctx.framebuffer(color_attachments=[self.ctx.renderbuffer((1, 1))])

    @property
    def renderer(self) -> str:
        return renderer_string(self.ctx)

    @property
    def kept_bytes(self) -> int:
        return self._kept_bytes

    def release_kept(self) -> None:
        """Release the vertex buffers kept for the last view."""
        for buffer in self._kept.values():
            buffer.release()
        self._kept.clear()
        self._kept_bytes = 0
        self._kept_for = None

    def _vertex_buffer(self, view: ViewGeometry, key, make):
        """(buffer, kept): the vertex buffer ``make()`` (bytes) for this view, kept between passes
        while the same view (the same object: ``prepare`` returns the kept one for unchanged
        geometry and camera) is drawn and KEPT_GPU_MAX_BYTES allows; a buffer that is not kept is
        the caller's to release."""
        if view is not self._kept_for:
            self.release_kept()
            self._kept_for = view
        buffer = self._kept.get(key)
        if buffer is not None:
            return buffer, True
        data = make()
        buffer = self.ctx.buffer(data)
        if self._kept_bytes + len(data) > KEPT_GPU_MAX_BYTES:
            return buffer, False
        self._kept[key] = buffer
        self._kept_bytes += len(data)
        return buffer, True

    def _program(self, vertex: str, fragment: str, defines: dict | None = None):
        key = (vertex, fragment, tuple(sorted((defines or {}).items())))
        if key not in self._programs:
            # the union rule's prisms OR their masks with image atomics (GL 4.2)
            version = "#version 420 core" if (defines or {}).get("AOV_UNION") else "#version 410 core"
            self._programs[key] = self.ctx.program(
                vertex_shader=shader_source.load(vertex, defines, version, shader_dir=self.shader_dir),
                fragment_shader=shader_source.load(fragment, defines, version, shader_dir=self.shader_dir))
        return self._programs[key]

    def compile(self, settings: BakeSettings) -> None:
        """Build every program a camera pass with these settings may use (benchmarks time passes
        without shader compilation)."""
        self._program("gbuffer.vert", "gbuffer.frag")
        for quad in (False, True):
            for full in (False, True):
                self._program("prism.vert", "prism.frag", {**kernel_defines(settings), "AOV_QUAD": quad,
                                                           "AOV_FULL_BOXES": full,
                                                           "AOV_UNION": settings.compensation == "union"})
        self._resolve_program(settings)

    def _resolve_program(self, settings: BakeSettings):
        if settings.compensation == "union":
            return self._program("fullscreen.vert", "resolve.frag", {**kernel_defines(settings), "AOV_UNION": True})
        return self._program("fullscreen.vert", "resolve.frag", {"AOV_SIDES_MAX": settings.compensation == "objects"})

    def edge_table(self):
        """The union rule's edge table, made once per renderer."""
        if self._edge_table is None:
            self._edge_table = edge_table_texture(self.ctx)
        return self._edge_table

    def _union_by_gather(self, soup, cam, settings, pos, nrm, stats):
        """The union rule's pass without image atomics, a generator like ``steps``: every covered,
        receiving pixel of the G-buffer (pos, nrm (H, W, 4), rows top to bottom, camera space) is a
        receiver of the gather (world space, as the vertex and texture bakes' are), with the camera
        pass's rules (no inside test, no contact rule). Returns (H, W) accessibility."""
        from .gather import GatherRenderer, Occluders  # gather imports this module
        if self._gather is None:
            self._gather = GatherRenderer(self.ctx)
        live = (nrm[..., 3] > 0.5) & (pos[..., 3] > 0.5)
        world = camera_model.normalized_world_from_camera(cam)
        rot, eye = world[:3, :3], world[:3, 3]
        receivers = pos[live][:, :3].astype(np.float64) @ rot.T + eye
        normals = nrm[live][:, :3].astype(np.float64) @ rot.T
        steps = self._gather.steps(receivers, normals, Occluders.from_soup(soup, settings), settings,
                                   inside_test=False)
        while True:
            try:
                fraction, text = next(steps)
            except StopIteration as done:
                result = done.value
                break
            yield 0.05 + 0.9 * fraction, text
        stats["union_gather"] = {k: result.stats[k] for k in ("chunks", "draws", "pairs", "gpu_bytes_peak")}
        acc = np.ones(pos.shape[:2], dtype=np.float32)
        acc[live] = result.accessibility
        return acc

    @property
    def image_atomics(self) -> bool:
        """Whether this context has the image atomics of the union rule's camera pass."""
        return self.ctx.version_code >= UNION_ATOMICS_GL

    # -- stage 1 ---------------------------------------------------------------------------
    def render_gbuffer(self, view: ViewGeometry, drawn: np.ndarray, projection: np.ndarray,
                       size: tuple[int, int], keep: bool = True):
        """Rasterize the drawn triangles; returns (fbo, position tex, normal tex, depth tex).
        keep: leave their vertex buffers on the GPU with the view's (``_vertex_buffer``)."""
        ctx = self.ctx
        w, h = size
        pos_tex = ctx.texture((w, h), 4, dtype="f4")
        nrm_tex = ctx.texture((w, h), 4, dtype="f4")
        for t in (pos_tex, nrm_tex):
            t.filter = (ctx.NEAREST, ctx.NEAREST)
        depth = ctx.depth_texture((w, h))
        fbo = ctx.framebuffer(color_attachments=[pos_tex, nrm_tex], depth_attachment=depth)
        fbo.use()
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        all_idx = np.nonzero(drawn)[0]
        if len(all_idx):
            prog = self._program("gbuffer.vert", "gbuffer.frag")
            prog["projection"].write(projection.T.astype("f4").tobytes())
            ctx.disable(ctx.CULL_FACE | ctx.BLEND)
            ctx.enable(ctx.DEPTH_TEST)
            ctx.depth_func = "<"
        drawn_digest = hashlib.blake2b(np.packbits(drawn).tobytes(), digest_size=16).digest()
        for first in range(0, len(all_idx), GBUFFER_CHUNK):
            idx = all_idx[first:first + GBUFFER_CHUNK]

            def chunk_data():
                data = np.empty((len(idx), 3, 10), dtype=np.float32)
                data[:, :, 0:3] = view.positions[idx]
                data[:, :, 3:6] = view.normals[idx]
                data[:, :, 6:9] = view.face_normals[idx][:, None, :]
                data[:, :, 9] = view.receives[idx][:, None]
                return data.tobytes()

            if keep:
                vbo, kept = self._vertex_buffer(view, ("gbuffer", drawn_digest, GBUFFER_CHUNK, first), chunk_data)
            else:
                vbo, kept = ctx.buffer(chunk_data()), False
            vao = ctx.vertex_array(prog, [(vbo, "3f 3f 3f 1f", "in_position", "in_normal",
                                           "in_face_normal", "in_receives")])
            vao.render(ctx.TRIANGLES)
            vao.release()
            if not kept:
                vbo.release()
        return fbo, pos_tex, nrm_tex, depth

    # -- stage 2 ---------------------------------------------------------------------------
    def accumulate_volumes(self, target_fbo, pos_tex, nrm_tex, positions: np.ndarray,
                           two_sided: np.ndarray, projection: np.ndarray, settings: BakeSettings,
                           entry: bool = False, keep: tuple | None = None,
                           back_face_culling: bool = True, masks=None, mask_direct: bool = False) -> int:
        """Add the occlusion of triangles (positions (k, 3, 3) float32 camera space) or of convex
        planar quads ((k, 4, 3), ``quads``), two_sided (k,) bool, into target_fbo's first
        attachment. entry=False: the back faces of each prism
        that lie behind the receiver (depth ≥), right for any prism, the eye inside it included;
        entry=True: the front faces in front of the receiver (depth ≤), which also rejects the
        receivers in front of the prism, for prisms that do not contain the eye
        (``prisms_containing_eye``). Either way the kernel is exact outside the prism (it is 0).
        keep: (view, key) to keep the instance buffer with that view's (``_vertex_buffer``);
        back_face_culling=False: one-sided triangles' boxes reach behind them too (the benchmark's
        before); masks: (texture array, y0, view_to_world) of the union rule: the ray masks of the
        band of rows from y0, and the camera's (3, 3) rotation to world space, whose normal frames
        the rays (the sums' channels are then S and the masks' ray count B); mask_direct: test
        every ray for the masks instead of the edge table's candidates (the benchmark's before)."""
        if len(positions) == 0:
            return 0
        ctx = self.ctx
        corners = positions.shape[1]
        defines = {**kernel_defines(settings), "AOV_QUAD": corners == 4,
                   "AOV_FULL_BOXES": not back_face_culling, "AOV_UNION": masks is not None,
                   "AOV_MASK_DIRECT": masks is not None and mask_direct}
        prog = self._program("prism.vert", "prism.frag", defines)
        if masks is not None and prog.get("aov_edge_table", None) is not None:
            self.edge_table().use(4)
            prog["aov_edge_table"].value = 4
        if masks is not None:
            masks[0].bind_to_image(0, read=True, write=True)
            # a shader variant may leave some unused (and the compiler drops them)
            for name, value in (("union_masks", 0), ("mask_origin", (0, int(masks[1])))):
                if prog.get(name, None) is not None:
                    prog[name].value = value
            if prog.get("view_to_frame", None) is not None:
                prog["view_to_frame"].write(raymask.frame_matrix(masks[2]).T.astype("f4").tobytes())
        prog["projection"].write(projection.T.astype("f4").tobytes())
        prog["reach"].value = float(settings.delta * (1.0 + TOL.prism_margin))
        prog["inv_delta"].value = float(1.0 / settings.delta)
        prog["gbuffer_position"].value = 0
        prog["gbuffer_normal"].value = 1
        set_kernel_uniforms(prog, settings)
        def instances():
            inst = np.empty((len(positions), 3 * corners + 1), dtype=np.float32)
            inst[:, :-1] = positions.reshape(len(positions), -1)
            inst[:, -1] = two_sided
            return inst.tobytes()

        if keep is None:
            vbo, kept = ctx.buffer(instances()), False
        else:
            vbo, kept = self._vertex_buffer(keep[0], keep[1], instances)
        names = ("tri_a", "tri_b", "tri_c", "tri_d")[:corners]
        vao = ctx.vertex_array(prog, [(vbo, "3f " * corners + "1f/i", *names, "tri_two_sided")],
                               index_buffer=self._box, index_element_size=4)
        pos_tex.use(0)
        nrm_tex.use(1)
        target_fbo.use()
        ctx.enable(ctx.DEPTH_TEST | ctx.CULL_FACE | ctx.BLEND)
        ctx.enable_direct(0x864F)  # GL_DEPTH_CLAMP: exit faces beyond the far plane still count
        ctx.front_face = "ccw"
        ctx.cull_face = "back" if entry else "front"
        ctx.depth_func = "<=" if entry else ">="
        ctx.blend_func = ctx.ONE, ctx.ONE
        ctx.blend_equation = ctx.FUNC_ADD
        vao.render(ctx.TRIANGLES, vertices=len(BOX_INDICES), instances=len(positions))
        ctx.disable_direct(0x864F)
        ctx.disable(ctx.CULL_FACE | ctx.BLEND)
        vao.release()
        if not kept:
            vbo.release()
        return len(positions)

    # -- stage 3 ---------------------------------------------------------------------------
    def _fullscreen(self, prog, fbo):
        if self._empty_vao is None or self._empty_vao.program is not prog:
            self._empty_vao = self.ctx.vertex_array(prog, [])
        fbo.use()
        self._empty_vao.render(self.ctx.TRIANGLES, vertices=3)

    def render(self, soup: TriangleSoup, cam: CameraParams, settings: BakeSettings,
               progress=None, **options) -> CameraResult:
        """The whole camera pass, blocking; ``progress(fraction, text)`` is called between steps;
        options go to ``steps``."""
        steps = self.steps(soup, cam, settings, **options)
        while True:
            try:
                fraction, text = next(steps)
            except StopIteration as done:
                return done.value
            if progress:
                progress(fraction, text)

    def steps(self, soup: TriangleSoup, cam: CameraParams, settings: BakeSettings,
              chunk: int = PRISM_CHUNK, entry_faces: bool = True, frustum_culling: bool = True,
              reuse: bool = True, quad_pairs: bool = True, keep_buffers: bool = True,
              back_face_culling: bool = True, receiver_culling: bool = RECEIVER_CULLING,
              mask_direct: bool = False, union_path: str | None = None):
        """The camera pass as a generator: yields (fraction, text) after each bounded piece of GPU
        work, returns the CameraResult. A modal operator advances it from a timer; closing it
        early (cancel) releases every GL object it made and leaves nothing behind.
        entry_faces=False draws every prism by its exit faces (the slower reference path);
        frustum_culling=False draws every triangle and prism (the benchmark's before/after);
        reuse=False prepares the view even if an identical one is kept (``prepare``);
        quad_pairs=False draws every triangle as its own prism; keep_buffers=False uploads the
        prisms' instances for this pass only (else they stay on the GPU with the view's, see
        ``_vertex_buffer``; a cancel keeps only complete ones); back_face_culling=False draws
        one-sided triangles' boxes on both sides of their plane; receiver_culling draws only the
        prisms within reach of the visible receivers' bounds (``prisms_reaching_receivers``);
        mask_direct: the union rule tests every ray (no edge table; the same bits, slower);
        union_path: how the union rule runs, 'atomics' (the masks ORed by image atomics, GL 4.2) or
        'gather' (the G-buffer's receivers through the gather); None: atomics where the context
        has them (``image_atomics``)."""
        w, h = check_resolution(cam.width, cam.height)
        ctx = self.ctx
        stats: dict = {}
        t0 = time.perf_counter()
        used = for_extent(settings, extent_of(soup.positions[soup.valid]))
        if used != settings:
            stats["settings_used"] = {"delta": used.delta, "falloff": used.falloff}
            settings = used
        prepared, reused = prepare(soup, cam, settings, frustum_culling, reuse, quad_pairs)
        view, drawn = prepared.view, prepared.drawn
        occ_pos, occ_two, groups = prepared.occ_pos, prepared.occ_two, prepared.groups
        eye_inside, occ_quad = prepared.eye_inside, prepared.occ_quad
        projection = camera_model.projection_matrix(cam)
        stats["prepared_reused"] = reused
        stats["triangles"] = int(len(soup))
        stats["triangles_valid"] = int(soup.valid.sum())
        stats["triangles_drawn"] = int(drawn.sum())
        stats["prisms"] = int(len(occ_pos))
        stats["quad_prisms"] = int(occ_quad.sum())
        if not entry_faces:
            eye_inside = np.ones(len(occ_pos), dtype=bool)
        elif not back_face_culling:
            reach = settings.delta * (1.0 + TOL.prism_margin)
            eye_inside = np.where(occ_quad, prisms_containing_eye(occ_pos, reach, cam.projection),
                                  prisms_containing_eye(occ_pos[:, :3], reach, cam.projection))
        stats["prisms_around_eye"] = int(prepared.eye_inside.sum())
        # peak GPU memory: the pass's textures, the largest vertex buffer of the G-buffer (120 bytes
        # a triangle) or of the prisms (40 bytes a triangle instance, 52 a quad), and the index buffer
        stats["gpu_bytes"] = int(w * h * BYTES_PER_PIXEL + max(
            120 * min(int(drawn.sum()), GBUFFER_CHUNK), 52 * min(len(occ_pos), chunk)))
        stats["groups"] = len(groups)
        t1 = time.perf_counter()
        stats["seconds_prepare"] = t1 - t0
        yield 0.02, "G-buffer"

        made = []
        try:
            gfbo, pos_tex, nrm_tex, depth = self.render_gbuffer(view, drawn, projection, (w, h),
                                                                keep=keep_buffers)
            made += [gfbo, pos_tex, nrm_tex, depth]
            ctx.finish()
            pos = None
            reaches = np.ones(len(occ_pos), dtype=bool)
            bounds = None
            if receiver_culling:
                # the G-buffer's positions are read here instead of after the volumes
                pos = np.frombuffer(pos_tex.read(), dtype=np.float32).reshape(h, w, 4)[::-1]
                reaches, bounds = prisms_reaching_receivers(occ_pos, pos, settings)
            stats["prisms_reaching_receivers"] = int(reaches.sum())
            t2 = time.perf_counter()
            stats["seconds_gbuffer"] = t2 - t1
            union = settings.compensation == "union"
            path = union_path or ("atomics" if self.image_atomics else "gather")
            if union:
                stats["union_path"] = path
            if union and path == "gather":
                # no image atomics (GL 4.1, macOS): the G-buffer's receivers go through the gather,
                # which ORs each receiver's masks in its own registers
                if pos is None:
                    pos = np.frombuffer(pos_tex.read(), dtype=np.float32).reshape(h, w, 4)[::-1]
                nrm = np.frombuffer(nrm_tex.read(), dtype=np.float32).reshape(h, w, 4)[::-1]
                acc = yield from self._union_by_gather(soup, cam, settings, pos, nrm, stats)
                t3 = time.perf_counter()
                stats["seconds_volumes"] = t3 - t2
            else:
                # accessibility starts at 1; each occluder group multiplies it by 1 − min(1, its sum)
                acc_tex = ctx.texture((w, h), 1, dtype="f4")
                acc_fbo = ctx.framebuffer(color_attachments=[acc_tex])
                sum_tex = ctx.texture((w, h), 2, dtype="f4")
                sum_fbo = ctx.framebuffer(color_attachments=[sum_tex], depth_attachment=depth)
                made += [acc_fbo, acc_tex, sum_fbo, sum_tex]
                sum_fbo.depth_mask = False  # the G-buffer's depth is read, never cleared or written
                acc_fbo.clear(1.0, 1.0, 1.0, 1.0)
                resolve = self._resolve_program(settings)
                resolve["occlusion_sum"].value = 2
                union = settings.compensation == "union"
                masks = None
                to_world = camera_model.normalized_world_from_camera(cam)[:3, :3]
                bands = union_bands(w, h) if union else [(0, h)]
                if union:
                    band_rows = bands[0][1] - bands[0][0]
                    masks = ctx.texture_array((w, band_rows, raymask.WORDS), 1, dtype="u4")
                    masks.filter = (ctx.NEAREST, ctx.NEAREST)
                    made.append(masks)
                    resolve["union_masks"].value = 3
                    stats["union_bands"] = len(bands)
                    stats["union_mask_bytes"] = w * band_rows * raymask.WORDS * 4
                    stats["gpu_bytes"] += stats["union_mask_bytes"]
                total = max(1, len(occ_pos)) * len(bands)
                done = 0
                yield 0.05, "occlusion volumes"
                for y0, y1 in bands:
                    scissor = (0, y0, w, y1 - y0) if union else None
                    sum_fbo.scissor = acc_fbo.scissor = scissor
                    if union:
                        masks.write(bytes(w * (y1 - y0) * raymask.WORDS * 4), viewport=(0, 0, 0, w, y1 - y0,
                                                                                        raymask.WORDS))
                        resolve["mask_origin"].value = (0, y0)
                    for group_number, group in enumerate(groups):
                        sum_fbo.use()
                        sum_fbo.clear(0.0, 0.0, 0.0, 0.0, viewport=scissor)
                        for first in range(0, len(group), chunk):
                            part = group[first:first + chunk]
                            done += len(part)
                            part = part[reaches[part]]
                            for entry in (True, False):
                                for quad in (False, True):
                                    drawn_part = part[(eye_inside[part] != entry) & (occ_quad[part] == quad)]
                                    corners = occ_pos[drawn_part] if quad else occ_pos[drawn_part, :3]
                                    key = ("prisms", chunk, entry_faces, back_face_culling, bounds,
                                           group_number, first, entry, quad)
                                    self.accumulate_volumes(sum_fbo, pos_tex, nrm_tex, corners,
                                                            occ_two[drawn_part], projection, settings, entry,
                                                            keep=(view, key) if keep_buffers else None,
                                                            back_face_culling=back_face_culling,
                                                            masks=None if masks is None else (masks, y0, to_world),
                                                            mask_direct=mask_direct)
                            if len(group) > chunk:
                                # finish here, not at the readback, so that a cancel between steps is
                                # noticed within one chunk's GPU time
                                ctx.finish()
                                yield 0.05 + 0.9 * done / total, f"occlusion volumes {done}/{total}"
                        if union:
                            ctx.memory_barrier()  # the masks' atomics before the resolve reads them
                            masks.use(3)
                        sum_tex.use(2)
                        ctx.disable(ctx.DEPTH_TEST)
                        ctx.enable(ctx.BLEND)
                        ctx.blend_func = ctx.ZERO, ctx.SRC_COLOR
                        self._fullscreen(resolve, acc_fbo)
                        ctx.disable(ctx.BLEND)
                        if len(group) <= chunk:
                            yield 0.05 + 0.9 * done / total, f"occlusion volumes {done}/{total}"
                sum_fbo.scissor = acc_fbo.scissor = None
                ctx.finish()
                t3 = time.perf_counter()
                stats["seconds_volumes"] = t3 - t2
                acc = np.frombuffer(acc_tex.read(), dtype=np.float32).reshape(h, w)[::-1]
                if pos is None:
                    pos = np.frombuffer(pos_tex.read(), dtype=np.float32).reshape(h, w, 4)[::-1]
                nrm = np.frombuffer(nrm_tex.read(), dtype=np.float32).reshape(h, w, 4)[::-1]
        finally:
            self._idle_fbo.use()
            for obj in made:
                obj.release()
        check_errors(ctx, "after the camera pass")
        coverage = nrm[:, :, 3] > 0.5
        accessibility = np.where(coverage, np.nan_to_num(acc, nan=1.0), 1.0).clip(0.0, 1.0).astype(np.float32)
        stats["seconds_readback"] = time.perf_counter() - t3
        stats["gpu_bytes_kept"] = self._kept_bytes
        stats["pixels"] = w * h
        return CameraResult(accessibility, coverage, np.ascontiguousarray(pos[:, :, :3]),
                            np.ascontiguousarray(nrm[:, :, :3]), stats)
