#version 410 core
// One instance per occluder triangle (per convex quad with AOV_QUAD): the oriented box of
// prism_box.glsl. Drawn with an index buffer of 36 corner ids (0..7), so gl_VertexID is the box
// corner; no geometry shader (Blender's gpu module has none).
#include "prism_box.glsl"
uniform mat4 projection;
uniform float reach;   // delta, inflated by the prism margin
in vec3 tri_a;
in vec3 tri_b;
in vec3 tri_c;
#ifdef AOV_QUAD
in vec3 tri_d;
flat out vec3 f_d;
#endif
in float tri_two_sided;
#ifdef AOV_LOD
in vec2 tri_shell;       // the distances (inner, outer), units of delta, the instance stands for
flat out vec2 f_shell;
#endif
#ifdef AOV_SCALE
in float tri_scale;      // its object's distance scale: it occludes within delta times it
flat out float f_scale;
#endif
#ifdef AOV_ALPHA
in float tri_alpha;      // its row in the alpha records (aov_alpha.glsl), −1: opaque
flat out float f_alpha;
#endif
flat out vec3 f_a;
flat out vec3 f_b;
flat out vec3 f_c;
flat out float f_two_sided;
void main() {
    f_a = tri_a;
    f_b = tri_b;
    f_c = tri_c;
    f_two_sided = tri_two_sided;
#ifdef AOV_ALPHA
    f_alpha = tri_alpha;
#endif
#ifdef AOV_LOD
    f_shell = tri_shell;
    float box_reach = reach * tri_shell.y;
#else
    float box_reach = reach;
#endif
#ifdef AOV_SCALE
    f_scale = tri_scale;
    box_reach *= tri_scale;
#endif
#ifdef AOV_QUAD
    f_d = tri_d;
    vec3 corner = aov_prism_corner_quad(tri_a, tri_b, tri_c, tri_d, box_reach, tri_two_sided > 0.5,
                                         gl_VertexID);
#else
    vec3 corner = aov_prism_corner(tri_a, tri_b, tri_c, box_reach, tri_two_sided > 0.5, gl_VertexID);
#endif
    gl_Position = projection * vec4(corner, 1.0);
}
