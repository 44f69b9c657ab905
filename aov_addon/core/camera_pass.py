"""The camera accessibility pass: G-buffer, then occlusion volumes, then compensation.

bpy cannot be imported here. Pipeline (each stage testable alone):
extract (blender/) → ``prepared_view.prepare`` (camera space, culling, ``prisms``) →
``render_gbuffer`` → ``accumulate_volumes`` → resolve → image rows top to bottom.
"""
from __future__ import annotations

import contextlib
import itertools
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from . import camera as camera_model
from . import raymask, shader_source
from .digest import digest
from .gather import GatherRenderer
from .gather_plan import Occluders
from .gl_context import check_errors
from .gl_renderer import GLRenderer
from .kernel_program import (alpha_defines, alpha_textures, kernel_defines, resolve_defines, set_alpha_units,
                             set_kernel_uniforms)
from .pass_options import FACE_CHOICE_PIXELS, PRISM_CHUNK, PassOptions, prisms_per_draw
from .prepared_view import PreparedView, prepare
from .prisms import (BOX_STRIP, box_reaches, prism_reach, prisms_containing_eye, prisms_reaching_receivers,
                     prisms_seen_through)
from .settings import BakeSettings, check_resolution, extent_of, for_extent
from .soup import CameraParams, TriangleSoup
from .steps import drive, rescaled
from .view import ViewGeometry, depth_projection

__all__ = ["CameraPassRenderer", "CameraResult", "read_rows", "union_bands", "PRISM_CHUNK"]

# G-buffer triangles per draw call (120 bytes each): the vertex buffer stays under 32 MB however
# many triangles the scene has
GBUFFER_CHUNK = 262144
# bytes of GPU memory per pixel: G-buffer position and normal (RGBA32F), depth (32 bit),
# accessibility (R32F), front/back sums and twin cover (RGBA32F)
BYTES_PER_PIXEL = 16 + 16 + 4 + 4 + 16
# GPU memory the renderer may keep in vertex buffers for the view it drew last (G-buffer triangle
# chunks, prism instances): a bake or frame that reuses the prepared view uploads nothing
KEPT_GPU_MAX_BYTES = 256 << 20
# the union rule's ray masks (raymask.WORDS words of 4 bytes a pixel) are drawn in bands of rows
# that hold at most this many bytes: its GPU memory stays bounded at any resolution
UNION_MASK_MAX_BYTES = 128 << 20
# GL version of the image atomics the union rule's camera pass ORs its masks with (GL 4.2); below
# it (macOS's 4.1) the union camera pass runs its G-buffer's receivers through the gather
UNION_ATOMICS_GL = 420


@dataclass
class CameraResult:
    """accessibility : (H, W) float32 in [0, 1], rows top to bottom; coverage : (H, W) bool;
    position, normal : (H, W, 3) float32 camera-space G-buffer (rows top to bottom);
    stats : timings (seconds) and counts; unblocked : (H, W, 3) float64 world-space
    ``raymask.mean_unblocked`` of each pixel's union mask (``PassOptions.bent``; else None);
    face_behind : (H, W) bool, the shading normal points behind the face the pixel lies on (the
    side its twins are told by, ``gather.plane_cover``)."""

    accessibility: np.ndarray
    coverage: np.ndarray
    position: np.ndarray
    normal: np.ndarray
    stats: dict = field(default_factory=dict)
    unblocked: np.ndarray | None = None
    face_behind: np.ndarray | None = None


def union_bands(width: int, height: int, max_bytes: int | None = None) -> list:
    """[(y0, y1)] bands of rows (GL order) whose ray masks fit in max_bytes each (default
    UNION_MASK_MAX_BYTES)."""
    budget = UNION_MASK_MAX_BYTES if max_bytes is None else max_bytes
    rows = max(1, min(height, budget // (4 * raymask.WORDS * width)))
    return [(y, min(height, y + rows)) for y in range(0, height, rows)]


def read_rows(tex, width: int, height: int, components: int = 4) -> np.ndarray:
    """A float32 texture's texels as (H, W, components) rows top to bottom ((H, W) for one)."""
    shape = (height, width) if components == 1 else (height, width, components)
    return np.frombuffer(tex.read(), dtype=np.float32).reshape(shape)[::-1]


@dataclass
class _Pass:
    """What one camera pass draws with: its settings (δ as used), options, camera and its projection
    matrix, size (W, H), the prepared view, which prisms are drawn by their exit faces, the stats it
    fills in and the prisms of a draw call (``prisms_per_draw``)."""

    settings: BakeSettings
    options: PassOptions
    cam: CameraParams
    projection: np.ndarray
    size: tuple
    prepared: PreparedView
    exit_faces: np.ndarray  # (k,) bool: each prism drawn by its exit faces (else by its entry faces)
    stats: dict
    masks: np.ndarray | None = None   # (H, W, words) uint32 rows in GL order (``PassOptions.bent``)
    unblocked: np.ndarray | None = None  # (H, W, 3) the gather route's ``CameraResult.unblocked``
    draw_class: np.ndarray | None = None  # (k,) int8 each prism's program and faces (_draw_classes)
    chunk: int = PRISM_CHUNK


def _draw_classes(run: _Pass) -> np.ndarray:
    """(k,) int8 per prism: 8 · drawn by its entry faces + 4 · quad + 2 · plain program (with levels
    of detail, the prisms of whole shells [0, 1]) + its object's own falloff (that falloff's program)."""
    prisms = run.prepared.prisms
    whole = np.ones(len(prisms), dtype=bool) if prisms.shell is None else \
        (prisms.shell[:, 0] == 0.0) & (prisms.shell[:, 1] == 1.0)
    own = np.zeros(len(prisms), dtype=bool) if prisms.step is None else \
        prisms.step != (run.settings.falloff == "step")
    return (8 * ~run.exit_faces + 4 * prisms.is_quad + 2 * whole + own).astype(np.int8)


class CameraPassRenderer(GLRenderer):
    """GL programs and targets for camera passes; reuse one for many bakes of the same size."""

    def __init__(self, ctx=None, shader_dir: Path | None = None):
        """shader_dir: load the GLSL from there instead of shaders/ (benchmarks compare kernels)."""
        super().__init__(ctx)
        self.shader_dir = shader_dir
        self._programs: dict = {}
        self._box = self.ctx.buffer(BOX_STRIP.tobytes())
        self._kept_for = None  # the ViewGeometry whose buffers are kept
        self._kept: dict = {}
        self._kept_bytes = 0
        self._empty_vao = None
        self._gather = None

    # -- programs and GPU memory ------------------------------------------------------------
    @property
    def box_indices(self):
        """The index buffer of a prism's box, a triangle strip (``prisms.BOX_STRIP``)."""
        return self._box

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

    def program(self, vertex: str, fragment: str, defines: dict | None = None):
        """The program of shaders/<vertex> and shaders/<fragment> with ``defines``, compiled once."""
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
        self.program("gbuffer.vert", "gbuffer.frag")
        for quad in (False, True):
            for full in (False, True):
                self.program("prism.vert", "prism.frag", {**kernel_defines(settings), "AOV_QUAD": quad,
                                                          "AOV_FULL_BOXES": full,
                                                          "AOV_UNION": settings.compensation == "union"})
        self._resolve_program(settings)

    def _resolve_program(self, settings: BakeSettings, mixed: bool = False):
        """The resolve; mixed: occluders of both falloffs (an object's own falloff)."""
        return self.program("fullscreen.vert", "resolve.frag", resolve_defines(settings, mixed))

    def draw_fullscreen(self, prog, fbo) -> None:
        """One full-screen triangle of ``prog`` (shaders/fullscreen.vert) into ``fbo``."""
        if self._empty_vao is None or self._empty_vao.program is not prog:
            self._empty_vao = self.ctx.vertex_array(prog, [])
        fbo.use()
        self._empty_vao.render(self.ctx.TRIANGLES, vertices=3)

    @property
    def image_atomics(self) -> bool:
        """Whether this context has the image atomics of the union rule's camera pass."""
        return self.ctx.version_code >= UNION_ATOMICS_GL

    # -- the pass ------------------------------------------------------------------------------
    def render(self, soup: TriangleSoup, cam: CameraParams, settings: BakeSettings,
               options: PassOptions = PassOptions(), progress=None) -> CameraResult:
        """The whole camera pass (``steps``), blocking; ``progress(fraction, text)`` is called
        between steps."""
        return drive(self.steps(soup, cam, settings, options), progress)

    def steps(self, soup: TriangleSoup, cam: CameraParams, settings: BakeSettings,
              options: PassOptions = PassOptions()):
        """The camera pass as a generator: yields (fraction, text) after each bounded piece of GPU
        work, returns the CameraResult. A modal operator advances it from a timer; closing it
        early (cancel) releases every GL object it made and leaves nothing behind. ``options``:
        how it runs (``PassOptions``)."""
        t0 = time.perf_counter()
        run = self._begin(soup, cam, settings, options)
        t1 = time.perf_counter()
        run.stats["seconds_prepare"] = t1 - t0
        yield 0.02, "G-buffer"
        w, h = run.size
        made = []
        try:
            gbuffer = self.render_gbuffer(run.prepared.view, run.prepared.drawn, run.projection, run.size,
                                          keep=options.keep_buffers)
            made += gbuffer
            _, pos_tex, nrm_tex, _ = gbuffer
            self.ctx.finish()
            pos = None
            reaches = np.ones(len(run.prepared.prisms), dtype=bool)
            bounds = None
            if options.receiver_culling:
                # the G-buffer's positions are read here instead of after the volumes
                pos = read_rows(pos_tex, w, h)
                reaches, bounds = prisms_reaching_receivers(run.prepared.prisms.positions, pos, run.settings)
            run.stats["prisms_reaching_receivers"] = int(reaches.sum())
            route = self._union_path(run)
            if route != "gather" and self._chooses_faces(run):
                pos = read_rows(pos_tex, w, h) if pos is None else pos
                self._choose_faces(run, pos)
            t2 = time.perf_counter()
            run.stats["seconds_gbuffer"] = t2 - t1
            if route == "gather":
                # no image atomics (GL 4.1, macOS): the G-buffer's receivers go through the gather,
                # which ORs each receiver's masks in its own registers
                pos = read_rows(pos_tex, w, h) if pos is None else pos
                nrm = read_rows(nrm_tex, w, h)
                acc = yield from self._union_by_gather(soup, run, pos, nrm)
                t3 = time.perf_counter()
            else:
                acc_tex = yield from self._volumes(run, gbuffer, reaches, bounds, made)
                t3 = time.perf_counter()  # the readback is timed apart
                acc = read_rows(acc_tex, w, h, 1)
                pos = read_rows(pos_tex, w, h) if pos is None else pos
                nrm = read_rows(nrm_tex, w, h)
            run.stats["seconds_volumes"] = t3 - t2
        finally:
            self.release(made)
        return self._result(run, acc, pos, nrm, t3)

    def _begin(self, soup: TriangleSoup, cam: CameraParams, settings: BakeSettings,
               options: PassOptions) -> _Pass:
        """Stage 0: δ as used for the scene's extent, the prepared view and its stats."""
        size = check_resolution(cam.width, cam.height)
        if options.bent and settings.compensation != "union":
            raise ValueError("bent normals come from the union rule's ray masks")
        stats: dict = {}
        used = for_extent(settings, extent_of(soup.valid_positions))
        if used != settings:
            stats["settings_used"] = {"delta": used.delta, "falloff": used.falloff}
            # a δ beyond the scene reaches everything: levels of detail would gain nothing
            settings = replace(used, lod=False)
        prepared, reused = prepare(soup, cam, settings, options)
        prisms = prepared.prisms
        stats["prepared_reused"] = reused
        stats["triangles"] = int(len(soup))
        stats["triangles_valid"] = int(soup.valid.sum())
        stats["triangles_drawn"] = int(prepared.drawn.sum())
        stats["prisms"] = int(len(prisms))
        stats["quad_prisms"] = int(prisms.is_quad.sum())
        eye_inside = prisms.eye_inside
        if not options.entry_faces:
            eye_inside = np.ones(len(prisms), dtype=bool)
        elif not options.back_face_culling:
            # the full boxes reach behind one-sided triangles too: more of them hold the eye
            reach = prism_reach(settings)
            eye_inside = np.where(prisms.is_quad, prisms_containing_eye(prisms.positions, reach, cam.projection),
                                  prisms_containing_eye(prisms.positions[:, :3], reach, cam.projection))
        stats["prisms_around_eye"] = int(prisms.eye_inside.sum())
        chunk = prisms_per_draw(size[0] * size[1], options.chunk)
        stats["prisms_per_draw"] = chunk
        # peak GPU memory: the pass's textures, the largest vertex buffer of the G-buffer (120 bytes
        # a triangle) or of the prisms (40 bytes a triangle instance, 52 a quad), and the index buffer
        stats["gpu_bytes"] = int(size[0] * size[1] * BYTES_PER_PIXEL + max(
            120 * min(int(prepared.drawn.sum()), GBUFFER_CHUNK), 52 * min(len(prisms), chunk)))
        stats["groups"] = len(prisms.groups)
        if prisms.shell is not None:
            whole = (prisms.shell[:, 0] == 0.0) & (prisms.shell[:, 1] == 1.0)
            stats["lod"] = {"prisms_whole": int(whole.sum()),
                            "prisms_exact_nearer": int((~whole & (prisms.shell[:, 0] == 0.0)).sum()),
                            "prisms_levels": int((prisms.shell[:, 0] > 0.0).sum())}
        return _Pass(settings, options, cam, depth_projection(cam, *prepared.depth), size, prepared,
                     eye_inside, stats, chunk=chunk)

    @staticmethod
    def _chooses_faces(run: _Pass) -> bool:
        """Whether the pass picks each prism's faces from its G-buffer (``PassOptions.face_choice``):
        where its prisms cover enough pixels each for the choice to pay for its CPU time."""
        w, h = run.size
        prisms = len(run.prepared.prisms)
        return (run.options.face_choice and run.options.entry_faces and prisms > 0
                and w * h >= FACE_CHOICE_PIXELS * prisms)

    @staticmethod
    def _choose_faces(run: _Pass, pos: np.ndarray) -> None:
        """Draw by their exit faces the prisms whose G-buffer receivers lie behind them more often
        than in front (``prisms_seen_through``; pos (H, W, 4) rows top to bottom)."""
        t = time.perf_counter()
        prisms, options = run.prepared.prisms, run.options
        reaches = box_reaches(run.settings, len(prisms), prisms.shell, prisms.scale)
        # the boxes as drawn: without the back-face cull, every box reaches behind its plane
        two_sided = prisms.two_sided | (not options.back_face_culling)
        seen = prisms_seen_through(prisms, reaches, two_sided, run.projection, pos)
        run.exit_faces = run.exit_faces | seen
        run.draw_class = None
        run.stats["prisms_exit_faces"] = int(run.exit_faces.sum())
        run.stats["seconds_face_choice"] = time.perf_counter() - t

    def _union_path(self, run: _Pass) -> str | None:
        """'atomics' or 'gather' for the union rule (recorded in the stats), None for the others."""
        if run.settings.compensation != "union":
            return None
        path = run.options.union_path or ("atomics" if self.image_atomics else "gather")
        run.stats["union_path"] = path
        return path

    def _result(self, run: _Pass, acc, pos, nrm, t3: float) -> CameraResult:
        """Stage 3, after the readback: uncovered pixels 1, every value clamped to [0, 1]."""
        check_errors(self.ctx, "after the camera pass")
        coverage = nrm[:, :, 3] > 0.5
        accessibility = np.where(coverage, np.nan_to_num(acc, nan=1.0), 1.0).clip(0.0, 1.0).astype(np.float32)
        run.stats["seconds_readback"] = time.perf_counter() - t3
        run.stats["gpu_bytes_kept"] = self._kept_bytes
        run.stats["pixels"] = run.size[0] * run.size[1]
        return CameraResult(accessibility, coverage, np.ascontiguousarray(pos[:, :, :3]),
                            np.ascontiguousarray(nrm[:, :, :3]), run.stats, self._unblocked(run, nrm),
                            coverage & (nrm[:, :, 3] > 1.5))

    def _unblocked(self, run: _Pass, nrm: np.ndarray):
        """(H, W, 3) world ``raymask.mean_unblocked`` of the atomics route's masks (rows top to
        bottom; pixels without a receiver: their normal), or what the gather route left, or None."""
        if not run.options.bent or run.masks is None:  # the gather route filled it in already
            return run.unblocked
        rot = camera_model.normalized_world_from_camera(run.cam)[:3, :3]
        masks = run.masks[::-1].reshape(-1, raymask.WORDS)
        n = nrm[:, :, :3].reshape(-1, 3).astype(np.float64)
        length = np.linalg.norm(n, axis=1)
        live = length > 0.5
        out = np.zeros_like(n)
        out[live] = raymask.mean_unblocked(masks[live], n[live] / length[live, None], rot) @ rot.T
        out[~live] = n[~live] @ rot.T
        return out.reshape(nrm.shape[:2] + (3,))

    def _union_by_gather(self, soup: TriangleSoup, run: _Pass, pos, nrm):
        """The union rule's pass without image atomics, a generator like ``steps``: every covered,
        receiving pixel of the G-buffer (pos, nrm (H, W, 4), rows top to bottom, camera space) is a
        receiver of the gather (world space, as the vertex and texture bakes' are), with the camera
        pass's rules (no inside test, no contact rule). Returns (H, W) accessibility."""
        if self._gather is None:
            self._gather = GatherRenderer(self.ctx)
        live = (nrm[..., 3] > 0.5) & (pos[..., 3] > 0.5)
        world = camera_model.normalized_world_from_camera(run.cam)
        rot, eye = world[:3, :3], world[:3, 3]
        receivers = pos[live][:, :3].astype(np.float64) @ rot.T + eye
        normals = nrm[live][:, :3].astype(np.float64) @ rot.T
        # the side of its face the G-buffer saw (normal.w 2: behind), which its twins are told by
        faces = np.where(nrm[live][:, 3:4] > 1.5, -normals, normals)
        steps = self._gather.steps(receivers, normals, Occluders.from_soup(soup, run.settings), run.settings,
                                   inside_test=False, eye=eye, bent=run.options.bent, receiver_face=faces)
        result = yield from rescaled(steps, 0.05, 0.95)
        run.stats["union_gather"] = {k: result.stats[k] for k in ("chunks", "draws", "pairs", "gpu_bytes_peak")}
        acc = np.ones(pos.shape[:2], dtype=np.float32)
        acc[live] = result.accessibility
        if run.options.bent:
            unblocked = nrm[:, :, :3].astype(np.float64) @ rot.T
            unblocked[live] = result.unblocked
            run.unblocked = unblocked
        return acc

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
        alpha = view.alpha
        made = [] if alpha is None else alpha_textures(ctx, alpha[2], alpha[3])
        if len(all_idx):
            prog = self.program("gbuffer.vert", "gbuffer.frag", None if alpha is None else alpha_defines())
            if alpha is not None:
                set_alpha_units(prog)
            prog["projection"].write(projection.T.astype("f4").tobytes())
            ctx.disable(ctx.CULL_FACE | ctx.BLEND)
            ctx.enable(ctx.DEPTH_TEST)
            ctx.depth_func = "<"
        drawn_key = digest(np.packbits(drawn))
        for first in range(0, len(all_idx), GBUFFER_CHUNK):
            idx = all_idx[first:first + GBUFFER_CHUNK]

            def chunk_data():
                data = np.empty((len(idx), 3, 10 if alpha is None else 13), dtype=np.float32)
                data[:, :, 0:3] = view.positions[idx]
                data[:, :, 3:6] = view.normals[idx]
                data[:, :, 6:9] = view.face_normals[idx][:, None, :]
                data[:, :, 9] = view.receives[idx][:, None]
                if alpha is not None:
                    data[:, :, 10:12] = alpha[0][idx]
                    data[:, :, 12] = alpha[1][idx][:, None]
                return data.tobytes()

            if keep:
                vbo, kept = self._vertex_buffer(view, ("gbuffer", drawn_key, GBUFFER_CHUNK, first), chunk_data)
            else:
                vbo, kept = ctx.buffer(chunk_data()), False
            vao = ctx.vertex_array(prog, [(vbo, "3f 3f 3f 1f", "in_position", "in_normal", "in_face_normal",
                                           "in_receives") if alpha is None else
                                          (vbo, "3f 3f 3f 1f 2f 1f", "in_position", "in_normal", "in_face_normal",
                                           "in_receives", "in_uv", "in_alpha")])
            vao.render(ctx.TRIANGLES)
            vao.release()
            if not kept:
                vbo.release()
        self.release(made)
        fbo.use()
        return fbo, pos_tex, nrm_tex, depth

    # -- stage 2 ---------------------------------------------------------------------------
    def _volumes(self, run: _Pass, gbuffer, reaches: np.ndarray, bounds, made: list):
        """Stage 2 as a generator: each compensation group's prisms summed, then multiplied into the
        accessibility by the resolve (the union rule: band by band of rows, ``union_bands``).
        reaches (k,) bool: the prisms to draw; bounds: the receivers' bounds they were culled by
        (part of the kept buffers' keys). Returns the accessibility texture (in ``made``)."""
        ctx = self.ctx
        w, h = run.size
        prisms = run.prepared.prisms
        # accessibility starts at 1; each occluder group multiplies it by 1 − min(1, its sum)
        acc_tex = ctx.texture((w, h), 1, dtype="f4")
        acc_fbo = ctx.framebuffer(color_attachments=[acc_tex])
        sum_tex = ctx.texture((w, h), 4, dtype="f4")   # front, back (union: S, B), twin cover
        sum_fbo = ctx.framebuffer(color_attachments=[sum_tex], depth_attachment=gbuffer[3])
        made += [acc_fbo, acc_tex, sum_fbo, sum_tex]
        sum_fbo.depth_mask = False  # the G-buffer's depth is read, never cleared or written
        acc_fbo.clear(1.0, 1.0, 1.0, 1.0)
        resolve = self._resolve_program(run.settings, prisms.step is not None)
        resolve["occlusion_sum"].value = 2
        union = run.settings.compensation == "union"
        bands = union_bands(w, h) if union else [(0, h)]
        masks = self._union_masks(run, bands, resolve, made) if union else None
        if prisms.alpha_row is not None:
            made += alpha_textures(ctx, prisms.alpha_records, prisms.alpha_table)
        to_world = camera_model.normalized_world_from_camera(run.cam)[:3, :3]
        chunk = run.chunk
        total = max(1, len(prisms)) * len(bands)
        done = 0
        yield 0.05, "occlusion volumes"
        for y0, y1 in bands:
            scissor = (0, y0, w, y1 - y0) if union else None
            sum_fbo.scissor = acc_fbo.scissor = scissor
            if union:
                masks.write(bytes(w * (y1 - y0) * raymask.WORDS * 4), viewport=(0, 0, 0, w, y1 - y0,
                                                                                raymask.WORDS))
                resolve["mask_origin"].value = (0, y0)
            for group_number, group in enumerate(prisms.groups):
                sum_fbo.use()
                sum_fbo.clear(0.0, 0.0, 0.0, 0.0, viewport=scissor)
                for first in range(0, len(group), chunk):
                    part = group[first:first + chunk]
                    done += len(part)
                    self._draw_prisms(run, sum_fbo, gbuffer, part[reaches[part]],
                                      (bounds, group_number, first), None if masks is None else (masks, y0, to_world))
                    if len(group) > chunk:
                        # finish here, not at the readback, so that a cancel between steps is
                        # noticed within one chunk's GPU time
                        ctx.finish()
                        yield 0.05 + 0.9 * done / total, f"occlusion volumes {done}/{total}"
                self._resolve_group(resolve, masks, sum_tex, acc_fbo)
                if union and run.options.bent:
                    self._keep_masks(run, masks, y0, y1)
                if len(group) <= chunk:
                    yield 0.05 + 0.9 * done / total, f"occlusion volumes {done}/{total}"
        sum_fbo.scissor = acc_fbo.scissor = None
        ctx.finish()
        return acc_tex

    def _keep_masks(self, run: _Pass, masks, y0: int, y1: int) -> None:
        """The band's masks (rows y0..y1, GL order) into ``run.masks`` (bent normals)."""
        w, h = run.size
        if run.masks is None:
            run.masks = np.zeros((h, w, raymask.WORDS), dtype=np.uint32)
        rows = masks.size[1]
        layers = np.frombuffer(masks.read(), dtype=np.uint32).reshape(raymask.WORDS, rows, w)
        run.masks[y0:y1] = np.moveaxis(layers[:, :y1 - y0], 0, -1)

    def _union_masks(self, run: _Pass, bands: list, resolve, made: list):
        """The union rule's ray masks of one band of rows (a texture array in ``made``), bound to
        the resolve; their memory recorded in the stats."""
        ctx = self.ctx
        w = run.size[0]
        band_rows = bands[0][1] - bands[0][0]
        masks = ctx.texture_array((w, band_rows, raymask.WORDS), 1, dtype="u4")
        masks.filter = (ctx.NEAREST, ctx.NEAREST)
        made.append(masks)
        resolve["union_masks"].value = 3
        run.stats["union_bands"] = len(bands)
        run.stats["union_mask_bytes"] = w * band_rows * raymask.WORDS * 4
        run.stats["gpu_bytes"] += run.stats["union_mask_bytes"]
        return masks

    def _draw_prisms(self, run: _Pass, sum_fbo, gbuffer, rows: np.ndarray, where: tuple, masks) -> None:
        """The prisms ``rows`` into the sums (``_draw_classes_of``), their contributing fragments
        counted where ``PassOptions.count_fragments``."""
        query = self.ctx.query(samples=True) if run.options.count_fragments else None
        with query if query is not None else contextlib.nullcontext():
            self._draw_classes_of(run, sum_fbo, gbuffer, rows, where, masks)
        if query is not None:
            run.stats["fragments_contributing"] = run.stats.get("fragments_contributing", 0) + int(query.samples)

    def _draw_classes_of(self, run: _Pass, sum_fbo, gbuffer, rows: np.ndarray, where: tuple, masks) -> None:
        """The prisms ``rows`` into the sums: by their entry faces, then by their exit faces, each
        triangles then quads. where: (bounds, group, first) of their kept buffers' keys; masks:
        the union rule's (see ``accumulate_volumes``), or None."""
        options, prisms = run.options, run.prepared.prisms
        if run.draw_class is None:
            run.draw_class = _draw_classes(run)
        classes = run.draw_class[rows]
        other = replace(run.settings, falloff="linear" if run.settings.falloff == "step" else "step")
        for entry, quad, plain, own_falloff in itertools.product((True, False), (False, True), (True, False),
                                                                 (False, True)):
            code = 8 * entry + 4 * quad + 2 * plain + own_falloff
            drawn = rows[classes == code]
            key = ("prisms", run.chunk, options.entry_faces, options.back_face_culling, self._chooses_faces(run),
                   *where, entry, quad, plain, own_falloff)
            self.accumulate_volumes(sum_fbo, gbuffer[1], gbuffer[2], prisms.corners(drawn, quad),
                                    prisms.two_sided[drawn], run.projection,
                                    other if own_falloff else run.settings, entry,
                                    keep=(run.prepared.view, key) if options.keep_buffers else None,
                                    back_face_culling=options.back_face_culling, masks=masks,
                                    mask_direct=options.mask_direct,
                                    shell=None if plain or prisms.shell is None else prisms.shell[drawn],
                                    scale=None if prisms.scale is None else prisms.scale[drawn],
                                    alpha=None if quad or prisms.alpha_row is None else prisms.alpha_row[drawn])

    def _resolve_group(self, resolve, masks, sum_tex, acc_fbo) -> None:
        """Multiply the accessibility by one group's 1 − min(1, sum) (the union rule's: its masks)."""
        ctx = self.ctx
        if masks is not None:
            ctx.memory_barrier()  # the masks' atomics before the resolve reads them
            masks.use(3)
        sum_tex.use(2)
        ctx.disable(ctx.DEPTH_TEST)
        ctx.enable(ctx.BLEND)
        ctx.blend_func = ctx.ZERO, ctx.SRC_COLOR
        self.draw_fullscreen(resolve, acc_fbo)
        ctx.disable(ctx.BLEND)

    def accumulate_volumes(self, target_fbo, pos_tex, nrm_tex, positions: np.ndarray,
                           two_sided: np.ndarray, projection: np.ndarray, settings: BakeSettings,
                           entry: bool = False, keep: tuple | None = None,
                           back_face_culling: bool = True, masks=None, mask_direct: bool = False,
                           shell: np.ndarray | None = None, scale: np.ndarray | None = None,
                           alpha: np.ndarray | None = None) -> int:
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
        every ray for the masks instead of the edge table's candidates (the benchmark's before);
        shell (k, 2) float32: the distances (inner, outer) in units of δ each stands for (levels of
        detail, ``lod``), None: all of (0, δ]; scale (k,) float32: each one's distance scale (it
        occludes within δ times it), None: 1; alpha (k,) float32: each triangle's row in the alpha
        tables bound to kernel_program.ALPHA_UNITS (−1: opaque; the union rule's), None: all opaque."""
        if len(positions) == 0:
            return 0
        inner = shell is not None and bool(shell[0, 0] > 0.0)
        if shell is not None and np.any((shell[:, 0] > 0.0) != inner):
            # one program subtracts the inner shell's kernel, one does not: a draw for each, each
            # with its own kept buffer
            split = shell[:, 0] > 0.0
            alpha = None if alpha is None else np.asarray(alpha)
            return sum(self.accumulate_volumes(target_fbo, pos_tex, nrm_tex, positions[rows], two_sided[rows],
                                               projection, settings, entry,
                                               None if keep is None else (keep[0], (*keep[1], part)),
                                               back_face_culling, masks, mask_direct, shell[rows],
                                               None if scale is None else scale[rows],
                                               None if alpha is None else alpha[rows])
                       for part, rows in (("exact", ~split), ("levels", split)))
        ctx = self.ctx
        corners = positions.shape[1]
        prog = self._prism_program(settings, corners, back_face_culling, masks, mask_direct, shell is not None,
                                   scale is not None, alpha is not None, inner)
        prog["projection"].write(projection.T.astype("f4").tobytes())
        prog["reach"].value = float(prism_reach(settings))
        prog["inv_delta"].value = float(1.0 / settings.delta)
        prog["gbuffer_position"].value = 0
        prog["gbuffer_normal"].value = 1
        set_kernel_uniforms(prog, settings)

        extra = (0 if shell is None else 2) + (0 if scale is None else 1) + (0 if alpha is None else 1)

        def instances():
            inst = np.empty((len(positions), 3 * corners + 1 + extra), dtype=np.float32)
            inst[:, :3 * corners] = positions.reshape(len(positions), -1)
            inst[:, 3 * corners] = two_sided
            col = 3 * corners + 1
            for values, width in ((shell, 2), (scale, 1), (alpha, 1)):
                if values is not None:
                    inst[:, col:col + width] = np.asarray(values).reshape(len(positions), width)
                    col += width
            return inst.tobytes()

        if keep is None:
            vbo, kept = ctx.buffer(instances()), False
        else:
            vbo, kept = self._vertex_buffer(keep[0], keep[1], instances)
        names = ("tri_a", "tri_b", "tri_c", "tri_d")[:corners]
        formats = "3f " * corners + "1f" + ("" if shell is None else " 2f") + ("" if scale is None else " 1f") \
            + ("" if alpha is None else " 1f")
        attributes = [*names, "tri_two_sided"] + ([] if shell is None else ["tri_shell"]) + \
            ([] if scale is None else ["tri_scale"]) + ([] if alpha is None else ["tri_alpha"])
        layout = (vbo, formats + "/i", *attributes)
        vao = ctx.vertex_array(prog, [layout], index_buffer=self._box, index_element_size=4)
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
        vao.render(ctx.TRIANGLE_STRIP, vertices=len(BOX_STRIP), instances=len(positions))
        ctx.disable_direct(0x864F)
        ctx.disable(ctx.CULL_FACE | ctx.BLEND)
        vao.release()
        if not kept:
            vbo.release()
        return len(positions)

    def _prism_program(self, settings: BakeSettings, corners: int, back_face_culling: bool, masks,
                       mask_direct: bool, shells: bool = False, scales: bool = False, alpha: bool = False,
                       inner: bool = False):
        """The prisms' program for triangles (corners 3) or quads (4), with the union rule's masks
        bound where ``masks`` (see ``accumulate_volumes``) are given; shells: each instance has
        its shell (levels of detail); inner: each of those has an inner distance."""
        defines = {**kernel_defines(settings), "AOV_QUAD": corners == 4,
                   "AOV_FULL_BOXES": not back_face_culling, "AOV_UNION": masks is not None,
                   "AOV_MASK_DIRECT": masks is not None and mask_direct, "AOV_LOD": shells,
                   "AOV_LOD_INNER": shells and inner, "AOV_SCALE": scales,
                   **(alpha_defines() if alpha else {})}
        prog = self.program("prism.vert", "prism.frag", defines)
        if alpha:
            set_alpha_units(prog)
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
        return prog
