"""Camera-relative geometry and culling: what the GPU receives for one view.

bpy cannot be imported here. World positions (float64) are moved into camera space in float64
and only then rounded to float32, so a scene 10 km from the origin is as exact as one at it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import camera as camera_model
from .alpha import view_tables
from .soup import CameraParams, TriangleSoup, face_normals


@dataclass
class ViewGeometry:
    """Triangles of one view, camera space.

    positions : (n, 3, 3) float32, normals : (n, 3, 3) float32 (unit), face_normals : (n, 3) float32,
    two_sided, casts, receives : (n,) bool, object_index : (n,) int32, source_index : (n,) int64
    (row in the soup); scales : (n,) float32 each triangle's distance scale as an occluder, None
    where every one is 1; falloffs : (n,) int8 its object's falloff code (``soup.OBJECT_FALLOFFS``),
    None where every one is the bake's; alpha : ``alpha.view_tables`` of its rows (what the
    G-buffer sees through), None where every one is opaque.
    """

    positions: np.ndarray
    normals: np.ndarray
    face_normals: np.ndarray
    two_sided: np.ndarray
    casts: np.ndarray
    receives: np.ndarray
    object_index: np.ndarray
    source_index: np.ndarray
    scales: np.ndarray | None = None
    falloffs: np.ndarray | None = None
    alpha: tuple | None = None


# triangles a piece of the per-triangle work takes (bounded temporaries: to_camera_space,
# depth_range, cull_for_camera)
VISIBLE_CHUNK = 1 << 17


def row_pieces(mask: np.ndarray) -> list:
    """The rows ``mask`` (n,) bool in pieces of VISIBLE_CHUNK: (the piece's place among them, a
    slice; its rows, a slice where every row is in the mask, so no copy is made, else indices)."""
    if mask.all():
        return [(slice(i, i + VISIBLE_CHUNK),) * 2 for i in range(0, len(mask), VISIBLE_CHUNK)]
    rows = np.nonzero(mask)[0]
    return [(slice(i, i + VISIBLE_CHUNK), rows[i:i + VISIBLE_CHUNK]) for i in range(0, len(rows), VISIBLE_CHUNK)]


def to_camera_space(soup: TriangleSoup, cam: CameraParams, keep: np.ndarray | None = None) -> ViewGeometry:
    """Valid triangles of ``soup`` (optionally only ``keep``) in camera space, VISIBLE_CHUNK
    triangles at a time (a million triangles' float64 temporaries are hundreds of MB of fresh
    pages; the same bits as at once)."""
    mask = soup.valid.copy()
    if keep is not None:
        mask &= keep
    idx = np.nonzero(mask)[0]
    m = camera_model.camera_from_world(cam)
    rot = m[:3, :3]
    rot32 = rot.T.astype(np.float32)
    n = len(idx)
    pos32 = np.empty((n, 3, 3), np.float32)
    nrm32 = np.empty((n, 3, 3), np.float32)
    fn32 = np.empty((n, 3), np.float32)
    for part, rows in row_pieces(mask):
        # one (3k, 3) × (3, 3) product each (a stack of k 3×3 products is a slow loop), then each
        # coordinate on its own: numpy's loops over a (…, 3) array run 3 elements at a time
        pos = soup.positions[rows].reshape(-1, 3) @ rot.T
        for i in range(3):
            pos[:, i] += m[i, 3]
        pos = pos.reshape(-1, 3, 3)
        # shading normals are float32 unit vectors: rotated and renormalized in float32
        nrm = soup.normals[rows].reshape(-1, 3) @ rot32
        length = np.sqrt(np.einsum("ci,ci->c", nrm, nrm))
        safe = np.maximum(length, np.float32(1e-30))
        fn = face_normals(pos)
        out = nrm32[part].reshape(-1, 3)
        for i in range(3):
            np.divide(nrm[:, i], safe, out=out[:, i])
        flat = np.nonzero(~(length > 1e-12))[0]       # no shading normal: the face's
        out[flat] = fn[flat // 3]
        pos32[part] = pos
        fn32[part] = fn
    scales = soup.per_triangle(soup.object_scales, idx)
    return ViewGeometry(pos32, nrm32, fn32,
                        soup.two_sided[idx], soup.casts[idx], soup.receives[idx],
                        soup.object_index[idx], idx, None if scales is None else scales.astype(np.float32),
                        soup.per_triangle(soup.object_falloffs, idx), view_tables(soup.alpha, idx))


def outside_frustum(positions: np.ndarray, planes: np.ndarray, margin: float) -> np.ndarray:
    """(n,) bool: triangles entirely more than ``margin`` outside one frustum plane.

    positions : (n, 3, 3) camera space; planes : (6, 4) unit planes, inside ≥ 0. A triangle
    outside by δ cannot occlude any visible receiver (its prism misses the frustum).
    """
    p = positions.astype(np.float64)
    d = p @ planes[:, :3].T + planes[:, 3]  # (n, 3 corners, 6 planes)
    return (d.max(axis=1) < -margin).any(axis=1)


# the narrowed clip planes keep this share of the drawn depth range clear of them
DEPTH_SLACK = 1e-3
# frustum edges: the lines where two of its planes (left, right, bottom, top, near) meet
_FRUSTUM_EDGES = ((0, 2), (0, 3), (1, 2), (1, 3), (4, 0), (4, 1), (4, 2), (4, 3))


def depth_range(view: ViewGeometry, drawn: np.ndarray, cam: CameraParams) -> tuple[float, float]:
    """(near, far) for the depth buffer of the triangles ``drawn`` (n,) bool of ``view``: the
    camera's clip range narrowed to the depths of what it sees of them. The depth buffer resolves
    z²/near (perspective) or far − near (orthographic): with a small clip_start two surfaces a hair
    apart far away fight, and the G-buffer may show the one behind (a wall under its eave), where
    Cycles' ray sees the front one. Nothing the camera's range keeps is clipped: near is the nearest
    point of a drawn triangle inside the frustum (``visible_near``), far its farthest corner, each
    within the camera's range."""
    if not drawn.any():
        return cam.clip_start, cam.clip_end
    chunks = [rows for _, rows in row_pieces(drawn)]
    hi = max(float(-view.positions[c, :, 2].min()) for c in chunks)
    lo = visible_near(view.positions, camera_model.frustum_planes(cam), chunks)
    slack = DEPTH_SLACK * max(hi - lo, 0.0) + 1e-6 * max(abs(lo), abs(hi))
    near, far = max(cam.clip_start, lo - slack), min(cam.clip_end, hi + slack)
    return (near, far) if far > near else (cam.clip_start, cam.clip_end)


def depth_projection(cam: CameraParams, near: float, far: float) -> np.ndarray:
    """(4, 4) the camera's projection (``camera.projection_matrix``) with the depth row of the clip
    range (near, far) (``depth_range``): the x and y rows stay the camera's bit for bit, so no
    pixel changes what covers it."""
    m = camera_model.projection_matrix(cam)
    if cam.projection == "ORTHO":
        m[2, 2], m[2, 3] = -2.0 / (far - near), -(far + near) / (far - near)
    else:
        m[2, 2], m[2, 3] = -(far + near) / (far - near), -2.0 * far * near / (far - near)
    return m


def visible_near(positions: np.ndarray, planes: np.ndarray, chunks: list | None = None) -> float:
    """The least depth (−z) of the triangles positions (k, 3, 3) float64 camera space inside the
    frustum's side and near planes (planes (6, 4), ``camera.frustum_planes``): the minimum of a
    linear function over each triangle ∩ frustum is at one of its vertices, which are the corners
    inside, the edges' crossings of a plane inside the others, and the frustum's edges' crossings
    of the triangle. A floor reaching behind the camera counts from where the frustum starts.
    chunks: lists of rows of positions to take (any float dtype), VISIBLE_CHUNK at a time (None:
    all of them): a million triangles' (k, 3, 5) plane distances are 120 MB of fresh pages."""
    if chunks is None:
        chunks = [slice(None)]
    scale = max(max(float(positions[c].max()), -float(positions[c].min())) for c in chunks) \
        + float(np.abs(planes[:5, 3]).max())
    with np.errstate(all="ignore"):     # edges parallel to a plane: inf and NaN, never candidates
        return min(_visible_near(np.asarray(positions[c], dtype=np.float64), planes, 1e-9 * scale)
                   for c in chunks)


def _visible_near(positions: np.ndarray, planes: np.ndarray, tol: float) -> float:
    n, d = planes[:5, :3], planes[:5, 3]

    def inside(points):           # (..., 3) -> (...) bool, within all five planes
        return ((points @ n.T + d) >= -tol).all(axis=-1)

    side = positions @ n.T + d                                   # (k, 3, 5)
    border = ~(side >= -tol).all(axis=(1, 2))
    # the nearest corner of each triangle inside, as one array of length k (not a copy of them)
    z = np.maximum(np.maximum(positions[:, 0, 2], positions[:, 1, 2]), positions[:, 2, 2])
    best = float(-z[~border].max()) if (~border).any() else np.inf
    p, s = positions[border], side[border]
    if not len(p):
        return best
    candidates = [np.where(inside(p), -p[..., 2], np.inf)]         # corners
    for i, j in ((0, 1), (1, 2), (2, 0)):                         # edges crossing a plane
        a, b, sa, sb = p[:, i], p[:, j], s[:, i], s[:, j]
        t = sa / (sa - sb)                                        # (q, 5)
        x = a[:, None] + t[..., None] * (b - a)[:, None]
        ok = (sa * sb < 0) & inside(x)
        candidates.append(np.where(ok, -x[..., 2], np.inf))
    normal = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])      # frustum edges crossing it
    for i, j in _FRUSTUM_EDGES:
        direction = np.cross(n[i], n[j])
        origin = np.linalg.solve(np.stack([n[i], n[j], direction]), np.array([-d[i], -d[j], 0.0]))
        t = np.einsum("qi,qi->q", normal, p[:, 0] - origin) / (normal @ direction)
        x = origin + t[:, None] * direction
        bary = [np.einsum("qi,qi->q", np.cross(p[:, (k + 1) % 3] - p[:, k], x - p[:, k]), normal) for k in range(3)]
        ok = np.isfinite(t) & (bary[0] >= 0) & (bary[1] >= 0) & (bary[2] >= 0) & inside(x)
        candidates.append(np.where(ok, -x[:, 2], np.inf)[:, None])
    return min(best, float(np.concatenate([c.reshape(len(p), -1) for c in candidates], axis=1).min()))


def cull_for_camera(view: ViewGeometry, cam: CameraParams, delta: float):
    """Masks of the triangles to rasterize into the G-buffer and to extrude into prisms
    (``outside_frustum`` with margins 0 and δ, the corners' plane distances computed once)."""
    planes = camera_model.frustum_planes(cam)
    n = len(view.positions)
    # per triangle and plane, the signed distance of its corner farthest inside: (n, 6), in float32
    # (one (3n, 3) × (3, 6) product), so a triangle is culled only beyond its rounding
    distances = (view.positions.reshape(-1, 3) @ planes[:, :3].T.astype(np.float32)).reshape(n, 3, 6)
    # per plane, arrays of length n (numpy's loops over (n, 3, 6) run a few elements at a time)
    offsets = planes[:, 3].astype(np.float32)
    inside = [np.maximum(np.maximum(distances[:, 0, j], distances[:, 1, j]), distances[:, 2, j]) + offsets[j]
              for j in range(6)]
    scale = (max(float(view.positions.max()), -float(view.positions.min())) if n else 0.0) \
        + float(np.abs(planes[:, 3]).max())
    slack = 1e-6 * scale
    least = inside[0].copy()
    for j in range(1, 6):
        np.minimum(least, inside[j], out=least)
    drawn = ~(least < -slack)
    # an occluder reaches δ (times its object's distance scale) beyond its corners
    reach = np.full(n, float(delta)) if view.scales is None else delta * view.scales.astype(np.float64)
    occluders = view.casts & ~(least < -(reach + slack))
    return drawn, occluders
