#version 410 core
in vec3 v_position;
in vec3 v_normal;
flat in vec3 v_face_normal;
flat in float v_receives;
layout(location = 0) out vec4 out_position;  // xyz, w = receives
layout(location = 1) out vec4 out_normal;    // xyz, w = 1 where geometry covers the pixel
void main() {
    float len = length(v_normal);
    vec3 n = len > 1e-20 ? v_normal / len : v_face_normal;
    // as Cycles does, a surface seen from behind is shaded with its normals flipped
    if (!gl_FrontFacing) n = -n;
    out_position = vec4(v_position, v_receives);
    out_normal = vec4(n, 1.0);
}
