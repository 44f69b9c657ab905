#version 420 core
// Test probe: the ray mask (shaders/aov_mask.glsl) of one case per pixel x. probe_cases holds the
// case's corners in rows 0-2 (AOV_QUAD: 0-3; relative to the receiver, units of delta) and its
// unit normal in row 4; the two outputs are the mask's words 0-3 and 4-7.
#include "../../shaders/aov_kernel.glsl"
#include "../../shaders/aov_mask.glsl"
uniform sampler2D probe_cases;
uniform mat3 to_frame;
layout(location = 0) out uvec4 out_lo;
layout(location = 1) out uvec4 out_hi;
void main() {
    int i = int(gl_FragCoord.x);
    vec3 p0 = texelFetch(probe_cases, ivec2(i, 0), 0).xyz;
    vec3 p1 = texelFetch(probe_cases, ivec2(i, 1), 0).xyz;
    vec3 p2 = texelFetch(probe_cases, ivec2(i, 2), 0).xyz;
    vec3 n = texelFetch(probe_cases, ivec2(i, 4), 0).xyz;
#ifdef AOV_QUAD
    aov_mask(p0, p1, p2, texelFetch(probe_cases, ivec2(i, 3), 0).xyz, n, to_frame, out_lo, out_hi);
#else
    aov_mask(p0, p1, p2, n, to_frame, out_lo, out_hi);
#endif
}
