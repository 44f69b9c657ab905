#version 410 core
// Adds one triangle's (AOV_QUAD: one quad's) occlusion to the receiver under this pixel (additive
// blending). AOV_UNION (GL 4.2 image atomics): also ORs the rays it blocks into the receiver's ray
// mask (aov_mask.glsl) and adds their count; resolve.frag combines the sums and the mask. Either
// way its third and fourth channels add how it covers the receiver as a face in its plane
// (aov_faces.glsl): as a twin (facing against the receiver's own face: a wall modelled with both
// sides), and as the receiver's own face or a copy of it; inside a twin or a copy the resolve
// leaves the receiver AOV_TWIN_OPEN of its accessibility.
#include "aov_kernel.glsl"
#include "aov_faces.glsl"
#ifdef AOV_UNION
// the depth test before the shader: a rejected fragment must not write the mask
layout(early_fragment_tests) in;
#include "aov_mask.glsl"
layout(r32ui) uniform coherent uimage2DArray union_masks;
uniform ivec2 mask_origin;   // the pixel of the mask's texel (0, 0): the band being drawn
uniform mat3 view_to_frame;  // raymask.frame_matrix of the camera's rotation to world space
#endif
uniform sampler2D gbuffer_position;
uniform sampler2D gbuffer_normal;
uniform float inv_delta;
flat in vec3 f_a;
flat in vec3 f_b;
flat in vec3 f_c;
#ifdef AOV_QUAD
flat in vec3 f_d;
#endif
flat in float f_two_sided;
#ifdef AOV_SCALE
flat in float f_scale;  // its object's distance scale: its kernel runs in units of delta times it
#endif
#ifdef AOV_ALPHA
flat in float f_alpha;  // its row in the alpha records (aov_alpha.glsl), −1: opaque
#endif
#ifdef AOV_LOD
flat in vec2 f_shell;  // the distances [inner, outer) it stands for (kernel.shell_occlusion)
// AOV_LOD_INNER: every instance of the draw has an inner distance (a level's shell) and subtracts
// the kernel within it; without, every one is exact from 0 (a runtime test would seldom save the
// second kernel: software GL runs both sides of a branch where the lanes of a SIMD block disagree)
#endif
layout(location = 0) out vec4 out_occlusion;
void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
    vec4 normal = texelFetch(gbuffer_normal, texel, 0);
    vec4 position = texelFetch(gbuffer_position, texel, 0);
    if (normal.w == 0.0 || position.w == 0.0) discard;
    vec3 x = position.xyz;
#ifdef AOV_SCALE
    float inv_reach = inv_delta / f_scale;
#else
    float inv_reach = inv_delta;
#endif
    float coplanar = aov_coplanar_threshold(length(x), inv_reach);
    vec3 pa = (f_a - x) * inv_reach, pb = (f_b - x) * inv_reach, pc = (f_c - x) * inv_reach;
#ifdef AOV_QUAD
    vec3 pd = (f_d - x) * inv_reach;
#ifdef AOV_LOD
    float occlusion = aov_occlusion_quad_within(pa, pb, pc, pd, normal.xyz, f_two_sided > 0.5, coplanar, f_shell.y);
#ifdef AOV_LOD_INNER
    occlusion = max(occlusion - aov_occlusion_quad_within(pa, pb, pc, pd, normal.xyz, f_two_sided > 0.5,
                                                          coplanar, f_shell.x), 0.0);
#endif
#else
    float occlusion = aov_occlusion_quad(pa, pb, pc, pd, normal.xyz, f_two_sided > 0.5, coplanar);
#endif
    vec3 face = cross(f_c - f_a, f_d - f_b);
#else
#ifdef AOV_LOD
    float occlusion = aov_occlusion_within(pa, pb, pc, normal.xyz, f_two_sided > 0.5, coplanar, f_shell.y);
#ifdef AOV_LOD_INNER
    occlusion = max(occlusion - aov_occlusion_within(pa, pb, pc, normal.xyz, f_two_sided > 0.5, coplanar,
                                                     f_shell.x), 0.0);
#endif
#else
    float occlusion = aov_occlusion(pa, pb, pc, normal.xyz, f_two_sided > 0.5, coplanar);
#endif
    vec3 face = cross(f_b - f_a, f_c - f_a);
#endif
    // the G-buffer's normal.w: 2 where the shading normal points behind the receiver's face
    float face_side = normal.w > 1.5 ? -1.0 : 1.0;
    float on = max(coplanar, AOV_COPLANAR);
#ifdef AOV_QUAD
    // the quad's triangles (a, b, c) and (a, c, d) (quads.QuadPairs)
    vec2 cover = aov_plane_cover(pa, pb, pc, normal.xyz, face_side, on)
                 + aov_plane_cover(pa, pc, pd, normal.xyz, face_side, on);
#else
    vec2 cover = aov_plane_cover(pa, pb, pc, normal.xyz, face_side, on);
#endif
#ifdef AOV_LOD
    if (f_shell.x > 0.0) cover = vec2(0.0);   // a level's triangle is never a face a receiver lies on
#endif
    if (occlusion <= 0.0) {
        if (!(cover.x + cover.y > 0.0)) discard;
        out_occlusion = vec4(0.0, 0.0, cover);
        return;
    }
#ifdef AOV_UNION
    uvec4 lo, hi;
#ifdef AOV_LOD
    aov_shell = f_shell;
#endif
#ifdef AOV_QUAD
    aov_mask(pa, pb, pc, pd, normal.xyz, view_to_frame, lo, hi);
#else
#ifdef AOV_ALPHA
    aov_alpha_load(int(f_alpha));
#endif
    aov_mask(pa, pb, pc, normal.xyz, view_to_frame, lo, hi);
#endif
    ivec2 at = texel - mask_origin;
    if (any(notEqual(lo | hi, uvec4(0u)))) {
        if (lo.x != 0u) imageAtomicOr(union_masks, ivec3(at, 0), lo.x);
        if (lo.y != 0u) imageAtomicOr(union_masks, ivec3(at, 1), lo.y);
        if (lo.z != 0u) imageAtomicOr(union_masks, ivec3(at, 2), lo.z);
        if (lo.w != 0u) imageAtomicOr(union_masks, ivec3(at, 3), lo.w);
        if (hi.x != 0u) imageAtomicOr(union_masks, ivec3(at, 4), hi.x);
        if (hi.y != 0u) imageAtomicOr(union_masks, ivec3(at, 5), hi.y);
        if (hi.z != 0u) imageAtomicOr(union_masks, ivec3(at, 6), hi.z);
        if (hi.w != 0u) imageAtomicOr(union_masks, ivec3(at, 7), hi.w);
    }
    // every direction counts once, whichever side of the occluder the receiver is on
    int count = aov_mask_count(lo, hi);
#if defined(AOV_ALPHA) && !defined(AOV_QUAD)
    occlusion = aov_alpha_scale(occlusion, count);   // the share of its rays its alpha blocks
#endif
    out_occlusion = vec4(occlusion, float(count), cover);
#else
    // front (the receiver on the side the triangle's normal points to) and back contributions
    // go to separate channels: the compensation decides how the two sides combine
    bool front = dot(face, f_a - x) < 0.0;
    out_occlusion = front ? vec4(occlusion, 0.0, cover) : vec4(0.0, occlusion, cover);
#endif
}
