"""Vertex-colour and UV-texture bakes as plain arrays: meshes in, per-corner/per-vertex values or
texel images out. bpy cannot be imported here (``aov_addon/blender/`` reads and writes Blender data).

Both are generators yielding (fraction, text) after each bounded piece of GPU work and returning
their result, like ``CameraPassRenderer.steps``: a modal operator advances them from a timer and
cancels by closing them; nothing is written anywhere until the caller takes the returned result.

Vertex receivers (``vertex_receivers``):
* ``point``: one sample per face corner with the corner's shading normal, at the limit of the
  accessibility approached from inside the corner's face: ``TOL.corner_inset``·δ from the vertex
  towards the centroid of the first loop triangle that holds the corner
  (``inset_corner_positions``). That is what Cycles bakes too (it bakes per corner, nudging a
  sample that lies exactly on a vertex towards its triangle's centre, and for a point-domain
  attribute averages a vertex's corners), and what an artist expects where a wall meets the
  floor: exactly at the vertex both faces are edge-on (1.0 under a tall wall), from inside the
  floor face the wall blocks half the hemisphere (0.5). Where every triangle around a vertex lies
  in one plane facing one way (``crease_corners`` False) the limit is the value at the vertex, and
  its corners with one normal share one receiver there; where that receiver is in contact with
  another object's face (GatherResult.contact: a crate's side corner on the floor, not welded to
  it) or with a twin of its own (a face of its mesh back to back with its own, in one plane) its
  corners are baked again, inset.
* ``area``: the mean accessibility over the part of each face nearest the corner (the kite from
  the corner to its edges' midpoints and the face's centre, in every loop triangle of the face),
  sampled at ``area_samples`` points per kite (2: the centroids of its two halves; 6: a 3-point
  Gauss rule on each half) with interpolated normals; a vertex's value is the area-weighted mean
  over its corners' kites. It does not alias on low-poly meshes (a vertex that sits exactly in a
  crease gets the mean of the faces around it, not a single extreme sample).
Domain ``CORNER`` keeps one value per corner; ``POINT`` averages a vertex's corners (by area in
``area`` mode).

Texture receivers: the texel G-buffer of ``uv_raster`` (sample centres of the UV layout,
``supersample``² per texel), gathered tile by tile so memory stays bounded, averaged per texel,
then extended by ``margin`` texels (``dilate.extend``).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from . import raymask
from .dilate import extend
from .gather import GatherRenderer, Occluders
from .settings import BakeSettings, SettingsError
from .steps import rescaled
from .tolerance import TOL
from .uv_raster import MAX_SAMPLES, MAX_TILE, UVRasterizer, interpolate, tile_ranges, uv_areas

VERTEX_MODES = ("point", "area")
DOMAINS = ("POINT", "CORNER")
AREA_SAMPLES = (2, 6)
MAX_TEXTURE_SIZE = 16384
# each texel's UV area below this fraction of a texel: the face gets no texel
_ZERO_UV_AREA = 1e-12


@dataclass
class ReceiverMesh:
    """One receiving object's evaluated mesh, world space.

    vertex_positions : (v, 3) float64; corner_vertex : (l,) int64 vertex of each face corner;
    corner_normals : (l, 3) float32 unit shading normals; triangles : (t, 3) int64 corners of each
    loop triangle; uv : (l, 2) float32 or None; receives : the object's *receives* flag (False:
    accessibility 1 everywhere, as in the camera pass); object_index : the object's index among
    the occluders (TriangleSoup.object_names; −1 when it does not cast): a receiver lying on a face
    of another object is fully occluded by it (a floor under a crate's coincident bottom).
    """

    name: str
    vertex_positions: np.ndarray
    corner_vertex: np.ndarray
    corner_normals: np.ndarray
    triangles: np.ndarray
    uv: np.ndarray | None = None
    receives: bool = True
    object_index: int = -1
    corner_tangents: np.ndarray | None = None   # (l, 4) float32 world tangent xyz, bitangent sign

    def __post_init__(self):
        self.vertex_positions = np.asarray(self.vertex_positions, dtype=np.float64).reshape(-1, 3)
        self.corner_vertex = np.asarray(self.corner_vertex, dtype=np.int64).reshape(-1)
        self.corner_normals = np.asarray(self.corner_normals, dtype=np.float32).reshape(-1, 3)
        self.triangles = np.asarray(self.triangles, dtype=np.int64).reshape(-1, 3)
        if self.uv is not None:
            self.uv = np.asarray(self.uv, dtype=np.float32).reshape(-1, 2)

    def triangle_tangents(self) -> np.ndarray:
        """(t, 3, 4) float64 corner tangents of the loop triangles (xyz, bitangent sign)."""
        if self.corner_tangents is None:
            raise SettingsError(f"object {self.name!r} has no tangents for tangent-space bent normals")
        return np.asarray(self.corner_tangents, dtype=np.float64)[self.triangles]

    def triangle_positions(self) -> np.ndarray:
        """(t, 3, 3) float64 world corners of the loop triangles."""
        return self.vertex_positions[self.corner_vertex[self.triangles]]

    def triangle_normals(self) -> np.ndarray:
        """(t, 3, 3) float64 corner shading normals of the loop triangles."""
        return self.corner_normals[self.triangles].astype(np.float64)

    def face_normals(self) -> np.ndarray:
        """(t, 3) float64 unit geometric normals of the loop triangles (their winding; 0 where
        degenerate)."""
        p = self.triangle_positions()
        cr = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        length = np.linalg.norm(cr, axis=1, keepdims=True)
        return np.where(length > 0, cr / np.maximum(length, 1e-300), 0.0)

    def corner_face_normals(self) -> np.ndarray:
        """(l, 3) float64 the face normal (``face_normals``) of each corner's first loop triangle;
        a corner in none: its shading normal."""
        out = self.corner_normals.astype(np.float64)
        corners, first = np.unique(self.triangles.ravel(), return_index=True)
        out[corners] = self.face_normals()[first // 3]
        return out


def _area_pattern(area_samples: int) -> np.ndarray:
    """(s, 3) barycentric coordinates, in the frame (corner, next, previous), of the samples of a
    corner's kite; equal weights."""
    V, Mva, G, Mvb = (np.array(x, dtype=np.float64) for x in
                      ((1, 0, 0), (0.5, 0.5, 0), (1 / 3, 1 / 3, 1 / 3), (0.5, 0, 0.5)))
    halves = [np.stack([V, Mva, G]), np.stack([V, G, Mvb])]
    if area_samples == 2:
        rule = np.array([[1 / 3, 1 / 3, 1 / 3]])
    elif area_samples == 6:
        rule = np.array([[2 / 3, 1 / 6, 1 / 6], [1 / 6, 2 / 3, 1 / 6], [1 / 6, 1 / 6, 2 / 3]])
    else:
        raise SettingsError(f"area_samples must be one of {AREA_SAMPLES}, got {area_samples!r}")
    return np.concatenate([rule @ half for half in halves])


def _first_triangle(mesh: ReceiverMesh) -> np.ndarray:
    """(l,) int64 the first loop triangle holding each corner (−1: none)."""
    tri_of = np.full(len(mesh.corner_vertex), -1, dtype=np.int64)
    flat = mesh.triangles.reshape(-1)
    tri_of[flat[::-1]] = np.repeat(np.arange(len(mesh.triangles)), 3)[::-1]   # the first one wins
    return tri_of


def crease_corners(mesh: ReceiverMesh) -> np.ndarray:
    """(l,) bool: the corner's vertex has loop triangles in more than one plane orientation around
    it (a crease: a wall's base on the floor, a step, a box's edge), or the corner is in no loop
    triangle. Elsewhere every triangle at the vertex lies in one plane, facing one way, so the value
    at the vertex equals the limit from inside each face (the neighbours are edge-on either way).
    Triangles with no area do not count."""
    l = len(mesh.corner_vertex)
    out = np.ones(l, dtype=bool)
    if len(mesh.triangles) == 0:
        return out
    P = mesh.triangle_positions()
    c = np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0])
    length = np.linalg.norm(c, axis=1)
    e = P - P[:, [1, 2, 0]]
    longest2 = np.max(np.einsum("tkc,tkc->tk", e, e), axis=1)
    ok = length > TOL.degenerate_area_rel * longest2
    unit = c / np.where(ok, length, 1.0)[:, None]
    vert = mesh.corner_vertex[mesh.triangles]                 # (t, 3)
    v = len(mesh.vertex_positions)
    # the first triangle with area at each vertex sets the vertex's plane orientation
    ref = np.full((v, 3), np.nan)
    rows = np.repeat(np.nonzero(ok)[0], 3)
    vv = vert[ok].reshape(-1)
    ref[vv[::-1]] = unit[rows[::-1]]
    dots = np.einsum("ic,ic->i", unit[rows], ref[vv])
    worst = np.full(v, 1.0)
    np.minimum.at(worst, vv, dots)
    has = np.zeros(v, dtype=bool)
    has[vv] = True
    # 1e-6: orientations that differ by more than ~0.1° (float32 corners of one plane agree to ~1e-7)
    flat_vertex = has & (worst > 1.0 - 1e-6)
    in_triangle = np.zeros(l, dtype=bool)
    in_triangle[mesh.triangles.reshape(-1)] = True
    out[in_triangle] = ~flat_vertex[mesh.corner_vertex[in_triangle]]
    return out


def inset_corner_positions(mesh: ReceiverMesh, corners: np.ndarray, inset: float) -> np.ndarray:
    """(k, 3) float64 positions of ``corners`` (k,) moved ``inset`` (scene units, at most half the
    way) from their vertex towards the centroid of the first loop triangle that holds each: the
    limit from inside the corner's face (a crate's side corner on the floor then sees the floor
    below it, not an edge-on plane through it)."""
    corners = np.asarray(corners, dtype=np.int64)
    base = mesh.vertex_positions[mesh.corner_vertex[corners]]
    if len(mesh.triangles) == 0 or len(corners) == 0:
        return base
    t = _first_triangle(mesh)[corners]
    has = t >= 0
    d = np.zeros((len(corners), 3))
    d[has] = mesh.triangle_positions()[t[has]].mean(axis=1) - base[has]
    length = np.linalg.norm(d, axis=1)
    move = has & (length > 0)
    out = base.copy()
    out[move] += d[move] * (np.minimum(inset, 0.5 * length[move]) / length[move])[:, None]
    return out


@dataclass
class VertexReceivers:
    """positions (q, 3) float64, normals (q, 3) float64 receivers of one mesh, and how to turn
    their accessibility into per-corner and per-vertex values (``assemble``); faces (q, 3) float64
    the geometric normal of the face each lies on (the gather's ``receiver_face``)."""

    positions: np.ndarray
    normals: np.ndarray
    # per corner: receivers that feed it (sample → corner) and the weights
    sample_corner: np.ndarray
    sample_receiver: np.ndarray
    sample_weight: np.ndarray
    corner_count: int
    vertex_count: int
    corner_vertex: np.ndarray
    inset_done: np.ndarray | None = None     # (l,) bool: point mode, the corner's sample is inset
    faces: np.ndarray | None = None

    def assemble(self, accessibility: np.ndarray, corners=None, corner_values=None) -> tuple[np.ndarray, np.ndarray]:
        """(corner (l,) float32, point (v,) float32) weighted means; 1 where nothing fed in.
        Point mode: ``corner_values`` (k,) replace the samples of ``corners`` (k,) (the corners
        re-sampled with the inset)."""
        acc = np.asarray(accessibility, dtype=np.float64)[self.sample_receiver]
        if corners is not None and len(corners):
            acc = acc.copy()
            acc[np.asarray(corners)] = corner_values
        w = self.sample_weight
        corner = _weighted_mean(self.sample_corner, acc, w, self.corner_count)
        vertex_of_sample = self.corner_vertex[self.sample_corner]
        point = _weighted_mean(vertex_of_sample, acc, w, self.vertex_count)
        return corner.astype(np.float32), point.astype(np.float32)


def _weighted_mean(group, values, weights, count):
    """Weighted mean of ``values`` per group (unweighted where a group's weights sum to 0); 1 for
    empty groups. A group whose values are all 1 gets exactly 1."""
    wsum = np.bincount(group, weights=weights, minlength=count)
    vsum = np.bincount(group, weights=weights * values, minlength=count)
    n = np.bincount(group, minlength=count)
    plain = np.bincount(group, weights=values, minlength=count)
    out = np.ones(count)
    weighted = wsum > 0
    out[weighted] = vsum[weighted] / wsum[weighted]
    unweighted = ~weighted & (n > 0)
    out[unweighted] = plain[unweighted] / n[unweighted]
    return np.clip(out, 0.0, 1.0)


def vertex_receivers(mesh: ReceiverMesh, mode: str = "point", area_samples: int = 6,
                     inset: float = 0.0, inset_all: bool = False) -> VertexReceivers:
    """The receivers of a vertex bake of ``mesh`` (see the module docstring).

    ``inset`` (scene units; the bakes use TOL.corner_inset·δ) > 0: the point-mode receivers of
    the corners at creases (``crease_corners``; every corner with ``inset_all``) are moved that far
    from the vertex into the corner's face (towards the centroid of the first loop triangle that
    holds the corner), the one-sided limit from inside the face; the other corners of a vertex
    with one normal share one receiver at the vertex. ``inset`` 0: every corner at its vertex.
    """
    if mode not in VERTEX_MODES:
        raise SettingsError(f"vertex mode must be one of {', '.join(VERTEX_MODES)}, got {mode!r}")
    l = len(mesh.corner_vertex)
    v = len(mesh.vertex_positions)
    if mode == "point":
        if inset > 0.0:
            inset_done = np.ones(l, dtype=bool) if inset_all else crease_corners(mesh)
        else:
            inset_done = np.zeros(l, dtype=bool)
        corner_pos = mesh.vertex_positions[mesh.corner_vertex]
        moved = np.nonzero(inset_done)[0]
        if len(moved):
            corner_pos = corner_pos.copy()
            corner_pos[moved] = inset_corner_positions(mesh, moved, inset)
        # one receiver per distinct (position, normal) pair: a smooth flat vertex once
        key = np.empty((l, 6), dtype=np.float64)
        key[:, :3] = corner_pos
        key[:, 3:] = mesh.corner_normals
        _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
        inverse = inverse.ravel()
        pos = corner_pos[first]
        nrm = mesh.corner_normals[first].astype(np.float64)
        return VertexReceivers(pos, nrm, np.arange(l), inverse, np.ones(l), l, v, mesh.corner_vertex,
                               inset_done, mesh.corner_face_normals()[first])
    pattern = _area_pattern(area_samples)          # (s, 3)
    s = len(pattern)
    tris = mesh.triangles                          # (t, 3) corners
    t = len(tris)
    P = mesh.triangle_positions()                  # (t, 3, 3)
    N = mesh.triangle_normals()
    area = 0.5 * np.linalg.norm(np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]), axis=1)
    pos = np.empty((t, 3, s, 3))
    nrm = np.empty((t, 3, s, 3))
    for k in range(3):
        frame = [k, (k + 1) % 3, (k + 2) % 3]
        pos[:, k] = np.einsum("sj,tjc->tsc", pattern, P[:, frame])
        nrm[:, k] = np.einsum("sj,tjc->tsc", pattern, N[:, frame])
    pos = pos.reshape(-1, 3)
    nrm = nrm.reshape(-1, 3)
    length = np.linalg.norm(nrm, axis=1)
    face = np.repeat(mesh.face_normals(), 3 * s, axis=0)
    ok = length > 1e-12
    nrm = np.where(ok[:, None], nrm / np.where(ok, length, 1.0)[:, None], face)
    corner = np.repeat(tris.reshape(-1), s)
    weight = np.repeat(area / (3 * s), 3 * s)
    return VertexReceivers(pos, nrm, corner, np.arange(len(pos)), weight, l, v, mesh.corner_vertex,
                           faces=face)


@dataclass
class VertexBakeResult:
    """name; corner : (l,) float32 per face corner; point : (v,) float32 per vertex; bent : the
    bent normals as a VertexBakeResult of (l, 3) and (v, 3) unit world vectors (``bent=True``)."""

    name: str
    corner: np.ndarray
    point: np.ndarray
    bent: "VertexBakeResult | None" = None

    def values(self, domain: str) -> np.ndarray:
        if domain not in DOMAINS:
            raise SettingsError(f"domain must be one of {', '.join(DOMAINS)}, got {domain!r}")
        return self.point if domain == "POINT" else self.corner


def vertex_bake_steps(gather: GatherRenderer, meshes: list[ReceiverMesh], occluders: Occluders,
                      settings: BakeSettings, mode: str = "point", area_samples: int = 6, bent: bool = False,
                      **limits):
    """Generator: yields (fraction, text), returns (list[VertexBakeResult], stats); ``bent``: with
    their bent normals."""
    t0 = time.perf_counter()
    inset = TOL.corner_inset * settings.delta
    parts = [vertex_receivers(m, mode, area_samples, inset) for m in meshes]
    if parts:
        pos = np.concatenate([p.positions for p in parts])
        nrm = np.concatenate([p.normals for p in parts])
        faces = np.concatenate([p.faces for p in parts])
        active = np.concatenate([np.full(len(p.positions), m.receives) for p, m in zip(parts, meshes)])
        own = np.concatenate([np.full(len(p.positions), m.object_index) for p, m in zip(parts, meshes)])
    else:
        pos = nrm = faces = np.zeros((0, 3))
        active = np.zeros(0, dtype=bool)
        own = np.zeros(0, dtype=np.int64)
    t1 = time.perf_counter()
    two = mode == "point"
    result = yield from rescaled(gather.steps(pos, nrm, occluders, settings, active,
                                              receiver_object=own, bent=bent, receiver_face=faces, **limits),
                                 0.0, 0.9 if two else 1.0, "vertices")
    # point mode, pass 2: the corners of flat vertices in contact with another object's face (or a
    # twin of their own), each
    # moved TOL.corner_inset·δ into its face (crease corners are inset already; elsewhere the
    # inset changes nothing)
    refine, starts, start = [], [], 0
    for p, m in zip(parts, meshes):
        starts.append(start)
        if two:
            corners = np.nonzero(result.contact[start + p.sample_receiver] & ~p.inset_done)[0]
            refine.append(corners)
        start += len(p.positions)
    refined = None
    if two and sum(len(c) for c in refine):
        pos2 = np.concatenate([inset_corner_positions(m, c, inset) for m, c in zip(meshes, refine)])
        nrm2 = np.concatenate([m.corner_normals[c].astype(np.float64) for m, c in zip(meshes, refine)])
        act2 = np.concatenate([np.full(len(c), m.receives) for m, c in zip(meshes, refine)])
        own2 = np.concatenate([np.full(len(c), m.object_index) for m, c in zip(meshes, refine)])
        faces2 = np.concatenate([m.corner_face_normals()[c] for m, c in zip(meshes, refine)])
        refined = yield from rescaled(gather.steps(pos2, nrm2, occluders, settings, act2,
                                                   receiver_object=own2, bent=bent, receiver_face=faces2,
                                                   **limits),
                                      0.9, 1.0, "contact corners")
    out, at = [], 0
    for i, (p, m) in enumerate(zip(parts, meshes)):
        here = slice(starts[i], starts[i] + len(p.positions))
        again = slice(at, at + len(refine[i])) if refined is not None and len(refine[i]) else None
        at += len(refine[i]) if again is not None else 0

        def assembled(values, values2):
            return p.assemble(values) if again is None else p.assemble(values, refine[i], values2)

        corner, point = assembled(result.accessibility[here], None if again is None else refined.accessibility[again])
        out.append(VertexBakeResult(m.name, corner, point))
        if bent:
            parts_c, parts_p = zip(*(assembled(result.unblocked[here, c],
                                               None if again is None else refined.unblocked[again, c])
                                     for c in range(3)))
            mean_c, mean_p = np.stack(parts_c, axis=1), np.stack(parts_p, axis=1)
            out[-1].bent = VertexBakeResult(m.name, raymask.bent_normals(mean_c, mean_c),
                                            raymask.bent_normals(mean_p, mean_p))
    stats = dict(result.stats)
    stats["contact_corners"] = int(sum(len(c) for c in refine))
    if refined is not None:
        stats["receivers"] += refined.stats["receivers"]
        stats["pairs"] += refined.stats["pairs"]
        stats["seconds_gather"] += refined.stats["seconds_gather"]
        stats["gpu_bytes_peak"] = max(stats["gpu_bytes_peak"], refined.stats["gpu_bytes_peak"])
    stats["seconds_receivers"] = t1 - t0
    stats["vertices"] = int(sum(len(m.vertex_positions) for m in meshes))
    stats["corners"] = int(sum(len(m.corner_vertex) for m in meshes))
    return out, stats


@dataclass
class TextureResult:
    """accessibility : (N, N) float32, rows bottom to top (v up, Blender's order), covered texels'
    values, the margin extended from them, 1 beyond; coverage : (N, N) bool texels whose (super)
    samples a face covers, before the margin; filled : (N, N) bool coverage plus margin;
    warnings : sentences for the user; stats; unblocked : (N, N, 3) float64 texels' mean of their
    samples' ``raymask.mean_unblocked`` (world), the margin extended as the values are (``bent``)."""

    accessibility: np.ndarray
    coverage: np.ndarray
    filled: np.ndarray
    warnings: list = field(default_factory=list)
    stats: dict = field(default_factory=dict)
    unblocked: np.ndarray | None = None

    def rgba(self) -> np.ndarray:
        """(N, N, 4) float32 rows top to bottom (as images are viewed, the EXR layout): RGB =
        accessibility, A = coverage."""
        out = np.empty(self.accessibility.shape + (4,), dtype=np.float32)
        out[..., 0] = out[..., 1] = out[..., 2] = self.accessibility
        out[..., 3] = self.coverage
        return out[::-1].copy()


def tangent_space(vectors: np.ndarray, normals: np.ndarray, tangents: np.ndarray, signs: np.ndarray) -> np.ndarray:
    """(q, 3) ``vectors`` (world) in each receiver's tangent frame: T the tangent (q, 3) made
    orthogonal to the unit normal N (q, 3), B = sign · N × T, as a renderer's normal mapping
    builds it from interpolated MikkTSpace tangents; components (v·T, v·B, v·N)."""
    n = np.asarray(normals, dtype=np.float64)
    t = np.asarray(tangents, dtype=np.float64)
    t = t - n * np.sum(t * n, axis=1, keepdims=True)
    length = np.linalg.norm(t, axis=1, keepdims=True)
    # a degenerate tangent (no UV area): any direction in the tangent plane
    fallback = np.cross(n, np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]]))
    t = np.where(length > 1e-12, t / np.maximum(length, 1e-300), fallback / np.linalg.norm(fallback, axis=1,
                                                                                            keepdims=True))
    b = np.where(np.asarray(signs)[:, None] < 0, -1.0, 1.0) * np.cross(n, t)
    v = np.asarray(vectors, dtype=np.float64)
    return np.stack([np.sum(v * t, axis=1), np.sum(v * b, axis=1), np.sum(v * n, axis=1)], axis=1)


def check_texture(size, supersample, margin) -> tuple[int, int, int]:
    try:
        size, supersample, margin = int(size), int(supersample), int(margin)
    except (TypeError, ValueError):
        raise SettingsError("size, supersample and margin must be whole numbers") from None
    if not 1 <= size <= MAX_TEXTURE_SIZE:
        raise SettingsError(f"texture size must be 1 to {MAX_TEXTURE_SIZE} texels, got {size}")
    if supersample < 1 or size * supersample > MAX_SAMPLES:
        raise SettingsError(f"supersample must be ≥ 1 with size × supersample ≤ {MAX_SAMPLES}, "
                            f"got {size} × {supersample}")
    if margin < 0:
        raise SettingsError(f"margin must be ≥ 0 texels, got {margin}")
    return size, supersample, margin


def texture_bake_steps(gather: GatherRenderer, raster: UVRasterizer, meshes, occluders: Occluders,
                       settings: BakeSettings, size: int, supersample: int = 1, margin: int = 16,
                       uv_name: str = "the UV map", tile: int | None = None, bent: bool = False,
                       bent_space: str = "world", **limits):
    """Generator: yields (fraction, text), returns a ``TextureResult``: ``meshes`` (a ReceiverMesh
    or a list of them, all with ``uv``) baked through their UVs into one size² image (several
    meshes share the UV square, as in an atlas); ``bent``: with the bent normals' sums too, in
    ``bent_space`` ('world', or 'tangent': each sample's frame from the meshes' corner tangents,
    ``tangent_space``)."""
    size, supersample, margin = check_texture(size, supersample, margin)
    meshes = [meshes] if isinstance(meshes, ReceiverMesh) else list(meshes)
    for mesh in meshes:
        if mesh.uv is None:
            raise SettingsError(f"object {mesh.name!r} has no UV map to bake into")
    t0 = time.perf_counter()
    uv = np.concatenate([m.uv[m.triangles] for m in meshes]).astype(np.float64)   # (t, 3, 2)
    P = np.concatenate([m.triangle_positions() for m in meshes])
    N = np.concatenate([m.triangle_normals() for m in meshes])
    F = np.concatenate([m.face_normals() for m in meshes])
    T = np.concatenate([m.triangle_tangents() for m in meshes]) if bent and bent_space == "tangent" else None
    receives = np.concatenate([np.full(len(m.triangles), bool(m.receives)) for m in meshes])
    owner = np.concatenate([np.full(len(m.triangles), m.object_index) for m in meshes])
    names = ", ".join(m.name for m in meshes)
    samples = size * supersample
    warnings = []
    area = np.abs(uv_areas(uv)) * samples * samples       # in samples
    zero = area <= _ZERO_UV_AREA * max(1.0, samples * samples)
    if zero.any():
        warnings.append(f"{names}: {int(zero.sum())} of {len(uv)} triangles have no area in "
                        f"{uv_name} and get no texels")
    outside = ((uv < 0.0) | (uv > 1.0)).any(axis=(1, 2)) & ~zero
    if outside.any():
        warnings.append(f"{names}: {int(outside.sum())} triangles reach outside the 0–1 UV "
                        f"square of {uv_name}; only their part inside it is baked")
    total = np.zeros(size * size)
    count = np.zeros(size * size)
    open_sum = np.zeros((size * size, 3)) if bent else None
    overlap = 0
    receivers = 0
    stats: dict = {"seconds_gather": 0.0, "chunks": 0, "draws": 0, "pairs": 0, "gpu_bytes_peak": 0}
    tile = int(tile or MAX_TILE)
    tiles = list(tile_ranges(samples, tile))
    yield 0.0, "texture: rasterizing UVs"
    for number, tile_data in enumerate(raster.tiles(uv, samples, tile)):
        overlap += int((tile_data.count > 1).sum())
        ys, xs, pos, nrm = interpolate(tile_data, P, N)
        if len(pos) == 0:
            continue
        receivers += len(pos)
        active = receives[tile_data.triangle[ys, xs]]
        own = owner[tile_data.triangle[ys, xs]]
        result = yield from rescaled(gather.steps(pos, nrm, occluders, settings, active, receiver_object=own,
                                                  bent=bent, receiver_face=F[tile_data.triangle[ys, xs]],
                                                  **limits),
                                     number / len(tiles), (number + 1) / len(tiles),
                                     f"texture: tile {number + 1}/{len(tiles)}")
        for key in ("chunks", "draws", "pairs"):
            stats[key] += result.stats.get(key, 0)
        stats["gpu_bytes_peak"] = max(stats["gpu_bytes_peak"], result.stats.get("gpu_bytes_peak", 0))
        stats["seconds_gather"] += result.stats.get("seconds_gather", 0.0)
        texel = ((ys + tile_data.y0) // supersample) * size + (xs + tile_data.x0) // supersample
        total += np.bincount(texel, weights=result.accessibility.astype(np.float64), minlength=size * size)
        count += np.bincount(texel, minlength=size * size)
        if bent:
            unblocked = result.unblocked
            if T is not None:
                t = tile_data.triangle[ys, xs]
                unblocked = tangent_space(unblocked, nrm, np.einsum("qk,qkj->qj", tile_data.barycentric[ys, xs],
                                                                    T[t, :, :3]), T[t, 0, 3])
            for c in range(3):
                open_sum[:, c] += np.bincount(texel, weights=unblocked[:, c], minlength=size * size)
    if overlap:
        warnings.append(f"{names}: {overlap} texel samples are covered by more than one face in "
                        f"{uv_name} (overlapping UVs); each takes the last face's value")
    covered = count > 0
    acc = np.ones(size * size)
    acc[covered] = total[covered] / count[covered]
    acc = np.clip(acc, 0.0, 1.0).reshape(size, size)
    covered = covered.reshape(size, size)
    out, filled = extend(acc, covered, margin, background=1.0)
    unblocked = None
    if bent:
        flat = covered.reshape(-1)
        mean = np.zeros((size * size, 3))
        mean[flat] = open_sum[flat] / count[flat][:, None]
        unblocked = extend(mean.reshape(size, size, 3), covered, margin, background=0.0)[0].astype(np.float64)
    stats.update({"receivers": receivers, "texels_covered": int(covered.sum()), "size": size,
                  "supersample": supersample, "margin": margin, "overlapping_samples": overlap,
                  "zero_area_triangles": int(zero.sum()), "seconds": time.perf_counter() - t0})
    return TextureResult(out, covered, filled, warnings, stats, unblocked)

