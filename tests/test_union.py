"""The union rule (compensation 'union', core/raymask.py, shaders/aov_mask.glsl): its rays, its
edge table, its masks against float64 ray–triangle tests, the GLSL against the float64 twin on tiny
framebuffers, and the properties it exists for (a tessellated surface is one surface, copies count
once, a closed surface blocks everything, the result does not depend on the view or on how the
geometry is split into objects)."""
from pathlib import Path

import numpy as np
import pytest

import claims
from aov_addon.core import camera as camera_model
from aov_addon.core import kernel, raymask, shader_source
from aov_addon.core.gather import GatherRenderer, Occluders, gather_numpy
from aov_addon.core.kernel_program import TWIN_OPEN, edge_table_texture, kernel_defines
from aov_addon.core.pass_options import PassOptions
from aov_addon.core.settings import BakeSettings
from aov_addon.core.soup import CameraParams, TriangleSoup
from aov_addon.core.tolerance import TOL
from aov_addon.core.view import to_camera_space
from geometry import boxes_camera, boxes_soup, look_at, quad_triangles

PROBES = Path(__file__).resolve().parent / "shaders"
_IDLE = {}


def idle(ctx):
    """A framebuffer bound before a probe releases its own (moderngl rebinds the last one used, and
    binding a deleted framebuffer is a GL error)."""
    if id(ctx) not in _IDLE:
        _IDLE[id(ctx)] = ctx.framebuffer(color_attachments=[ctx.renderbuffer((1, 1))])
    return _IDLE[id(ctx)]


def ray_hits(p, n, lengths, to_world=None):
    """(k, rays) bool by Möller–Trumbore in float64, independent of raymask's edge planes: each
    ray of the receiver at the origin (normal n (k, 3)) against the triangle p (k, 3, 3), a hit
    at t < length; and (k, rays) the margin of each decision (distance of the barycentrics and of t
    from their limits), to leave out rays that graze an edge."""
    dirs, _ = raymask.ray_set()
    t, b = raymask.tangent_frame(n, to_world)
    world = dirs[None, :, 0:1] * t[:, None] + dirs[None, :, 1:2] * b[:, None] + dirs[None, :, 2:3] * n[:, None]
    e1, e2 = (p[:, 1] - p[:, 0])[:, None], (p[:, 2] - p[:, 0])[:, None]
    pv = np.cross(world, e2)
    det = np.einsum("kri,kri->kr", pv, np.broadcast_to(e1, pv.shape))
    tv = -p[:, 0][:, None]
    u = np.einsum("kri,kri->kr", pv, np.broadcast_to(tv, pv.shape)) / det
    qv = np.cross(np.broadcast_to(tv, pv.shape), np.broadcast_to(e1, pv.shape))
    v = np.einsum("kri,kri->kr", world, qv) / det
    dist = np.einsum("kri,kri->kr", qv, np.broadcast_to(e2, pv.shape)) / det
    hit = (u >= 0) & (v >= 0) & (u + v <= 1) & (dist > 0) & (dist < lengths[None])
    margin = np.minimum.reduce([np.abs(u), np.abs(v), np.abs(1 - u - v), np.abs(dist - lengths[None])])
    return hit, margin


def unpack(masks):
    return np.unpackbits(np.ascontiguousarray(masks, "<u4").view(np.uint8), axis=-1,
                         bitorder="little").astype(bool)


def random_triangles(rng, k, spread=1.0):
    """(p (k, 3, 3), n (k, 3)): triangles around receivers at the origin, most in front of them."""
    n = rng.normal(size=(k, 3))
    n /= np.linalg.norm(n, axis=1)[:, None]
    centre = rng.normal(size=(k, 3)) * 0.4 + 0.5 * n
    p = centre[:, None] + rng.normal(size=(k, 3, 3)) * spread * rng.uniform(0.05, 0.6, (k, 1, 1))
    return p, n


# -- the rays and the table ----------------------------------------------------------------------

def test_rays_are_cosine_distributed_and_the_glsl_is_generated():
    dirs, lengths = raymask.ray_set()
    assert dirs.shape == (raymask.RAYS, 3)
    assert np.abs(np.linalg.norm(dirs, axis=1) - 1).max() < 1e-6 and dirs[:, 2].min() > 0
    # the cosine-weighted share of a cap of half-angle a about the normal is sin²a; the Fibonacci
    # spiral's estimate of it is good to about one ray
    for a in np.radians([10, 30, 45, 60, 80]):
        share = (dirs[:, 2] > np.cos(a)).mean()
        assert abs(share - np.sin(a) ** 2) <= 1.5 / raymask.RAYS
    # ... and of a half-space through the normal is ½ whatever its direction
    for phi in np.linspace(0, np.pi, 7):
        share = (dirs[:, 0] * np.cos(phi) + dirs[:, 1] * np.sin(phi) > 0).mean()
        assert abs(share - 0.5) <= 4 / raymask.RAYS
    assert np.allclose(np.sort(lengths), (np.arange(raymask.RAYS) + 0.5) / raymask.RAYS)
    # the lengths do not follow the spiral's radius: its inner and outer halves have the same mean
    half = raymask.RAYS // 2
    assert abs(lengths[:half].mean() - lengths[half:].mean()) < 0.01
    assert raymask.GLSL_PATH.read_text() == raymask.glsl_source()


def test_edge_table_every_entry_against_float64():
    """Every entry of the table, recomputed from its texel's centre in float64; the margin holds
    for every direction of a texel (directions sampled on a fine grid and at random)."""
    res = raymask.EDGE_RES
    table = raymask.edge_table().reshape(res, res, 2, raymask.WORDS)
    dirs, _ = raymask.ray_set()
    margin = raymask.edge_margin()
    c = (np.arange(res) + 0.5) / res * 2 - 1
    centres = raymask.hemi_direction(np.stack(np.meshgrid(c, c, indexing="xy"), -1))
    dots = np.einsum("yxi,ri->yxr", centres, dirs)
    assert np.array_equal(unpack(table[:, :, 0]), dots > margin)
    assert np.array_equal(unpack(table[:, :, 1]), dots >= -margin)
    assert 0.0 < margin < 3.0 / res
    rng = np.random.default_rng(5)
    u = rng.normal(size=(200_000, 3))
    u[:, 2] = np.abs(u[:, 2])
    fine = np.linspace(-1, 1, 1001)
    square = np.stack(np.meshgrid(fine, fine), -1).reshape(-1, 2)
    u = np.concatenate([u / np.linalg.norm(u, axis=1)[:, None], raymask.hemi_direction(square)])
    t = raymask.hemi_texel(u)
    sure, maybe = unpack(table[t[:, 1], t[:, 0], 0]), unpack(table[t[:, 1], t[:, 0], 1])
    exact = u @ dirs.T
    assert not (sure & (exact <= 0)).any() and not ((exact >= 0) & ~maybe).any()
    # lower-hemisphere normals use the complement of the opposite direction's sure set
    e = rng.normal(size=(50_000, 1, 3))
    cand = unpack(raymask.candidate_masks(e))
    assert not ((e[:, 0] @ dirs.T >= 0) & ~cand).any()
    assert cand.mean() < 0.5 + 0.05   # a half-space, plus the thin band of the margin


# -- masks ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("falloff", ["step", "linear"])
def test_masks_are_the_rays_that_hit_the_triangle(falloff):
    """polygon_masks (edge planes, canonical corners) against Möller–Trumbore in float64 for every
    ray of 2,000 random triangles, rays within 1e-9 of a decision left out."""
    rng = np.random.default_rng(11)
    p, n = random_triangles(rng, 2000)
    _, lengths = raymask.ray_set()
    lengths = np.ones_like(lengths) if falloff == "step" else lengths
    hit, margin = ray_hits(p, n, lengths)
    bits = unpack(raymask.polygon_masks(p, n, falloff))
    clear = margin > 1e-9
    assert clear.mean() > 0.999 and hit.sum() > 5_000
    assert np.array_equal(bits[clear], hit[clear])
    # a quad's mask is the union of its two triangles' (which share the diagonal, disjointly):
    # the parallelogram p0 p1 p2 (p0 + p2 − p1), planar and convex
    quad = np.concatenate([p, (p[:, 0] + p[:, 2] - p[:, 1])[:, None]], axis=1)
    halves = [raymask.polygon_masks(quad[:, [0, 1, 2]], n, falloff),
              raymask.polygon_masks(quad[:, [0, 2, 3]], n, falloff)]
    assert not (halves[0] & halves[1]).any()
    whole = raymask.polygon_masks(quad, n, falloff)
    diff = unpack(whole) != unpack(halves[0] | halves[1])
    assert diff.sum() <= 1e-5 * diff.size   # the quad's plane from its diagonals: rounding only


def fan_plane(rng, count, half=1.0):
    """(count, 3, 3) a square of side 2·half in the plane z = 0, cut into about ``count`` triangles
    by a Delaunay triangulation of random points (fans around every inner vertex)."""
    from scipy.spatial import Delaunay
    inner = rng.uniform(-half, half, (count // 2, 2))
    border = np.linspace(-half, half, 9)[1:-1]
    ring = np.concatenate([np.c_[border, np.full(7, -half)], np.c_[np.full(7, half), border],
                           np.c_[border, np.full(7, half)], np.c_[np.full(7, -half), border],
                           [[-half, -half], [half, -half], [half, half], [-half, half]]])
    pts = np.concatenate([inner, ring])
    tri = Delaunay(pts).simplices
    corners = np.c_[pts, np.zeros(len(pts))][tri]
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])[:, 2]
    corners[normal < 0] = corners[normal < 0][:, [0, 2, 1]]   # wound +z
    return corners


def test_fan_masks_partition_the_quads_rays():
    """Triangles that share edges never share a ray, and together they block the quad's rays."""
    rng = np.random.default_rng(2)
    plane = fan_plane(rng, 1000)
    assert len(plane) > 900
    for z, n in ((0.3, (0.0, 0.0, 1.0)), (0.2, (0.6, 0.0, 0.8))):
        p = plane - [0.1, -0.2, -z]   # the receiver z under the plane
        nn = np.tile(n, (len(p), 1))
        masks = raymask.polygon_masks(p, nn, "step")
        bits = unpack(masks)
        assert bits.sum(axis=0).max() == 1                    # no ray twice
        quad = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float)[None] - [0.1, -0.2, -z]
        whole = unpack(raymask.polygon_masks(quad, nn[:1], "step"))[0]
        assert abs(int(bits.any(axis=0).sum()) - int(whole.sum())) <= 2  # the border: rounding only
        values = kernel.occlusion(p, nn, True, "step")
        assert raymask.union_occlusion(values, masks, "step") == values[values > 0].sum()


def test_copies_count_once_and_a_closed_surface_blocks_every_ray():
    rng = np.random.default_rng(4)
    p, n = random_triangles(rng, 40, spread=0.5)
    values = kernel.occlusion(p, n[:1].repeat(40, 0), True, "linear")
    masks = raymask.polygon_masks(p, n[:1].repeat(40, 0), "linear")
    once = raymask.union_occlusion(values, masks)
    twice = raymask.union_occlusion(np.r_[values, values], np.r_[masks, masks])
    assert once > 0.05 and abs(twice - once) <= 1e-12 * once   # 2S · (B / 2B): rounding of the sum
    sphere = icosphere(2, 0.4)
    nrm = np.tile([0.3, -0.2, 0.9], (len(sphere), 1)) / np.linalg.norm([0.3, -0.2, 0.9])
    union = np.bitwise_or.reduce(raymask.polygon_masks(sphere, nrm, "step"), axis=0)
    assert raymask.popcount(union[None])[0] == raymask.RAYS


def icosphere(subdivisions, radius, centre=(0.0, 0.0, 0.0)):
    """(k, 3, 3) a closed sphere of triangles wound outward."""
    t = (1 + 5 ** 0.5) / 2
    v = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t),
         (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2),
         (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5),
         (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    tris = np.array([[v[i] for i in face] for face in f], float)
    for _ in range(subdivisions):
        a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
        ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
        tris = np.concatenate([np.stack(s, 1) for s in ((a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca))])
    tris /= np.linalg.norm(tris, axis=2)[..., None]
    return tris * radius + np.asarray(centre)


# -- the GLSL on tiny framebuffers ---------------------------------------------------------------

def probe_masks(ctx, p, n, falloff, direct=False, to_world=None):
    """(k, WORDS) the GLSL aov_mask of each case, one per pixel."""
    k, corners = p.shape[:2]
    settings = BakeSettings(1.0, falloff)
    defines = {**kernel_defines(settings), "AOV_QUAD": corners == 4, "AOV_MASK_DIRECT": direct}
    prog = ctx.program(vertex_shader=shader_source.load("fullscreen.vert"),
                       fragment_shader=shader_source.load("mask_probe.frag", defines, "#version 420 core",
                                                          shader_dir=PROBES))
    data = np.zeros((5, k, 4), np.float32)
    data[:corners, :, :3] = p.transpose(1, 0, 2)
    data[4, :, :3] = n
    cases = ctx.texture((k, 5), 4, data.tobytes(), dtype="f4")
    cases.filter = (ctx.NEAREST, ctx.NEAREST)
    table = edge_table_texture(ctx)
    outs = [ctx.texture((k, 1), 4, dtype="u4") for _ in range(2)]
    fbo = ctx.framebuffer(color_attachments=outs)
    try:
        cases.use(0)
        table.use(1)
        prog["probe_cases"].value = 0
        if prog.get("aov_edge_table", None) is not None:
            prog["aov_edge_table"].value = 1
        prog["to_frame"].write(raymask.frame_matrix(to_world).T.astype("f4").tobytes())
        fbo.use()
        vao = ctx.vertex_array(prog, [])
        vao.render(ctx.TRIANGLES, vertices=3)
        words = [np.frombuffer(o.read(), dtype="<u4").reshape(k, 4) for o in outs]
        vao.release()
    finally:
        idle(ctx).use()
        for obj in (fbo, *outs, cases, table, prog):
            obj.release()
    return np.concatenate(words, axis=1)


@pytest.mark.parametrize("falloff", ["step", "linear"])
@pytest.mark.parametrize("corners", [3, 4])
def test_glsl_masks_equal_the_twin(gl_renderer, falloff, corners):
    """The GLSL masks (edge table and exact test) of 4,000 random cases against the float64 twin,
    bit for bit but for rays the float32 inputs put on the other side of an edge; the edge table
    changes nothing (the same bits as testing every ray)."""
    rng = np.random.default_rng(21 + corners)
    p, n = random_triangles(rng, 4000)
    if corners == 4:
        p = np.concatenate([p, (p[:, 0] + p[:, 2] - p[:, 1])[:, None]], axis=1)
    p32, n32 = p.astype(np.float32), n.astype(np.float32)
    rot = camera_model.normalized_world_from_camera(boxes_camera())[:3, :3]
    got = probe_masks(gl_renderer.ctx, p32, n32, falloff, to_world=rot)
    direct = probe_masks(gl_renderer.ctx, p32, n32, falloff, direct=True, to_world=rot)
    want = raymask.polygon_masks(p32.astype(np.float64), n32.astype(np.float64), falloff, to_world=rot)
    assert np.array_equal(got, direct)
    differ = unpack(got) != unpack(want)
    assert unpack(want).sum() > 15_000
    assert differ.sum() <= 2e-5 * differ.size, differ.sum()


def run_probe(ctx, frag: str, defines: dict, data: np.ndarray) -> np.ndarray:
    """The first channel of tests/shaders/<frag> at pixels (x, 0), x < k, over the cases data
    (rows, k, 4) float32 bound as probe_cases (a texture of k × rows)."""
    prog = ctx.program(vertex_shader=shader_source.load("fullscreen.vert"),
                       fragment_shader=shader_source.load(frag, defines, shader_dir=PROBES))
    k = data.shape[1]
    cases = ctx.texture((k, data.shape[0]), 4, np.ascontiguousarray(data, np.float32).tobytes(), dtype="f4")
    cases.filter = (ctx.NEAREST, ctx.NEAREST)
    out = ctx.texture((k, 1), 4, dtype="f4")
    fbo = ctx.framebuffer(color_attachments=[out])
    try:
        cases.use(0)
        prog["probe_cases"].value = 0
        fbo.use()
        vao = ctx.vertex_array(prog, [])
        vao.render(ctx.TRIANGLES, vertices=3)
        value = np.frombuffer(out.read(), dtype=np.float32).reshape(k, 4)[:, 0]
        vao.release()
    finally:
        idle(ctx).use()
        for obj in (fbo, out, cases, prog):
            obj.release()
    return value


def probe_kernel(ctx, p, n, two_sided, falloff):
    data = np.zeros((4, len(p), 4), np.float32)
    data[:3, :, :3] = p.transpose(1, 0, 2)
    data[3, :, :3] = n
    data[3, :, 3] = two_sided
    return run_probe(ctx, "kernel_probe.frag", kernel_defines(BakeSettings(1.0, falloff)), data)


def probe_arctangent(ctx, y, x):
    """aov_atan2 (shaders/aov_kernel.glsl) of float32 pairs (y, x) (k,), one pixel each."""
    data = np.zeros((1, len(y), 4), np.float32)
    data[0, :, 0], data[0, :, 1] = y, x
    return run_probe(ctx, "atan_probe.frag", kernel_defines(BakeSettings(1.0, "step")), data)


def test_glsl_arctangent_against_numpy(gl_renderer):
    """The kernel's own arctangent against numpy's arctan2 of the same float32 arguments: around
    the circle at lengths from 1e-30 to 1e30, on the axes and at 0 (numpy's 0 for atan2(0, 0)).
    About an ulp of the float32 result (2.4e-7 near pi), where GLSL's atan(y, x) on llvmpipe (Mesa's
    lowering) is 3e-6 off."""
    rng = np.random.default_rng(3)
    angle = np.concatenate([rng.uniform(-np.pi, np.pi, 3000), np.arange(-8, 9) * (np.pi / 8)])
    length = 10.0 ** rng.uniform(-30, 30, len(angle))
    y = (length * np.sin(angle)).astype(np.float32)
    x = (length * np.cos(angle)).astype(np.float32)
    y = np.concatenate([y, np.float32([0, 0, 1, -1, 0, 3e-38, 1e30])])
    x = np.concatenate([x, np.float32([0, -1, 0, 0, 2, 3e-38, -1e30])])
    got = probe_arctangent(gl_renderer.ctx, y, x)
    want = np.arctan2(y.astype(np.float64), x.astype(np.float64))
    err = np.abs(got - want)
    print(f"aov_atan2 against numpy: max {err.max():.2e} rad over {len(err)} pairs")
    assert np.isfinite(got).all()
    assert got[len(angle)] == 0.0                       # atan2(0, 0)
    assert err.max() <= claims.limit("glsl.arctangent"), (err.max(), y[np.argmax(err)], x[np.argmax(err)])


@pytest.mark.parametrize("falloff", ["step", "linear"])
def test_glsl_kernel_on_the_mpmath_cases(gl_renderer, falloff):
    """The GLSL kernel itself (not its numpy twin) on the hard cases of the mpmath reference
    (tests/references/kernel_cases.npz), through a tiny framebuffer: within the float32 tolerance
    of the GL pass against the float64 kernel."""
    cases = np.load(Path(__file__).resolve().parent / "references" / "kernel_cases.npz")
    p = (cases["tri"] - cases["x"][:, None, :]) / cases["delta"][:, None, None]
    got = probe_kernel(gl_renderer.ctx, p.astype(np.float32), cases["n"].astype(np.float32),
                       np.ones(len(p)), falloff)
    err = np.abs(got - cases[falloff])
    worst = int(np.argmax(err))
    assert np.isfinite(got).all()
    assert err.max() <= {"step": claims.limit("glsl.mpmath.step"), "linear": claims.limit("glsl.mpmath.linear")}[falloff], (err.max(), str(cases["label"][worst]))
    assert (cases[falloff] > 0.01).sum() > 30   # the cases occlude


# -- the passes ----------------------------------------------------------------------------------

def union_emulation(result, soup, cam, settings):
    """The float64 emulation of the whole union camera pass at each covered pixel: the kernel and
    the masks of every casting triangle (no culling, no prisms), combined by raymask."""
    out = np.ones(result.coverage.shape)
    for y, x, occ, masks in pixel_masks(result, soup, cam, settings):
        out[y, x] = 1 - min(1.0, raymask.union_occlusion(occ, masks, settings.falloff))
    return out


def pixel_masks(result, soup, cam, settings):
    """Yield (y, x, occlusions (k,), masks (k, words)) of every covered pixel's occluders that
    occlude it (float64 kernel, every casting triangle, no culling, no prisms)."""
    view = to_camera_space(soup, cam)
    tris = view.positions[view.casts].astype(np.float64)
    two = view.two_sided[view.casts]
    rot = camera_model.normalized_world_from_camera(cam)[:3, :3]
    for y, x in zip(*np.nonzero(result.coverage)):
        rx, rn = result.position[y, x].astype(np.float64), result.normal[y, x].astype(np.float64)
        p = (tris - rx) / settings.delta
        nn = np.broadcast_to(rn, (len(p), 3))
        occ = kernel.occlusion(p, nn, two, settings.falloff, settings.rule, settings.nodes,
                               kernel.coplanar_threshold(np.linalg.norm(rx), settings.delta))
        live = occ > 0
        yield y, x, occ[live], raymask.polygon_masks(p[live], nn[live], settings.falloff, to_world=rot)


def folded_sheet() -> TriangleSoup:
    """An open two-sided sheet folded over a floor (a roof with an overhang: two slopes of 3 × 1
    quads from a ridge at 0.8 down to 0.4), seen from above and from under it by the test cameras,
    and a one-sided box under it."""
    from geometry import box_triangles
    xs = np.linspace(-1.0, 1.0, 4)

    def z(y):
        return 0.8 - 0.4 * abs(y)

    tris = []
    for i in range(3):
        for y0, y1 in ((-1.0, 0.0), (0.0, 1.0)):
            a, b = (xs[i], y0, z(y0)), (xs[i + 1], y0, z(y0))
            c, d = (xs[i + 1], y1, z(y1)), (xs[i], y1, z(y1))
            tris += [(a, b, c), (a, c, d)]
    floor = quad_triangles((0, 0, 0), 2.0, 2.0)
    return TriangleSoup.concatenate([
        TriangleSoup.from_positions(floor, two_sided=True, names=["floor"]),
        TriangleSoup.from_positions(np.array(tris, float), two_sided=True, names=["roof"]),
        TriangleSoup.from_positions(box_triangles((0.4, -0.3, 0.15), (0.3, 0.3, 0.3)), two_sided=False,
                                    names=["box"])])


SHEET_VIEWS = {"above": ((2.5, -2.0, 2.2), (0.0, 0.0, 0.4)),
               "under": ((2.4, -0.3, 0.25), (-0.5, 0.2, 0.45))}


def view_of(scene):
    """(soup, camera): the boxes (``far``: from 60× as far, through a 60× longer lens), or the
    folded sheet from above or from under it."""
    if scene == "boxes":
        return boxes_soup(), boxes_camera(40, 24)
    if scene == "far":
        eye = np.array([4.0, -5.0, 4.0]) * 60.0
        return boxes_soup(), CameraParams(look_at(eye, (0.0, 0.0, 0.3)), lens=3000.0, width=40, height=24,
                                          clip_start=1.0, clip_end=2000.0)
    eye, target = SHEET_VIEWS[scene]
    return folded_sheet(), CameraParams(look_at(eye, target), width=36, height=24, clip_start=0.02)


@pytest.mark.parametrize("falloff", ["linear", "step"])
@pytest.mark.parametrize("scene", ["boxes", "above", "under"])
def test_union_camera_pass_matches_float64_emulation(renderer, scene, falloff):
    soup, cam = view_of(scene)
    settings = BakeSettings(1.0, falloff)
    result = renderer.render(soup, cam, settings)
    want = union_emulation(result, soup, cam, settings)
    diff = np.abs(result.accessibility - want)[result.coverage]
    assert result.coverage.sum() > 300 and (want[result.coverage] < 0.9).sum() > 20
    assert diff.max() <= TOL.gl_vs_numpy, diff.max()
    assert result.stats["union_bands"] == 1


@pytest.mark.parametrize("falloff", ["linear", "step"])
@pytest.mark.parametrize("view", ["above", "under"])
def test_open_sheet_camera_pass_equals_gather(renderer, view, falloff):
    """An open two-sided mesh seen from both sides: the camera pass (union) and the gather at its
    G-buffer's receivers give the same values."""
    soup = folded_sheet()
    eye, target = SHEET_VIEWS[view]
    cam = CameraParams(look_at(eye, target), width=40, height=26, clip_start=0.02)
    settings = BakeSettings(1.0, falloff)
    result = renderer.render(soup, cam, settings)
    world = np.linalg.inv(camera_model.camera_from_world(cam))
    ys, xs = np.nonzero(result.coverage)
    pos = result.position[ys, xs].astype(np.float64) @ world[:3, :3].T + world[:3, 3]
    nrm = result.normal[ys, xs].astype(np.float64) @ world[:3, :3].T
    got = GatherRenderer(renderer.ctx).run(pos, nrm, Occluders.from_soup(soup, settings), settings,
                                           inside_test=False).accessibility
    want = result.accessibility[ys, xs]
    assert len(ys) > 400 and (want < 0.9).sum() > 30
    assert np.abs(got - want).max() <= TOL.gather_vs_camera


def test_tessellated_plane_is_one_quad(renderer):
    """A ceiling cut into ~1,000 triangles by random fans gives what its one quad gives, in the
    camera pass and in the gather, both falloffs (nothing overlaps: the union is the exact sum)."""
    rng = np.random.default_rng(8)
    floor = quad_triangles((0, 0, 0), 2.0, 2.0)
    fan = (fan_plane(rng, 1000, 0.75) + [0.2, 0.1, 0.35])[:, [0, 2, 1]]   # facing down, to the floor
    one = quad_triangles((0.2, 0.1, 0.35), 0.75, 0.75)[:, [0, 2, 1]]
    cam = CameraParams(look_at((2.0, -2.4, 1.4), (0.0, 0.0, 0.0)), width=48, height=30, clip_start=0.05)
    rec = np.c_[rng.uniform(-1.5, 1.5, 300), rng.uniform(-1.5, 1.5, 300), np.zeros(300)]
    nrm = np.tile([0.0, 0.0, 1.0], (300, 1))
    gather = GatherRenderer(renderer.ctx)
    for falloff in ("linear", "step"):
        settings = BakeSettings(1.0, falloff)
        images, values = [], []
        for ceiling in (fan, one):
            soup = TriangleSoup.concatenate([
                TriangleSoup.from_positions(floor, two_sided=True, names=["floor"]),
                TriangleSoup.from_positions(ceiling, two_sided=True, names=["ceiling"])])
            images.append(renderer.render(soup, cam, settings))
            values.append(gather.run(rec, nrm, Occluders.from_soup(soup, settings), settings).accessibility)
        same = images[0].coverage & images[1].coverage
        same &= np.abs(images[0].position - images[1].position).max(axis=2) < 1e-5
        assert same.sum() > 600 and (images[1].accessibility[same] < 0.7).sum() > 30
        assert np.abs(images[0].accessibility - images[1].accessibility)[same].max() <= 1e-4
        assert (values[1] < 0.7).sum() > 20
        assert np.abs(values[0] - values[1]).max() <= 1e-4


@pytest.mark.parametrize("falloff", ["linear", "step"])
def test_coincident_copies_occlude_as_one(renderer, falloff):
    """Every box twice (the same triangles again, as other objects): the floor, which the boxes
    alone occlude (its own plane is edge-on), gets the same image as with one of each, wherever the
    occluders' rays show it; the boxes' own pixels half of it (they lie on a face and its copy). (Where only some occluders overlap, S·U/B spreads their overlap over
    all of them: a copy of the boxes without the floor's moves pixels on the boxes by up to 0.016;
    docs/design.md.)"""
    soup = boxes_soup()
    boxes = soup.object_index > 0
    copy = TriangleSoup.from_positions(soup.positions[boxes], two_sided=False, names=["copies"])
    doubled = TriangleSoup.concatenate([soup, copy])
    cam = boxes_camera(40, 24)
    settings = BakeSettings(1.0, falloff)
    once = renderer.render(soup, cam, settings)
    twice = renderer.render(doubled, cam, settings)
    summed = renderer.render(doubled, cam, BakeSettings(1.0, falloff, compensation="none"))
    world = np.linalg.inv(camera_model.camera_from_world(cam))
    floor = once.coverage & (np.abs(once.position.astype(np.float64) @ world[2, :3] + world[2, 3]) < 1e-4)
    diff = np.abs(once.accessibility - twice.accessibility)
    # where no ray meets any occluder (B = 0: slivers, grazing faces) the rule is the plain sum, so
    # copies add up there, by at most what a triangle can occlude between the rays
    shaded = floor & (once.accessibility < 0.95)
    assert shaded.sum() > 60 and diff[shaded].max() <= 1e-4
    assert diff[floor].max() <= claims.limit("union.copies.floor")
    # as receivers, the boxes' pixels lie on their face and its copy: the camera pass halves them
    # (kernel_program.TWIN_OPEN, Cycles' expected value there), all but a silhouette pixel off
    # every face (tests/test_camera_twins.py)
    from test_camera_twins import twin_pixels
    on_boxes = once.coverage & ~floor
    halved = on_boxes & twin_pixels(twice, doubled, cam, settings.delta)
    opened = np.abs(twice.accessibility / TWIN_OPEN - once.accessibility)
    assert on_boxes.sum() > 100 and halved.sum() >= on_boxes.sum() - 2
    print(f"boxes: {halved.sum()} of {on_boxes.sum()} halved, open value off by {opened[halved].max():.4f}")
    assert opened[halved].max() <= claims.limit("union.copies.boxes")
    assert (np.abs(summed.accessibility - once.accessibility)[floor] > 0.05).sum() > 20  # the sum counts them twice


def test_receiver_inside_a_closed_sphere_is_dark(renderer):
    """A receiver at the centre of a closed sphere within δ, with more occluders beyond it: 0 in
    the GL gather and its float64 twin, one-sided (the inside test) and two-sided alike."""
    sphere = icosphere(2, 0.4, (0.0, 0.0, 0.5))
    outside = quad_triangles((0, 0, 0), 2.0, 2.0)
    for two_sided in (False, True):
        occ = Occluders(np.concatenate([sphere, outside]), np.r_[np.full(len(sphere), two_sided), True, True],
                        np.r_[np.zeros(len(sphere), np.int32), 1, 1],
                        np.r_[np.full(len(sphere), -1 if two_sided else 0), -1, -1].astype(np.int64))
        pos = np.array([[0.0, 0.0, 0.5], [0.05, -0.1, 0.45]])
        nrm = np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8]])
        settings = BakeSettings(1.0, "step")
        got = GatherRenderer(renderer.ctx).run(pos, nrm, occ, settings).accessibility
        want = gather_numpy(pos, nrm, occ, settings)
        assert np.abs(got).max() == 0.0 and np.abs(want).max() == 0.0


def test_view_does_not_change_a_receivers_value(renderer):
    """AOV is viewer independent, and so are the union's rays (framed by the world normal): the
    floor seen from two directions gives the same value at the same floor points."""
    soup = boxes_soup()
    settings = BakeSettings(1.0, "step")
    views = [CameraParams(look_at((0.0, 0.0, 6.0), (0.0, 0.0, 0.0), up=(0, 1, 0)), width=48, height=48,
                          clip_start=0.1),
             CameraParams(look_at((0.0, 0.0, 6.0), (0.0, 0.0, 0.0), up=(1, 1, 0)), width=48, height=48,
                          clip_start=0.1)]
    a, b = (renderer.render(soup, cam, settings) for cam in views)
    world = [np.linalg.inv(camera_model.camera_from_world(cam)) for cam in views]
    ys, xs = np.nonzero(a.coverage)
    pos = a.position[ys, xs].astype(np.float64) @ world[0][:3, :3].T + world[0][:3, 3]
    nrm = a.normal[ys, xs].astype(np.float64) @ world[0][:3, :3].T
    on_floor = np.abs(pos[:, 2]) < 1e-4
    # the same points through the gather (world frame) match view a, and view b's pixel centres
    # are other points: compare both views with the gather at their own receivers
    occ = Occluders.from_soup(soup, settings)
    g = GatherRenderer(renderer.ctx)
    assert np.abs(g.run(pos, nrm, occ, settings).accessibility - a.accessibility[ys, xs]).max() <= TOL.gather_vs_camera
    ys2, xs2 = np.nonzero(b.coverage)
    pos2 = b.position[ys2, xs2].astype(np.float64) @ world[1][:3, :3].T + world[1][:3, 3]
    nrm2 = b.normal[ys2, xs2].astype(np.float64) @ world[1][:3, :3].T
    assert np.abs(g.run(pos2, nrm2, occ, settings).accessibility - b.accessibility[ys2, xs2]).max() <= TOL.gather_vs_camera
    assert on_floor.sum() > 500 and (a.accessibility[ys, xs][on_floor] < 0.8).sum() > 50


def test_same_bits_twice_and_no_nan_on_degenerate_input(renderer):
    soup = boxes_soup()
    bad = np.array([[[0, 0, 0.3], [0, 0, 0.3], [0, 0, 0.3]],            # a point
                    [[-1, 0, 0.2], [1, 0, 0.2], [0.5, 0, 0.2]],         # collinear
                    [[0, 0, 0.0], [0.4, 0, 0.0], [0, 0.4, 0.0]],        # on the floor (coplanar)
                    [[0, -1, 0.01], [0, 1, 0.01], [1e-7, 0, 0.02]]],    # a sliver just above it
                   float)
    soup = TriangleSoup.concatenate([soup, TriangleSoup.from_positions(bad, two_sided=True, names=["bad"])])
    cam = boxes_camera(40, 24)
    for falloff in ("linear", "step"):
        first = renderer.render(soup, cam, BakeSettings(1.0, falloff))
        second = renderer.render(soup, cam, BakeSettings(1.0, falloff), PassOptions(reuse=False))
        assert first.accessibility.tobytes() == second.accessibility.tobytes()
        assert np.isfinite(first.accessibility).all()


def test_masks_are_drawn_in_bands_within_their_memory(renderer, monkeypatch):
    """A mask budget of a few rows: the pass runs in bands and gives the same image."""
    from aov_addon.core import camera_pass
    soup, cam = boxes_soup(), boxes_camera(40, 24)
    settings = BakeSettings(1.0, "linear")
    whole = renderer.render(soup, cam, settings)
    monkeypatch.setattr(camera_pass, "UNION_MASK_MAX_BYTES", 40 * raymask.WORDS * 4 * 5)
    banded = renderer.render(soup, cam, settings)
    assert banded.stats["union_bands"] == 5
    assert banded.stats["union_mask_bytes"] == 40 * 5 * raymask.WORDS * 4
    assert banded.accessibility.tobytes() == whole.accessibility.tobytes()


def joined(soup: TriangleSoup) -> TriangleSoup:
    """The soup as one object (what joining every object into one mesh gives the engine)."""
    import dataclasses
    return dataclasses.replace(soup, object_index=np.zeros_like(soup.object_index))


@pytest.mark.parametrize("falloff", ["linear", "step"])
def test_joined_objects_give_the_separate_result(renderer, falloff):
    """Cycles does not care how geometry is split into objects; the union camera pass does not
    either (the per-object product does)."""
    soup, cam = boxes_soup(), boxes_camera(48, 27)
    for compensation, limit in (("union", 1e-4), ("objects", None)):
        settings = BakeSettings(1.0, falloff, compensation=compensation)
        a = renderer.render(soup, cam, settings)
        b = renderer.render(joined(soup), cam, settings)
        diff = np.abs(a.accessibility - b.accessibility)[a.coverage]
        if limit is not None:
            assert diff.max() <= limit
        else:
            assert diff.max() > 0.01   # the per-object rule changes: the test can tell


def test_edge_table_changes_no_bit_of_the_pass(renderer):
    """The camera pass with the edge table and with every ray tested: the same image, bit for bit."""
    soup, cam = boxes_soup(), boxes_camera(40, 24)
    for falloff in ("linear", "step"):
        settings = BakeSettings(1.0, falloff)
        fast = renderer.render(soup, cam, settings)
        direct = renderer.render(soup, cam, settings, PassOptions(mask_direct=True))
        assert fast.accessibility.tobytes() == direct.accessibility.tobytes()
        assert (fast.accessibility[fast.coverage] < 0.8).sum() > 20


@pytest.mark.parametrize("falloff", ["linear", "step"])
@pytest.mark.parametrize("scene", ["boxes", "under", "far"])
def test_union_without_image_atomics_runs_through_the_gather(renderer, scene, falloff):
    """On a context without image atomics (GL 4.1: macOS; Blender's gpu module) the union camera
    pass sends its G-buffer's receivers through the gather; here both paths run on one context and
    agree. ``far``: seen from 450 δ, a G-buffer receiver is off its own triangle by ulps of that
    distance, which the gather's own edge-on threshold (ulps of the distance from its chunk's
    origin) must not take for a triangle covering its hemisphere."""
    soup, cam = view_of(scene)
    settings = BakeSettings(1.0, falloff)
    atomics = renderer.render(soup, cam, settings, PassOptions(union_path="atomics"))
    gather = renderer.render(soup, cam, settings, PassOptions(union_path="gather"))
    assert atomics.stats["union_path"] == "atomics" and gather.stats["union_path"] == "gather"
    assert gather.stats["union_gather"]["pairs"] > 0
    assert (atomics.accessibility[atomics.coverage] < 0.9).sum() > 20
    assert np.abs(atomics.accessibility - gather.accessibility).max() <= TOL.gather_vs_camera
    assert renderer.image_atomics   # llvmpipe (GL 4.5): the default path is the atomics
