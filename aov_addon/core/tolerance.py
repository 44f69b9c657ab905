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
    # ... and never less than this fraction of the receiver's distance to the camera: a G-buffer
    # position in float32 is off by a few ulps of that distance (2⁻²³ ≈ 1.2e-7 each), so a receiver
    # seen from 75 δ away sits ~1e-5 δ off its own triangle, which would then cover its whole
    # hemisphere. 64 ulps.
    coplanar_per_distance: float = 64 * 2.0 ** -23
    # Guards the divisions by |a × b| in the edge terms; in units of δ², far below any
    # contributing edge (its term is bounded by π whatever the guard).
    cross_floor: float = 1e-30
    # A Cycles pixel is compared only where its alpha is at least this: the AO pass is
    # premultiplied by alpha, so where some of a pixel's samples miss every surface (its centre
    # within 0.005 px of a silhouette, with the references' 0.01 px filter) it holds the hit
    # fraction times the AO, not an AO. Below 1 by float16's rounding of the stored alpha (2⁻¹¹);
    # a pixel at this alpha is off by at most 1e-3 of its AO.
    cycles_full_alpha: float = 1.0 - 1e-3
    # ... and only where Cycles' mean Normal pass over the pixel's samples is within this many
    # degrees of the normal at its centre: beyond, its samples (within 0.005 px of the centre)
    # straddle an edge where the shading normal jumps (a crease, one surface in front of another),
    # and its AO is a mix of two surfaces' that no point's matches. A smooth surface moves the mean
    # by far less (its normal turns by well under 1° over 0.01 px on the scenes measured); a jump
    # of 16° on one sample in 16 moves it by 1°.
    cycles_footprint_degrees: float = 1.0
    # Prisms are inflated by this fraction of δ so that float32 rounding of their corners never
    # cuts a receiver that the kernel would count.
    prism_margin: float = 1e-3
    # ... plus this fraction of the triangle's longest edge: float32 rounding of the prism's frame
    # (its edge direction and normal) is relative to the triangle's size.
    prism_margin_size: float = 1e-5
    # Two coplanar triangles are drawn as one quad prism (core/quads.py) only where every corner
    # lies within this fraction of the quad's longest side of its plane: the quad kernel then
    # differs from the two triangle kernels by float32 rounding (corners carry ~6e-8 relative).
    quad_planarity: float = 1e-6
    # ... and where each corner turns by more than this (|side × next side| over the squared
    # longest side): strictly convex, so that the tangent plane keeps one run of corners.
    quad_convexity: float = 1e-6
    # ... and never less than this fraction of the triangle's own size: its float32 corners are
    # rounded by ulps of their distance from the receiver, so a large triangle's plane is uncertain
    # by that much near it (a receiver a hair off a 64 δ triangle near its corner). 16 ulps, of at
    # most 64 δ: larger triangles are cut to that size before the GL (core/precision.py).
    edge_on_per_size: float = 16 * 2.0 ** -23
    # The GL pass must match the float64 numpy kernel to this absolute accessibility.
    gl_vs_numpy: float = 1e-4
    # The scene-invariance tests (translation, scale) allow this absolute accessibility change.
    invariance: float = 1e-3
    # The inside test (core/enclosure.py) looks from the receiver moved this far along its normal,
    # in units of δ: well above `coplanar` and float32 noise, so a floor point under a crate tests
    # inside the crate and a point on a closed surface tests outside it; far below any wall
    # thickness that matters at the scale of δ.
    inside_offset: float = 1e-3
    # A receiver is inside a closed surface when that surface's solid angle within δ exceeds this
    # fraction of 4π. Exactly, outside gives ≤ 0 and inside ≥ 0 (enclosure.py); the threshold only
    # has to clear float32 noise (~1e-6). A receiver inside whose surface within δ subtends less is
    # treated as outside, which changes its occlusion by at most about that fraction.
    inside_threshold: float = 1e-3
    # The gather's own edge-on threshold per unit of distance from its chunk origin: its float32
    # positions are rounded once from float64 (no interpolation, unlike a G-buffer), so 8 ulps.
    gather_coplanar_per_distance: float = 8 * 2.0 ** -23
    # Point-mode vertex receivers sit this far (units of δ) inside their corner's face: the limit
    # from inside the face, which Cycles' bake samples too. A crate's side corner on the floor then
    # sees the floor below it (Cycles: half the hemisphere blocked) instead of an edge-on plane
    # through it. Far above the edge-on threshold within a chunk tile (≤ 2.7e-5 δ), far below δ.
    corner_inset: float = 1e-3
    # A face of the receiver's own object through a vertex receiver is in contact with it (its
    # corners are baked again, inset: a wall standing on the floor at a T-junction of one mesh)
    # unless it lies in the receiver's tangent plane: |cos| between their normals above this
    # (2.6°): the vertex's own flat fan, whose plane the inset stays in.
    contact_parallel: float = 0.999
    # Texture bakes of a flat quad against the camera pass over it, and the vertex bake against the
    # camera pass at a pixel with the same receiver: the two GL paths differ only in float32
    # rounding of camera-relative versus chunk-relative positions.
    gather_vs_camera: float = 1e-4


TOL = Tolerances()
