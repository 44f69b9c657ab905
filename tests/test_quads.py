"""Coplanar triangle pairs drawn as one quad prism (core/quads.py, aov_occlusion_quad): which pairs
are made, and the GL quad kernel against the float64 numpy kernel of the two triangles."""
import numpy as np
import pytest

from aov_addon.core import quads
from aov_addon.core.pass_options import PassOptions
from aov_addon.core.prisms import prisms_containing_eye
from aov_addon.core.settings import BakeSettings
from aov_addon.core.soup import CameraParams, TriangleSoup
from aov_addon.core.tolerance import TOL
from geometry import look_at, point_triangle_distance, quad_triangles
from test_gl_pass import numpy_occlusion_sum


def pairs_of(tris, objects=None, two_sided=None):
    n = len(tris)
    return quads.find_pairs(np.asarray(tris, float), np.ones(n, bool),
                            np.zeros(n, np.int32) if objects is None else np.asarray(objects),
                            np.ones(n, bool) if two_sided is None else np.asarray(two_sided))


def random_quads(rng, count, spread=3.0):
    """(count, 4, 3) convex planar quads (corners on an ellipse, counter-clockwise about their
    normal), random size, tilt and place near a floor at z = 0, and their (2 count, 3, 3) triangles
    split along the diagonal 0-2."""
    out = []
    for _ in range(count):
        angles = np.sort(rng.uniform(0, 2 * np.pi, 4))
        while np.diff(np.concatenate([angles, [angles[0] + 2 * np.pi]])).max() > 2.6:
            angles = np.sort(rng.uniform(0, 2 * np.pi, 4))
        radii = rng.uniform(0.2, 1.2, 2)
        local = np.stack([radii[0] * np.cos(angles), radii[1] * np.sin(angles), np.zeros(4)], axis=1)
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = rng.uniform(0, np.pi)
        k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        rot = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k
        centre = np.array([rng.uniform(-spread, spread), rng.uniform(-spread, spread), rng.uniform(0.3, 1.2)])
        out.append(local @ rot.T + centre)
    q = np.array(out)
    tris = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
    return q, tris


def test_triangulated_quads_pair_up_in_quad_order():
    rng = np.random.default_rng(3)
    q, tris = random_quads(rng, 20)
    # a polygon's triangles are consecutive (Blender's loop triangles): interleave the two halves
    soup = np.empty_like(tris)
    soup[0::2], soup[1::2] = tris[:20], tris[20:]
    pairs = pairs_of(soup)
    assert len(pairs) == 20
    corners = quads.quad_corners(soup, pairs)
    # each quad is its input quad, in its orientation (the same cyclic order)
    for i, c in enumerate(corners):
        assert any(np.array_equal(np.roll(q[i], -shift, axis=0), c) for shift in range(4)), (i, c)
    # the second triangle first: the same quad
    swapped = soup.reshape(20, 2, 3, 3)[:, ::-1].reshape(-1, 3, 3)
    assert len(pairs_of(swapped)) == 20
    # only neighbours are tried: triangles of a quad that are apart stay triangles
    assert len(pairs_of(tris)) == 0


def test_pairs_only_where_exact():
    square = quad_triangles((0, 0, 0), 1, 1)                   # (a, b, c), (a, c, d)
    assert len(pairs_of(square)) == 1
    bent = square.copy()
    bent[1, 2, 2] += 1e-3                                       # d lifted off the plane
    assert len(pairs_of(bent)) == 0
    slightly = square.copy()
    slightly[1, 2, 2] += 0.1 * TOL.quad_planarity              # float rounding: still one plane
    assert len(pairs_of(slightly)) == 1
    dart = square.copy()
    dart[1, 2] = [2.0, 3.0, 0.0]                                # a reflex corner at c
    assert len(pairs_of(dart)) == 0
    flipped = np.array([square[0], square[1][[0, 2, 1]]])      # the second wound the other way
    assert len(pairs_of(flipped)) == 0
    assert len(pairs_of(square, objects=[0, 1])) == 0
    assert len(pairs_of(square, two_sided=[True, False])) == 0
    # a third triangle on the diagonal (non-manifold): the quad is still exactly the first two
    fan = np.array([square[0], square[1], [square[0, 2], square[0, 0], [0, 0, 1.0]]])
    fan_pairs = pairs_of(fan)
    assert (fan_pairs.first.tolist(), fan_pairs.second.tolist()) == ([0], [1])


def test_a_strip_pairs_every_other_from_its_start():
    """Four coplanar triangles in a strip (each shares an edge with the next): pairs (0, 1) and
    (2, 3), never one triangle twice."""
    top = np.array([[0.0, 1.0, 0.0], [1.0, 1.0, 0.0], [2.0, 1.0, 0.0]])
    bottom = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    strip = np.array([[bottom[0], bottom[1], top[0]], [top[0], bottom[1], top[1]],
                      [top[1], bottom[1], bottom[2]], [top[1], bottom[2], top[2]]])
    pairs = pairs_of(strip)
    assert sorted(zip(pairs.first.tolist(), pairs.second.tolist())) == [(0, 1), (2, 3)]


def test_quad_box_containing_eye_matches_its_triangles():
    """The quad's box (prism_box.glsl's quad twin) holds both triangles' reach: an eye within δ of
    either triangle is inside it."""
    rng = np.random.default_rng(5)
    q, tris = random_quads(rng, 40)
    reach = 0.5
    near_total = 0
    for i in range(60):    # eyes near a quad's corner (most within reach of a triangle) or anywhere
        eye = q[i % 40, rng.integers(4)] + rng.normal(size=3) * 0.4 if i < 40 else rng.normal(size=3) * 2.0
        near = point_triangle_distance(eye[None], tris)[0] <= reach
        inside = prisms_containing_eye((q - eye)[None].reshape(-1, 4, 3), reach, "PERSP")
        near_quad = near[:40] | near[40:]
        assert not (near_quad & ~inside).any()
        near_total += int(near_quad.sum())
    assert near_total >= 60, near_total      # the check has cases to fail on


@pytest.mark.parametrize("falloff", ["linear", "step"])
def test_gl_quad_kernel_matches_numpy_triangles(renderer, falloff):
    """Random tilted quads over a floor, receiving from each other: the pass with quad prisms
    against the float64 numpy kernel of their triangles, pixel by pixel; the tangent plane cuts
    the quads with 1, 2 and 3 of their corners kept at occluded pixels."""
    rng = np.random.default_rng(11)
    q, tris = random_quads(rng, 24, spread=2.0)
    tris = np.stack([tris[:24], tris[24:]], axis=1).reshape(-1, 3, 3)  # each quad's two together
    floor = quad_triangles((0, 0, 0), 4, 4)
    soup = TriangleSoup.concatenate([TriangleSoup.from_positions(floor, names=["floor"]),
                                     TriangleSoup.from_positions(tris, names=["quads"])])
    cam = CameraParams(look_at((4.0, -5.0, 5.0), (0.0, 0.0, 0.3)), width=40, height=24, clip_start=0.05)
    settings = BakeSettings(1.0, falloff, compensation="none")
    result = renderer.render(soup, cam, settings)
    assert result.stats["quad_prisms"] == 24 + 1  # the quads and the floor
    expected = np.clip(1.0 - numpy_occlusion_sum(result, soup, cam, settings), 0.0, 1.0)
    diff = np.abs(result.accessibility - expected)[result.coverage]
    assert result.coverage.sum() > 400
    assert diff.max() <= TOL.gl_vs_numpy, diff.max()
    assert (expected[result.coverage] < 0.8).sum() > 20

    # which clip cases the occluded pixels exercised: kept corners of each quad they see within δ
    world_from_camera = cam.world_from_camera
    counts = set()
    ys, xs = np.nonzero(result.coverage)
    for y, x in zip(ys, xs):
        p = world_from_camera[:3, :3] @ result.position[y, x] + world_from_camera[:3, 3]
        n = world_from_camera[:3, :3] @ result.normal[y, x]
        for quad in q:
            rel = quad - p
            seen = np.min(np.linalg.norm(rel, axis=1)) < 1.0
            edge_on = abs(np.dot(np.cross(rel[2] - rel[0], rel[3] - rel[1]), rel[0])) < 1e-3
            if seen and not edge_on:
                counts.add(int((rel @ n >= 0).sum()))
    assert {1, 2, 3} <= counts, counts


def test_quads_on_and_off_agree(renderer):
    rng = np.random.default_rng(2)
    _, tris = random_quads(rng, 16, spread=2.0)
    tris = np.stack([tris[:16], tris[16:]], axis=1).reshape(-1, 3, 3)
    floor = quad_triangles((0, 0, 0), 4, 4)
    soup = TriangleSoup.concatenate([TriangleSoup.from_positions(floor, names=["floor"]),
                                     TriangleSoup.from_positions(tris, two_sided=False, names=["quads"])])
    cam = CameraParams(look_at((3.0, -4.0, 3.0), (0.0, 0.0, 0.3)), width=48, height=27, clip_start=0.05)
    settings = BakeSettings(1.0, "linear")
    on = renderer.render(soup, cam, settings)
    off = renderer.render(soup, cam, settings, PassOptions(quad_pairs=False))
    assert on.stats["quad_prisms"] == 17 and off.stats["quad_prisms"] == 0
    assert on.stats["prisms"] == off.stats["prisms"] - 17
    assert (off.accessibility < 0.9).sum() > 20
    assert np.abs(on.accessibility - off.accessibility).max() <= TOL.gl_vs_numpy
