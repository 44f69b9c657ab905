#version 410 core
// prism.vert with vertex pulling, for Blender's gpu module (no instanced attributes of our own
// layout there): instance gl_InstanceID of a draw reads triangle `first + gl_InstanceID` from a
// float texture, AOV_TRIANGLES_PER_ROW triangles of 3 RGBA32F texels per row (a.xyz + two-sided,
// b.xyz, c.xyz); the box corner (0..7) comes from the vertex attribute `corner` of a 36-index box.
// The oriented box is prism.vert's (prism_box.glsl): the points within reach of the triangle.
#include "prism_box.glsl"
uniform mat4 projection;
uniform float reach;   // delta, inflated by the prism margin
uniform int first;     // the group's first triangle
uniform sampler2D triangles;
in float corner;
flat out vec3 f_a;
flat out vec3 f_b;
flat out vec3 f_c;
flat out float f_two_sided;
void main() {
    int index = first + gl_InstanceID;
    int row = index / AOV_TRIANGLES_PER_ROW;
    int column = 3 * (index - row * AOV_TRIANGLES_PER_ROW);
    vec4 ta = texelFetch(triangles, ivec2(column, row), 0);
    vec3 tri_a = ta.xyz;
    vec3 tri_b = texelFetch(triangles, ivec2(column + 1, row), 0).xyz;
    vec3 tri_c = texelFetch(triangles, ivec2(column + 2, row), 0).xyz;
    vec3 position = aov_prism_corner(tri_a, tri_b, tri_c, reach, ta.w > 0.5, int(corner + 0.5));
    f_a = tri_a;
    f_b = tri_b;
    f_c = tri_c;
    f_two_sided = ta.w;
    gl_Position = projection * vec4(position, 1.0);
}
