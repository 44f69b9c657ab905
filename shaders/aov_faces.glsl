// Faces a receiver lies on: the GLSL twin of gather._face_offsets and gather.plane_cover. Needs
// nothing but GLSL; gather.frag (the bakes' face rules) and prism.frag (the camera pass's twins and copies)
// include it.

// Where the receiver (origin) lies against the triangle: (its distance to the plane, how far its
// foot is outside the extent: negative inside), and the triangle's unit normal. A receiver on
// another object's face (a floor under a crate's coincident bottom) is fully occluded by that
// object, as Cycles' rays that start on a face hit it; so is a receiver inside a twin of its own
// face (a face of its own object in its plane facing against its face: a wall modelled with both
// sides in one mesh): strictly inside one of the twin's triangles, or on two of them at once (an
// edge inside the twin). On one alone it is on the twin's border, beside it (a neighbour wound the
// other way), and stays open.
vec2 aov_face_offsets(vec3 a, vec3 b, vec3 c, out vec3 m) {
    vec3 cr = cross(b - a, c - a);
    float len = length(cr);
    m = len > 0.0 ? cr / len : vec3(0.0);
    if (!(len > 0.0)) return vec2(1e30);
    float h = dot(m, a);
    vec3 f = m * h;
    float out_ab = -dot(m, cross(b - a, f - a)) / length(b - a);
    float out_bc = -dot(m, cross(c - b, f - b)) / length(c - b);
    float out_ca = -dot(m, cross(a - c, f - c)) / length(a - c);
    return vec2(abs(h), max(out_ab, max(out_bc, out_ca)));
}

// How triangle abc (relative to the receiver, units of its reach) covers a camera receiver with
// shading normal n whose face lies along n (face_side 1) or against it (−1), where abc lies in the
// receiver's plane (within AOV_COINCIDENT · on, kernel_program.COINCIDENT; else (0, 0)): x, facing
// against the receiver's face (a twin): 1 where the receiver is strictly inside it, ½ on its
// border (within on); y, facing along it: 1 where the receiver is strictly inside it (its own face,
// or a copy). Summed over the triangles, x ≥ 1 is inside a twin (inside one, or on an edge between
// two) and y ≥ 2 inside its own face and a copy.
vec2 aov_plane_cover(vec3 a, vec3 b, vec3 c, vec3 n, float face_side, float on) {
    vec3 cr = cross(b - a, c - a);
    float cra = dot(cr, a), near = AOV_COINCIDENT * on;
    // no sqrt for the many triangles that do not lie in the receiver's plane
    if (cra * cra > near * near * dot(cr, cr)) return vec2(0.0);
    vec3 m;
    vec2 at = aov_face_offsets(a, b, c, m);
    if (face_side * dot(m, n) < 0.0) return vec2(at.y < -on ? 1.0 : (at.y <= on ? 0.5 : 0.0), 0.0);
    return vec2(0.0, at.y < -on ? 1.0 : 0.0);
}
