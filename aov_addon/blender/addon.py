"""What Blender registers: every class in one tuple (dependency order), the undo handlers that
reread baked images, and the ``aov`` command line command. ``register``/``unregister`` undo each
other exactly, so enabling and disabling any number of times leaves nothing behind."""
from __future__ import annotations

import sys

import bpy

from . import images, operators, preferences, preview, properties, ui

CLASSES = (*properties.CLASSES, *preferences.CLASSES, *operators.CLASSES, *ui.CLASSES)
_register_classes, _unregister_classes = bpy.utils.register_classes_factory(CLASSES)

_cli_handles: list = []


def _flush_c_stdout():
    """Blender prints its banner through C's buffered stdout, which is flushed at exit, after the
    command's JSON line; flushing it first keeps that line the last one (POSIX)."""
    if sys.platform != "win32":
        import ctypes
        ctypes.CDLL(None).fflush(None)


def _cli_command(argv) -> int:
    from ..cli import main
    _flush_c_stdout()
    return main(argv)


def register():
    _register_classes()
    for name, handler in images.HANDLERS:
        getattr(bpy.app.handlers, name).append(handler)
    preview.register()
    if hasattr(bpy.utils, "register_cli_command"):  # Blender 4.2+
        _cli_handles.append(bpy.utils.register_cli_command("aov", _cli_command))


def unregister():
    operators.stop_all()
    preview.unregister()
    while _cli_handles:
        bpy.utils.unregister_cli_command(_cli_handles.pop())
    for name, handler in images.HANDLERS:
        handlers = getattr(bpy.app.handlers, name)
        while handler in handlers:
            handlers.remove(handler)
    _unregister_classes()
