"""The gather pass (receivers that are not pixels) against the float64 numpy kernel, and its grid,
chunking, inside test and limits. No Blender needed."""
import numpy as np
import pytest

import claims

from aov_addon.core import shader_source
from aov_addon.core.enclosure import ball_solid_angle, surface_labels
from aov_addon.core.gather import GatherRenderer, gather_numpy
from aov_addon.core.gather_plan import Occluders, plan_chunks
from aov_addon.core.gl_context import check_errors
from aov_addon.core.kernel_program import kernel_defines
from aov_addon.core.settings import BakeSettings
from aov_addon.core.soup import TriangleSoup
from aov_addon.core.tolerance import TOL
from geometry import box_triangles, boxes_soup, point_triangle_distance, quad_triangles


@pytest.fixture(scope="module")
def gather(gl_renderer):
    """A gather renderer on the session's GL context."""
    return GatherRenderer(gl_renderer.ctx)


@pytest.fixture
def g(gather):
    check_errors(gather.ctx, "left by an earlier test")
    yield gather
    check_errors(gather.ctx, "left by this test")


def boxes_receivers(n=160, seed=3):
    """Receivers on the floor (some under the boxes), on box faces, inside a box, tilted ones."""
    rng = np.random.default_rng(seed)
    pos = np.c_[rng.uniform(-2.5, 2.5, n), rng.uniform(-2.0, 2.0, n), np.zeros(n)]
    nrm = np.tile([0.0, 0.0, 1.0], (n, 1))
    # 16 inside box0 (centre (0, 0, 0.5), size 1): a floor patch under it and points within it
    pos[:8, :2] = rng.uniform(-0.45, 0.45, (8, 2))
    pos[8:16] = np.c_[rng.uniform(-0.4, 0.4, (8, 2)), rng.uniform(0.1, 0.9, 8)]
    # 16 on box0's +x face, normal +x
    pos[16:32] = np.c_[np.full(16, 0.5), rng.uniform(-0.45, 0.45, 16), rng.uniform(0.05, 0.95, 16)]
    nrm[16:32] = [1.0, 0.0, 0.0]
    # 16 with tilted normals above the floor
    t = rng.normal(size=(16, 3))
    t[:, 2] = np.abs(t[:, 2]) + 0.3
    nrm[32:48] = t / np.linalg.norm(t, axis=1)[:, None]
    pos[32:48, 2] = rng.uniform(0.05, 0.6, 16)
    return pos, nrm


@pytest.mark.parametrize("falloff,rule,compensation", [
    ("linear", "exact", "objects"), ("step", "exact", "objects"), ("linear", "exact", "none"),
    ("linear", "paper", "objects"), ("step", "split", "none"), ("linear", "quadrature", "objects"),
    ("linear", "exact", "union"), ("step", "exact", "union")])
def test_gl_gather_matches_numpy(g, falloff, rule, compensation):
    soup = boxes_soup()
    settings = BakeSettings(1.0, falloff, rule, compensation=compensation)
    occ = Occluders.from_soup(soup, settings)
    pos, nrm = boxes_receivers()
    got = g.run(pos, nrm, occ, settings, max_receivers=40, max_work=3000).accessibility
    want = gather_numpy(pos, nrm, occ, settings)
    assert np.abs(got - want).max() <= TOL.gl_vs_numpy
    assert (want < 0.9).sum() > 20 and (want > 0.999).sum() > 5   # real occlusion and open floor


def test_receivers_inside_closed_boxes_are_dark(g):
    """No light leaks: a floor point under a crate, and points inside it, see its walls from inside."""
    soup = boxes_soup()
    settings = BakeSettings(2.0, "step")
    occ = Occluders.from_soup(soup, settings)
    pos, nrm = boxes_receivers()
    inside = g.run(pos[:16], nrm[:16], occ, settings).accessibility
    leaky = g.run(pos[:16], nrm[:16], occ, settings, inside_test=False).accessibility
    # box0 is a unit cube and δ = 2 > its diagonal: every ray from inside hits it within δ
    assert inside.max() < 1e-3
    assert leaky.min() > 0.9  # without the test box0's walls face away: only the other boxes count
    # visible receivers (on the box's outer face, on the open floor) are unchanged by the test
    floor = pos[48:]
    clear = np.all([np.abs(floor[:, :2] - c).max(axis=1) > 0.8 for c in ((0, 0), (1.5, 0.25), (-1.25, 1.0))],
                   axis=0)
    visible = np.r_[np.arange(16, 32), 48 + np.nonzero(clear)[0]]
    assert len(visible) > 60
    outside = g.run(pos[visible], nrm[visible], occ, settings).accessibility
    plain = g.run(pos[visible], nrm[visible], occ, settings, inside_test=False).accessibility
    assert np.abs(outside - plain).max() <= TOL.gl_vs_numpy


def test_no_occluders_within_delta_is_exactly_one(g):
    soup = boxes_soup()
    settings = BakeSettings(0.25, "linear")
    occ = Occluders.from_soup(soup, settings)
    pos = np.array([[3.0, 3.0, 0.0], [3.5, -3.5, 0.0], [-3.9, 0.0, 0.0], [3.0, 3.0, 5.0]])
    nrm = np.tile([0.0, 0.0, 1.0], (4, 1))
    got = g.run(pos, nrm, occ, settings).accessibility
    assert got.dtype == np.float32 and (got == 1.0).all()
    empty = Occluders.from_soup(TriangleSoup.empty())
    assert (g.run(pos, nrm, empty, settings).accessibility == 1.0).all()


def test_receiver_is_its_own_occluder(g):
    """A bowl (open box, two-sided) darkens the inside of its own floor and walls."""
    bowl = box_triangles((0, 0, 0.5), (1, 1, 1))
    bowl = bowl[[i for i in range(12) if i not in (2, 3)]]    # drop the top (z = 1) face
    soup = TriangleSoup.from_positions(bowl, two_sided=True, names=["bowl"])
    settings = BakeSettings(0.75, "linear")
    occ = Occluders.from_soup(soup, settings)
    pos = np.array([[0.0, 0.0, 0.0], [0.3, 0.3, 0.0], [0.5, 0.0, 0.5], [0.45, 0.45, 0.02]])
    nrm = np.array([[0, 0, 1.0], [0, 0, 1.0], [-1.0, 0, 0], [0, 0, 1.0]])
    got = g.run(pos, nrm, occ, settings).accessibility
    want = gather_numpy(pos, nrm, occ, settings)
    assert np.abs(got - want).max() <= TOL.gl_vs_numpy
    assert want[3] < want[1] < want[0] < 1.0   # darker towards the bowl's corner


def test_same_bits_twice_and_chunking_only_rounds(g):
    soup = boxes_soup()
    settings = BakeSettings(1.0, "linear")
    occ = Occluders.from_soup(soup, settings)
    pos, nrm = boxes_receivers(400, seed=7)
    a = g.run(pos, nrm, occ, settings).accessibility
    b = g.run(pos, nrm, occ, settings).accessibility
    assert a.tobytes() == b.tobytes()
    c = g.run(pos, nrm, occ, settings, max_receivers=17, max_refs=64, max_work=500, cell_factor=0.3)
    assert c.stats["chunks"] > 10 and c.stats["draws"] >= c.stats["chunks"]
    assert np.abs(c.accessibility - a).max() <= 1e-5  # only the chunk origins' float32 rounding


def test_cell_lists_hold_every_triangle_within_reach():
    """Brute force: each receiver's cell lists every triangle whose exact point–triangle distance
    is within δ, for random triangles of all sizes and orientations."""
    rng = np.random.default_rng(11)
    centres = rng.uniform(-3, 3, (300, 3))
    scale = rng.choice([0.05, 0.3, 2.0, 6.0], 300)[:, None, None]
    tris = centres[:, None, :] + rng.normal(size=(300, 3, 3)) * scale
    soup = TriangleSoup.from_positions(tris)
    settings = BakeSettings(0.5, "step")
    occ = Occluders.from_soup(soup, settings)
    pos = rng.uniform(-3, 3, (500, 3))
    listed = np.zeros((len(pos), len(occ)), dtype=bool)
    chunks = list(plan_chunks(pos, occ, settings, max_receivers=64, max_refs=2000))
    assert len(chunks) > 5
    for chunk in chunks:
        for r, cell in zip(chunk.receivers, chunk.receiver_cell):
            s, n = chunk.cell_start[cell], chunk.cell_count[cell]
            listed[r, chunk.triangles[chunk.refs[s:s + n]]] = True
    dist = point_triangle_distance(pos, occ.positions)
    need = dist <= settings.delta
    assert need.sum() > 200
    assert not (need & ~listed).any()
    # and the lists are not the whole scene
    assert listed.mean() < 0.5


def test_chunks_respect_memory_for_a_million_receivers():
    """A 1M-vertex bake: every chunk's GPU tables stay within the default budget (128 MB); here four
    chunks of about 24 MB (docs/design.md's numbers; the plan is deterministic)."""
    side = 1000
    xs = np.linspace(-5, 5, side)
    pos = np.stack(np.meshgrid(xs, xs, indexing="ij"), axis=-1).reshape(-1, 2)
    pos = np.c_[pos, np.zeros(len(pos))]
    tris = np.concatenate([box_triangles((x, y, 0.25), (0.5, 0.5, 0.5)) for x in range(-4, 5, 2)
                           for y in range(-4, 5, 2)] + [quad_triangles((0, 0, 0), 5, 5)])
    occ = Occluders.from_soup(TriangleSoup.from_positions(tris))
    settings = BakeSettings(0.5, "linear")
    peak, total, count = 0, 0, 0
    for chunk in plan_chunks(pos, occ, settings):
        peak = max(peak, chunk.gpu_bytes)
        total += len(chunk.receivers)
        count += 1
    assert total == len(pos) and count == 4
    # receivers dominate here: at most 2^18 a chunk × 36 bytes, plus the lists
    assert peak <= 128 << 20 and peak <= claims.limit("gather.million_mb") * 2**20, peak / 2**20


def test_dense_occluders_split_by_bytes():
    """Many triangles per cell: chunks are cut by the byte budget, never one huge upload."""
    rng = np.random.default_rng(5)
    centres = rng.uniform(-1, 1, (20000, 3))
    tris = centres[:, None, :] + rng.normal(size=(20000, 3, 3)) * 0.02
    occ = Occluders.from_soup(TriangleSoup.from_positions(tris))
    pos = rng.uniform(-1, 1, (20000, 3))
    settings = BakeSettings(0.2, "step")
    budget = 4 << 20
    chunks = list(plan_chunks(pos, occ, settings, max_bytes=budget))
    assert len(chunks) > 3
    assert max(c.gpu_bytes for c in chunks) <= budget
    assert sum(len(c.receivers) for c in chunks) == len(pos)


def test_cancel_releases_everything(g, monkeypatch):
    """Closing the steps mid-chunk releases every texture and framebuffer the gather made (the
    chunk's tables and state targets are live at that moment) and leaves no GL error."""
    soup = boxes_soup()
    settings = BakeSettings(1.0, "linear")
    occ = Occluders.from_soup(soup, settings)
    pos, nrm = boxes_receivers(300)
    g.run(pos[:5], nrm[:5], occ, settings)            # the kept edge table exists before counting
    made = []
    context = type(g.ctx)
    for name in ("texture", "framebuffer"):
        original = getattr(context, name)

        def tracked(self, *args, _original=original, **kw):
            obj = _original(self, *args, **kw)
            made.append(obj)
            return obj
        monkeypatch.setattr(context, name, tracked)
    steps = g.steps(pos, nrm, occ, settings, max_receivers=30)
    next(steps)
    next(steps)
    live = [obj for obj in made if type(obj.mglo).__name__ != "InvalidObject"]
    assert len(live) >= 9, len(live)                  # five tables, four state targets, two fbos
    steps.close()
    monkeypatch.undo()
    assert [obj for obj in made if type(obj.mglo).__name__ != "InvalidObject"] == []
    check_errors(g.ctx, "after a cancelled gather")
    assert g.run(pos[:5], nrm[:5], occ, settings).accessibility.shape == (5,)


def test_invalid_receivers_never_give_nan(g):
    soup = boxes_soup()
    settings = BakeSettings(1.0, "linear")
    occ = Occluders.from_soup(soup, settings)
    pos = np.array([[0.0, -0.8, 0.0], [np.nan, 0, 0], [0.0, -0.8, 0.0], [0.0, -0.8, 0.0]])
    nrm = np.array([[0, 0, 1.0], [0, 0, 1.0], [0, 0, 0.0], [np.inf, 0, 0]])
    got = g.run(pos, nrm, occ, settings, active=[True, True, True, True]).accessibility
    assert np.isfinite(got).all() and got[0] < 1.0 and (got[1:] == 1.0).all()
    off = g.run(pos[:1], nrm[:1], occ, settings, active=[False]).accessibility
    assert off[0] == 1.0


# -- the inside test ---------------------------------------------------------------------------

def _monte_carlo_solid_angle(tri, n=300000, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    a, b, c = tri
    e1, e2 = b - a, c - a
    pv = np.cross(d, e2)
    det = pv @ e1
    tv = -a
    u = (pv @ tv) / det
    qv = np.cross(tv, e1)
    v = (d @ qv) / det
    t = (e2 @ qv) / det
    hit = (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0) & (t < 1)
    h = np.cross(e1, e2) @ a
    return np.sign(h) * 4 * np.pi * hit.mean(), 4 * np.pi * np.sqrt(hit.mean() * (1 - hit.mean()) / n)


def test_ball_solid_angle_against_monte_carlo():
    rng = np.random.default_rng(2)
    tris = rng.uniform(-1.3, 1.3, (12, 3, 3))
    got = ball_solid_angle(tris)
    assert (np.abs(got) > 0.05).sum() >= 8
    for tri, value in zip(tris, got):
        mc, sigma = _monte_carlo_solid_angle(tri)
        assert abs(value - mc) <= 5 * sigma + 1e-3


@pytest.mark.parametrize("centre,size,inside", [
    ((0.1, 0.0, 0.0), (0.5, 0.6, 0.7), True),     # the whole box within the ball
    ((0.6, 0.0, 0.0), (0.5, 0.6, 0.7), False),
    ((0.2, 0.0, 0.0), (1.5, 1.6, 3.7), True),     # walls partly beyond the ball
    ((1.0, 0.0, 0.0), (1.5, 1.6, 3.7), False),
    ((0.0, 0.0, 0.0), (1.9, 1.9, 1.9), True),
])
def test_local_solid_angle_decides_inside(centre, size, inside):
    """Ω(S ∩ B)/4π = [x ∈ V] − f: positive inside a closed surface, ≤ 0 outside."""
    value = ball_solid_angle(box_triangles(centre, size)).sum() / (4 * np.pi)
    assert (value > TOL.inside_threshold) == inside
    if inside:
        assert value > 0.1
    else:
        assert value <= 1e-9


def test_glsl_solid_angle_matches_numpy(gl_renderer):
    ctx = gl_renderer.ctx
    defines = kernel_defines(BakeSettings(1.0, "step"))
    head = "#version 410 core\n" + "\n".join(shader_source.format_define(k, v) for k, v in defines.items() if v is not False)
    frag = (head + "\n" + shader_source.load("aov_kernel.glsl", version=None)
            + shader_source.load("aov_inside.glsl", version=None) + """
uniform sampler2D tris;
out vec4 value;
void main() {
    int i = int(gl_FragCoord.x);
    vec3 a = texelFetch(tris, ivec2(0, i), 0).xyz;
    vec3 b = texelFetch(tris, ivec2(1, i), 0).xyz;
    vec3 c = texelFetch(tris, ivec2(2, i), 0).xyz;
    value = vec4(aov_ball_solid_angle(a, b, c));
}
""")
    prog = ctx.program(vertex_shader=shader_source.load("fullscreen.vert"), fragment_shader=frag)
    rng = np.random.default_rng(9)
    tris = np.concatenate([rng.uniform(-1.3, 1.3, (200, 3, 3)), box_triangles((0.2, 0, 0), (1.5, 1.6, 3.7))])
    data = np.zeros((len(tris), 3, 4), dtype=np.float32)
    data[:, :, :3] = tris
    tex = ctx.texture((3, len(tris)), 4, data.tobytes(), dtype="f4")
    out = ctx.texture((len(tris), 1), 1, dtype="f4")
    fbo = ctx.framebuffer(color_attachments=[out])
    vao = ctx.vertex_array(prog, [])
    tex.use(0)
    prog["tris"].value = 0
    fbo.use()
    vao.render(ctx.TRIANGLES, vertices=3)
    got = np.frombuffer(out.read(), dtype=np.float32)
    gl_renderer.release((vao, fbo, out, tex, prog))
    want = ball_solid_angle(tris.astype(np.float32).astype(np.float64))
    assert np.abs(got - want).max() <= 1e-4 * 4 * np.pi


def test_surface_labels_split_closed_parts():
    a = box_triangles((0, 0, 0), (1, 1, 1))
    b = box_triangles((3, 0, 0), (1, 1, 1))
    floor = quad_triangles((0, 0, -0.5), 5, 5)
    tris = np.concatenate([a, b, floor])
    obj = np.r_[np.zeros(24), np.ones(2)].astype(int)           # a and b are one object
    one_sided = np.r_[np.ones(24, bool), np.zeros(2, bool)]
    labels = surface_labels(tris, obj, one_sided)
    assert len(set(labels[:12])) == 1 and len(set(labels[12:24])) == 1
    assert labels[0] != labels[12] and (labels[24:] == -1).all()


def test_receivers_on_another_objects_face_are_occluded_by_it(g):
    """Cycles' rays that start on a face hit it: a floor point on a crate's coincident bottom face,
    or on a coincident plane of another object, is black; its own faces never count so."""
    crate = box_triangles((0, 0, 0.5), (4, 4, 1))              # larger than δ: walls far away
    floor = quad_triangles((0, 0, 0), 6, 6)
    other = quad_triangles((5, 0, 0), 2, 2)                     # coincident with the floor's edge
    soup = TriangleSoup.concatenate([
        TriangleSoup.from_positions(floor, two_sided=True, names=["floor"]),
        TriangleSoup.from_positions(crate, two_sided=False, names=["crate"]),
        TriangleSoup.from_positions(other, two_sided=True, names=["other"])])
    settings = BakeSettings(0.5, "step")
    occ = Occluders.from_soup(soup, settings)
    pos = np.array([[0.3, 0.2, 0.0], [5.5, 0.5, 0.0], [0.0, -4.0, 0.0], [0.0, 2.0, 0.5], [0.3, -2.0, 0.0]])
    nrm = np.array([[0, 0, 1.0], [0, 0, 1.0], [0, 0, 1.0], [0, 1.0, 0], [0, 0, -1.0]])
    own = np.array([0, 0, 0, 1, 1])      # floor, floor, floor, crate side, crate bottom
    got = g.run(pos, nrm, occ, settings, receiver_object=own).accessibility
    want = gather_numpy(pos, nrm, occ, settings, receiver_object=own)
    assert np.abs(got - want).max() <= TOL.gl_vs_numpy
    assert got[0] == 0.0 and got[1] == 0.0          # under the crate; on the other plane
    assert got[2] == 1.0 and got[3] == 1.0          # open floor; the crate's own side face
    assert got[4] == 0.0                            # the crate's bottom lies on the floor
    # without object information the rule is off (camera G-buffer receivers)
    off = g.run(pos, nrm, occ, settings).accessibility
    assert off[0] == 1.0 and off[1] == 1.0


def test_long_cell_lists_are_walked_to_the_end(g):
    """Thousands of triangles within δ of each receiver (a dense mesh): the walk spans many draws
    and every entry counts (Mesa's llvmpipe silently stops a shader's loops after 65535 iterations,
    which cut such sums short before the walk was split into bounded draws)."""
    rng = np.random.default_rng(8)
    n = 6000
    centres = np.c_[rng.uniform(-0.5, 0.5, (n, 2)), rng.uniform(0.05, 0.6, n)]
    tris = centres[:, None, :] + rng.normal(size=(n, 3, 3)) * 0.01
    soup = TriangleSoup.from_positions(tris, two_sided=True)
    settings = BakeSettings(1.0, "linear", compensation="none")
    occ = Occluders.from_soup(soup, settings)
    pos = np.array([[0.0, 0.0, 0.0], [0.3, -0.2, 0.0], [-0.4, 0.4, 0.0], [0.9, 0.9, 0.0]])
    nrm = np.tile([0.0, 0.0, 1.0], (4, 1))
    res = g.run(pos, nrm, occ, settings)
    assert res.stats["draws"] >= 3 and res.stats["pairs"] >= 4 * 5000
    want = gather_numpy(pos, nrm, occ, settings)
    assert np.abs(res.accessibility - want).max() <= TOL.gl_vs_numpy
    assert 0.05 < want.min() and want[:3].max() < 0.95   # partial: neither empty nor saturated


def test_grid_kept_for_unchanged_receivers_and_geometry(g, monkeypatch):
    """A second bake of the same receivers and occluders reuses the binned grid (same bits, also for
    the other falloff); moved geometry or receivers bin again; a grid over the budget is not kept."""
    from aov_addon.core import gather_plan
    soup = boxes_soup()
    settings = BakeSettings(1.0, "linear")
    occ = Occluders.from_soup(soup, settings)
    pos, nrm = boxes_receivers(200, seed=5)
    gather_plan.clear_plans()
    first = g.run(pos, nrm, occ, settings)
    again = g.run(pos, nrm, occ, settings)
    assert not first.stats["plan_reused"] and again.stats["plan_reused"]
    assert first.accessibility.tobytes() == again.accessibility.tobytes()
    step = g.run(pos, nrm, occ, BakeSettings(1.0, "step"))
    assert step.stats["plan_reused"]
    cold_step = g.run(pos, nrm, occ, BakeSettings(1.0, "step"), max_refs=gather_plan.MAX_CHUNK_REFS - 1)
    assert not cold_step.stats["plan_reused"]
    assert step.accessibility.tobytes() == cold_step.accessibility.tobytes()
    moved = Occluders(occ.positions + [0.0, 0.0, 0.1], occ.two_sided, occ.object_index, occ.surface)
    assert not g.run(pos, nrm, moved, settings).stats["plan_reused"]
    assert not g.run(pos + [0.01, 0.0, 0.0], nrm, occ, settings).stats["plan_reused"]
    monkeypatch.setattr(gather_plan._PLANS, "max_bytes", 100)
    gather_plan.clear_plans()
    g.run(pos, nrm, occ, settings)
    assert not g.run(pos, nrm, occ, settings).stats["plan_reused"]
