"""Every tolerance of the engine, each with its reason (trimesh's style).

Code and tests import ``TOL``. Lengths are relative to δ (the kernel works in units of δ) or to a
triangle's own size; none is an absolute scene length, so the engine is scale invariant.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Tolerances:
    # |e1 × e2| below this times the squared longest edge: the triangle has no area (its
    # occlusion is zero, and its normal is undefined). float32 corners carry ~1e-7 relative error.
    degenerate_area_rel: float = 1e-9
    # A receiver within this distance (in units of δ) of an occluder's plane sees the occluder
    # edge-on: its occlusion is zero, which avoids the 0/0 of a receiver on the occluder itself
    # (coplanar contact). float32 camera-relative positions are good to ~1e-6 of the distance to the
    # camera, so this must stay well above that for scenes viewed from 1e3 δ away.
    coplanar: float = 1e-5
    # Guards the divisions by |a × b| in the edge terms; in units of δ², far below any
    # contributing edge (its term is bounded by π whatever the guard).
    cross_floor: float = 1e-30
    # Prisms are inflated by this fraction of δ so that float32 rounding of their corners never
    # cuts a receiver that the kernel would count.
    prism_margin: float = 1e-3
    # The GL pass must match the float64 numpy kernel to this absolute accessibility.
    gl_vs_numpy: float = 1e-4
    # The scene-invariance tests (translation, scale) allow this absolute accessibility change.
    invariance: float = 1e-3


TOL = Tolerances()
