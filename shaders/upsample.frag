#version 410 core
// Joint bilateral upsampling of a coarse accessibility pass, the GLSL twin of
// aov_addon/core/upsample.py's joint_bilateral_upsample (same weights, same fallback):
//   w = tent(u_p - u_q) * exp(-(n_p . (x_q - x_p) / (sigma_plane delta))^2) * max(0, n_p . n_q)^power
// over the 2r x 2r coarse samples around the pixel; below WEIGHT_FLOOR total weight the valid
// candidate nearest in 3D is taken. Coordinates bottom-up (GL), which maps fine pixel centres to
// coarse centres exactly as the top-down numpy version does.
uniform sampler2D fine_position;    // xyz camera space, w = receives
uniform sampler2D fine_normal;      // xyz, w = covered (1 or 2, gbuffer.frag)
uniform sampler2D coarse_acc;       // r
uniform sampler2D coarse_position;  // xyz, w = valid (covered)
uniform sampler2D coarse_normal;    // xyz
uniform vec2 pitch;                 // fine pixels per coarse pixel
uniform float inv_sigma;            // 1 / (sigma_plane delta)
uniform float normal_power;
uniform int radius;
uniform float weight_floor;
layout(location = 0) out vec4 out_acc;

void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec4 fp = texelFetch(fine_position, p, 0);
    vec4 fn = texelFetch(fine_normal, p, 0);
    if (fp.w < 0.5 || fn.w < 0.5) { out_acc = vec4(1.0); return; }
    ivec2 size = textureSize(coarse_acc, 0);
    vec2 u = gl_FragCoord.xy / pitch - 0.5;
    ivec2 base = ivec2(floor(u)) - (radius - 1);
    float total = 0.0, value = 0.0, best = 3.4e38, nearest = 1.0;
    bool any_valid = false;
    for (int a = 0; a < 2 * radius; ++a) {
        for (int b = 0; b < 2 * radius; ++b) {
            ivec2 q = base + ivec2(b, a);
            bool inside = all(greaterThanEqual(q, ivec2(0))) && all(lessThan(q, size));
            vec2 tent = max(vec2(0.0), 1.0 - abs(u - vec2(q)) / float(radius));
            ivec2 qc = clamp(q, ivec2(0), size - 1);
            vec4 qx = texelFetch(coarse_position, qc, 0);
            if (qx.w < 0.5) continue;
            vec3 qn = texelFetch(coarse_normal, qc, 0).xyz;
            float acc = texelFetch(coarse_acc, qc, 0).r;
            vec3 diff = qx.xyz - fp.xyz;
            float plane = dot(diff, fn.xyz) * inv_sigma;
            float cosine = max(dot(qn, fn.xyz), 0.0);
            float w = inside ? tent.x * tent.y * exp(-plane * plane) * pow(cosine, normal_power) : 0.0;
            total += w;
            value += w * acc;
            float d = dot(diff, diff);
            if (d < best) { best = d; nearest = acc; }
            any_valid = true;
        }
    }
    float result = total > weight_floor ? value / max(total, 1e-30) : (any_valid ? nearest : 1.0);
    out_acc = vec4(clamp(result, 0.0, 1.0));
}
