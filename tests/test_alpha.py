"""Alpha-masked occluders (``core/alpha.py``): a ray that meets a triangle is blocked only where its
material's alpha exceeds the ray's hashed threshold, and the triangle's analytic term is scaled by
the share of its rays it blocks. Against the float64 twin (gather), between the camera pass's two
routes, and invariants: alpha 1 is opaque bit for bit, alpha 0 is absent, a constant alpha scales a
lone card's occlusion, two layers pass (1 − α)² of the rays, pieces of huge triangles keep their UVs."""
import dataclasses

import numpy as np
import pytest

from aov_addon.core import alpha as alpha_mod
from aov_addon.core.alpha import AlphaImage, TriangleAlpha
from aov_addon.core.gather import GatherRenderer, gather_numpy
from aov_addon.core.gather_plan import Occluders
from aov_addon.core.pass_options import PassOptions
from aov_addon.core.settings import BakeSettings
from aov_addon.core.soup import CameraParams, TriangleSoup

FALLOFFS = ("step", "linear")
DELTA = 0.5


def card(z, size=1.0, uv_scale=1.0):
    """A square card at height z facing up: two triangles and their corner UVs."""
    h = size / 2
    a, b, c, d = [-h, -h, z], [h, -h, z], [h, h, z], [-h, h, z]
    s = uv_scale
    return [[a, b, c], [a, c, d]], [[[0, 0], [s, 0], [s, s]], [[0, 0], [s, s], [0, s]]]


def leaf(h=32, w=32):
    yy, xx = np.mgrid[0:h, 0:w]
    inside = ((xx + 0.5 - w / 2) / (w * 0.4)) ** 2 + ((yy + 0.5 - h / 2) / (h * 0.25)) ** 2
    return np.clip(1.5 - inside, 0.0, 1.0).astype(np.float32)   # a soft edge: fractional alpha


def with_alpha(soup, alpha):
    return dataclasses.replace(soup, alpha=alpha, casts=np.ones(len(soup), bool))


def floor():
    p = np.array([[[-1, -1, 0], [1, -1, 0], [1, 1, 0]], [[-1, -1, 0], [1, 1, 0], [-1, 1, 0]]], float)
    return TriangleSoup.from_positions(p, names=("floor",))


def layered_soup(images=None, factors=(1, 1, 0.5, 0.5), clips=(-1, -1, -1, -1)):
    """A leaf card (image 0) over the floor, a half-transparent card above it (constant 0.5)."""
    p1, uv1 = card(0.2)
    p2, uv2 = card(0.35, 0.8)
    cards = TriangleSoup.from_positions(np.array(p1 + p2, float), names=("cards",))
    alpha = TriangleAlpha(np.array(uv1 + uv2, float), [0, 0, -1, -1], factors, clips,
                          [AlphaImage(leaf())] if images is None else images)
    return TriangleSoup.concatenate([floor(), with_alpha(cards, alpha)])


def receivers():
    g = np.linspace(-0.6, 0.6, 9)
    pos = np.c_[np.stack(np.meshgrid(g, g), -1).reshape(-1, 2), np.zeros(81)]
    return pos, np.tile([0.0, 0.0, 1.0], (81, 1))


def top_camera(size=40):
    m = np.eye(4)
    m[2, 3] = 3.0
    return CameraParams(m, "ORTHO", ortho_scale=2.2, width=size, height=size, clip_start=0.1, clip_end=10.0)


@pytest.fixture
def renderers(renderer):
    """The shared camera pass renderer (conftest.py: one GL context in the process) and a gather."""
    return renderer, GatherRenderer(renderer.ctx)


def test_hash_and_sampling_twins():
    # PCG of known values (the GLSL's aov_pcg is the same arithmetic; the gather test below
    # compares the two through whole bakes)
    def pcg(v):   # the reference PCG hash (O'Neill's RXS-M-XS), in Python's integers
        state = (v * 747796405 + 2891336453) % 2**32
        word = (((state >> ((state >> 28) + 4)) ^ state) * 277803737) % 2**32
        return (word >> 22) ^ word
    values = [0, 1, 12345, 2**24 - 1, 2**32 - 1]
    assert alpha_mod.pcg(np.array(values)).tolist() == [pcg(v) for v in values]
    xi = alpha_mod.thresholds(np.arange(64), 256)
    assert xi.min() >= 0.0 and xi.max() < 1.0 and abs(xi.mean() - 0.5) < 0.01
    # bilinear between texel centres, wrapping (REPEAT), clamped (EXTEND), zero outside (CLIP)
    img = np.arange(12, dtype=np.float32).reshape(3, 4)
    for ext, want in (("REPEAT", (img[0, 0] + img[0, 3]) / 2), ("EXTEND", img[0, 0]), ("CLIP", img[0, 0] / 2)):
        texels, table = alpha_mod.image_table([AlphaImage(img, extension=ext)])
        got = alpha_mod.image_alpha(texels, table, np.array([0]), np.array([[0.0, 0.5 / 3]]))
        assert got[0] == pytest.approx(want)


@pytest.mark.parametrize("falloff", FALLOFFS)
def test_gather_equals_float64_twin(renderers, falloff):
    _, gather = renderers
    soup = layered_soup()
    pos, nrm = receivers()
    s = BakeSettings(DELTA, falloff)
    occ = Occluders.from_soup(soup, s)
    gl = gather.run(pos, nrm, occ, s).accessibility
    ref = gather_numpy(pos, nrm, occ, s)
    opaque = gather_numpy(pos, nrm, Occluders.from_soup(dataclasses.replace(soup, alpha=None), s), s)
    assert np.abs(gl - ref).max() <= 1e-4
    assert (ref - opaque).max() > 0.1        # the alpha lets light through
    again = gather.run(pos, nrm, occ, s).accessibility
    assert np.array_equal(gl, again)         # same bits twice


@pytest.mark.parametrize("falloff", FALLOFFS)
def test_camera_routes_agree_and_see_through(renderers, falloff):
    camera, _ = renderers
    soup = layered_soup()
    s = BakeSettings(DELTA, falloff)
    a = camera.render(soup, top_camera(), s, PassOptions(union_path="atomics"))
    b = camera.render(soup, top_camera(), s, PassOptions(union_path="gather"))
    assert np.abs(a.accessibility - b.accessibility)[a.coverage].max() <= 1e-4
    # the G-buffer sees through the top card where its alpha is 0.5 or less: the floor and the
    # leaf card receive there (a constant 0.5 card is seen through everywhere)
    z = a.position[..., 2][a.coverage]
    assert np.abs(z - (-3.0 + 0.35)).min() > 1e-3
    assert np.isclose(z, -3.0 + 0.2, atol=1e-4).any() and np.isclose(z, -3.0, atol=1e-4).any()


@pytest.mark.parametrize("falloff", FALLOFFS)
def test_opaque_and_transparent_limits(renderers, falloff):
    camera, gather = renderers
    s = BakeSettings(DELTA, falloff)
    ones = [AlphaImage(np.ones((8, 8), np.float32))]
    opaque_alpha = layered_soup(ones, factors=(1, 1, 1, 1))
    plain = dataclasses.replace(opaque_alpha, alpha=None)
    cam = top_camera()
    # an image of alpha 1 everywhere blocks every ray it meets: the opaque bake, bit for bit (each
    # triangle its own prism: an alpha-masked one is never part of a coplanar quad)
    solo = PassOptions(quad_pairs=False)
    assert np.array_equal(camera.render(opaque_alpha, cam, s, solo).accessibility,
                          camera.render(plain, cam, s, solo).accessibility)
    pos, nrm = receivers()
    assert np.array_equal(gather.run(pos, nrm, Occluders.from_soup(opaque_alpha, s), s).accessibility,
                          gather.run(pos, nrm, Occluders.from_soup(plain, s), s).accessibility)
    # alpha 0 (a constant): the card is not there at all
    gone = layered_soup(ones, factors=(0, 0, 0, 0))
    assert not gone.casts[2:].any()
    alone = floor()
    assert np.array_equal(gather.run(pos, nrm, Occluders.from_soup(gone, s), s).accessibility,
                          gather.run(pos, nrm, Occluders.from_soup(alone, s), s).accessibility)


@pytest.mark.parametrize("falloff", FALLOFFS)
def test_constant_alpha_scales_and_layers_multiply(renderers, falloff):
    _, gather = renderers
    s = BakeSettings(DELTA, falloff)
    p, uv = card(0.15, 2.0)
    pos, nrm = receivers()
    cards = TriangleSoup.from_positions(np.array(p, float))
    full = 1.0 - gather.run(pos, nrm, Occluders.from_soup(cards, s), s).accessibility
    for a in (0.25, 0.5, 0.75):
        one = with_alpha(cards, TriangleAlpha(np.array(uv, float), [-1, -1], [a, a], [-1, -1]))
        occ = 1.0 - gather.run(pos, nrm, Occluders.from_soup(one, s), s).accessibility
        # a lone card of alpha a: a times the opaque card's occlusion, to the ray estimate's error
        # (alpha.thresholds: 0.036 RMS of the rays a card meets)
        assert np.abs(occ - a * full).max() <= 0.1 * full.max()
        assert abs(occ.mean() / full.mean() - a) <= 0.05
        # two coincident copies pass (1 − a)² of the rays: occlusion 1 − (1 − a)² of the opaque
        two = TriangleSoup.concatenate([one, one])
        occ2 = 1.0 - gather.run(pos, nrm, Occluders.from_soup(two, s), s).accessibility
        assert abs(occ2.mean() / full.mean() - (1.0 - (1.0 - a) ** 2)) <= 0.08


@pytest.mark.parametrize("falloff", FALLOFFS)
def test_huge_card_pieces_keep_their_uvs(renderers, falloff):
    camera, gather = renderers
    s = BakeSettings(DELTA, falloff)
    # a card 400 δ across (cut into pieces by core/precision.py) with a repeating stripe image
    p, uv = card(0.2, 200.0, uv_scale=100.0)
    stripes = np.zeros((4, 4), np.float32)
    stripes[:, :2] = 1.0
    big = with_alpha(TriangleSoup.from_positions(np.array(p, float)),
                     TriangleAlpha(np.array(uv, float), [0, 0], [1, 1], [0.5, 0.5], [AlphaImage(stripes, nearest=True)]))
    soup = TriangleSoup.concatenate([floor(), big])
    pos, nrm = receivers()
    occ = Occluders.from_soup(soup, s)
    gl = gather.run(pos, nrm, occ, s).accessibility
    ref = gather_numpy(pos, nrm, occ, s)
    # the twin's card is whole; the GL gather's pieces each scale their analytic term by their own
    # share of blocked rays: equal in expectation, apart by the ray estimate's error at the seams
    # (UVs of the pieces gone wrong would move the stripes: differences of 0.1 and more)
    assert np.abs(gl - ref).max() <= 0.015
    a = camera.render(soup, top_camera(), s, PassOptions(union_path="atomics"))
    b = camera.render(soup, top_camera(), s, PassOptions(union_path="gather"))
    # the camera pass cuts the card by distance from the eye, the gather by cell: other pieces
    assert np.abs(a.accessibility - b.accessibility)[a.coverage].max() <= 0.03
    assert a.coverage.sum() > 0


def test_alpha_needs_the_union_rule(renderers):
    _, gather = renderers
    s = BakeSettings(DELTA, "step", compensation="objects")
    pos, nrm = receivers()
    result = gather.run(pos, nrm, Occluders.from_soup(layered_soup(), s), s)
    assert alpha_mod.ALPHA_NEEDS_UNION in result.stats["warnings"]


def test_the_preview_sees_the_alpha(renderers):
    """The viewport preview (core/viewport.render_preview) bakes the alpha like the camera pass: at
    full resolution bit for bit, upsampled from a quarter of the pixels against the full G-buffer
    (which sees through the top card) close to it, and far from the cards taken as opaque."""
    from aov_addon.core.viewport import render_preview
    camera, _ = renderers
    soup = layered_soup()
    s = BakeSettings(DELTA, "step")
    cam = top_camera(64)
    full = camera.render(soup, cam, s)
    one, _ = render_preview(camera, soup, cam, s, 1)
    assert np.array_equal(one, full.accessibility)
    half, _ = render_preview(camera, soup, cam, s, 2)
    opaque, _ = render_preview(camera, dataclasses.replace(soup, alpha=None), cam, s, 2)
    cov = full.coverage
    near = np.abs(half - full.accessibility)[cov].mean()
    assert near <= 0.02
    assert np.abs(opaque - full.accessibility)[cov].mean() >= 3.0 * near


def test_large_images_are_shrunk_keeping_their_coverage():
    """An image over IMAGE_SIDE_MAX a side is box-filtered down (its mean alpha kept), and images
    together over IMAGE_TEXELS_MAX are halved until they fit the texel table."""
    rng = np.random.default_rng(5)
    big = (rng.random((3000, 5000)) < 0.3).astype(np.float32)
    small = alpha_mod.shrunk(big)
    assert max(small.shape) <= alpha_mod.IMAGE_SIDE_MAX and small.shape == (1000, 1667)
    # blocks of 3 × 3: the mean over the image is kept but for the padded last column
    assert abs(float(small[:, :-1].mean()) - float(big[:, :4998].mean())) <= 1e-6
    assert np.array_equal(alpha_mod.shrunk(big[:64, :64]), big[:64, :64])
    many = [AlphaImage(np.ones((2048, 2048), np.float32))] * 10
    fitted = alpha_mod.fit_images(many)
    assert sum(i.pixels.size for i in fitted) <= alpha_mod.IMAGE_TEXELS_MAX
    assert all(float(i.pixels.mean()) == 1.0 for i in fitted)
