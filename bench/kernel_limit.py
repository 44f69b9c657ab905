"""The limit: the bare kernel's throughput on this GL, and what the full camera pass reaches.

No bpy. Three measurements on one G-buffer of a real scene:

* microbenchmark: a full-screen pass in which every covered pixel evaluates the same N triangles,
  placed in its own tangent frame within δ (every pair does the kernel's full work, no lane
  diverges): pairs per second of ``aov_occlusion`` alone;
* count pass: the scene's triangle prisms drawn as the camera pass draws them with quad pairs off
  (entry faces, or exit faces for the prisms around the eye; one-sided boxes; same depth tests,
  culling, blending: the kernel measured is the triangle's) with a fragment shader
  that only adds 1: the pairs (fragments) the real pass evaluates, and the time of rasterization
  and blending alone;
* the real pass with an occlusion query: how many of those pairs contribute (are not discarded).
"""
from __future__ import annotations

import statistics
import time

import numpy as np

from aov_addon.core import camera as camera_model
from aov_addon.core import shader_source
from aov_addon.core.camera_pass import CameraPassRenderer
from aov_addon.core.kernel_program import kernel_defines, set_kernel_uniforms
from aov_addon.core.pass_options import PassOptions
from aov_addon.core.prisms import BOX_STRIP, occluder_arrays, prisms_containing_eye
from aov_addon.core.settings import BakeSettings
from aov_addon.core.tolerance import TOL
from aov_addon.core.view import cull_for_camera, to_camera_space

MICRO_FRAG = """
#include "aov_kernel.glsl"
uniform sampler2D gbuffer_position;
uniform sampler2D gbuffer_normal;
uniform vec3 tris[3 * MICRO_N];
layout(location = 0) out vec4 out_sum;
void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
    vec4 normal = texelFetch(gbuffer_normal, texel, 0);
    vec4 position = texelFetch(gbuffer_position, texel, 0);
    if (normal.w == 0.0) discard;
    vec3 n = normal.xyz;
    vec3 t = normalize(abs(n.x) < 0.9 ? cross(n, vec3(1.0, 0.0, 0.0)) : cross(n, vec3(0.0, 1.0, 0.0)));
    vec3 b = cross(n, t);
    float total = 0.0;
    float coplanar = aov_coplanar_threshold(length(position.xyz), 1.0);
    for (int i = 0; i < MICRO_N; ++i) {
        vec3 p0 = tris[3 * i].x * t + tris[3 * i].y * b + tris[3 * i].z * n;
        vec3 p1 = tris[3 * i + 1].x * t + tris[3 * i + 1].y * b + tris[3 * i + 1].z * n;
        vec3 p2 = tris[3 * i + 2].x * t + tris[3 * i + 2].y * b + tris[3 * i + 2].z * n;
        total += aov_occlusion(p0, p1, p2, n, true, coplanar);
    }
    out_sum = vec4(total);
}
"""

# MICRO_FRAG with the triangle loop under a test that no lane of a SIMD block, half of the
# screen's blocks, or half of every block's lanes (a checkerboard) pass: what a branch saves on
# this GL where the lanes of a block agree, and where they do not
SKIP_TESTS = {"every block": "true", "no block": "false", "half the blocks": "gl_FragCoord.x < split",
              "half of every block's lanes": "((int(gl_FragCoord.x) + int(gl_FragCoord.y)) & 1) == 0"}

COUNT_FRAG = """#version 410 core
layout(location = 0) out vec4 out_count;
void main() { out_count = vec4(1.0, 0.0, 0.0, 0.0); }
"""


def micro_triangles(count: int, seed: int = 5) -> np.ndarray:
    """(count, 3, 3) triangles in a receiver's frame (z = normal), in units of δ: centres in the
    upper half ball of radius 0.7, sides about 0.3, some crossing the tangent plane."""
    rng = np.random.default_rng(seed)
    centre = rng.normal(size=(count, 3))
    centre /= np.linalg.norm(centre, axis=1, keepdims=True)
    centre *= rng.uniform(0.2, 0.7, size=(count, 1))
    centre[:, 2] = np.abs(centre[:, 2]) + 0.05
    corners = centre[:, None, :] + 0.3 * rng.normal(size=(count, 3, 3))
    return corners.astype(np.float32)


def additive_state(ctx, fbo) -> None:
    """fbo cleared and bound for the prisms as the camera pass draws them: depth test, culling,
    depth clamp, additive blending (the caller picks the faces and the depth function)."""
    fbo.use()
    fbo.clear(0.0, 0.0, 0.0, 0.0)
    ctx.enable(ctx.DEPTH_TEST | ctx.CULL_FACE | ctx.BLEND)
    ctx.enable_direct(0x864F)
    ctx.front_face = "ccw"
    ctx.blend_func = ctx.ONE, ctx.ONE
    ctx.blend_equation = ctx.FUNC_ADD


def _timed(fn, runs=3, warm=True):
    if warm:
        fn()
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def run(renderer: CameraPassRenderer, soup, cam, delta: float, micro, name: str) -> dict:
    ctx = renderer.ctx
    W, H = cam.width, cam.height
    view = to_camera_space(soup, cam)
    drawn, occluders = cull_for_camera(view, cam, delta)
    projection = camera_model.projection_matrix(cam)
    made = []
    out = dict(scene=name, width=W, height=H)
    try:
        gfbo, pos_tex, nrm_tex, depth = renderer.render_gbuffer(view, drawn, projection, (W, H))
        made += [gfbo, pos_tex, nrm_tex, depth]
        nrm = np.frombuffer(nrm_tex.read(), np.float32).reshape(H, W, 4)
        covered = nrm[:, :, 3] > 0.5
        out["covered_pixels"] = int(covered.sum())
        sum_tex = ctx.texture((W, H), 2, dtype="f4")
        fbo = ctx.framebuffer(color_attachments=[sum_tex], depth_attachment=depth)
        fbo.depth_mask = False
        made += [fbo, sum_tex]

        # -- microbenchmark
        if micro is not None:
            _, _, count = micro
            tris = micro_triangles(count)
            for falloff in ("linear", "step"):
                settings = BakeSettings(1.0, falloff)
                defines = kernel_defines(settings)
                defines["MICRO_N"] = int(count)
                head = ["#version 410 core"] + [shader_source.format_define(k, v)
                                                for k, v in defines.items() if v is not False]
                prog = ctx.program(vertex_shader=shader_source.load("fullscreen.vert"),
                                   fragment_shader="\n".join(head) + "\n" + _resolve(MICRO_FRAG))
                set_kernel_uniforms(prog, settings)
                prog["tris"].write(tris.reshape(-1, 3).tobytes())
                prog["gbuffer_position"].value = 0
                prog["gbuffer_normal"].value = 1
                vao = ctx.vertex_array(prog, [])
                made += [vao, prog]

                def draw():
                    pos_tex.use(0)
                    nrm_tex.use(1)
                    fbo.use()
                    ctx.disable(ctx.DEPTH_TEST | ctx.BLEND | ctx.CULL_FACE)
                    vao.render(ctx.TRIANGLES, vertices=3)
                    ctx.finish()
                seconds = _timed(draw)
                pairs = out["covered_pixels"] * count
                out[f"micro_{falloff}"] = dict(triangles_per_pixel=count, pairs=pairs, seconds=seconds,
                                               pairs_per_second=pairs / seconds)

        if micro is not None:
            out["micro_skip"] = skip_rates(ctx, fbo, W, made)

        # -- count pass: the camera pass's prisms, a trivial fragment shader
        pos, two, _, _ = occluder_arrays(view, occluders, BakeSettings(delta, "step"))
        out["prisms"] = int(len(pos))
        prog = ctx.program(vertex_shader=shader_source.load("prism.vert",
                                                            kernel_defines(BakeSettings(delta, "step"))),
                           fragment_shader=COUNT_FRAG)
        prog["projection"].write(projection.T.astype("f4").tobytes())
        prog["reach"].value = float(delta * (1.0 + TOL.prism_margin))
        made.append(prog)
        eye = prisms_containing_eye(pos, delta * (1.0 + TOL.prism_margin), cam.projection, two)
        out["prisms_by_exit_faces"] = int(eye.sum())
        draws = []
        for entry, subset in ((True, ~eye), (False, eye)):
            if not subset.any():
                continue
            inst = np.zeros((int(subset.sum()), 10), dtype=np.float32)
            inst[:, 0:9] = pos[subset].reshape(-1, 9)
            inst[:, 9] = two[subset]  # one-sided boxes stop behind their plane (prism_box.glsl)
            vbo = ctx.buffer(inst.tobytes())
            vao = ctx.vertex_array(prog, [(vbo, "3f 3f 3f 1f/i", "tri_a", "tri_b", "tri_c", "tri_two_sided")],
                                   index_buffer=renderer.box_indices, index_element_size=4)
            made += [vbo, vao]
            draws.append((entry, vao, len(inst)))

        def state():
            additive_state(ctx, fbo)

        def count_draw():
            state()
            for entry, vao, n in draws:
                ctx.cull_face = "back" if entry else "front"
                ctx.depth_func = "<=" if entry else ">="
                vao.render(ctx.TRIANGLE_STRIP, vertices=len(BOX_STRIP), instances=n)
            ctx.finish()
        out["count_seconds"] = _timed(count_draw)
        counts = np.frombuffer(sum_tex.read(), np.float32).reshape(H, W, 2)[:, :, 0]
        out["pairs"] = float(counts[covered].sum())
        out["fragments_all"] = float(counts.sum())
        out["pairs_per_covered_pixel"] = out["pairs"] / max(1, out["covered_pixels"])

        # -- the real accumulation, with an occlusion query
        for falloff in ("linear", "step"):
            settings = BakeSettings(delta, falloff)
            query = ctx.query(samples=True)
            renderer.accumulate_volumes(fbo, pos_tex, nrm_tex, pos[:4], two[:4], projection, settings)

            def real():
                state()
                for entry, subset in ((True, ~eye), (False, eye)):
                    renderer.accumulate_volumes(fbo, pos_tex, nrm_tex, pos[subset], two[subset],
                                                projection, settings, entry)
                ctx.finish()
            seconds = _timed(real, runs=1, warm=False)
            state()
            with query:
                for entry, subset in ((True, ~eye), (False, eye)):
                    renderer.accumulate_volumes(fbo, pos_tex, nrm_tex, pos[subset], two[subset],
                                                projection, settings, entry)
            ctx.finish()
            out[f"pass_{falloff}"] = dict(seconds=seconds, contributing=int(query.samples),
                                          pairs_per_second=out["pairs"] / seconds)
    finally:
        ctx.disable_direct(0x864F)
        ctx.disable(ctx.CULL_FACE | ctx.BLEND)
        renderer.release(made)
    return out


def skip_rates(ctx, fbo, width: int, made: list, count: int = 16) -> dict:
    """Seconds of the step microbenchmark (a made-up receiver frame at every pixel, not the
    G-buffer's) with its loop under each test of SKIP_TESTS, median of 5 after one."""
    settings = BakeSettings(1.0, "step")
    defines = {**kernel_defines(settings), "MICRO_N": int(count)}
    head = ["#version 410 core"] + [shader_source.format_define(k, v) for k, v in defines.items() if v is not False]
    body = MICRO_FRAG
    for old, new in (("uniform sampler2D gbuffer_position;\nuniform sampler2D gbuffer_normal;\n",
                      "uniform float split;\n"),
                     ("""    vec4 normal = texelFetch(gbuffer_normal, texel, 0);
    vec4 position = texelFetch(gbuffer_position, texel, 0);
    if (normal.w == 0.0) discard;
    vec3 n = normal.xyz;""", """    vec3 n = normalize(vec3(0.1 + float(texel.x) * 1e-4, 0.2, 1.0));"""),
                     ("length(position.xyz)", "1.0"),
                     ("    for (int i = 0; i < MICRO_N; ++i) {", "    if (SKIP_TEST) for (int i = 0; i < MICRO_N; ++i) {")):
        if old not in body:   # MICRO_FRAG changed: the variant would time something else
            raise ValueError(f"skip_rates: MICRO_FRAG has no {old!r}")
        body = body.replace(old, new)
    tris = micro_triangles(count)
    out = {}
    for label, test in SKIP_TESTS.items():
        prog = ctx.program(vertex_shader=shader_source.load("fullscreen.vert"),
                           fragment_shader="\n".join(head + [f"#define SKIP_TEST ({test})"]) + "\n" + _resolve(body))
        set_kernel_uniforms(prog, settings)
        if prog.get("tris", None) is not None:   # "no block" compiles the loop away
            prog["tris"].write(tris.reshape(-1, 3).tobytes())
        if prog.get("split", None) is not None:
            prog["split"].value = 0.5 * width
        vao = ctx.vertex_array(prog, [])
        made += [vao, prog]

        def draw():
            fbo.use()
            ctx.disable(ctx.DEPTH_TEST | ctx.BLEND | ctx.CULL_FACE)
            vao.render(ctx.TRIANGLES, vertices=3)
            ctx.finish()
        out[label] = _timed(draw, runs=5)
    return out


def default_pairs(renderer: CameraPassRenderer, soup, cam, delta: float, lod) -> dict:
    """The pairs (fragments on covered pixels) of the prisms the default pass draws (quad pairs,
    levels of detail as ``lod``: each prism with the box of its shell), counted as ``run``'s count
    pass counts them, and how many of them add anything in the real pass of each falloff:
    {"prisms", "pairs", "pairs_per_covered_pixel", "covered_pixels", "contributing_<falloff>"}."""
    from aov_addon.core.camera_pass import depth_projection
    from aov_addon.core.prepared_view import clear_prepared, prepare
    ctx = renderer.ctx
    W, H = cam.width, cam.height
    settings = BakeSettings(delta, "step", lod=lod)
    clear_prepared()
    prepared, _ = prepare(soup, cam, settings)
    prisms = prepared.prisms
    projection = depth_projection(cam, *prepared.depth)
    shell = prisms.shell if prisms.shell is not None else np.tile(np.float32([[0.0, 1.0]]), (len(prisms), 1))
    made = []
    try:
        gfbo, pos_tex, nrm_tex, depth = renderer.render_gbuffer(prepared.view, prepared.drawn, projection,
                                                                (W, H), keep=False)
        made += [gfbo, pos_tex, nrm_tex, depth]
        covered = np.frombuffer(nrm_tex.read(), np.float32).reshape(H, W, 4)[:, :, 3] > 0.5
        sum_tex = ctx.texture((W, H), 1, dtype="f4")
        fbo = ctx.framebuffer(color_attachments=[sum_tex], depth_attachment=depth)
        fbo.depth_mask = False
        made += [fbo, sum_tex]
        additive_state(ctx, fbo)
        for quad in (False, True):
            corners = 4 if quad else 3
            defines = {**kernel_defines(settings), "AOV_LOD": True, "AOV_QUAD": quad}
            prog = ctx.program(vertex_shader=shader_source.load("prism.vert", defines), fragment_shader=COUNT_FRAG)
            prog["projection"].write(projection.T.astype("f4").tobytes())
            prog["reach"].value = float(delta * (1.0 + TOL.prism_margin))
            made.append(prog)
            for entry in (True, False):
                rows = (prisms.is_quad == quad) & (prisms.eye_inside != entry)
                if not rows.any():
                    continue
                inst = np.zeros((int(rows.sum()), 3 * corners + 3), np.float32)
                inst[:, :3 * corners] = prisms.positions[rows][:, :corners].reshape(-1, 3 * corners)
                inst[:, 3 * corners] = prisms.two_sided[rows]
                inst[:, 3 * corners + 1:] = shell[rows]
                vbo = ctx.buffer(inst.tobytes())
                names = ("tri_a", "tri_b", "tri_c", "tri_d")[:corners]
                vao = ctx.vertex_array(prog, [(vbo, "3f " * corners + "1f 2f/i", *names, "tri_two_sided", "tri_shell")],
                                       index_buffer=renderer.box_indices, index_element_size=4)
                made += [vbo, vao]
                fbo.use()
                ctx.cull_face = "back" if entry else "front"
                ctx.depth_func = "<=" if entry else ">="
                vao.render(ctx.TRIANGLE_STRIP, vertices=len(BOX_STRIP), instances=int(rows.sum()))
        ctx.finish()
        counts = np.frombuffer(sum_tex.read(), np.float32).reshape(H, W)
        pairs = float(counts[covered].sum())
        out = dict(prisms=int(len(prisms)), pairs=pairs, covered_pixels=int(covered.sum()),
                   pairs_per_covered_pixel=pairs / max(1, int(covered.sum())))
        # the same pass for real, its fragments that add anything counted (PassOptions.count_fragments)
        for falloff in ("linear", "step"):
            result = renderer.render(soup, cam, BakeSettings(delta, falloff, lod=lod), PassOptions(count_fragments=True))
            out[f"contributing_{falloff}"] = int(result.stats["fragments_contributing"])
        return out
    finally:
        ctx.disable_direct(0x864F)
        ctx.disable(ctx.CULL_FACE | ctx.BLEND)
        renderer.release(made)
        clear_prepared()


def _resolve(source: str) -> str:
    """MICRO_FRAG with its include resolved (shader_source resolves files, not strings)."""
    kernel = shader_source.load("aov_kernel.glsl", version=None)
    return source.replace('#include "aov_kernel.glsl"', kernel)
