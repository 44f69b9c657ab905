#version 410 core
// Turns one occluder group's summed occlusion into a factor 1 - min(1, s). The sums of the
// triangles facing the receiver (r) and of those it sees from behind (g) combine as their sum, or
// with AOV_SIDES_MAX (compensation "objects") as their maximum: within one object, faces seen from
// behind mostly lie behind faces of the same object seen from the front. Multiplicative blending
// over an accessibility buffer cleared to 1 then combines the groups as independent occluders.
// AOV_UNION (compensation "union", one group): r is the analytic sum S, g the rays the occluders
// block counted with repeats B, and the ray mask's popcount U; s = S·U/B (aov_mask.glsl).
// b, a: how twins and faces along the receiver's own cover it (prism.frag); inside a twin (b ≥ 1)
// or inside its own face and a copy (a ≥ 2) its factor is AOV_TWIN_OPEN of 1 − min(1, s)
// (kernel_program.TWIN_OPEN).
#ifdef AOV_UNION
#include "aov_mask.glsl"
uniform usampler2DArray union_masks;
uniform ivec2 mask_origin;
#endif
uniform sampler2D occlusion_sum;
layout(location = 0) out vec4 out_factor;
void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
    vec4 sides = texelFetch(occlusion_sum, texel, 0);
#if defined(AOV_UNION)
    int united = 0;
    for (int w = 0; w < AOV_MASK_WORDS; ++w)
        united += bitCount(texelFetch(union_masks, ivec3(texel - mask_origin, w), 0).r);
    float s = aov_union(sides.r, sides.g, float(united));
#elif defined(AOV_SIDES_MAX)
    float s = max(sides.r, sides.g);
#else
    float s = sides.r + sides.g;
#endif
    float open = clamp(1.0 - s, 0.0, 1.0);
    out_factor = vec4(sides.b >= 1.0 || sides.a >= 2.0 ? AOV_TWIN_OPEN * open : open);
}
