"""The viewport preview's engine side: a 3D view's matrices as a ``CameraParams``, and a
persistent worker thread that renders the latest requested view.

bpy cannot be imported here. Blender's 3D view gives its region's ``view_matrix`` (camera from
world, rigid) and ``window_matrix`` (an OpenGL projection, perspective or orthographic, that already
holds the camera view's zoom, offset and shift); ``camera_from_matrices`` turns them into the
camera model of ``core/camera.py`` so that ``projection_matrix(cam)`` gives back the same matrix
and the bake pipeline renders exactly that view.

``PreviewWorker`` owns one standalone GL context on a thread of its own (Blender's drawing context
is never touched, as for bakes); ``submit`` replaces any job not yet started (the newest view wins)
and the result of the last finished job is read with ``take``.
"""
from __future__ import annotations

import dataclasses
import threading
import time

import numpy as np

from .settings import BakeSettings
from .soup import CameraParams, TriangleSoup

SENSOR = 36.0  # any sensor width: the lens is derived from it


def camera_from_matrices(view_matrix, window_matrix, width: int, height: int,
                         clip_start: float | None = None, clip_end: float | None = None) -> CameraParams:
    """The ``CameraParams`` of a region of ``width`` × ``height`` pixels whose camera-from-world
    matrix is ``view_matrix`` and projection ``window_matrix`` (both 4×4, row-major as numpy reads
    a mathutils Matrix). ``clip_start``/``clip_end`` override the clip range read from the matrix
    (its far plane is imprecise in float32 when far ≫ near)."""
    view = np.array(view_matrix, dtype=np.float64).reshape(4, 4)
    p = np.array(window_matrix, dtype=np.float64).reshape(4, 4)
    world_from_camera = np.linalg.inv(view)
    w, h = int(width), int(height)
    ortho = abs(p[3, 3] - 1.0) < 1e-6 and abs(p[3, 2]) < 1e-6
    if ortho:
        rl = 2.0 / p[0, 0]                      # r − l
        tb = 2.0 / p[1, 1]
        shift_x, shift_y = -p[0, 3] / 2.0, -p[1, 3] * tb / (2.0 * rl)
        near = (p[2, 3] + 1.0) / p[2, 2]
        far = (p[2, 3] - 1.0) / p[2, 2]
        lens, ortho_scale = 50.0, rl
    else:
        near = p[2, 3] / (p[2, 2] - 1.0)
        far = p[2, 3] / (p[2, 2] + 1.0)
        rl = 2.0 * near / p[0, 0]
        tb = 2.0 * near / p[1, 1]
        shift_x, shift_y = p[0, 2] / 2.0, p[1, 2] * tb / (2.0 * rl)
        lens, ortho_scale = SENSOR * near / rl, 6.0
    # (the lens is a ratio, the same whichever near plane the frame is measured at)
    near = near if clip_start is None else float(clip_start)
    far = far if clip_end is None else float(clip_end)
    # the frame's aspect (r − l) : (t − b) with square region pixels → pixel aspect y : x
    ycor = tb * w / (h * rl)
    return CameraParams(world_from_camera=world_from_camera, projection="ORTHO" if ortho else "PERSP",
                        lens=float(lens), sensor_width=SENSOR, sensor_height=SENSOR,
                        sensor_fit="HORIZONTAL", shift_x=float(shift_x), shift_y=float(shift_y),
                        ortho_scale=float(ortho_scale), clip_start=float(near), clip_end=float(far),
                        width=w, height=h, pixel_aspect_x=1.0, pixel_aspect_y=float(ycor))


def render_preview(renderer, soup: TriangleSoup, cam: CameraParams, settings: BakeSettings,
                   scale: int) -> tuple[np.ndarray, dict]:
    """(H, W) float32 accessibility of the view (rows top to bottom) at cam's size, computed at
    1/scale of its width and height (``upsample.coarse_camera``) and upsampled edge-aware on the GPU
    (``shaders/upsample.frag``, the twin of ``upsample.joint_bilateral_upsample``) against the
    full-resolution G-buffer, which never leaves the GPU: one R32F image is read back."""
    t0 = time.perf_counter()
    if len(soup) == 0 or not soup.valid.any():
        return np.ones((cam.height, cam.width), np.float32), {"seconds": 0.0, "prisms": 0}
    if int(scale) == 1:
        result = renderer.render(soup, cam, settings)
        stats = dict(result.stats)
        stats["seconds"] = time.perf_counter() - t0
        return result.accessibility, stats
    acc, stats = upsample_on_gpu(renderer, soup, cam, settings, int(scale))
    stats["seconds"] = time.perf_counter() - t0
    return acc, stats


def upsample_on_gpu(renderer, soup: TriangleSoup, cam: CameraParams, settings: BakeSettings, k: int):
    from . import upsample
    from .view import cull_for_camera, depth_projection, depth_range, to_camera_space
    ctx = renderer.ctx
    W, H = cam.width, cam.height
    t0 = time.perf_counter()
    small = upsample.coarse_camera(cam, k)
    low = renderer.render(soup, small, settings)
    t1 = time.perf_counter()
    h, w = low.accessibility.shape
    made = []
    try:
        def texture(array, components):
            tex = ctx.texture((w, h), components, np.ascontiguousarray(array[::-1], dtype="f4").tobytes(),
                              dtype="f4")
            tex.filter = (ctx.NEAREST, ctx.NEAREST)
            made.append(tex)
            return tex
        valid = low.coverage.astype(np.float32)[..., None]
        c_acc = texture(low.accessibility, 1)
        c_pos = texture(np.concatenate([low.position, valid], axis=-1), 4)
        c_nrm = texture(np.concatenate([low.normal, valid], axis=-1), 4)
        view = to_camera_space(soup, cam)
        drawn, _ = cull_for_camera(view, cam, settings.delta)
        projection = depth_projection(cam, *depth_range(view, drawn, cam))
        gfbo, pos_tex, nrm_tex, depth = renderer.render_gbuffer(view, drawn, projection, (W, H))
        made += [gfbo, pos_tex, nrm_tex, depth]
        out_tex = ctx.texture((W, H), 1, dtype="f4")
        out_fbo = ctx.framebuffer(color_attachments=[out_tex])
        made += [out_fbo, out_tex]
        prog = renderer.program("fullscreen.vert", "upsample.frag")
        for unit, (name, tex) in enumerate((("fine_position", pos_tex), ("fine_normal", nrm_tex),
                                            ("coarse_acc", c_acc), ("coarse_position", c_pos),
                                            ("coarse_normal", c_nrm))):
            prog[name].value = unit
            tex.use(unit)
        prog["pitch"].value = (W / w, H / h)
        prog["inv_sigma"].value = float(1.0 / (upsample.SIGMA_PLANE * settings.delta))
        prog["normal_power"].value = float(upsample.NORMAL_POWER)
        prog["radius"].value = int(upsample.RADIUS)
        prog["weight_floor"].value = float(upsample.WEIGHT_FLOOR)
        ctx.disable(ctx.DEPTH_TEST | ctx.BLEND | ctx.CULL_FACE)
        renderer.draw_fullscreen(prog, out_fbo)
        ctx.finish()
        t2 = time.perf_counter()
        acc = np.frombuffer(out_tex.read(), dtype=np.float32).reshape(H, W)[::-1].copy()
        t3 = time.perf_counter()
    finally:
        renderer.release(made)
    stats = {f"coarse_{key}": value for key, value in low.stats.items()}
    stats.update(triangles=low.stats["triangles"], prisms=low.stats["prisms"], pixels=W * H,
                 coarse_pixels=w * h, sparse=k, seconds_coarse=t1 - t0,
                 seconds_gbuffer_full_and_upsample=t2 - t1, seconds_readback=t3 - t2)
    return acc, stats


@dataclasses.dataclass
class PreviewJob:
    key: object                  # what the result is for (view, size, settings, scene version)
    soup: TriangleSoup
    camera: CameraParams
    settings: BakeSettings
    scale: int


@dataclasses.dataclass
class PreviewResult:
    key: object
    accessibility: np.ndarray    # (H, W) float32, rows top to bottom
    stats: dict
    error: str = ""


class PreviewWorker:
    """One thread, one GL context, the newest job first; ``on_done()`` (if given) is called on the
    worker thread after each result (it must not touch bpy: Blender's side polls ``take``)."""

    def __init__(self, backend: str | None = None, on_done=None, name: str = "aov-preview"):
        self._backend = backend
        self._on_done = on_done
        self._cond = threading.Condition()
        self._job: PreviewJob | None = None
        self._result: PreviewResult | None = None
        self._busy_key = None
        self._stop = False
        self.gl_renderer = ""
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def submit(self, job: PreviewJob) -> None:
        with self._cond:
            self._job = job
            self._cond.notify()

    def pending_key(self):
        """The key of the job waiting or running (None when idle)."""
        with self._cond:
            return self._job.key if self._job is not None else self._busy_key

    def take(self) -> PreviewResult | None:
        """The newest finished result, once (None when there is none new)."""
        with self._cond:
            result, self._result = self._result, None
            return result

    def stop(self, timeout: float = 30.0) -> None:
        with self._cond:
            self._stop = True
            self._job = None
            self._cond.notify()
        self._thread.join(timeout)

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def _run(self):
        from .camera_pass import CameraPassRenderer
        from .gl_context import create_context, renderer_string
        ctx = renderer = None
        try:
            while True:
                with self._cond:
                    while self._job is None and not self._stop:
                        self._cond.wait()
                    if self._stop:
                        return
                    job, self._job = self._job, None
                    self._busy_key = job.key
                try:
                    if ctx is None:
                        ctx = create_context(self._backend)
                        self.gl_renderer = renderer_string(ctx)
                        renderer = CameraPassRenderer(ctx)
                    acc, stats = render_preview(renderer, job.soup, job.camera, job.settings, job.scale)
                    result = PreviewResult(job.key, acc, stats)
                except Exception as error:  # shown in the panel, never raised in a draw callback
                    result = PreviewResult(job.key, None, {}, f"{type(error).__name__}: {error}")
                with self._cond:
                    self._result = result
                    self._busy_key = None
                if self._on_done is not None:
                    self._on_done()
        finally:
            if ctx is not None:
                ctx.release()
