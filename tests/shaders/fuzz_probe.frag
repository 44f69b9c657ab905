#version 410 core
// Test probe: the GLSL kernel on one fuzz case per pixel. probe_cases rows 0-2 hold the triangle's
// corners and row 3 the receiver (xyz, w: two-sided), all float32 in units of delta as the pipeline
// has them; row 4 the unit normal. The corners are made relative to the receiver here, in float32,
// as prism.frag does, with prism.frag's edge-on threshold for a receiver at that distance from the
// origin (the camera).
#include "../../shaders/aov_kernel.glsl"
uniform sampler2D probe_cases;
uniform int width;
layout(location = 0) out vec4 out_value;
void main() {
    int i = int(gl_FragCoord.y) * width + int(gl_FragCoord.x);
    int col = i % 4096, row = 5 * (i / 4096);
    vec3 a = texelFetch(probe_cases, ivec2(col, row), 0).xyz;
    vec3 b = texelFetch(probe_cases, ivec2(col, row + 1), 0).xyz;
    vec3 c = texelFetch(probe_cases, ivec2(col, row + 2), 0).xyz;
    vec4 x = texelFetch(probe_cases, ivec2(col, row + 3), 0);
    vec3 n = texelFetch(probe_cases, ivec2(col, row + 4), 0).xyz;
    float coplanar = aov_coplanar_threshold(length(x.xyz), 1.0);
    out_value = vec4(aov_occlusion(a - x.xyz, b - x.xyz, c - x.xyz, n, x.w > 0.5, coplanar));
}
