"""Huge triangles (core/precision.py): a triangle gives the same occlusion whatever lies outside
the δ-ball, however far its corners are (float32 holds the pieces near each receiver)."""
import numpy as np
import pytest

import claims

from aov_addon.core import precision
from aov_addon.core.gather import GatherRenderer, Occluders
from aov_addon.core.settings import BakeSettings
from aov_addon.core.soup import CameraParams, TriangleSoup
from geometry import box_triangles, look_at, quad_triangles

CUBE = box_triangles((0, 0, 0.5), (1, 1, 1))
CAMERA = CameraParams(look_at((3.0, -4.0, 3.0), (0.0, 0.0, 0.3)), width=64, height=36, clip_start=0.05,
                      clip_end=1e5)


def cube_on_floor(half: float) -> TriangleSoup:
    return TriangleSoup.concatenate([
        TriangleSoup.from_positions(quad_triangles((0, 0, 0), half, half), two_sided=True, names=["floor"]),
        TriangleSoup.from_positions(CUBE, two_sided=False, names=["cube"])])


@pytest.mark.parametrize("delta", [1.0, 10.0])
@pytest.mark.parametrize("falloff", ["linear", "step"])
def test_cube_on_a_huge_floor_is_the_cube_on_a_small_one(renderer, delta, falloff):
    """A cube on a 10 km floor, and on a floor 1e7 across, equals the cube on a 20 m floor per pixel
    (camera pass) and per receiver (gather: the vertex and texture targets' path), within
    docs/design.md's limits (measured 6e-6 at δ = 1; 8.8e-5 linear and 6.2e-4 step at δ = 10, where
    the floor's float32 plane is coarser relative to δ's pieces). Before the cut: speckles, the
    contact shadow gone, a mean of 0.12 at 1e7."""
    limits = {(1.0, "linear"): claims.limit("precision.huge_floor.1"),
              (1.0, "step"): claims.limit("precision.huge_floor.1"),
              (10.0, "linear"): claims.limit("precision.huge_floor.10.linear"),
              (10.0, "step"): claims.limit("precision.huge_floor.10.step")}
    settings = BakeSettings(delta, falloff)
    small = renderer.render(cube_on_floor(10.0), CAMERA, settings)
    rng = np.random.default_rng(0)
    floor = np.c_[rng.uniform(-1.5, 1.5, 300), rng.uniform(-1.5, 1.5, 300), np.zeros(300)]
    floor = floor[np.abs(floor[:, :2]).max(axis=1) > 0.52]
    side = np.c_[np.full(50, 0.5), rng.uniform(-0.45, 0.45, 50), rng.uniform(0.02, 0.98, 50)]
    receivers = np.r_[floor, side]
    normals = np.r_[np.tile([0.0, 0.0, 1.0], (len(floor), 1)), np.tile([1.0, 0.0, 0.0], (50, 1))]
    gather = GatherRenderer(renderer.ctx)
    near = gather.run(receivers, normals, Occluders.from_soup(cube_on_floor(10.0), settings), settings).accessibility
    assert (small.accessibility[small.coverage] < 0.9).sum() > 30 and (near < 0.9).sum() > 10
    for half in (5e3, 5e6):
        huge = renderer.render(cube_on_floor(half), CAMERA, settings)
        cover = huge.coverage & small.coverage
        assert cover.sum() > 0.9 * small.coverage.sum()
        assert np.abs(huge.accessibility - small.accessibility)[cover].max() <= limits[(delta, falloff)]
        far = gather.run(receivers, normals, Occluders.from_soup(cube_on_floor(half), settings), settings)
        assert np.abs(far.accessibility - near).max() <= limits[(delta, falloff)]


@pytest.mark.parametrize("size", [1e4, 1e5, 1e7])
def test_a_huge_plane_alone_occludes_nothing(renderer, size):
    """One triangle 1e4 to 1e7 across, seen from 2 units above it: a flat plane occludes none of
    its own points (before: banding, a mean of 0.40)."""
    tri = np.array([[[-size, -size, 0.0], [size, -size, 0.0], [0.0, size, 0.0]]])
    soup = TriangleSoup.from_positions(tri, two_sided=True)
    cam = CameraParams(look_at((0.3, -2.0, 2.0), (0.0, 1.0, 0.0)), width=48, height=27, clip_start=0.05,
                       clip_end=1e8)
    for falloff in ("linear", "step"):
        res = renderer.render(soup, cam, BakeSettings(1.0, falloff))
        assert res.coverage.sum() > 0.3 * res.coverage.size
        assert res.accessibility[res.coverage].min() >= 1.0 - 1e-3


def around(point):
    """Receivers around one point, none of them away."""
    point = np.asarray(point, dtype=np.float64)
    return lambda centres, radii: (np.linalg.norm(centres - point, axis=1) - radii, np.zeros(len(centres), bool))


def test_pieces_tile_their_triangle_and_shrink_with_distance():
    """The cut keeps each triangle exactly (the pieces' areas add up, winding kept), pieces near
    the reference point are at most SIZE·δ across, farther ones at most SLOPE·distance."""
    tri = np.array([[[-1e5, -1e5, 0.0], [1e5, -1e5, 0.0], [0.0, 1e5, 0.0]],
                    [[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0]]])   # the second needs no cut
    pieces, parent, bary = precision.split_far_triangles(tri, 1.0, around((5.0, 3.0, 1.0)))
    assert set(parent.tolist()) == {0}
    area = 0.5 * np.linalg.norm(np.cross(pieces[:, 1] - pieces[:, 0], pieces[:, 2] - pieces[:, 0]), axis=1)
    whole = 0.5 * np.linalg.norm(np.cross(tri[0, 1] - tri[0, 0], tri[0, 2] - tri[0, 0]))
    assert abs(area.sum() - whole) <= 1e-9 * whole
    normal = np.cross(pieces[:, 1] - pieces[:, 0], pieces[:, 2] - pieces[:, 0])[:, 2]
    assert (normal > 0).all()
    assert np.allclose(np.einsum("kij,jx->kix", bary, tri[0]), pieces)
    centre = pieces.mean(axis=1)
    longest = np.max(np.linalg.norm(pieces - np.roll(pieces, 1, axis=1), axis=2), axis=1)
    dist = np.linalg.norm(centre - [5.0, 3.0, 1.0], axis=1)
    assert longest[dist < 100].max() <= precision.SIZE
    assert (longest <= np.maximum(precision.SIZE, precision.SLOPE * dist) + 1e-6 * dist).all()
    assert len(pieces) < 250_000   # all around the point (no frustum): SLOPE keeps the far field coarse
    soup = TriangleSoup.from_positions(tri, two_sided=True)
    cut = precision.cut_soup(soup, 1.0, around((5.0, 3.0, 1.0)))
    assert len(cut) == len(pieces) + 1 and np.array_equal(cut.positions[0], tri[1])
    assert precision.cut_soup(soup, 1e7, around((0.0, 0.0, 0.0))) is soup


DELTAS = [1e-6, 1e-3, 1.0, 1e3, 1e6, 1e9, 1e12, 1e30]


@pytest.mark.parametrize("falloff", ["step", "linear"])
def test_any_delta_matches_the_float64_kernel(renderer, falloff):
    """δ from 1e-6 to 1e12 scene units: the camera pass equals the float64 kernel at that δ within
    1e-4 (the plain sum, every casting triangle, no culling), and for δ far beyond the scene step
    reaches its limit (every occluder in the hemisphere counts), 1e30 too, without a warning.
    Before: the mean went 0.85 → 0.96 → 1.0 (no occlusion at all) from δ = 1e3 to 1e6, and 1e30
    overflowed."""
    import warnings

    from geometry import boxes_camera, boxes_soup
    from test_gl_pass import numpy_occlusion_sum
    soup, cam = boxes_soup(), boxes_camera(24, 14)
    means = []
    for delta in DELTAS:
        settings = BakeSettings(delta, falloff, compensation="none")
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            result = renderer.render(soup, cam, settings)
        if delta <= 1e12:   # beyond, float64's own products of δ-units underflow: the limit
            want = np.clip(1.0 - numpy_occlusion_sum(result, soup, cam, settings), 0.0, 1.0)
            diff = np.abs(result.accessibility - want)[result.coverage]
            assert diff.max() <= claims.limit("precision.any_delta"), (delta, diff.max())
        means.append(float(result.accessibility[result.coverage].mean()))
    assert means[0] > 0.999 and means[2] < 0.97           # tiny δ: nothing within reach
    assert max(means[4:]) - min(means[4:]) <= 1e-4        # the limit, from δ = 1e6 on
    assert means[-1] < 0.9                                # ... and real occlusion in it


@pytest.mark.parametrize("falloff", ["step", "linear"])
def test_any_delta_in_the_gather(renderer, falloff):
    """The gather (vertex and texture bakes) for δ from 1e-6 to 1e30: the float64 kernel's sum at
    that δ within 1e-4 up to 1e12, and the step limit beyond the scene (before: the texture target
    went to 0)."""
    from aov_addon.core import kernel
    from geometry import boxes_soup
    soup = boxes_soup()
    rng = np.random.default_rng(4)
    pos = np.c_[rng.uniform(-3.5, 3.5, 80), rng.uniform(-3.5, 3.5, 80), np.zeros(80)]
    pos = pos[np.abs(pos[:, :2]).max(axis=1) > 0.6]
    nrm = np.tile([0.0, 0.0, 1.0], (len(pos), 1))
    gather = GatherRenderer(renderer.ctx)
    results = []
    for delta in DELTAS:
        settings = BakeSettings(delta, falloff, compensation="none")
        occ = Occluders.from_soup(soup, settings)
        got = gather.run(pos, nrm, occ, settings, inside_test=False).accessibility
        if delta <= 1e12:
            want = np.array([1.0 - min(1.0, kernel.occlusion((occ.positions - x) / delta, np.broadcast_to(n, (len(occ), 3)),
                                                             occ.two_sided, falloff).sum()) for x, n in zip(pos, nrm)])
            assert np.abs(got - want).max() <= claims.limit("precision.any_delta"), delta
        results.append(got)
    assert results[0].min() > 0.999 and results[-1].max() < 0.999
    assert np.abs(results[-1] - results[4]).max() <= 1e-4


def eave_over_wall() -> TriangleSoup:
    """A wall (x = 0, facing +x, 20 wide, 10 high) and an eave from its top edge out and down to
    x = 2, z = −4.5, one mesh of two-sided quads: the eave hides the wall's upper part, closer to the
    camera than the wall by less than a depth step of a 0.01 clip_start seen from 1,000 away."""
    wall = np.array([[[0, -10, -10], [0, 10, -10], [0, 10, 0]], [[0, -10, -10], [0, 10, 0], [0, -10, 0]]], float)
    eave = np.array([[[0, -10, 0], [0, 10, 0], [2, 10, -4.5]], [[0, -10, 0], [2, 10, -4.5], [2, -10, -4.5]]],
                    float)
    return TriangleSoup.from_positions(np.concatenate([wall, eave]), two_sided=True, names=["house"])


@pytest.mark.parametrize("projection", ["PERSP", "ORTHO"])
def test_the_gbuffer_sees_the_nearer_of_two_surfaces_a_hair_apart(renderer, projection):
    """Seen from 1,000 away with clip_start 0.01 and clip_end 1e8, a depth buffer over the camera's
    clip range cannot tell the eave from the wall behind it near their edge (a step of 6 units
    there, perspective or orthographic), and the G-buffer showed the wall under the eave at half
    of its pixels, fully occluded by it (as on the Tudor house, bench/untuned.md). The pass's
    depth range is the drawn geometry's: no receiver lies behind the eave along its view ray
    (float64 ray–triangle tests)."""
    soup = eave_over_wall()
    eye = np.array([1000.0, -300.0, 300.0])
    world = look_at(eye, (0.0, 0.0, -3.0))
    cam = CameraParams(world, projection, lens=1500.0, ortho_scale=24.0, width=96, height=64,
                       clip_start=0.01, clip_end=1e8)
    result = renderer.render(soup, cam, BakeSettings(1.0, "step"))
    covered = result.coverage.astype(bool)
    rot, origin = world[:3, :3], world[:3, 3]
    points = result.position[covered].astype(np.float64) @ rot.T + origin      # world
    on_wall = np.abs(points[:, 0]) < 1e-2
    assert on_wall.sum() > 100 and (~on_wall).sum() > 100
    # the view ray of each wall receiver, from the eye (orthographic: from the camera's plane)
    forward = -rot[:, 2]
    starts = (np.broadcast_to(eye, points.shape) if projection == "PERSP"
              else points - np.outer((points - eye) @ forward, forward))[on_wall]
    ends = points[on_wall]
    hidden = np.zeros(len(ends), bool)
    for tri in soup.positions[2:].astype(np.float64):                        # the eave
        a, e1, e2 = tri[0], tri[1] - tri[0], tri[2] - tri[0]
        d = ends - starts
        pv = np.cross(d, e2)
        det = pv @ e1
        tv = starts - a
        u = np.einsum("ij,ij->i", tv, pv) / det
        qv = np.cross(tv, e1)
        v = np.einsum("ij,ij->i", d, qv) / det
        t = (qv @ e2) / det
        hidden |= (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0) & (t < 1 - 1e-6)
    assert hidden.sum() == 0, f"{hidden.sum()} of {len(ends)} wall pixels lie behind the eave"


@pytest.mark.parametrize("projection", ["PERSP", "ORTHO"])
def test_visible_near_is_the_nearest_point_inside_the_frustum(projection):
    """view.visible_near against a dense sampling of each triangle (the corners, 60 × 60 barycentric
    points): never above the sampled minimum inside the frustum's side and near planes, and within
    the sampling's spacing of it; triangles reaching behind the eye and across the whole view
    included, and one wholly outside counts nothing."""
    from aov_addon.core import camera as camera_model
    from aov_addon.core.view import visible_near
    cam = CameraParams(look_at((0.0, -10.0, 3.0), (0.0, 0.0, 0.0)), projection, ortho_scale=6.0,
                       width=64, height=36, clip_start=0.5, clip_end=100.0)
    planes = camera_model.frustum_planes(cam)
    world_to_cam = np.linalg.inv(cam.world_from_camera)
    rng = np.random.default_rng(5)
    g = np.linspace(0.0, 1.0, 61)
    u, v = np.meshgrid(g, g)
    keep = u + v <= 1.0
    bary = np.stack([1 - u[keep] - v[keep], u[keep], v[keep]], axis=1)
    cases = [quad_triangles((0, 0, 0), 50, 50)[:1],                  # a floor under and behind the eye
             rng.uniform(-6, 6, (40, 3, 3)),
             np.array([[[100.0, 0, 0], [101, 0, 0], [100, 1, 0]]])]   # outside the view
    for world in cases:
        p = np.einsum("ij,kvj->kvi", world_to_cam[:3, :3], world) + world_to_cam[:3, 3]
        got = visible_near(p, planes)
        points = np.einsum("sv,kvi->ksi", bary, p).reshape(-1, 3)
        inside = ((points @ planes[:5, :3].T + planes[:5, 3]) >= 0).all(axis=1)
        if not inside.any():
            assert got == np.inf
            continue
        sampled = float((-points[inside][:, 2]).min())
        spacing = float(np.max(np.linalg.norm(p - p[:, [1, 2, 0]], axis=2))) / 60
        assert got <= sampled + 1e-9 and got >= sampled - spacing, (got, sampled, spacing)
