"""The viewport preview through Blender's ``gpu`` module: the camera pass on Blender's own GPU
context (OpenGL, Vulkan or Metal), with the same shader files as the moderngl pass.

Only the draw calls live here; the arrays come from ``core.gpu_preview.prepare`` and the sources
from ``core.gpu_preview.shader_sources`` (their declarations split off by
``core.shader_source.split_interface`` and declared through ``GPUShaderCreateInfo``: samplers,
push constants, vertex inputs, one stage interface, fragment outputs). Passes, each into
``GPUFrameBuffer``s of float textures:

1. G-buffer (gbuffer.vert/.frag): RGBA32F camera-space position (w = receives) and normal
   (w = covered: 1, or 2 where the normal points behind its face), a DEPTH_COMPONENT32F depth;
   depth test LESS.
2. Per compensation group (each object, or all for ``none``): its occluders' prisms
   (gpu_prism.vert pulls each instance's triangle from an RGBA32F texture, prism.frag runs
   aov_kernel.glsl) added (ADDITIVE_PREMULT: one + one) into an RGBA32F sum (front, back, twin
   cover), depth
   writes off, depth tested against the G-buffer's depth; then resolve.frag multiplies (MULTIPLY)
   an R32F accessibility cleared to 1 by 1 − min(1, sum or max). The gpu module has no depth
   clamp: a prism that may contain the eye or come nearer to it than the near plane's corners is
   drawn by its exit faces (culling FRONT, GREATER_EQUAL), right for any prism (its exit faces cut
   by the near plane only cover points nearer than it, where no receiver is); every other prism by
   its entry faces (culling BACK, LESS_EQUAL), which the near plane cannot cut, so that receivers in
   front of it are rejected by the depth test, as the camera pass does. The projection's far plane
   is at infinity (perspective) or the clip range widened (orthographic) for both the G-buffer and
   the prisms, so no face is clipped beyond the far plane.
3. At 1/2 and 1/4: steps 1–2 at the coarse size, a full-size G-buffer, then upsample.frag.

``render`` must run inside a draw callback (or wherever Blender's GPU context is active); it saves
and restores blend, depth test and depth mask and leaves face culling off as Blender has it, and
returns an R32F ``GPUTexture`` of the accessibility (rows bottom to top, GL order).
"""
from __future__ import annotations

import time

import gpu
import numpy as np
from mathutils import Matrix

from ..core import gpu_preview as core
from . import gpu_gl
from ..core import upsample
from ..core.tolerance import TOL

def create_shader(name: str, vertex: str, fragment: str):
    """A GPUShader of two #version-free sources (``gpu_gl.create_shader``)."""
    return gpu_gl.create_shader(name, vertex, fragment)[0]


def _texture(size, fmt, data=None):
    if data is None:
        return gpu.types.GPUTexture(size, format=fmt)
    flat = np.ascontiguousarray(data, dtype=np.float32).ravel()
    return gpu.types.GPUTexture(size, format=fmt, data=gpu.types.Buffer("FLOAT", flat.size, flat))


class GpuPreviewRenderer:
    """Shaders and batches of the gpu path, made on first use (inside a draw callback)."""

    def __init__(self):
        self._shaders: dict = {}
        self._fullscreen = None
        self._box = None

    def shader(self, name: str, sources: dict):
        vertex, fragment = sources[name]
        key = (name, vertex, fragment)
        if key not in self._shaders:
            self._shaders[key] = create_shader(name, vertex, fragment)
        return self._shaders[key]

    def _fullscreen_batch(self):
        if self._fullscreen is None:
            fmt = gpu.types.GPUVertFormat()
            fmt.attr_add(id="aov_unused", comp_type="F32", len=1, fetch_mode="FLOAT")
            vbo = gpu.types.GPUVertBuf(fmt, 3)
            vbo.attr_fill("aov_unused", [0.0, 0.0, 0.0])
            self._fullscreen = gpu.types.GPUBatch(type="TRIS", buf=vbo)
        return self._fullscreen

    def _box_batch(self, shader):
        if self._box is None:
            from gpu_extras.batch import batch_for_shader
            self._box = batch_for_shader(shader, "TRIS", {"corner": [float(i) for i in range(8)]},
                                         indices=core.BOX_TRIANGLES)
        return self._box

    def _gbuffer(self, frame, sources, size):
        from gpu_extras.batch import batch_for_shader
        w, h = size
        pos, nrm = _texture((w, h), "RGBA32F"), _texture((w, h), "RGBA32F")
        depth = _texture((w, h), "DEPTH_COMPONENT32F")
        fb = gpu.types.GPUFrameBuffer(depth_slot=depth, color_slots=(pos, nrm))
        with fb.bind():
            gpu.state.viewport_set(0, 0, w, h)
            fb.clear(color=(0.0, 0.0, 0.0, 0.0), depth=1.0)
            if len(frame.gbuffer_position):
                shader = self.shader("gbuffer", sources)
                batch = batch_for_shader(shader, "TRIS", {
                    "in_position": frame.gbuffer_position, "in_normal": frame.gbuffer_normal,
                    "in_face_normal": frame.gbuffer_face_normal, "in_receives": frame.gbuffer_receives})
                gpu.state.depth_test_set("LESS")
                gpu.state.depth_mask_set(True)
                gpu.state.blend_set("NONE")
                gpu.state.face_culling_set("NONE")
                shader.bind()
                shader.uniform_float("projection", Matrix(frame.projection.tolist()))
                batch.draw(shader)
        return pos, nrm, depth

    def _accessibility(self, frame, settings, sources, size, pos, nrm, depth):
        w, h = size
        acc = _texture((w, h), "R32F")
        acc_fb = gpu.types.GPUFrameBuffer(color_slots=(acc,))
        with acc_fb.bind():
            acc_fb.clear(color=(1.0, 1.0, 1.0, 1.0))
        if not frame.groups:
            return acc
        tris = _texture(frame.triangles.shape[1::-1], "RGBA32F", frame.triangles)
        sums = _texture((w, h), "RGBA32F")
        sum_fb = gpu.types.GPUFrameBuffer(depth_slot=depth, color_slots=(sums,))
        prism = self.shader("prism", sources)
        resolve = self.shader("resolve", sources)
        box, full = self._box_batch(prism), self._fullscreen_batch()
        for first, entry, exit_ in frame.groups:
            with sum_fb.bind():
                gpu.state.viewport_set(0, 0, w, h)
                sum_fb.clear(color=(0.0, 0.0, 0.0, 0.0))
                gpu.state.depth_mask_set(False)
                gpu.state.blend_set("ADDITIVE_PREMULT")
                prism.bind()
                prism.uniform_float("projection", Matrix(frame.projection.tolist()))
                prism.uniform_float("reach", float(settings.delta * (1.0 + TOL.prism_margin)))
                prism.uniform_float("inv_delta", float(1.0 / settings.delta))
                prism.uniform_sampler("triangles", tris)
                prism.uniform_sampler("gbuffer_position", pos)
                prism.uniform_sampler("gbuffer_normal", nrm)
                for name, values in core.kernel_arrays(settings).items():
                    prism.uniform_vector_float(prism.uniform_from_name(name),
                                               gpu.types.Buffer("FLOAT", len(values), values.tolist()), 1,
                                               len(values))
                # entry faces in front of the receiver, then exit faces behind it (module docstring)
                for start, count, culling, test in ((first, entry, "BACK", "LESS_EQUAL"),
                                                    (first + entry, exit_, "FRONT", "GREATER_EQUAL")):
                    if count:
                        gpu.state.face_culling_set(culling)
                        gpu.state.depth_test_set(test)
                        prism.uniform_int("first", int(start))
                        box.draw_instanced(prism, instance_start=0, instance_count=int(count))
                gpu.state.face_culling_set("NONE")
            with acc_fb.bind():
                gpu.state.viewport_set(0, 0, w, h)
                gpu.state.depth_test_set("NONE")
                gpu.state.blend_set("MULTIPLY")
                resolve.bind()
                resolve.uniform_sampler("occlusion_sum", sums)
                full.draw(resolve)
        return acc

    def render(self, frame: core.GpuFrame, settings, scale: int):
        """(R32F GPUTexture of the accessibility at frame's size, stats)."""
        blend, depth_test, depth_mask = gpu.state.blend_get(), gpu.state.depth_test_get(), gpu.state.depth_mask_get()
        t0 = time.perf_counter()
        sources = core.shader_sources(settings)
        W, H = frame.width, frame.height
        k = int(scale)
        size = (W, H) if k == 1 else (max(1, round(W / k)), max(1, round(H / k)))
        try:
            pos, nrm, depth = self._gbuffer(frame, sources, size)
            acc = self._accessibility(frame, settings, sources, size, pos, nrm, depth)
            out = acc
            if k != 1:
                fpos, fnrm, _fdepth = self._gbuffer(frame, sources, (W, H))
                out = _texture((W, H), "R32F")
                out_fb = gpu.types.GPUFrameBuffer(color_slots=(out,))
                up = self.shader("upsample", sources)
                with out_fb.bind():
                    gpu.state.viewport_set(0, 0, W, H)
                    gpu.state.depth_test_set("NONE")
                    gpu.state.blend_set("NONE")
                    up.bind()
                    for name, tex in (("fine_position", fpos), ("fine_normal", fnrm), ("coarse_acc", acc),
                                      ("coarse_position", pos), ("coarse_normal", nrm)):
                        up.uniform_sampler(name, tex)
                    up.uniform_float("pitch", (W / size[0], H / size[1]))
                    up.uniform_float("inv_sigma", float(1.0 / (upsample.SIGMA_PLANE * settings.delta)))
                    up.uniform_float("normal_power", float(upsample.NORMAL_POWER))
                    up.uniform_int("radius", int(upsample.RADIUS))
                    up.uniform_float("weight_floor", float(upsample.WEIGHT_FLOOR))
                    self._fullscreen_batch().draw(up)
            # one texel read back: waits for the GPU, so that the time is the update's
            sync_fb = gpu.types.GPUFrameBuffer(color_slots=(out,))
            with sync_fb.bind():
                sync_fb.read_color(0, 0, 1, 1, 1, 0, "FLOAT")
        finally:
            gpu_gl.park_shader()  # its shaders may be freed (settings change) before Blender binds one
            gpu.state.face_culling_set("NONE")
            gpu.state.blend_set(blend)
            gpu.state.depth_test_set(depth_test)
            gpu.state.depth_mask_set(depth_mask)
        seconds = time.perf_counter() - t0
        return out, {"seconds": seconds, "prisms": frame.prisms, "groups": len(frame.groups),
                     "pixels": W * H, "coarse_pixels": size[0] * size[1], "path": "gpu"}
