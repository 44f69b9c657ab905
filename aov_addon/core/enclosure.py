"""Is a receiver inside a closed surface? The local solid-angle test behind "no light leaks".

bpy cannot be imported here. ``shaders/aov_inside.glsl`` is the GLSL twin of ``ball_solid_angle``;
keep the two in step (tests compare them).

A closed, outward-wound surface S bounds a volume V. For a point x not on S and the ball B of radius
r about x, the closed surface ∂(V ∩ B) = (S ∩ B) ∪ (∂B ∩ V) subtends 4π·[x ∈ V] from x, and the
spherical part subtends 4π·f, f the fraction of ∂B that lies in V. Hence

    Ω(S ∩ B) / 4π = [x ∈ V] − f,      f ∈ [0, 1],

so the signed solid angle of the part of S within r alone decides the question: positive means
inside (1 − f ≥ 0), negative means outside (−f ≤ 0). It needs only the triangles within r = δ of
the receiver, which are exactly the ones the gather loops over anyway. Signs: a triangle seen from
behind (its right-hand normal points away from x, the kernel's h = m·p₀ > 0) counts positive.

The receiver is displaced by ``TOL.inside_offset``·δ along its normal first, so a floor point under
a crate (it lies on the crate's bottom face, whose outward normal faces the floor's) tests as
inside the crate, and a point on a closed object's own surface tests as outside it.

What the gather does with the answer: a one-sided triangle occludes only receivers in front of it;
for a receiver inside its closed surface the triangle occludes from behind instead (its inner side
faces the receiver), as Cycles' rays hit the inside of the walls. Visible (outside) receivers keep
the one-sided rule, so back faces never count twice.

Surfaces: ``surface_labels`` groups one-sided triangles into connected surfaces (corners welded by
exact position within an object, triangles joined through shared edges).
"""
from __future__ import annotations

import numpy as np

from .kernel import _dot, _safe_normalize, edge_on_floor
from .tolerance import TOL
from .topology import connected_components, weld


def ball_solid_angle(p) -> np.ndarray:
    """Signed solid angle of each triangle clipped to the unit ball, seen from the origin.

    p : (k, 3, 3) float corners relative to the receiver, in units of the ball's radius (δ).
    Returns (k,) float64 in [−2π, 2π]: positive where the origin is behind the triangle (its
    right-hand normal points away from the origin). Degenerate, non-finite, coplanar
    (|h| ≤ kernel.edge_on_floor) and out-of-reach (|h| ≥ 1) triangles give 0.

    In the triangle's plane (unit normal m, offset h, foot c = h m, disc radius ρ = √(1 − h²)) the
    region ∩ disc is the fan of wedges (c, a, b) over the edges. A wedge part bounded by the circle
    subtends (1 − |h|)·Δφ; a part bounded by a straight segment from e₀ to e₁ is the triangle
    (c, e₀, e₁), whose solid angle (Van Oosterom–Strackee, with c·e = h²) is
    2·atan2(o, |e₀||e₁| + |h|(|e₀| + |e₁|) + e₀·e₁), o = m·((e₀ − c) × (e₁ − c)).
    """
    p = np.asarray(p, dtype=np.float64).reshape(-1, 3, 3)
    k = len(p)
    out = np.zeros(k)
    if k == 0:
        return out
    c = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    area2 = np.linalg.norm(c, axis=1)
    m = c / np.maximum(area2, TOL.cross_floor)[:, None]
    h = _dot(m, p[:, 0])
    e = p - p[:, [1, 2, 0]]
    longest2 = np.max(_dot(e, e), axis=1)
    with np.errstate(invalid="ignore"):
        alive = ((area2 > TOL.degenerate_area_rel * longest2) & (np.abs(h) > edge_on_floor(longest2))
                 & (np.abs(h) < 1.0))
    alive &= np.all(np.isfinite(p), axis=(1, 2))
    if not alive.any():
        return out
    idx = np.nonzero(alive)[0]
    P, M, H = p[idx], m[idx], h[idx]
    ah = np.abs(H)
    rho = np.sqrt(np.maximum(1.0 - H * H, 0.0))
    centre = M * H[:, None]
    total = np.zeros(len(idx))

    def sector(start, end):
        u = start - centre
        v = end - centre
        return (1.0 - ah) * np.arctan2(_dot(M, np.cross(u, v)), _dot(u, v))

    for i in range(3):
        a = P[:, i]
        b = P[:, (i + 1) % 3]
        d = b - a
        qa = _dot(d, d)
        qb = _dot(a, d)
        qc = _dot(a, a) - 1.0
        disc = qb * qb - qa * qc
        sq = np.sqrt(np.maximum(disc, 0.0))
        qq = -(qb + np.copysign(sq, qb))
        qq = np.where(np.abs(qq) > TOL.cross_floor, qq, -TOL.cross_floor)
        t_one = qq / np.maximum(qa, TOL.cross_floor)
        t_two = qc / qq
        t0 = np.clip(np.minimum(t_one, t_two), 0.0, 1.0)
        t1 = np.clip(np.maximum(t_one, t_two), 0.0, 1.0)
        inside = (qa > TOL.cross_floor) & (disc > 0.0) & (t1 > t0)
        enter = a + d * t0[:, None]
        leave = a + d * t1[:, None]
        on_a = centre + rho[:, None] * _safe_normalize(a - centre)
        on_b = centre + rho[:, None] * _safe_normalize(b - centre)
        u = enter - centre
        v = leave - centre
        o = _dot(M, np.cross(u, v))
        le, ll = np.linalg.norm(enter, axis=1), np.linalg.norm(leave, axis=1)
        wedge = 2.0 * np.arctan2(o, le * ll + ah * (le + ll) + _dot(enter, leave))
        total += np.where(inside, wedge, 0.0)
        total += np.where(inside & (t0 > 0.0), sector(on_a, enter), 0.0)
        total += np.where(inside & (t1 < 1.0), sector(leave, on_b), 0.0)
        total += np.where(~inside & (qa > TOL.cross_floor), sector(on_a, on_b), 0.0)
    out[idx] = np.sign(H) * total
    return out


def surface_labels(positions: np.ndarray, object_index: np.ndarray, one_sided: np.ndarray) -> np.ndarray:
    """(n,) int64 label of each triangle's connected surface; −1 for the triangles not one-sided.

    positions : (n, 3, 3) float64 world corners; object_index : (n,) int; one_sided : (n,) bool.
    Corners are welded by exact position within an object; one-sided triangles sharing an edge
    (two welded corners) are one surface. Labels are the smallest triangle index of the surface
    (deterministic).
    """
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3, 3)
    n = len(positions)
    labels = np.full(n, -1, dtype=np.int64)
    idx = np.nonzero(np.asarray(one_sided, dtype=bool))[0]
    if len(idx) == 0:
        return labels
    obj = np.asarray(object_index, dtype=np.int64)[idx]
    # corners welded by exact position (topology.weld), then apart by object
    welded = weld(positions[idx].reshape(-1, 3))
    _, vertex = np.unique(np.repeat(obj, 3) * (int(welded.max()) + 1) + welded, return_inverse=True)
    vertex = vertex.reshape(-1, 3).astype(np.int64)
    a = vertex
    b = vertex[:, [1, 2, 0]]
    lo, hi = np.minimum(a, b).ravel(), np.maximum(a, b).ravel()
    _, edge = np.unique(np.stack([lo, hi], axis=1), axis=0, return_inverse=True)
    edge = edge.ravel()
    face = np.repeat(np.arange(len(idx)), 3)
    # join every face to the first face on each of its edges
    order = np.argsort(edge, kind="stable")
    first = np.full(edge.max() + 1, -1, dtype=np.int64)
    starts = np.ones(len(order), dtype=bool)
    starts[1:] = edge[order][1:] != edge[order][:-1]
    first[edge[order][starts]] = face[order][starts]
    local = connected_components(len(idx), face, first[edge])
    labels[idx] = idx[local]
    return labels
