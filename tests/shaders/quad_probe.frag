#version 410 core
// Test probe: the GLSL quad kernel (aov_occlusion_quad, AOV_QUAD) of one case per pixel x:
// probe_cases rows 0-3 the quad's corners (relative to the receiver, units of delta), row 4 the
// unit normal (w: two-sided); the output is its occlusion with the plain edge-on threshold.
#include "../../shaders/aov_kernel.glsl"
uniform sampler2D probe_cases;
layout(location = 0) out vec4 out_value;
void main() {
    int i = int(gl_FragCoord.x);
    vec3 p0 = texelFetch(probe_cases, ivec2(i, 0), 0).xyz;
    vec3 p1 = texelFetch(probe_cases, ivec2(i, 1), 0).xyz;
    vec3 p2 = texelFetch(probe_cases, ivec2(i, 2), 0).xyz;
    vec3 p3 = texelFetch(probe_cases, ivec2(i, 3), 0).xyz;
    vec4 n = texelFetch(probe_cases, ivec2(i, 4), 0);
    out_value = vec4(aov_occlusion_quad(p0, p1, p2, p3, n.xyz, n.w > 0.5, AOV_COPLANAR));
}
