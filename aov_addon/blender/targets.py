"""The vertex and texture bakes the operators call (``operators.prepare_vertex``/``prepare_texture``).

Each ``prepare_*`` reads and checks Blender data on the main thread and returns an
``operators.PreparedBake``; see ``vertex_bake`` and ``texture_bake``.
"""
from .texture_bake import prepare_texture_bake, run_prepared
from .vertex_bake import prepare_vertex_bake

__all__ = ["prepare_vertex_bake", "prepare_texture_bake", "run_prepared"]
