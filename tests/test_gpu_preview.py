"""The viewport preview's gpu-module path, without Blender: the shader interface split for
GPUShaderCreateInfo, the infinite-far projection, the packed occluders, and blender/gpu_preview.py
itself (its declarations, textures, passes and draws) on tests/fake_gpu.py (Blender's gpu module
on moderngl) against the camera pass. The real gpu module runs in tests/test_e2e_viewport.py."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import claims

from aov_addon.core import camera as camera_model
from aov_addon.core import gpu_preview, shader_source
from aov_addon.core.settings import BakeSettings


def test_split_interface_reads_the_declarations_and_drops_them():
    source = "\n".join([
        "#version 410 core", "#define A", "uniform mat4 projection;", "uniform sampler2D tex;",
        "#if defined(A) && !defined(B)", "uniform float xs[N];", "#else", "uniform float ys[3];",
        "#endif", "#ifdef B", "in vec3 never;", "#endif", "flat in vec3 f_a;  // comment",
        "noperspective out float v;", "layout(location = 1) out vec4 colour;",
        "void main() { colour = vec4(1.0); }"])
    body, decls = shader_source.split_interface(source.replace("[N]", "[4]"))
    assert "#version" not in body and "uniform" not in body and "void main()" in body
    assert "#define A" in body and "in vec3" not in body
    got = [(d.kind, d.type, d.name, d.interpolation, d.location, d.size) for d in decls]
    assert got == [("uniform", "mat4", "projection", "smooth", None, 0),
                   ("sampler", "sampler2D", "tex", "smooth", None, 0),
                   ("uniform", "float", "xs", "smooth", None, 4),
                   ("in", "vec3", "f_a", "flat", None, 0),
                   ("out", "float", "v", "noperspective", None, 0),
                   ("out", "vec4", "colour", "smooth", 1, 0)]
    with pytest.raises(shader_source.ShaderSourceError):
        shader_source.split_interface("#ifdef A\nuniform float x;\n")
    with pytest.raises(shader_source.ShaderSourceError):
        shader_source.split_interface("#if A + 1\n#endif\n")


def test_split_interface_of_the_kernel_follows_its_defines():
    for rule, arrays in (("exact", False), ("quadrature", True)):
        sources = gpu_preview.shader_sources(BakeSettings(1.0, "linear", rule=rule))
        _body, decls = shader_source.split_interface(sources["prism"][1])
        names = {d.name: d for d in decls}
        assert ("aov_log_x" in names) == arrays
        assert names["gbuffer_position"].kind == "sampler" and names["f_a"].interpolation == "flat"
        for vertex, fragment in sources.values():
            assert "#version" not in vertex + fragment and "#include" not in vertex + fragment


def test_load_without_version_keeps_the_other_users_unchanged():
    with_version = shader_source.load("resolve.frag", {"AOV_SIDES_MAX": True})
    assert with_version.startswith("#version 410 core\n#define AOV_SIDES_MAX\n")
    assert shader_source.load("resolve.frag", {"AOV_SIDES_MAX": True}, version=None) == \
        with_version.split("\n", 1)[1]


@pytest.mark.parametrize("ortho", [False, True])
def test_preview_projection_keeps_x_y_and_loses_no_depth(ortho):
    from aov_addon.core.soup import CameraParams
    cam = CameraParams(world_from_camera=np.eye(4), projection="ORTHO" if ortho else "PERSP",
                       lens=35.0, ortho_scale=6.0, clip_start=0.1 if not ortho else -20.0,
                       clip_end=20.0, width=64, height=48)
    p = camera_model.projection_matrix(cam)
    q = gpu_preview.preview_projection(p, reach=1.0)
    assert np.allclose(q[[0, 1, 3]], p[[0, 1, 3]])
    points = np.array([[0.3, -0.2, -z, 1.0] for z in (0.2, 1.0, 19.0, 22.9, 1e4 if not ortho else 22.9)])
    clip_p, clip_q = points @ p.T, points @ q.T
    ndc_q = clip_q[:, 2] / clip_q[:, 3]
    assert np.all(np.abs(ndc_q) <= 1.0) and np.all(np.diff(ndc_q) >= 0)
    assert np.allclose(clip_p[:, :2] / clip_p[:, 3:4], clip_q[:, :2] / clip_q[:, 3:4])


def test_prepare_packs_each_object_as_one_range():
    from tests.geometry import boxes_camera, boxes_soup
    soup, cam = boxes_soup(), boxes_camera(64, 36)
    settings = BakeSettings(1.0, compensation="objects")
    p = camera_model.projection_matrix(cam)
    frame = gpu_preview.prepare(soup, camera_model.camera_from_world(cam), p, 64, 36, settings,
                                clip_end=cam.clip_end)
    tris, groups = frame.triangles.reshape(-1, 3, 4), frame.groups
    assert sum(a + b for _s, a, b in groups) == frame.prisms and len(groups) > 1
    assert [s for s, _a, _b in groups] == sorted(s for s, _a, _b in groups)
    assert all(first + a + b == nxt for (first, a, b), (nxt, _c, _d) in zip(groups, groups[1:]))
    assert np.all(tris[frame.prisms:] == 0)
    assert frame.triangles.shape[1] == 3 * gpu_preview.TRIANGLES_PER_ROW
    none = gpu_preview.prepare(soup, camera_model.camera_from_world(cam), p, 64, 36,
                               BakeSettings(1.0, compensation="none"), clip_end=cam.clip_end)
    assert len(none.groups) == 1 and sum(none.groups[0][1:]) == frame.prisms


def gpu_path(renderer, frame, settings, scale):
    """blender/gpu_preview.py's own GpuPreviewRenderer (its shaders' declarations, textures,
    framebuffers, blend modes, depth tests and draws) on tests/fake_gpu.py, which stands for
    Blender's gpu module on the shared moderngl context: (accessibility rows top to bottom, stats,
    the GL state it left)."""
    import fake_gpu
    with fake_gpu.installed(renderer.ctx, renderer.idle_framebuffer) as module:
        out, stats = module.GpuPreviewRenderer().render(frame, settings, scale)
        image = out.read()[..., 0][::-1].copy()
        state = dict(fake_gpu._state)
    return image, stats, state


@pytest.mark.parametrize("case", [("linear", "objects", 1, False), ("step", "none", 1, False),
                                  ("linear", "objects", 2, False), ("linear", "objects", 1, "ortho"),
                                  ("linear", "objects", 1, "inside"), ("linear", "objects", 1, "quadrature"),
                                  ("step", "objects", 1, "split")])
def test_the_gpu_path_equals_the_camera_pass(renderer, case):
    from aov_addon.core.viewport import render_preview
    from tests.geometry import boxes_camera, boxes_soup
    falloff, compensation, scale, view = case
    soup = boxes_soup()
    cam = boxes_camera(96, 54)
    if view == "inside":   # the eye 0.4 above the floor, within δ of it: its prisms by their exit faces
        from tests.geometry import look_at
        cam = dataclasses.replace(cam, world_from_camera=look_at(np.array([1.2, -1.2, 0.4]),
                                                                 np.array([0.0, 0.5, 0.3])), lens=18.0)
    if view == "ortho":
        cam = dataclasses.replace(cam, projection="ORTHO", ortho_scale=12.0, clip_start=-40.0, clip_end=40.0)
    rule = view if view in ("quadrature", "split") else "exact"
    settings = BakeSettings(1.0, falloff, rule=rule, compensation=compensation)
    p = camera_model.projection_matrix(cam).astype(np.float32)
    frame = gpu_preview.prepare(soup, camera_model.camera_from_world(cam), p, cam.width, cam.height,
                                settings, clip_end=cam.clip_end)
    got, stats, state = gpu_path(renderer, frame, settings, scale)
    assert stats["path"] == "gpu" and stats["prisms"] == frame.prisms
    assert (state["blend"], state["depth_test"], state["depth_mask"], state["culling"]) == \
        ("NONE", "NONE", True, "NONE")              # Blender's state as it found it
    want, _stats = render_preview(renderer, soup, frame.camera, settings, scale)
    diff = np.abs(got - want)
    # the same shaders on one device; the gpu path's infinite far plane and exit-face prisms round
    # differently (measured: max 3.2e-5, mean 1.3e-7, over the seven cases)
    assert diff.max() <= claims.limit("gpu_path.max") and diff.mean() <= claims.limit("gpu_path.mean"), \
        (diff.mean(), diff.max())
    assert (want < 0.9).mean() > 0.02   # something is occluded
    exits = sum(g[2] for g in frame.groups)
    assert (exits > 0) == (view == "inside") and exits < frame.prisms


def test_every_rule_runs_on_the_gpu_path():
    for rule in ("exact", "paper", "split", "quadrature"):
        for falloff in ("linear", "step"):
            for compensation in ("objects", "none"):
                assert gpu_preview.supported(BakeSettings(1.0, falloff, rule=rule, compensation=compensation)) == ""
            # the union rule's image atomics: the standalone GL worker previews it
            assert "standalone GL" in gpu_preview.supported(BakeSettings(1.0, falloff, rule=rule))
    arrays = gpu_preview.kernel_arrays(BakeSettings(1.0, "linear", rule="quadrature", nodes=4))
    assert sorted(arrays) == ["aov_lin_w", "aov_lin_x", "aov_log_w", "aov_log_x"]
    assert gpu_preview.kernel_arrays(BakeSettings(1.0, "linear")) == {}
