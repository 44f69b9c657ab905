#version 410 core
// prism.vert with vertex pulling, for Blender's gpu module (no instanced attributes of our own
// layout there): instance gl_InstanceID of a draw reads triangle `first + gl_InstanceID` from a
// float texture, AOV_TRIANGLES_PER_ROW triangles of 3 RGBA32F texels per row (a.xyz + two-sided,
// b.xyz, c.xyz); the box corner (0..7) comes from the vertex attribute `corner` of a 36-index box.
// The oriented box is prism.vert's: the points within reach of the triangle.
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
    vec3 ab = tri_b - tri_a, bc = tri_c - tri_b, ca = tri_a - tri_c;
    float lab = dot(ab, ab), lbc = dot(bc, bc), lca = dot(ca, ca);
    vec3 e = normalize(lab >= lbc && lab >= lca ? ab : (lbc >= lca ? bc : ca));
    vec3 m = normalize(cross(ab, -ca));
    vec3 w = cross(m, e);
    float grow = reach + AOV_PRISM_MARGIN_SIZE * sqrt(max(lab, max(lbc, lca)));
    vec2 pb = vec2(dot(ab, e), dot(ab, w)), pc = vec2(dot(-ca, e), dot(-ca, w));
    vec2 lo = min(vec2(0.0), min(pb, pc)) - grow;
    vec2 hi = max(vec2(0.0), max(pb, pc)) + grow;
    int id = int(corner + 0.5);
    vec3 position = tri_a + ((id & 1) != 0 ? hi.x : lo.x) * e + ((id & 2) != 0 ? hi.y : lo.y) * w
                    + ((id & 4) != 0 ? grow : -grow) * m;
    f_a = tri_a;
    f_b = tri_b;
    f_c = tri_c;
    f_two_sided = ta.w;
    gl_Position = projection * vec4(position, 1.0);
}
