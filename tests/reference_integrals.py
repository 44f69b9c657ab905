"""Independent high-precision ground truth for the occlusion of one triangle (tests only).

This module shares no code and no method with the engine's kernel (``aov_addon/core/kernel.py``,
a closed-form contour integral): it integrates the definitions numerically. It is the oracle of the
kernel's tests and is itself tested in ``tests/test_reference_integrals.py``.

Definitions
-----------
Receiver point ``x`` with unit normal ``n`` (``n`` is normalised here); occluder triangle ``T``
(3 corners, any winding; it occludes from both sides); distance ``delta`` > 0. For a direction
``w`` in the hemisphere ``n.w > 0`` let ``t(w)`` be the distance from ``x`` along ``w`` to ``T``
(infinite if the ray misses).

* step falloff::

      O_step(x, n, T, delta) = (1/pi) Int_{hemisphere} [t(w) < delta] (n.w) dw

  equivalently, over the part of ``T`` inside the ball ``|y-x| < delta`` and in the half-space
  ``n.(y-x) > 0`` (``m`` = T's unit normal)::

      (1/pi) Int (n.(y-x)) |m.(y-x)| / |y-x|^4 dA(y)

* linear falloff::

      O_lin = (1/pi) Int_{hemisphere} max(0, 1 - t(w)/delta) (n.w) dw
            = (1/delta) Int_0^delta O_step(x, n, T, s) ds

  i.e. the area integral above with the extra weight ``(1 - |y-x|/delta)``.

* paper rule (McGuire 2010's approximation)::

      O_paper = g(d) * F(x, n, T)

  ``F`` is the cosine form factor not clipped by the ball,
  ``(1/pi) Int_{T and n.(y-x)>0} (n.(y-x)) |m.(y-x)| / |y-x|^4 dA``, ``d`` the minimum 3-D
  distance from ``x`` to the triangle, and ``g(d) = max(0, 1 - d/delta)`` ('linear') or
  ``[d < delta]`` ('step').

Conventions: if ``x`` lies in T's plane within ``1e-5 * delta`` (``|m.(x - T)| < 1e-5 delta``) the
occlusion is 0 (seen edge-on), for every rule. A triangle whose doubled area ``|e1 x e2|`` is below
``1e-14`` times its squared longest edge (zero area up to float64 rounding of its corners) gives 0.

Methods
-------
``reference_occlusion`` (the oracle; mpmath at ``_DPS`` digits, inputs taken exactly from their
float64 values): polar coordinates ``(rho, phi)`` in T's plane about the foot ``c`` of the
perpendicular from ``x`` (height ``h``). With ``r^2 = h^2 + rho^2`` and ``dA = rho drho dphi`` the
integrand is ``(n.(y-x)) h / (pi r^4)`` and ``n.(y-x) = rho A(phi) + q`` is affine in ``rho``. For
each ``phi`` the admissible ``rho`` form one interval (the ray from ``c`` clipped by the triangle's
three edges, by the disk ``rho^2 <= delta^2 - h^2`` and by the half-plane ``n.(y-x) > 0``: all
convex), and the ``rho`` integral is done in closed form (atan / asinh antiderivatives, also for
the linear weight). The remaining function of ``phi`` is piecewise analytic; it is integrated with
``mpmath.quad`` (tanh-sinh) over ``[0, 2 pi)`` split at every angle where the active constraints
can change (directions to the vertices, along the edges, to the points where the circle and the
half-plane's line meet the edge lines and each other, and where ``A(phi) = 0``).

``crosscheck_occlusion`` (slow, float64 + scipy, used only to validate the oracle): integrates the
*hemisphere* definitions directly. Directions are ``w = cos(theta) n + sin(theta) u(psi)``; for an
azimuth ``psi`` the half-plane spanned by ``n`` and ``u(psi)`` cuts the triangle in a segment that
is computed exactly (ray/triangle hits), clipped by ``theta <= pi/2`` and by the ball; the
``theta`` integral of ``cos sin`` (step) is exact, that of ``(1 - t/delta) cos sin`` (linear) is
done by adaptive quadrature with the exact hit distance ``t(theta)``; ``psi`` is integrated by
adaptive quadrature split at the azimuths where the segment's clipping changes.
"""
from __future__ import annotations

import math

import mpmath as mp
import numpy as np

__all__ = [
    "reference_occlusion",
    "crosscheck_occlusion",
    "point_triangle_distance",
    "COPLANAR_REL",
    "DEGENERATE_REL",
]

_DPS = 20
COPLANAR_REL = 1e-5     # |h| < COPLANAR_REL * delta: edge-on, occlusion 0
DEGENERATE_REL = 1e-14  # |e1 x e2| <= DEGENERATE_REL * longest_edge^2: no area, occlusion 0
_QUAD_ERR_WARN = 1e-13  # an mpmath.quad error estimate above this raises (it would signal a bug)


# ----------------------------------------------------------------------------------------------
# input checking
# ----------------------------------------------------------------------------------------------
def _check_inputs(x, n, tri, delta, falloff, rule):
    x = np.asarray(x, dtype=np.float64).reshape(3)
    n = np.asarray(n, dtype=np.float64).reshape(3)
    tri = np.asarray(tri, dtype=np.float64).reshape(3, 3)
    delta = float(delta)
    if falloff not in ("step", "linear"):
        raise ValueError(f"falloff must be 'step' or 'linear', not {falloff!r}")
    if rule not in ("exact", "paper"):
        raise ValueError(f"rule must be 'exact' or 'paper', not {rule!r}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(n)) and np.all(np.isfinite(tri))):
        raise ValueError("non-finite input")
    if not (math.isfinite(delta) and delta > 0.0):
        raise ValueError("delta must be finite and > 0")
    if not np.any(n != 0.0):
        raise ValueError("zero normal")
    return x, n, tri, delta


# ----------------------------------------------------------------------------------------------
# small mpmath vector helpers (lists of 3 mpf)
# ----------------------------------------------------------------------------------------------
def _mv(p):
    return [mp.mpf(float(c)) for c in p]  # exact: every float64 is an mpf


def _sub(a, b):
    return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]


def _add(a, b):
    return [a[0] + b[0], a[1] + b[1], a[2] + b[2]]


def _scale(s, a):
    return [s * a[0], s * a[1], s * a[2]]


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _norm(a):
    return mp.sqrt(_dot(a, a))


# ----------------------------------------------------------------------------------------------
# point-triangle distance
# ----------------------------------------------------------------------------------------------
def _point_segment_dist2(p, a, b):
    ab = _sub(b, a)
    ap = _sub(p, a)
    L2 = _dot(ab, ab)
    if L2 == 0:
        return _dot(ap, ap)
    t = _dot(ap, ab) / L2
    t = min(max(t, mp.mpf(0)), mp.mpf(1))
    d = _sub(ap, _scale(t, ab))
    return _dot(d, d)


def _point_triangle_distance_mp(X, V):
    e1 = _sub(V[1], V[0])
    e2 = _sub(V[2], V[0])
    cr = _cross(e1, e2)
    c2 = _dot(cr, cr)
    seg = min(_point_segment_dist2(X, V[i], V[(i + 1) % 3]) for i in range(3))
    if c2 == 0:
        return mp.sqrt(seg)
    # barycentric coordinates of the projection of X onto the plane
    w = _sub(X, V[0])
    s = _dot(_cross(w, e2), cr) / c2
    t = _dot(_cross(e1, w), cr) / c2
    if s >= 0 and t >= 0 and s + t <= 1:
        hs = _dot(cr, w)
        return abs(hs) / mp.sqrt(c2)
    return mp.sqrt(seg)


def point_triangle_distance(x, tri) -> float:
    """Minimum 3-D distance from point ``x`` to the (closed, filled) triangle ``tri`` (3x3).

    Computed in mpmath from the exact float64 inputs (projection inside the triangle: the plane
    distance; otherwise the nearest of the three edges, as closed segments). Degenerate triangles
    fall back to the segment distances.
    """
    x = np.asarray(x, dtype=np.float64).reshape(3)
    tri = np.asarray(tri, dtype=np.float64).reshape(3, 3)
    with mp.workdps(_DPS):
        return float(_point_triangle_distance_mp(_mv(x), [_mv(v) for v in tri]))


# ----------------------------------------------------------------------------------------------
# the oracle: polar coordinates in the triangle's plane, analytic in rho, tanh-sinh in phi
# ----------------------------------------------------------------------------------------------
class _Polar:
    """Geometry of one (x, n, T) in T's plane, all in mpmath."""

    def __init__(self, X, N, V):
        e1 = _sub(V[1], V[0])
        e2 = _sub(V[2], V[0])
        cr = _cross(e1, e2)
        L = _norm(cr)
        self.m = _scale(1 / L, cr)
        self.hs = _dot(self.m, _sub(X, V[0]))  # signed height of x over the plane
        self.h = abs(self.hs)
        c = _sub(X, _scale(self.hs, self.m))  # foot of the perpendicular
        E1 = _scale(1 / _norm(e1), e1)
        E2 = _cross(self.m, E1)
        # vertices in (E1, E2) coordinates about c: counter-clockwise by construction
        self.P = [(_dot(_sub(v, c), E1), _dot(_sub(v, c), E2)) for v in V]
        # n.(y - x) = a u + b v + q for y = c + u E1 + v E2
        self.a = _dot(N, E1)
        self.b = _dot(N, E2)
        self.q = -self.hs * _dot(N, self.m)
        # edges: inward normal nu_i and offset s_i = nu_i . (c - P_i) = -nu_i . P_i
        self.edges = []
        for i in range(3):
            p0, p1 = self.P[i], self.P[(i + 1) % 3]
            ex, ey = p1[0] - p0[0], p1[1] - p0[1]
            nu = (-ey, ex)
            s = -(nu[0] * p0[0] + nu[1] * p0[1])
            self.edges.append((p0, (ex, ey), nu, s))

    def interval(self, phi, R):
        """Admissible [lo, hi] of rho along direction phi (None if empty); R=None: no disk."""
        cph, sph = mp.cos(phi), mp.sin(phi)
        lo = mp.mpf(0)
        hi = mp.inf if R is None else R
        for _, _, nu, s in self.edges:
            k = nu[0] * cph + nu[1] * sph
            if k > 0:
                lo = max(lo, -s / k)
            elif k < 0:
                hi = min(hi, -s / k)
            elif s < 0:
                return None
        A = self.a * cph + self.b * sph
        q = self.q
        if A > 0:
            lo = max(lo, -q / A)
        elif A < 0:
            hi = min(hi, -q / A)
        elif q <= 0:
            return None
        if not hi > lo:
            return None
        return lo, hi, A

    def radial(self, rho, A, delta, linear):
        """Antiderivative in rho of (rho A + q) h rho / r^4 [* (1 - r/delta)], r^2 = h^2 + rho^2."""
        h, q = self.h, self.q
        r2 = h * h + rho * rho
        val = h * (A * (mp.atan(rho / h) / (2 * h) - rho / (2 * r2)) - q / (2 * r2))
        if linear:
            r = mp.sqrt(r2)
            val -= (h / delta) * (A * (mp.asinh(rho / h) - rho / r) - q / r)
        return val

    def breakpoints(self, R):
        """Angles in [0, 2 pi] where the structure of interval() may change."""
        pts = []

        def add(u, v):
            if u != 0 or v != 0:
                pts.append(mp.atan2(v, u))

        for p0, (ex, ey), _, _ in self.edges:
            add(p0[0], p0[1])  # vertex
            add(ex, ey)        # along the edge (matters when c is on the edge's line)
            add(-ex, -ey)
        a, b, q = self.a, self.b, self.q
        add(b, -a)  # A(phi) = 0
        add(-b, a)
        ab2 = a * a + b * b
        for p0, (ex, ey), _, _ in self.edges:
            # half-plane line a u + b v + q = 0 meets the edge line
            den = a * ex + b * ey
            if den != 0:
                t = -(a * p0[0] + b * p0[1] + q) / den
                add(p0[0] + t * ex, p0[1] + t * ey)
            if R is not None:
                # circle |p| = R meets the edge line: |p0 + t e|^2 = R^2
                A2 = ex * ex + ey * ey
                B = p0[0] * ex + p0[1] * ey
                C = p0[0] * p0[0] + p0[1] * p0[1] - R * R
                disc = B * B - A2 * C
                if disc >= 0:
                    sq = mp.sqrt(disc)
                    for t in ((-B - sq) / A2, (-B + sq) / A2):
                        add(p0[0] + t * ex, p0[1] + t * ey)
        if R is not None and ab2 > 0:
            # half-plane line meets the circle
            f = (-q * a / ab2, -q * b / ab2)
            rest = R * R - q * q / ab2
            if rest >= 0:
                k = mp.sqrt(rest / ab2)
                add(f[0] - k * b, f[1] + k * a)
                add(f[0] + k * b, f[1] - k * a)
        twopi = 2 * mp.pi
        out = sorted({(p % twopi) for p in pts} | {mp.mpf(0), twopi})
        return out


def _oracle(x, n, tri, delta, linear, paper):
    X = _mv(x)
    N = _mv(n)
    N = _scale(1 / _norm(N), N)
    V = [_mv(v) for v in tri]
    D = mp.mpf(delta)
    e1 = _sub(V[1], V[0])
    e2 = _sub(V[2], V[0])
    e3 = _sub(V[2], V[1])
    longest2 = max(_dot(e1, e1), _dot(e2, e2), _dot(e3, e3))
    if longest2 == 0 or _norm(_cross(e1, e2)) <= DEGENERATE_REL * longest2:
        return mp.mpf(0)
    geo = _Polar(X, N, V)
    if geo.h < COPLANAR_REL * D:
        return mp.mpf(0)
    if paper:
        d = _point_triangle_distance_mp(X, V)
        g = (1 - d / D) if linear else mp.mpf(1)
        if not d < D:
            return mp.mpf(0)
        R = None
        lin_weight = False
    else:
        g = mp.mpf(1)
        if not geo.h < D:
            return mp.mpf(0)
        R = mp.sqrt(D * D - geo.h * geo.h)
        lin_weight = linear

    def G(phi):
        iv = geo.interval(phi, R)
        if iv is None:
            return mp.mpf(0)
        lo, hi, A = iv
        return geo.radial(hi, A, D, lin_weight) - geo.radial(lo, A, D, lin_weight)

    bps = geo.breakpoints(R)
    total = mp.mpf(0)
    for a, b in zip(bps[:-1], bps[1:]):
        w = b - a
        if w <= mp.mpf(10) ** (-_DPS + 5):
            continue
        # between breakpoints the active constraints do not change, so the interval is empty
        # everywhere or nowhere; probe a few interior points to skip empty wedges cheaply
        if all(geo.interval(a + f * w, R) is None for f in (0.25, 0.5, 0.75)):
            continue
        val, err = mp.quad(G, [a, b], error=True)
        if err > _QUAD_ERR_WARN * max(1, abs(val)):
            # refine once by bisection before giving up
            mid = (a + b) / 2
            v1, e1_ = mp.quad(G, [a, mid], error=True)
            v2, e2_ = mp.quad(G, [mid, b], error=True)
            val, err = v1 + v2, e1_ + e2_
            if err > 1e-10:
                raise FloatingPointError(f"mpmath.quad did not converge (err {err})")
        total += val
    return g * total / mp.pi


def reference_occlusion(x, n, tri, delta, falloff="step", rule="exact") -> float:
    """Occlusion of receiver (x, n) by triangle ``tri`` (3x3, any winding) within ``delta``.

    ``falloff``: 'step' or 'linear'; ``rule``: 'exact' (the integrals of the module docstring) or
    'paper' (g(d) times the unclipped form factor). Inputs are float64 arrays or sequences; ``n``
    need not be unit. Returns a Python float in [0, 1], never NaN (a failure raises instead).
    Accuracy: ~1e-13 absolute or better (mpmath at 20 digits, tanh-sinh in one angle).
    """
    x, n, tri, delta = _check_inputs(x, n, tri, delta, falloff, rule)
    with mp.workdps(_DPS):
        val = _oracle(x, n, tri, delta, falloff == "linear", rule == "paper")
        out = float(val)
    if not math.isfinite(out):
        raise FloatingPointError("reference_occlusion produced a non-finite value")
    return min(max(out, 0.0), 1.0)


# ----------------------------------------------------------------------------------------------
# the cross-check: hemisphere of directions, exact ray hits, float64 + scipy adaptive quadrature
# ----------------------------------------------------------------------------------------------
def _frame(n):
    n = n / np.linalg.norm(n)
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.7 else np.array([0.0, 1.0, 0.0])
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(n, t1)
    return n, t1, t2


def crosscheck_occlusion(x, n, tri, delta, falloff="step", rule="exact", tol=1e-11) -> float:
    """Slow independent cross-check of ``reference_occlusion`` (same signature and conventions).

    Integrates over the hemisphere of directions with exact ray/triangle hits (see the module
    docstring). float64 and scipy.integrate.quad: good to ~1e-9 for generic configurations, not
    meant for receivers very close to the occluder's plane.
    """
    from scipy.integrate import quad

    x, n, tri, delta = _check_inputs(x, n, tri, delta, falloff, rule)
    n, t1, t2 = _frame(n)
    e1, e2 = tri[1] - tri[0], tri[2] - tri[0]
    cr = np.cross(e1, e2)
    longest2 = max(e1 @ e1, e2 @ e2, (tri[2] - tri[1]) @ (tri[2] - tri[1]))
    if longest2 == 0 or np.linalg.norm(cr) <= DEGENERATE_REL * longest2:
        return 0.0
    m = cr / np.linalg.norm(cr)
    hs = m @ (x - tri[0])
    if abs(hs) < COPLANAR_REL * delta:
        return 0.0
    linear = falloff == "linear"
    if rule == "paper":
        d = point_triangle_distance(x, tri)
        if not d < delta:
            return 0.0
        g = (1.0 - d / delta) if linear else 1.0
        ball = None
        lin_weight = False
    else:
        g = 1.0
        ball = delta
        lin_weight = linear
    Vr = tri - x  # corners relative to x
    # in-plane inward edge normals: nu_i . (y - V_i) >= 0 inside
    inward = []
    for i in range(3):
        e = Vr[(i + 1) % 3] - Vr[i]
        nu = np.cross(m, e)
        nu /= np.linalg.norm(nu)
        if nu @ (Vr[(i + 2) % 3] - Vr[i]) < 0:
            nu = -nu
        inward.append((nu, Vr[i]))

    def section(psi):
        """The rays of azimuth psi that hit T (and the ball) as a segment [pa, pb] in (n, u)
        coordinates about x, or None. The section line of T's plane by the half-plane of azimuth
        psi is written exactly (nearest point f to x, unit direction l), then clipped."""
        u = math.cos(psi) * t1 + math.sin(psi) * t2
        k = np.cross(n, u)  # unit normal of the plane spanned by n and u
        kap = k @ m
        den = 1.0 - kap * kap
        if den <= 1e-300:
            return None
        beta = -hs / den
        f = (-kap * beta) * k + beta * m  # nearest point (relative to x) of the line
        l = np.cross(k, m)
        l /= np.linalg.norm(l)
        lo, hi = -math.inf, math.inf

        def clip(c0, c1):  # keep tau with c0 + tau c1 >= 0
            nonlocal lo, hi
            if c1 > 0:
                lo = max(lo, -c0 / c1)
            elif c1 < 0:
                hi = min(hi, -c0 / c1)
            elif c0 < 0:
                lo, hi = 1.0, 0.0

        for nu, vi in inward:
            clip(nu @ (f - vi), nu @ l)
        clip(f @ n, l @ n)  # the hemisphere
        clip(f @ u, l @ u)  # the half-plane of azimuth psi (not its opposite)
        if ball is not None:
            rest = ball * ball - f @ f
            if rest <= 0:
                return None
            r = math.sqrt(rest)
            lo, hi = max(lo, -r), min(hi, r)
        if not hi > lo:
            return None
        fa = np.array([f @ n, f @ u])
        la = np.array([l @ n, l @ u])
        return fa + lo * la, fa + hi * la, fa

    def G(psi):
        seg = section(psi)
        if seg is None:
            return 0.0
        pa, pb, fa = seg
        ta = math.atan2(pa[1], pa[0])
        tb = math.atan2(pb[1], pb[0])
        if ta > tb:
            ta, tb = tb, ta
        # (1/2) d(sin^2 theta) = cos(theta) sin(theta) d(theta)
        val = 0.5 * (math.sin(tb) - math.sin(ta)) * (math.sin(tb) + math.sin(ta))
        if lin_weight and tb > ta:
            f2 = fa @ fa  # the hit distance is t(theta) = |f|^2 / (f . (cos, sin))

            def wt(th):
                c, s_ = math.cos(th), math.sin(th)
                return (f2 / (fa[0] * c + fa[1] * s_) / delta) * c * s_

            val -= quad(wt, ta, tb, epsabs=tol * 1e-2, epsrel=1e-12, limit=200)[0]
        return val

    # azimuth breakpoints: points whose azimuth changes which edges/clips bound the segment
    cand = [v for v in Vr]
    for i in range(3):
        a, b = Vr[i], Vr[(i + 1) % 3]
        d = b - a
        # edge crosses the tangent plane n.y = 0
        den = d @ n
        if den != 0:
            t = -(a @ n) / den
            if 0 <= t <= 1:
                cand.append(a + t * d)
        if ball is not None:
            A, B, C = d @ d, a @ d, a @ a - ball * ball
            disc = B * B - A * C
            if disc > 0:
                for t in ((-B - math.sqrt(disc)) / A, (-B + math.sqrt(disc)) / A):
                    if 0 <= t <= 1:
                        cand.append(a + t * d)
    bps = [math.atan2(p @ t2, p @ t1) % (2 * math.pi) for p in cand
           if abs(p @ t1) + abs(p @ t2) > 0]
    # the remaining kinks (azimuths where the section line becomes tangent to the sphere's
    # circle) are left to the adaptive quadrature; a uniform sprinkle keeps it from starving
    bps += list(np.linspace(0.0, 2 * math.pi, 17))
    bps = sorted(set(bps))
    total = 0.0
    for a, b in zip(bps[:-1], bps[1:]):
        if b - a < 1e-14:
            continue
        total += quad(G, a, b, epsabs=tol, epsrel=1e-12, limit=400)[0]
    out = g * total / math.pi
    return min(max(out, 0.0), 1.0)
