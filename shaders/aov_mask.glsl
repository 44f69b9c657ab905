// Ray masks and the union rule: the GLSL twin of aov_addon/core/raymask.py (read its docstring);
// tests compare the two. Inputs are relative to the receiver and in units of delta, as the kernel's.
// AOV_QUAD: masks of convex quads (4 edges), else of triangles. Needs AOV_FALLOFF_LINEAR or _STEP.
// AOV_ALPHA (triangles): where aov_alpha_on, a ray is blocked only where aov_alpha_blocks says so.

#ifndef AOV_MASK_GLSL
#define AOV_MASK_GLSL
#include "aov_rays.glsl"
#ifdef AOV_ALPHA
#include "aov_alpha.glsl"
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

// An edge plane of the polygon in the tangent frame: its inward normal and the tie rule of a ray in
// the plane (raymask: the lexicographically positive normal takes it)
struct AovEdgePlane { vec3 e; bool tie; };

AovEdgePlane aov_edge_plane(vec3 a, vec3 b, float side, vec3 t, vec3 bt, vec3 n) {
    vec3 ew = side * aov_edge_normal(a, b);
    AovEdgePlane plane;
    plane.e = vec3(dot(t, ew), dot(bt, ew), dot(n, ew));
    plane.tie = aov_lex_less(vec3(0.0), plane.e);
    return plane;
}

bool aov_inside_plane(vec3 d, AovEdgePlane plane) {
    float s = dot(d, plane.e);
    return s > 0.0 || (s == 0.0 && plane.tie);
}

// The polygon's edge planes, its plane's normal in the tangent frame and its distance: everything
// the exact ray test reads. Separate fields, no arrays: on SIMD software GL a run-time index into a
// local array is a per-lane scatter or gather.
struct AovMaskShape {
    AovEdgePlane e0; AovEdgePlane e1; AovEdgePlane e2;
#ifdef AOV_QUAD
    AovEdgePlane e3;
#endif
    vec3 mt; float ah;
};

#if defined(AOV_FALLOFF_MIXED) && !defined(AOV_STEP_HERE)
#define AOV_STEP_HERE
bool aov_step_here = false;   // as aov_kernel.glsl's: the occluder's own falloff
#endif

#ifdef AOV_LOD
// the distances [x, y) (units of delta) of the level of detail being drawn (lod.py): its polygon
// blocks the rays that meet it there (raymask.polygon_masks' shell)
vec2 aov_shell = vec2(0.0, 1.0);
#endif

// Whether the ray (xyz direction, w linear length) meets the polygon within its length (step: 1)
bool aov_ray_blocked(vec4 ray, AovMaskShape shape) {
    bool inside = aov_inside_plane(ray.xyz, shape.e0) && aov_inside_plane(ray.xyz, shape.e1)
                  && aov_inside_plane(ray.xyz, shape.e2);
#ifdef AOV_QUAD
    inside = inside && aov_inside_plane(ray.xyz, shape.e3);
#endif
#if defined(AOV_FALLOFF_MIXED)
    float ray_length = aov_step_here ? 1.0 : ray.w;
#elif defined(AOV_FALLOFF_LINEAR)
    float ray_length = ray.w;
#else
    float ray_length = 1.0;
#endif
#ifdef AOV_LOD
    float along = abs(dot(ray.xyz, shape.mt));
    return inside && shape.ah < min(ray_length, aov_shell.y) * along && shape.ah >= aov_shell.x * along;
#else
    return inside && shape.ah < ray_length * abs(dot(ray.xyz, shape.mt));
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
// polygon (p0, p1, p2[, p3]) within their length (step: within 1): words 0-3 in lo, 4-7 in hi, bit i
// of word w is ray 32 w + i. Each ray is decided by the exact test (aov_ray_blocked); the edge table
// only skips rays that surely fail it (AOV_MASK_DIRECT: test every ray), so both give the same
// bits. to_frame = AOV_FRAME_ROTATION times the rotation from the inputs' frame (camera space) to
// the world's (raymask.frame_matrix): the rays' frame follows the world normal, so a receiver gets
// the same rays in every view and in the gather.
#ifdef AOV_QUAD
void aov_mask(vec3 p0, vec3 p1, vec3 p2, vec3 p3, vec3 n, mat3 to_frame, out uvec4 lo, out uvec4 hi) {
    vec3 m = cross(p2 - p0, p3 - p1);
#else
void aov_mask(vec3 p0, vec3 p1, vec3 p2, vec3 n, mat3 to_frame, out uvec4 lo, out uvec4 hi) {
    vec3 m = cross(p1 - p0, p2 - p0);
#endif
    m = m / max(length(m), AOV_CROSS_FLOOR);
    float h = dot(m, p0);
    float side = h < 0.0 ? -1.0 : 1.0;
    vec3 t, b;
    aov_tangent_frame(n, to_frame, t, b);
    AovMaskShape shape;
    shape.ah = abs(h);
    shape.mt = vec3(dot(t, m), dot(b, m), dot(n, m));
    shape.e0 = aov_edge_plane(p0, p1, side, t, b, n);
    shape.e1 = aov_edge_plane(p1, p2, side, t, b, n);
#ifdef AOV_QUAD
    shape.e2 = aov_edge_plane(p2, p3, side, t, b, n);
    shape.e3 = aov_edge_plane(p3, p0, side, t, b, n);
#else
    shape.e2 = aov_edge_plane(p2, p0, side, t, b, n);
#endif
    uvec4 clo = uvec4(shape.ah > 0.0 ? 0xffffffffu : 0u), chi = clo;
#ifndef AOV_MASK_DIRECT
    aov_edge_candidates(shape.e0.e, clo, chi);
    aov_edge_candidates(shape.e1.e, clo, chi);
    aov_edge_candidates(shape.e2.e, clo, chi);
#ifdef AOV_QUAD
    aov_edge_candidates(shape.e3.e, clo, chi);
#endif
#endif
    // one loop over every candidate ray (the first set bit of the first nonzero word each time):
    // on SIMD software GL a loop costs its longest lane, so one loop over all candidates beats a
    // loop per word
    lo = uvec4(0u);
    hi = uvec4(0u);
#if defined(AOV_ALPHA) && !defined(AOV_QUAD)
    aov_alpha_met = 0;
#endif
    while (any(notEqual(clo | chi, uvec4(0u)))) {
        bool in_lo = any(notEqual(clo, uvec4(0u)));
        uvec4 words = in_lo ? clo : chi;
        int k = words.x != 0u ? 0 : (words.y != 0u ? 1 : (words.z != 0u ? 2 : 3));
        uint c = words[k];
        int i = findLSB(c);
        uvec4 bit = uvec4(equal(ivec4(0, 1, 2, 3), ivec4(k))) * (1u << uint(i));
        if (in_lo) clo &= ~bit; else chi &= ~bit;
        int ray = 32 * (k + (in_lo ? 0 : 4)) + i;
        if (aov_ray_blocked(AOV_RAYS[ray], shape)) {
#if defined(AOV_ALPHA) && !defined(AOV_QUAD)
            ++aov_alpha_met;
            vec3 d = AOV_RAYS[ray].xyz;
            if (aov_alpha_on && !aov_alpha_blocks(ray, vec3(dot(d, shape.e0.e), dot(d, shape.e1.e), dot(d, shape.e2.e))))
                continue;
#endif
            if (in_lo) lo |= bit; else hi |= bit;
        }
    }
}

int aov_mask_count(uvec4 lo, uvec4 hi) {
    uvec4 c = uvec4(bitCount(lo)) + uvec4(bitCount(hi));
    return int(c.x + c.y + c.z + c.w);
}

// raymask.combine: S·U/B from the analytic sum S, the masks' summed ray count B and the ray count
// of their union U; S where no ray is blocked; with the step falloff 1 where every ray is blocked
float aov_union(float total, float blocked, float united) {
#if defined(AOV_FALLOFF_STEP) && !defined(AOV_FALLOFF_MIXED)
    if (united >= float(32 * AOV_MASK_WORDS)) return 1.0;
#endif
    return blocked > 0.0 ? total * (united / blocked) : total;
}

#endif
