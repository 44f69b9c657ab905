#version 410 core
// Test probe: the GLSL kernel (shaders/aov_kernel.glsl) of one case per pixel x: probe_cases holds
// the triangle's corners in rows 0-2 (relative to the receiver, units of delta) and the unit normal
// in row 3 (w: two-sided); the output is aov_occlusion with the plain edge-on threshold.
#include "../../shaders/aov_kernel.glsl"
uniform sampler2D probe_cases;
layout(location = 0) out vec4 out_value;
void main() {
    int i = int(gl_FragCoord.x);
    vec3 a = texelFetch(probe_cases, ivec2(i, 0), 0).xyz;
    vec3 b = texelFetch(probe_cases, ivec2(i, 1), 0).xyz;
    vec3 c = texelFetch(probe_cases, ivec2(i, 2), 0).xyz;
    vec4 n = texelFetch(probe_cases, ivec2(i, 3), 0);
    out_value = vec4(aov_occlusion(a, b, c, n.xyz, n.w > 0.5, AOV_COPLANAR));
}
