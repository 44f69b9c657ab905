"""UV texture bakes: the texel G-buffer against its numpy emulation, the bake of a flat quad against
the camera pass over it, margins, seams, overlaps, without Blender (the Blender layer, the command
line and Cycles: test_texture_bake_blender.py)."""
import numpy as np
import pytest

from aov_addon.core.bake_targets import ReceiverMesh, texture_bake_steps
from aov_addon.core.dilate import extend
from aov_addon.core.gather import GatherRenderer, Occluders, gather_numpy
from aov_addon.core.settings import BakeSettings, SettingsError
from aov_addon.core.soup import CameraParams, TriangleSoup
from aov_addon.core.steps import drive
from aov_addon.core.tolerance import TOL
from aov_addon.core.uv_raster import UVRasterizer, interpolate, rasterize_numpy
from geometry import box_triangles, boxes_soup, look_at

@pytest.fixture(scope="module")
def gather(gl_renderer):
    return GatherRenderer(gl_renderer.ctx)


@pytest.fixture(scope="module")
def raster(gl_renderer):
    return UVRasterizer(gl_renderer.ctx)


def tris_mesh(name, tris3d, uv, normals=None, object_index=0):
    """A ReceiverMesh whose loop triangles are tris3d (t, 3, 3) with per-corner uv (t, 3, 2); it is
    object ``object_index`` of the test's soup (the floor of boxes_soup, or the soup itself)."""
    t = len(tris3d)
    verts = np.asarray(tris3d, dtype=np.float64).reshape(-1, 3)
    if normals is None:
        n = np.cross(tris3d[:, 1] - tris3d[:, 0], tris3d[:, 2] - tris3d[:, 0])
        n /= np.linalg.norm(n, axis=1)[:, None]
        normals = np.repeat(n, 3, axis=0)
    return ReceiverMesh(name, verts, np.arange(3 * t), normals, np.arange(3 * t).reshape(t, 3),
                        np.asarray(uv, dtype=np.float32).reshape(-1, 2), object_index=object_index)


def floor_mesh(half=4.0, uv_of=None):
    a, b, c, d = [(-half, -half, 0), (half, -half, 0), (half, half, 0), (-half, half, 0)]
    tris = np.array([[a, b, c], [a, c, d]], dtype=np.float64)
    uv = (tris[:, :, :2] + half) / (2 * half) if uv_of is None else uv_of(tris)
    return tris_mesh("floor", tris, uv)


def assemble(tiles, shape):
    tri = np.full(shape, -1)
    bary = np.zeros(shape + (3,))
    count = np.zeros(shape, dtype=int)
    for t in tiles:
        h, w = t.triangle.shape
        tri[t.y0:t.y0 + h, t.x0:t.x0 + w] = t.triangle
        bary[t.y0:t.y0 + h, t.x0:t.x0 + w] = t.barycentric
        count[t.y0:t.y0 + h, t.x0:t.x0 + w] = t.count
    return tri, bary, count


def test_uv_gbuffer_matches_numpy(raster, gl_renderer):
    rng = np.random.default_rng(4)
    uv = rng.uniform(0.05, 0.95, (6, 3, 2))
    samples = 37                                   # odd: centres avoid the triangles' corners
    tri, bary, count = assemble(list(raster.tiles(uv, samples, tile=16)), (samples, samples))
    ref = rasterize_numpy(uv, samples)
    # compare away from edges, where GL's tie rule and the emulation may differ
    ys, xs = np.mgrid[0:samples, 0:samples]
    centres = np.stack([(xs + 0.5) / samples, (ys + 0.5) / samples], axis=-1)
    near_edge = np.zeros((samples, samples), bool)
    for a, b, c in uv:
        for p, q in ((a, b), (b, c), (c, a)):
            d = q - p
            t = np.clip(((centres - p) @ d) / (d @ d), 0, 1)
            near_edge |= np.linalg.norm(centres - (p + t[..., None] * d), axis=-1) < 1e-4
    far = ~near_edge
    assert (ref.triangle >= 0).sum() > 200 and (ref.count > 1).sum() > 10
    assert np.array_equal(tri[far], ref.triangle[far])
    assert np.array_equal(count[far], ref.count[far])
    covered = far & (ref.triangle >= 0)
    assert np.abs(bary[covered] - ref.barycentric[covered]).max() <= 1e-5


def test_shared_edges_and_seams_cover_each_centre_once(raster):
    """A quad split on its diagonal, with texel centres exactly on the diagonal: each centre is
    covered by exactly one of the two triangles (no gap, no double count)."""
    uv = np.array([[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]], [[0.0, 0.0], [1.0, 1.0], [0.0, 1.0]]])
    (tile,) = raster.tiles(uv, 16)
    assert (tile.triangle >= 0).all() and (tile.count == 1).all()
    diagonal = np.arange(16)
    assert set(tile.triangle[diagonal, diagonal]) <= {0, 1}


@pytest.mark.parametrize("falloff", ["linear", "step"])
def test_flat_quad_texture_equals_camera_pass(renderer, gather, raster, falloff):
    """An orthographic camera straight above the floor, one pixel per texel: wherever it sees the
    floor, the texel bake and the camera pass have the same receivers."""
    soup = boxes_soup()
    settings = BakeSettings(1.0, falloff)
    n = 36      # texel centres avoid the crates' footprint edges (where "inside" is a tie)
    cam = CameraParams(look_at((0.0, 0.0, 10.0), (0.0, 0.0, 0.0), up=(0, 1, 0)), projection="ORTHO",
                       ortho_scale=8.0, width=n, height=n, clip_start=0.1, clip_end=50.0)
    camera = renderer.render(soup, cam, settings)
    tex = drive(texture_bake_steps(gather, raster, floor_mesh(), Occluders.from_soup(soup, settings),
                                 settings, n, margin=0))
    assert tex.coverage.all()
    seen = camera.coverage & (np.abs(camera.normal[..., 2] - 1.0) < 1e-6)
    world_z = 10.0 + camera.position[..., 2]                # camera 10 above, looking down −z
    seen &= np.abs(world_z) < 1e-4
    flat = tex.rgba()[..., 0]                                 # rows top to bottom, as the camera
    assert seen.sum() > 0.8 * n * n and (camera.accessibility[seen] < 0.95).sum() > 40
    assert np.abs(flat[seen] - camera.accessibility[seen]).max() <= TOL.gather_vs_camera


def test_supersampling_is_the_mean_of_the_samples(gather, raster):
    soup = boxes_soup()
    settings = BakeSettings(1.0, "linear")
    occ = Occluders.from_soup(soup, settings)
    mesh = floor_mesh()
    n, s = 8, 3
    tex = drive(texture_bake_steps(gather, raster, mesh, occ, settings, n, supersample=s, margin=0))
    (tile,) = raster.tiles(mesh.uv[mesh.triangles], n * s)
    ys, xs, pos, nrm = interpolate(tile, mesh.triangle_positions(), mesh.triangle_normals())
    ref = gather_numpy(pos, nrm, occ, settings, receiver_object=np.zeros(len(pos), int))
    want = np.zeros(n * n)
    np.add.at(want, (ys // s) * n + xs // s, ref / (s * s))
    assert np.abs(tex.accessibility.ravel() - want).max() <= TOL.gl_vs_numpy


def test_margin_extends_islands_and_never_touches_covered_texels():
    rng = np.random.default_rng(1)
    values = rng.uniform(0.2, 0.8, (20, 20))
    covered = np.zeros((20, 20), bool)
    covered[5:9, 6:12] = True
    out, filled = extend(values, covered, 3)
    assert np.array_equal(out[covered], values[covered].astype(np.float32))
    # exactly the texels within 3 (chessboard distance) of the island are filled
    ys, xs = np.mgrid[0:20, 0:20]
    dist = np.maximum(np.maximum(5 - ys, ys - 8).clip(0), np.maximum(6 - xs, xs - 11).clip(0))
    assert np.array_equal(filled, dist <= 3)
    margin = filled & ~covered
    lo, hi = values[covered].min(), values[covered].max()
    assert (out[margin] >= lo - 1e-6).all() and (out[margin] <= hi + 1e-6).all()
    assert (out[~filled] == 1.0).all()
    # the texel right next to an edge texel is that edge's mean (edge neighbours weigh 2, corners 1)
    assert np.isclose(out[4, 8], (2 * values[5, 8] + values[5, 7] + values[5, 9]) / 4, atol=1e-6)


def test_texture_margin_and_alpha(gather, raster):
    soup = boxes_soup()
    settings = BakeSettings(1.0, "step")
    occ = Occluders.from_soup(soup, settings)
    mesh = floor_mesh(uv_of=lambda t: 0.25 + 0.5 * (t[:, :, :2] + 4.0) / 8.0)   # island in the middle
    tex = drive(texture_bake_steps(gather, raster, mesh, occ, settings, 32, margin=4))
    plain = drive(texture_bake_steps(gather, raster, mesh, occ, settings, 32, margin=0))
    assert tex.coverage.sum() == 16 * 16 and np.array_equal(tex.coverage, plain.coverage)
    assert np.array_equal(tex.accessibility[tex.coverage], plain.accessibility[plain.coverage])
    assert tex.filled.sum() == 24 * 24 and (tex.accessibility[~tex.filled] == 1.0).all()
    rgba = tex.rgba()
    assert set(np.unique(rgba[..., 3])) == {0.0, 1.0} and rgba[..., 3].sum() == 256


def test_uv_seam_values_agree_across_islands(gather, raster):
    """The floor cut at x = 0 into two UV islands, the right one rotated by 180°: texels on the two
    sides of the seam sample points a texel apart and agree to within the field's variation."""
    soup = boxes_soup()
    settings = BakeSettings(1.0, "linear")
    occ = Occluders.from_soup(soup, settings)
    left = np.array([[(-4, -4, 0), (0, -4, 0), (0, 4, 0)], [(-4, -4, 0), (0, 4, 0), (-4, 4, 0)]], float)
    right = left + [4, 0, 0]
    tris = np.concatenate([left, right])
    uv_left = np.stack([(left[:, :, 0] + 4) / 8 * 0.9 + 0.02, (left[:, :, 1] + 4) / 8 * 0.9 + 0.05], -1)
    # right island: x ∈ [0, 4] → u ∈ [0.98, 0.53] (mirrored, so the seam x = 0 sits at u = 0.98)
    uv_right = np.stack([0.98 - right[:, :, 0] / 8 * 0.9, (right[:, :, 1] + 4) / 8 * 0.9 + 0.05], -1)
    mesh = tris_mesh("floor", tris, np.concatenate([uv_left, uv_right]))
    n = 64
    tex = drive(texture_bake_steps(gather, raster, mesh, occ, settings, n, margin=2))
    acc = tex.accessibility
    cov = tex.coverage
    # the seam's texel columns on either island
    col_left = max(c for c in range(n) if cov[:, c].any() and (c + 0.5) / n < 0.5)
    col_right = max(c for c in range(n) if cov[:, c].any())
    rows = np.nonzero(cov[:, col_left] & cov[:, col_right])[0]
    assert len(rows) > 40
    diff = np.abs(acc[rows, col_left] - acc[rows, col_right])
    assert diff.max() < 0.05 and (acc[rows, col_left] < 0.95).any()   # the seam crosses box0's shadow
    assert not tex.warnings


def test_overlapping_and_zero_area_uvs_warn(gather, raster):
    soup = boxes_soup()
    settings = BakeSettings(1.0, "step")
    occ = Occluders.from_soup(soup, settings)
    mesh = floor_mesh(uv_of=lambda t: np.tile([[0.1, 0.1], [0.9, 0.1], [0.9, 0.9]], (2, 1, 1)))
    tex = drive(texture_bake_steps(gather, raster, mesh, occ, settings, 16, margin=0))
    assert any("overlapping" in w for w in tex.warnings)
    flat = floor_mesh(uv_of=lambda t: np.array([[[0.1, 0.1], [0.9, 0.1], [0.9, 0.9]],
                                                [[0.1, 0.1], [0.5, 0.5], [0.9, 0.9]]]))
    tex = drive(texture_bake_steps(gather, raster, flat, occ, settings, 16, margin=0))
    assert any("no area" in w for w in tex.warnings) and not any("overlapping" in w for w in tex.warnings)
    with pytest.raises(SettingsError, match="no UV map"):
        drive(texture_bake_steps(gather, raster, ReceiverMesh("bare", mesh.vertex_positions, mesh.corner_vertex,
                                                            mesh.corner_normals, mesh.triangles),
                               occ, settings, 16))


def test_lone_quad_is_exactly_one_and_bowl_shades_itself(gather, raster):
    lone = floor_mesh(half=1.0)
    soup = TriangleSoup.from_positions(lone.triangle_positions(), two_sided=True)
    settings = BakeSettings(0.5, "linear")
    tex = drive(texture_bake_steps(gather, raster, lone, Occluders.from_soup(soup, settings), settings, 16))
    assert (tex.accessibility == 1.0).all()
    # a bowl (open box) is its own occluder: its floor texels match the float64 kernel
    bowl = box_triangles((0, 0, 0.5), (1, 1, 1))
    bowl = bowl[[i for i in range(12) if i not in (2, 3)]]
    soup = TriangleSoup.from_positions(bowl, two_sided=True)
    bottom = bowl[:2]                                          # z = 0 face, normal −z: flip it up
    bottom = bottom[:, [0, 2, 1]]
    mesh = tris_mesh("bowl floor", bottom, bottom[:, :, :2] + 0.5)
    settings = BakeSettings(0.75, "linear")
    occ = Occluders.from_soup(soup, settings)
    tex = drive(texture_bake_steps(gather, raster, mesh, occ, settings, 8, margin=0))
    (tile,) = raster.tiles(mesh.uv[mesh.triangles], 8)
    ys, xs, pos, nrm = interpolate(tile, mesh.triangle_positions(), mesh.triangle_normals())
    want = gather_numpy(pos, nrm, occ, settings, receiver_object=np.zeros(len(pos), int))
    assert np.abs(tex.accessibility[ys, xs] - want).max() <= TOL.gl_vs_numpy
    assert want.max() < 0.95
