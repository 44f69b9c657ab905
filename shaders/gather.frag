#version 410 core
// The gather pass: one fragment per receiver (a vertex, a face corner, a texel...). Each receiver
// walks the occluder triangles binned in its grid cell (aov_addon/core/gather.py) with the same
// kernel, falloff and compensation as the camera pass.
//
// The walk is a state machine that advances at most AOV_GATHER_STEPS list entries per draw; its
// state is read from the previous draw's targets and written to this draw's (ping-pong), so no
// invocation loops for long (Mesa's llvmpipe stops any invocation's loops after 65535 iterations in
// all, and desktop drivers reset GPUs that run one draw for seconds).
//
// Layout (every table is a 2D texture AOV_GATHER_WIDTH wide, entry i at (i % width, i / width)):
//   receiver_position  RGBA32F  xyz relative to the chunk origin, w = the receiver's cell
//   receiver_normal    RGBA32F  xyz unit shading normal; w = 0: does not receive; 1: receives,
//                               no object of its own given; ±(3 + its own object) (−1: not here),
//                               negative where the shading normal points behind the receiver's
//                               face (the side the twin rule tells its face's orientation by)
//   cells              RG32I    (first ref, ref count) per cell
//   refs               RG32I    (triangle index, end of its run): sorted per cell by (object,
//                               surface, triangle); a run is the entries of one (object, surface),
//                               its end the index one past its last entry
//   triangles          RGBA32F  AOV_TRIANGLE_TEXELS entries per triangle: (p0, two_sided),
//                               (p1, object), (p2, surface), AOV_SCALE or AOV_FALLOFF_MIXED: (its
//                               distance scale, whether step, alpha record, 0) (AOV_ALPHA:
//                               the record's row in aov_alpha_records, −1 opaque);
//                               AOV_LOD: p0's w = two_sided + 2 (8 i + j), the triangle's shell
//                               [edge i, edge j + 1) of AOV_LOD_RADII (lod.shell_codes)
// State (two RGBA32F targets, same layout as the receivers):
//   state0 = (accessibility so far, sum of the current object, current object, next entry k)
//   state1 = (solid angle of the current run, its first entry, flags, contact)
//   flags = phase + 4·blocked + 8·flip + 16·(twin triangles it lies on, up to 2) + 64·(AOV_GATHER_EYE:
//   triangles along its own face strictly around it, up to 2: its own and a copy); phase 0: at a
//   run's head, 1: summing the solid angle of a one-sided run (inside test), 2: summing occlusion,
//   3: done (state0.x is the result).
// AOV_UNION (compensation "union"): no per-object products; state0.x holds the rays the entries
// block counted with repeats (B) until the walk ends, two RGBA32UI targets the OR of their ray masks
// (mask0: words 0-3, mask1: 4-7), and the result is 1 − min(1, S·U/B) (aov_mask.glsl).
// Defines: the kernel's (camera_pass.kernel_defines), AOV_GATHER_WIDTH, AOV_GATHER_STEPS,
// AOV_COMPENSATION_OBJECTS, AOV_UNION, AOV_INSIDE_TEST with AOV_INSIDE_OFFSET and AOV_INSIDE_THRESHOLD,
// AOV_GATHER_EYE with AOV_EYE_COPLANAR_PER_DISTANCE (receivers from a camera's G-buffer)
// (aov_addon/core/enclosure.py), AOV_CONTACT (units of δ: a receiver this close to another object's
// face, a twin of its own or a face of its own crossing its tangent plane is in contact with it)
// with AOV_CONTACT_PARALLEL (TOL.contact_parallel), AOV_LOD with AOV_LOD_EDGES and AOV_LOD_RADII
// (levels of detail: each triangle stands for the directions that meet it within its shell,
// kernel.shell_occlusion).
#include "aov_kernel.glsl"
#include "aov_inside.glsl"
#include "aov_faces.glsl"
#ifdef AOV_UNION
#include "aov_mask.glsl"
uniform usampler2D mask0_in;
uniform usampler2D mask1_in;
layout(location = 2) out uvec4 mask0_out;
layout(location = 3) out uvec4 mask1_out;
#endif

uniform sampler2D receiver_position;
uniform sampler2D receiver_normal;
uniform sampler2D triangles;
uniform isampler2D cells;
uniform isampler2D refs;
uniform sampler2D state0_in;
uniform sampler2D state1_in;
uniform int first_draw;        // 1: start from scratch (the state inputs are not read)
uniform float inv_delta;
uniform int receiver_count;
#ifdef AOV_GATHER_EYE
uniform vec3 eye;              // the camera's eye relative to the chunk origin (G-buffer receivers)
#endif
layout(location = 0) out vec4 state0_out;
layout(location = 1) out vec4 state1_out;

ivec2 aov_at(int i) {
    return ivec2(i % AOV_GATHER_WIDTH, i / AOV_GATHER_WIDTH);
}

#ifdef AOV_LOD
const float aov_lod_radii[AOV_LOD_EDGES] = AOV_LOD_RADII;

// a triangle table entry's w: whether it is two-sided, and its shell
bool aov_lod_two_sided(float w) {
    return (int(w + 0.5) & 1) != 0;
}

vec2 aov_lod_shell(float w) {
    int code = int(w + 0.5) >> 1;
    return vec2(aov_lod_radii[code >> 3], aov_lod_radii[(code & 7) + 1]);
}
#else
bool aov_lod_two_sided(float w) {
    return w > 0.5;
}
#endif

#ifdef AOV_GATHER_EYE
// a camera's receiver (its object unknown): every face in its plane against its own is a twin;
// inside a twin, or inside its own face and a copy of it, it keeps AOV_TWIN_OPEN of its
// accessibility (kernel_program.TWIN_OPEN), as in the camera pass (prism.frag)
const bool any_twin = true;
float aov_blocked(bool blocked, float open) {
    return blocked ? AOV_TWIN_OPEN * open : open;
}
#else
const bool any_twin = false;
float aov_blocked(bool blocked, float open) {
    return blocked ? 0.0 : open;
}
#endif

void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
    int id = texel.y * AOV_GATHER_WIDTH + texel.x;
    vec4 normal = texelFetch(receiver_normal, texel, 0);
    if (id >= receiver_count || normal.w == 0.0) {
        state0_out = vec4(1.0, 0.0, -1.0, 0.0);
        state1_out = vec4(0.0, 0.0, 3.0, 0.0);
#ifdef AOV_UNION
        mask0_out = uvec4(0u);
        mask1_out = uvec4(0u);
#endif
        return;
    }
    vec4 position = texelFetch(receiver_position, texel, 0);
    vec3 x = position.xyz;
    vec3 n = normal.xyz;
    bool own_known = abs(normal.w) > 1.5;
    float own = abs(normal.w) - 3.0;
    float face_side = normal.w < 0.0 ? -1.0 : 1.0;   // the receiver's face normal along n or against it
    // float32 positions relative to the chunk origin are good to a few ulps of that distance
    float coplanar = aov_coplanar_threshold(length(x), inv_delta);
#ifdef AOV_GATHER_EYE
    // a camera G-buffer's receiver is only as good as the camera pass's own threshold at its
    // distance from the eye (interpolated in float32 camera space)
    coplanar = max(coplanar, AOV_EYE_COPLANAR_PER_DISTANCE * length(x - eye) * inv_delta);
#endif
    ivec2 cell = texelFetch(cells, aov_at(int(position.w)), 0).xy;
    int end = cell.x + cell.y;

    vec4 s0, s1;
#ifdef AOV_UNION
    uvec4 mask0 = uvec4(0u), mask1 = uvec4(0u);
#endif
    if (first_draw != 0) {
#ifdef AOV_UNION
        s0 = vec4(0.0, 0.0, -1.0, float(cell.x));
#else
        s0 = vec4(1.0, 0.0, -1.0, float(cell.x));
#endif
        s1 = vec4(0.0, float(cell.x), 0.0, 0.0);
    } else {
        s0 = texelFetch(state0_in, texel, 0);
        s1 = texelFetch(state1_in, texel, 0);
#ifdef AOV_UNION
        mask0 = texelFetch(mask0_in, texel, 0);
        mask1 = texelFetch(mask1_in, texel, 0);
#endif
    }
    float accessibility = s0.x;
    float sum = s0.y;
    float object = s0.z;
    int k = int(s0.w);
    float omega = s1.x;
    int run_start = int(s1.y);
    int flags = int(s1.z);
    int phase = flags & 3;
    bool blocked = (flags & 4) != 0;
    bool flip = (flags & 8) != 0;
    bool contact = s1.w > 0.5;
    int touches = (flags >> 4) & 3;   // twin triangles the receiver lies on, up to 2
    int copies = (flags >> 6) & 3;    // AOV_GATHER_EYE: faces along its own strictly around it, up to 2
    vec3 xi = x + AOV_INSIDE_OFFSET * n / inv_delta;

    for (int step = 0; step < AOV_GATHER_STEPS && phase != 3; ++step) {
        if (phase == 0) {
            if (k >= end) {                        // the list is done: close the last object
#ifdef AOV_UNION
                int united = 0;
                for (int w = 0; w < 4; ++w) united += bitCount(mask0[w]) + bitCount(mask1[w]);
                accessibility = aov_blocked(blocked, 1.0 - min(1.0, aov_union(sum, accessibility, float(united))));
#else
                accessibility *= aov_blocked(blocked, 1.0 - min(1.0, sum));
#endif
                phase = 3;
                break;
            }
            int head = texelFetch(refs, aov_at(k), 0).x;
            float head_w = texelFetch(triangles, aov_at(AOV_TRIANGLE_TEXELS * head), 0).w;
            bool head_two_sided = aov_lod_two_sided(head_w);
#ifdef AOV_LOD
            // a level's triangles are no closed surface's: no inside test
            head_two_sided = head_two_sided || aov_lod_shell(head_w).x > 0.0;
#endif
            float head_object = texelFetch(triangles, aov_at(AOV_TRIANGLE_TEXELS * head + 1), 0).w;
#if defined(AOV_COMPENSATION_OBJECTS)
            if (head_object != object) {
                accessibility *= aov_blocked(blocked, 1.0 - min(1.0, sum));
                sum = 0.0;
                blocked = false;
            }
#endif
            object = head_object;
            run_start = k;
            omega = 0.0;
            flip = false;
#if defined(AOV_INSIDE_TEST)
            phase = head_two_sided ? 2 : 1;
#else
            phase = 2;
#endif
            continue;
        }
        ivec2 entry = texelFetch(refs, aov_at(k), 0).xy;
        int t = entry.x;
        int run_end = entry.y;
        vec4 c0 = texelFetch(triangles, aov_at(AOV_TRIANGLE_TEXELS * t), 0);
        vec4 c1 = texelFetch(triangles, aov_at(AOV_TRIANGLE_TEXELS * t + 1), 0);
        vec4 c2 = texelFetch(triangles, aov_at(AOV_TRIANGLE_TEXELS * t + 2), 0);
#if defined(AOV_SCALE) || defined(AOV_FALLOFF_MIXED) || defined(AOV_ALPHA)
        vec4 c3 = texelFetch(triangles, aov_at(AOV_TRIANGLE_TEXELS * t + 3), 0);
#endif
#ifdef AOV_FALLOFF_MIXED
        aov_step_here = c3.y > 0.5;   // its object's own falloff
#endif
#ifdef AOV_ALPHA
        aov_alpha_load(int(c3.z));    // its material's alpha (aov_alpha.glsl), c3.z < 0: opaque
#endif
#ifdef AOV_SCALE
        // in units of its own reach: delta times its object's distance scale
        float inv_reach = inv_delta / c3.x;
        float edge_on = coplanar * (inv_reach / inv_delta);   // the threshold in those units
#else
        float inv_reach = inv_delta;
        float edge_on = coplanar;
#endif
        if (phase == 1) {
            // a one-sided run: its closed surface's solid angle within reach decides the side
            vec3 a = (c0.xyz - xi) * inv_reach;
            vec3 b = (c1.xyz - xi) * inv_reach;
            vec3 c = (c2.xyz - xi) * inv_reach;
            if (!aov_beyond(a, b, c)) omega += aov_ball_solid_angle(a, b, c);
            ++k;
            if (k >= run_end) {
                // inside this closed surface: its triangles occlude from behind (their inner side)
                flip = omega > AOV_INSIDE_THRESHOLD * 4.0 * AOV_PI;
                phase = 2;
                k = run_start;
            }
            continue;
        }
        vec3 a = (c0.xyz - x) * inv_reach;
        vec3 b = (c1.xyz - x) * inv_reach;
        vec3 c = (c2.xyz - x) * inv_reach;
        if (!aov_beyond(a, b, c)) {
#ifdef AOV_LOD
            vec2 shell = aov_lod_shell(c0.w);
            bool exact = shell.x == 0.0;   // a level's triangle is never a face a receiver lies on
#else
            bool exact = true;
#endif
            float on = max(edge_on, AOV_COPLANAR);
            vec3 cr = cross(b - a, c - a);
            float near_plane = max(on, AOV_CONTACT), cr2 = dot(cr, cr), cra = dot(cr, a), crn = dot(cr, n);
            // the face tests only for the few triangles whose plane passes this close, and of the
            // receiver's own object only for those that face against it or cross its tangent plane
            // (not its own flat surface around it): no sqrt
            bool own_face = object == own || any_twin;
            // (a camera's receiver counts the faces along its own too: a copy of its face)
            bool own_flat = !any_twin && own_face && face_side * crn > 0.0
                            && crn * crn >= AOV_CONTACT_PARALLEL * AOV_CONTACT_PARALLEL * cr2;
            if ((own_known || any_twin) && exact && !own_flat && cra * cra <= near_plane * near_plane * cr2) {
                vec3 m;
                vec2 at = aov_face_offsets(a, b, c, m);
                float away = max(at.x, max(0.0, at.y));
                // a twin: a face of the receiver's own object facing against the receiver's face
                bool twin = own_face && face_side * dot(m, n) < 0.0;
                // a face of its own object that crosses its tangent plane (a wall on the floor at
                // a T-junction of one mesh) puts a vertex receiver in contact too
                bool crossing = abs(dot(m, n)) < AOV_CONTACT_PARALLEL;
                // (a camera's receiver: a twin or copy coincident to its rounding, kernel_program.COINCIDENT)
                bool coincident = !any_twin || at.x <= AOV_COINCIDENT * on;
                bool on_twin = twin && away <= on && coincident;
                touches = min(touches + (on_twin ? 1 : 0), 2);
                // a camera's receiver strictly inside its own face and a copy of it
                bool along = any_twin && !twin && coincident && at.y < -on;
                copies = min(copies + (along ? 1 : 0), 2);
                blocked = blocked || (!own_face && away <= on) || (on_twin && at.y < -on) || touches == 2
                          || copies == 2;
                contact = contact || ((!own_face || twin || crossing) && away <= AOV_CONTACT);
            }
            // one call with the corners swapped by select: a ?: of two calls runs both on SIMD lanes
            vec3 second = flip ? c : b, third = flip ? b : c;
            bool two_sided = !flip && aov_lod_two_sided(c0.w);
#ifdef AOV_LOD
            float value = aov_occlusion_within(a, second, third, n, two_sided, edge_on, shell.y);
            if (shell.x > 0.0) value = max(value - aov_occlusion_within(a, second, third, n, two_sided,
                                                                         edge_on, shell.x), 0.0);
#else
            float value = aov_occlusion(a, second, third, n, two_sided, edge_on);
#endif
#ifdef AOV_UNION
            if (value > 0.0) {
                uvec4 lo, hi;
#ifdef AOV_LOD
                aov_shell = shell;
#endif
                aov_mask(a, second, third, n, AOV_FRAME_ROTATION, lo, hi);
                mask0 |= lo;
                mask1 |= hi;
                int count = aov_mask_count(lo, hi);
                accessibility += float(count);   // B, until the walk ends
#ifdef AOV_ALPHA
                value = aov_alpha_scale(value, count);
#endif
            }
#endif
            sum += value;
        }
        ++k;
        if (k >= run_end) phase = 0;
    }
    if (phase == 3) accessibility = clamp(accessibility, 0.0, 1.0);
    state0_out = vec4(accessibility, sum, object, float(k));
    state1_out = vec4(omega, float(run_start), float(phase + (blocked ? 4 : 0) + (flip ? 8 : 0) + 16 * touches + 64 * copies),
                      contact ? 1.0 : 0.0);
#ifdef AOV_UNION
    mask0_out = mask0;
    mask1_out = mask1;
#endif
}
