"""The bake operators: *Bake Camera Pass*, *Bake to Vertex Colours*, *Bake to Texture*.

Each relays the job layer (``jobs.prepare``, the same bake the command line runs) and is one
operator for both worlds (``runs_modal`` decides): in the UI it runs modal, with a timer, the
window's progress bar and the status bar's text (percentage and time left), and Esc cancels; in
background mode (and from scripts with EXEC) the same operator blocks.

The bake's three parts (``core.prepared``): ``prepare`` on the main thread reads the panel's
properties once (``scene_options``) and Blender data, and checks everything; ``make_steps(ctx)``
runs on ``core.worker.BakeWorker``'s thread with its own GL context (moderngl), or on the main
thread in slices from the timer (``SteppedBake``: Blender's gpu module, ``gl_device``); ``apply(result)`` on the main
thread is the only part that changes Blender data, so a cancelled or failed bake leaves the scene
as it was, and the one undo step the operator pushes on FINISHED holds the whole result.
"""
from __future__ import annotations

import time
from dataclasses import replace

import bpy

from ..core.errors import AOVError, BakeCancelled
from ..core.worker import BakeWorker, SteppedBake
from . import gl_device, jobs
from .preferences import device_preference, last_renderer, preferences
from .scene_options import camera_view_from_scene, every_settings_from_scene, settings_from_scene, target_from_scene

# the workers of running bakes, so that unregister can stop them
_running: set = set()
# seconds of a gpu-module bake's steps per timer event (0.1 s apart): the UI stays responsive
TIMER_BUDGET = 0.05


def bake_running() -> bool:
    return bool(_running)


def runs_modal(context) -> bool:
    """Modal with progress and Esc where there is a window to show them; blocking elsewhere."""
    return not bpy.app.background and context.window is not None


def _prepare(kind: str):
    """The operator's ``prepare(context, memory_limit)``: the panel's bake ``kind``."""
    def prepare(context, memory_limit: int):
        target = target_from_scene(context, kind)
        settings = settings_from_scene(context.scene) if kind == "vertex" else every_settings_from_scene(context.scene)
        return jobs.prepare(context, target, settings, memory_limit)
    return staticmethod(prepare)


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
        except AOVError as error:  # settings, targets, images, the scene's data: one sentence
            self.report({"ERROR"}, _sentence(error))
            return False
        try:
            path = gl_device.resolve(device_preference(context), self._job.label,
                                     settings_from_scene(context.scene).compensation)
        except AOVError as error:
            self.report({"ERROR"}, _sentence(error))
            return False
        self._backend = backend if path == "moderngl" else "gpu"
        if path == "gpu":  # Blender's gpu module: the steps run on this (the main) thread
            self._worker = SteppedBake(self._job.make_steps, lambda: gl_device.create("gpu")).start()
        else:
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
        for warning in job.warnings + list(stats.get("warnings", [])):
            self.report({"WARNING"}, warning)
        try:
            self._after_apply(context, job, stats)
        except AOVError as error:
            self.report({"ERROR"}, f"AOV {job.label}: {_sentence(error)}")
            return {"CANCELLED"}
        seconds = time.perf_counter() - self._t0
        receivers = stats.get("receivers", job.receivers)
        where = ", ".join(stats.get("where", [])) or "nowhere"
        size = f" {job.stats['size']}" if "size" in job.stats else ""
        self.report({"INFO"}, f"AOV {job.label} bake{size}: {seconds:.2f} s, {job.triangles} triangles, "
                    f"{receivers} receivers → {where}")
        return {"FINISHED"}

    def _after_apply(self, context, job, stats) -> None:
        """What an operator does with an applied bake besides reporting it (none here)."""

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
            self._worker.advance(TIMER_BUDGET)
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
    prepare = _prepare("camera")


class AOV_OT_bake_vertex(_BakeOperator, bpy.types.Operator):
    """Bake noise-free ambient occlusion into a colour attribute of the selected meshes"""
    bl_idname = "aov.bake_vertex"
    bl_label = "Bake to Vertex Colours"
    prepare = _prepare("vertex")


class AOV_OT_bake_texture(_BakeOperator, bpy.types.Operator):
    """Bake noise-free ambient occlusion into the UV layout of the selected meshes"""
    bl_idname = "aov.bake_texture"
    bl_label = "Bake to Texture"
    prepare = _prepare("texture")


# the last Check against Cycles: its stats (what the panel shows and the tests read)
last_check: dict = {}
CHECK_IMAGE = "AOV Cycles Error"
CHECK_BAKE_IMAGE = "AOV Cycles Check"


class AOV_OT_check_cycles(_BakeOperator, bpy.types.Operator):
    """Bake the target, render or bake Cycles AO of the same at the Cycles Samples, and report how
    far apart they are (RMSE with Cycles' noise taken out, bias, both times), with an error map
    image for the camera and texture targets: R = AOV − Cycles, G = Cycles, B = AOV"""
    bl_idname = "aov.check_cycles"
    bl_label = "Check against Cycles"

    @staticmethod
    def prepare(context, memory_limit: int):
        kind = context.scene.aov.target.lower()
        if kind == "camera":
            # the check's own image (replaced each time); the panel's Image and File are left alone
            target = replace(camera_view_from_scene(context), image=CHECK_BAKE_IMAGE, replace=True)
        else:   # the vertex and texture bakes go where the panel says, as their Bake buttons do
            target = target_from_scene(context, kind)
        job = jobs.prepare(context, target, settings_from_scene(context.scene), memory_limit)
        job.label = f"{kind} check"
        return job

    def _after_apply(self, context, job, stats) -> None:
        from . import images
        scene, samples = context.scene, context.scene.aov.check_samples
        settings = settings_from_scene(scene)
        t0 = time.perf_counter()
        error_map = None
        if scene.aov.target == "CAMERA":
            check, error_map = jobs.compare_with_cycles(scene, camera_view_from_scene(context), settings,
                                                        stats["result"], samples)
        elif scene.aov.target == "TEXTURE":
            check, error_map = jobs.texture_check(scene, settings, stats, samples)
        else:
            check = jobs.vertex_check(scene, settings, stats, samples)
        if error_map is not None:
            images.store_image(CHECK_IMAGE, error_map, "check", overwrite=True)
        check["aov_seconds"] = round(t0 - self._t0, 6)
        last_check.clear()
        last_check.update(check)
        self.report({"INFO"}, f"AOV against Cycles at {check['samples']} samples: RMSE {check['rmse']:.4f} "
                    f"(raw {check['rmse_raw']:.4f}), bias {check['bias']:+.4f}; AOV {check['aov_seconds']:.2f} s, "
                    f"Cycles {check['cycles_seconds']:.2f} s" + (f" → image '{CHECK_IMAGE}'" if error_map is not None else ""))


def stop_all():
    """Cancel running bakes (unregister): their threads end and release their contexts."""
    while _running:
        _running.pop().cancel()


CLASSES = (AOV_OT_bake_camera, AOV_OT_bake_vertex, AOV_OT_bake_texture, AOV_OT_check_cycles)

# the operator that bakes each Scene.aov.target
OPERATOR_OF_TARGET = {"CAMERA": AOV_OT_bake_camera.bl_idname, "VERTEX": AOV_OT_bake_vertex.bl_idname,
                      "TEXTURE": AOV_OT_bake_texture.bl_idname}
