"""The camera pass's prisms: which triangles and quads of a view occlude, their boxes, and which
of them are drawn by their entry or their exit faces.

bpy cannot be imported here. A prism is the oriented box of shaders/prism_box.glsl around an
occluding triangle ((k, 3, 3) camera space) or convex planar quad ((k, 4, 3), ``quads``), grown by
the reach δ·(1 + margin): every receiver whose occlusion by it is not 0 lies inside. The tests
here are the float64 twins of the shader's float32 box, with margins for its rounding.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import quads
from .alpha import barycentric, image_table, record_rows, records
from .settings import SPLIT_EDGE, BakeSettings
from .soup import TriangleSoup, steps_of
from .subdivide import split_long_edges
from .tolerance import TOL
from .view import ViewGeometry

# the 12 triangles of a box whose corner id is x + 2y + 4z, wound counter-clockwise seen from outside
BOX_INDICES = np.array([
    0, 2, 1, 1, 2, 3,   # z = 0 (outward −z)
    4, 5, 6, 5, 7, 6,   # z = 1
    0, 1, 4, 1, 5, 4,   # y = 0
    2, 6, 3, 3, 6, 7,   # y = 1
    0, 4, 2, 2, 4, 6,   # x = 0
    1, 3, 5, 3, 7, 5,   # x = 1
], dtype=np.int32)
# the same 12 triangles as one strip of 14 corners (GL winds a strip's odd triangles the other way
# round; each face keeps its outward winding): an instance runs the vertex shader 14 times, not 36
BOX_STRIP = np.array([0, 1, 4, 5, 7, 1, 3, 0, 2, 4, 6, 7, 2, 3], dtype=np.int32)


def strip_triangles(strip: np.ndarray) -> np.ndarray:
    """(t, 3): the triangles a triangle strip (t + 2,) draws, wound as GL winds them (the first two
    corners of every odd one swapped): for a GL without strips in index buffers."""
    strip = np.asarray(strip).reshape(-1)
    i = np.arange(len(strip) - 2)
    odd = i % 2 == 1
    return np.stack([np.where(odd, strip[i + 1], strip[i]), np.where(odd, strip[i], strip[i + 1]),
                     strip[i + 2]], axis=1)


def prism_reach(settings: BakeSettings) -> float:
    """How far a prism's box reaches from its triangle: δ grown by the float32 margin."""
    return settings.delta * (1.0 + TOL.prism_margin)


@dataclass
class Prisms:
    """The prisms of one view: positions (k, 4, 3) float32 camera space (a quad's corners, or a
    triangle's with its last corner repeated); two_sided (k,) bool; object_index (k,); is_quad (k,)
    bool; eye_inside (k,) bool, drawn by their exit faces (``prisms_containing_eye``); groups, the
    index arrays of the compensation's groups (one per object for 'objects', else one); shell
    (k, 2) float32, the distances (inner, outer) in units of δ each stands for with levels of
    detail (``lod``; its box reaches outer·δ), None without; scale (k,) float32, its object's
    distance scale (it occludes within δ times it), None where every one is 1; step (k,) bool
    whether it occludes with the step falloff, None where every one has the bake's; alpha_row (k,)
    float32 its row in ``alpha_records`` (m, 3, 4) (``alpha.records``; ``alpha_table``: the images'
    ``alpha.image_table``),
    −1 where opaque, None where every one is (quads and levels are always opaque)."""

    positions: np.ndarray
    two_sided: np.ndarray
    object_index: np.ndarray
    is_quad: np.ndarray
    eye_inside: np.ndarray
    groups: list
    shell: np.ndarray | None = None
    scale: np.ndarray | None = None
    step: np.ndarray | None = None
    alpha_row: np.ndarray | None = None
    alpha_records: np.ndarray | None = None
    alpha_table: tuple | None = None

    def __len__(self) -> int:
        return len(self.positions)

    @property
    def nbytes(self) -> int:
        arrays = [self.positions, self.two_sided, self.object_index, self.eye_inside, self.is_quad]
        arrays += [a for a in (self.shell, self.scale, self.step, self.alpha_row, self.alpha_records)
                   if a is not None]
        return int(sum(a.nbytes for a in arrays) + sum(g.nbytes for g in self.groups))

    def corners(self, rows: np.ndarray, quad: bool) -> np.ndarray:
        """(k, 4, 3) corners of quads, or (k, 3, 3) of triangles, of the prisms ``rows``."""
        return self.positions[rows] if quad else self.positions[rows, :3]


def view_prisms(soup: TriangleSoup, view: ViewGeometry, occluders: np.ndarray, settings: BakeSettings,
                projection: str, digest: bytes | None, levels=None, cam=None) -> Prisms:
    """The prisms of the ``occluders`` (n,) bool of ``view`` (of ``soup``, whose ``digest`` keys its
    quad pairs; None: no quads, every triangle its own prism), for a camera of ``projection``;
    with ``levels`` (``lod.Levels`` of the soup) and the camera ``cam``: the triangles for their
    exact shells and the levels' triangles that reach the view, each with its shell."""
    reach = prism_reach(settings)
    outer = None if levels is None else levels.exact_outer[view.source_index]
    if digest is not None:
        quad_pos, quad_rows, covered = quad_prisms(soup, view, occluders, digest, outer)
    else:
        quad_pos, quad_rows, covered = np.zeros((0, 4, 3), np.float32), np.zeros(0, np.int64), None
    tri_occ = occluders if covered is None else occluders & ~covered
    tri_pos, tri_two, tri_obj, tri_rows = occluder_arrays(view, tri_occ, settings)
    alpha = None
    if soup.alpha is not None and settings.compensation == "union":
        # the triangles' alpha (split pieces: their parents' UVs at their corners)
        bary = None if settings.rule != "split" else barycentric(view.positions[tri_rows], tri_pos)
        alpha = soup.alpha.take(view.source_index[tri_rows], bary)
    tri_pos = tri_pos.astype(np.float32)
    lod_shell = np.zeros((0, 2), np.float32)
    if levels is not None:
        lod_pos, lod_two, lod_obj, lod_shell = level_arrays(levels, cam, settings.delta)
        tri_pos = np.concatenate([tri_pos, lod_pos])
        tri_two = np.concatenate([tri_two, lod_two])
        tri_obj = np.concatenate([tri_obj, lod_obj])
    # each prism's view row: its triangle's, the levels' none (−1), its quad's first triangle's
    rows = np.concatenate([tri_rows, np.full(len(lod_shell), -1), quad_rows])
    exact = rows >= 0

    def per_prism(values, fill):
        """(k,) of a per-view-row array, ``fill`` for the levels' prisms; None for None."""
        return None if values is None else np.where(exact, values[np.maximum(rows, 0)], fill)
    positions = np.concatenate([tri_pos[:, [0, 1, 2, 2]], quad_pos]).astype(np.float32)
    two_sided = np.concatenate([tri_two, view.two_sided[quad_rows]])
    objects = np.concatenate([tri_obj, view.object_index[quad_rows]])
    is_quad = np.arange(len(positions)) >= len(tri_pos)
    shell = None
    if levels is not None:
        shell = _shells(np.float32(0.0), per_prism(outer, np.float32(1.0)))
        shell[~exact] = lod_shell
    scale = per_prism(view.scales, np.float32(1.0))
    reaches = box_reaches(settings, len(positions), shell, scale)
    tris = slice(0, len(tri_pos))
    eye_inside = np.concatenate([prisms_containing_eye(tri_pos, reaches[tris], projection, tri_two),
                                 prisms_containing_eye(quad_pos, reaches[len(tri_pos):], projection,
                                                       view.two_sided[quad_rows])])
    step = steps_of(per_prism(view.falloffs, np.int8(0)), settings.falloff)
    alpha_row, alpha_records = None, None
    if alpha is not None and alpha.any_masked:
        alpha_row = np.full(len(positions), -1.0, np.float32)
        alpha_row[:len(tri_rows)] = record_rows(alpha.masked)
        alpha_records = records(alpha, np.nonzero(alpha.masked)[0])
    return Prisms(positions, two_sided, objects, is_quad, eye_inside,
                  compensation_groups(objects, settings), shell, scale, step, alpha_row, alpha_records,
                  None if alpha_row is None else image_table(alpha.images))


def _shells(inner, outer: np.ndarray) -> np.ndarray:
    """(k, 2) float32 shells (inner, outer) from outer (k,)."""
    return np.stack([np.full(len(outer), inner, np.float32), outer.astype(np.float32)], axis=1)


def level_arrays(levels, cam, delta: float):
    """The levels' triangles that reach the view of ``cam`` (their prisms within δ of its
    frustum), camera space: (positions (q, 3, 3) float32, two_sided, object_index, shell (q, 2))."""
    from . import camera as camera_model
    from .view import outside_frustum
    m = camera_model.camera_from_world(cam)
    pos = (levels.positions.reshape(-1, 3) @ m[:3, :3].T + m[:3, 3]).reshape(-1, 3, 3)
    planes = camera_model.frustum_planes(cam)
    scale = (float(np.abs(pos).max()) if len(pos) else 0.0) + float(np.abs(planes[:, 3]).max())
    keep = ~outside_frustum(pos, planes, delta + 1e-6 * scale)
    return (pos[keep].astype(np.float32), levels.two_sided[keep], levels.object_index[keep],
            levels.shell[keep])


def compensation_groups(objects: np.ndarray, settings: BakeSettings) -> list:
    """Index arrays of the prisms (objects (k,), their object index) whose occlusions are summed
    before they combine: one per object for compensation 'objects', else one of every prism."""
    if settings.compensation == "objects":
        order = np.argsort(objects, kind="stable")
        return np.split(order, np.nonzero(np.diff(objects[order]))[0] + 1) if len(order) else []
    return [np.arange(len(objects))] if len(objects) else []


def occluder_arrays(view: ViewGeometry, occluders: np.ndarray, settings: BakeSettings):
    """Positions (k, 3, 3) float32, two_sided (k,), object_index (k,) and view rows (k,) of the
    prisms to draw; the split rule bisects them first so that no edge is longer than SPLIT_EDGE·δ."""
    idx = np.nonzero(occluders)[0]
    positions = view.positions[idx]
    if settings.rule == "split":
        positions, parent = split_long_edges(positions, SPLIT_EDGE * settings.delta)
        idx = idx[parent]
        positions = positions.astype(np.float32)
    return positions, view.two_sided[idx], view.object_index[idx], idx


def quad_prisms(soup: TriangleSoup, view: ViewGeometry, occluders: np.ndarray, digest: bytes,
                outer: np.ndarray | None = None):
    """The soup's coplanar pairs (``quads.soup_pairs``) with a triangle among the occluders, as
    quads of the view: (corners (q, 4, 3) float32, view rows (q,) of their first triangles, mask
    (n,) of the view rows they cover). outer (n,): the view rows' exact shells (``lod``); a pair
    is only made of two triangles with the same one."""
    pairs = quads.soup_pairs(soup, digest)
    row_of = np.full(len(soup), -1, np.int64)
    row_of[view.source_index] = np.arange(len(view.source_index))
    first, second = row_of[pairs.first], row_of[pairs.second]
    use = (first >= 0) & (second >= 0)
    use[use] = occluders[first[use]] | occluders[second[use]]
    if outer is not None:
        use[use] = outer[first[use]] == outer[second[use]]
    used = quads.QuadPairs(pairs.first[use], pairs.second[use], pairs.edge[use], pairs.apex[use])
    corners = quads.quad_corners(view.positions, used, first[use], second[use])
    covered = np.zeros(len(view.positions), dtype=bool)
    covered[first[use]] = True
    covered[second[use]] = True
    return corners.astype(np.float32), first[use], covered


def box_reaches(settings: BakeSettings, k: int, shell: np.ndarray | None = None,
                scale: np.ndarray | None = None) -> np.ndarray:
    """(k,) float64 how far each of k prisms' boxes reaches from its polygon: ``prism_reach``
    times its shell's outer distance (levels of detail) and its object's distance scale."""
    reaches = prism_reach(settings) * (1.0 if shell is None else shell[:, 1].astype(np.float64)) \
        * (1.0 if scale is None else scale.astype(np.float64))
    return np.broadcast_to(reaches, (k,))


def box_frames(p: np.ndarray, reach, two_sided) -> tuple:
    """prism_box.glsl's box of each polygon p (k, c, 3) (c = 3: aov_prism_corner, 4:
    aov_prism_corner_quad) in float64, without rounding slack: (corner a (k, 3), axes (k, 3, 3)
    rows e, w, m, lower and upper extents (k, 3) along them from a); reach scalar or (k,),
    two_sided (k,) bool."""
    p = np.asarray(p, dtype=np.float64)
    sides = np.roll(p, -1, axis=1) - p                       # a→b, b→c, … in the shader's order
    lengths2 = np.einsum("kcj,kcj->kc", sides, sides)
    e = sides[np.arange(len(p)), np.argmax(lengths2, axis=1)]  # the first longest side
    if p.shape[1] == 4:
        m = np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 1])
    else:
        m = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    e = e / np.maximum(np.linalg.norm(e, axis=1), 1e-300)[:, None]
    m = m / np.maximum(np.linalg.norm(m, axis=1), 1e-300)[:, None]
    w = np.cross(m, e)
    grow = reach + TOL.prism_margin_size * np.sqrt(lengths2.max(axis=1))
    rel = p - p[:, :1]
    flat = np.stack([np.einsum("kcj,kj->kc", rel, e), np.einsum("kcj,kj->kc", rel, w)], axis=2)
    back = np.where(two_sided, grow, (grow - reach) + TOL.prism_margin * reach)
    lo = np.concatenate([np.minimum(flat.min(axis=1), 0.0) - grow[:, None], -back[:, None]], axis=1)
    hi = np.concatenate([np.maximum(flat.max(axis=1), 0.0) + grow[:, None], grow[:, None]], axis=1)
    return p[:, 0], np.stack([e, w, m], axis=1), lo, hi


def box_corners(p: np.ndarray, reach, two_sided) -> np.ndarray:
    """(k, 8, 3) float64 the corners of ``box_frames``' boxes, corner id x + 2y + 4z as in
    prism_box.glsl."""
    a, axes, lo, hi = box_frames(p, reach, two_sided)
    ids = np.arange(8)
    pick = np.stack([(ids >> bit) & 1 for bit in range(3)], axis=1).astype(bool)   # (8, 3)
    coords = np.where(pick[None], hi[:, None, :], lo[:, None, :])                  # (k, 8, 3)
    return a[:, None, :] + np.einsum("kvi,kij->kvj", coords, axes)


def prisms_seen_through(prisms: Prisms, reaches: np.ndarray, two_sided: np.ndarray, projection: np.ndarray,
                        gbuffer_position: np.ndarray) -> np.ndarray:
    """(k,) bool: the prisms better drawn by their exit faces. Of nine points of each box (its
    corners and centre, projected by ``projection`` (4, 4) onto the G-buffer (H, W, 4) rows top
    to bottom, w = receives), more see a receiver behind the box (farther than its farthest
    corner, or none) than in front of it (nearer than its nearest): the exit faces' depth test
    rejects the receivers behind, as the entry faces' rejects those in front, before any shading.
    Either is exact; a box with a point behind the eye keeps its faces. reaches (k,): the boxes'
    (``box_reaches``); two_sided (k,): which boxes reach behind their plane."""
    k = len(prisms)
    corners = np.empty((k, 8, 3))
    for quad in (False, True):
        rows = np.nonzero(prisms.is_quad == quad)[0]
        if len(rows):
            corners[rows] = box_corners(prisms.corners(rows, quad), reaches[rows], two_sided[rows])
    depth = -corners[:, :, 2]                               # the camera looks down −z
    points = np.concatenate([corners, corners.mean(axis=1, keepdims=True)], axis=1)
    clip = points @ projection[:3, :3].T + projection[:3, 3]
    w = points @ projection[3, :3] + projection[3, 3]
    ahead = (w > 1e-6).all(axis=1)
    H, W = gbuffer_position.shape[:2]
    ndc = clip[:, :, :2] / np.where(w > 1e-6, w, 1.0)[:, :, None]
    col = np.clip(((ndc[:, :, 0] + 1.0) * (0.5 * W)).astype(np.int64), 0, W - 1)
    row = np.clip(H - 1 - ((ndc[:, :, 1] + 1.0) * (0.5 * H)).astype(np.int64), 0, H - 1)
    seen = gbuffer_position[row, col]
    receiver = np.where(seen[:, :, 3] > 0.5, -seen[:, :, 2], np.inf)
    behind = (receiver > depth.max(axis=1)[:, None]).sum(axis=1)
    front = (receiver < depth.min(axis=1)[:, None]).sum(axis=1)
    return ahead & (behind > front)


def prisms_containing_eye(positions: np.ndarray, reach, projection: str,
                          two_sided: np.ndarray | None = None, widen: float = 0.0) -> np.ndarray:
    """(k,) bool: the prisms (oriented boxes of prism_box.glsl around triangles (k, 3, 3) or convex
    quads (k, 4, 3), camera space; two_sided (k,) bool, None: all, one-sided boxes stop behind the
    plane; reach: scalar or (k,)), grown by ``widen`` on every side, that may contain a perspective camera's eye, in
    float64 with a margin for the shader's float32 box. Those are drawn by their exit faces; every
    other prism by its entry faces, so that the depth test rejects the receivers in front of it (the
    eye outside, each view ray enters the box through a face that faces the camera; depth clamp
    keeps faces cut by the near plane). An orthographic eye is at infinity: no prism contains it."""
    inside = np.zeros(len(positions), dtype=bool)
    if projection == "ORTHO" or len(positions) == 0:
        return inside
    # only boxes whose bounding ball about their first corner holds the eye need the exact test:
    # the box reaches at most √3 (corner spread + grow) from that corner (1 % margin for float32)
    # per coordinate, arrays of length k (numpy's loops over (k, c, 3) run 3 elements at a time)
    first = [positions[:, 0, i].astype(np.float32) for i in range(3)]
    spread2 = None
    for c in range(positions.shape[1]):
        d = [positions[:, c, i] - first[i] for i in range(3)]
        d2 = d[0] ** 2 + d[1] ** 2 + d[2] ** 2
        spread2 = d2 if spread2 is None else np.maximum(spread2, d2)
    spread = np.sqrt(spread2)
    bound = 1.01 * np.sqrt(3.0) * (spread * (1.0 + 2 * TOL.prism_margin_size) + reach + widen)
    eye2 = first[0] ** 2 + first[1] ** 2 + first[2] ** 2
    bound += 1e-4 * np.sqrt(eye2) + 1e-6
    near = np.nonzero(eye2 <= bound ** 2)[0]
    if len(near) == 0:
        return inside
    reach = np.broadcast_to(np.asarray(reach, dtype=np.float64), (len(positions),))
    inside[near] = _eye_in_boxes(positions[near], reach[near], None if two_sided is None else two_sided[near],
                                 widen)
    return inside


def _eye_in_boxes(positions: np.ndarray, reach: float, two_sided, widen: float) -> np.ndarray:
    """The exact float64 test of ``prisms_containing_eye``: the eye (the origin) in ``box_frames``'
    box grown by ``widen`` and by how much larger the float32 box may be (its rounding relative
    to its size)."""
    p = positions.astype(np.float64)
    two = np.ones(len(p), dtype=bool) if two_sided is None else two_sided
    a, axes, lo, hi = box_frames(p, reach, two)
    sides = np.roll(p, -1, axis=1) - p
    size = np.sqrt(np.einsum("kij,kij->ki", sides, sides).max(axis=1))
    grow = reach + TOL.prism_margin_size * size
    slack = grow * 1e-3 + 1e-5 * (size + np.linalg.norm(a, axis=1))
    eye = np.einsum("kij,kj->ki", axes, -a)
    side = (widen + slack)[:, None]
    return np.all((eye >= lo - side) & (eye <= hi + side), axis=1)


def prisms_reaching_receivers(occ_pos: np.ndarray, gbuffer_position: np.ndarray, settings: BakeSettings):
    """((k,) bool, bounds bytes): the prisms (occ_pos (k, 4, 3) camera space) whose triangle comes
    within δ (with the prism margin) of the bounding box of the receiving pixels of the G-buffer
    (gbuffer_position (H, W, 4), w = receives); the others are exactly 0 at every receiver. The
    δ-expanded frustum bounds the same from the camera's side; this bounds it from the scene's
    (the wall at the end of the view, the floor under it)."""
    receivers = gbuffer_position[..., 3] > 0.5
    if not receivers.any():
        return np.zeros(len(occ_pos), dtype=bool), b""
    xyz = gbuffer_position[..., :3][receivers]
    reach = prism_reach(settings)
    lo = xyz.min(axis=0).astype(np.float64) - reach
    hi = xyz.max(axis=0).astype(np.float64) + reach
    # float32 corners and receivers: a margin relative to their distance from the camera
    slack = 1e-5 * (np.abs(lo).max() + np.abs(hi).max())
    tri_lo, tri_hi = occ_pos.min(axis=1), occ_pos.max(axis=1)
    reaches = ((tri_hi >= lo - slack) & (tri_lo <= hi + slack)).all(axis=1)
    return reaches, np.concatenate([lo, hi]).tobytes()
