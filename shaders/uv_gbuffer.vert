#version 410 core
// Texel G-buffer: each triangle drawn at its UV coordinates (u, v in [0, 1] cover the image of
// `samples` × `samples` sample points; one tile of it at a time). The barycentric coordinates and
// the triangle's index are written per sample; positions and normals are interpolated from them in
// float64 on the CPU (aov_addon/core/uv_raster.py).
uniform float samples;      // image size times supersampling
uniform vec2 tile_origin;   // first sample of the tile
uniform vec2 tile_size;     // samples in the tile
in vec2 in_uv;
in vec3 in_barycentric;
in vec2 in_triangle;        // (index / 4096, index % 4096): exact in float32 for any mesh size
noperspective out vec3 v_barycentric;
flat out vec2 v_triangle;
void main() {
    v_barycentric = in_barycentric;
    v_triangle = in_triangle;
    vec2 p = (in_uv * samples - tile_origin) / tile_size;
    gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}
