"""Ray masks: which of a receiver's fixed hemisphere rays each occluder blocks, and the union.

bpy cannot be imported here. ``shaders/aov_mask.glsl`` is the same algorithm (its ray set is
``shaders/aov_rays.glsl``, written from ``ray_set`` by ``write_glsl``); tests hold the two together.

AOV sums every occluder whose volume holds the receiver; a ray sees only the nearest. The union
rule ("union" compensation) keeps the analytic sum where occluders do not overlap in direction and
counts each direction once where they do:

    occlusion = S · U / B

S: the analytic per-occluder sum (``kernel``); B: Σ over occluders of the rays each one blocks;
U: the rays blocked by any (the popcount of the OR of the masks). Where no two occluders share a ray
U = B exactly (integers) and the result is S, bit for bit: one tessellated wall gives what one big
quad gives, as long as the masks of triangles that share an edge are disjoint (below). Where
occluders overlap, U/B is the share of their blocked directions that is not counted twice.

The rays (``ray_set``): RAYS directions in the receiver's tangent frame (``tangent_frame``),
cosine-distributed (a Fibonacci spiral on the unit disc lifted to the hemisphere, Malley's method),
so each ray stands for 1/RAYS of the cosine-weighted hemisphere; each has a length ℓ ∈ (0, 1]
(units of δ). A ray is blocked where it meets the occluder closer than δ (step) or closer than its
ℓ (linear): with ℓ spread uniformly (a radical-inverse order decorrelated from the spiral), the
chance that a hit at distance t counts is 1 − t, the linear falloff (Laine & Karras 2010).

Watertight masks: a ray belongs to a convex polygon seen from the origin when it lies on the inner
side of every edge plane (through the origin and the edge). The edge plane's normal is the cross
product of the edge's corners taken in a canonical order (lexicographically smaller first), so two
polygons that share an edge compute the same vector, bit for bit; it is turned towards the polygon's
side by the sign of the polygon's plane offset h (its winding as seen from the origin). Two
neighbours on opposite sides of the edge plane get opposite normals: a ray is inside one or the
other, and one on the plane itself (s = 0) goes to the one whose normal is lexicographically
positive. A neighbour on the same side (a silhouette seen from the receiver) overlaps, as it should.

The edge table (``edge_table``) makes the GLSL fast without changing a bit: per direction u of a
hemisphere map it holds the rays surely inside the plane with normal u and those maybe inside, by a
margin that covers every direction of the texel (``edge_margin``). The GLSL ANDs the maybe-sets
of a polygon's edges (the complement of -u's sure set for a lower-hemisphere normal) and runs the
exact ray test only on those rays; every other ray surely fails it. ``polygon_masks`` is the exact
test on every ray.

Arrays: corners ``p`` (k, c, 3) relative to the receiver in units of δ (c = 3 triangles, 4 convex
quads), ``n`` (k, 3) unit normals; masks (k, WORDS) uint32, bit b of word w is ray 32 w + b.
"""
from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from .alpha import alpha_at, thresholds

WORDS = 8                # 32-bit words per mask
RAYS = 32 * WORDS        # rays per receiver
EDGE_RES = 128           # texels a side of the edge table's hemisphere map
GOLDEN_ANGLE = np.pi * (3.0 - np.sqrt(5.0))
GLSL_PATH = Path(__file__).resolve().parents[2] / "shaders" / "aov_rays.glsl"


def _radical_inverse(j: np.ndarray, bits: int) -> np.ndarray:
    """Bit-reversal of j over ``bits`` bits, divided by 2^bits: a permutation of k / 2^bits."""
    out = np.zeros_like(j)
    for b in range(bits):
        out |= ((j >> b) & 1) << (bits - 1 - b)
    return out / float(1 << bits)


def ray_set(count: int = RAYS) -> tuple[np.ndarray, np.ndarray]:
    """(directions (count, 3), lengths (count,)) in the tangent frame (z along the normal), both
    float32 values held in float64 (the GLSL's constants are these floats): directions are unit
    and cosine-distributed, lengths ℓ_j = radical inverse of j + ½/count, in (0, 1)."""
    if count & (count - 1):
        raise ValueError("the ray count must be a power of two")
    j = np.arange(count)
    r = np.sqrt((j + 0.5) / count)
    phi = j * GOLDEN_ANGLE
    z = np.sqrt(np.maximum(1.0 - r * r, 0.0))
    d = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)
    lengths = _radical_inverse(j, int(count).bit_length() - 1) + 0.5 / count
    return d.astype(np.float32).astype(np.float64), lengths.astype(np.float32).astype(np.float64)


def _frame_rotation() -> np.ndarray:
    """(3, 3) float32 values: the fixed rotation Q that takes world directions to the frame's own.
    ``tangent_frame`` is singular only at −z in that frame, i.e. at the world direction Qᵀ(−z),
    far from the axes and their diagonals, which real scenes' normals crowd around."""
    axis = np.array([0.36, -0.8, 0.48])
    axis /= np.linalg.norm(axis)
    angle = 2.1
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    q = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)
    return q.astype(np.float32).astype(np.float64)


FRAME_ROTATION = _frame_rotation()


def tangent_frame(n: np.ndarray, to_world=None) -> tuple[np.ndarray, np.ndarray]:
    """(t, b) (k, 3) completing unit normals n (k, 3) to a right-handed frame, the GLSL's
    aov_tangent_frame. The frame depends on the world direction of n only (``to_world``: the
    inputs' frame to the world's, None: world), so a receiver gets the same rays in every view:
    Frisvad's frame of n' = Q·to_world·n, continuous except at n' = −z (``_frame_rotation``),
    rotated back."""
    n = np.asarray(n, dtype=np.float64).reshape(-1, 3)
    m = FRAME_ROTATION @ (np.eye(3) if to_world is None else np.asarray(to_world, dtype=np.float64))
    q = n @ m.T
    a = 1.0 / np.maximum(1.0 + q[:, 2], 1e-30)
    c = -q[:, 0] * q[:, 1] * a
    t = np.stack([1.0 - q[:, 0] * q[:, 0] * a, c, -q[:, 0]], axis=1)
    bt = np.stack([c, 1.0 - q[:, 1] * q[:, 1] * a, -q[:, 1]], axis=1)
    return t @ m, bt @ m


def frame_matrix(to_world=None) -> np.ndarray:
    """(3, 3) Q·to_world: the GLSL aov_mask's ``to_frame``."""
    return FRAME_ROTATION @ (np.eye(3) if to_world is None else np.asarray(to_world, dtype=np.float64))


def _lexicographic_less(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(k,) a < b comparing x, then y, then z."""
    return (a[:, 0] < b[:, 0]) | ((a[:, 0] == b[:, 0]) & (
        (a[:, 1] < b[:, 1]) | ((a[:, 1] == b[:, 1]) & (a[:, 2] < b[:, 2]))))


def _positive(e: np.ndarray) -> np.ndarray:
    """(k,) the vector is lexicographically positive (the tie rule of a ray on an edge plane)."""
    return _lexicographic_less(np.zeros_like(e), e)


def edge_normals(p: np.ndarray) -> np.ndarray:
    """(k, c, 3): the normals of the planes through the origin and each edge p_i → p_(i+1) of the
    polygons p (k, c, 3), from the corners in canonical order (the same vector for both polygons
    sharing the edge, up to its sign)."""
    a = p
    b = np.roll(p, -1, axis=1)
    k, c = p.shape[:2]
    a2, b2 = a.reshape(-1, 3), b.reshape(-1, 3)
    swap = ~_lexicographic_less(a2, b2)
    lo = np.where(swap[:, None], b2, a2)
    hi = np.where(swap[:, None], a2, b2)
    e = np.cross(lo, hi)
    e = np.where(swap[:, None], -e, e)
    return e.reshape(k, c, 3)


def polygon_masks(p, n, falloff: str = "linear", count: int = RAYS, to_world=None,
                  shell=(0.0, 1.0), alpha=None):
    """(k, count / 32) uint32: the rays of the receiver at the origin with unit normal n (k, 3) that
    meet the convex planar polygon p (k, c, 3) (units of δ) within their length (step: within 1).
    to_world: the (3, 3) rotation from the inputs' frame (camera space) to the world's, whose normal
    frames the rays (None: the inputs are in world space). shell (inner, outer): only hits at a
    distance in [inner, outer) count (a level of detail's, ``lod``). Degenerate polygons block
    nothing. alpha (records (k, 3, 4), texels, table) of triangles (``alpha``): a ray is blocked
    only where the alpha at its hit exceeds its threshold; returns (masks, (k,) rays met)."""
    p = np.asarray(p, dtype=np.float64)
    n = np.asarray(n, dtype=np.float64).reshape(-1, 3)
    k, c = p.shape[:2]
    dirs, lengths = ray_set(count)
    if falloff == "step":
        lengths = np.ones_like(lengths)
    # plane from the diagonals (a triangle: its two edges at p0), offset h, and its sign
    if c == 4:
        m = np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 1])
    else:
        m = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    m = m / np.maximum(np.linalg.norm(m, axis=1), 1e-300)[:, None]
    h = np.einsum("ki,ki->k", m, p[:, 0])
    side = np.where(h < 0.0, -1.0, 1.0)
    t, bt = tangent_frame(n, to_world)
    frame = np.stack([t, bt, n], axis=1)                      # (k, 3, 3): rows t, b, n
    e = edge_normals(p) * side[:, None, None]                 # (k, c, 3), towards the inside
    e_t = np.einsum("kij,kcj->kci", frame, e)                 # in the tangent frame
    m_t = np.einsum("kij,kj->ki", frame, m)
    s = np.einsum("kci,ri->kcr", e_t, dirs)                   # (k, c, rays)
    tie = _positive(e.reshape(-1, 3)).reshape(k, c)
    inside = np.all((s > 0.0) | ((s == 0.0) & tie[:, :, None]), axis=1)
    md = np.einsum("ki,ri->kr", m_t, dirs)
    near = np.abs(h)[:, None] < np.minimum(lengths, shell[1])[None, :] * np.abs(md)
    if shell[0] > 0.0:
        near &= np.abs(h)[:, None] >= shell[0] * np.abs(md)
    hit = inside & near & (np.abs(h) > 0.0)[:, None]
    if alpha is None:
        return pack(hit)
    rec, texels, table = alpha
    # barycentric coordinates of each ray's hit: the edge planes' values opposite each corner
    lam = s[:, [1, 2, 0]].transpose(0, 2, 1)
    total = lam.sum(axis=2, keepdims=True)
    lam = np.divide(lam, total, out=np.full_like(lam, 1.0 / 3.0), where=total != 0.0)
    keep = alpha_at(rec, texels, table, lam) > thresholds(rec[:, 2, 1], count)
    return pack(hit & keep), hit.sum(axis=1)


def hemi_texel(u: np.ndarray, res: int = EDGE_RES) -> np.ndarray:
    """(k, 2) int texel (x, y) of upper-hemisphere directions u (k, 3) (any length) in the
    hemi-octahedral map: the diamond |x| + |y| ≤ 1 of the L1-normalised direction, turned by 45°
    to the square [−1, 1]² (the GLSL's aov_hemi_texel)."""
    u = np.asarray(u, dtype=np.float64).reshape(-1, 3)
    p = u[:, :2] / np.maximum(np.abs(u).sum(axis=1), 1e-30)[:, None]
    sq = np.stack([p[:, 0] + p[:, 1], p[:, 0] - p[:, 1]], axis=1)
    return np.clip(np.floor((sq * 0.5 + 0.5) * res).astype(np.int64), 0, res - 1)


def hemi_direction(square: np.ndarray) -> np.ndarray:
    """(..., 3) unit directions of points (..., 2) of the map's square [−1, 1]²."""
    sq = np.asarray(square, dtype=np.float64)
    p = np.stack([(sq[..., 0] + sq[..., 1]) / 2, (sq[..., 0] - sq[..., 1]) / 2], axis=-1)
    u = np.concatenate([p, (1.0 - np.abs(p).sum(axis=-1))[..., None]], axis=-1)
    return u / np.linalg.norm(u, axis=-1, keepdims=True)


def _texel_centres(res: int) -> np.ndarray:
    """(res, res, 3) the directions of the texel centres, [y, x]."""
    c = (np.arange(res) + 0.5) / res * 2.0 - 1.0
    return hemi_direction(np.stack(np.meshgrid(c, c, indexing="xy"), axis=-1))


@lru_cache(maxsize=4)
def edge_margin(res: int = EDGE_RES) -> float:
    """The largest distance |u − centre| between a direction u and the centre of its texel (the
    maximum lies on the texel's outline, sampled 16 times a side), with 5 % and float32 slack: a
    ray d with d·centre > margin has d·u > 0 for every u of the texel."""
    steps = np.arange(16) / 16.0
    outline = np.concatenate([np.stack([steps, np.zeros(16)], 1), np.stack([np.ones(16), steps], 1),
                              np.stack([1 - steps, np.ones(16)], 1), np.stack([np.zeros(16), 1 - steps], 1)])
    corner = np.arange(res) / res * 2.0 - 1.0
    gx, gy = np.meshgrid(corner, corner, indexing="xy")
    points = np.stack([gx, gy], -1)[:, :, None, :] + outline[None, None] * (2.0 / res)
    distance = np.linalg.norm(hemi_direction(points) - _texel_centres(res)[:, :, None, :], axis=-1)
    return float(distance.max() * 1.05 + 1e-5)


@lru_cache(maxsize=4)
def edge_table(res: int = EDGE_RES, count: int = RAYS) -> np.ndarray:
    """(res, 4 res, 4) uint32, the RGBA32UI texture of the GLSL's aov_edge_table: texel
    (4 x + c, y) of map texel (x, y) holds, for c = 0, 1, the rays surely inside the plane of the
    texel's directions (d·centre > margin; words 0-3, 4-7) and for c = 2, 3 the rays maybe inside
    (d·centre ≥ −margin)."""
    dirs, _ = ray_set(count)
    margin = edge_margin(res)
    dots = _texel_centres(res).reshape(-1, 3) @ dirs.T          # (res², rays)
    table = np.concatenate([pack(dots > margin), pack(dots >= -margin)], axis=1)
    return np.ascontiguousarray(table.reshape(res, res * 4, 4))


def candidate_masks(e: np.ndarray, res: int = EDGE_RES) -> np.ndarray:
    """(k, WORDS) the table's superset of the rays inside each edge plane of inward normals e
    (k, c, 3) (tangent frame), ANDed over the c edges: the GLSL's aov_edge_candidates."""
    table = edge_table(res).reshape(res, res, 2, WORDS)
    k, c = e.shape[:2]
    flat = e.reshape(-1, 3)
    upper = (flat[:, 2] > 0) | ((flat[:, 2] == 0) & ((flat[:, 0] > 0) | ((flat[:, 0] == 0) & (flat[:, 1] > 0))))
    t = hemi_texel(np.where(upper[:, None], flat, -flat), res)
    sure, maybe = table[t[:, 1], t[:, 0], 0], table[t[:, 1], t[:, 0], 1]
    cand = np.where(upper[:, None], maybe, ~sure).reshape(k, c, WORDS)
    return np.bitwise_and.reduce(cand, axis=1)


def pack(bits: np.ndarray) -> np.ndarray:
    """(k, rays) bool → (k, rays / 32) uint32, bit b of word w = ray 32 w + b."""
    packed = np.packbits(np.asarray(bits, dtype=bool), axis=1, bitorder="little")
    return np.ascontiguousarray(packed).view("<u4")


def unpack(masks: np.ndarray) -> np.ndarray:
    """(..., words) uint32 → (..., rays) bool, ray 32 w + b from bit b of word w (``pack``'s inverse)."""
    m = np.ascontiguousarray(masks, dtype="<u4")
    return np.unpackbits(m.view(np.uint8), axis=-1, bitorder="little").astype(bool)


def mean_unblocked(masks: np.ndarray, n: np.ndarray, to_world=None) -> np.ndarray:
    """(k, 3) float64: Σ d_j / count over the rays j that the masks (k, words) leave open, in the
    frame of the unit normals n (k, 3) (``to_world`` as in ``tangent_frame``). The rays are
    cosine-distributed, so this is the cosine-weighted mean unoccluded direction times the open
    fraction; it averages linearly over samples (a texel's, a vertex's)."""
    masks = np.asarray(masks).reshape(len(n), -1)
    count = 32 * masks.shape[1]
    dirs, _lengths = ray_set(count)
    n = np.asarray(n, dtype=np.float64).reshape(-1, 3)
    t, b = tangent_frame(n, to_world)
    local = (~unpack(masks)).astype(np.float64) @ dirs / count        # (k, 3) in (t, b, n)
    return local[:, :1] * t + local[:, 1:2] * b + local[:, 2:3] * n


def bent_normals(mean: np.ndarray, n: np.ndarray) -> np.ndarray:
    """(k, 3) float32 unit bent normals from ``mean_unblocked`` sums (k, 3): their direction, or
    the normal n (k, 3) where no ray is open (a fully enclosed receiver: no direction to bend to)."""
    mean = np.asarray(mean, dtype=np.float64).reshape(-1, 3)
    n = np.asarray(n, dtype=np.float64).reshape(-1, 3)
    length = np.linalg.norm(mean, axis=1)
    out = np.where((length > 1e-12)[:, None], mean / np.maximum(length, 1e-300)[:, None], n)
    return out.astype(np.float32)


def popcount(masks: np.ndarray) -> np.ndarray:
    """(...,) the set bits of masks (..., words) uint32."""
    m = np.ascontiguousarray(masks, dtype="<u4")
    return np.unpackbits(m.view(np.uint8), axis=-1).reshape(m.shape[:-1] + (-1,)).sum(axis=-1)


def combine(total, blocked, union, falloff: str = "linear", count: int = RAYS):
    """Occlusion S·U/B from the analytic sum S, the sum of the masks' ray counts B and the ray
    count of their union U (arrays of one shape); S where no ray is blocked (B = 0). With the step
    falloff, 1 where every ray is blocked: the union is then the whole hemisphere, and the ratio
    would only add the error of the other occluders' ray counts (a receiver inside a closed box
    with more occluders beyond its walls). The GLSL's aov_union."""
    total = np.asarray(total, dtype=np.float64)
    blocked = np.asarray(blocked, dtype=np.float64)
    union = np.asarray(union, dtype=np.float64)
    ratio = union / np.maximum(blocked, 1.0)
    out = np.where(blocked > 0.0, total * ratio, total)
    return np.where(union >= count, 1.0, out) if falloff == "step" else out


def union_occlusion(values: np.ndarray, masks: np.ndarray, falloff: str = "linear") -> float:
    """The union rule at one receiver: values (k,) analytic occlusions, masks (k, words) their ray
    masks (only occluders with a value > 0 take part, as in the GLSL)."""
    live = np.asarray(values) > 0.0
    if not live.any():
        return 0.0
    m = masks[live]
    union = popcount(np.bitwise_or.reduce(m, axis=0)[None])[0]
    return float(combine(values[live].sum(), popcount(m).sum(), union, falloff, 32 * m.shape[1]))


def json_report(stats: dict) -> dict:
    """The union rule's part of a bake's JSON line, from a pass's stats: its rays, how its masks
    were combined ('atomics': image atomics in the camera pass; 'gather': in each receiver's own
    registers, the vertex and texture bakes and camera passes without image atomics), and for the
    camera pass the masks' GPU memory (bands of rows drawn at a time, each within
    camera_pass.UNION_MASK_MAX_BYTES)."""
    out = {"rays": RAYS, "path": stats.get("union_path", "gather")}
    if "union_mask_bytes" in stats:
        out.update(mask_bytes=int(stats["union_mask_bytes"]), bands=int(stats["union_bands"]))
    return out


def glsl_source(count: int = RAYS) -> str:
    """shaders/aov_rays.glsl: the ray set as GLSL constants (xyz direction, w linear length)."""
    dirs, lengths = ray_set(count)
    lines = ["// The receiver's rays in its tangent frame (xyz, cosine-distributed) and their lengths for",
             "// the linear falloff (w): written by aov_addon/core/raymask.py (write_glsl); do not edit.",
             "#ifndef AOV_RAYS_GLSL", "#define AOV_RAYS_GLSL",
             f"#define AOV_MASK_WORDS {count // 32}",
             "// raymask.FRAME_ROTATION (column-major): world directions to the rays' frame",
             "const mat3 AOV_FRAME_ROTATION = mat3(" + ", ".join(repr(float(v)) for v in FRAME_ROTATION.T.ravel()) + ");",
             f"const vec4 AOV_RAYS[{count}] = vec4[{count}]("]
    rows = ["    vec4(" + ", ".join(repr(float(v)) for v in (*d, w)) + ")" for d, w in zip(dirs, lengths)]
    lines.append(",\n".join(rows) + ");")
    lines.append("#endif")
    return "\n".join(lines) + "\n"


def write_glsl(path: Path = GLSL_PATH) -> None:
    Path(path).write_text(glsl_source())


if __name__ == "__main__":
    write_glsl()
