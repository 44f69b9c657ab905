#version 410 core
// Camera G-buffer: camera-relative position and shading normal per pixel.
uniform mat4 projection;
in vec3 in_position;   // camera space, made camera-relative in float64 on the CPU
in vec3 in_normal;     // camera-space shading normal of the corner
in vec3 in_face_normal;
in float in_receives;
#ifdef AOV_ALPHA
in vec2 in_uv;         // the corner's UV on its material's alpha image
in float in_alpha;     // its triangle's row in the alpha records, −1: opaque
out vec2 v_uv;
flat out float v_alpha;
#endif
out vec3 v_position;
out vec3 v_normal;
flat out vec3 v_face_normal;
flat out float v_receives;
void main() {
    v_position = in_position;
    v_normal = in_normal;
    v_face_normal = in_face_normal;
    v_receives = in_receives;
#ifdef AOV_ALPHA
    v_uv = in_uv;
    v_alpha = in_alpha;
#endif
    gl_Position = projection * vec4(in_position, 1.0);
}
