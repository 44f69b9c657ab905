"""Blender's ``gpu`` module (and ``gpu_extras.batch``, ``mathutils.Matrix``) on a moderngl context:
the calls ``aov_addon/blender/gpu_preview.py`` makes, so that its own code runs without Blender.

What this copy stands for: Blender's translation of each call into GL. The shader declarations
are generated from ``GPUShaderCreateInfo`` the way Blender's GL backend generates them (samplers,
push constants as uniforms, vertex inputs, one stage interface with its interpolation, fragment
outputs at their slots); the blend modes are Blender's (``ADDITIVE_PREMULT``: one, one;
``MULTIPLY``: destination colour, zero); depth tests, masks and culling map one to one. The real
module on Blender's GPU context runs in tests/test_e2e_viewport.py.

    with fake_gpu.installed(ctx) as modules:
        from aov_addon.blender import gpu_preview   # imported with these modules
"""
from __future__ import annotations

import contextlib
import importlib
import sys
import types

import numpy as np

GLSL = {"FLOAT": "float", "VEC2": "vec2", "VEC3": "vec3", "VEC4": "vec4", "MAT3": "mat3",
        "MAT4": "mat4", "INT": "int", "IVEC2": "ivec2", "IVEC3": "ivec3", "IVEC4": "ivec4",
        "UINT": "uint", "BOOL": "bool"}
FORMATS = {"RGBA32F": (4, "f4"), "RG32F": (2, "f4"), "R32F": (1, "f4")}
BLEND = {"ADDITIVE_PREMULT": ("ONE", "ONE"), "MULTIPLY": ("DST_COLOR", "ZERO")}
DEPTH = {"LESS": "<", "LESS_EQUAL": "<=", "GREATER_EQUAL": ">=", "GREATER": ">", "ALWAYS": "1"}


class Buffer:
    def __init__(self, fmt, size, data=None):
        self.array = np.asarray(data if data is not None else np.zeros(size),
                                dtype=np.float32 if fmt == "FLOAT" else np.int32).reshape(-1)


class GPUTexture:
    def __init__(self, size, format="RGBA8", data=None):
        ctx = _ctx()
        self.size, self.format = tuple(size), format
        if format == "DEPTH_COMPONENT32F":
            self.tex = ctx.depth_texture(self.size)
        else:
            components, dtype = FORMATS[format]
            raw = None if data is None else data.array.astype(np.float32).tobytes()
            self.tex = ctx.texture(self.size, components, raw, dtype=dtype)
            self.tex.filter = (ctx.NEAREST, ctx.NEAREST)
        _made.append(self.tex)

    def read(self) -> np.ndarray:
        """(h, w, components) float32, rows bottom to top (GL order)."""
        components = FORMATS[self.format][0]
        return np.frombuffer(self.tex.read(), dtype=np.float32).reshape(self.size[1], self.size[0], components)


class GPUFrameBuffer:
    def __init__(self, depth_slot=None, color_slots=()):
        if isinstance(color_slots, GPUTexture):
            color_slots = (color_slots,)
        self.fbo = _ctx().framebuffer([t.tex for t in color_slots], depth_slot.tex if depth_slot else None)
        _made.append(self.fbo)

    @contextlib.contextmanager
    def bind(self):
        previous = _state["fbo"]
        _use(self.fbo)
        try:
            yield self
        finally:
            _use(previous)

    def clear(self, color=None, depth=None):
        # Blender writes the depth of a clear that names one whatever the depth mask, and leaves
        # the depth alone otherwise
        self.fbo.depth_mask = depth is not None
        self.fbo.clear(*(color or (0.0, 0.0, 0.0, 0.0)), depth=1.0 if depth is None else depth)
        self.fbo.depth_mask = _state["depth_mask"]

    def read_color(self, x, y, w, h, channels, slot, fmt):
        raw = self.fbo.read(viewport=(x, y, w, h), components=channels, attachment=slot, dtype="f4")
        return Buffer("FLOAT", w * h * channels, np.frombuffer(raw, dtype=np.float32))


class GPUStageInterfaceInfo:
    def __init__(self, name):
        self.name, self.members = name, []

    def smooth(self, type_, name):
        self.members.append(("smooth", type_, name))

    def flat(self, type_, name):
        self.members.append(("flat", type_, name))

    def no_perspective(self, type_, name):
        self.members.append(("noperspective", type_, name))


class GPUShaderCreateInfo:
    def __init__(self):
        self.samplers, self.constants, self.inputs, self.outputs = [], [], [], []
        self.interface, self.vertex, self.fragment = None, "", ""

    def sampler(self, slot, type_, name):
        assert type_ == "FLOAT_2D" and slot == len(self.samplers)
        self.samplers.append(name)

    def push_constant(self, type_, name, size=0):
        self.constants.append((type_, name, size))

    def vertex_in(self, slot, type_, name):
        assert slot == len(self.inputs)
        self.inputs.append((type_, name))

    def vertex_out(self, interface):
        self.interface = interface

    def fragment_out(self, slot, type_, name):
        self.outputs.append((slot, type_, name))

    def vertex_source(self, source):
        self.vertex = source

    def fragment_source(self, source):
        self.fragment = source


def create_from_info(info: GPUShaderCreateInfo) -> "GPUShader":
    shared = [f"uniform sampler2D {n};" for n in info.samplers]
    shared += [f"uniform {GLSL[t]} {n}{f'[{s}]' if s else ''};" for t, n, s in info.constants]
    members = info.interface.members if info.interface else []
    vertex = (["#version 410 core"] + shared + [f"in {GLSL[t]} {n};" for t, n in info.inputs]
              + [f"{q} out {GLSL[t]} {n};" for q, t, n in members] + [info.vertex])
    fragment = (["#version 410 core"] + shared + [f"{q} in {GLSL[t]} {n};" for q, t, n in members]
                + [f"layout(location = {s}) out {GLSL[t]} {n};" for s, t, n in info.outputs] + [info.fragment])
    prog = _ctx().program(vertex_shader="\n".join(vertex), fragment_shader="\n".join(fragment))
    _made.append(prog)
    return GPUShader(prog, info.samplers, [n for _t, n in info.inputs])


class BuiltinShader:
    """``gpu.shader.from_builtin``'s: Blender keeps it for the session; bound, it draws nothing here."""

    def __init__(self, name):
        self.name = name

    def bind(self):
        pass


class GPUShader:
    def __init__(self, prog, samplers, inputs):
        self.prog, self.samplers, self.inputs, self.bound_textures = prog, samplers, inputs, {}

    def bind(self):
        pass

    def _set(self, name, values):
        if name in self.prog:   # Blender ignores a push constant the compiler dropped
            self.prog[name].write(np.asarray(values, dtype=np.float32).tobytes())

    def uniform_float(self, name, value):
        if isinstance(value, Matrix):
            value = value.rows.T           # column-major, as Blender uploads a Matrix
        self._set(name, np.ravel(value))

    def uniform_int(self, name, value):
        if name in self.prog:
            self.prog[name].value = int(value)

    def uniform_sampler(self, name, texture):
        unit = self.samplers.index(name)
        if name in self.prog:
            self.prog[name].value = unit
        self.bound_textures[unit] = texture

    def uniform_from_name(self, name):
        return name

    def uniform_vector_float(self, location, buffer, length, count):
        self._set(location, buffer.array[:length * count])


class GPUVertFormat:
    def __init__(self):
        self.attrs = []

    def attr_add(self, id, comp_type, len, fetch_mode):
        self.attrs.append((id, len))


class GPUVertBuf:
    def __init__(self, fmt, count):
        self.fmt, self.count, self.data = fmt, count, {}

    def attr_fill(self, id, data):
        self.data[id] = np.asarray(data, dtype=np.float32).reshape(self.count, -1)


class GPUBatch:
    def __init__(self, type="TRIS", buf=None, elem=None):
        assert type == "TRIS"
        self.buf, self.elem, self._vaos = buf, elem, {}

    def _vao(self, shader):
        if id(shader) not in self._vaos:
            ctx = _ctx()
            content = []
            for name, data in self.buf.data.items():
                if name in shader.inputs and name in shader.prog:
                    vbo = ctx.buffer(data.astype(np.float32).tobytes())
                    _made.append(vbo)
                    content.append((vbo, f"{data.shape[1]}f", name))
            index = None
            if self.elem is not None:
                index = ctx.buffer(np.asarray(self.elem, dtype=np.int32).tobytes())
                _made.append(index)
            vao = ctx.vertex_array(shader.prog, content, index_buffer=index, index_element_size=4)
            _made.append(vao)
            self._vaos[id(shader)] = vao
        return self._vaos[id(shader)]

    def _apply(self, shader):
        for unit, texture in shader.bound_textures.items():
            texture.tex.use(unit)

    def draw(self, shader):
        self._apply(shader)
        self._vao(shader).render(vertices=len(self.elem) if self.elem is not None else self.buf.count)

    def draw_instanced(self, shader, instance_start=0, instance_count=0):
        assert instance_start == 0
        self._apply(shader)
        self._vao(shader).render(instances=int(instance_count))


def batch_for_shader(shader, type, content, indices=None):
    count = len(next(iter(content.values())))
    fmt = GPUVertFormat()
    buf = GPUVertBuf(fmt, count)
    for name, data in content.items():
        buf.attr_fill(name, data)
    return GPUBatch(type=type, buf=buf, elem=None if indices is None else np.asarray(indices).ravel())


class Matrix:
    def __init__(self, rows):
        self.rows = np.asarray(rows, dtype=np.float64)


# -- gpu.state ---------------------------------------------------------------------------------

def blend_set(mode):
    ctx = _ctx()
    _state["blend"] = mode
    if mode == "NONE":
        ctx.disable(ctx.BLEND)
    else:
        ctx.enable(ctx.BLEND)
        ctx.blend_func = tuple(getattr(ctx, f) for f in BLEND[mode])


def depth_test_set(mode):
    ctx = _ctx()
    _state["depth_test"] = mode
    if mode == "NONE":
        ctx.disable(ctx.DEPTH_TEST)
    else:
        ctx.enable(ctx.DEPTH_TEST)
        ctx.depth_func = DEPTH[mode]


def depth_mask_set(value):
    _state["depth_mask"] = bool(value)     # global in GL; moderngl keeps it per framebuffer
    _state["fbo"].depth_mask = bool(value)


def face_culling_set(mode):
    ctx = _ctx()
    _state["culling"] = mode
    if mode == "NONE":
        ctx.disable(ctx.CULL_FACE)
    else:
        ctx.enable(ctx.CULL_FACE)
        ctx.cull_face = mode.lower()


def viewport_set(x, y, w, h):
    _state["fbo"].viewport = (x, y, w, h)


_state: dict = {}
_made: list = []


def _use(fbo):
    """Bind ``fbo`` keeping the global depth mask (Blender's bind keeps it; moderngl's applies the
    framebuffer's own)."""
    _state["fbo"] = fbo
    fbo.depth_mask = _state["depth_mask"]
    fbo.use()


def _ctx():
    return _state["ctx"]


def _modules():
    gpu = types.ModuleType("gpu")
    gpu.types = types.SimpleNamespace(GPUShaderCreateInfo=GPUShaderCreateInfo, GPUStageInterfaceInfo=GPUStageInterfaceInfo,
                                      GPUTexture=GPUTexture, GPUFrameBuffer=GPUFrameBuffer, Buffer=Buffer,
                                      GPUVertFormat=GPUVertFormat, GPUVertBuf=GPUVertBuf, GPUBatch=GPUBatch)
    gpu.shader = types.SimpleNamespace(create_from_info=create_from_info, from_builtin=BuiltinShader)
    gpu.state = types.SimpleNamespace(
        blend_set=blend_set, depth_test_set=depth_test_set, depth_mask_set=depth_mask_set,
        face_culling_set=face_culling_set, viewport_set=viewport_set,
        blend_get=lambda: _state["blend"], depth_test_get=lambda: _state["depth_test"],
        depth_mask_get=lambda: _state["depth_mask"])
    extras = types.ModuleType("gpu_extras")
    extras_batch = types.ModuleType("gpu_extras.batch")
    extras_batch.batch_for_shader = batch_for_shader
    extras.batch = extras_batch
    mathutils = types.ModuleType("mathutils")
    mathutils.Matrix = Matrix
    return {"gpu": gpu, "gpu_extras": extras, "gpu_extras.batch": extras_batch, "mathutils": mathutils}


@contextlib.contextmanager
def installed(ctx, idle_fbo):
    """The fake modules in ``sys.modules`` (and a fresh ``aov_addon.blender.gpu_preview`` built on
    them) on ``ctx``, in Blender's default state (blend NONE, depth test NONE, depth mask on, no
    culling); everything made is released and the modules put back afterwards."""
    saved = {name: sys.modules.get(name) for name in (*_modules(), "aov_addon.blender.gpu_preview")}
    _state.clear()
    _state.update(ctx=ctx, fbo=idle_fbo, blend="NONE", depth_test="NONE", depth_mask=True, culling="NONE")
    _made.clear()
    sys.modules.update(_modules())
    sys.modules.pop("aov_addon.blender.gpu_preview", None)
    ctx.disable(ctx.BLEND | ctx.DEPTH_TEST | ctx.CULL_FACE)
    _use(idle_fbo)
    try:
        yield importlib.import_module("aov_addon.blender.gpu_preview")
    finally:
        for obj in reversed(_made):
            obj.release()
        _made.clear()
        idle_fbo.depth_mask = True
        idle_fbo.use()
        ctx.disable(ctx.BLEND | ctx.DEPTH_TEST | ctx.CULL_FACE)
        for name, module in saved.items():
            if module is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = module
        _state.clear()
