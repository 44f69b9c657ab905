"""The prisms' boxes (shaders/prism_box.glsl) hold every receiver their occluder occludes: the
float64 kernel is 0 at every point outside the box, for triangles, convex quads and levels of
detail's shells, from slivers and 1e-5 δ specks to triangles 1e4 δ across, one- and two-sided."""
import numpy as np
import pytest

from aov_addon.core import kernel
from aov_addon.core.prisms import prism_reach
from aov_addon.core.settings import BakeSettings
from aov_addon.core.tolerance import TOL


def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def box_frames(p, reach, two_sided):
    """prism_box.glsl's box of each polygon p (k, c, 3) (c = 3: aov_prism_corner, 4:
    aov_prism_corner_quad) in float64, without rounding slack: (corner a (k, 3), axes (k, 3, 3)
    rows e, w, m, lower and upper extents (k, 3) along them from a)."""
    sides = np.roll(p, -1, axis=1) - p                       # a→b, b→c, … in the shader's order
    lengths2 = np.einsum("kcj,kcj->kc", sides, sides)
    e = unit(sides[np.arange(len(p)), np.argmax(lengths2, axis=1)])  # the first longest side
    if p.shape[1] == 4:
        m = unit(np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 1]))
    else:
        m = unit(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]))
    w = np.cross(m, e)
    grow = reach + TOL.prism_margin_size * np.sqrt(lengths2.max(axis=1))
    rel = p - p[:, :1]
    flat = np.stack([np.einsum("kcj,kj->kc", rel, e), np.einsum("kcj,kj->kc", rel, w)], axis=2)
    back = np.where(two_sided, grow, (grow - reach) + TOL.prism_margin * reach)
    lo = np.concatenate([np.minimum(flat.min(axis=1), 0.0) - grow[:, None], -back[:, None]], axis=1)
    hi = np.concatenate([np.maximum(flat.max(axis=1), 0.0) + grow[:, None], grow[:, None]], axis=1)
    return p[:, 0], np.stack([e, w, m], axis=1), lo, hi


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
