#version 410 core
// One instance per occluder triangle: the oriented box of prism_box.glsl. Drawn with an index buffer
// of 36 corner ids (0..7), so gl_VertexID is the box corner; no geometry shader (Blender's gpu
// module has none).
#include "prism_box.glsl"
uniform mat4 projection;
uniform float reach;   // delta, inflated by the prism margin
in vec3 tri_a;
in vec3 tri_b;
in vec3 tri_c;
in float tri_two_sided;
flat out vec3 f_a;
flat out vec3 f_b;
flat out vec3 f_c;
flat out float f_two_sided;
void main() {
    f_a = tri_a;
    f_b = tri_b;
    f_c = tri_c;
    f_two_sided = tri_two_sided;
    gl_Position = projection * vec4(aov_prism_corner(tri_a, tri_b, tri_c, reach, gl_VertexID), 1.0);
}
