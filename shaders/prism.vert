#version 410 core
// One instance per occluder triangle: the oriented box that bounds the points within delta of it
// (the set where its falloff is non-zero). Drawn with an index buffer of 36 corner ids (0..7), so
// gl_VertexID is the box corner; no geometry shader (Blender's gpu module has none).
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
    vec3 ab = tri_b - tri_a, bc = tri_c - tri_b, ca = tri_a - tri_c;
    float lab = dot(ab, ab), lbc = dot(bc, bc), lca = dot(ca, ca);
    vec3 along = lab >= lbc && lab >= lca ? ab : (lbc >= lca ? bc : ca);
    vec3 e = normalize(along);
    vec3 m = normalize(cross(ab, -ca));
    vec3 w = cross(m, e);
    vec3 rb = tri_b - tri_a, rc = tri_c - tri_a;
    float size = sqrt(max(lab, max(lbc, lca)));
    // float32 rounding of the frame is relative to the triangle's size (TOL.prism_margin_size)
    float grow = reach + AOV_PRISM_MARGIN_SIZE * size;
    vec2 lo = min(vec2(0.0), min(vec2(dot(rb, e), dot(rb, w)), vec2(dot(rc, e), dot(rc, w)))) - grow;
    vec2 hi = max(vec2(0.0), max(vec2(dot(rb, e), dot(rb, w)), vec2(dot(rc, e), dot(rc, w)))) + grow;
    int corner = gl_VertexID;
    float x = (corner & 1) != 0 ? hi.x : lo.x;
    float y = (corner & 2) != 0 ? hi.y : lo.y;
    float z = (corner & 4) != 0 ? grow : -grow;
    vec3 position = tri_a + x * e + y * w + z * m;
    f_a = tri_a;
    f_b = tri_b;
    f_c = tri_c;
    f_two_sided = tri_two_sided;
    gl_Position = projection * vec4(position, 1.0);
}
