#version 410 core
// Camera G-buffer: camera-relative position and shading normal per pixel.
uniform mat4 projection;
in vec3 in_position;   // camera space, made camera-relative in float64 on the CPU
in vec3 in_normal;     // camera-space shading normal of the corner
in vec3 in_face_normal;
in float in_receives;
out vec3 v_position;
out vec3 v_normal;
flat out vec3 v_face_normal;
flat out float v_receives;
void main() {
    v_position = in_position;
    v_normal = in_normal;
    v_face_normal = in_face_normal;
    v_receives = in_receives;
    gl_Position = projection * vec4(in_position, 1.0);
}
