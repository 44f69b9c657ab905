#version 410 core
// Turns one occluder group's summed occlusion into a factor 1 - min(1, s). The sums of the
// triangles facing the receiver (r) and of those it sees from behind (g) combine as their sum, or
// with AOV_SIDES_MAX (compensation "objects") as their maximum: within one object, faces seen from
// behind mostly lie behind faces of the same object seen from the front. Multiplicative blending
// over an accessibility buffer cleared to 1 then combines the groups as independent occluders.
uniform sampler2D occlusion_sum;
layout(location = 0) out vec4 out_factor;
void main() {
    vec2 sides = texelFetch(occlusion_sum, ivec2(gl_FragCoord.xy), 0).rg;
#ifdef AOV_SIDES_MAX
    float s = max(sides.r, sides.g);
#else
    float s = sides.r + sides.g;
#endif
    out_factor = vec4(clamp(1.0 - s, 0.0, 1.0));
}
