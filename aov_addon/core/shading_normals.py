"""The normal Cycles shades each face corner with, from a mesh's corner normals.

bpy cannot be imported here. Cycles keeps one shading normal per vertex and interpolates it across
each triangle. For a mesh whose normals are per corner (custom normals, sharp edges: Blender's
normals domain 'CORNER'), it first splits the mesh at its split edges (the edges marked sharp and
every edge of a face marked flat), so that each side of a crease gets its own vertex, then writes
each corner's normal onto its vertex, loop triangle by loop triangle: the last one written wins
(Blender 4.2–5.x, ``intern/cycles/blender/mesh.cc``, ``create_mesh``). Where a vertex's corners
have different normals without a split edge between them, Cycles shades all of them with that one
normal, and Blender's own corner normals (the viewport's) differ from what Cycles renders: fans of
faces that meet at a vertex but share no edge there (a wall standing on a floor at a T-junction),
or custom normals that differ inside one smooth fan. On the Sibenik cathedral such corners held
two thirds of the camera pass's error against Cycles (3 % of its pixels; docs/accuracy.md).

``cycles_corner_normals`` reproduces that rule: the corners of a vertex that touches a split edge
are grouped by the faces they reach through edges that are not split (Blender's edge split makes
one vertex per such group; a vertex on no split edge stays one vertex), and each group takes the
normal of its corner written last.

Arrays: corner_normals (l, 3) float32; corner_vert, corner_edge (l,) int (the edge from the
corner's vertex to the next corner's); face_start, face_size (f,) int; split (e,) bool;
edge_verts (e, 2) int; tri_corners (t, 3) int, the loop triangles' corners in Blender's order.
"""
from __future__ import annotations

import numpy as np


def split_edges(sharp_edge: np.ndarray, sharp_face: np.ndarray, corner_edge: np.ndarray,
                face_size: np.ndarray) -> np.ndarray:
    """(e,) bool the edges Cycles splits before it writes vertex normals: the sharp ones (e,) and
    every edge of a flat face (sharp_face (f,))."""
    split = np.array(sharp_edge, dtype=bool, copy=True)
    flat_corners = np.repeat(np.asarray(sharp_face, dtype=bool), face_size)
    split[corner_edge[flat_corners]] = True
    return split


def corner_groups(corner_vert: np.ndarray, corner_edge: np.ndarray, face_start: np.ndarray,
                  face_size: np.ndarray, split: np.ndarray, edge_verts: np.ndarray) -> np.ndarray:
    """(l,) int64 a label per corner, equal for the corners that end up on one vertex once the
    split edges are split."""
    corners = len(corner_vert)
    corner_vert = np.asarray(corner_vert, dtype=np.int64)
    vertices = int(corner_vert.max(initial=-1)) + 1
    corner_edge = np.asarray(corner_edge, dtype=np.int64)
    face_start = np.asarray(face_start, dtype=np.int64)
    face_size = np.asarray(face_size, dtype=np.int64)
    face = np.repeat(np.arange(len(face_size)), face_size)
    previous = face_start[face] + (np.arange(corners) - face_start[face] - 1) % face_size[face]
    # each corner touches its own edge and its predecessor's, both at its vertex: corners at the
    # same vertex of the same edge are joined unless that edge is split
    edge = np.concatenate([corner_edge, corner_edge[previous]])
    corner = np.tile(np.arange(corners, dtype=np.int64), 2)
    kept = ~split[edge]
    edge, corner = edge[kept], corner[kept]
    key = edge * vertices + corner_vert[corner]   # (edge, vertex) as one number
    order = np.argsort(key, kind="stable")
    key, corner = key[order], corner[order]
    joined = key[1:] == key[:-1]
    a, b = corner[:-1][joined], corner[1:][joined]
    label = np.arange(corners, dtype=np.int64)
    while True:
        low = np.minimum(label[a], label[b])
        new = label.copy()
        np.minimum.at(new, a, low)
        np.minimum.at(new, b, low)
        new = new[new]   # each label is a corner of its group with a lower index: jump to its label
        if np.array_equal(new, label):
            break
        label = new
    touches = np.zeros(vertices, dtype=bool)
    touches[np.asarray(edge_verts)[split].ravel()] = True
    # a vertex on no split edge is not split, whatever its fans: one group, labelled past the corners
    return np.where(touches[corner_vert], label, corners + corner_vert)


def cycles_corner_normals(corner_normals: np.ndarray, corner_vert: np.ndarray, corner_edge: np.ndarray,
                          face_start: np.ndarray, face_size: np.ndarray, split: np.ndarray,
                          edge_verts: np.ndarray, tri_corners: np.ndarray) -> np.ndarray:
    """(l, 3) float32 each corner's normal as Cycles shades it (module doc)."""
    corner_normals = np.asarray(corner_normals, dtype=np.float32).reshape(-1, 3)
    if len(corner_normals) == 0:
        return corner_normals.copy()
    groups = corner_groups(corner_vert, corner_edge, face_start, face_size, np.asarray(split, dtype=bool),
                           edge_verts)
    flat = np.asarray(tri_corners, dtype=np.int64).ravel()
    written = np.full(len(corner_normals), -1, dtype=np.int64)
    np.maximum.at(written, flat, np.arange(len(flat)))   # each corner's last write
    _, group = np.unique(groups, return_inverse=True)
    last = np.full(group.max() + 1, -1, dtype=np.int64)
    np.maximum.at(last, group, written)
    # a group none of whose corners is in a triangle keeps its own normals
    winner = np.where(last[group] >= 0, flat[np.maximum(last[group], 0)], np.arange(len(corner_normals)))
    return corner_normals[winner]
