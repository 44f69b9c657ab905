"""Small scenes built from plain arrays, for tests that need no Blender."""
from __future__ import annotations

import numpy as np

from aov_addon.core.soup import CameraParams, TriangleSoup


def box_triangles(centre, size, rotation_z=0.0) -> np.ndarray:
    """(12, 3, 3) float64 closed box, outward winding."""
    c = np.asarray(centre, dtype=np.float64)
    s = np.asarray(size, dtype=np.float64) / 2
    corners = np.array([[x, y, z] for z in (-1, 1) for y in (-1, 1) for x in (-1, 1)], dtype=np.float64) * s
    cz, sz = np.cos(rotation_z), np.sin(rotation_z)
    rot = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    corners = corners @ rot.T + c
    faces = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    tris = []
    for a, b, cc, d in faces:
        tris.append([corners[a], corners[b], corners[cc]])
        tris.append([corners[a], corners[cc], corners[d]])
    return np.array(tris)


def quad_triangles(centre, half_x, half_y) -> np.ndarray:
    """(2, 3, 3) float64 horizontal quad facing +z."""
    c = np.asarray(centre, dtype=np.float64)
    a = c + [-half_x, -half_y, 0]
    b = c + [half_x, -half_y, 0]
    cc = c + [half_x, half_y, 0]
    d = c + [-half_x, half_y, 0]
    return np.array([[a, b, cc], [a, cc, d]])


def boxes_soup(offset=(0.0, 0.0, 0.0), scale=1.0) -> TriangleSoup:
    floor = quad_triangles((0, 0, 0), 4, 4)
    boxes = [box_triangles((0.0, 0.0, 0.5), (1, 1, 1)),
             box_triangles((1.5, 0.25, 0.375), (0.75, 0.75, 0.75), 0.5),
             box_triangles((-1.25, 1.0, 0.875), (0.5, 0.5, 0.5))]  # floating 0.625 above the floor
    soups = [TriangleSoup.from_positions(floor * scale + offset, two_sided=True, names=["floor"])]
    for i, b in enumerate(boxes):
        soups.append(TriangleSoup.from_positions(b * scale + offset, two_sided=False, names=[f"box{i}"]))
    return TriangleSoup.concatenate(soups)


def look_at(eye, target, up=(0, 0, 1)) -> np.ndarray:
    """(4, 4) float64 camera world matrix looking from eye to target (camera −Z forward)."""
    eye = np.asarray(eye, dtype=np.float64)
    f = np.asarray(target, dtype=np.float64) - eye
    f /= np.linalg.norm(f)
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = r, u, -f, eye
    return m


def boxes_camera(width=64, height=36, offset=(0.0, 0.0, 0.0), scale=1.0, **kw) -> CameraParams:
    eye = np.array([4.0, -5.0, 4.0]) * scale + offset
    target = np.array([0.0, 0.0, 0.3]) * scale + offset
    return CameraParams(look_at(eye, target), width=width, height=height, clip_start=0.1 * scale,
                        clip_end=100.0 * scale, **kw)


def point_triangle_distance(points, tris) -> np.ndarray:
    """(r, t) float64 exact distance from each point (r, 3) to each closed, filled triangle
    (t, 3, 3): the plane's distance where the point projects inside, else the nearest edge as a
    closed segment (tests/reference_integrals.py's mpmath rule, vectorised)."""
    p = np.asarray(points, dtype=np.float64)[:, None, :]                      # (r, 1, 3)
    v = np.asarray(tris, dtype=np.float64)[None]                              # (1, t, 3, 3)
    a, b, c = v[..., 0, :], v[..., 1, :], v[..., 2, :]
    e1, e2 = b - a, c - a
    cr = np.cross(e1, e2)
    c2 = np.einsum("...k,...k", cr, cr)
    w = p - a
    safe = np.where(c2 > 0, c2, 1.0)
    s = np.einsum("...k,...k", np.cross(w, e2), cr) / safe
    t = np.einsum("...k,...k", np.cross(e1, w), cr) / safe
    plane = np.abs(np.einsum("...k,...k", cr, w)) / np.sqrt(safe)
    seg = np.min([_segment_distance(p, q0, q1) for q0, q1 in ((a, b), (b, c), (c, a))], axis=0)
    inside = (c2 > 0) & (s >= 0) & (t >= 0) & (s + t <= 1)
    return np.where(inside, plane, seg)


def _segment_distance(p, q0, q1):
    d = q1 - q0
    dd = np.einsum("...k,...k", d, d)
    u = np.clip(np.einsum("...k,...k", p - q0, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    return np.linalg.norm(p - (q0 + u[..., None] * d), axis=-1)
