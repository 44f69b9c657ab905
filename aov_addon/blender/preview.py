"""*AOV Preview*: the 3D viewport multiplied by the accessibility of its own view, live.

One draw handler on ``SpaceView3D`` ('WINDOW', 'POST_PIXEL'), held in this module and added at most
once: ``sync()`` adds it while some scene's ``aov.preview`` is on and removes it otherwise (the
toggle's update, ``load_post`` and ``undo_post`` call it); ``unregister`` removes it, stops the
worker and frees the GPU objects.

Per 3D view region the handler builds a key from the region's view and window matrices, its size,
the preview settings and a scene version (bumped by ``depsgraph_update_post`` for geometry and
transform updates, and by undo and file loads). When the key changes it extracts the evaluated scene
(only when the version changed) and submits a job to ``core.viewport.PreviewWorker``: the bake's own
camera pass (G-buffer, prisms with the shared GLSL kernel, compensation) on a standalone GL context
on the worker's thread, at 1/scale of the region and upsampled edge-aware to the region's pixels,
then read back. A timer polls the worker and tags the viewports for redraw; the draw callback uploads
the new result as an R32F ``gpu`` texture once and otherwise draws the last one, as black with
alpha = intensity · (1 − accessibility) (standard alpha blending: the colour underneath is
multiplied by 1 − alpha). A result is drawn only over the view it was computed for.

With *Device* = Blender GPU (the default) a changed key is computed right in the draw callback
instead, through Blender's ``gpu`` module (``gpu_preview.py``: the same G-buffer, prisms with the
shared kernel, compensation and upsampling shaders, on the viewport's own GPU context; nothing is
read back but one texel to time it). It falls back to the worker (printing why, once) where that
path cannot run (a shader that fails to build on this GPU backend).

Shaders are created on the first draw (never at import, never in background mode, where nothing
draws). GPU state (blend, depth test, depth mask) is saved and restored around the draw.
"""
from __future__ import annotations

import time

import bpy
import numpy as np

from ..core.settings import SettingsError

# -- module state: one handle, one worker, one shader ------------------------------------------
_handle = None
_timer_registered = False
_worker = None
_shader = None
_batch = None
_gpu_renderer = None
_gather_renderer = None      # the Union preview without moderngl: the bake's camera pass on the gpu module
_gpu_failed = ""             # why the gpu path is off for this session ('' while it works)
_version = 0
_soup = None                 # (version, TriangleSoup)
_regions: dict = {}          # region pointer -> _RegionState
stats = {"draws": 0, "jobs": 0, "results": 0, "uploads": 0, "gpu_updates": 0, "last_seconds": 0.0,
         "last_error": "", "last_stats": {}, "last_path": "", "gpu_fallback": "",
         "handler_adds": 0, "handler_removes": 0}


class _RegionState:
    __slots__ = ("key", "submitted", "texture", "size", "done_at", "accessibility")

    def __init__(self):
        self.key = None          # key of the texture drawn
        self.submitted = None    # key of the last job sent
        self.texture = None
        self.size = (0, 0)
        self.done_at = 0.0
        self.accessibility = False   # the texture holds accessibility (gpu path), not occlusion


VERTEX = """
void main()
{
    uv = pos * 0.5 + 0.5;
    gl_Position = vec4(pos, 0.0, 1.0);
}
"""
FRAGMENT = """
void main()
{
    float a = texture(occlusion, uv).r;
    if (holds_accessibility != 0) a = 1.0 - a;
    // the bake's grading (core/grading.py), so that the preview shows what a bake writes
    a = 1.0 - pow(clamp(1.0 - min(1.0, grade_intensity * a), 0.0, 1.0), grade_contrast);
    FragColor = vec4(0.0, 0.0, 0.0, clamp(intensity * a, 0.0, 1.0));
}
"""


def _get_shader():
    """The full-screen shader and its batch, made on first use inside a draw callback."""
    global _shader, _batch
    if _shader is None:
        import gpu
        from gpu_extras.batch import batch_for_shader
        info = gpu.types.GPUShaderCreateInfo()
        iface = gpu.types.GPUStageInterfaceInfo("aov_preview_iface")
        iface.smooth("VEC2", "uv")
        info.vertex_in(0, "VEC2", "pos")
        info.vertex_out(iface)
        info.sampler(0, "FLOAT_2D", "occlusion")
        info.push_constant("FLOAT", "intensity")
        info.push_constant("FLOAT", "grade_intensity")
        info.push_constant("FLOAT", "grade_contrast")
        info.push_constant("INT", "holds_accessibility")
        info.fragment_out(0, "VEC4", "FragColor")
        info.vertex_source(VERTEX)
        info.fragment_source(FRAGMENT)
        shader = gpu.shader.create_from_info(info)
        _batch = batch_for_shader(shader, "TRIS", {"pos": [(-1, -1), (3, -1), (-1, 3)]})
        _shader = shader
    return _shader, _batch


# -- handler management ------------------------------------------------------------------------

def handler_count() -> int:
    """Draw handlers this module holds (0 or 1)."""
    return 0 if _handle is None else 1


def wanted() -> bool:
    try:
        return any(getattr(scene.aov, "preview", False) for scene in bpy.data.scenes)
    except (AttributeError, ReferenceError):
        return False


def sync(*_args):
    """Add the draw handler if some scene wants the preview, remove it otherwise."""
    global _handle
    if wanted():
        if _handle is None:
            _handle = bpy.types.SpaceView3D.draw_handler_add(_draw, (), "WINDOW", "POST_PIXEL")
            stats["handler_adds"] += 1
        _ensure_timer()
    else:
        _remove_handler()
    _tag_redraw()


def _remove_handler():
    global _handle
    if _handle is not None:
        bpy.types.SpaceView3D.draw_handler_remove(_handle, "WINDOW")
        _handle = None
        stats["handler_removes"] += 1
    _free_textures()


def on_toggle(_self, _context):
    sync()


def _tag_redraw():
    wm = getattr(bpy.context, "window_manager", None)
    if wm is None:
        return
    for window in wm.windows:
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                area.tag_redraw()


def _free_textures():
    for state in _regions.values():
        state.texture = None
    _regions.clear()


# -- scene changes -----------------------------------------------------------------------------

@bpy.app.handlers.persistent
def on_depsgraph_update(_scene, depsgraph):
    global _version
    if _handle is None:
        return
    for update in depsgraph.updates:
        if update.is_updated_geometry or update.is_updated_transform or isinstance(
                update.id, (bpy.types.Object, bpy.types.Mesh, bpy.types.Collection)):
            _version += 1
            return


@bpy.app.handlers.persistent
def on_load_or_undo(*_args):
    global _version, _soup
    _version += 1
    _soup = None
    _free_textures()
    sync()


HANDLERS = (("depsgraph_update_post", on_depsgraph_update), ("load_post", on_load_or_undo),
            ("undo_post", on_load_or_undo), ("redo_post", on_load_or_undo))


def _ensure_timer():
    global _timer_registered
    if not _timer_registered and not bpy.app.background:
        bpy.app.timers.register(_poll, first_interval=0.05)
        _timer_registered = True


def _poll():
    """Timer: move a finished result to its region and redraw; stops itself when idle."""
    global _timer_registered
    if _handle is None:
        _timer_registered = False
        return None
    if _worker is not None:
        result = _worker.take()
        if result is not None:
            stats["results"] += 1
            stats["last_error"] = result.error
            stats["last_stats"] = result.stats
            stats["last_seconds"] = result.stats.get("seconds", 0.0)
            pointer = result.key[0]
            state = _regions.get(pointer)
            if state is not None and result.accessibility is not None:
                _pending[pointer] = result
            _tag_redraw()
    return 0.05


_pending: dict = {}          # region pointer -> PreviewResult not yet uploaded


def _get_worker():
    global _worker
    if _worker is None or not _worker.alive:
        from ..core.viewport import PreviewWorker
        from .preferences import preferences
        backend, _limit = preferences()
        _worker = PreviewWorker(backend=backend)
    return _worker


def _scene_soup(context):
    global _soup
    if _soup is None or _soup[0] != _version:
        from .extract import extract_soup
        _soup = (_version, extract_soup(context.evaluated_depsgraph_get()))
    return _soup[1]


def _view_key(region, rv3d):
    vm = rv3d.view_matrix
    wm = rv3d.window_matrix
    return (tuple(round(v, 6) for row in vm for v in row), tuple(round(v, 6) for row in wm for v in row),
            region.width, region.height)


def _clip_end(context, rv3d):
    """The far clip distance of a perspective view (its matrix holds it imprecisely), else None."""
    if rv3d.view_perspective == "CAMERA" and context.scene.camera is not None \
            and context.scene.camera.type == "CAMERA":
        return context.scene.camera.data.clip_end
    if rv3d.is_perspective:
        return context.space_data.clip_end
    return None


def _camera(context, region, rv3d):
    from ..core.viewport import camera_from_matrices
    return camera_from_matrices(np.array(rv3d.view_matrix), np.array(rv3d.window_matrix),
                                region.width, region.height, clip_end=_clip_end(context, rv3d))


def _gather_preview(context, region, rv3d, soup, settings):
    """(R32F GPUTexture in GL row order, stats) of the view by the camera bake's pass on Blender's
    gpu module (``gpu_gl``: its G-buffer's receivers through the gather), every pixel computed:
    the Union preview where moderngl is not installed."""
    global _gather_renderer
    import gpu

    from ..core.camera_pass import CameraPassRenderer
    from .gpu_gl import GpuContext, float_buffer
    t0 = time.perf_counter()
    if _gather_renderer is None:   # kept: its programs and the view's buffers serve the next update
        _gather_renderer = CameraPassRenderer(GpuContext())
    result = _gather_renderer.render(soup, _camera(context, region, rv3d), settings)
    rows = np.ascontiguousarray(result.accessibility[::-1], dtype=np.float32)
    texture = gpu.types.GPUTexture((region.width, region.height), format="R32F", data=float_buffer(rows))
    return texture, {"seconds": time.perf_counter() - t0, "path": "gpu-gather",
                     "pixels": region.width * region.height}


def _gpu_update(context, region, rv3d, settings, scale, state, key) -> bool:
    """Compute the view through the gpu module into state; False where the gpu path cannot run
    (the reason printed once, then the worker computes it)."""
    global _gpu_renderer, _gpu_failed
    from ..core import gpu_preview as core_gpu
    if context.scene.aov.preview_path != "GPU" or _gpu_failed:
        return False
    why = core_gpu.supported(settings)
    from . import gl_device
    by_gather = bool(why) and not gl_device.has_moderngl()
    if why and not by_gather:
        if stats["gpu_fallback"] != why:
            stats["gpu_fallback"] = why
            print(f"AOV preview: {why}")
        return False
    try:
        from ..core.settings import extent_of, for_extent
        from .gpu_preview import GpuPreviewRenderer
        if _gpu_renderer is None:
            _gpu_renderer = GpuPreviewRenderer()
        soup = _scene_soup(context)
        # a δ far beyond the scene runs as the camera pass runs it (settings.for_extent)
        settings = for_extent(settings, extent_of(soup.valid_positions))
        if by_gather:  # no moderngl (the wheel-free zip): the bake's camera pass on the gpu module
            texture, result_stats = _gather_preview(context, region, rv3d, soup, settings)
        elif soup.object_scales is not None:
            why = core_gpu.SCALES_UNSUPPORTED
            if stats["gpu_fallback"] != why:
                stats["gpu_fallback"] = why
                print(f"AOV preview: {why}")
            return False
        else:
            frame = core_gpu.prepare(soup, np.array(rv3d.view_matrix),
                                     np.array(rv3d.window_matrix), region.width, region.height, settings,
                                     clip_end=_clip_end(context, rv3d))
            texture, result_stats = _gpu_renderer.render(frame, settings, scale)
    except Exception as error:  # e.g. a shader this GPU backend does not build: use the worker
        _gpu_failed = f"{type(error).__name__}: {error}"
        stats["gpu_fallback"] = _gpu_failed
        print(f"AOV preview: the gpu path failed, using the standalone GL context: {_gpu_failed}")
        return False
    state.texture, state.accessibility = texture, True
    state.key = state.submitted = key
    state.size, state.done_at = (region.width, region.height), time.perf_counter()
    stats["gpu_updates"] += 1
    stats["results"] += 1
    stats["last_seconds"] = result_stats["seconds"]
    stats["last_stats"] = result_stats
    stats["last_path"] = result_stats.get("path", "gpu")
    stats["last_error"] = ""
    return True


def _draw():
    """The draw callback: request what is missing, draw what is ready. Never raises."""
    try:
        _draw_region(bpy.context)
    except Exception as error:  # a draw callback that raises prints on every redraw
        message = f"{type(error).__name__}: {error}"
        if stats["last_error"] != message:
            stats["last_error"] = message
            print(f"AOV preview: {message}")


def _draw_region(context):
    if bpy.app.background:
        return
    scene = context.scene
    aov = scene.aov
    if not aov.preview:
        return
    region, rv3d = context.region, context.region_data
    if region is None or rv3d is None or region.width < 2 or region.height < 2:
        return
    stats["draws"] += 1
    from .scene_options import settings_from_scene
    try:
        settings = settings_from_scene(scene)
    except SettingsError as error:
        stats["last_error"] = str(error)
        return
    scale = int(aov.preview_scale)
    pointer = region.as_pointer()
    view = _view_key(region, rv3d)
    key = (pointer, view, settings, scale, _version, aov.preview_path)
    state = _regions.setdefault(pointer, _RegionState())

    result = _pending.pop(pointer, None)
    if result is not None:
        import gpu
        h, w = result.accessibility.shape
        occlusion = np.ascontiguousarray((1.0 - result.accessibility)[::-1], dtype=np.float32)
        buffer = gpu.types.Buffer("FLOAT", w * h, occlusion.ravel())
        state.texture = gpu.types.GPUTexture((w, h), format="R32F", data=buffer)
        state.key, state.size, state.done_at = result.key, (w, h), time.perf_counter()
        state.accessibility = False
        stats["uploads"] += 1
        stats["last_path"] = "moderngl"

    if key != state.key and key != state.submitted and \
            not _gpu_update(context, region, rv3d, settings, scale, state, key):
        from ..core.viewport import PreviewJob
        job = PreviewJob(key, _scene_soup(context), _camera(context, region, rv3d), settings, scale)
        _get_worker().submit(job)
        state.submitted = key
        stats["jobs"] += 1
        _ensure_timer()

    # the last result, over the view it was computed for (scene edits keep it until the new one)
    if state.texture is None or state.key is None or state.key[1] != view:
        return
    import gpu
    shader, batch = _get_shader()
    blend, depth_test, depth_mask = gpu.state.blend_get(), gpu.state.depth_test_get(), gpu.state.depth_mask_get()
    try:
        gpu.state.blend_set("ALPHA")
        gpu.state.depth_test_set("NONE")
        gpu.state.depth_mask_set(False)
        shader.bind()
        shader.uniform_sampler("occlusion", state.texture)
        shader.uniform_float("intensity", float(aov.preview_intensity))
        shader.uniform_float("grade_intensity", float(aov.intensity))
        shader.uniform_float("grade_contrast", float(aov.contrast))
        shader.uniform_int("holds_accessibility", int(state.accessibility))
        batch.draw(shader)
    finally:
        gpu.state.blend_set(blend)
        gpu.state.depth_test_set(depth_test)
        gpu.state.depth_mask_set(depth_mask)


# -- add-on registration -----------------------------------------------------------------------

def draw_overlay_toggle(self, context):
    """In the viewport's Overlays popover: the same toggle as the sidebar's AOV Preview panel."""
    aov = getattr(context.scene, "aov", None)
    if aov is not None:
        self.layout.prop(aov, "preview")


def register():
    for name, handler in HANDLERS:
        getattr(bpy.app.handlers, name).append(handler)
    overlay = getattr(bpy.types, "VIEW3D_PT_overlay", None)
    if overlay is not None:
        overlay.append(draw_overlay_toggle)
    # a file loaded before the add-on was enabled may already want the preview
    if not bpy.app.background:
        bpy.app.timers.register(sync, first_interval=0.0)


def unregister():
    global _worker, _shader, _batch, _soup, _timer_registered, _gpu_renderer, _gpu_failed, _gather_renderer
    for name, handler in HANDLERS:
        handlers = getattr(bpy.app.handlers, name)
        while handler in handlers:
            handlers.remove(handler)
    overlay = getattr(bpy.types, "VIEW3D_PT_overlay", None)
    if overlay is not None:
        overlay.remove(draw_overlay_toggle)
    for fn in (_poll, sync):
        if bpy.app.timers.is_registered(fn):
            bpy.app.timers.unregister(fn)
    _timer_registered = False
    _remove_handler()
    _pending.clear()
    if _worker is not None:
        _worker.stop()
        _worker = None
    _shader = _batch = _gpu_renderer = _gather_renderer = None
    _gpu_failed = ""
    _soup = None
