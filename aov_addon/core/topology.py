"""Mesh topology on plain index arrays: which corners are one vertex, which faces belong to closed
surfaces.

bpy cannot be imported here. Sidedness is decided per connected surface, so a closed column inside
an otherwise open mesh (Sibenik is one open mesh) is still one-sided.
"""
from __future__ import annotations

import numpy as np


def _mix(z: np.ndarray, scratch: np.ndarray) -> None:
    """splitmix64's finaliser, in place: every bit of z (uint64) reaches every bit of the result.
    scratch: a uint64 array of z's shape (on millions of corners the temporaries cost most)."""
    np.right_shift(z, np.uint64(30), out=scratch)
    z ^= scratch
    z *= np.uint64(0xBF58476D1CE4E5B9)
    np.right_shift(z, np.uint64(27), out=scratch)
    z ^= scratch
    z *= np.uint64(0x94D049BB133111EB)
    np.right_shift(z, np.uint64(31), out=scratch)
    z ^= scratch


def corner_keys(corners: np.ndarray) -> np.ndarray:
    """(...) uint64 hash of each corner (..., 3) float64's coordinate bits: equal positions give
    equal keys (−0.0 as 0.0), different ones collide as rarely as random 64-bit keys (a product of
    the words alone does not: grid coordinates collided; callers that must not merge positions
    compare them too)."""
    c = np.asarray(corners, dtype=np.float64)
    key = np.add(c[..., 0], 0.0).view(np.uint64)     # + 0.0: −0.0 as 0.0
    word = np.empty_like(key)
    scratch = np.empty_like(key)
    with np.errstate(over="ignore"):
        _mix(key, scratch)
        for axis in (1, 2):
            np.add(c[..., axis], 0.0, out=word.view(np.float64))
            key ^= word
            _mix(key, scratch)
    return key


def weld(corners: np.ndarray, keys: np.ndarray | None = None) -> np.ndarray:
    """(k,) int64: an id of each corner (k, 3) float64 by its exact position, the same for equal
    positions (a soup's corners of one mesh vertex), never for different ones: sorted by
    ``corner_keys`` (keys: theirs where the caller has them), a new id wherever the position
    changes."""
    corners = np.asarray(corners, dtype=np.float64).reshape(-1, 3) + 0.0
    if len(corners) == 0:
        return np.zeros(0, np.int64)
    keys = corner_keys(corners) if keys is None else np.asarray(keys).reshape(-1)
    order = np.argsort(keys, kind="stable")
    ordered = corners[order]
    new = np.ones(len(order), bool)
    new[1:] = (ordered[1:] != ordered[:-1]).any(axis=1)
    ids = np.empty(len(order), np.int64)
    ids[order] = np.cumsum(new) - 1
    return ids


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
