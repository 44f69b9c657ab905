#version 410 core
// Adds one triangle's occlusion to the receiver under this pixel (additive blending).
#include "aov_kernel.glsl"
uniform sampler2D gbuffer_position;
uniform sampler2D gbuffer_normal;
uniform float inv_delta;
flat in vec3 f_a;
flat in vec3 f_b;
flat in vec3 f_c;
flat in float f_two_sided;
layout(location = 0) out vec4 out_occlusion;
void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
    vec4 normal = texelFetch(gbuffer_normal, texel, 0);
    vec4 position = texelFetch(gbuffer_position, texel, 0);
    if (normal.w == 0.0 || position.w == 0.0) discard;
    vec3 x = position.xyz;
    float occlusion = aov_occlusion((f_a - x) * inv_delta, (f_b - x) * inv_delta,
                                    (f_c - x) * inv_delta, normal.xyz, f_two_sided > 0.5);
    if (occlusion <= 0.0) discard;
    out_occlusion = vec4(occlusion, 0.0, 0.0, 0.0);
}
