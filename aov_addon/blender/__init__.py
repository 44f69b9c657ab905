"""Blender-facing layer: reads Blender data into the plain arrays of ``aov_addon.core``."""
