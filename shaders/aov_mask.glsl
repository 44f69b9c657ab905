// Ray masks and the union rule: the GLSL twin of aov_addon/core/raymask.py (read its docstring);
// tests compare the two. Inputs are relative to the receiver and in units of delta, as the kernel's.
// AOV_QUAD: masks of convex quads (4 edges), else of triangles. Needs AOV_FALLOFF_LINEAR or _STEP.

#ifndef AOV_MASK_GLSL
#define AOV_MASK_GLSL
#include "aov_rays.glsl"

#ifdef AOV_QUAD
#define AOV_MASK_EDGES 4
#else
#define AOV_MASK_EDGES 3
#endif

// raymask.tangent_frame: Frisvad's frame of q = to_frame n, rotated back (to_frame is a rotation:
// its inverse is its transpose, v * M = transpose(M) v)
void aov_tangent_frame(vec3 n, mat3 to_frame, out vec3 t, out vec3 b) {
    vec3 q = to_frame * n;
    float a = 1.0 / max(1.0 + q.z, 1e-30);
    float c = -q.x * q.y * a;
    t = vec3(1.0 - q.x * q.x * a, c, -q.x) * to_frame;
    b = vec3(c, 1.0 - q.y * q.y * a, -q.y) * to_frame;
}

bool aov_lex_less(vec3 a, vec3 b) {
    return a.x < b.x || (a.x == b.x && (a.y < b.y || (a.y == b.y && a.z < b.z)));
}

// raymask.edge_normals: the edge plane's normal from the corners in canonical order, without
// contraction, so that both polygons sharing the edge compute the same vector in any program
vec3 aov_edge_normal(vec3 a, vec3 b) {
    bool swap = !aov_lex_less(a, b);
    vec3 lo = swap ? b : a;
    vec3 hi = swap ? a : b;
    precise float ex = lo.y * hi.z - lo.z * hi.y;
    precise float ey = lo.z * hi.x - lo.x * hi.z;
    precise float ez = lo.x * hi.y - lo.y * hi.x;
    vec3 e = vec3(ex, ey, ez);
    return swap ? -e : e;
}

// Whether the ray (xyz direction, w linear length) meets the polygon with inward edge normals e,
// their tie rules, plane normal mt (all in the tangent frame) and plane distance ah within its length
bool aov_ray_blocked(vec4 ray, vec3 e[AOV_MASK_EDGES], bool tie[AOV_MASK_EDGES], vec3 mt, float ah) {
    bool inside = true;
    for (int k = 0; k < AOV_MASK_EDGES; ++k) {
        float s = dot(ray.xyz, e[k]);
        inside = inside && (s > 0.0 || (s == 0.0 && tie[k]));
    }
#ifdef AOV_FALLOFF_LINEAR
    return inside && ah < ray.w * abs(dot(ray.xyz, mt));
#else
    return inside && ah < abs(dot(ray.xyz, mt));
#endif
}

#ifndef AOV_MASK_DIRECT
// raymask.edge_table: per texel of the upper hemisphere (hemi-octahedral map, AOV_EDGE_RES
// texels a side, 4 texels each: the rays surely inside the plane of the texel's direction u, words
// 0-3 and 4-7, then the rays maybe inside), by the table's margin over every direction of the texel
uniform usampler2D aov_edge_table;

ivec2 aov_hemi_texel(vec3 u) {
    vec2 p = u.xy / max(abs(u.x) + abs(u.y) + abs(u.z), AOV_CROSS_FLOOR);
    vec2 s = vec2(p.x + p.y, p.x - p.y);
    return clamp(ivec2(floor((s * 0.5 + 0.5) * float(AOV_EDGE_RES))), ivec2(0), ivec2(AOV_EDGE_RES - 1));
}

// Keeps the rays that may be on the inner side of the edge plane with normal e: a superset of those
// the exact test keeps. A lower-hemisphere e is the complement of the surely-inside rays of -e.
void aov_edge_candidates(vec3 e, inout uvec4 lo, inout uvec4 hi) {
    bool upper = e.z > 0.0 || (e.z == 0.0 && (e.x > 0.0 || (e.x == 0.0 && e.y > 0.0)));
    ivec2 t = aov_hemi_texel(upper ? e : -e);
    int x = 4 * t.x + (upper ? 2 : 0);
    uvec4 a = texelFetch(aov_edge_table, ivec2(x, t.y), 0);
    uvec4 b = texelFetch(aov_edge_table, ivec2(x + 1, t.y), 0);
    lo &= upper ? a : ~a;
    hi &= upper ? b : ~b;
}
#endif

// The rays (aov_rays.glsl) of the receiver at the origin with unit normal n that meet the convex
// polygon p within their length (step: within 1): bit i of word w is ray 32 w + i. Each ray is
// decided by the exact test (aov_ray_blocked); the edge table only skips rays that surely fail it
// (AOV_MASK_DIRECT: test every ray), so both give the same bits. to_frame = AOV_FRAME_ROTATION times
// the rotation from the inputs' frame (camera space) to the world's (raymask.frame_matrix): the
// rays' frame follows the world normal, so a receiver gets the same rays in every view and the gather.
void aov_mask(vec3 p[AOV_MASK_EDGES], vec3 n, mat3 to_frame, out uint bits[AOV_MASK_WORDS]) {
#ifdef AOV_QUAD
    vec3 m = cross(p[2] - p[0], p[3] - p[1]);
#else
    vec3 m = cross(p[1] - p[0], p[2] - p[0]);
#endif
    m = m / max(length(m), AOV_CROSS_FLOOR);
    float h = dot(m, p[0]);
    float ah = abs(h);
    float side = h < 0.0 ? -1.0 : 1.0;
    vec3 t, b;
    aov_tangent_frame(n, to_frame, t, b);
    vec3 e[AOV_MASK_EDGES];
    bool tie[AOV_MASK_EDGES];
    uvec4 lo = uvec4(0xffffffffu), hi = uvec4(0xffffffffu);
    for (int k = 0; k < AOV_MASK_EDGES; ++k) {
        vec3 ew = side * aov_edge_normal(p[k], p[k + 1 < AOV_MASK_EDGES ? k + 1 : 0]);
        e[k] = vec3(dot(t, ew), dot(b, ew), dot(n, ew));
        tie[k] = aov_lex_less(vec3(0.0), e[k]);
#ifndef AOV_MASK_DIRECT
        aov_edge_candidates(e[k], lo, hi);
#endif
    }
    vec3 mt = vec3(dot(t, m), dot(b, m), dot(n, m));
    if (!(ah > 0.0)) { lo = uvec4(0u); hi = uvec4(0u); }
    for (int w = 0; w < AOV_MASK_WORDS; ++w) {
        uint candidates = w < 4 ? lo[w & 3] : hi[w & 3];
        uint word = 0u;
        while (candidates != 0u) {
            int i = findLSB(candidates);
            candidates &= candidates - 1u;
            if (aov_ray_blocked(AOV_RAYS[32 * w + i], e, tie, mt, ah)) word |= 1u << uint(i);
        }
        bits[w] = word;
    }
}

int aov_mask_count(uint bits[AOV_MASK_WORDS]) {
    int count = 0;
    for (int w = 0; w < AOV_MASK_WORDS; ++w) count += bitCount(bits[w]);
    return count;
}

// raymask.combine: S·U/B from the analytic sum S, the masks' summed ray count B and the ray count
// of their union U; S where no ray is blocked; with the step falloff 1 where every ray is blocked
float aov_union(float total, float blocked, float united) {
#ifdef AOV_FALLOFF_STEP
    if (united >= float(32 * AOV_MASK_WORDS)) return 1.0;
#endif
    return blocked > 0.0 ? total * (united / blocked) : total;
}

#endif
