"""The bake operators: *Bake Camera Pass*, *Bake to Vertex Colours*, *Bake to Texture*.

Each is one operator for both worlds (``runs_modal`` decides): in the UI it runs modal, with a
timer, the window's progress bar and the status bar's text (percentage and time left), and Esc
cancels; in background mode (and from scripts with EXEC) the same operator blocks.

A bake has three parts, on two threads:
1. ``prepare`` (main thread): reads Blender data once — the frozen ``BakeSettings`` from the
   scene's properties, the triangle soup, the camera or receivers — and checks everything that can
   fail before any GPU work (a missing camera, an image that exists, an unwritable file).
   Nothing in the scene changes here.
2. ``make_steps(ctx)`` (``core.worker.BakeWorker``'s thread, its own GL context): the engine's
   generator; it never touches bpy.
3. ``apply(result)`` (main thread, when the work is done): writes the image, attribute or file.
   It is the only part that changes Blender data, so a cancelled or failed bake leaves the scene
   as it was, and the one undo step the operator pushes on FINISHED holds the whole result.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import bpy

from ..core import image_io
from ..core.settings import check_resolution
from ..core.worker import BakeCancelled, BakeWorker
from . import images
from .extract import as_rendered
from .preferences import last_renderer, preferences
from .properties import settings_from_scene

# bytes per pixel of the camera pass: two RGBA32F G-buffer targets, depth, two R32F sums, and the
# three arrays read back; bytes per prism in one draw call's instance buffer
CAMERA_BYTES_PER_PIXEL = 16 + 16 + 4 + 4 + 4 + 4 * 9
PRISM_BYTES = 40
MIN_CHUNK = 1024

# the workers of running bakes, so that unregister can stop them
_running: set = set()


class BakeError(Exception):
    """A bake that cannot run, with a sentence that says what to change."""


def bake_running() -> bool:
    return bool(_running)


def runs_modal(context) -> bool:
    """Modal with progress and Esc where there is a window to show them; blocking elsewhere."""
    return not bpy.app.background and context.window is not None


@dataclass
class PreparedBake:
    """What ``prepare`` hands to the worker and back to ``apply``."""

    label: str                          # "camera", "vertex", "texture"
    make_steps: object                  # callable(ctx) -> generator of (fraction, text), returns result
    apply: object                       # callable(result) -> dict of stats and "where" (main thread)
    triangles: int = 0
    receivers: int = 0
    stats: dict = field(default_factory=dict)


def _abspath(path: str) -> str:
    return bpy.path.abspath(path) if path else ""


def _check_file(path: str, overwrite: bool):
    try:
        return image_io.check_writable(path, overwrite=overwrite)
    except OSError as error:
        raise BakeError(f"{error}; change the File path") from None


def _memory_chunk(fixed_bytes: int, limit: int, what: str) -> int:
    """Prisms per draw call that fit the memory limit next to ``fixed_bytes``."""
    if fixed_bytes + MIN_CHUNK * PRISM_BYTES > limit:
        raise BakeError(f"the {what} needs about {fixed_bytes / 2**20:.0f} MB of GPU memory, more than "
                        f"the limit of {limit / 2**20:.0f} MB; lower the resolution or raise "
                        "the GPU memory limit in the add-on's preferences")
    from ..core.camera_pass import PRISM_CHUNK
    return int(min(PRISM_CHUNK, (limit - fixed_bytes) // PRISM_BYTES))


def prepare_camera(context, memory_limit: int) -> PreparedBake:
    from ..core.camera_pass import CameraPassRenderer
    from ..core.upsample import check_sparse, sparse_steps
    from .extract import camera_params, extract_soup

    scene = context.scene
    aov = scene.aov
    settings = settings_from_scene(scene)
    if not aov.use_image and not aov.filepath:
        raise BakeError("the bake has nowhere to go; tick Image or give a File path")
    if aov.use_image:
        images.check_image_target(aov.image_name, aov.overwrite)
    out = _check_file(_abspath(aov.filepath), aov.overwrite) if aov.filepath else None
    try:
        cam = camera_params(scene, aov.camera)
    except ValueError as error:
        raise BakeError(str(error)) from None
    if not aov.use_scene_resolution:
        cam = replace(cam, width=int(aov.width), height=int(aov.height))
    w, h = check_resolution(cam.width, cam.height)
    try:
        sparse = check_sparse(aov.sparse, w, h)
    except ValueError as error:
        raise BakeError(str(error)) from None
    with as_rendered(context) as depsgraph:   # the scene Cycles renders, not the viewport's
        soup = extract_soup(depsgraph)
    if len(soup) == 0 or not soup.valid.any():
        raise BakeError("the scene has no visible mesh with faces; show or add the objects to bake")
    chunk = _memory_chunk(w * h * CAMERA_BYTES_PER_PIXEL, memory_limit, f"{w}×{h} camera bake")
    triangles = int(soup.valid.sum())
    image_name, overwrite, use_image = aov.image_name, aov.overwrite, aov.use_image

    def make_steps(ctx):
        if sparse > 1:
            return sparse_steps(CameraPassRenderer(ctx), soup, cam, settings, sparse)
        return CameraPassRenderer(ctx).steps(soup, cam, settings, chunk=chunk)

    def apply(result):
        rgba = image_io.accessibility_rgba(result.accessibility, result.coverage)
        where = []
        if out is not None:  # the file first: if it fails, the scene is still untouched
            images.write_exr(out, rgba, {"aov:delta": str(settings.delta), "aov:falloff": settings.falloff})
            where.append(str(out))
        if use_image:
            image = images.store_image(image_name, rgba, "camera", overwrite=overwrite)
            where.append(f"image '{image.name}'")
        return {"where": where, "prisms": result.stats.get("prisms", 0)}

    return PreparedBake("camera", make_steps, apply, triangles=triangles, receivers=w * h,
                        stats={"size": f"{w}×{h}"})


def _receiver_objects(context):
    objects = [o for o in context.selected_objects if o.type == "MESH"]
    if not objects:
        raise BakeError("no mesh is selected; select the meshes that receive the bake")
    return objects


def _targets():
    """Issue 3's vertex and texture bakes (``aov_addon.blender.targets``), imported when used."""
    try:
        from . import targets
    except ImportError as error:
        raise BakeError(f"vertex and texture bakes are not part of this build ({error}); "
                        "use the camera bake") from error
    return targets


def prepare_vertex(context, memory_limit: int) -> PreparedBake:
    aov = context.scene.aov
    settings = settings_from_scene(context.scene)
    objects = _receiver_objects(context)
    with as_rendered(context) as depsgraph:
        return _targets().prepare_vertex_bake(
            depsgraph, objects, settings, attribute=aov.attribute,
            domain=aov.domain, data_type=aov.data_type, mode=aov.vertex_mode, overwrite=aov.overwrite,
            memory_limit=memory_limit)


def prepare_texture(context, memory_limit: int) -> PreparedBake:
    aov = context.scene.aov
    settings = settings_from_scene(context.scene)
    objects = _receiver_objects(context)
    if not aov.use_image and not aov.filepath:
        raise BakeError("the bake has nowhere to go; tick Image or give a File path")
    if aov.use_image:
        images.check_image_target(aov.image_name, aov.overwrite)
    out = _check_file(_abspath(aov.filepath), aov.overwrite) if aov.filepath else None
    with as_rendered(context) as depsgraph:
        return _targets().prepare_texture_bake(
            depsgraph, objects, settings, uv_map=aov.uv_map,
            size=aov.texture_size, margin=aov.margin, supersample=aov.supersample,
            image_name=aov.image_name if aov.use_image else None, out=out, overwrite=aov.overwrite,
            memory_limit=memory_limit)


class _BakeOperator:
    """The modal/blocking machinery shared by the three bake operators."""

    bl_options = {"REGISTER", "UNDO"}
    prepare = None  # staticmethod(context, memory_limit) -> PreparedBake

    @classmethod
    def poll(cls, context):
        if _running:
            cls.poll_message_set("a bake is running; wait for it or press Esc")
            return False
        return context.scene is not None

    # -- shared steps ----------------------------------------------------------------------------
    def _start(self, context):
        self._t0 = time.perf_counter()
        backend, limit = preferences(context)
        try:
            self._job = type(self).prepare(context, limit)
        except (BakeError, ValueError) as error:  # SettingsError, ImageTargetError, extraction's
            self.report({"ERROR"}, _sentence(error))
            return False
        self._backend = backend
        self._worker = BakeWorker(self._job.make_steps, backend=backend).start()
        _running.add(self._worker)
        return True

    def _finish(self, context) -> set:
        worker, job = self._worker, self._job
        _running.discard(worker)
        try:
            result = worker.outcome()
        except BakeCancelled:
            self.report({"WARNING"}, f"AOV {job.label} bake cancelled; nothing was changed")
            return {"CANCELLED"}
        except Exception as error:
            self.report({"ERROR"}, f"AOV {job.label} bake failed: {_sentence(error)}")
            return {"CANCELLED"}
        last_renderer.update(backend=self._backend, renderer=worker.gl_renderer)
        try:
            stats = job.apply(result)
        except Exception as error:
            self.report({"ERROR"}, f"AOV {job.label} bake could not be stored: {_sentence(error)}")
            return {"CANCELLED"}
        for warning in stats.get("warnings", []):
            self.report({"WARNING"}, warning)
        seconds = time.perf_counter() - self._t0
        receivers = stats.get("receivers", job.receivers)
        where = ", ".join(stats.get("where", [])) or "nowhere"
        size = f" {job.stats['size']}" if "size" in job.stats else ""
        self.report({"INFO"}, f"AOV {job.label} bake{size}: {seconds:.2f} s, {job.triangles} triangles, "
                    f"{receivers} receivers → {where}")
        return {"FINISHED"}

    # -- blocking (background mode, scripts) -----------------------------------------------------
    def execute(self, context):
        if not self._start(context):
            return {"CANCELLED"}
        self._worker.join()  # its outcome (result or error) is read in _finish
        return self._finish(context)

    # -- modal (UI) ------------------------------------------------------------------------------
    def invoke(self, context, event):
        if not runs_modal(context):
            return self.execute(context)
        if not self._start(context):
            return {"CANCELLED"}
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.progress_begin(0, 100)
        wm.modal_handler_add(self)
        self._status(context)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        try:
            return self._modal(context, event)
        except BaseException:
            self.cancel(context)  # never leave a timer, a progress bar or a worker behind
            raise

    def _modal(self, context, event):
        if event.type == "ESC" and event.value == "PRESS":
            # Esc discards the bake even when its last step has just ended: nothing changes
            self._worker.cancel()
            _running.discard(self._worker)
            self._end_modal(context)
            self.report({"WARNING"}, f"AOV {self._job.label} bake cancelled; nothing was changed")
            return {"CANCELLED"}
        if event.type == "TIMER":
            if self._worker.done:
                self._end_modal(context)
                return self._finish(context)
            self._status(context)
        return {"PASS_THROUGH"}

    def cancel(self, context):
        """Blender ends the operator (a file is loaded, the window closes): stop and clean up."""
        self._worker.cancel()
        _running.discard(self._worker)
        self._end_modal(context)

    def _status(self, context):
        fraction, _text = self._worker.progress()
        context.window_manager.progress_update(int(fraction * 100))
        if context.workspace is not None:
            context.workspace.status_text_set(f"AOV {self._job.label} bake: {self._worker.status_text()}"
                                              " · Esc to cancel")

    def _end_modal(self, context):
        wm = context.window_manager
        if getattr(self, "_timer", None) is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        if context.workspace is not None:
            context.workspace.status_text_set(None)


def _sentence(error) -> str:
    text = str(error).strip() or type(error).__name__
    text = text[0].upper() + text[1:]
    return text if text.endswith(".") else text + "."


class AOV_OT_bake_camera(_BakeOperator, bpy.types.Operator):
    """Bake noise-free ambient occlusion of the camera's view into a float image and/or an EXR"""
    bl_idname = "aov.bake_camera"
    bl_label = "Bake Camera Pass"
    prepare = staticmethod(prepare_camera)


class AOV_OT_bake_vertex(_BakeOperator, bpy.types.Operator):
    """Bake noise-free ambient occlusion into a colour attribute of the selected meshes"""
    bl_idname = "aov.bake_vertex"
    bl_label = "Bake to Vertex Colours"
    prepare = staticmethod(prepare_vertex)


class AOV_OT_bake_texture(_BakeOperator, bpy.types.Operator):
    """Bake noise-free ambient occlusion into the UV layout of the selected meshes"""
    bl_idname = "aov.bake_texture"
    bl_label = "Bake to Texture"
    prepare = staticmethod(prepare_texture)


def stop_all():
    """Cancel running bakes (unregister): their threads end and release their contexts."""
    while _running:
        _running.pop().cancel()


CLASSES = (AOV_OT_bake_camera, AOV_OT_bake_vertex, AOV_OT_bake_texture)

# the operator that bakes each Scene.aov.target
OPERATOR_OF_TARGET = {"CAMERA": AOV_OT_bake_camera.bl_idname, "VERTEX": AOV_OT_bake_vertex.bl_idname,
                      "TEXTURE": AOV_OT_bake_texture.bl_idname}
