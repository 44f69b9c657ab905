#version 410 core
// The gather pass: one fragment per receiver (a vertex, a face corner, a texel...). Each receiver
// loops over the occluder triangles binned in its grid cell (aov_addon/core/gather.py) and applies
// the same kernel, falloff and compensation as the camera pass.
//
// Layout (every table is a 2D texture AOV_GATHER_WIDTH wide, entry i at (i % width, i / width)):
//   receiver_position  RGBA32F  xyz relative to the chunk origin, w = the receiver's cell
//   receiver_normal    RGBA32F  xyz unit shading normal, w = 1 for a receiver that receives
//   cells              RG32I    (first ref, ref count) per cell
//   refs               R32I     triangle index, sorted per cell by (object, surface, triangle)
//   triangles          RGBA32F  3 entries per triangle: (p0, two_sided), (p1, object), (p2, surface)
// Defines: the kernel's (camera_pass.kernel_defines), AOV_GATHER_WIDTH, AOV_COMPENSATION_OBJECTS,
// AOV_INSIDE_TEST with AOV_INSIDE_OFFSET and AOV_INSIDE_THRESHOLD (aov_addon/core/enclosure.py).
#include "aov_kernel.glsl"
#include "aov_inside.glsl"

uniform sampler2D receiver_position;
uniform sampler2D receiver_normal;
uniform sampler2D triangles;
uniform isampler2D cells;
uniform isampler2D refs;
uniform float inv_delta;
uniform int receiver_count;
layout(location = 0) out vec4 out_accessibility;

ivec2 aov_at(int i) {
    return ivec2(i % AOV_GATHER_WIDTH, i / AOV_GATHER_WIDTH);
}

void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
    int id = texel.y * AOV_GATHER_WIDTH + texel.x;
    if (id >= receiver_count) { out_accessibility = vec4(1.0); return; }
    vec4 position = texelFetch(receiver_position, texel, 0);
    vec4 normal = texelFetch(receiver_normal, texel, 0);
    if (normal.w == 0.0) { out_accessibility = vec4(1.0); return; }
    vec3 x = position.xyz;
    vec3 n = normal.xyz;
    // float32 positions relative to the chunk origin are good to a few ulps of that distance
    float coplanar = aov_coplanar_threshold(length(x), inv_delta);
    ivec2 cell = texelFetch(cells, aov_at(int(position.w)), 0).xy;
    int i = cell.x;
    int end = cell.x + cell.y;
    float accessibility = 1.0;
    float sum = 0.0;
    float object = -1.0;
    while (i < end) {
        int head = texelFetch(refs, aov_at(i), 0).x;
        vec4 h0 = texelFetch(triangles, aov_at(3 * head), 0);
        vec4 h1 = texelFetch(triangles, aov_at(3 * head + 1), 0);
        vec4 h2 = texelFetch(triangles, aov_at(3 * head + 2), 0);
        bool two_sided = h0.w > 0.5;
#if defined(AOV_COMPENSATION_OBJECTS)
        if (h1.w != object) {
            accessibility *= 1.0 - min(1.0, sum);
            sum = 0.0;
            object = h1.w;
        }
#endif
        // pass A: find the end of this surface's run (and, one-sided, its solid angle in reach)
        float surface = h2.w;
        float omega = 0.0;
        int j = i;
        vec3 xi = x + AOV_INSIDE_OFFSET * n / inv_delta;
        for (; j < end; ++j) {
            int t = texelFetch(refs, aov_at(j), 0).x;
            vec4 c0 = texelFetch(triangles, aov_at(3 * t), 0);
            vec4 c1 = texelFetch(triangles, aov_at(3 * t + 1), 0);
            vec4 c2 = texelFetch(triangles, aov_at(3 * t + 2), 0);
            if (c2.w != surface) break;
#if defined(AOV_INSIDE_TEST)
            if (!two_sided)
                omega += aov_ball_solid_angle((c0.xyz - xi) * inv_delta, (c1.xyz - xi) * inv_delta,
                                              (c2.xyz - xi) * inv_delta);
#endif
        }
        // inside this closed surface: its triangles occlude from behind (their inner side)
        bool flip = !two_sided && omega > AOV_INSIDE_THRESHOLD * 4.0 * AOV_PI;
        // pass B: the occlusion of the run
        for (int k = i; k < j; ++k) {
            int t = texelFetch(refs, aov_at(k), 0).x;
            vec3 a = (texelFetch(triangles, aov_at(3 * t), 0).xyz - x) * inv_delta;
            vec3 b = (texelFetch(triangles, aov_at(3 * t + 1), 0).xyz - x) * inv_delta;
            vec3 c = (texelFetch(triangles, aov_at(3 * t + 2), 0).xyz - x) * inv_delta;
            sum += flip ? aov_occlusion(a, c, b, n, false, coplanar)
                        : aov_occlusion(a, b, c, n, two_sided, coplanar);
        }
        i = j;
    }
    accessibility *= 1.0 - min(1.0, sum);
    out_accessibility = vec4(clamp(accessibility, 0.0, 1.0));
}
