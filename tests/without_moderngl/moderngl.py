# Put first on PYTHONPATH, this makes `import moderngl` fail as in a Blender with the wheel-free
# extension (tests/test_gpu_path.py: the bake then runs on Blender's own gpu module).
raise ModuleNotFoundError("No module named 'moderngl' (tests/without_moderngl hides it)", name="moderngl")
