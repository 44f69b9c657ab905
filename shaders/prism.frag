#version 410 core
// Adds one triangle's (AOV_QUAD: one quad's) occlusion to the receiver under this pixel (additive blending).
#include "aov_kernel.glsl"
uniform sampler2D gbuffer_position;
uniform sampler2D gbuffer_normal;
uniform float inv_delta;
flat in vec3 f_a;
flat in vec3 f_b;
flat in vec3 f_c;
#ifdef AOV_QUAD
flat in vec3 f_d;
#endif
flat in float f_two_sided;
layout(location = 0) out vec4 out_occlusion;
void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
    vec4 normal = texelFetch(gbuffer_normal, texel, 0);
    vec4 position = texelFetch(gbuffer_position, texel, 0);
    if (normal.w == 0.0 || position.w == 0.0) discard;
    vec3 x = position.xyz;
    float coplanar = aov_coplanar_threshold(length(x), inv_delta);
#ifdef AOV_QUAD
    float occlusion = aov_occlusion_quad((f_a - x) * inv_delta, (f_b - x) * inv_delta,
                                         (f_c - x) * inv_delta, (f_d - x) * inv_delta, normal.xyz,
                                         f_two_sided > 0.5, coplanar);
    vec3 face = cross(f_c - f_a, f_d - f_b);
#else
    float occlusion = aov_occlusion((f_a - x) * inv_delta, (f_b - x) * inv_delta,
                                    (f_c - x) * inv_delta, normal.xyz, f_two_sided > 0.5, coplanar);
    vec3 face = cross(f_b - f_a, f_c - f_a);
#endif
    if (occlusion <= 0.0) discard;
    // front (the receiver on the side the triangle's normal points to) and back contributions
    // go to separate channels: the compensation decides how the two sides combine
    bool front = dot(face, f_a - x) < 0.0;
    out_occlusion = front ? vec4(occlusion, 0.0, 0.0, 0.0) : vec4(0.0, occlusion, 0.0, 0.0);
}
