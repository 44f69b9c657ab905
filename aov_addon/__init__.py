"""AOV for Blender."""
