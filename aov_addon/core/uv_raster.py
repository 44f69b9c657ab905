"""Texel G-buffer: which triangle covers each texel (or supersample) centre of a UV layout, and where.

bpy cannot be imported here. The GL pass (``shaders/uv_gbuffer.*``) draws every triangle at its
UV coordinates into tiles of at most ``MAX_TILE``² samples and writes, per sample centre, the
covering triangle and its barycentric coordinates (GL's rasterization rules: a centre on an edge
shared by two triangles belongs to exactly one, so UV seams and shared edges never double count).
Where several triangles cover a centre (overlapping UVs) the last one drawn wins, and a second
draw counts them. Positions and normals are then interpolated in float64 from the barycentric
coordinates (``interpolate``), so the receivers are as exact as the mesh.

Sample (x, y) of an image of M = size·supersample samples per side has its centre at
uv = ((x + ½)/M, (y + ½)/M); rows go bottom to top (v up), as in Blender's images.

``rasterize_numpy`` is the emulation the GL pass is tested against (centres strictly inside).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import shader_source
from .gl_context import check_errors
from .gl_renderer import GLRenderer

MAX_TILE = 2048            # samples per tile side: 2048² × 20 bytes of GPU memory per tile
MAX_SAMPLES = 16384        # image size × supersampling, per side
_ID_SPLIT = 4096.0


@dataclass
class UVTile:
    """One tile of the sample grid. x0, y0 : first sample; triangle : (h, w) int64 covering
    triangle (−1: none); barycentric : (h, w, 3) float64; count : (h, w) int32 triangles whose UV
    face covers the sample centre (> 1: overlapping UVs)."""

    x0: int
    y0: int
    triangle: np.ndarray
    barycentric: np.ndarray
    count: np.ndarray


def tile_ranges(samples: int, tile: int = MAX_TILE):
    """(x0, y0, w, h) of the tiles covering a samples × samples grid, row by row."""
    for y0 in range(0, samples, tile):
        for x0 in range(0, samples, tile):
            yield x0, y0, min(tile, samples - x0), min(tile, samples - y0)


def uv_areas(uv: np.ndarray) -> np.ndarray:
    """(t,) float64 signed UV area of each triangle (counter-clockwise positive). uv : (t, 3, 2)."""
    uv = np.asarray(uv, dtype=np.float64)
    a = uv[:, 1] - uv[:, 0]
    b = uv[:, 2] - uv[:, 0]
    return 0.5 * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])


class UVRasterizer(GLRenderer):
    """GL programs of the texel G-buffer; shares a context with the gather."""

    def __init__(self, ctx=None):
        super().__init__(ctx)
        self._programs = {}

    def _program(self, count: bool):
        if count not in self._programs:
            defines = {"AOV_UV_COUNT": True} if count else {}
            self._programs[count] = self.ctx.program(
                vertex_shader=shader_source.load("uv_gbuffer.vert"),
                fragment_shader=shader_source.load("uv_gbuffer.frag", defines))
        return self._programs[count]

    def tiles(self, uv: np.ndarray, samples: int, tile: int = MAX_TILE):
        """Yield the ``UVTile``s of the triangles ``uv`` ((t, 3, 2) float) on a samples² grid."""
        samples = int(samples)
        if not 1 <= samples <= MAX_SAMPLES:
            raise ValueError(f"the sample grid must be 1 to {MAX_SAMPLES} per side, got {samples}")
        ctx = self.ctx
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 3, 2)
        t = len(uv)
        ids = np.arange(t, dtype=np.float64)
        data = np.zeros((t, 3, 7), dtype=np.float32)
        data[:, :, 0:2] = uv
        data[:, :, 2:5] = np.eye(3, dtype=np.float32)[None]
        data[:, :, 5] = np.floor(ids / _ID_SPLIT)[:, None]
        data[:, :, 6] = np.mod(ids, _ID_SPLIT)[:, None]
        made = []
        try:
            vbo = ctx.buffer(data.tobytes()) if t else None
            if vbo is not None:
                made.append(vbo)
            programs = [self._program(False), self._program(True)]
            vaos = []
            if vbo is not None:
                # the counting program only reads the UVs (the others are optimized away)
                layouts = [("2f 3f 2f", "in_uv", "in_barycentric", "in_triangle"), ("2f 5x4", "in_uv")]
                for prog, layout in zip(programs, layouts):
                    vao = ctx.vertex_array(prog, [(vbo, *layout)])
                    vaos.append(vao)
                    made.append(vao)
            for x0, y0, w, h in tile_ranges(samples, tile):
                tex = ctx.texture((w, h), 4, dtype="f4")
                cnt = ctx.texture((w, h), 1, dtype="f4")
                fbo = ctx.framebuffer(color_attachments=[tex])
                cfbo = ctx.framebuffer(color_attachments=[cnt])
                try:
                    for prog in programs:
                        prog["samples"].value = float(samples)
                        prog["tile_origin"].value = (float(x0), float(y0))
                        prog["tile_size"].value = (float(w), float(h))
                    ctx.disable(ctx.DEPTH_TEST | ctx.CULL_FACE | ctx.BLEND)
                    fbo.use()
                    fbo.clear(0.0, 0.0, 0.0, 0.0)
                    if vaos:
                        vaos[0].render(ctx.TRIANGLES)
                    cfbo.use()
                    cfbo.clear(0.0, 0.0, 0.0, 0.0)
                    if vaos:
                        ctx.enable(ctx.BLEND)
                        ctx.blend_func = ctx.ONE, ctx.ONE
                        ctx.blend_equation = ctx.FUNC_ADD
                        vaos[1].render(ctx.TRIANGLES)
                        ctx.disable(ctx.BLEND)
                    px = np.frombuffer(tex.read(), dtype=np.float32).reshape(h, w, 4)
                    count = np.frombuffer(cnt.read(), dtype=np.float32).reshape(h, w)
                finally:
                    self.release((fbo, cfbo, tex, cnt))
                covered = px[:, :, 3] > 0.5
                tri = np.where(covered, px[:, :, 2].astype(np.int64) * int(_ID_SPLIT)
                               + (px[:, :, 3].astype(np.int64) - 1), -1)
                bary = np.empty((h, w, 3))
                bary[:, :, 1] = px[:, :, 0]
                bary[:, :, 2] = px[:, :, 1]
                bary[:, :, 0] = 1.0 - bary[:, :, 1] - bary[:, :, 2]
                bary[~covered] = 0.0
                yield UVTile(x0, y0, tri, bary, np.rint(count).astype(np.int32))
        finally:
            self.release(made)
        check_errors(ctx, "after the UV G-buffer")


def rasterize_numpy(uv: np.ndarray, samples: int, x0: int = 0, y0: int = 0, w: int | None = None,
                    h: int | None = None) -> UVTile:
    """The emulation of ``UVRasterizer.tiles`` for one tile: sample centres strictly inside a
    triangle (either winding); the last triangle wins, as GL draws them in order."""
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 3, 2)
    w = samples if w is None else w
    h = samples if h is None else h
    tri = np.full((h, w), -1, dtype=np.int64)
    bary = np.zeros((h, w, 3))
    count = np.zeros((h, w), dtype=np.int32)
    ys, xs = np.mgrid[0:h, 0:w]
    cu = (xs + x0 + 0.5) / samples
    cv = (ys + y0 + 0.5) / samples
    for i, (a, b, c) in enumerate(uv):
        area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        if area == 0.0:
            continue
        l1 = ((cu - a[0]) * (c[1] - a[1]) - (cv - a[1]) * (c[0] - a[0])) / area
        l2 = ((b[0] - a[0]) * (cv - a[1]) - (b[1] - a[1]) * (cu - a[0])) / area
        l0 = 1.0 - l1 - l2
        inside = (l0 > 0) & (l1 > 0) & (l2 > 0)
        tri[inside] = i
        bary[inside] = np.stack([l0, l1, l2], axis=-1)[inside]
        count += inside
    return UVTile(x0, y0, tri, bary, count)


def interpolate(tile: UVTile, positions: np.ndarray, normals: np.ndarray):
    """Receivers of a tile's covered samples.

    positions : (t, 3, 3) float64 world corners; normals : (t, 3, 3) corner shading normals.
    Returns (ys, xs, position (q, 3) float64, normal (q, 3) float64 unit): sample rows/columns
    within the tile, barycentric interpolation, normals renormalized (the face normal where the
    interpolated one vanishes).
    """
    ys, xs = np.nonzero(tile.triangle >= 0)
    t = tile.triangle[ys, xs]
    b = tile.barycentric[ys, xs]
    p = np.asarray(positions, dtype=np.float64)[t]
    n = np.asarray(normals, dtype=np.float64)[t]
    pos = np.einsum("qk,qkj->qj", b, p)
    nrm = np.einsum("qk,qkj->qj", b, n)
    length = np.linalg.norm(nrm, axis=1)
    face = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    face /= np.maximum(np.linalg.norm(face, axis=1), 1e-300)[:, None]
    ok = length > 1e-12
    nrm = np.where(ok[:, None], nrm / np.where(ok, length, 1.0)[:, None], face)
    return ys, xs, pos, nrm
