"""Which GL path a bake runs on: Blender's own ``gpu`` module or a standalone moderngl context.

- ``gpu``: the renderers on ``gpu_gl.GpuContext`` (Blender's GPU context: the UI's, or the one
  ``gpu.init()`` makes in background mode where it exists: Blender 5.2, pip bpy 5.3). No compiled
  wheels. It runs on Blender's main thread. On the OpenGL backend the camera pass draws its prisms
  as moderngl does (depth clamp, per-instance data, image atomics: ``gpu_gl.camera_features``);
  elsewhere (Vulkan, Metal) the union rule's camera pass sends its G-buffer's receivers through
  the gather, and the Per object and Sum rules' camera pass, which needs depth clamp, is refused.
- ``moderngl``: ``core.gl_context.create_context`` on a thread of the bake's own (Blender 4.2–4.5,
  pip ``bpy`` 4.5; the faster camera pass, with image atomics).
- ``auto``: the gpu module wherever it can run the bake (the UI; background mode where
  ``gpu.init()`` exists), moderngl elsewhere.
  ``AOV_DEVICE`` (auto, gpu, moderngl) sets what auto means for a process.

bpy is imported by the callers; this module imports ``gpu`` only when asked for it.
"""
from __future__ import annotations

import os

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


def _probe(gpu) -> str:
    """'' when the gpu module can make a texture here (it has a GPU context), else why not."""
    try:
        gpu.types.GPUTexture((1, 1), format="R32F")
    except Exception as error:  # SystemError: "not available in background mode"
        return str(error).strip() or type(error).__name__
    return ""


def gpu_module_reason() -> str:
    """'' when Blender's gpu module can run a bake in this process, else why not. Where it has no
    context yet and offers ``gpu.init()`` (background mode of Blender 5.2, pip bpy 5.3), that is
    called once."""
    try:
        import gpu
    except ImportError as error:
        return f"this Blender has no gpu module ({error})"
    reason = _probe(gpu)
    if reason and hasattr(gpu, "init"):
        try:
            gpu.init()
        except Exception as error:  # no display, no driver
            return f"gpu.init() failed: {error}"
        reason = _probe(gpu)
    elif reason:
        return (f"Blender {bpy.app.version_string} has no GPU context here ({reason}; its gpu module "
                "has no init())")
    return f"Blender's gpu module has no GPU context here ({reason})" if reason else ""


def resolve(device: str, target_kind: str = "", compensation: str = "union") -> str:
    """'gpu' or 'moderngl' for a bake of ``target_kind`` with ``compensation``, the asked
    ``device`` ('auto', 'gpu', 'moderngl'); raises ``DeviceError`` with one line where none can run."""
    if device not in DEVICES:
        raise DeviceError(f"--device must be one of {', '.join(DEVICES)}, got {device!r}")
    camera_prisms = target_kind == "camera" and compensation != "union"
    if device == "auto":
        device = os.environ.get("AOV_DEVICE", "auto").lower()
        if device not in DEVICES:
            raise DeviceError(f"AOV_DEVICE must be one of {', '.join(DEVICES)}, got {device!r}")
    if device == "auto":
        reason = gpu_module_reason() or (_prisms_reason(compensation) if camera_prisms else "")
        if not reason:
            return "gpu"
        if has_moderngl():
            return "moderngl"
        raise DeviceError(f"no GL path can run the bake: moderngl is not installed and {reason}")
    if device == "moderngl":
        if not has_moderngl():
            raise DeviceError("the moderngl path needs moderngl, which this Python lacks; install the "
                              "AOV zip with wheels for this Python, or use --device gpu")
        return "moderngl"
    reason = gpu_module_reason()
    if reason:
        raise DeviceError(f"--device gpu cannot run here: {reason}")
    reason = _prisms_reason(compensation) if camera_prisms else ""
    if reason:
        raise DeviceError(f"{reason}; use the Union rule, or install the AOV zip with wheels and --device moderngl")
    return "gpu"


def _prisms_reason(compensation: str) -> str:
    """'' where the gpu module draws the camera pass's prisms (sums of each rule but the union's,
    which has its gather route), else why not."""
    import gpu
    from . import gpu_gl
    if gpu_gl.camera_features():
        return ""
    return (f"the {compensation!r} overlap rule's camera bake needs depth clamp, which Blender's gpu module "
            f"has on its OpenGL backend only (this is {gpu.platform.backend_type_get()})")


def create(path: str, backend: str | None = None):
    """A context of the resolved ``path`` ('gpu' or 'moderngl')."""
    if path == "gpu":
        from .gpu_gl import GpuContext
        return GpuContext()
    from ..core.gl_context import create_context
    return create_context(backend)
