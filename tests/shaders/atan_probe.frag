#version 410 core
// Test probe: the GLSL kernel's arctangent (aov_atan2 of shaders/aov_kernel.glsl) of one (y, x)
// per pixel x, read from probe_cases (row 0: y, x in r, g).
#include "../../shaders/aov_kernel.glsl"
uniform sampler2D probe_cases;
layout(location = 0) out vec4 out_value;
void main() {
    vec4 c = texelFetch(probe_cases, ivec2(int(gl_FragCoord.x), 0), 0);
    out_value = vec4(aov_atan2(c.x, c.y));
}
