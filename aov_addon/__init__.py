"""AOV for Blender: analytic ambient occlusion bakes (Ambient Occlusion Volumes, McGuire 2010).

``core/`` is the engine (numpy, moderngl, OpenImageIO; no bpy); ``blender/`` turns Blender data into
its plain arrays and settings. ``register``/``unregister`` are what Blender calls.
"""

_cli_handles = []


def _cli_command(argv):
    from .cli import main
    return main(argv)


def register():
    import bpy
    if hasattr(bpy.utils, "register_cli_command"):
        _cli_handles.append(bpy.utils.register_cli_command("aov", _cli_command))


def unregister():
    import bpy
    while _cli_handles:
        bpy.utils.unregister_cli_command(_cli_handles.pop())
