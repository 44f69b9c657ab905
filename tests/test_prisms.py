"""The prisms' boxes (shaders/prism_box.glsl) hold every receiver their occluder occludes: the
float64 kernel is 0 at every point outside the box, for triangles, convex quads and levels of
detail's shells, from slivers and 1e-5 δ specks to triangles 1e4 δ across, one- and two-sided."""
import numpy as np
import pytest

from aov_addon.core import kernel
from aov_addon.core.prisms import BOX_INDICES, BOX_STRIP, box_frames, prism_reach, strip_triangles
from aov_addon.core.settings import BakeSettings
from aov_addon.core.tolerance import TOL


def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def in_boxes(x, p, reach, two_sided):
    """(k,) bool: receiver x (k, 3) inside its polygon's box; (k,) the distance to the box's
    nearest face over the box's reach (negative outside)."""
    a, axes, lo, hi = box_frames(p, reach, two_sided)
    coords = np.einsum("kij,kj->ki", axes, x - a)
    margin = np.minimum(coords - lo, hi - coords).min(axis=1)
    return margin >= 0.0, margin / reach


def cases(rng, k):
    """(triangles (k, 3, 3), two_sided (k,)) in units of δ: random, specks, slivers and huge."""
    kind = rng.integers(0, 4, k)
    scale = np.select([kind == 1, kind == 3], [10.0 ** rng.uniform(-5, -2, k), 10.0 ** rng.uniform(2, 4, k)],
                      10.0 ** rng.uniform(-1.5, 0.5, k))
    tri = rng.normal(size=(k, 3, 3)) * scale[:, None, None]
    s = kind == 2                               # slivers: the third corner a hair off the first edge
    t = rng.uniform(0, 1, (s.sum(), 1))
    tri[s, 2] = tri[s, 0] + t * (tri[s, 1] - tri[s, 0]) + rng.normal(size=(s.sum(), 3)) * 1e-6 * scale[s, None]
    return tri, rng.uniform(size=k) < 0.5


def receivers_near(rng, p, reach):
    """(x (k, 3), n (k, 3)): a point of each polygon moved by about its reach, half of them to just
    behind its plane (where a one-sided box ends), with normals that mostly face it."""
    k, c = p.shape[:2]
    weights = rng.dirichlet(np.ones(c), k)
    on = np.einsum("kc,kci->ki", weights, p)
    m = unit(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]))
    out = unit(rng.normal(size=(k, 3))) * (reach * rng.uniform(0.0, 1.3, k))[:, None]
    behind = rng.uniform(size=k) < 0.5
    height = reach * 10.0 ** rng.uniform(-6, -1, k)
    x = np.where(behind[:, None], on - m * height[:, None] + out * 0.3, on + out)
    n = unit(unit(on - x + 1e-12) + rng.normal(size=(k, 3)) * 0.8)
    return x, n


def occlusion(p, x, n, two_sided, falloff, radius=1.0):
    """The float64 kernel of polygons p (k, c, 3) at receivers x (quads: the sum of their two
    triangles, which the quad kernel equals)."""
    rel = p - x[:, None]
    coplanar = kernel.coplanar_threshold(np.linalg.norm(x, axis=1), 1.0)
    tris = [rel[:, [0, 1, 2]]] + ([rel[:, [0, 2, 3]]] if p.shape[1] == 4 else [])
    return sum(kernel.occlusion(t, n, two_sided, falloff, "exact", kernel.DEFAULT_NODES, coplanar, radius)
               for t in tris)


@pytest.mark.parametrize("falloff", ["step", "linear"])
@pytest.mark.parametrize("corners", [3, 4])
def test_boxes_hold_every_receiver_their_polygon_occludes(falloff, corners):
    """20,000 receivers around random polygons and just behind one-sided ones: the kernel is 0
    wherever the receiver is outside the box (reach δ(1 + TOL.prism_margin), the camera pass's),
    and the cases reach the box's faces (some occluded receivers lie within 2 % of its reach of a
    face), so the test can tell a box that cuts."""
    rng = np.random.default_rng(40 + corners)
    tri, two = cases(rng, 20_000)
    p = tri if corners == 3 else np.concatenate([tri, (tri[:, 0] + tri[:, 2] - tri[:, 1])[:, None]], axis=1)
    reach = prism_reach(BakeSettings(1.0, falloff))
    x, n = receivers_near(rng, p, reach)
    inside, margin = in_boxes(x, p, reach, two)
    occ = occlusion(p, x, n, two, falloff)
    assert np.isfinite(occ).all()
    assert occ[~inside].max(initial=0.0) == 0.0, np.argwhere(~inside & (occ > 0))[:5].ravel()
    assert (~inside).sum() > 2_000 and (occ > 0).sum() > 5_000
    assert ((occ > 0) & (margin < 0.02)).sum() > 100


@pytest.mark.parametrize("falloff", ["step", "linear"])
def test_boxes_of_a_shell_reach_its_outer_radius(falloff):
    """A level of detail's prism reaches its shell's outer radius r·δ (prism.vert: reach times
    shell.y): its kernel, clipped to r, is 0 outside that box."""
    rng = np.random.default_rng(44)
    tri, two = cases(rng, 12_000)
    radius = rng.choice([0.0625, 0.125, 0.25, 0.5], len(tri))
    reach = prism_reach(BakeSettings(1.0, falloff)) * radius
    x, n = receivers_near(rng, tri, reach)
    inside, margin = in_boxes(x, tri, reach, two)
    occ = np.zeros(len(tri))
    for r in np.unique(radius):
        at = radius == r
        occ[at] = occlusion(tri[at], x[at], n[at], two[at], falloff, float(r))
    assert occ[~inside].max(initial=0.0) == 0.0, np.argwhere(~inside & (occ > 0))[:5].ravel()
    assert (occ > 0).sum() > 2_000 and ((occ > 0) & (margin < 0.02)).sum() > 50


def test_seen_through_picks_the_side_with_more_receivers_rejected():
    """prisms_seen_through: a small triangle floating in front of a far wall (its receivers
    behind its box) takes exit faces; behind a nearer wall (receivers in front) or lying on the
    wall (receivers inside its box) it keeps its entry faces; a box reaching behind the eye too."""
    from aov_addon.core.prisms import Prisms, box_corners, prisms_seen_through
    H, W = 60, 80
    f = 1.0 / np.tan(np.radians(30))
    projection = np.array([[f * H / W, 0, 0, 0], [0, f, 0, 0], [0, 0, -1.0, -0.2], [0, 0, -1, 0]])

    def wall_at(z):
        pos = np.zeros((H, W, 4), np.float32)
        pos[..., 2], pos[..., 3] = -z, 1.0
        return pos

    tri = np.array([[-0.1, -0.1, -5.0], [0.1, -0.1, -5.0], [0.0, 0.1, -5.0]])
    near_eye = tri + np.array([0.0, 0.0, 4.8])            # its box reaches behind the eye
    positions = np.stack([tri, near_eye])[:, [0, 1, 2, 2]].astype(np.float32)
    prisms = Prisms(positions, np.ones(2, bool), np.zeros(2, np.int64), np.zeros(2, bool), np.zeros(2, bool), [])
    reach, two = np.full(2, 0.3), np.ones(2, bool)
    corners = box_corners(positions[:, :3], reach, two)
    assert np.allclose(np.sort(-corners[0, :, 2])[[0, -1]], [4.7, 5.3], atol=1e-3)
    assert (-corners[1, :, 2]).min() < 0.0
    assert list(prisms_seen_through(prisms, reach, two, projection, wall_at(20.0))) == [True, False]
    assert list(prisms_seen_through(prisms, reach, two, projection, wall_at(2.0))) == [False, False]
    assert list(prisms_seen_through(prisms, reach, two, projection, wall_at(5.0))) == [False, False]
    nothing = np.zeros((H, W, 4), np.float32)            # no receiver: every point is behind
    assert list(prisms_seen_through(prisms, reach, two, projection, nothing)) == [True, False]


def test_box_strip_draws_the_triangle_lists_faces_wound_the_same_way():
    """The strip's 12 triangles (GL swaps the first two corners of every odd one) cover each face of
    BOX_INDICES' box once, wound outward as there, so the face culling keeps the same faces."""
    corner = np.array([[(i >> bit) & 1 for bit in range(3)] for i in range(8)], dtype=float)

    def faces(triangles):
        """{(outward axis, side): set of corners} and each triangle's (axis, side) in order."""
        out = []
        for t in triangles:
            a, b, c = corner[list(t)]
            normal = np.cross(b - a, c - a)
            axis = int(np.argmax(np.abs(normal)))
            assert np.count_nonzero(normal) == 1            # a half of one face, not a cut
            out.append(((axis, bool(normal[axis] > 0)), frozenset(int(i) for i in t)))
        return out

    listed = faces(BOX_INDICES.reshape(-1, 3))
    strip = [tuple(BOX_STRIP[i:i + 3]) if i % 2 == 0 else (BOX_STRIP[i + 1], BOX_STRIP[i], BOX_STRIP[i + 2])
             for i in range(len(BOX_STRIP) - 2)]
    assert strip_triangles(BOX_STRIP).tolist() == [list(t) for t in strip]   # what the gpu module draws
    stripped = faces(strip)
    assert len(stripped) == len(listed) == 12
    for drawn in (listed, stripped):
        by_face = {}
        for face, ids in drawn:
            by_face.setdefault(face, []).append(ids)
        assert len(by_face) == 6 and all(len(v) == 2 and len(v[0] | v[1]) == 4 for v in by_face.values())
        # the outward side of a face is the side its corners lie on
        for (axis, positive), halves in by_face.items():
            assert {int(corner[i][axis]) for i in halves[0] | halves[1]} == {int(positive)}
    assert {face for face, _ in stripped} == {face for face, _ in listed}
