"""The per-triangle occlusion kernel in float64 numpy: the reference the GLSL kernel is tested against.

bpy cannot be imported here. ``shaders/aov_kernel.glsl`` is the same algorithm line for line; keep
the two in step (tests compare them pixel by pixel).

Everything is relative to the receiver and in units of δ: a corner ``p`` is ``(corner − x) / δ``,
so the falloff distance is 1 and every tolerance is relative to δ (``tolerance.TOL``).

Occlusion of a receiver (origin, unit normal n) by a triangle P, one of:

* ``exact`` with ``step``:  (1/π) ∫ [t(ω) < 1] (n·ω)⁺ dω, the cosine-weighted solid angle of P clipped
  to the tangent half-space and to the unit ball. By Stokes, ∫_R n·ω dω = ½ n·∮ ω × dω over the
  boundary of R's projection on the unit sphere. A straight edge from a to b gives
  θ (a × b)/|a × b| with θ = atan2(|a × b|, a·b); an arc of the circle where P's plane (unit normal
  m, signed offset h = m·p₀) cuts a sphere of radius s gives (h/s²) m × (b − a) + (ρ²/s²) Δφ m,
  ρ² = s² − h², Δφ its signed angle about m. The polygon ∩ disk is decomposed into the fan of
  triangles (c, pᵢ, pⱼ) around the disk centre c = h m, whose radial sides cancel, so every arc spans
  less than π and its angle is a plain atan2.
* ``exact`` with ``linear``: (1/π) ∫ (1 − t(ω))⁺ (n·ω)⁺ dω over the same region Q. On P's plane
  t = |y|, so it is step − (|h|/π) ∫_Q (n·y)/|y|³ dA, and that integral is closed form too: a solid
  angle plus a boundary integral (``linear_ball_terms``).
* ``quadrature`` with ``linear``: the same as ∫₀¹ step(s) ds, where step(s) is the step answer for a
  ball of radius s. step(s) is 0 below the point–polygon distance d and constant above the farthest
  corner D, so the integral is (1 − D)⁺ · step(D) plus a Gauss–Legendre sum over [d, min(D, 1)],
  log-spaced near d (``linear_nodes``). Kept to measure against the closed form.
* ``paper``: McGuire's rule, g(d) times the form factor of P clipped to the tangent plane only, with
  d the distance to the whole (unclipped) triangle and g(d) = (1 − d)⁺ (linear) or [d < 1] (step).

Sidedness: a one-sided triangle occludes only receivers on its front side (m·(x − p₀) > 0, m by the
right-hand rule); a two-sided one occludes from both sides. A receiver within ``TOL.coplanar`` of
the triangle's plane (of δ, or of the triangle's size if smaller: ``edge_on_floor``) sees it
edge-on: 0 (the threshold grows with the receiver's distance to the camera, as float32 positions
do: ``coplanar_threshold``).

Quads: a convex planar quad (two coplanar triangles, ``quads``) is drawn as one prism; its kernel
(``aov_occlusion_quad`` in the GLSL) clips and integrates the quad as one polygon, and its float64
twin here is the sum over its two triangles (``quad_occlusion``): every term is additive over the
polygon, so the two agree to rounding.

Arrays: ``p`` is (k, 3, 3) float (k receiver–triangle pairs), ``n`` is (k, 3) float, ``two_sided``
is (k,) bool. Results are (k,) float64 in [0, 1].
"""
from __future__ import annotations

import numpy as np

from .tolerance import TOL

RULES = ("exact", "quadrature", "paper")
FALLOFFS = ("linear", "step")
DEFAULT_NODES = 4
MIN_NODES = 2


def coplanar_threshold(distance_to_camera, delta):
    """The edge-on threshold (units of δ) that float32 positions need for a receiver at this
    distance from the camera; the kernel never goes below ``edge_on_floor``."""
    return TOL.coplanar_per_distance * np.asarray(distance_to_camera, dtype=np.float64) / delta


def edge_on_floor(longest2):
    """(k,) the smallest edge-on threshold (units of δ) of triangles whose longest edge² (units of
    δ²) is longest2: TOL.coplanar of δ, or of the triangle's size where that is smaller, so that a
    δ far larger than the scene does not make every triangle edge-on; and at least
    TOL.edge_on_per_size of its size, the float32 uncertainty of a large triangle's plane, up to
    the size precision.SIZE the passes cut larger triangles to."""
    size = np.sqrt(longest2)
    from .precision import SIZE
    return np.maximum(TOL.coplanar * np.minimum(1.0, size), TOL.edge_on_per_size * np.minimum(size, SIZE))


def _dot(a, b):
    return np.einsum("...i,...i->...", a, b)


def gauss_legendre_01(nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights of Gauss–Legendre quadrature on [0, 1]."""
    x, w = np.polynomial.legendre.leggauss(nodes)
    return 0.5 * (x + 1.0), 0.5 * w


LOG_SPAN = 8.0  # the first part of the radius integral, in log spacing, ends at LOG_SPAN × d


def split_nodes(nodes: int) -> tuple[int, int]:
    """How many of ``nodes`` go to the log-spaced part and to the linear part."""
    return (nodes + 1) // 2, nodes // 2


def linear_nodes(near: np.ndarray, far: np.ndarray, nodes: int):
    """Radii s_k (k,) and weights w_k (k,) with ∫_d^{min(D,1)} f(s) ds ≈ Σ w_k f(s_k).

    step(s) rises like 1 − h²/s² from s = d: steep where d is small. On [d, min(8d, D, 1)] the
    substitution s = d·e^{xL} makes that smooth (s·step(s) is then a sum of exponentials); the rest
    [min(8d, D, 1), min(D, 1)] is gentle and gets plain Gauss–Legendre nodes.
    """
    upper = np.minimum(far, 1.0)
    mid = np.minimum(upper, LOG_SPAN * near)
    n_log, n_lin = split_nodes(nodes)
    log_span = np.log(mid / near)
    xs, ws = gauss_legendre_01(n_log)
    for x, w in zip(xs, ws):
        s = near * np.exp(x * log_span)
        yield s, w * s * log_span
    xs, ws = gauss_legendre_01(n_lin)
    for x, w in zip(xs, ws):
        yield mid + x * (upper - mid), w * (upper - mid)


def clip_to_tangent_plane(p: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sutherland–Hodgman clip of triangles to the half-space n·y ≥ 0.

    p : (k, 3, 3), n : (k, 3). Returns (poly (k, 4, 3), count (k,) int): a convex polygon of 0, 3
    or 4 corners in the triangle's winding, padded by repeating its last corner (the zero-length
    edges that makes contribute nothing). A crossing is only formed between a corner with d ≥ 0
    and one with d < 0, so its denominator |dᵢ − dⱼ| = |dᵢ| + |dⱼ| is at least the larger of the
    two: no division by a near-zero value.
    """
    k = len(p)
    d = _dot(p, n[:, None, :])  # (k, 3)
    poly = np.zeros((k, 4, 3))
    count = np.zeros(k, dtype=np.int64)
    rows = np.arange(k)
    for i in range(3):
        j = (i + 1) % 3
        di, dj = d[:, i], d[:, j]
        pi, pj = p[:, i], p[:, j]
        keep = di >= 0.0
        poly[rows[keep], count[keep]] = pi[keep]
        count = count + keep
        cross = keep != (dj >= 0.0)
        denom = np.where(cross, di - dj, 1.0)
        q = (di[:, None] * pj - dj[:, None] * pi) / denom[:, None]
        poly[rows[cross], count[cross]] = q[cross]
        count = count + cross
    for s in range(1, 4):
        pad = (count <= s) & (count > 0)
        poly[pad, s] = poly[pad, count[pad] - 1]
    return poly, count


def _edge_term(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """θ (a × b)/|a × b| with θ = atan2(|a × b|, a·b): ∫ ω × dω along the great arc from â to b̂.

    The direction comes from the same cross product as θ; where |a × b| underflows the term is
    bounded by π|a × b|/floor, i.e. zero, never NaN.
    """
    c = np.cross(a, b)
    s = np.linalg.norm(c, axis=-1)
    theta = np.arctan2(s, _dot(a, b))
    return c * (theta / np.maximum(s, TOL.cross_floor))[..., None]


def _safe_normalize(v: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(v, axis=-1)
    return v / np.maximum(length, TOL.cross_floor)[..., None]


def _edge_in_ball(a: np.ndarray, b: np.ndarray, r2):
    """The part of each edge a→b inside the ball |y|² ≤ r2: (d = b − a, |d|², has_edge, inside,
    t0, t1, enter = a + t0 d, leave = a + t1 d), from the roots of |a + t d|² = r2 taken without
    cancellation; ``inside`` is False for zero-length edges and edges that miss the ball."""
    d = b - a
    qa = _dot(d, d)
    qb = _dot(a, d)
    qc = _dot(a, a) - r2
    disc = qb * qb - qa * qc
    has_edge = qa > TOL.cross_floor
    sq = np.sqrt(np.maximum(disc, 0.0))
    qq = -(qb + np.copysign(sq, qb))
    qq = np.where(np.abs(qq) > TOL.cross_floor, qq, -TOL.cross_floor)
    t_one = qq / np.where(has_edge, qa, 1.0)
    t_two = qc / qq
    t0 = np.clip(np.minimum(t_one, t_two), 0.0, 1.0)
    t1 = np.clip(np.maximum(t_one, t_two), 0.0, 1.0)
    inside = has_edge & (disc > 0.0) & (t1 > t0)
    return d, qa, has_edge, inside, t0, t1, a + d * t0[:, None], a + d * t1[:, None]


def _circle_arcs(a, b, centre, rho, m, edge):
    """The circle arcs (start, end, on, dphi) that the edge a→b adds to the contour of
    (polygon ∩ ball): on the circle of the fan triangle (centre, a, b), from a's direction to the
    entry (or to b's direction when the edge misses the ball), and from the exit to b's direction;
    ``edge`` is ``_edge_in_ball``'s result, dphi the signed angle about m."""
    d, qa, has_edge, inside, t0, t1, enter, leave = edge
    on_a = centre + rho[:, None] * _safe_normalize(a - centre)
    on_b = centre + rho[:, None] * _safe_normalize(b - centre)
    for start, end, on in ((on_a, np.where(inside[:, None], enter, on_b), has_edge & (~inside | (t0 > 0.0))),
                           (leave, on_b, inside & (t1 < 1.0))):
        u = start - centre
        v = end - centre
        yield start, end, on, np.arctan2(_dot(m, np.cross(u, v)), _dot(u, v))


def polygon_contour(poly: np.ndarray) -> np.ndarray:
    """∮ ω × dω around a padded polygon (k, 4, 3): its form factor vector, no ball."""
    total = np.zeros((len(poly), 3))
    for i in range(4):
        total += _edge_term(poly[:, i], poly[:, (i + 1) % 4])
    return total


def ball_contour(poly: np.ndarray, m: np.ndarray, h: np.ndarray, radius) -> np.ndarray:
    """∮ ω × dω around (polygon ∩ ball of ``radius`` about the origin), on the unit sphere.

    poly : (k, 4, 3) convex planar polygons (padded), m : (k, 3) unit plane normal along the
    polygon's winding, h : (k,) signed plane offset m·p, radius : (k,) or scalar (> |h|).
    Returns (k, 3).
    """
    k = len(poly)
    radius = np.broadcast_to(np.asarray(radius, dtype=np.float64), (k,))
    r2 = radius * radius
    rho2 = np.maximum(r2 - h * h, 0.0)
    rho = np.sqrt(rho2)
    centre = m * h[:, None]
    total = np.zeros((k, 3))
    for i in range(4):
        a = poly[:, i]
        b = poly[:, (i + 1) % 4]
        edge = _edge_in_ball(a, b, r2)
        inside, enter, leave = edge[3], edge[6], edge[7]
        total += np.where(inside[:, None], _edge_term(enter, leave), 0.0)
        for start, end, on, dphi in _circle_arcs(a, b, centre, rho, m, edge):
            term = (h / r2)[:, None] * np.cross(m, end - start) + ((rho2 / r2) * dphi)[:, None] * m
            total += np.where(on[:, None], term, 0.0)
    return total


def _solid_angle(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Signed solid angle of the triangle (a, b, c) seen from the origin (Van Oosterom–Strackee):
    2 atan2(a·(b × c), |a||b||c| + (a·b)|c| + (a·c)|b| + (b·c)|a|)."""
    la, lb, lc = (np.linalg.norm(v, axis=-1) for v in (a, b, c))
    num = _dot(a, np.cross(b, c))
    den = la * lb * lc + _dot(a, b) * lc + _dot(a, c) * lb + _dot(b, c) * la
    return 2.0 * np.arctan2(num, den)


def linear_ball_terms(poly: np.ndarray, m: np.ndarray, h: np.ndarray, n: np.ndarray):
    """(V, J) over Q = polygon ∩ unit ball: V = ∮ ω × dω (as ``ball_contour``) and
    J = ∫_Q (n·y)/|y|³ dA, the second part of the linear falloff:
    π·linear = ½|n·V| − |h|·J, because (1 − t) = 1 − |y| on the plane.

    J = (n·m̂)Ω(Q) + B with m̂ the plane normal towards the plane (|h| m̂ the foot point c):
    (n·m̂)|h|∫dA/|y|³ is the solid angle Ω(Q) (fan of triangles (c, q₁, q₂) summed with signed
    Van Oosterom–Strackee terms, arcs adding (1 − |h|)Δφ), and B = ∫_Q n·∇(−1/|y|) dA =
    −∮ (n·ν)/|y| ds over Q's outline (ν outward: an edge gives (n·(ê × m))·Δasinh(s/ℓ) with ℓ ≥ |h|
    its line's distance, an arc n·(m × (q₀ − q₁))).
    """
    k = len(poly)
    rho2 = np.maximum(1.0 - h * h, 0.0)
    rho = np.sqrt(rho2)
    hh = np.abs(h)
    sign = np.where(h < 0.0, -1.0, 1.0)
    centre = m * h[:, None]
    total = np.zeros((k, 3))
    omega = np.zeros(k)
    boundary = np.zeros(k)
    for i in range(4):
        a = poly[:, i]
        b = poly[:, (i + 1) % 4]
        edge = _edge_in_ball(a, b, 1.0)
        d, qa, has_edge, inside, t0, t1, enter, leave = edge
        total += np.where(inside[:, None], _edge_term(enter, leave), 0.0)
        omega += np.where(inside, sign * _solid_angle(centre, enter, leave), 0.0)
        e_hat = d / np.sqrt(np.maximum(qa, TOL.cross_floor))[:, None]
        s_in, s_out = _dot(enter, e_hat), _dot(leave, e_hat)
        line = np.sqrt(np.maximum(_dot(enter, enter) - s_in * s_in, hh * hh))
        ds_over_r = np.arcsinh(s_out / line) - np.arcsinh(s_in / line)
        boundary -= np.where(inside, _dot(n, np.cross(e_hat, m)) * ds_over_r, 0.0)
        for start, end, on, dphi in _circle_arcs(a, b, centre, rho, m, edge):
            term = h[:, None] * np.cross(m, end - start) + (rho2 * dphi)[:, None] * m
            total += np.where(on[:, None], term, 0.0)
            omega += np.where(on, (1.0 - hh) * dphi, 0.0)
            boundary -= np.where(on, _dot(n, np.cross(m, start - end)), 0.0)
    j = sign * _dot(n, m) * np.abs(omega) + boundary
    return total, j


def _plane(p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit normal m (k, 3), signed offset h (k,) and |e₁ × e₂| (k,) of each triangle. h = m·p from
    the corner nearest the receiver (the GLSL's aov_plane_offset): a receiver a hair off a large
    triangle's plane near one of its corners keeps its height in float32."""
    c = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    area2 = np.linalg.norm(c, axis=1)
    m = c / np.maximum(area2, TOL.cross_floor)[:, None]
    nearest = np.argmin(_dot(p, p), axis=1)
    return m, _dot(m, p[np.arange(len(p)), nearest]), area2


def beyond_ball(p: np.ndarray) -> np.ndarray:
    """(k,) bool: the bounding ball of each polygon p (k, c, 3) about its centroid lies outside the
    unit ball, by the GLSL aov_beyond's margin: every point of it is farther than δ, so its
    occlusion is exactly 0 (the distance range below can take a speck's foot for inside it)."""
    g = p.mean(axis=1)
    r = np.sqrt(np.max(_dot(p - g[:, None], p - g[:, None]), axis=1))
    with np.errstate(invalid="ignore"):
        return np.sqrt(_dot(g, g)) - r > 1.0 + 1e-4


def polygon_distance_range(poly: np.ndarray, m: np.ndarray, h: np.ndarray):
    """Nearest distance d (k,) from the origin to the padded polygon, and its farthest corner D.
    The foot of the origin counts as inside unless an edge's side test says outside by more than
    1e-5 of the squared distance from the edge's start: an edge of rounding length (a clipped corner
    a hair off the tangent plane) has a direction of noise, and near the outline both answers are
    the same distance."""
    centre = m * h[:, None]
    far = np.sqrt(np.max(_dot(poly, poly), axis=1))
    near2 = np.full(len(poly), np.inf)
    inside = np.ones(len(poly), dtype=bool)
    for i in range(4):
        a = poly[:, i]
        d = poly[:, (i + 1) % 4] - a
        dd = _dot(d, d)
        t = np.clip(-_dot(a, d) / np.maximum(dd, TOL.cross_floor), 0.0, 1.0)
        q = a + d * t[:, None]
        near2 = np.minimum(near2, _dot(q, q))
        inside &= _dot(m, np.cross(d, centre - a)) >= -1e-5 * _dot(centre - a, centre - a)
    near = np.where(inside, np.abs(h), np.sqrt(near2))
    return near, far


def occlusion(p, n, two_sided=True, falloff: str = "linear", rule: str = "exact",
              nodes: int = DEFAULT_NODES, coplanar=0.0, radius=1.0) -> np.ndarray:
    """Occlusion of receivers at the origin by triangles ``p`` (already relative and in δ units).

    p : (k, 3, 3) float, n : (k, 3) float unit normals, two_sided : (k,) bool or scalar,
    coplanar : (k,) or scalar, the plane distance (units of δ) under which a triangle is seen
    edge-on (``coplanar_threshold`` gives it for a receiver from its distance to the camera; never
    below ``edge_on_floor``). radius (scalar in (0, 1], the exact rule): only the directions that
    meet the triangle within that distance count, the falloff staying that of δ (``shell_occlusion``).
    Returns (k,) float64 in [0, 1].

    The radius is a change of scale: directions do not change when the triangle is scaled by 1/r,
    and the distances scale with it, so step clipped to r is step of p/r, and linear clipped to r
    is ½|n·V'| − r|h'|J' of p/r (``linear_ball_terms``: (1 − t) = (1 − r t') with t' = t/r).
    """
    if falloff not in FALLOFFS or rule not in RULES:
        raise ValueError(f"unknown falloff {falloff!r} or rule {rule!r}")
    radius = float(radius)
    if not 0.0 < radius <= 1.0 or (radius < 1.0 and rule != "exact"):
        raise ValueError(f"a radius of {radius} needs 0 < radius <= 1 and the exact rule")
    p = np.asarray(p, dtype=np.float64).reshape(-1, 3, 3) / radius
    k = len(p)
    n = np.broadcast_to(np.asarray(n, dtype=np.float64), (k, 3))
    two_sided = np.broadcast_to(np.asarray(two_sided, dtype=bool), (k,))
    m, h, area2 = _plane(p)
    longest2 = np.max(_dot(p - p[:, [1, 2, 0]], p - p[:, [1, 2, 0]]), axis=1)
    alive = area2 > TOL.degenerate_area_rel * longest2
    # the thresholds are lengths of δ's scale: in the scaled frame they are divided by the radius
    alive &= np.abs(h) > np.maximum(np.broadcast_to(np.asarray(coplanar, dtype=np.float64), (k,)),
                                    edge_on_floor(longest2 * radius * radius)) / radius
    alive &= two_sided | (h < 0.0)  # one-sided: the receiver must be in front (m·(0 − p₀) > 0)
    alive &= np.abs(h) < 1.0
    alive &= np.all(np.isfinite(p), axis=(1, 2))
    alive &= ~beyond_ball(p)
    poly, count = clip_to_tangent_plane(np.where(alive[:, None, None], p, 0.0), n)
    alive &= count >= 3
    near, far = polygon_distance_range(poly, m, h)
    alive &= near < 1.0
    out = np.zeros(k)
    if not alive.any():
        return out
    idx = np.nonzero(alive)[0]
    P, M, H, N = poly[idx], m[idx], h[idx], n[idx]
    near, far = near[idx], far[idx]

    def step_at(radius):
        return np.abs(0.5 * _dot(N, ball_contour(P, M, H, radius))) / np.pi

    full = np.abs(0.5 * _dot(N, polygon_contour(P))) / np.pi

    if rule == "paper":
        # g from the distance to the whole triangle, as the paper computes it before clipping
        tri = np.concatenate([p[idx], p[idx][:, 2:3]], axis=1)
        near, _ = polygon_distance_range(tri, M, H)
        # form factor of the tangent-clipped polygon: every corner inside a ball that holds it all
        g = np.maximum(1.0 - near, 0.0) if falloff == "linear" else (near < 1.0).astype(float)
        value = g * full
    elif falloff == "step":
        value = step_at(np.ones(len(idx)))
    elif rule == "exact":
        contour, j = linear_ball_terms(P, M, H, N)
        value = (np.abs(0.5 * _dot(N, contour)) - radius * np.abs(H) * j) / np.pi
    else:
        value = np.maximum(1.0 - far, 0.0) * full
        for s_k, w_k in linear_nodes(near, far, nodes):
            value += w_k * step_at(s_k)
    out[idx] = np.clip(value, 0.0, 1.0)
    return out


def shell_occlusion(p, n, two_sided=True, falloff: str = "linear", coplanar=0.0, inner=0.0,
                    outer=1.0) -> np.ndarray:
    """The exact rule's occlusion by triangles ``p`` through the directions that meet them at a
    distance in [inner, outer) (units of δ, 0 ≤ inner < outer ≤ 1), the falloff that of δ: the
    part one level of detail stands for (``lod``). occlusion(outer) − occlusion(inner), (k,) in
    [0, 1]; the shells [0, r₁), [r₁, r₂) … [r_K, 1) of one triangle add up to its occlusion."""
    value = occlusion(p, n, two_sided, falloff, "exact", DEFAULT_NODES, coplanar, outer)
    if inner > 0.0:
        value = value - occlusion(p, n, two_sided, falloff, "exact", DEFAULT_NODES, coplanar, inner)
    return np.maximum(value, 0.0)


def quad_occlusion(p, n, two_sided=True, falloff: str = "linear", rule: str = "exact",
                   nodes: int = DEFAULT_NODES, coplanar=0.0) -> np.ndarray:
    """Occlusion by convex planar quads ``p`` (k, 4, 3) (``quads.quad_corners``), the twin of the
    GLSL ``aov_occlusion_quad``: the sum over the triangles (p0, p1, p2) and (p0, p2, p3), which
    is exact because every term of the kernel is an integral over the polygon (the GLSL clips the
    quad as one polygon instead). Same arguments as ``occlusion``; (k,) float64 in [0, 1]."""
    p = np.asarray(p, dtype=np.float64).reshape(-1, 4, 3)
    total = (occlusion(p[:, [0, 1, 2]], n, two_sided, falloff, rule, nodes, coplanar)
             + occlusion(p[:, [0, 2, 3]], n, two_sided, falloff, rule, nodes, coplanar))
    return np.minimum(total, 1.0)
