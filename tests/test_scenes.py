"""The shared scenes' loader (tests/scenes.py): what it keeps of its imports."""
import numpy as np

import needs
from scenes import _import_obj, mesh_digest, _reset, needs_scene

bpy = needs.module("bpy")


def _corner_vertices(obj) -> np.ndarray:
    values = np.empty(len(obj.data.loops), dtype=np.int32)
    obj.data.loops.foreach_get("vertex_index", values)
    return values


@needs_scene("bunny")
def test_obj_import_keeps_one_agreed_copy_under_the_first_names():
    """An OBJ is imported until two imports agree (its corner order is not always
    the same): only one copy stays, with the first import's object and mesh names and no material
    of the dropped copies, and the next load agrees with it."""
    _reset()
    (obj,) = _import_obj("bunny")
    assert [o.name for o in bpy.data.objects] == [obj.name] == ["stanford-bunny"]
    assert len(bpy.data.meshes) == 1 and obj.data.name == obj.name
    assert all(m.users > 0 for m in bpy.data.materials)
    digest, corners = mesh_digest([obj]), _corner_vertices(obj)
    _reset()
    (again,) = _import_obj("bunny")
    assert mesh_digest([again]) == digest and np.array_equal(_corner_vertices(again), corners)
