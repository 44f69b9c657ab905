#version 420 core
// Test probe: the ray mask (shaders/aov_mask.glsl) of one case per pixel x. probe_cases holds the
// case's corners in rows 0..AOV_MASK_EDGES-1 (relative to the receiver, units of delta) and its
// unit normal in row 4; the two outputs are the mask's words 0-3 and 4-7.
#include "../../shaders/aov_kernel.glsl"
#include "../../shaders/aov_mask.glsl"
uniform sampler2D probe_cases;
uniform mat3 to_frame;
layout(location = 0) out uvec4 out_lo;
layout(location = 1) out uvec4 out_hi;
void main() {
    int i = int(gl_FragCoord.x);
    vec3 p[AOV_MASK_EDGES];
    for (int k = 0; k < AOV_MASK_EDGES; ++k) p[k] = texelFetch(probe_cases, ivec2(i, k), 0).xyz;
    vec3 n = texelFetch(probe_cases, ivec2(i, 4), 0).xyz;
    uint bits[AOV_MASK_WORDS];
    aov_mask(p, n, to_frame, bits);
    out_lo = uvec4(bits[0], bits[1], bits[2], bits[3]);
    out_hi = uvec4(bits[4], bits[5], bits[6], bits[7]);
}
