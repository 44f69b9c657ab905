"""Camera-relative geometry and culling: what the GPU receives for one view.

bpy cannot be imported here. World positions (float64) are moved into camera space in float64
and only then rounded to float32, so a scene 10 km from the origin is as exact as one at it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import camera as camera_model
from .alpha import view_tables
from .soup import CameraParams, TriangleSoup, face_normals


@dataclass
class ViewGeometry:
    """Triangles of one view, camera space.

    positions : (n, 3, 3) float32, normals : (n, 3, 3) float32 (unit), face_normals : (n, 3) float32,
    two_sided, casts, receives : (n,) bool, object_index : (n,) int32, source_index : (n,) int64
    (row in the soup); scales : (n,) float32 each triangle's distance scale as an occluder, None
    where every one is 1; falloffs : (n,) int8 its object's falloff code (``soup.OBJECT_FALLOFFS``),
    None where every one is the bake's; alpha : ``alpha.view_tables`` of its rows (what the
    G-buffer sees through), None where every one is opaque.
    """

    positions: np.ndarray
    normals: np.ndarray
    face_normals: np.ndarray
    two_sided: np.ndarray
    casts: np.ndarray
    receives: np.ndarray
    object_index: np.ndarray
    source_index: np.ndarray
    scales: np.ndarray | None = None
    falloffs: np.ndarray | None = None
    alpha: tuple | None = None


def to_camera_space(soup: TriangleSoup, cam: CameraParams, keep: np.ndarray | None = None) -> ViewGeometry:
    """Valid triangles of ``soup`` (optionally only ``keep``) in camera space."""
    mask = soup.valid.copy()
    if keep is not None:
        mask &= keep
    idx = np.nonzero(mask)[0]
    m = camera_model.camera_from_world(cam)
    rot = m[:3, :3]
    # one (3n, 3) × (3, 3) product each (a stack of n 3×3 products is a slow loop)
    pos = (soup.positions[idx].reshape(-1, 3) @ rot.T).reshape(-1, 3, 3) + m[:3, 3]
    # shading normals are float32 unit vectors: rotated and renormalized in float32
    nrm = (soup.normals[idx].reshape(-1, 3) @ rot.T.astype(np.float32)).reshape(-1, 3, 3)
    length = np.sqrt(np.einsum("nci,nci->nc", nrm, nrm))[..., None]
    fn = face_normals(pos)
    nrm = np.where(length > 1e-12, nrm / np.maximum(length, np.float32(1e-30)), fn[:, None, :])
    scales = soup.per_triangle(soup.object_scales, idx)
    return ViewGeometry(pos.astype(np.float32), nrm.astype(np.float32), fn.astype(np.float32),
                        soup.two_sided[idx], soup.casts[idx], soup.receives[idx],
                        soup.object_index[idx], idx, None if scales is None else scales.astype(np.float32),
                        soup.per_triangle(soup.object_falloffs, idx), view_tables(soup.alpha, idx))


def outside_frustum(positions: np.ndarray, planes: np.ndarray, margin: float) -> np.ndarray:
    """(n,) bool: triangles entirely more than ``margin`` outside one frustum plane.

    positions : (n, 3, 3) camera space; planes : (6, 4) unit planes, inside ≥ 0. A triangle
    outside by δ cannot occlude any visible receiver (its prism misses the frustum).
    """
    p = positions.astype(np.float64)
    d = p @ planes[:, :3].T + planes[:, 3]  # (n, 3 corners, 6 planes)
    return (d.max(axis=1) < -margin).any(axis=1)


def cull_for_camera(view: ViewGeometry, cam: CameraParams, delta: float):
    """Masks of the triangles to rasterize into the G-buffer and to extrude into prisms
    (``outside_frustum`` with margins 0 and δ, the corners' plane distances computed once)."""
    planes = camera_model.frustum_planes(cam)
    n = len(view.positions)
    # per triangle and plane, the signed distance of its corner farthest inside: (n, 6), in float32
    # (one (3n, 3) × (3, 6) product), so a triangle is culled only beyond its rounding
    distances = view.positions.reshape(-1, 3) @ planes[:, :3].T.astype(np.float32)
    inside = distances.reshape(n, 3, 6).max(axis=1) + planes[:, 3].astype(np.float32)
    scale = (float(np.abs(view.positions).max()) if n else 0.0) + float(np.abs(planes[:, 3]).max())
    slack = 1e-6 * scale
    drawn = ~(inside < -slack).any(axis=1)
    # an occluder reaches δ (times its object's distance scale) beyond its corners
    reach = np.full(n, float(delta)) if view.scales is None else delta * view.scales.astype(np.float64)
    occluders = view.casts & ~(inside < -(reach + slack)[:, None]).any(axis=1)
    return drawn, occluders
