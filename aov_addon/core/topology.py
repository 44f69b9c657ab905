"""Mesh topology on plain index arrays: which faces belong to closed surfaces.

bpy cannot be imported here. Sidedness is decided per connected surface, so a closed column inside
an otherwise open mesh (Sibenik is one open mesh) is still one-sided.
"""
from __future__ import annotations

import numpy as np


def connected_components(count: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(count,) int64 component label (its smallest member) of a graph with edges a[i]–b[i].

    Hooking of larger roots onto smaller ones plus pointer jumping: O(log) rounds of numpy work.
    """
    parent = np.arange(count, dtype=np.int64)
    a = np.asarray(a, dtype=np.int64)
    b = np.asarray(b, dtype=np.int64)
    while True:
        pa, pb = parent[a], parent[b]
        differ = pa != pb
        if not differ.any():
            return parent
        lo = np.minimum(pa[differ], pb[differ])
        hi = np.maximum(pa[differ], pb[differ])
        np.minimum.at(parent, hi, lo)
        while True:
            jumped = parent[parent]
            if np.array_equal(jumped, parent):
                break
            parent = jumped


def closed_faces(face_of_corner: np.ndarray, edge_of_corner: np.ndarray, face_count: int,
                 edge_count: int) -> np.ndarray:
    """(face_count,) bool: the face's connected surface is closed (every edge of it is used by
    exactly two faces). Faces connect through shared edges; loose edges are ignored."""
    face_of_corner = np.asarray(face_of_corner, dtype=np.int64)
    edge_of_corner = np.asarray(edge_of_corner, dtype=np.int64)
    uses = np.bincount(edge_of_corner, minlength=edge_count)
    open_corner = uses[edge_of_corner] != 2
    # connect each face to the first face seen on each of its edges
    first_face = np.full(edge_count, -1, dtype=np.int64)
    order = np.argsort(edge_of_corner, kind="stable")
    edges_sorted = edge_of_corner[order]
    starts = np.ones(len(order), dtype=bool)
    starts[1:] = edges_sorted[1:] != edges_sorted[:-1]
    first_face[edges_sorted[starts]] = face_of_corner[order][starts]
    label = connected_components(face_count, face_of_corner, first_face[edge_of_corner])
    open_label = np.zeros(face_count, dtype=bool)
    open_label[label[face_of_corner[open_corner]]] = True
    return ~open_label[label]
