// The per-triangle occlusion kernel: the GLSL twin of aov_addon/core/kernel.py (read its docstring
// for the derivation); keep the two in step, tests compare them pixel by pixel.
//
// Inputs are relative to the receiver and in units of delta. Defines:
//   AOV_FALLOFF_LINEAR or AOV_FALLOFF_STEP, AOV_RULE_EXACT, AOV_RULE_QUADRATURE or AOV_RULE_PAPER,
//   AOV_NODES_LOG, AOV_NODES_LIN (Gauss-Legendre nodes on [0, 1] of the two parts of the radius
//   integral of the exact linear falloff; uniforms aov_log_x/w and aov_lin_x/w), AOV_LOG_SPAN,
//   AOV_COPLANAR, AOV_COPLANAR_PER_DISTANCE, AOV_CROSS_FLOOR, AOV_DEGENERATE_AREA (from
//   aov_addon/core/tolerance.py).

#ifndef AOV_KERNEL_GLSL
#define AOV_KERNEL_GLSL

#define AOV_PI 3.14159265358979

#if defined(AOV_FALLOFF_LINEAR) && defined(AOV_RULE_QUADRATURE)
uniform float aov_log_x[AOV_NODES_LOG];
uniform float aov_log_w[AOV_NODES_LOG];
uniform float aov_lin_x[AOV_NODES_LIN];
uniform float aov_lin_w[AOV_NODES_LIN];
#endif

// theta (a x b)/|a x b| with theta = atan2(|a x b|, a.b): the great arc from a to b.
vec3 aov_edge_term(vec3 a, vec3 b) {
    vec3 c = cross(a, b);
    float s = length(c);
    float theta = atan(s, dot(a, b));
    return c * (theta / max(s, AOV_CROSS_FLOOR));
}

// kernel.coplanar_threshold: the edge-on threshold for a receiver at this camera distance
float aov_coplanar_threshold(float distance_to_camera, float inv_delta) {
    return max(AOV_COPLANAR, AOV_COPLANAR_PER_DISTANCE * distance_to_camera * inv_delta);
}

vec3 aov_safe_normalize(vec3 v) {
    return v / max(length(v), AOV_CROSS_FLOOR);
}

vec3 aov_arc_term(vec3 start, vec3 end, vec3 centre, vec3 m, float h, float rho2, float r2) {
    vec3 u = start - centre;
    vec3 v = end - centre;
    float dphi = atan(dot(m, cross(u, v)), dot(u, v));
    return (h / r2) * cross(m, end - start) + ((rho2 / r2) * dphi) * m;
}

// kernel._edge_in_ball: the part [t0, t1] of the edge a + t d (t in [0, 1], qa = |d|^2 > 0) inside
// the ball |y|^2 <= r2, from the roots of |a + t d|^2 = r2 without cancellation.
bool aov_edge_in_ball(vec3 a, vec3 d, float qa, float r2, out float t0, out float t1) {
    float qb = dot(a, d);
    float qc = dot(a, a) - r2;
    float disc = qb * qb - qa * qc;
    float sq = sqrt(max(disc, 0.0));
    float qq = -(qb + (qb >= 0.0 ? sq : -sq));
    if (abs(qq) <= AOV_CROSS_FLOOR) qq = -AOV_CROSS_FLOOR;
    float t_one = qq / qa;
    float t_two = qc / qq;
    t0 = clamp(min(t_one, t_two), 0.0, 1.0);
    t1 = clamp(max(t_one, t_two), 0.0, 1.0);
    return disc > 0.0 && t1 > t0;
}

// Contour integral of w x dw around (polygon ∩ ball of the given radius).
vec3 aov_ball_contour(vec3 poly[4], vec3 m, float h, float radius) {
    float r2 = radius * radius;
    float rho2 = max(r2 - h * h, 0.0);
    float rho = sqrt(rho2);
    vec3 centre = m * h;
    vec3 total = vec3(0.0);
    for (int i = 0; i < 4; ++i) {
        vec3 a = poly[i];
        vec3 b = poly[(i + 1) & 3];
        vec3 d = b - a;
        float qa = dot(d, d);
        if (qa <= AOV_CROSS_FLOOR) continue;
        float t0, t1;
        bool inside = aov_edge_in_ball(a, d, qa, r2, t0, t1);
        vec3 enter = a + d * t0;
        vec3 leave = a + d * t1;
        vec3 on_a = centre + rho * aov_safe_normalize(a - centre);
        vec3 on_b = centre + rho * aov_safe_normalize(b - centre);
        if (inside) {
            total += aov_edge_term(enter, leave);
            if (t0 > 0.0) total += aov_arc_term(on_a, enter, centre, m, h, rho2, r2);
            if (t1 < 1.0) total += aov_arc_term(leave, on_b, centre, m, h, rho2, r2);
        } else {
            total += aov_arc_term(on_a, on_b, centre, m, h, rho2, r2);
        }
    }
    return total;
}

// Distance from the origin to the convex polygon (its plane: unit normal m, offset h).
float aov_polygon_near(vec3 poly[4], vec3 m, float h) {
    vec3 centre = m * h;
    float near2 = 1e30;
    bool inside = true;
    for (int i = 0; i < 4; ++i) {
        vec3 a = poly[i];
        vec3 d = poly[(i + 1) & 3] - a;
        float t = clamp(-dot(a, d) / max(dot(d, d), AOV_CROSS_FLOOR), 0.0, 1.0);
        vec3 q = a + d * t;
        near2 = min(near2, dot(q, q));
        inside = inside && dot(m, cross(d, centre - a)) >= 0.0;
    }
    return inside ? abs(h) : sqrt(near2);
}

// Signed solid angle of the triangle (a, b, c) seen from the origin (Van Oosterom-Strackee).
float aov_solid_angle(vec3 a, vec3 b, vec3 c) {
    float la = length(a), lb = length(b), lc = length(c);
    float num = dot(a, cross(b, c));
    float den = la * lb * lc + dot(a, b) * lc + dot(a, c) * lb + dot(b, c) * la;
    return 2.0 * atan(num, den);
}

float aov_asinh(float x) {
    float ax = abs(x);
    return sign(x) * log(ax + sqrt(ax * ax + 1.0));
}

// kernel.linear_ball_terms: pi * (linear occlusion) over Q = polygon ∩ unit ball,
// = |n.V|/2 - |h| J with V the contour of aov_ball_contour and J = ∫_Q (n.y)/|y|^3 dA.
float aov_linear_ball(vec3 poly[4], vec3 m, float h, vec3 n) {
    float rho2 = max(1.0 - h * h, 0.0);
    float rho = sqrt(rho2);
    float hh = abs(h);
    float sgn = h < 0.0 ? -1.0 : 1.0;
    vec3 centre = m * h;
    vec3 total = vec3(0.0);
    float omega = 0.0;
    float boundary = 0.0;
    for (int i = 0; i < 4; ++i) {
        vec3 a = poly[i];
        vec3 b = poly[(i + 1) & 3];
        vec3 d = b - a;
        float qa = dot(d, d);
        if (qa <= AOV_CROSS_FLOOR) continue;
        float t0, t1;
        bool inside = aov_edge_in_ball(a, d, qa, 1.0, t0, t1);
        vec3 enter = a + d * t0;
        vec3 leave = a + d * t1;
        vec3 on_a = centre + rho * aov_safe_normalize(a - centre);
        vec3 on_b = centre + rho * aov_safe_normalize(b - centre);
        vec3 arc_start[2];
        vec3 arc_end[2];
        int arcs = 0;
        if (inside) {
            total += aov_edge_term(enter, leave);
            omega += sgn * aov_solid_angle(centre, enter, leave);
            vec3 e_hat = d * inversesqrt(qa);
            float s_in = dot(enter, e_hat), s_out = dot(leave, e_hat);
            float line = sqrt(max(dot(enter, enter) - s_in * s_in, hh * hh));
            boundary -= dot(n, cross(e_hat, m)) * (aov_asinh(s_out / line) - aov_asinh(s_in / line));
            if (t0 > 0.0) { arc_start[arcs] = on_a; arc_end[arcs] = enter; ++arcs; }
            if (t1 < 1.0) { arc_start[arcs] = leave; arc_end[arcs] = on_b; ++arcs; }
        } else {
            arc_start[0] = on_a; arc_end[0] = on_b; arcs = 1;
        }
        for (int k = 0; k < arcs; ++k) {
            vec3 u = arc_start[k] - centre;
            vec3 v = arc_end[k] - centre;
            float dphi = atan(dot(m, cross(u, v)), dot(u, v));
            total += h * cross(m, arc_end[k] - arc_start[k]) + (rho2 * dphi) * m;
            omega += (1.0 - hh) * dphi;
            boundary -= dot(n, cross(m, arc_start[k] - arc_end[k]));
        }
    }
    float j = sgn * dot(n, m) * abs(omega) + boundary;
    return abs(0.5 * dot(n, total)) - hh * j;
}

vec3 aov_polygon_contour(vec3 poly[4]) {
    vec3 total = vec3(0.0);
    for (int i = 0; i < 4; ++i) total += aov_edge_term(poly[i], poly[(i + 1) & 3]);
    return total;
}

// Occlusion of a receiver at the origin with unit normal n by the triangle (p0, p1, p2), in [0, 1].
// coplanar: the plane distance under which the triangle is seen edge-on (see coplanar_threshold).
float aov_occlusion(vec3 p0, vec3 p1, vec3 p2, vec3 n, bool two_sided, float coplanar) {
    vec3 c = cross(p1 - p0, p2 - p0);
    float area2 = length(c);
    vec3 e0 = p1 - p0, e1 = p2 - p1, e2 = p0 - p2;
    float longest2 = max(dot(e0, e0), max(dot(e1, e1), dot(e2, e2)));
    if (!(area2 > AOV_DEGENERATE_AREA * longest2)) return 0.0;
    vec3 m = c / max(area2, AOV_CROSS_FLOOR);
    float h = dot(m, p0);
    if (abs(h) <= coplanar || abs(h) >= 1.0) return 0.0;
    if (!two_sided && h >= 0.0) return 0.0;

    // Sutherland-Hodgman clip to n.y >= 0; crossings only between d >= 0 and d < 0 corners
    vec3 p[3] = vec3[3](p0, p1, p2);
    float dist[3] = float[3](dot(p0, n), dot(p1, n), dot(p2, n));
    vec3 poly[4];
    int count = 0;
    for (int i = 0; i < 3; ++i) {
        int j = (i + 1) % 3;
        bool keep = dist[i] >= 0.0;
        if (keep) { poly[count] = p[i]; ++count; }
        if (keep != (dist[j] >= 0.0)) {
            poly[count] = (dist[i] * p[j] - dist[j] * p[i]) / (dist[i] - dist[j]);
            ++count;
        }
    }
    if (count < 3) return 0.0;
    if (count == 3) poly[3] = poly[2];

    // nearest point and farthest corner of the clipped polygon
    float near = aov_polygon_near(poly, m, h);
    if (near >= 1.0) return 0.0;
    float far = sqrt(max(max(dot(poly[0], poly[0]), dot(poly[1], poly[1])),
                         max(dot(poly[2], poly[2]), dot(poly[3], poly[3]))));

    float value;
#if defined(AOV_RULE_PAPER)
    // g from the distance to the whole triangle, as the paper computes it before clipping
    near = aov_polygon_near(vec3[4](p0, p1, p2, p2), m, h);
    float full = abs(0.5 * dot(n, aov_polygon_contour(poly))) / AOV_PI;
  #if defined(AOV_FALLOFF_LINEAR)
    value = max(1.0 - near, 0.0) * full;
  #else
    value = full;
  #endif
#elif defined(AOV_FALLOFF_STEP)
    value = abs(0.5 * dot(n, aov_ball_contour(poly, m, h, 1.0))) / AOV_PI;
#elif defined(AOV_RULE_EXACT)
    value = aov_linear_ball(poly, m, h, n) / AOV_PI;
#else
    // see kernel.linear_nodes: log-spaced on [near, mid], linear on [mid, upper]
    float upper = min(far, 1.0);
    float mid = min(upper, AOV_LOG_SPAN * near);
    float log_span = log(mid / near);
    value = far < 1.0 ? (1.0 - far) * abs(0.5 * dot(n, aov_polygon_contour(poly))) / AOV_PI : 0.0;
    for (int k = 0; k < AOV_NODES_LOG; ++k) {
        float s = near * exp(aov_log_x[k] * log_span);
        value += aov_log_w[k] * s * log_span * abs(0.5 * dot(n, aov_ball_contour(poly, m, h, s))) / AOV_PI;
    }
    for (int k = 0; k < AOV_NODES_LIN; ++k) {
        float s = mid + aov_lin_x[k] * (upper - mid);
        value += aov_lin_w[k] * (upper - mid) * abs(0.5 * dot(n, aov_ball_contour(poly, m, h, s))) / AOV_PI;
    }
#endif
    return clamp(value, 0.0, 1.0);
}

#endif
