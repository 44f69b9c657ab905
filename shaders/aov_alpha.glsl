// Alpha-masked occluders: the GLSL twin of aov_addon/core/alpha.py (read its docstring); tests
// compare the two. A ray that meets an alpha-masked triangle is blocked where the alpha at its hit
// exceeds a hash of (the triangle's seed, the ray) in [0, 1).
#ifndef AOV_ALPHA_GLSL
#define AOV_ALPHA_GLSL

uniform sampler2D aov_alpha_texels;   // R32F: every image's alpha, row after row, AOV_ALPHA_WIDTH wide
uniform sampler2D aov_alpha_images;   // RGBA32F per image: (first texel, width, height, mode)
uniform sampler2D aov_alpha_records;  // RGBA32F: 3 texels per masked occluder (AOV_ALPHA_WIDTH wide)

// the triangle being masked (alpha.records): (u0, v0, u1, v1), (u2, v2, image, factor), (clip, seed)
struct AovAlpha { vec4 r0; vec4 r1; vec4 r2; };
bool aov_alpha_on = false;
AovAlpha aov_alpha;
int aov_alpha_met = 0;    // the rays the last aov_mask met before its alpha (alpha.scaled_occlusion)

// the occluder's record `row` of aov_alpha_records, or none (row < 0: opaque)
void aov_alpha_load(int row) {
    aov_alpha_on = row >= 0;
    if (!aov_alpha_on) return;
    int at = 3 * row;
    aov_alpha.r0 = texelFetch(aov_alpha_records, ivec2(at % AOV_ALPHA_WIDTH, at / AOV_ALPHA_WIDTH), 0);
    aov_alpha.r1 = texelFetch(aov_alpha_records, ivec2((at + 1) % AOV_ALPHA_WIDTH, (at + 1) / AOV_ALPHA_WIDTH), 0);
    aov_alpha.r2 = texelFetch(aov_alpha_records, ivec2((at + 2) % AOV_ALPHA_WIDTH, (at + 2) / AOV_ALPHA_WIDTH), 0);
}

uint aov_pcg(uint v) {
    uint state = v * 747796405u + 2891336453u;
    uint word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

// alpha._texel: the texel index along an axis and whether it is inside (extension CLIP)
int aov_alpha_texel(float i, float size, int ext, out bool inside) {
    inside = ext != 2 || (i >= 0.0 && i < size);
    if (ext == 0) return int(i - size * floor(i / size));
    if (ext == 3) {
        float period = i - 2.0 * size * floor(i / (2.0 * size));
        return int(period < size ? period : 2.0 * size - 1.0 - period);
    }
    return int(clamp(i, 0.0, size - 1.0));
}

float aov_alpha_fetch(float first, float w, float h, int ext, float ix, float iy) {
    bool okx, oky;
    int cx = aov_alpha_texel(ix, w, ext, okx);
    int cy = aov_alpha_texel(iy, h, ext, oky);
    if (!(okx && oky)) return 0.0;
    int at = int(first) + cy * int(w) + cx;
    return texelFetch(aov_alpha_texels, ivec2(at % AOV_ALPHA_WIDTH, at / AOV_ALPHA_WIDTH), 0).x;
}

// alpha.image_alpha: bilinear between texel centres, or the nearest texel
float aov_image_alpha(int image, vec2 uv) {
    vec4 rec = texelFetch(aov_alpha_images, ivec2(image, 0), 0);
    bool nearest = mod(rec.w, 2.0) > 0.5;
    int ext = int(floor(rec.w / 2.0 + 0.25));
    vec2 size = rec.yz;
    vec2 p = nearest ? uv * size : uv * size - 0.5;
    vec2 p0 = floor(p);
    vec2 f = nearest ? vec2(0.0) : p - p0;
    float a = mix(aov_alpha_fetch(rec.x, size.x, size.y, ext, p0.x, p0.y),
                  aov_alpha_fetch(rec.x, size.x, size.y, ext, p0.x + 1.0, p0.y), f.x);
    float b = mix(aov_alpha_fetch(rec.x, size.x, size.y, ext, p0.x, p0.y + 1.0),
                  aov_alpha_fetch(rec.x, size.x, size.y, ext, p0.x + 1.0, p0.y + 1.0), f.x);
    return mix(a, b, f.y);
}

// alpha.alpha_at: the alpha of the triangle aov_alpha at a UV of it
float aov_alpha_at_uv(vec2 uv) {
    int image = int(aov_alpha.r1.z);
    float a = (image >= 0 ? aov_image_alpha(image, uv) : 1.0) * aov_alpha.r1.w;
    return aov_alpha.r2.x >= 0.0 ? (a > aov_alpha.r2.x ? 1.0 : 0.0) : a;
}

// ... at barycentric coordinates lam
float aov_alpha_at(vec3 lam) {
    return aov_alpha_at_uv(lam.x * aov_alpha.r0.xy + lam.y * aov_alpha.r0.zw + lam.z * aov_alpha.r1.xy);
}

// whether ray `ray` (its direction d in the tangent frame), which meets the triangle with edge
// planes' values s (edges p0p1, p1p2, p2p0), is blocked there
bool aov_alpha_blocks(int ray, vec3 s) {
    float total = s.x + s.y + s.z;
    vec3 lam = total != 0.0 ? vec3(s.y, s.z, s.x) / total : vec3(1.0 / 3.0);
    // alpha.thresholds: the base-3 radical inverse of the ray XOR the triangle's hash, shifted by it
    uint h = aov_pcg(uint(aov_alpha.r2.y));
    uint r = 0u, j = uint(ray) ^ (h & 255u);
    for (int d = 0; d < 6; ++d) {
        r = 3u * r + j % 3u;
        j /= 3u;
    }
    uint xi = (((r << 22u) / 729u) + (h >> 10u)) & 4194303u;
    return aov_alpha_at(lam) > float(xi) * (1.0 / 4194304.0);
}

// alpha.scaled_occlusion: the analytic occlusion times the fraction of its rays it blocks
float aov_alpha_scale(float value, int blocked) {
    if (!aov_alpha_on) return value;
    return value * (aov_alpha_met > 0 ? float(blocked) / float(aov_alpha_met) : aov_alpha_at(vec3(1.0 / 3.0)));
}

#endif
