"""Receiver objects → ``core.bake_targets.ReceiverMesh`` (evaluated mesh, world space, float64).

Thin: reads arrays with ``foreach_get`` and places them in the world exactly as ``extract`` places
the occluders (float64 matrix applied to the float32 local coordinates; normals by the cofactor
matrix), so a receiver lies on its own triangles to the last bits.
"""
from __future__ import annotations

import bpy
import numpy as np

from ..core.bake_targets import ReceiverMesh
from ..core.errors import AOVError
from ..core.transform import normal_matrix
from .extract import object_settings

__all__ = ["TargetError", "find_objects", "read_receiver", "topology_matches", "link_to_soup"]


class TargetError(AOVError, ValueError):
    """A receiver object that cannot be baked, with a sentence that says what to change."""


def find_objects(names) -> list:
    """The mesh objects named ``names`` (an iterable of str), in that order; clear errors."""
    out = []
    for name in names:
        obj = bpy.data.objects.get(name)
        if obj is None:
            raise TargetError(f"no object named {name!r}")
        if obj.type != "MESH":
            kind = obj.type.lower()
            raise TargetError(f"object {name!r} is {'an' if kind[0] in 'aeiou' else 'a'} {kind}, not a mesh; "
                              "only meshes can be baked")
        if obj in out:
            raise TargetError(f"object {name!r} is given twice")
        out.append(obj)
    if not out:
        raise TargetError("no receiver objects given")
    return out


def _matrix(obj_eval) -> np.ndarray:
    mw = obj_eval.matrix_world
    return np.array([*mw[0], *mw[1], *mw[2], *mw[3]], dtype=np.float64).reshape(4, 4)


def mesh_arrays(mesh) -> dict:
    """co (v, 3) float32, corner_vertex (l,) int32, corner_normals (l, 3) float32, triangles (t, 3)
    int32 corners of the loop triangles, of any mesh. The normals are Blender's corner normals, not
    the one per vertex Cycles shades with (``shading.shading_normals``, which the camera pass
    reads): against Cycles' AO bake of every Sibenik vertex they measured closer (0.0297 against
    0.0368; the floor's 1024² texture 0.0014 either way), though Cycles' normal bake follows that
    rule there too (docs/accuracy.md)."""
    nv, nl, nt = len(mesh.vertices), len(mesh.loops), len(mesh.loop_triangles)
    co = np.empty(nv * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    corner_vertex = np.empty(nl, dtype=np.int32)
    mesh.loops.foreach_get("vertex_index", corner_vertex)
    normals = np.empty(nl * 3, dtype=np.float32)
    if nl:
        mesh.corner_normals.foreach_get("vector", normals)
    tri = np.empty(nt * 3, dtype=np.int32)
    mesh.loop_triangles.foreach_get("loops", tri)
    return {"co": co.reshape(nv, 3), "corner_vertex": corner_vertex,
            "corner_normals": normals.reshape(nl, 3), "triangles": tri.reshape(nt, 3)}


def read_uv(mesh, uv_name: str, object_name: str) -> np.ndarray:
    """(l, 2) float32 UV of each corner in the UV map ``uv_name``; a clear error when missing."""
    layer = mesh.uv_layers.get(uv_name)
    if layer is None:
        have = ", ".join(repr(u.name) for u in mesh.uv_layers) or "none"
        raise TargetError(f"object {object_name!r} has no UV map {uv_name!r} (its UV maps: {have}); "
                          "add one (UV Editing) or pass --uv with an existing name")
    uv = np.empty(len(mesh.loops) * 2, dtype=np.float32)
    layer.uv.foreach_get("vector", uv)
    return uv.reshape(-1, 2)


def read_receiver(obj, depsgraph, uv_name: str | None = None, tangents: bool = False):
    """(ReceiverMesh of the evaluated object in world space, its evaluated arrays dict);
    ``tangents``: with its corner tangents of ``uv_name`` (Blender's MikkTSpace, as its normal maps use)."""
    obj_eval = obj.evaluated_get(depsgraph)
    mesh = obj_eval.to_mesh()
    try:
        arrays = mesh_arrays(mesh)
        uv = read_uv(mesh, uv_name, obj.name) if uv_name is not None else None
        corner_tangents = _tangents(mesh, uv_name, obj.name) if tangents else None
    finally:
        obj_eval.to_mesh_clear()
    m = _matrix(obj_eval)
    a, t = m[:3, :3], m[:3, 3]
    positions = arrays["co"].astype(np.float64) @ a.T + t
    normals = _unit(arrays["corner_normals"].astype(np.float64) @ normal_matrix(a)[0].T)
    if corner_tangents is not None:   # a surface direction: it moves with the matrix itself
        sign = corner_tangents[:, 3] * np.sign(np.linalg.det(a) or 1.0)
        corner_tangents = np.c_[_unit(corner_tangents[:, :3] @ a.T), sign].astype(np.float32)
    _, _, receives = object_settings(obj)
    receiver = ReceiverMesh(obj.name, positions, arrays["corner_vertex"], normals.astype(np.float32),
                            arrays["triangles"], uv, receives, corner_tangents=corner_tangents)
    return receiver, arrays


def _unit(v: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(v, axis=1, keepdims=True)
    return np.divide(v, length, out=np.zeros_like(v), where=length > 0)


def _tangents(mesh, uv_name: str, name: str) -> np.ndarray:
    """(l, 4) float64 object-space MikkTSpace tangents (xyz, bitangent sign) of the UV map."""
    try:
        mesh.calc_tangents(uvmap=uv_name)
    except RuntimeError as error:   # n-gons: MikkTSpace takes triangles and quads
        raise TargetError(f"object {name!r}: no tangents for its UV map {uv_name!r} ({str(error).strip()}); "
                          "triangulate its n-gons, or bake the bent normals in world space") from None
    n = len(mesh.loops)
    tangent = np.empty(n * 3, dtype=np.float32)
    sign = np.empty(n, dtype=np.float32)
    mesh.loops.foreach_get("tangent", tangent)
    mesh.loops.foreach_get("bitangent_sign", sign)
    return np.c_[tangent.reshape(n, 3).astype(np.float64), sign]


def topology_matches(obj, arrays: dict) -> bool:
    """True when the evaluated mesh has the original mesh's vertices and corners (only deforming
    modifiers): its values can be written onto the original mesh one to one."""
    me = obj.data
    if len(me.vertices) != len(arrays["co"]) or len(me.loops) != len(arrays["corner_vertex"]):
        return False
    corner_vertex = np.empty(len(me.loops), dtype=np.int32)
    me.loops.foreach_get("vertex_index", corner_vertex)
    return bool(np.array_equal(corner_vertex, arrays["corner_vertex"]))


def topology_message(obj, arrays: dict) -> str:
    mods = [f"{m.name} ({m.type.replace('_', ' ').title()})" for m in obj.modifiers if m.show_render]
    return (f"object {obj.name!r}: its modifiers ({', '.join(mods) or 'none'}) change its topology "
            f"({len(obj.data.vertices)} → {len(arrays['co'])} vertices, {len(obj.data.loops)} → "
            f"{len(arrays['corner_vertex'])} corners), so its vertex colours cannot be mapped back to "
            "the mesh; apply the modifiers (Object > Apply > Visual Geometry to Mesh), disable them for "
            "renders (bakes see the scene as a render does), or bake a texture instead")


def link_to_soup(meshes, soup) -> None:
    """Set each receiver's ``object_index`` to its object's entry in the occluders' soup (−1 when
    it casts nothing): its own faces never count as a coincident foreign face."""
    index = {name: i for i, name in enumerate(soup.object_names)}
    for mesh in meshes:
        mesh.object_index = int(index.get(mesh.name, -1))
