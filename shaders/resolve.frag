#version 410 core
// Turns a summed occlusion into a factor: 1 - min(1, sum). With multiplicative blending over an
// accessibility buffer cleared to 1 this combines occluder groups as independent; drawn once over
// everything it is the uncompensated 1 - sum.
uniform sampler2D occlusion_sum;
layout(location = 0) out vec4 out_factor;
void main() {
    float s = texelFetch(occlusion_sum, ivec2(gl_FragCoord.xy), 0).r;
    out_factor = vec4(clamp(1.0 - s, 0.0, 1.0));
}
