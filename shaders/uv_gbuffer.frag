#version 410 core
// out_sample: (b1, b2, triangle high, triangle low + 1); b0 = 1 - b1 - b2. A zero alpha means no
// triangle covers the sample's centre. The second program (AOV_UV_COUNT) counts the triangles that
// cover each sample (additive blending) to find overlapping UVs.
noperspective in vec3 v_barycentric;
flat in vec2 v_triangle;
layout(location = 0) out vec4 out_sample;
void main() {
#if defined(AOV_UV_COUNT)
    out_sample = vec4(1.0, 0.0, 0.0, 0.0);
#else
    out_sample = vec4(v_barycentric.y, v_barycentric.z, v_triangle.x, v_triangle.y + 1.0);
#endif
}
