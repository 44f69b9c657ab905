// The per-triangle occlusion kernel: the GLSL twin of aov_addon/core/kernel.py (read its docstring
// for the derivation); keep the two in step, tests compare them pixel by pixel.
//
// Inputs are relative to the receiver and in units of delta. Defines:
//   AOV_FALLOFF_LINEAR or AOV_FALLOFF_STEP (AOV_FALLOFF_MIXED with the exact rule: each triangle's
//   own, aov_step_here), AOV_RULE_EXACT, AOV_RULE_QUADRATURE or AOV_RULE_PAPER,
//   AOV_NODES_LOG, AOV_NODES_LIN (Gauss-Legendre nodes on [0, 1] of the two parts of the radius
//   integral of the exact linear falloff; uniforms aov_log_x/w and aov_lin_x/w), AOV_LOG_SPAN,
//   AOV_COPLANAR, AOV_COPLANAR_PER_DISTANCE, AOV_CROSS_FLOOR, AOV_DEGENERATE_AREA (from
//   aov_addon/core/tolerance.py).

#ifndef AOV_KERNEL_GLSL
#define AOV_KERNEL_GLSL

#define AOV_PI 3.14159265358979

// corners of the clipped polygon: a triangle cut by the tangent plane has at most 4, a convex quad
// (AOV_QUAD: two coplanar triangles drawn as one prism) at most 5; shorter polygons repeat corners
#ifdef AOV_QUAD
#define AOV_POLY_N 5
#else
#define AOV_POLY_N 4
#endif
#define AOV_NEXT(i) ((i) + 1 < AOV_POLY_N ? (i) + 1 : 0)

#if defined(AOV_FALLOFF_MIXED) && !defined(AOV_STEP_HERE)
#define AOV_STEP_HERE
// each occluder's own falloff (an object's override): the caller sets it before each triangle
bool aov_step_here = false;
#endif

#if defined(AOV_FALLOFF_LINEAR) && defined(AOV_RULE_QUADRATURE)
uniform float aov_log_x[AOV_NODES_LOG];
uniform float aov_log_w[AOV_NODES_LOG];
uniform float aov_lin_x[AOV_NODES_LIN];
uniform float aov_lin_w[AOV_NODES_LIN];
#endif

// numpy's arctan2: 0 where both arguments are 0 (GLSL leaves atan(0, 0) undefined, and llvmpipe
// does not give 0: a receiver exactly under a corner puts that corner at the disc's centre). Its
// own octant reduction and a least-squares odd polynomial of atan on [0, 1] (4e-8 rad off atan;
// the float32 result within 2.8e-7 rad of numpy's, about its ulp: tests/test_union.py): one
// division, where Mesa's lowering of atan(y, x) divides twice and is 3.3e-6 rad off; the kernel
// spends a quarter of its time in its arctangents (kernel_limit's microbenchmark)
float aov_atan2(float y, float x) {
    float ax = abs(x), ay = abs(y), hi = max(ax, ay);
    float r = hi > 0.0 ? min(ax, ay) / hi : 0.0;
    float r2 = r * r;
    float t = -0.004073309464553407;
    t = t * r2 + 0.021946611032890764;
    t = t * r2 - 0.056063176729487685;
    t = t * r2 + 0.0965625647048962;
    t = t * r2 - 0.13915802260706234;
    t = t * r2 + 0.1994850898576928;
    t = t * r2 - 0.333301066776892;
    t = t * r2 + 0.9999994368431477;
    // the octant's angle as c ± atan(r): one rounding of the sum
    bool steep = ay > ax, left = x < 0.0;
    float c = steep ? 1.5707963267948966 : (left ? 3.141592653589793 : 0.0);
    float angle = c + ((steep != left) ? -t : t) * r;
    return y < 0.0 ? -angle : angle;
}

// theta (a x b)/|a x b| with theta = atan2(|a x b|, a.b): the great arc from a to b.
vec3 aov_edge_term(vec3 a, vec3 b) {
    vec3 c = cross(a, b);
    float s = length(c);
    float theta = aov_atan2(s, dot(a, b));
    return c * (theta / max(s, AOV_CROSS_FLOOR));
}

// kernel.coplanar_threshold: the edge-on threshold float32 needs at this camera distance
float aov_coplanar_threshold(float distance_to_camera, float inv_delta) {
    return AOV_COPLANAR_PER_DISTANCE * distance_to_camera * inv_delta;
}

// kernel.edge_on_floor: AOV_COPLANAR of delta, or of the triangle's size (longest edge², units of
// delta²) where that is smaller, and at least AOV_EDGE_ON_PER_SIZE of its size
float aov_edge_on_floor(float longest2) {
    float size = sqrt(longest2);
    return max(AOV_COPLANAR * min(1.0, size), AOV_EDGE_ON_PER_SIZE * min(size, AOV_CUT_SIZE));
}

// kernel._plane: the plane's offset m·p from the corner nearest the receiver: a receiver a hair off
// a large triangle's plane near one of its corners (touching it) keeps its height, where m·p0 of a
// far corner would lose it to float32 rounding of that corner's length
float aov_plane_offset(vec3 m, vec3 p0, vec3 p1, vec3 p2, vec3 p3) {
    float d0 = dot(p0, p0), d1 = dot(p1, p1), d2 = dot(p2, p2), d3 = dot(p3, p3);
    vec3 near01 = d0 <= d1 ? p0 : p1, near23 = d2 <= d3 ? p2 : p3;
    return dot(m, min(d0, d1) <= min(d2, d3) ? near01 : near23);
}

vec3 aov_safe_normalize(vec3 v) {
    return v / max(length(v), AOV_CROSS_FLOOR);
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

// The part of the contour of (polygon ∩ ball) along edge (a, b): the chord [enter, leave] of the edge
// inside the ball (enter = leave = a when the edge misses it) and the angle about m of the circle
// arcs before and after it: a -> enter and leave -> b seen from the disc's centre where the edge
// meets the ball (no arc where its end is inside), a -> middle -> b where it misses it. An arc's
// angle needs only directions from the centre, and the arcs' vectors (end - start) telescope around
// the closed contour to the chords' (enter - leave). Branch free: SIMD lanes (llvmpipe) run every
// path anyway, so each edge costs one chord and one angle (of its two arcs) whatever its case.
struct AovEdge {
    vec3 enter; vec3 leave; float dphi;
};

// the arc from u to v about m as (cos, sin) times |u| |v|: (1, 0) where u or v is 0 (no arc)
vec2 aov_arc_turn(vec3 u, vec3 v, vec3 m) {
    vec2 z = vec2(dot(u, v), dot(m, cross(u, v)));
    return (z.x == 0.0 && z.y == 0.0) ? vec2(1.0, 0.0) : z;
}

AovEdge aov_edge_parts(vec3 a, vec3 b, vec3 centre, vec3 m, float r2) {
    vec3 d = b - a;
    float qa = max(dot(d, d), AOV_CROSS_FLOOR);
    float t0, t1;
    bool inside = aov_edge_in_ball(a, d, qa, r2, t0, t1);
    AovEdge edge;
    edge.enter = inside ? a + d * t0 : a;
    edge.leave = inside ? a + d * t1 : a;
    vec3 middle = 0.5 * (a + b);
    vec3 arc1_end = inside ? (t0 <= 0.0 ? a : edge.enter) : middle;
    vec3 arc2_start = inside ? (t1 >= 1.0 ? b : edge.leave) : middle;
    // both arcs turn the same way, together less than the edge's sweep seen from the centre (under
    // pi), so their angles add as the argument of their product: one arctangent, not two
    vec2 z1 = aov_arc_turn(a - centre, arc1_end - centre, m);
    vec2 z2 = aov_arc_turn(arc2_start - centre, b - centre, m);
    edge.dphi = aov_atan2(z1.x * z2.y + z1.y * z2.x, z1.x * z2.x - z1.y * z2.y);
    return edge;
}

// Contour integral of w x dw around (polygon ∩ ball of the given radius): chords' great arcs plus
// circle arcs, each arc (h/r2) m x (end - start) + (rho2/r2) dphi m, summed as one chord and one angle.
vec3 aov_ball_contour(vec3 poly[AOV_POLY_N], vec3 m, float h, float radius) {
    float r2 = radius * radius;
    float rho2 = max(r2 - h * h, 0.0);
    vec3 centre = m * h;
    vec3 total = vec3(0.0);
    vec3 chord = vec3(0.0);
    float dphi = 0.0;
    for (int i = 0; i < AOV_POLY_N; ++i) {
        vec3 a = poly[i];
        vec3 b = poly[AOV_NEXT(i)];
        if (dot(b - a, b - a) <= AOV_CROSS_FLOOR) continue;
        AovEdge edge = aov_edge_parts(a, b, centre, m, r2);
        total += aov_edge_term(edge.enter, edge.leave);
        chord += edge.enter - edge.leave;
        dphi += edge.dphi;
    }
    return total + (h / r2) * cross(m, chord) + ((rho2 / r2) * dphi) * m;
}

// Distance from the origin to the convex polygon (its plane: unit normal m, offset h). The foot
// c = m h counts as inside unless an edge's side test says outside by more than 1e-5 of the squared
// distance from the edge's start (kernel.polygon_distance_range): a clipped polygon can have an edge
// of float32 rounding length (a corner a hair off the tangent plane) whose direction, and so its
// side test, is noise. Near the outline both answers are the same distance, and the distance only
// decides an early-out: leaning to inside (|h|, the smaller) never drops a polygon that occludes.
float aov_polygon_near(vec3 poly[AOV_POLY_N], vec3 m, float h) {
    vec3 centre = m * h;
    float near2 = 1e30;
    bool inside = true;
    for (int i = 0; i < AOV_POLY_N; ++i) {
        vec3 a = poly[i];
        vec3 d = poly[AOV_NEXT(i)] - a;
        float t = clamp(-dot(a, d) / max(dot(d, d), AOV_CROSS_FLOOR), 0.0, 1.0);
        vec3 q = a + d * t;
        near2 = min(near2, dot(q, q));
        inside = inside && dot(m, cross(d, centre - a)) >= -1e-5 * dot(centre - a, centre - a);
    }
    return inside ? abs(h) : sqrt(near2);
}

// Signed solid angle of the triangle (a, b, c) seen from the origin (Van Oosterom-Strackee).
float aov_solid_angle(vec3 a, vec3 b, vec3 c) {
    float la = length(a), lb = length(b), lc = length(c);
    float num = dot(a, cross(b, c));
    float den = la * lb * lc + dot(a, b) * lc + dot(a, c) * lb + dot(b, c) * la;
    return 2.0 * aov_atan2(num, den);
}

float aov_asinh(float x) {
    float ax = abs(x);
    return sign(x) * log(ax + sqrt(ax * ax + 1.0));
}

// kernel.linear_ball_terms: pi * (linear occlusion) over Q = polygon ∩ unit ball,
// = |n.V|/2 - |h| J with V the contour of aov_ball_contour and J = ∫_Q (n.y)/|y|^3 dA; radius:
// the polygon was scaled by 1/radius (kernel.occlusion's radius), the falloff stays delta's.
float aov_linear_ball(vec3 poly[AOV_POLY_N], vec3 m, float h, vec3 n, float radius) {
    float rho2 = max(1.0 - h * h, 0.0);
    float hh = abs(h);
    float sgn = h < 0.0 ? -1.0 : 1.0;
    vec3 centre = m * h;
    vec3 total = vec3(0.0);
    vec3 chord = vec3(0.0);
    float dphi = 0.0;
    float omega = 0.0;
    float boundary = 0.0;
    for (int i = 0; i < AOV_POLY_N; ++i) {
        vec3 a = poly[i];
        vec3 b = poly[AOV_NEXT(i)];
        vec3 d = b - a;
        float qa = dot(d, d);
        if (qa <= AOV_CROSS_FLOOR) continue;
        AovEdge edge = aov_edge_parts(a, b, centre, m, 1.0);
        total += aov_edge_term(edge.enter, edge.leave);
        omega += sgn * aov_solid_angle(centre, edge.enter, edge.leave);
        vec3 e_hat = d * inversesqrt(qa);
        float s_in = dot(edge.enter, e_hat), s_out = dot(edge.leave, e_hat);
        float line = sqrt(max(dot(edge.enter, edge.enter) - s_in * s_in, hh * hh));
        boundary -= dot(n, cross(e_hat, m)) * (aov_asinh(s_out / line) - aov_asinh(s_in / line));
        chord += edge.enter - edge.leave;
        dphi += edge.dphi;
    }
    total += h * cross(m, chord) + (rho2 * dphi) * m;
    omega += (1.0 - hh) * dphi;
    boundary += dot(n, cross(m, chord));
    float j = sgn * dot(n, m) * abs(omega) + boundary;
    return abs(0.5 * dot(n, total)) - radius * hh * j;
}

vec3 aov_polygon_contour(vec3 poly[AOV_POLY_N]) {
    vec3 total = vec3(0.0);
    for (int i = 0; i < AOV_POLY_N; ++i) total += aov_edge_term(poly[i], poly[AOV_NEXT(i)]);
    return total;
}

// The polygon's bounding ball about its centroid lies outside the unit ball (with a margin for
// rounding): every point of it is farther than delta, so its occlusion is exactly 0.
bool aov_beyond(vec3 a, vec3 b, vec3 c) {
    vec3 g = (a + b + c) * (1.0 / 3.0);
    float r = sqrt(max(dot(a - g, a - g), max(dot(b - g, b - g), dot(c - g, c - g))));
    return length(g) - r > 1.0 + 1e-4;
}

bool aov_beyond(vec3 a, vec3 b, vec3 c, vec3 d) {
    vec3 g = (a + b + c + d) * 0.25;
    float r = sqrt(max(max(dot(a - g, a - g), dot(b - g, b - g)), max(dot(c - g, c - g), dot(d - g, d - g))));
    return length(g) - r > 1.0 + 1e-4;
}

// The occlusion of the clipped polygon (plane: unit normal m, offset h), by the compiled rule.
// near_whole: the distance to the unclipped polygon (only the paper rule reads it); radius: see
// aov_linear_ball.
float aov_clipped_value(vec3 poly[AOV_POLY_N], vec3 m, float h, vec3 n, float near_whole, float radius) {
    // nearest point and farthest corner of the clipped polygon
    float near = aov_polygon_near(poly, m, h);
    if (near >= 1.0) return 0.0;
    float far2 = 0.0;
    for (int i = 0; i < AOV_POLY_N; ++i) far2 = max(far2, dot(poly[i], poly[i]));
    float far = sqrt(far2);

    float value;
#if defined(AOV_RULE_PAPER)
    // g from the distance to the whole polygon, as the paper computes it before clipping
    near = near_whole;
    float full = abs(0.5 * dot(n, aov_polygon_contour(poly))) / AOV_PI;
  #if defined(AOV_FALLOFF_LINEAR)
    value = max(1.0 - near, 0.0) * full;
  #else
    value = full;
  #endif
#elif defined(AOV_FALLOFF_MIXED) && defined(AOV_RULE_EXACT)
    value = aov_step_here ? abs(0.5 * dot(n, aov_ball_contour(poly, m, h, 1.0))) / AOV_PI
                          : aov_linear_ball(poly, m, h, n, radius) / AOV_PI;
#elif defined(AOV_FALLOFF_STEP)
    value = abs(0.5 * dot(n, aov_ball_contour(poly, m, h, 1.0))) / AOV_PI;
#elif defined(AOV_RULE_EXACT)
    value = aov_linear_ball(poly, m, h, n, radius) / AOV_PI;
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

#ifndef AOV_QUAD
// Occlusion of a receiver at the origin with unit normal n by the triangle (p0, p1, p2), in [0, 1].
// coplanar: the plane distance under which the triangle is seen edge-on (see coplanar_threshold).
// radius (the exact rule, in (0, 1]): only directions that meet it within that distance count
// (kernel.occlusion's radius: the triangle scaled by 1/radius, its thresholds with it). With 1.0
// every scaling is exact, so aov_occlusion is the kernel without a radius bit for bit.
float aov_occlusion_within(vec3 p0, vec3 p1, vec3 p2, vec3 n, bool two_sided, float coplanar, float radius) {
    p0 = p0 / radius;
    p1 = p1 / radius;
    p2 = p2 / radius;
    if (aov_beyond(p0, p1, p2)) return 0.0;  // e.g. the corners of its box
    vec3 c = cross(p1 - p0, p2 - p0);
    float area2 = length(c);
    vec3 e0 = p1 - p0, e1 = p2 - p1, e2 = p0 - p2;
    float longest2 = max(dot(e0, e0), max(dot(e1, e1), dot(e2, e2)));
    if (!(area2 > AOV_DEGENERATE_AREA * longest2)) return 0.0;
    vec3 m = c / max(area2, AOV_CROSS_FLOOR);
    float h = aov_plane_offset(m, p0, p1, p2, p2);
    float edge_on = max(coplanar, aov_edge_on_floor(longest2 * radius * radius)) / radius;
    if (abs(h) <= edge_on || abs(h) >= 1.0) return 0.0;
    if (!two_sided && h >= 0.0) return 0.0;

    // clip to n.y >= 0 (Sutherland-Hodgman's polygon, in closed form): rotate the corners so that
    // q0 is the first kept one of the run of kept corners, then the polygon is q0 [q1 [q2]] and the
    // crossings. No dynamically indexed array: on SIMD software GL each such store is a per-lane
    // scatter, which cost more than the whole contour.
    float d0 = dot(p0, n), d1 = dot(p1, n), d2 = dot(p2, n);
    bool k0 = d0 >= 0.0, k1 = d1 >= 0.0, k2 = d2 >= 0.0;
    int count = int(k0) + int(k1) + int(k2);
    if (count == 0) return 0.0;
    // first corner of the kept run: the kept corner whose predecessor is not kept (corner 0 if all)
    int first = (k0 && !k2) ? 0 : ((k1 && !k0) ? 1 : ((k2 && !k1) ? 2 : 0));
    vec3 q0 = first == 0 ? p0 : (first == 1 ? p1 : p2);
    vec3 q1 = first == 0 ? p1 : (first == 1 ? p2 : p0);
    vec3 q2 = first == 0 ? p2 : (first == 1 ? p0 : p1);
    float g0 = first == 0 ? d0 : (first == 1 ? d1 : d2);
    float g1 = first == 0 ? d1 : (first == 1 ? d2 : d0);
    float g2 = first == 0 ? d2 : (first == 1 ? d0 : d1);
    // crossings on the edges q0->q1 (count 1), q1->q2 (count 2) and q2->q0 (count 1 or 2), in the
    // arithmetic order of the clip loop (edge start i, end j): (d_i p_j - d_j p_i) / (d_i - d_j)
    vec3 cut01 = (g0 * q1 - g1 * q0) / (count == 1 ? g0 - g1 : 1.0);
    vec3 cut12 = (g1 * q2 - g2 * q1) / (count == 2 ? g1 - g2 : 1.0);
    vec3 cut20 = (g2 * q0 - g0 * q2) / (count < 3 ? g2 - g0 : 1.0);
    vec3 poly[AOV_POLY_N];
    poly[0] = q0;
    poly[1] = count == 1 ? cut01 : q1;
    poly[2] = count == 1 ? cut20 : (count == 2 ? cut12 : q2);
    poly[3] = count == 3 ? q2 : cut20;
    float near_whole = 0.0;
#if defined(AOV_RULE_PAPER)
    near_whole = aov_polygon_near(vec3[4](p0, p1, p2, p2), m, h);
#endif
    return aov_clipped_value(poly, m, h, n, near_whole, radius);
}

float aov_occlusion(vec3 p0, vec3 p1, vec3 p2, vec3 n, bool two_sided, float coplanar) {
    return aov_occlusion_within(p0, p1, p2, n, two_sided, coplanar, 1.0);
}
#else
// Occlusion by the convex planar quad (p0, p1, p2, p3) (two coplanar triangles sharing the
// diagonal p0-p2 or p1-p3): exactly the sum of the two triangles' occlusions, as each term is an
// integral over the polygon, with one prism, one prologue and 5 contour edges instead of 2 x 4.
float aov_occlusion_quad_within(vec3 p0, vec3 p1, vec3 p2, vec3 p3, vec3 n, bool two_sided, float coplanar,
                                float radius) {
    p0 = p0 / radius;
    p1 = p1 / radius;
    p2 = p2 / radius;
    p3 = p3 / radius;
    if (aov_beyond(p0, p1, p2, p3)) return 0.0;
    vec3 c = cross(p2 - p0, p3 - p1);
    float area2 = length(c);
    vec3 e0 = p1 - p0, e1 = p2 - p1, e2 = p3 - p2, e3 = p0 - p3;
    float longest2 = max(max(dot(e0, e0), dot(e1, e1)), max(dot(e2, e2), dot(e3, e3)));
    if (!(area2 > AOV_DEGENERATE_AREA * longest2)) return 0.0;
    vec3 m = c / max(area2, AOV_CROSS_FLOOR);
    float h = aov_plane_offset(m, p0, p1, p2, p3);
    float edge_on = max(coplanar, aov_edge_on_floor(longest2 * radius * radius)) / radius;
    if (abs(h) <= edge_on || abs(h) >= 1.0) return 0.0;
    if (!two_sided && h >= 0.0) return 0.0;

    // the triangle's closed-form clip with four corners: the kept corners of a convex polygon are
    // one run; q0 its first, then q0 .. q(count-1), the crossing leaving the run and the one
    // entering it
    float d0 = dot(p0, n), d1 = dot(p1, n), d2 = dot(p2, n), d3 = dot(p3, n);
    bool k0 = d0 >= 0.0, k1 = d1 >= 0.0, k2 = d2 >= 0.0, k3 = d3 >= 0.0;
    int count = int(k0) + int(k1) + int(k2) + int(k3);
    if (count == 0) return 0.0;
    int first = (k0 && !k3) ? 0 : ((k1 && !k0) ? 1 : ((k2 && !k1) ? 2 : ((k3 && !k2) ? 3 : 0)));
    vec3 q0 = first == 0 ? p0 : (first == 1 ? p1 : (first == 2 ? p2 : p3));
    vec3 q1 = first == 0 ? p1 : (first == 1 ? p2 : (first == 2 ? p3 : p0));
    vec3 q2 = first == 0 ? p2 : (first == 1 ? p3 : (first == 2 ? p0 : p1));
    vec3 q3 = first == 0 ? p3 : (first == 1 ? p0 : (first == 2 ? p1 : p2));
    float g0 = first == 0 ? d0 : (first == 1 ? d1 : (first == 2 ? d2 : d3));
    float g1 = first == 0 ? d1 : (first == 1 ? d2 : (first == 2 ? d3 : d0));
    float g2 = first == 0 ? d2 : (first == 1 ? d3 : (first == 2 ? d0 : d1));
    float g3 = first == 0 ? d3 : (first == 1 ? d0 : (first == 2 ? d1 : d2));
    // leaving the run on q(count-1) -> q(count), entering it on q3 -> q0
    vec3 cut01 = (g0 * q1 - g1 * q0) / (count == 1 ? g0 - g1 : 1.0);
    vec3 cut12 = (g1 * q2 - g2 * q1) / (count == 2 ? g1 - g2 : 1.0);
    vec3 cut23 = (g2 * q3 - g3 * q2) / (count == 3 ? g2 - g3 : 1.0);
    vec3 cut30 = (g3 * q0 - g0 * q3) / (count < 4 ? g3 - g0 : 1.0);
    vec3 leave = count == 1 ? cut01 : (count == 2 ? cut12 : cut23);
    vec3 poly[AOV_POLY_N];
    poly[0] = q0;
    poly[1] = count == 1 ? leave : q1;
    poly[2] = count == 1 ? cut30 : (count == 2 ? leave : q2);
    poly[3] = count <= 2 ? cut30 : (count == 3 ? leave : q3);
    poly[4] = count == 4 ? q3 : cut30;
    float near_whole = 0.0;
#if defined(AOV_RULE_PAPER)
    near_whole = aov_polygon_near(vec3[5](p0, p1, p2, p3, p3), m, h);
#endif
    return aov_clipped_value(poly, m, h, n, near_whole, radius);
}

float aov_occlusion_quad(vec3 p0, vec3 p1, vec3 p2, vec3 p3, vec3 n, bool two_sided, float coplanar) {
    return aov_occlusion_quad_within(p0, p1, p2, p3, n, two_sided, coplanar, 1.0);
}
#endif

#endif
