"""Cameras at other resolutions whose pixel centres fall exactly on a subset of a reference's.

No bpy. A pixel's AOV value, and a Cycles pixel's estimate at N samples, depend only on the surface
point under the pixel centre (and that pixel's own samples), not on the resolution. So a render at
``factor`` × the reference resolution, its camera shifted by a fraction of a pixel, can be compared
pixel for pixel with the reference:

* factor 1/k (coarser): pixel (i, j) lands on reference pixel (k·i, k·j);
* factor m (finer): pixel (m·i + o, m·j + o), o = (m − 1) // 2, lands on reference pixel (i, j).

Shifts are in Blender's units (a fraction of the frame's larger side; the frames here are
landscape with sensor fit AUTO or HORIZONTAL, so the width).
"""
from __future__ import annotations

import dataclasses
from fractions import Fraction

import numpy as np


@dataclasses.dataclass(frozen=True)
class Alignment:
    width: int
    height: int
    shift_x: float      # added to the camera's shift
    shift_y: float
    ref_rows: slice     # reference pixels that the aligned pixels below land on
    ref_cols: slice
    rows: slice         # pixels of the aligned render compared
    cols: slice

    def ref(self, image):
        return np.asarray(image)[self.ref_rows, self.ref_cols]

    def own(self, image):
        return np.asarray(image)[self.rows, self.cols]


def align(ref_width: int, ref_height: int, factor) -> Alignment:
    f = Fraction(factor).limit_denominator(64)
    if ref_width < ref_height:
        raise ValueError("aligned cameras assume a landscape frame (shift in units of the width)")
    if f == 1:
        full = slice(None)
        return Alignment(ref_width, ref_height, 0.0, 0.0, full, full, full, full)
    if f.numerator == 1:
        k = f.denominator
        if ref_width % k or ref_height % k:
            raise ValueError(f"{ref_width}×{ref_height} is not divisible by {k}")
        w, h = ref_width // k, ref_height // k
        sx = (0.5 - k / 2) / ref_width
        return Alignment(w, h, sx, -sx, slice(0, None, k), slice(0, None, k), slice(None), slice(None))
    if f.denominator == 1:
        m = f.numerator
        o = (m - 1) // 2
        w, h = ref_width * m, ref_height * m
        sx = (m / 2 - o - 0.5) / w
        return Alignment(w, h, sx, -sx, slice(None), slice(None), slice(o, None, m), slice(o, None, m))
    raise ValueError(f"factor {factor} is neither 1/k nor an integer")


def aligned_camera(cam, alignment: Alignment):
    """A CameraParams of ``cam`` at the aligned resolution and shift."""
    return dataclasses.replace(cam, width=alignment.width, height=alignment.height,
                               shift_x=cam.shift_x + alignment.shift_x,
                               shift_y=cam.shift_y + alignment.shift_y)
