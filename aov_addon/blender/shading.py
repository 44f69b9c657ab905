"""A mesh's shading normals as Cycles renders them (``core.shading_normals``), read once with
``foreach_get``."""
from __future__ import annotations

import numpy as np

from ..core.shading_normals import cycles_corner_normals, split_edges

__all__ = ["shading_normals"]


def _bools(mesh, name: str, count: int) -> np.ndarray:
    values = np.zeros(count, dtype=bool)
    attribute = mesh.attributes.get(name)
    if attribute is not None and count:
        attribute.data.foreach_get("value", values)
    return values


def shading_normals(mesh, corner_edge: np.ndarray | None = None,
                    tri_corners: np.ndarray | None = None) -> np.ndarray:
    """(l, 3) float32 the normal Cycles shades each corner of ``mesh`` (an evaluated mesh) with:
    Blender's corner normals, but where its normals are per corner, one per vertex once the split
    edges are split (``core.shading_normals``). corner_edge (l,), tri_corners (t·3,): its loops'
    edge indices and its loop triangles' loops where the caller has read them."""
    nl = len(mesh.loops)
    corner_normals = np.empty(nl * 3, dtype=np.float32)
    if nl:
        mesh.corner_normals.foreach_get("vector", corner_normals)
    corner_normals = corner_normals.reshape(nl, 3)
    if nl == 0 or getattr(mesh, "normals_domain", "CORNER") != "CORNER":
        return corner_normals   # per vertex or per face: Cycles' normals are Blender's
    nf, ne = len(mesh.polygons), len(mesh.edges)
    corner_vert = np.empty(nl, dtype=np.int32)
    mesh.loops.foreach_get("vertex_index", corner_vert)
    if corner_edge is None:
        corner_edge = np.empty(nl, dtype=np.int32)
        mesh.loops.foreach_get("edge_index", corner_edge)
    face_start = np.empty(nf, dtype=np.int32)
    mesh.polygons.foreach_get("loop_start", face_start)
    face_size = np.empty(nf, dtype=np.int32)
    mesh.polygons.foreach_get("loop_total", face_size)
    edge_verts = np.empty(ne * 2, dtype=np.int32)
    mesh.edges.foreach_get("vertices", edge_verts)
    if tri_corners is None:
        tri_corners = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int32)
        mesh.loop_triangles.foreach_get("loops", tri_corners)
    split = split_edges(_bools(mesh, "sharp_edge", ne), _bools(mesh, "sharp_face", nf), corner_edge, face_size)
    return cycles_corner_normals(corner_normals, corner_vert, corner_edge, face_start, face_size, split,
                                 edge_verts.reshape(ne, 2), tri_corners.reshape(-1, 3))
