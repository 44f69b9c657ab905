#version 410 core
// AOV_ALPHA: the camera sees through an alpha-masked surface where its alpha is under one half
// (aov_alpha.glsl), the surface behind it receives there
#ifdef AOV_ALPHA
#include "aov_alpha.glsl"
in vec2 v_uv;
flat in float v_alpha;
#endif
in vec3 v_position;
in vec3 v_normal;
flat in vec3 v_face_normal;
flat in float v_receives;
layout(location = 0) out vec4 out_position;  // xyz, w = receives
// xyz; w = 1 where geometry covers the pixel, 2 where it does and the normal points behind the
// face it lies on (the side the twin rule tells the face's orientation by, prism.frag)
layout(location = 1) out vec4 out_normal;
void main() {
#ifdef AOV_ALPHA
    if (v_alpha >= 0.0) {
        aov_alpha_load(int(v_alpha));
        if (aov_alpha_at_uv(v_uv) <= AOV_SEE_THROUGH) discard;
    }
#endif
    float len = length(v_normal);
    vec3 n = len > 1e-20 ? v_normal / len : v_face_normal;
    // as Cycles does, a surface seen from behind is shaded with its normals flipped
    if (!gl_FrontFacing) n = -n;
    out_position = vec4(v_position, v_receives);
    out_normal = vec4(n, dot(v_face_normal, n) < 0.0 ? 2.0 : 1.0);
}
