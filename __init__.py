"""Blender extension entry point: Blender loads the folder that holds blender_manifest.toml as a
package, so this shim hands registration to ``aov_addon``."""
from .aov_addon import register, unregister  # noqa: F401
