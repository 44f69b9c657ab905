"""AOV for Blender: analytic ambient occlusion bakes (Ambient Occlusion Volumes, McGuire 2010).

``core/`` is the engine (numpy, moderngl, OpenImageIO; no bpy); ``blender/`` turns Blender data into
its plain arrays and settings, and holds the add-on (``blender/addon.py``). ``register``/
``unregister`` are what Blender calls; bpy is imported only by them, so ``python -m aov_addon``
and the engine's tests import this package without Blender.
"""


def register():
    from .blender import addon
    addon.register()


def unregister():
    from .blender import addon
    addon.unregister()
