"""Bent normals: the cosine-weighted mean unoccluded direction of each receiver, from the union
rule's ray masks, against float64 (the masks' twin, and an exact half-space case), in the camera
pass (both of its routes) and the gather. No Blender needed."""
import numpy as np
import pytest

import claims
from aov_addon.core import camera as camera_model
from aov_addon.core import kernel, raymask
from aov_addon.core.camera_pass import CameraPassRenderer
from aov_addon.core.gather import GatherRenderer, Occluders
from aov_addon.core.pass_options import PassOptions
from aov_addon.core.settings import BakeSettings
from aov_addon.core.soup import TriangleSoup
from geometry import boxes_camera, boxes_soup, quad_triangles
from test_union import pixel_masks


@pytest.fixture(scope="module")
def renderer(gl_renderer):
    return CameraPassRenderer(gl_renderer.ctx)


def angle_degrees(a, b):
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


def test_open_hemisphere_gives_the_normal_and_a_wall_bends_it_away():
    """No ray blocked: the mean of the cosine-distributed rays is 2/3 of the normal (the
    cosine-weighted mean of cos θ). A receiver at the foot of an infinite wall has the half
    hemisphere away from it open, whose cosine-weighted mean direction is exactly (−2/3, 0, π/3)
    (∫ d cos θ dω over it): the 256 rays' bent normal is within the claimed angle of it."""
    n = np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8]])
    mean = raymask.mean_unblocked(np.zeros((2, raymask.WORDS), np.uint32), n)
    assert np.abs(mean - n * 2.0 / 3.0).max() < 2e-3
    # a wall x = 0+ (the rays with d_x > 0 blocked) at a floor receiver: open rays d_x < 0
    dirs, _ = raymask.ray_set()
    t, b = raymask.tangent_frame(n[:1])
    world = dirs[:, :1] * t + dirs[:, 1:2] * b + dirs[:, 2:3] * n[:1]
    masks = raymask.pack((world[:, 0] > 0.0)[None])
    bent = raymask.bent_normals(raymask.mean_unblocked(masks, n[:1]), n[:1])[0]
    exact = np.array([-2.0 / 3.0, 0.0, np.pi / 3.0])
    exact /= np.linalg.norm(exact)
    assert angle_degrees(bent, exact) < claims.limit("bent.half_space_degrees")
    assert bent[0] < -0.3 and abs(bent[1]) < 0.05


def test_fully_enclosed_receiver_keeps_its_normal():
    n = np.array([[0.0, 0.0, 1.0]])
    full = np.full((1, raymask.WORDS), 0xFFFFFFFF, dtype=np.uint32)
    assert np.array_equal(raymask.bent_normals(raymask.mean_unblocked(full, n), n), n.astype(np.float32))


@pytest.mark.parametrize("falloff", ["linear", "step"])
def test_camera_pass_bent_normals_equal_the_float64_masks(renderer, falloff):
    """Each covered pixel's bent normal from the GL pass's masks (both routes) equals the one from
    the float64 masks of every casting triangle (raymask.polygon_masks), and the routes agree."""
    soup, cam = boxes_soup(), boxes_camera(40, 24)
    settings = BakeSettings(1.0, falloff)
    got = {route: renderer.render(soup, cam, settings, PassOptions(bent=True, union_path=route))
           for route in ("atomics", "gather")}
    result = got["atomics"]
    rot = camera_model.normalized_world_from_camera(cam)[:3, :3]
    ys, xs = np.nonzero(result.coverage)
    want = np.zeros((len(ys), 3))
    for i, (y, x, _occ, masks) in enumerate(pixel_masks(result, soup, cam, settings)):
        union = np.bitwise_or.reduce(masks, axis=0) if len(masks) else np.zeros(raymask.WORDS, np.uint32)
        want[i] = raymask.mean_unblocked(union[None], result.normal[y, x][None].astype(np.float64), rot)[0] @ rot.T
    bent = {route: raymask.bent_normals(r.unblocked[ys, xs], result.normal[ys, xs] @ rot.T)
            for route, r in got.items()}
    truth = raymask.bent_normals(want, result.normal[ys, xs] @ rot.T)
    for route in got:
        err = angle_degrees(bent[route], truth)
        assert np.percentile(err, 99) < claims.limit("bent.twin_p99_degrees"), route
    tilted = angle_degrees(truth, result.normal[ys, xs] @ rot.T) > 5.0
    assert tilted.sum() > 30   # the boxes bend many pixels' normals: the test can tell


def test_gather_bent_normals_match_the_camera_pass(renderer, gl_renderer):
    """Receivers on a floor beside a wall, through the gather: their bent normals point away from
    the wall, and equal the float64 masks' (the same frame as the camera pass's world rays)."""
    floor = quad_triangles((0.0, 0.0, 0.0), 2.0, 2.0)
    wall = quad_triangles((0.0, 0.0, 0.0), 2.0, 1.0)[:, :, [2, 0, 1]] + [0.5, 0.0, 1.0]  # the plane x = 0.5
    soup = TriangleSoup.from_positions(np.concatenate([floor, wall]))
    settings = BakeSettings(1.0, "step")
    occ = Occluders.from_soup(soup, settings)
    xs = np.linspace(-0.8, 0.45, 12)
    pos = np.c_[xs, np.zeros(12), np.zeros(12)]
    nrm = np.tile([0.0, 0.0, 1.0], (12, 1))
    got = GatherRenderer(gl_renderer.ctx).run(pos, nrm, occ, settings, bent=True)
    bent = raymask.bent_normals(got.unblocked, nrm)
    want = np.zeros((12, 3))
    for i in range(12):
        p = (occ.positions - pos[i]) / settings.delta
        nn = np.broadcast_to(nrm[i], (len(p), 3))
        value = kernel.occlusion(p, nn, occ.two_sided, "step", "exact", 4)
        masks = raymask.polygon_masks(p[value > 0], nn[value > 0], "step")
        union = np.bitwise_or.reduce(masks, axis=0) if len(masks) else np.zeros(raymask.WORDS, np.uint32)
        want[i] = raymask.mean_unblocked(union[None], nrm[i:i + 1])[0]
    err = angle_degrees(bent, raymask.bent_normals(want, nrm))
    assert err.max() < claims.limit("bent.twin_p99_degrees")
    assert (bent[-4:, 0] < -0.2).all() and bent[0, 0] > -0.1   # near the wall: tilted away from it
