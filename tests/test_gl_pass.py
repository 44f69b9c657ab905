"""The GL camera pass against the float64 numpy kernel, pixel by pixel, on tiny framebuffers."""
import numpy as np
import pytest

from aov_addon.core import kernel
from aov_addon.core.pass_options import PassOptions
from aov_addon.core.settings import BakeSettings
from aov_addon.core.soup import TriangleSoup
from aov_addon.core.steps import drive
from aov_addon.core.tolerance import TOL
from aov_addon.core.view import to_camera_space
from geometry import boxes_camera, boxes_soup, look_at
from aov_addon.core.soup import CameraParams


def numpy_occlusion_sum(result, soup, cam, settings, side=None):
    """Σ over every casting triangle (no culling, no prisms) of the numpy kernel at each pixel;
    side 'front' or 'back' keeps the triangles whose front (back) faces the receiver."""
    view = to_camera_space(soup, cam)
    tris = view.positions[view.casts].astype(np.float64)
    two = view.two_sided[view.casts]
    ys, xs = np.nonzero(result.coverage)
    total = np.zeros(result.coverage.shape)
    normal = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    for y, x in zip(ys, xs):
        rx = result.position[y, x].astype(np.float64)
        rn = result.normal[y, x].astype(np.float64)
        p = (tris - rx) / settings.delta
        occ = kernel.occlusion(p, np.broadcast_to(rn, (len(p), 3)), two, settings.falloff,
                               settings.rule, settings.nodes,
                               kernel.coplanar_threshold(np.linalg.norm(rx), settings.delta))
        if side is not None:
            front = np.einsum("ij,ij->i", normal, tris[:, 0] - rx) < 0
            occ = occ[front] if side == "front" else occ[~front]
        total[y, x] = occ.sum()
    return total


@pytest.mark.parametrize("falloff,rule", [("linear", "exact"), ("step", "exact"), ("linear", "quadrature"),
                                          ("linear", "paper"), ("step", "paper")])
def test_gl_matches_numpy_kernel(renderer, falloff, rule):
    soup = boxes_soup()
    cam = boxes_camera(24, 14)
    settings = BakeSettings(1.0, falloff, rule, compensation="none")
    result = renderer.render(soup, cam, settings)
    expected = np.clip(1.0 - numpy_occlusion_sum(result, soup, cam, settings), 0.0, 1.0)
    assert result.coverage.sum() > 100
    diff = np.abs(result.accessibility - expected)[result.coverage]
    assert diff.max() <= TOL.gl_vs_numpy, diff.max()
    assert (expected[result.coverage] < 0.9).sum() > 5  # the view has real occlusion in it


def test_camera_inside_prisms(renderer):
    """The camera 0.3 δ above the floor, inside its prisms: every floor pixel still gets occlusion."""
    soup = boxes_soup()
    cam = CameraParams(look_at((2.0, -2.0, 0.3), (0.0, 0.0, 0.3)), width=20, height=12, clip_start=0.01)
    settings = BakeSettings(1.0, "step", compensation="none")
    result = renderer.render(soup, cam, settings)
    expected = np.clip(1.0 - numpy_occlusion_sum(result, soup, cam, settings), 0.0, 1.0)
    diff = np.abs(result.accessibility - expected)[result.coverage]
    assert result.coverage.sum() > 50
    assert diff.max() <= TOL.gl_vs_numpy, diff.max()


@pytest.mark.parametrize("eye", [(2.0, -2.0, 0.3), (6.0, -5.0, 4.0), (0.4, 0.2, 0.5)])
def test_entry_faces_equal_exit_faces(renderer, eye):
    """Prisms drawn by their entry faces (the eye outside) give the same image as every prism drawn
    by its exit faces, with the eye inside some prisms, near the floor and far away."""
    soup = boxes_soup()
    cam = CameraParams(look_at(eye, (0.0, 0.0, 0.3)), width=32, height=20, clip_start=0.01)
    settings = BakeSettings(1.0, "linear")
    fast = renderer.render(soup, cam, settings)
    slow = drive(renderer.steps(soup, cam, settings, PassOptions(entry_faces=False)))
    full_boxes = renderer.render(soup, cam, settings, PassOptions(back_face_culling=False))
    assert fast.coverage.sum() > 100
    assert (slow.accessibility < 0.95).sum() > 10
    assert np.abs(fast.accessibility - slow.accessibility).max() <= 1e-6
    assert np.abs(fast.accessibility - full_boxes.accessibility).max() <= 1e-6
    assert fast.stats["prisms_around_eye"] < fast.stats["prisms"]


@pytest.mark.parametrize("falloff", ["linear", "step"])
def test_face_choice_changes_the_faces_not_the_image(renderer, falloff):
    """Prisms the G-buffer sees mostly in front of their receivers (the floating box over the
    floor) are drawn by their exit faces: the same image as every prism by its entry faces, to
    float32 rounding; below FACE_CHOICE_PIXELS pixels a prism the pass does not choose."""
    from aov_addon.core.pass_options import FACE_CHOICE_PIXELS
    soup, cam = boxes_soup(), boxes_camera(96, 54)
    settings = BakeSettings(1.0, falloff)
    chosen = renderer.render(soup, cam, settings)
    plain = renderer.render(soup, cam, settings, PassOptions(face_choice=False))
    assert chosen.stats["prisms"] * FACE_CHOICE_PIXELS <= 96 * 54
    assert chosen.stats["prisms_exit_faces"] > chosen.stats["prisms_around_eye"]
    assert "prisms_exit_faces" not in plain.stats
    assert (plain.accessibility[plain.coverage] < 0.9).sum() > 100
    assert np.abs(chosen.accessibility - plain.accessibility).max() <= 1e-6
    small = renderer.render(soup, boxes_camera(16, 9), settings)
    assert "prisms_exit_faces" not in small.stats


def test_object_compensation_matches_numpy(renderer):
    """Compensation 'objects': accessibility = Π over objects of (1 − min(1, max(Σ front, Σ back)))."""
    soup = boxes_soup()
    cam = boxes_camera(20, 12)
    settings = BakeSettings(1.0, "linear", compensation="objects")
    result = renderer.render(soup, cam, settings)
    expected = np.ones(result.coverage.shape)
    for obj in range(len(soup.object_names)):
        keep = soup.object_index == obj
        part = TriangleSoup(soup.positions[keep], soup.normals[keep], soup.object_index[keep],
                            soup.material_index[keep], soup.two_sided[keep], soup.casts[keep],
                            soup.receives[keep], [soup.object_names[obj]])
        front = numpy_occlusion_sum(result, part, cam, settings, "front")
        back = numpy_occlusion_sum(result, part, cam, settings, "back")
        expected *= 1.0 - np.minimum(1.0, np.maximum(front, back))
    diff = np.abs(result.accessibility - expected)[result.coverage]
    assert diff.max() <= TOL.gl_vs_numpy, diff.max()


@pytest.mark.parametrize("compensation", ["union", "objects"])
def test_same_bits_cold_and_warm(renderer, compensation):
    """A cold bake (nothing prepared, nothing kept, a new renderer: its programs and targets made
    afresh) and a warm one (the view prepared and its buffers kept by an earlier bake) give the
    same bits; two processes: tests/test_cli.py."""
    from aov_addon.core import camera_pass, prepared_view
    soup = boxes_soup()
    cam = boxes_camera(48, 27)
    settings = BakeSettings(1.0, "linear", compensation=compensation)
    prepared_view.clear_prepared()
    renderer.release_kept()
    cold = camera_pass.CameraPassRenderer(renderer.ctx).render(soup, cam, settings)
    assert not cold.stats["prepared_reused"]
    renderer.render(soup, cam, settings)
    warm = renderer.render(soup, cam, settings)
    assert warm.stats["prepared_reused"] and warm.stats["gpu_bytes_kept"] > 0
    assert cold.accessibility.tobytes() == warm.accessibility.tobytes()
    assert (cold.accessibility < 0.9).mean() > 0.05


@pytest.mark.parametrize("compensation", ["union", "objects"])
def test_counted_fragments_bound_the_occluded_pixels(renderer, compensation):
    """PassOptions.count_fragments (the benchmark's contributing pairs) changes no bit, and counts
    at least one fragment for each pixel something occludes, at most one for each prism a pixel
    is inside (every pixel inside at most all of them)."""
    soup = boxes_soup()
    cam = boxes_camera(48, 27)
    settings = BakeSettings(1.0, "step", compensation=compensation)
    plain = renderer.render(soup, cam, settings)
    counted = renderer.render(soup, cam, settings, PassOptions(count_fragments=True))
    assert counted.accessibility.tobytes() == plain.accessibility.tobytes()
    occluded = int((plain.accessibility < 1.0)[plain.coverage].sum())
    fragments = counted.stats["fragments_contributing"]
    assert occluded > 100
    assert occluded <= fragments <= int(plain.coverage.sum()) * counted.stats["prisms"]
    assert "fragments_contributing" not in plain.stats


def test_translation_and_scale_invariance(renderer):
    settings = BakeSettings(1.0, "linear")
    base = renderer.render(boxes_soup(), boxes_camera(64, 36), settings)
    offset = np.array([12000.0, -21000.0, 4000.0])
    moved = renderer.render(boxes_soup(offset=offset), boxes_camera(64, 36, offset=offset), settings)
    scaled = renderer.render(boxes_soup(scale=1000.0), boxes_camera(64, 36, scale=1000.0),
                             BakeSettings(1000.0, "linear"))
    both = base.coverage & moved.coverage & scaled.coverage
    assert both.sum() > 0.8 * base.coverage.sum()
    assert np.abs(base.accessibility - moved.accessibility)[both].max() <= TOL.invariance
    assert np.abs(base.accessibility - scaled.accessibility)[both].max() <= TOL.invariance
    assert base.accessibility[both].min() < 0.8


def test_no_nan_on_degenerate_input(renderer):
    soup = boxes_soup()
    bad = np.array([[[0, 0, 0.2], [1, 0, 0.2], [2, 0, 0.2]],          # zero area
                    [[np.nan, 0, 0], [1, 0, 0], [0, 1, 0]],           # NaN corner
                    [[0, 0, 0], [1e-9, 0, 0], [0, 1e-9, 0]],          # tiny, on the floor
                    [[3, 3, 1], [3, 3, 1], [3, 3, 1]]])               # a point
    extra = TriangleSoup.from_positions(bad, names=["bad"])
    result = renderer.render(TriangleSoup.concatenate([soup, extra]), boxes_camera(32, 18), BakeSettings(1.0))
    ref = renderer.render(soup, boxes_camera(32, 18), BakeSettings(1.0))
    assert np.abs(result.accessibility - ref.accessibility).max() <= TOL.gl_vs_numpy
    # a sliver lying in the floor's plane, crossing receivers on the floor and the boxes' sides
    sliver = TriangleSoup.from_positions(np.array([[[-1, -1, 0], [1, -1, 0], [0, 1e-6, 0]]]), names=["sliver"])
    for falloff in ("linear", "step"):
        result = renderer.render(TriangleSoup.concatenate([soup, sliver]), boxes_camera(32, 18),
                                 BakeSettings(1.0, falloff))
        assert np.isfinite(result.accessibility).all()
        assert ((result.accessibility >= 0) & (result.accessibility <= 1)).all()


def test_chunked_steps_equal_one_draw_and_cancel_cleans_up(renderer):
    soup = boxes_soup()
    cam = boxes_camera(32, 18)
    settings = BakeSettings(1.0, "linear", compensation="none")
    whole = renderer.render(soup, cam, settings)
    fractions = []
    chunked = drive(renderer.steps(soup, cam, settings, PassOptions(chunk=5)),
                    lambda fraction, _text: fractions.append(fraction))
    assert len(fractions) > 5 and fractions == sorted(fractions) and fractions[-1] <= 1.0
    assert np.abs(chunked.accessibility - whole.accessibility).max() <= 1e-6
    # cancel half-way: closing the generator releases its GL objects, and the next bake is intact
    steps = renderer.steps(soup, cam, settings, PassOptions(chunk=5))
    for _ in range(4):
        next(steps)
    steps.close()
    again = renderer.render(soup, cam, settings)
    assert again.accessibility.tobytes() == whole.accessibility.tobytes()


def test_prisms_per_draw_grow_as_the_pixels_shrink(renderer):
    """A draw takes PRISM_CHUNK prisms from CHUNK_PIXELS up, proportionally more below (at most
    MAX_CHUNK); a given chunk is kept; the pass draws with it and gives the image of 5-prism draws."""
    from aov_addon.core.pass_options import CHUNK_PIXELS, MAX_CHUNK, PRISM_CHUNK, prisms_per_draw
    assert prisms_per_draw(CHUNK_PIXELS) == prisms_per_draw(4 * CHUNK_PIXELS) == PRISM_CHUNK
    assert prisms_per_draw(CHUNK_PIXELS // 4) == 4 * PRISM_CHUNK
    assert prisms_per_draw(160 * 90) == prisms_per_draw(1) == MAX_CHUNK
    assert prisms_per_draw(160 * 90, 5) == 5
    sizes = [prisms_per_draw(p) for p in (1, 100, 14400, 57600, 230400, CHUNK_PIXELS, 10 ** 8)]
    assert sizes == sorted(sizes, reverse=True)
    soup, cam = boxes_soup(), boxes_camera(32, 18)
    settings = BakeSettings(1.0, "linear")
    auto = renderer.render(soup, cam, settings)
    assert auto.stats["prisms_per_draw"] == MAX_CHUNK
    small = renderer.render(soup, cam, settings, PassOptions(chunk=5))
    assert small.stats["prisms_per_draw"] == 5
    assert np.abs(auto.accessibility - small.accessibility).max() <= 1e-6


def test_view_culling_drops_far_triangles(renderer):
    soup = boxes_soup()
    far = TriangleSoup.from_positions(np.array([[[500, 500, 0], [501, 500, 0], [500, 501, 0]]], float),
                                      names=["far"])
    both = TriangleSoup.concatenate([soup, far])
    for quads in (False, True):
        result = renderer.render(both, boxes_camera(16, 9), BakeSettings(1.0), PassOptions(quad_pairs=quads))
        # a quad prism stands for two triangles
        drawn = result.stats["prisms"] + result.stats["quad_prisms"]
        assert drawn == result.stats["triangles"] - 1 - _outside_count(soup)
        assert (result.stats["quad_prisms"] > 0) == quads


def _outside_count(soup):
    from aov_addon.core.camera import frustum_planes
    from aov_addon.core.view import outside_frustum
    cam = boxes_camera(16, 9)
    view = to_camera_space(soup, cam)
    return int(outside_frustum(view.positions, frustum_planes(cam), 1.0).sum())


def test_orthographic_camera_with_shift(renderer):
    soup = boxes_soup()
    cam = boxes_camera(20, 14, projection="ORTHO", ortho_scale=7.0, shift_x=0.1, shift_y=-0.05)
    settings = BakeSettings(1.0, "linear", compensation="none")
    result = renderer.render(soup, cam, settings)
    expected = np.clip(1.0 - numpy_occlusion_sum(result, soup, cam, settings), 0.0, 1.0)
    assert result.coverage.sum() > 50
    assert np.abs(result.accessibility - expected)[result.coverage].max() <= TOL.gl_vs_numpy
    # the G-buffer holds the points the camera model projects to the pixel centres
    from aov_addon.core.camera import projection_matrix
    ys, xs = np.nonzero(result.coverage)
    p = np.c_[result.position[ys, xs], np.ones(len(ys))] @ projection_matrix(cam).T
    ndc = p[:, :2] / p[:, 3:4]
    px = (ndc[:, 0] + 1) / 2 * cam.width
    py = (1 - ndc[:, 1]) / 2 * cam.height
    assert np.abs(px - (xs + 0.5)).max() < 1e-3 and np.abs(py - (ys + 0.5)).max() < 1e-3


def test_prepared_view_is_reused_only_for_unchanged_geometry_and_view(renderer):
    """A second bake of the same scene (even re-extracted: a copy) from the same view reuses the
    prepared view and gives the same bits; moved geometry or another view prepares again."""
    import dataclasses

    from aov_addon.core import prepared_view

    soup, cam = boxes_soup(), boxes_camera(24, 14)
    settings = BakeSettings(1.0, "linear")
    prepared_view.clear_prepared()
    first = renderer.render(soup, cam, settings)
    again = renderer.render(dataclasses.replace(soup, positions=soup.positions.copy()), cam, settings)
    assert not first.stats["prepared_reused"] and again.stats["prepared_reused"]
    assert np.array_equal(first.accessibility, again.accessibility)
    # the step falloff shares the view prepared for linear
    assert renderer.render(soup, cam, dataclasses.replace(settings, falloff="step")).stats["prepared_reused"]
    moved = dataclasses.replace(soup, positions=soup.positions + np.array([0.0, 0.0, 0.05]))
    assert not renderer.render(moved, cam, settings).stats["prepared_reused"]
    other = dataclasses.replace(cam, clip_start=cam.clip_start * 1.5)
    assert not renderer.render(soup, other, settings).stats["prepared_reused"]
    assert not renderer.render(soup, cam, dataclasses.replace(settings, delta=0.8)).stats["prepared_reused"]
    assert len(prepared_view._PREPARED) == prepared_view.PREPARED_KEEP


def test_prepared_views_stay_within_their_memory(renderer, monkeypatch):
    from aov_addon.core import prepared_view

    soup, cam = boxes_soup(), boxes_camera(24, 14)
    prepared_view.clear_prepared()
    prepared, _ = prepared_view.prepare(soup, cam, BakeSettings(1.0, "linear"))
    assert prepared_view._PREPARED.max_bytes == prepared_view.PREPARED_MAX_BYTES
    monkeypatch.setattr(prepared_view._PREPARED, "max_bytes", prepared.nbytes - 1)
    prepared_view.clear_prepared()
    renderer.render(soup, cam, BakeSettings(1.0, "linear"))
    assert not renderer.render(soup, cam, BakeSettings(1.0, "linear")).stats["prepared_reused"]
    assert len(prepared_view._PREPARED) == 0


def test_gbuffer_in_chunks_equals_one_draw(renderer, monkeypatch):
    from aov_addon.core import camera_pass, prepared_view

    soup, cam = boxes_soup(), boxes_camera(32, 18)
    settings = BakeSettings(1.0, "step")
    whole = renderer.render(soup, cam, settings)
    monkeypatch.setattr(camera_pass, "GBUFFER_CHUNK", 7)
    prepared_view.clear_prepared()
    chunked = renderer.render(soup, cam, settings)
    assert np.array_equal(whole.accessibility, chunked.accessibility)
    assert np.array_equal(whole.position, chunked.position)
    assert whole.stats["gpu_bytes"] >= 32 * 18 * camera_pass.BYTES_PER_PIXEL


def test_one_sided_prisms_stop_behind_their_plane():
    """The back-facing cull: a one-sided triangle's box ends just behind its plane (the kernel is 0
    there), a two-sided one's reaches δ on both sides; the float64 twin of the box says so."""
    from aov_addon.core.prisms import prisms_containing_eye
    tri = np.array([[[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]]])  # faces +z
    for z, one, two in [(0.5, True, True), (-0.5, False, True), (-1e-4, True, True), (1.5, False, False)]:
        moved = tri - [0.0, 0.0, z]  # the eye at height z above the triangle
        assert prisms_containing_eye(moved, 1.0, "PERSP", np.array([False]))[0] == one, z
        assert prisms_containing_eye(moved, 1.0, "PERSP", np.array([True]))[0] == two, z


def test_gpu_buffers_kept_only_for_the_same_view(renderer, monkeypatch):
    """A bake that reuses the prepared view draws from the vertex buffers kept on the GPU (nothing
    uploaded) and gives the same bits as one that uploads; other geometry from the same camera
    never draws a kept buffer of the first; the kept memory stays within its bound."""
    import dataclasses

    from aov_addon.core import camera_pass, prepared_view

    soup, cam = boxes_soup(), boxes_camera(24, 14)
    settings = BakeSettings(1.0, "linear")
    prepared_view.clear_prepared()
    renderer.release_kept()
    uploads = []
    real_buffer = renderer.ctx.buffer
    monkeypatch.setattr(renderer.ctx, "buffer", lambda *a, **k: uploads.append(1) or real_buffer(*a, **k),
                        raising=False)
    first = renderer.render(soup, cam, settings)
    made = len(uploads)
    again = renderer.render(soup, cam, settings)
    assert again.stats["prepared_reused"] and len(uploads) == made and made > 0
    assert again.stats["gpu_bytes_kept"] > 0
    fresh = renderer.render(soup, cam, settings, PassOptions(keep_buffers=False, reuse=False))
    assert first.accessibility.tobytes() == again.accessibility.tobytes() == fresh.accessibility.tobytes()

    moved = dataclasses.replace(soup, positions=soup.positions + np.array([0.3, 0.0, 0.0]))
    kept = renderer.render(moved, cam, settings)
    uploaded = renderer.render(moved, cam, settings, PassOptions(keep_buffers=False, reuse=False))
    assert kept.accessibility.tobytes() == uploaded.accessibility.tobytes()
    assert np.abs(kept.accessibility - first.accessibility).max() > 0.05

    monkeypatch.setattr(camera_pass, "KEPT_GPU_MAX_BYTES", 2000)
    prepared_view.clear_prepared()
    renderer.release_kept()
    bounded = renderer.render(soup, cam, settings)
    assert 0 < renderer.kept_bytes <= 2000
    assert bounded.accessibility.tobytes() == first.accessibility.tobytes()
    renderer.release_kept()
    assert renderer.kept_bytes == 0


def test_receiver_bounds_cull_prisms_that_reach_no_receiver(renderer):
    """A wall facing the camera hides a crate 3 δ behind it: the crate's prisms are within the
    δ-expanded frustum but beyond δ of every visible receiver, so they are not drawn; the image
    is the same bits as with every prism drawn."""
    from geometry import box_triangles
    wall = TriangleSoup.from_positions(np.array([[[-3.0, 0.0, -2.0], [3.0, 0.0, -2.0], [3.0, 0.0, 2.0]],
                                                 [[-3.0, 0.0, -2.0], [3.0, 0.0, 2.0], [-3.0, 0.0, 2.0]]]),
                                       names=["wall"])
    ledge = TriangleSoup.from_positions(
        np.array([[[-1.0, 0.0, -0.5], [1.0, -0.6, -0.5], [1.0, 0.0, -0.5]]]), names=["ledge"])
    crate = TriangleSoup.from_positions(box_triangles((0.0, 4.0, 0.0), (1, 1, 1)), two_sided=False,
                                        names=["crate"])
    soup = TriangleSoup.concatenate([wall, ledge, crate])
    cam = CameraParams(look_at((0.0, -6.0, 0.0), (0.0, 0.0, 0.0)), width=32, height=24, clip_start=0.1)
    settings = BakeSettings(1.0, "linear")
    culled = renderer.render(soup, cam, settings, PassOptions(receiver_culling=True))
    every = renderer.render(soup, cam, settings, PassOptions(receiver_culling=False))
    assert every.stats["prisms_reaching_receivers"] == every.stats["prisms"] == 8  # quads: 1 + 1 + 6
    assert culled.stats["prisms_reaching_receivers"] == 2  # the wall and the ledge
    assert (culled.accessibility < 0.95).sum() > 10  # the ledge shades the wall
    assert culled.accessibility.tobytes() == every.accessibility.tobytes()


def test_eye_test_prefilter_changes_nothing():
    """prisms_containing_eye tests only boxes whose bounding ball holds the eye: the same answer as
    the exact test on every box, for triangles and quads of all sizes near and far."""
    from aov_addon.core.prisms import _eye_in_boxes, prisms_containing_eye
    rng = np.random.default_rng(8)
    centres = rng.normal(size=(4000, 1, 3)) * rng.choice([0.5, 2.0, 20.0], size=(4000, 1, 1))
    for corners in (3, 4):
        shapes = rng.normal(size=(4000, corners, 3)) * rng.choice([0.01, 0.3, 3.0], size=(4000, 1, 1))
        pos = (centres + shapes).astype(np.float32)
        two = rng.random(4000) < 0.5
        fast = prisms_containing_eye(pos, 1.0, "PERSP", two, widen=0.2)
        exact = _eye_in_boxes(pos, 1.0, two, 0.2)
        assert 100 < fast.sum() < 3900
        assert np.array_equal(fast, exact)
