"""Which GL path a bake runs on: Blender's own ``gpu`` module or a standalone moderngl context.

- ``gpu``: the renderers on ``gpu_gl.GpuContext`` (Blender's GPU context: the UI's, or the one
  ``gpu.init()`` makes in background mode where it exists: Blender 5.2, pip bpy 5.3). No compiled wheels. It runs on
  Blender's main thread, and the union rule's camera pass sends its G-buffer's receivers
  through the gather (no image atomics there); the Per object and Sum rules' camera pass needs
  moderngl (their prism pass uses depth clamp and per-instance data).
- ``moderngl``: ``core.gl_context.create_context`` on a thread of the bake's own (Blender 4.2–4.5,
  pip ``bpy`` 4.5; the faster camera pass, with image atomics).
- ``auto``: moderngl where it is installed (the extension zips with wheels), else the gpu module.

bpy is imported by the callers; this module imports ``gpu`` only when asked for it.
"""
from __future__ import annotations

import bpy

from ..core.errors import AOVError
from ..core.options import DEVICES


class DeviceError(AOVError, RuntimeError):
    """The GL path asked for cannot run here."""


def has_moderngl() -> bool:
    """Whether moderngl imports here (its wheels ship in the extension zips but the wheel-free one)."""
    try:
        import moderngl  # noqa: F401
    except ImportError:
        return False
    return True


def gpu_module_reason() -> str:
    """'' when Blender's gpu module can run a bake in this process, else why not."""
    try:
        import gpu
    except ImportError as error:
        return f"this Blender has no gpu module ({error})"
    if bpy.app.background:
        if not hasattr(gpu, "init"):
            return (f"Blender {bpy.app.version_string} has no GPU context in background mode "
                    "(its gpu module has no init())")
        try:
            gpu.init()
        except Exception as error:  # no display, no driver
            return f"gpu.init() failed: {error}"
    try:
        gpu.platform.backend_type_get()
    except Exception as error:
        return f"Blender's gpu module has no GPU context here ({error})"
    return ""


def resolve(device: str, target_kind: str = "", compensation: str = "union") -> str:
    """'gpu' or 'moderngl' for a bake of ``target_kind`` with ``compensation``, the asked
    ``device`` ('auto', 'gpu', 'moderngl'); raises ``DeviceError`` with one line where none can run."""
    if device not in DEVICES:
        raise DeviceError(f"--device must be one of {', '.join(DEVICES)}, got {device!r}")
    camera_prisms = target_kind == "camera" and compensation != "union"
    if device == "moderngl" or (device == "auto" and has_moderngl()):
        if not has_moderngl():
            raise DeviceError("the moderngl path needs moderngl, which this Python lacks; install the "
                              "AOV zip with wheels for this Python, or use --device gpu")
        return "moderngl"
    reason = gpu_module_reason()
    if reason:
        raise DeviceError(f"no GL path can run the bake: moderngl is not installed and {reason}"
                          if device == "auto" else f"--device gpu cannot run here: {reason}")
    if camera_prisms:
        raise DeviceError(f"the {compensation!r} overlap rule's camera bake needs the moderngl path "
                          "(depth clamp and per-instance data); use the Union rule, or install the AOV "
                          "zip with wheels and --device moderngl")
    return "gpu"


def create(path: str, backend: str | None = None):
    """A context of the resolved ``path`` ('gpu' or 'moderngl')."""
    if path == "gpu":
        from .gpu_gl import GpuContext
        return GpuContext()
    from ..core.gl_context import create_context
    return create_context(backend)
