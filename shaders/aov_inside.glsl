// Signed solid angle of a triangle clipped to the unit ball, seen from the origin: the GLSL twin of
// aov_addon/core/enclosure.py (read its docstring); tests compare the two.
// Positive where the origin is behind the triangle. Needs aov_kernel.glsl (its defines and helpers).

#ifndef AOV_INSIDE_GLSL
#define AOV_INSIDE_GLSL

float aov_sector(vec3 start, vec3 end, vec3 centre, vec3 m, float ah) {
    vec3 u = start - centre;
    vec3 v = end - centre;
    return (1.0 - ah) * aov_atan2(dot(m, cross(u, v)), dot(u, v));
}

float aov_ball_solid_angle(vec3 p0, vec3 p1, vec3 p2) {
    vec3 c = cross(p1 - p0, p2 - p0);
    float area2 = length(c);
    vec3 e0 = p1 - p0, e1 = p2 - p1, e2 = p0 - p2;
    float longest2 = max(dot(e0, e0), max(dot(e1, e1), dot(e2, e2)));
    if (!(area2 > AOV_DEGENERATE_AREA * longest2)) return 0.0;
    vec3 m = c / max(area2, AOV_CROSS_FLOOR);
    float h = dot(m, p0);
    float ah = abs(h);
    if (ah <= aov_edge_on_floor(longest2) || ah >= 1.0) return 0.0;
    float rho = sqrt(max(1.0 - h * h, 0.0));
    vec3 centre = m * h;
    vec3 p[3] = vec3[3](p0, p1, p2);
    float total = 0.0;
    for (int i = 0; i < 3; ++i) {
        vec3 a = p[i];
        vec3 b = p[(i + 1) % 3];
        vec3 d = b - a;
        float qa = dot(d, d);
        if (qa <= AOV_CROSS_FLOOR) continue;
        float qb = dot(a, d);
        float qc = dot(a, a) - 1.0;
        float disc = qb * qb - qa * qc;
        float sq = sqrt(max(disc, 0.0));
        float qq = -(qb + (qb >= 0.0 ? sq : -sq));
        if (abs(qq) <= AOV_CROSS_FLOOR) qq = -AOV_CROSS_FLOOR;
        float t_one = qq / qa;
        float t_two = qc / qq;
        float t0 = clamp(min(t_one, t_two), 0.0, 1.0);
        float t1 = clamp(max(t_one, t_two), 0.0, 1.0);
        bool inside = disc > 0.0 && t1 > t0;
        vec3 on_a = centre + rho * aov_safe_normalize(a - centre);
        vec3 on_b = centre + rho * aov_safe_normalize(b - centre);
        if (inside) {
            vec3 enter = a + d * t0;
            vec3 leave = a + d * t1;
            float o = dot(m, cross(enter - centre, leave - centre));
            float le = length(enter), ll = length(leave);
            total += 2.0 * aov_atan2(o, le * ll + ah * (le + ll) + dot(enter, leave));
            if (t0 > 0.0) total += aov_sector(on_a, enter, centre, m, ah);
            if (t1 < 1.0) total += aov_sector(leave, on_b, centre, m, ah);
        } else {
            total += aov_sector(on_a, on_b, centre, m, ah);
        }
    }
    return h > 0.0 ? total : -total;
}

#endif
