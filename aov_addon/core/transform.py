"""How an object's matrix carries its normals into world space.

bpy cannot be imported here. Positions go through the matrix; normals through the inverse
transpose of its linear part, which is the cofactor matrix over the determinant. The cofactor
matrix times the determinant's sign is that up to a positive scale (normals are renormalized
after): it needs no inverse and survives a singular matrix (an object scaled to 0 on one axis).
"""
from __future__ import annotations

import numpy as np


def normal_matrix(linear: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(normal matrices (..., 3, 3), determinants (...)) of the linear parts ``linear`` (..., 3, 3)
    float64: ``normals @ m.T`` (or ``m @ normal``) gives directions to renormalize; a negative
    determinant mirrors (a triangle's winding flips)."""
    a = np.asarray(linear, dtype=np.float64)
    c0, c1, c2 = a[..., :, 0], a[..., :, 1], a[..., :, 2]
    cof = np.stack([np.cross(c1, c2), np.cross(c2, c0), np.cross(c0, c1)], axis=-1)
    det = np.einsum("...i,...i->...", c0, cof[..., :, 0])
    return cof * np.where(det < 0, -1.0, 1.0)[..., None, None], det
