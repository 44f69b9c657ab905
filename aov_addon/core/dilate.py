"""Margin for baked textures: extend the covered texels outwards, as Cycles' "Extend" margin does.

bpy cannot be imported here. Mip maps and bilinear filtering read texels beyond a UV island's
edge; left at the background value they would bleed it into the island. ``extend`` grows every
island by one texel per pass, ``margin`` passes: an empty texel next to filled ones takes their
weighted mean (the 4 edge neighbours weigh 2, the 4 diagonal ones 1). Covered texels are never
changed, and nothing farther than ``margin`` texels (in the chessboard metric) from a covered one
is filled. Deterministic: pure numpy, fixed order.
"""
from __future__ import annotations

import numpy as np

_NEIGHBOURS = [(-1, -1, 1.0), (-1, 0, 2.0), (-1, 1, 1.0), (0, -1, 2.0), (0, 1, 2.0),
               (1, -1, 1.0), (1, 0, 2.0), (1, 1, 1.0)]


def extend(values: np.ndarray, covered: np.ndarray, margin: int, background: float = 1.0):
    """values : (H, W) or (H, W, C) float; covered : (H, W) bool; margin : texels (≥ 0).

    Returns (out, filled): out has the covered values, the margin texels' extended values and
    ``background`` elsewhere, float32; filled : (H, W) bool, covered or reached by the margin.
    """
    margin = int(margin)
    if margin < 0:
        raise ValueError(f"margin must be ≥ 0 texels, got {margin}")
    v = np.asarray(values, dtype=np.float64)
    squeeze = v.ndim == 2
    if squeeze:
        v = v[:, :, None]
    filled = np.asarray(covered, dtype=bool).copy()
    out = np.where(filled[:, :, None], v, 0.0)
    h, w = filled.shape
    for _ in range(margin):
        if filled.all():
            break
        pad_v = np.zeros((h + 2, w + 2, out.shape[2]))
        pad_v[1:-1, 1:-1] = np.where(filled[:, :, None], out, 0.0)
        pad_f = np.zeros((h + 2, w + 2))
        pad_f[1:-1, 1:-1] = filled
        acc = np.zeros_like(out)
        weight = np.zeros((h, w))
        for dy, dx, wt in _NEIGHBOURS:
            f = pad_f[1 + dy:1 + dy + h, 1 + dx:1 + dx + w] * wt
            acc += pad_v[1 + dy:1 + dy + h, 1 + dx:1 + dx + w] * f[:, :, None]
            weight += f
        grow = ~filled & (weight > 0)
        out[grow] = acc[grow] / weight[grow][:, None]
        filled |= grow
    out = np.where(filled[:, :, None], out, background).astype(np.float32)
    return (out[:, :, 0] if squeeze else out), filled
