"""The one place that creates GL contexts: moderngl standalone over EGL (headless).

bpy cannot be imported here.
"""
from __future__ import annotations

import os

from .errors import AOVError

REQUIRED_GL = 410


class GLUnavailable(AOVError, RuntimeError):
    """No OpenGL context of the version the bake needs could be made."""


def create_context(backend: str | None = None):
    """A standalone moderngl context with GL ≥ 4.1 core.

    ``backend``: 'egl' (default; headless, what CI's Mesa llvmpipe offers) or None for the platform
    default (GLX/WGL/CGL). ``AOV_GL_BACKEND`` overrides the default.
    """
    try:
        import moderngl
    except ImportError as error:  # optional dependency: fail only when used
        import sys
        py = f"{sys.version_info[0]}.{sys.version_info[1]}"
        raise GLUnavailable(
            f"moderngl is not installed for this Python ({py}: {error}); install the AOV extension "
            f"zip of Python {py} (bash scripts/build_extension.sh --python {py} --blender-min 4.2.0 "
            "builds it; README › Install), or pip install moderngl") from error
    backend = backend or os.environ.get("AOV_GL_BACKEND", "egl")
    kwargs = {"require": REQUIRED_GL}
    if backend and backend != "default":
        kwargs["backend"] = backend
    try:
        return moderngl.create_standalone_context(**kwargs)
    except Exception as error:
        raise GLUnavailable(
            f"could not create an OpenGL {REQUIRED_GL // 100}.{REQUIRED_GL % 100 // 10} context "
            f"(backend {backend!r}): {error}. On Linux install libegl1 and libgl1-mesa-dri.") from error


def renderer_string(ctx) -> str:
    info = ctx.info
    return f"{info.get('GL_RENDERER', '?')} | {info.get('GL_VERSION', '?')}"


def check_errors(ctx, where: str = "") -> None:
    """Raise if GL has a pending error (tests call this after every pass)."""
    error = ctx.error
    if error != "GL_NO_ERROR":
        raise RuntimeError(f"GL error {error} {where}".strip())
