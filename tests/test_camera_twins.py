"""Camera receivers on coincident faces: a wall modelled with both sides (twins: faces in one plane
facing against each other) and a panel modelled twice (copies, triangulated another way). The camera
pass leaves such a pixel ``kernel_program.TWIN_OPEN`` of its accessibility (Cycles' AO rays from it
hit the coincident face at t ≈ 0 in about half of the samples); everywhere else nothing changes."""
import numpy as np
import pytest

from aov_addon.core import camera as camera_model
from aov_addon.core.gather import camera_twins
from aov_addon.core.kernel_program import TWIN_OPEN
from aov_addon.core.pass_options import PassOptions
from aov_addon.core.settings import BakeSettings
from aov_addon.core.soup import CameraParams, TriangleSoup
from aov_addon.core.tolerance import TOL
from aov_addon.core.view import to_camera_space
from geometry import box_triangles, look_at, quad_triangles
from test_union import union_emulation


def wall(x: float, half_y: float, top: float, facing: float, diagonal: int) -> np.ndarray:
    """(2, 3, 3) a rectangle in the plane x = const from z = 0 to ``top``, its normal along
    ``facing`` · +x, cut along one ``diagonal`` (0 or 1)."""
    a, b = (x, -half_y, 0.0), (x, half_y, 0.0)
    c, d = (x, half_y, top), (x, -half_y, top)
    tris = [(a, b, c), (a, c, d)] if diagonal == 0 else [(a, b, d), (b, c, d)]
    tris = np.array(tris, dtype=np.float64)
    return tris if facing > 0 else tris[:, [0, 2, 1]]


def twin_scene(split: bool = False, back: bool = True, gap: float = 0.0, front: bool = True,
               copy: bool = True) -> TriangleSoup:
    """A floor; a wall modelled with both sides, its two sides cut along different diagonals
    (``split``: each side its own object; ``back`` or ``front`` False: without that side; ``gap``:
    the back side that far behind the front); a slanted panel modelled twice, the copy cut the
    other way (``copy`` False: once); a box beside them."""
    front_side, behind = wall(0.0, 0.6, 0.7, 1.0, 0), wall(-gap, 0.6, 0.7, -1.0, 1)
    slant = np.array([[0.8, 0.0, 0.6], [0.0, 1.0, 0.0], [-0.6, 0.0, 0.8]]).T
    panel = wall(0.0, 0.3, 0.5, 1.0, 0) @ slant + [0.9, -0.9, 0.02]
    second = wall(0.0, 0.3, 0.5, 1.0, 1) @ slant + [0.9, -0.9, 0.02]
    parts = [TriangleSoup.from_positions(quad_triangles((0, 0, 0), 2.0, 2.0), two_sided=True, names=["floor"])]
    if split or not back or not front:
        if front:
            parts.append(TriangleSoup.from_positions(front_side, two_sided=True, names=["front"]))
        if back:
            parts.append(TriangleSoup.from_positions(behind, two_sided=True, names=["back"]))
    else:
        parts.append(TriangleSoup.from_positions(np.concatenate([front_side, behind]), two_sided=True,
                                                 names=["wall"]))
    parts += [TriangleSoup.from_positions(np.concatenate([panel, second]) if copy else panel, two_sided=True,
                                          names=["panel"]),
              TriangleSoup.from_positions(box_triangles((0.45, 0.5, 0.2), (0.3, 0.3, 0.4)), two_sided=False,
                                          names=["box"])]
    return TriangleSoup.concatenate(parts)


VIEWS = {"front": ((2.6, -1.6, 1.2), (0.0, 0.0, 0.3)), "back": ((-2.4, -1.2, 1.1), (0.3, 0.0, 0.3))}


def camera(view: str) -> CameraParams:
    eye, target = VIEWS[view]
    return CameraParams(look_at(eye, target), width=40, height=26, clip_start=0.05)


def twin_pixels(result, soup, cam, delta) -> np.ndarray:
    """(H, W) bool, float64: the covered pixels inside a twin or inside their face and a copy."""
    view = to_camera_space(soup, cam)
    at = np.nonzero(result.coverage)
    out = np.zeros(result.coverage.shape, dtype=bool)
    out[at] = camera_twins(view.positions[view.casts].astype(np.float64), result.position[at],
                           result.normal[at], result.face_behind[at], delta)
    return out


@pytest.mark.parametrize("falloff", ["linear", "step"])
@pytest.mark.parametrize("view", ["front", "back"])
def test_twins_and_copies_match_float64_emulation(renderer, view, falloff):
    """The union camera pass against its float64 emulation times TWIN_OPEN at the pixels the
    float64 twin of the rule picks: on the wall (either side) and on the panel, nowhere else."""
    soup, cam = twin_scene(), camera(view)
    settings = BakeSettings(1.0, falloff)
    result = renderer.render(soup, cam, settings)
    twins = twin_pixels(result, soup, cam, settings.delta)
    want = union_emulation(result, soup, cam, settings) * np.where(twins, TWIN_OPEN, 1.0)
    diff = np.abs(result.accessibility - want)[result.coverage]
    assert twins.sum() > 60 and (twins.sum() < 0.5 * result.coverage.sum())
    assert (want[result.coverage & ~twins] < 0.9).sum() > 20   # the floor and box are occluded too
    assert diff.max() <= TOL.gl_vs_numpy, diff.max()


@pytest.mark.parametrize("falloff", ["linear", "step"])
def test_twins_as_other_objects_give_the_same_image(renderer, falloff):
    """The wall's two sides as one mesh or as two objects: the same image (Cycles does not care)."""
    cam, settings = camera("front"), BakeSettings(1.0, falloff)
    one = renderer.render(twin_scene(), cam, settings)
    two = renderer.render(twin_scene(split=True), cam, settings)
    assert (one.accessibility[one.coverage] < 0.6).sum() > 60
    assert np.abs(one.accessibility - two.accessibility).max() <= 1e-5


@pytest.mark.parametrize("falloff", ["linear", "step"])
@pytest.mark.parametrize("view", ["front", "back"])
def test_twins_without_image_atomics(renderer, view, falloff):
    """The union pass through the gather (GL 4.1, the gpu module) applies the same rule."""
    soup, cam = twin_scene(), camera(view)
    settings = BakeSettings(1.0, falloff)
    atomics = renderer.render(soup, cam, settings, PassOptions(union_path="atomics"))
    gather = renderer.render(soup, cam, settings, PassOptions(union_path="gather"))
    twins = twin_pixels(atomics, soup, cam, settings.delta)
    assert twins.sum() > 60
    assert np.abs(atomics.accessibility - gather.accessibility).max() <= TOL.gather_vs_camera


def halving(renderer, compensation: str) -> tuple[int, float]:
    """(pixels the float64 rule halves, the largest |image − TWIN_OPEN × the image without the
    wall's back side and the panel's copy| there) for the front view: the back side and the copy
    lie edge-on to the pixels they halve; they only occlude those of the other a little more (the
    wall's pixels near the panel: the union's overlap, the sum's second copy; 2.6e-4 measured)."""
    cam, settings = camera("front"), BakeSettings(1.0, "linear", compensation=compensation)
    full = renderer.render(twin_scene(), cam, settings)
    plain = renderer.render(twin_scene(back=False, copy=False), cam, settings)
    halved = twin_pixels(full, twin_scene(), cam, settings.delta) & plain.coverage
    return int(halved.sum()), float(np.abs(full.accessibility - TWIN_OPEN * plain.accessibility)[halved].max())


@pytest.mark.parametrize("compensation", ["union", "none", "objects"])
def test_twins_in_every_compensation(renderer, compensation):
    """Every compensation halves the wall's and the panel's pixels (per-object groups too: the
    wall's sides and the panel's copies are each in one object)."""
    pixels, worst = halving(renderer, compensation)
    assert pixels > 60 and worst <= 1e-3, (pixels, worst)


@pytest.mark.parametrize("view", ["front", "back"])
def test_sides_a_hair_apart_are_no_twins(renderer, view):
    """The wall's two sides 1e-4 δ apart (a thin leaf: above the G-buffer's rounding, below the
    edge-on threshold): Cycles' camera ray meets the nearer side and its AO rays never the other,
    so nothing is halved: the wall's pixels get what the one side alone gives them."""
    cam, settings = camera(view), BakeSettings(1.0, "linear")
    apart = renderer.render(twin_scene(gap=1e-4), cam, settings)
    one = renderer.render(twin_scene(gap=1e-4, back=view == "back", front=view == "front"), cam, settings)
    world = np.linalg.inv(camera_model.camera_from_world(cam))
    x = apart.position.astype(np.float64) @ world[0, :3] + world[0, 3]
    on_wall = apart.coverage & one.coverage & (np.abs(x) < 2e-4)
    assert on_wall.sum() > 40
    assert twin_pixels(apart, twin_scene(gap=1e-4), cam, 1.0)[on_wall].sum() == 0
    assert np.abs(apart.accessibility - one.accessibility)[on_wall].max() <= 1e-5
