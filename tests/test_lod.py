"""Levels of detail (core/lod.py) and the kernel's shells they rest on: the kernel clipped to a
radius against mpmath, the levels' geometry against the exact triangles, and the camera pass with
levels against the one without."""
import dataclasses

import numpy as np
import pytest

import claims
from aov_addon.core import kernel, lod, raymask
from aov_addon.core.gather import GatherRenderer, gather_numpy
from aov_addon.core.gather_plan import Occluders
from aov_addon.core.pass_options import PassOptions
from aov_addon.core.prepared_view import clear_prepared
from aov_addon.core.prisms import level_arrays, prism_reach, prisms_containing_eye
from aov_addon.core.settings import BakeSettings, SettingsError
from aov_addon.core.soup import CameraParams, TriangleSoup
from aov_addon.core.tolerance import TOL
from aov_addon.core.view import to_camera_space
from reference_integrals import reference_occlusion
from union_emulation import emulate


def _random_cases(count, seed):
    rng = np.random.default_rng(seed)
    tri = rng.uniform(-0.9, 0.9, (count, 3, 3))
    n = rng.normal(size=(count, 3))
    return tri, n / np.linalg.norm(n, axis=1)[:, None]


@pytest.mark.parametrize("radius", [0.2, 0.5])
def test_radius_against_mpmath(radius):
    """Clipped to r with δ's falloff: step is step with δ = r, linear is (1 − r) step_r + r linear_r
    (∫_{t<r} (1 − t) = ∫_{t<r} 1 − r ∫_{t<r} t/r), both from mpmath."""
    tri, n = _random_cases(24, 7)
    tri = tri * max(radius, 0.5)  # most of them within the radius
    x = np.zeros(3)
    for falloff in ("step", "linear"):
        got = kernel.occlusion(tri, n, True, falloff, radius=radius)
        want = []
        for t, nn in zip(tri, n):
            step = reference_occlusion(x, nn, t, radius, "step")
            want.append(step if falloff == "step"
                        else (1 - radius) * step + radius * reference_occlusion(x, nn, t, radius, "linear"))
        err = np.abs(got - np.array(want)).max()
        assert err <= claims.limit("lod.radius_kernel"), (falloff, err)
        assert np.count_nonzero(got) >= 6  # the cases occlude


def test_shells_add_up():
    """The shells of one triangle add up to its occlusion."""
    tri, n = _random_cases(3000, 8)
    for falloff in ("step", "linear"):
        whole = kernel.occlusion(tri, n, True, falloff)
        edges = (0.0, 0.125, 0.25, 0.5, 1.0)
        parts = sum(kernel.shell_occlusion(tri, n, True, falloff, inner=a, outer=b)
                    for a, b in zip(edges[:-1], edges[1:]))
        assert np.abs(parts - whole).max() <= 1e-12


# -- the levels' geometry -----------------------------------------------------------------------

def lod_scene(subdivisions=3, radius=0.5):
    """A closed one-sided sphere of small triangles (edges about δ/15) resting on a two-sided
    floor of two large ones, δ = 1, and a camera that sees both."""
    from geometry import look_at, quad_triangles
    from test_union import icosphere
    sphere = icosphere(subdivisions, radius, (0.0, 0.0, radius + 0.02))
    soup = TriangleSoup.concatenate([
        TriangleSoup.from_positions(quad_triangles((0, 0, 0), 3.0, 3.0), two_sided=True, names=["floor"]),
        TriangleSoup.from_positions(sphere, two_sided=False, names=["sphere"])])
    cam = CameraParams(look_at((1.6, -1.3, 1.1), (0.0, 0.0, 0.35)), width=20, height=14, clip_start=0.05)
    return soup, cam


def test_levels_stay_on_a_smooth_surface():
    """Every corner of every level of a finely tessellated sphere lies within a tenth of the
    level's cell of the sphere (the quadric's point of a curved patch: the sagitta of its chord),
    the level triangles keep their orientation (outward), and they are fewer level by level."""
    radius = 3.0
    sphere = icosphere_of(5, radius)
    levels = lod.build_levels(sphere, np.zeros(len(sphere), bool), np.zeros(len(sphere), np.int32),
                              np.ones(len(sphere), bool), 1.0)
    assert (levels.exact_outer < 1.0).all()
    counts = []
    for inner in np.unique(levels.shell[:, 0]):
        tri = levels.positions[levels.shell[:, 0] == inner]
        cell = lod.CELL * float(inner)
        off = np.abs(np.linalg.norm(tri, axis=2) - radius).max()
        assert off <= claims.limit("lod.sphere_offset") * cell, (inner, off / cell)
        outward = np.einsum("ki,ki->k", np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), tri.mean(axis=1))
        assert (outward > 0).all()
        counts.append(len(tri))
    assert len(counts) >= 2 and all(a > b for a, b in zip(counts, counts[1:])), counts


@pytest.mark.parametrize("scale", [1.0, 1e12])
def test_cell_ids_bin_as_the_grid_rows_do(scale):
    """The clustering's cell ids (one packed key per corner, ranked by a sort of key and position)
    group corners exactly as the unique rows of (floor(corner / cell), labels) do, in the same
    order; far coordinates (1e12 cells across: past the packed key's range) take the rows' way."""
    rng = np.random.default_rng(3)
    corners = rng.uniform(-1.0, 1.0, (20000, 3)) * scale
    corners[5000:10000] = corners[:5000]                       # shared corners
    corners[:100] = np.floor(corners[:100] / 0.05) * 0.05      # on cell boundaries
    side = rng.integers(0, 2, 20000).astype(np.int64)
    pin = np.where(rng.uniform(size=20000) < 0.1, rng.integers(1, 50, 20000), 0).astype(np.int64)
    for labels in ([side], [side, pin]):
        rows = np.concatenate([np.floor(corners / 0.05).astype(np.int64), np.stack(labels, axis=1)], axis=1)
        _, expected = np.unique(rows, axis=0, return_inverse=True)
        assert np.array_equal(lod._cell_ids(corners, 0.05, labels), expected.reshape(-1))
    keys = rng.integers(0, 1000, 5000).astype(np.int64)
    assert np.array_equal(lod._ranks(keys.copy(), 1000.0), np.unique(keys, return_inverse=True)[1].reshape(-1))


def patch_in_ring(inner=0.4, outer=1.0, n=16, seed=0):
    """The plane z = 0, [−outer, outer]²: a fine patch [−inner, inner]² (n × n jittered squares cut
    in two, edges about δ/14 for δ = 1) ringed by fans of large triangles (over δ/4: exact in every
    shell) that share the patch's boundary vertices: (m, 3, 3) float64."""
    rng = np.random.default_rng(seed)
    g = np.linspace(-inner, inner, n + 1)
    x, y = np.meshgrid(g, g, indexing="ij")
    jitter = rng.uniform(-0.3, 0.3, x.shape + (2,)) * (g[1] - g[0])
    jitter[[0, -1]] = 0.0
    jitter[:, [0, -1]] = 0.0
    v = np.stack([x + jitter[..., 0], y + jitter[..., 1], np.zeros_like(x)], axis=-1)
    tris = []
    for i in range(n):
        for j in range(n):
            a, b, c, d = v[i, j], v[i + 1, j], v[i + 1, j + 1], v[i, j + 1]
            tris += [(a, b, c), (a, c, d)]
    rim = [v[:, 0], v[-1, :], v[::-1, -1], v[0, ::-1]]          # the patch's boundary, in turn
    corners = np.array([(-outer, -outer, 0.0), (outer, -outer, 0.0), (outer, outer, 0.0), (-outer, outer, 0.0)])
    for s, side in enumerate(rim):
        tris += [(side[i], corners[s], side[i + 1]) for i in range(n)]
        tris.append((side[-1], corners[s], corners[(s + 1) % 4]))
    return np.array(tris, dtype=np.float64)


@pytest.mark.parametrize("falloff", ["linear", "step"])
def test_levels_meet_the_exact_triangles_they_border(falloff):
    """Where a level's triangles border triangles that stay exact in its shell, the shared corners
    keep their place: the plane of a fine patch in a ring of large triangles, with levels, occludes
    as one quad does (float64 gather, receivers facing it from 0.05 δ to 0.9 δ above). Clustered
    freely, the patch's rim moved off the ring's edges and the directions through the cracks were
    lost (RMSE 0.034 step)."""
    plane = patch_in_ring()
    soup = TriangleSoup.from_positions(plane, two_sided=True, names=["plane"])
    levels = lod.build_levels(plane, np.ones(len(plane), bool), np.zeros(len(plane), np.int32),
                              np.ones(len(plane), bool), 1.0)
    assert (levels.exact_outer == 1.0).sum() >= 64 and len(levels) > 100
    rng = np.random.default_rng(1)
    pos = np.c_[rng.uniform(-0.6, 0.6, (300, 2)), rng.uniform(0.05, 0.9, 300)]
    nrm = np.tile((0.0, 0.0, -1.0), (300, 1))
    on, off = BakeSettings(1.0, falloff, lod=True), BakeSettings(1.0, falloff)
    got = gather_numpy(pos, nrm, Occluders.from_soup(soup, on), on)
    quad = TriangleSoup.from_positions(np.array([[(-1, -1, 0), (1, -1, 0), (1, 1, 0)],
                                                 [(-1, -1, 0), (1, 1, 0), (-1, 1, 0)]], float),
                                       two_sided=True, names=["quad"])
    want = gather_numpy(pos, nrm, Occluders.from_soup(quad, off), off)
    assert (want < 0.8).sum() > 150
    limit = {"linear": claims.limit("lod.plane_rim.linear"), "step": claims.limit("lod.plane_rim.step")}
    assert np.sqrt(np.mean((got - want) ** 2)) <= limit[falloff]


def test_pinned_corners_found_by_the_odd_triangles_alone(monkeypatch):
    """Welding only the corners that the triangles joining at another level than most of their
    object's have (``lod.ODD_SHARE``) gives the levels that welding every corner gives, bit for bit:
    a fine patch in a ring of large triangles, and the ring's triangles being most of the mesh."""
    plane = patch_in_ring()
    ring_heavy = np.concatenate([plane[-68:], plane[:40]])
    for tris in (plane, ring_heavy):
        built = []
        for share in (0.0, 1.0):
            monkeypatch.setattr(lod, "ODD_SHARE", share)
            built.append(lod.build_levels(tris, np.ones(len(tris), bool), np.zeros(len(tris), np.int32),
                                          np.ones(len(tris), bool), 1.0))
        every, odd = built
        assert len(every) > 0
        for field in ("exact_outer", "positions", "two_sided", "object_index", "shell"):
            assert np.array_equal(getattr(every, field), getattr(odd, field))


def icosphere_of(subdivisions, radius):
    from test_union import icosphere
    return icosphere(subdivisions, radius)


def test_large_triangles_stay_exact():
    """Triangles larger than the last level's cells (δ/4) are not clustered: no levels, every
    exact shell the whole of (0, δ]."""
    sphere = icosphere_of(2, 3.0)   # edges about 0.6
    levels = lod.build_levels(sphere, np.ones(len(sphere), bool), np.zeros(len(sphere), np.int32),
                              np.ones(len(sphere), bool), 1.0)
    assert len(levels) == 0 and (levels.exact_outer == 1.0).all()


# -- the camera pass with levels ----------------------------------------------------------------

def lod_emulation(result, soup, cam, settings):
    """The float64 emulation of the union camera pass with levels: every exact triangle for its
    shell [0, r) and every level triangle for its own, kernel and masks, combined by raymask."""
    levels = lod.build_levels(soup.positions, soup.two_sided, soup.object_index, soup.casts & soup.valid,
                              settings.delta)
    view = to_camera_space(soup, cam)
    occ = view.casts
    lod_pos, lod_two, _, lod_shell = level_arrays(levels, cam, settings.delta)
    count = int(occ.sum()) + len(lod_pos)
    return emulate(result, cam, np.concatenate([view.positions[occ], lod_pos]),
                   np.concatenate([view.two_sided[occ], lod_two]), settings.delta,
                   falloff=np.full(count, settings.falloff),
                   inner=np.concatenate([np.zeros(int(occ.sum())), lod_shell[:, 0]]),
                   outer=np.concatenate([levels.exact_outer[view.source_index[occ]], lod_shell[:, 1]]),
                   combine_as=settings.falloff)


@pytest.mark.parametrize("falloff", ["linear", "step"])
def test_lod_camera_pass_matches_float64_emulation(renderer, falloff):
    soup, cam = lod_scene()
    settings = BakeSettings(1.0, falloff, lod=True)
    result = renderer.render(soup, cam, settings)
    want = lod_emulation(result, soup, cam, settings)
    diff = np.abs(result.accessibility - want)[result.coverage]
    assert result.coverage.sum() > 150 and (want[result.coverage] < 0.9).sum() > 20
    assert result.stats["lod"]["prisms_levels"] > 100
    assert diff.max() <= TOL.gl_vs_numpy, diff.max()


def test_lod_same_bits_twice(renderer):
    soup, cam = lod_scene()
    settings = BakeSettings(1.0, "linear", lod=True)
    first = renderer.render(soup, cam, settings)
    clear_prepared()
    again = renderer.render(soup, cam, settings)
    assert np.array_equal(first.accessibility, again.accessibility)
    assert np.isfinite(first.accessibility).all()



def test_prepared_view_the_same_in_pieces_and_beside_its_levels(monkeypatch):
    """prepare builds the levels on a thread beside the view's work, and the view's per-triangle
    work runs view.VISIBLE_CHUNK triangles at a time: a chunk of 7 triangles and the levels built
    first on the caller's thread give every array bit for bit (two triangles left out as invalid, so
    the pieces take rows of the soup)."""
    from contextlib import contextmanager

    from aov_addon.core import prepared_view, view as view_module
    from aov_addon.core.prepared_view import prepare
    soup, cam = lod_scene()
    soup.valid[[5, 300]] = False
    settings = BakeSettings(1.0, "linear", lod=True)

    def arrays(prepared):
        v, p = prepared.view, prepared.prisms
        out = [prepared.drawn, prepared.occluders, np.asarray(prepared.depth)]
        out += [getattr(v, f) for f in ("positions", "normals", "face_normals", "two_sided", "casts",
                                        "receives", "object_index", "source_index")]
        return out + [p.positions, p.two_sided, p.object_index, p.is_quad, p.eye_inside, p.shell]

    clear_prepared()
    whole = arrays(prepare(soup, cam, settings)[0])

    @contextmanager
    def first_then_block(work, *args):
        done = work(*args) if work is not None else None
        class Done:
            def result(self):
                return done
        yield None if work is None else Done()

    monkeypatch.setattr(view_module, "VISIBLE_CHUNK", 7)
    monkeypatch.setattr(prepared_view, "beside", first_then_block)
    clear_prepared()
    pieces = arrays(prepare(soup, cam, settings)[0])
    clear_prepared()
    assert len(whole[3]) > 3 * 7 and int(whole[-1][:, 0].astype(bool).sum()) > 100   # levels drawn
    for a, b in zip(whole, pieces):
        assert a.dtype == b.dtype and np.array_equal(a, b)

@pytest.mark.parametrize("falloff", ["linear", "step"])
def test_lod_against_exact_on_a_tessellated_sphere(renderer, falloff):
    """The levels' error: the sphere on its floor with and without levels, every covered pixel."""
    soup, cam = lod_scene()
    cam = dataclasses.replace(cam, width=80, height=56)
    with_levels = renderer.render(soup, cam, BakeSettings(1.0, falloff, lod=True))
    exact = renderer.render(soup, cam, BakeSettings(1.0, falloff))
    diff = (with_levels.accessibility - exact.accessibility)[exact.coverage]
    assert (exact.accessibility[exact.coverage] < 0.9).sum() > 200
    limit = {"linear": claims.limit("lod.sphere_rmse.linear"), "step": claims.limit("lod.sphere_rmse.step")}
    assert np.sqrt(np.mean(diff ** 2)) <= limit[falloff]


def lod_receivers(count=150, seed=3):
    """Receivers on the floor around the sphere of ``lod_scene`` and on the sphere itself."""
    rng = np.random.default_rng(seed)
    floor = np.c_[rng.uniform(-1.0, 1.0, (count, 2)), np.zeros(count)]
    d = rng.normal(size=(count, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    return (np.concatenate([floor, d * 0.501 + (0.0, 0.0, 0.52)]),
            np.concatenate([np.tile((0.0, 0.0, 1.0), (count, 1)), d]))


@pytest.mark.parametrize("falloff", ["linear", "step"])
def test_lod_gather_matches_float64_emulation(renderer, falloff):
    """The gather (vertex and texture bakes) with levels against its float64 twin, which takes
    each triangle for its shell."""
    soup, _ = lod_scene()
    settings = BakeSettings(1.0, falloff, lod=True)
    occ = Occluders.from_soup(soup, settings)
    pos, nrm = lod_receivers()
    got = GatherRenderer(renderer.ctx).run(pos, nrm, occ, settings).accessibility
    want = gather_numpy(pos, nrm, occ, settings)
    assert (occ.shell[:, 0] > 0).sum() > 100 and (want < 0.9).sum() > 50
    assert np.abs(got - want).max() <= TOL.gl_vs_numpy


@pytest.mark.parametrize("falloff", ["linear", "step"])
def test_lod_camera_routes_agree(renderer, falloff):
    """With levels the union camera pass through the gather (GL 4.1, Blender's gpu module) gives
    what the image-atomics route gives."""
    soup, cam = lod_scene()
    settings = BakeSettings(1.0, falloff, lod=True)
    atomics = renderer.render(soup, cam, settings, PassOptions(union_path="atomics"))
    gather = renderer.render(soup, cam, settings, PassOptions(union_path="gather"))
    assert gather.stats["union_path"] == "gather"
    assert np.abs(atomics.accessibility - gather.accessibility).max() <= TOL.gather_vs_camera


def test_lod_needs_the_exact_rule_and_the_union():
    with pytest.raises(SettingsError, match="levels of detail"):
        BakeSettings(1.0, "linear", "paper", lod=True)
    with pytest.raises(SettingsError, match="levels of detail"):
        BakeSettings(1.0, "linear", compensation="objects", lod=True)


def test_auto_levels_where_most_triangles_are_small(renderer):
    """lod "auto": levels where at least AUTO_SHARE of the casting triangles are under SMALL·δ,
    so the sphere on its floor (two floor triangles, 1,280 small ones) bakes as with levels on,
    bit for bit, and as without where a shorter δ makes its triangles large; never for other rules."""
    soup, cam = lod_scene()
    for falloff in ("linear", "step"):
        auto = renderer.render(soup, cam, BakeSettings(1.0, falloff, lod="auto"))
        on = renderer.render(soup, cam, BakeSettings(1.0, falloff, lod=True))
        assert auto.stats["lod"]["prisms_levels"] > 100
        assert np.array_equal(auto.accessibility, on.accessibility)
    edges = lod.longest_edges(soup.positions)
    short = 0.99 * float(edges.min()) / lod.SMALL          # a δ under which no triangle is small
    assert not lod.wanted(soup, BakeSettings(short, "linear", lod="auto"))
    off = renderer.render(soup, cam, BakeSettings(short, "linear"))
    auto = renderer.render(soup, cam, BakeSettings(short, "linear", lod="auto"))
    assert "lod" not in auto.stats and np.array_equal(auto.accessibility, off.accessibility)
    assert not lod.wanted(soup, BakeSettings(1.0, "linear", "paper", lod="auto"))
    assert not lod.wanted(soup, BakeSettings(1.0, "linear", compensation="objects", lod="auto"))


def test_auto_levels_turn_on_at_their_share():
    """The share is counted over the casting valid triangles, of those levels may stand for: just
    under it no levels, at it levels; none where the small ones cast nothing or keep a distance
    scale of their own."""
    small = np.tile(np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, 0.01, 0.0]]), (10, 1, 1))
    large = np.tile(np.array([[0.0, 0.0, 0.0], [5.0, 0.0, 0.0], [0.0, 5.0, 0.0]]), (10, 1, 1))
    settings = BakeSettings(1.0, "linear", lod="auto")
    share = int(np.ceil(lod.AUTO_SHARE * 20))
    at = TriangleSoup.from_positions(np.concatenate([small[:share], large[:20 - share]]))
    under = TriangleSoup.from_positions(np.concatenate([small[:share - 1], large[:21 - share]]))
    assert lod.wanted(at, settings) and not lod.wanted(under, settings)
    cast_off = dataclasses.replace(at, casts=np.arange(20) >= share)  # the small ones cast nothing
    assert not lod.wanted(cast_off, settings)
    own_scale = dataclasses.replace(at, object_scales=np.array([2.0]))  # they stay exact: no share
    assert not lod.wanted(own_scale, settings)


def test_lod_modes_normalise():
    """on/off/auto and numpy booleans become True/False/"auto"; anything else is one clear error."""
    assert BakeSettings(1.0, lod="on").lod is True and BakeSettings(1.0, lod="off").lod is False
    assert BakeSettings(1.0, lod=np.bool_(True)).lod is True and BakeSettings(1.0, lod="auto").lod == "auto"
    with pytest.raises(SettingsError, match="lod must be one of auto, on, off"):
        BakeSettings(1.0, lod="sometimes")


def test_a_shells_box_holds_every_receiver_it_occludes():
    """The shrunk prisms are safe: for random triangles (slivers and ones larger than δ among
    them) and receivers, the kernel clipped to a radius r is 0 wherever the receiver lies outside
    the box of reach r (the float64 twin of prism_box.glsl, ``prisms_containing_eye`` with the
    receiver as the eye) and the masks block nothing there."""
    rng = np.random.default_rng(5)
    k = 20000
    size = rng.choice([0.05, 0.3, 2.0], k)[:, None, None]
    tri = rng.normal(size=(k, 3, 3)) * size
    tri[: k // 10, 2] = tri[: k // 10, 0] + 1e-3 * (tri[: k // 10, 1] - tri[: k // 10, 0])  # slivers
    n = rng.normal(size=(k, 3))
    n /= np.linalg.norm(n, axis=1)[:, None]
    spread = rng.normal(size=(k, 3))
    for radius in (0.125, 0.5):
        # receivers about each triangle's corners, as far as the radius and beyond
        x = tri[np.arange(k), rng.integers(0, 3, k)] + spread * radius
        # the box in the receiver's frame: the eye at the origin, the triangle relative to it
        rel = (tri - x[:, None, :]).astype(np.float32)
        inside = prisms_containing_eye(rel, prism_reach(BakeSettings(1.0)) * radius, "PERSP")
        for falloff in ("linear", "step"):
            value = kernel.shell_occlusion(tri - x[:, None, :], n, True, falloff, 0.0, 0.0, radius)
            masks = raymask.polygon_masks(tri - x[:, None, :], n, falloff, shell=(0.0, radius))
            outside = ~inside
            assert outside.sum() > 1000 and (value[inside] > 0).sum() > 500
            assert (value[outside] == 0).all() and not masks[outside].any()


def test_lod_on_the_bunny_against_exact(renderer):
    """The scanned bunny (69k triangles of δ/14) on its floor, step, with and without levels:
    within the error the bench measures (bench/lod.md), every covered pixel."""
    import needs
    bpy = needs.module("bpy")
    needs.shared_scene("bunny")
    import scenes
    from aov_addon.blender.extract import camera_params, extract_soup
    scene = scenes.load_bunny_on_floor(96, 54)
    soup = extract_soup(bpy.context.evaluated_depsgraph_get())
    cam = camera_params(scene)
    with_levels = renderer.render(soup, cam, BakeSettings(scenes.BUNNY_DELTA, "step", lod=True))
    exact = renderer.render(soup, cam, BakeSettings(scenes.BUNNY_DELTA, "step"))
    diff = (with_levels.accessibility - exact.accessibility)[exact.coverage]
    assert with_levels.stats["lod"]["prisms_levels"] > 10000
    assert np.sqrt(np.mean(diff ** 2)) <= claims.limit("lod.bunny_rmse")


@pytest.mark.parametrize("falloff", ["linear", "step"])
def test_a_delta_beyond_the_scene_bakes_without_levels(renderer, falloff):
    """δ a million times the scene runs at the scene's limit (settings.for_extent), where levels
    built for δ would stand for the wrong distances: both passes bake it as without levels."""
    soup, cam = lod_scene()
    on, off = BakeSettings(1e6, falloff, lod=True), BakeSettings(1e6, falloff)
    camera = renderer.render(soup, cam, on)
    assert camera.stats["settings_used"]["delta"] < 100
    assert np.array_equal(camera.accessibility, renderer.render(soup, cam, off).accessibility)
    pos, nrm = lod_receivers()
    gather = GatherRenderer(renderer.ctx)
    got = gather.run(pos, nrm, Occluders.from_soup(soup, on), on).accessibility
    assert np.array_equal(got, gather.run(pos, nrm, Occluders.from_soup(soup, off), off).accessibility)
    assert np.abs(gather_numpy(pos, nrm, Occluders.from_soup(soup, on), on) - got).max() <= TOL.gl_vs_numpy
