# Put first on PYTHONPATH, this makes `import bpy` fail as on a machine without it (scripts/test.sh
# runs the fast suite so once: every test passes or skips, none fails for want of Blender).
raise ModuleNotFoundError("No module named 'bpy' (tests/without_bpy hides it)", name="bpy")
