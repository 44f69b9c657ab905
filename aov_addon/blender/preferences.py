"""Add-on preferences: the GL device bakes run on, the context backend, a GPU memory limit.

The preferences' ``bl_idname`` is the add-on's module name, which Blender chooses at install time
(``bl_ext.REPO.aov``); it is computed from ``__package__``, never written out.
"""
from __future__ import annotations

import sys

import bpy
from bpy.props import EnumProperty, IntProperty

# this file is ADDON.aov_addon.blender.preferences; the add-on is ADDON (or aov_addon itself when
# the package is imported directly, as the tests do)
_PARTS = __package__.split(".")
ADDON_ID = ".".join(_PARTS[:-2]) or _PARTS[0]

DEFAULT_MEMORY_MB = 2048

# the last renderer string seen by a bake or by "Check GPU"; module state, never saved in a file
last_renderer = {"backend": None, "renderer": ""}


def backend_items(_self=None, _context=None):
    items = [("AUTO", "Automatic", "EGL on Linux, the platform's own context elsewhere")]
    if sys.platform.startswith("linux"):
        items += [("egl", "EGL", "Headless EGL (works without a display; Mesa or the GPU driver)"),
                  ("default", "GLX", "The X11 context of the display")]
    return items


def backend_name(choice: str) -> str:
    """The ``gl_context.create_context`` backend of a preference choice."""
    if choice == "AUTO":
        return "egl" if sys.platform.startswith("linux") else "default"
    return choice


DEVICE_ITEMS = [
    ("AUTO", "Automatic", "moderngl where this install has it (the zips with wheels), else Blender's "
     "own gpu module"),
    ("GPU", "Blender GPU Module", "Blender's own GPU context (no wheels); the bake's steps run on the "
     "main thread between redraws; the Union rule's camera pass goes through the gather"),
    ("MODERNGL", "moderngl", "A standalone OpenGL 4.1 context on a thread of the bake's own"),
]


class AOVPreferences(bpy.types.AddonPreferences):
    bl_idname = ADDON_ID

    device: EnumProperty(
        name="Bake Device", items=DEVICE_ITEMS, default="AUTO",
        description="Which GL path bakes run on (the command line's --device)")

    backend: EnumProperty(
        name="GL Context", items=backend_items(),
        description="How bakes create their offscreen OpenGL 4.1 context (each bake runs on its "
        "own thread with its own context, apart from Blender's drawing)")
    memory_limit_mb: IntProperty(
        name="GPU Memory Limit", default=DEFAULT_MEMORY_MB, min=64, max=262144, subtype="NONE",
        description="Most GPU memory in MB one bake may use; a bake that would need more stops "
        "before it starts and says so, and volume batches are sized to fit")

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.prop(self, "device")
        layout.prop(self, "backend")
        layout.prop(self, "memory_limit_mb")
        row = layout.row()
        renderer = last_renderer["renderer"] or "not checked yet"
        row.label(text=f"GL device: {renderer}")
        row.operator("aov.check_gpu", text="Check", icon="FILE_REFRESH")


def preferences(context=None):
    """(backend for create_context, memory limit in bytes), with defaults when the add-on was
    registered without Blender's add-on system (a direct import)."""
    context = context or bpy.context
    addon = context.preferences.addons.get(ADDON_ID)
    prefs = addon.preferences if addon is not None else None
    if prefs is None:
        return backend_name("AUTO"), DEFAULT_MEMORY_MB * 2**20
    return backend_name(prefs.backend), int(prefs.memory_limit_mb) * 2**20


def device_preference(context=None) -> str:
    """'auto', 'gpu' or 'moderngl' (``gl_device.resolve``), 'auto' without the add-on's preferences."""
    context = context or bpy.context
    addon = context.preferences.addons.get(ADDON_ID)
    prefs = addon.preferences if addon is not None else None
    return "auto" if prefs is None else prefs.device.lower()


class AOV_OT_check_gpu(bpy.types.Operator):
    """Create a GL context the way bakes do and show its renderer"""
    bl_idname = "aov.check_gpu"
    bl_label = "Check GL Device"
    bl_options = {"INTERNAL"}

    def execute(self, context):
        from ..core.worker import BakeWorker, SteppedBake
        from . import gl_device
        backend, _limit = preferences(context)
        try:
            path = gl_device.resolve(device_preference(context))
        except gl_device.DeviceError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        if path == "gpu":
            backend = "gpu"
            worker = SteppedBake(lambda ctx: iter(()), lambda: gl_device.create("gpu")).start()
        else:
            worker = BakeWorker(lambda ctx: iter(()), backend=backend, name="aov-check-gpu").start()
        try:
            worker.wait()
        except Exception as error:
            self.report({"ERROR"}, f"No OpenGL 4.1 context: {error}")
            return {"CANCELLED"}
        last_renderer.update(backend=backend, renderer=worker.gl_renderer)
        self.report({"INFO"}, f"GL device: {worker.gl_renderer}")
        return {"FINISHED"}


CLASSES = (AOVPreferences, AOV_OT_check_gpu)
