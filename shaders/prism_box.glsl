// The oriented box around a triangle that bounds the points within `reach` of it (the set where its
// falloff is non-zero): axes along its longest edge, across it in its plane, and its normal; grown
// by reach plus the float32 rounding of the frame, relative to the triangle's size
// (TOL.prism_margin_size). A one-sided triangle occludes only the points in front of it (the kernel
// returns 0 behind its plane), so its box stops just behind the plane (the back-facing cull): by
// the frame's rounding and AOV_PRISM_MARGIN of reach. Corner id = x + 2y + 4z (0..7). prism.vert
// and gpu_prism.vert draw it; camera_pass.prisms_containing_eye is its float64 twin.
#ifndef AOV_PRISM_BOX_GLSL
#define AOV_PRISM_BOX_GLSL

float aov_prism_back(float grow, float reach, bool two_sided) {
#ifdef AOV_FULL_BOXES
    return grow;  // the benchmark's "before" of the back-facing cull
#else
    return two_sided ? grow : (grow - reach) + AOV_PRISM_MARGIN * reach;
#endif
}

vec3 aov_prism_corner(vec3 a, vec3 b, vec3 c, float reach, bool two_sided, int corner) {
    vec3 ab = b - a, bc = c - b, ca = a - c;
    float lab = dot(ab, ab), lbc = dot(bc, bc), lca = dot(ca, ca);
    vec3 e = normalize(lab >= lbc && lab >= lca ? ab : (lbc >= lca ? bc : ca));
    vec3 m = normalize(cross(ab, -ca));
    vec3 w = cross(m, e);
    float grow = reach + AOV_PRISM_MARGIN_SIZE * sqrt(max(lab, max(lbc, lca)));
    vec2 pb = vec2(dot(ab, e), dot(ab, w)), pc = vec2(dot(-ca, e), dot(-ca, w));
    vec2 lo = min(vec2(0.0), min(pb, pc)) - grow;
    vec2 hi = max(vec2(0.0), max(pb, pc)) + grow;
    return a + ((corner & 1) != 0 ? hi.x : lo.x) * e + ((corner & 2) != 0 ? hi.y : lo.y) * w
             + ((corner & 4) != 0 ? grow : -aov_prism_back(grow, reach, two_sided)) * m;
}

// The same box around the convex planar quad (a, b, c, d): axes along its longest side, across it
// in its plane, and its normal (from the diagonals).
vec3 aov_prism_corner_quad(vec3 a, vec3 b, vec3 c, vec3 d, float reach, bool two_sided, int corner) {
    vec3 ab = b - a, bc = c - b, cd = d - c, da = a - d;
    float lab = dot(ab, ab), lbc = dot(bc, bc), lcd = dot(cd, cd), lda = dot(da, da);
    vec3 e = normalize(lab >= lbc && lab >= lcd && lab >= lda ? ab
                       : (lbc >= lcd && lbc >= lda ? bc : (lcd >= lda ? cd : da)));
    vec3 m = normalize(cross(c - a, d - b));
    vec3 w = cross(m, e);
    float grow = reach + AOV_PRISM_MARGIN_SIZE * sqrt(max(max(lab, lbc), max(lcd, lda)));
    vec2 pb = vec2(dot(ab, e), dot(ab, w)), pc = vec2(dot(c - a, e), dot(c - a, w));
    vec2 pd = vec2(dot(-da, e), dot(-da, w));
    vec2 lo = min(min(vec2(0.0), pb), min(pc, pd)) - grow;
    vec2 hi = max(max(vec2(0.0), pb), max(pc, pd)) + grow;
    return a + ((corner & 1) != 0 ? hi.x : lo.x) * e + ((corner & 2) != 0 ? hi.y : lo.y) * w
             + ((corner & 4) != 0 ? grow : -aov_prism_back(grow, reach, two_sided)) * m;
}

#endif
