"""Seeded fuzzing of the GLSL kernel against its float64 twin, and of the twin against the mpmath
oracle (tests/reference_integrals.py): triangles from 1e-7 δ to 1e7 δ, slivers, edge-on ones,
corners touching the receiver, triangles crossing the tangent plane, receivers 1e4 δ from the
origin. 10⁶ cases per falloff here (``-m slow``: 10⁷); the worst errors found are in
docs/design.md (What it computes) and their limits in tests/claims.py."""
from pathlib import Path

import numpy as np
import pytest

import claims
from aov_addon.core import kernel, precision, shader_source
from aov_addon.core.kernel_program import kernel_defines
from aov_addon.core.settings import BakeSettings
from test_union import idle

PROBES = Path(__file__).resolve().parent / "shaders"
CATEGORIES = ("random", "tiny", "sliver", "edge_on", "touching", "straddling", "far_receiver", "huge")
COLUMNS = 4096
# |GL − twin| on the same float32 inputs, per category and falloff: float32 arithmetic, cases at the
# edge-on threshold aside. Slivers (aspect 1e-6) and receivers a hair off a plane are
# ill-conditioned in float32; "touching" is a corner within 1e-9..1e-3 δ of the receiver on a
# triangle up to 100 δ across, whose plane float32 holds only to ε·size near it (the edge-on floor,
# kernel.edge_on_floor, takes the worst of it).
GL_VS_TWIN = claims.group("fuzz")      # "random.step": limit, ...


def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def fuzz_cases(rng, count):
    """(corners (k, 3, 3), receivers (k, 3), normals (k, 3), two_sided (k,), category (k,)) in units
    of δ, world space (the origin is the camera), float32 values held in float64; huge triangles
    are separate (``huge_cases``)."""
    k = count
    cat = rng.integers(0, len(CATEGORIES) - 1, k)
    n = unit(rng.normal(size=(k, 3)))
    x = np.zeros((k, 3))
    scale = 10.0 ** rng.uniform(-1.5, 1.5, k)
    scale[cat == 1] = 10.0 ** rng.uniform(-7, -1.5, (cat == 1).sum())
    centre = unit(rng.normal(size=(k, 3))) * rng.uniform(0, 1.5, (k, 1)) * np.maximum(scale, 0.3)[:, None]
    tri = centre[:, None] + rng.normal(size=(k, 3, 3)) * scale[:, None, None]
    s = cat == 2                                   # slivers: the third corner a hair off the edge
    t = rng.uniform(0, 1, s.sum())[:, None]
    tri[s, 2] = tri[s, 0] + t * (tri[s, 1] - tri[s, 0]) + rng.normal(size=(s.sum(), 3)) * 1e-6 * scale[s, None]
    e = cat == 3                                   # edge-on: the receiver in the plane, ± a hair
    m = unit(np.cross(tri[e, 1] - tri[e, 0], tri[e, 2] - tri[e, 0]))
    foot = tri[e].mean(axis=1) + rng.normal(size=(e.sum(), 3)) * scale[e, None]
    foot -= m * np.einsum("ki,ki->k", foot - tri[e, 0], m)[:, None]
    x[e] = foot + m * (rng.uniform(-1, 1, e.sum()) * 10.0 ** rng.uniform(-9, -3, e.sum()))[:, None]
    o = cat == 4                                   # touching: a corner within 1e-9..1e-3 of the receiver
    tri[o, 0] = x[o] + unit(rng.normal(size=(o.sum(), 3))) * 10.0 ** rng.uniform(-9, -3, (o.sum(), 1))
    st = cat == 5                                  # straddling the tangent plane
    tri[st, 0] += n[st] * np.abs(rng.normal(size=(st.sum(), 1))) * scale[st, None]
    tri[st, 1] -= n[st] * np.abs(rng.normal(size=(st.sum(), 1))) * scale[st, None]
    f = cat == 6                                   # the receiver 1e4 δ from the origin (the camera)
    offset = unit(rng.normal(size=(f.sum(), 3))) * 1e4
    x[f] += offset
    tri[f] += offset[:, None]
    two = rng.uniform(size=k) < 0.7
    return (tri.astype(np.float32).astype(np.float64), x.astype(np.float32).astype(np.float64),
            n.astype(np.float32).astype(np.float64), two, cat)


def twin(tri, x, n, two, falloff):
    """The float64 kernel on the same float32 inputs, with the GL's edge-on threshold."""
    return kernel.occlusion(tri - x[:, None], n, two, falloff, "exact", 4,
                            kernel.coplanar_threshold(np.linalg.norm(x, axis=1), 1.0))


def probe(ctx, tri, x, n, two, falloff):
    """(k,) the GLSL kernel of each case (fuzz_probe.frag), COLUMNS cases a row of 5 texels."""
    k = len(tri)
    rows = -(-k // COLUMNS)
    data = np.zeros((rows, 5, COLUMNS, 4), np.float32)
    flat = np.zeros((rows * COLUMNS, 5, 4), np.float32)
    flat[:k, :3, :3] = tri
    flat[:k, 3, :3] = x
    flat[:k, 3, 3] = two
    flat[:k, 4, :3] = n
    data[:] = flat.reshape(rows, COLUMNS, 5, 4).transpose(0, 2, 1, 3)
    prog = ctx.program(vertex_shader=shader_source.load("fullscreen.vert"),
                       fragment_shader=shader_source.load("fuzz_probe.frag", kernel_defines(BakeSettings(1.0, falloff)),
                                                          shader_dir=PROBES))
    cases = ctx.texture((COLUMNS, 5 * rows), 4, data.tobytes(), dtype="f4")
    cases.filter = (ctx.NEAREST, ctx.NEAREST)
    out = ctx.texture((COLUMNS, rows), 4, dtype="f4")
    fbo = ctx.framebuffer(color_attachments=[out])
    try:
        cases.use(0)
        prog["probe_cases"].value = 0
        prog["width"].value = COLUMNS
        fbo.use()
        vao = ctx.vertex_array(prog, [])
        vao.render(ctx.TRIANGLES, vertices=3)
        value = np.frombuffer(out.read(), dtype=np.float32).reshape(rows * COLUMNS, 4)[:k, 0]
        vao.release()
    finally:
        idle(ctx).use()
        for obj in (fbo, out, cases, prog):
            obj.release()
    return value.astype(np.float64)


def at_threshold(tri, x):
    """(k,) bool: the receiver's height above the plane is within 4× of the edge-on threshold, where
    the rule's step (0 on one side, the whole occlusion on the other) lets float32 and float64 take
    different sides: those cases are counted, not compared."""
    p = tri - x[:, None]
    m = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    m /= np.maximum(np.linalg.norm(m, axis=1, keepdims=True), 1e-300)
    h = np.abs(np.einsum("ki,ki->k", m, p[np.arange(len(p)), np.argmin((p * p).sum(axis=2), axis=1)]))
    edges = p - np.roll(p, 1, axis=1)
    floor = np.maximum(kernel.coplanar_threshold(np.linalg.norm(x, axis=1), 1.0),
                       kernel.edge_on_floor(np.einsum("kij,kij->ki", edges, edges).max(axis=1)))
    return (h > floor / 4) & (h < 4 * floor)


def run_fuzz(ctx, falloff, count, seed):
    """(|GL − twin| (k,), category (k,), GL (k,)) of the cases, 0 error where at_threshold."""
    rng = np.random.default_rng(seed)
    tri, x, n, two, cat = fuzz_cases(rng, count)
    got = probe(ctx, tri, x, n, two, falloff)
    want = twin(tri, x, n, two, falloff)
    return np.where(at_threshold(tri, x), 0.0, np.abs(got - want)), cat, got


def worst_over(ctx, falloff, seeds):
    """{category: worst |GL − twin|} over 10⁵ cases a seed; every value finite, in [0, 1]."""
    worst, occluding = {}, []
    for seed in seeds:
        err, cat, got = run_fuzz(ctx, falloff, 100_000, seed=seed)
        assert np.isfinite(got).all() and (got >= 0).all() and (got <= 1).all()
        occluding.append((got > 0.01).mean())
        for c in np.unique(cat):
            worst[CATEGORIES[c]] = max(worst.get(CATEGORIES[c], 0.0), float(err[cat == c].max()))
    assert min(occluding) > 0.08   # a tenth of the cases occlude visibly
    return worst


@pytest.mark.parametrize("falloff", ["step", "linear"])
def test_glsl_kernel_against_its_twin(gl_renderer, falloff):
    worst = worst_over(gl_renderer.ctx, falloff, range(100, 110))
    print(f"worst |GL - twin| over 10^6 {falloff} cases: {worst}")
    assert len(worst) == len(CATEGORIES) - 1
    assert all(worst[c] <= GL_VS_TWIN[f"{c}.{falloff}"] for c in worst), worst


@pytest.mark.slow
@pytest.mark.parametrize("falloff", ["step", "linear"])
def test_glsl_kernel_against_its_twin_on_ten_million_cases(gl_renderer, falloff):
    worst = worst_over(gl_renderer.ctx, falloff, range(1000, 1100))
    print(f"worst |GL - twin| over 10^7 {falloff} cases: {worst}")
    limits = {**GL_VS_TWIN, **claims.group("fuzz10")}   # the longer tails of 10⁷ cases
    assert all(worst[c] <= limits[f"{c}.{falloff}"] for c in worst), worst


def huge_cases(rng, count):
    """Triangles 1e2 δ to 1e7 δ across within δ of receivers at the origin."""
    n = unit(rng.normal(size=(count, 3)))
    scale = 10.0 ** rng.uniform(2, 7, count)
    h = rng.uniform(-0.9, 0.9, count)
    m = unit(rng.normal(size=(count, 3)))
    base = m * h[:, None]                        # the plane m·y = h passes within δ
    u = unit(np.cross(m, rng.normal(size=(count, 3))))
    v = np.cross(m, u)
    ang = rng.uniform(0, 2 * np.pi, (count, 3))
    corners = base[:, None] + scale[:, None, None] * (np.cos(ang)[..., None] * u[:, None] + np.sin(ang)[..., None] * v[:, None])
    return corners, n


@pytest.mark.parametrize("falloff", ["step", "linear"])
def test_huge_triangles_cut_for_the_glsl_kernel(gl_renderer, falloff):
    """A triangle 1e2 to 1e7 δ across through the receiver's δ-ball, cut as the passes cut it
    (``precision``): its float32 pieces through the GLSL kernel add up to the float64 kernel over
    the exact pieces (which tile the triangle: tests/test_precision.py)."""
    rng = np.random.default_rng(11)
    corners, n = huge_cases(rng, 300)

    def around_origin(centres, radii):
        d = np.linalg.norm(centres, axis=1) - radii
        return d, d > 1.01

    pieces, parent, _ = precision.split_far_triangles(corners, 1.0, around_origin)
    want = np.bincount(parent, weights=kernel.occlusion(pieces, n[parent], True, falloff), minlength=len(corners))
    p32 = pieces.astype(np.float32).astype(np.float64)
    got = probe(gl_renderer.ctx, p32, np.zeros((len(p32), 3)), n[parent], np.ones(len(p32), bool), falloff)
    total = np.bincount(parent, weights=got, minlength=len(corners))
    assert (want > 0.05).sum() > 30
    assert np.abs(total - want).max() <= 1e-3


@pytest.mark.parametrize("falloff", ["step", "linear"])
def test_twin_against_mpmath_on_random_cases(falloff):
    """The float64 twin against the mpmath oracle on 150 fuzz cases, leaving out receivers within
    1e-4 δ of a triangle's plane: there the edge-on conventions differ (the oracle's threshold is
    1e-5 δ whatever the triangle's size; the kernel's, kernel.edge_on_floor, follows its size)."""
    import reference_integrals as ri
    rng = np.random.default_rng(3 + (falloff == "linear"))
    tri, x, n, two, cat = fuzz_cases(rng, 600)
    p = tri - x[:, None]
    m = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    m /= np.linalg.norm(m, axis=1, keepdims=True)
    h = np.abs(np.einsum("ki,ki->k", m, p[np.arange(len(p)), np.argmin((p * p).sum(axis=2), axis=1)]))
    keep = np.nonzero((h > 1e-4) & (cat != CATEGORIES.index("far_receiver")))[0][:150]
    worst = 0.0
    for i in keep:
        want = ri.reference_occlusion(x[i], n[i], tri[i], 1.0, falloff)
        got = kernel.occlusion((tri[i] - x[i])[None], n[i][None], True, falloff)[0]
        worst = max(worst, abs(got - want))
    assert worst <= claims.limit("fuzz.twin_mpmath"), worst
