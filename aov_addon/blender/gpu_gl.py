"""A moderngl-shaped GL context over Blender's ``gpu`` module: the bake's renderers run on it
unchanged (the gather, the texel G-buffer, the camera pass), on Blender's own GPU context, with no
compiled wheels.

Only what those renderers call exists here (programs, vertex buffers, float and integer textures,
texture arrays, framebuffers, depth test, the two blend modes they use, scissor); anything else raises
``GpuPathUnsupported`` with the reason. What the gpu module lacks, and how each use is met:

- No integer texture uploads (``GPUTexture`` takes only FLOAT buffers): an integer table's bits
  are uploaded as an RGBA32F texture and copied into the integer texture by a draw that reads
  them back as ints (``floatBitsToInt``); bits, NaN patterns included, survive both steps.
- No per-instance attributes: a per-instance buffer's rows go up as a float texture and the vertex
  stage reads its instance's from there (``pull_instances``; the bits unchanged). No memory
  barrier call: Blender issues one after each compute dispatch, so a trivial one is dispatched.
  No depth clamp: it comes from the OpenGL library (ctypes; Blender's OpenGL state manager never
  sets it). Images for the union rule's atomics are declared like samplers. Where that all runs
  (tried once, ``atomics_available``: the OpenGL backend) the camera pass sees ``version_code``
  430 and ORs its masks as on moderngl, bit for bit; elsewhere (Vulkan, Metal) 410, and its
  G-buffer's receivers go through the gather, as on GL 4.1 (``camera_pass.UNION_ATOMICS_GL``).
- Integer textures read back wrongly, Blender 4.x's Buffers report strides that are not their
  memory's order, and Vulkan copies whole texels into a read's buffer: every read goes through a
  framebuffer's ``read_color`` of all channels (integers: drawn out as float bits first) and
  ``buffer_array``.
- Declarations come from the GLSL (``shader_source.split_interface``) and go to
  ``GPUShaderCreateInfo``; a program's uniforms are set at draw time (push constants).

Every object's GPU memory is Blender's; ``release`` drops the references. Runs on Blender's main
thread only (the gpu module's context is the UI's, or the one ``gpu.init()`` makes in background).
"""
from __future__ import annotations

import re
import struct

import gpu
import numpy as np

from ..core import shader_source
from ..core.errors import AOVError
from ..core.prisms import strip_triangles

TYPES = {"float": "FLOAT", "vec2": "VEC2", "vec3": "VEC3", "vec4": "VEC4", "mat3": "MAT3",
         "mat4": "MAT4", "int": "INT", "ivec2": "IVEC2", "ivec3": "IVEC3", "ivec4": "IVEC4",
         "uint": "UINT", "uvec2": "UVEC2", "uvec3": "UVEC3", "uvec4": "UVEC4", "bool": "BOOL"}
SAMPLERS = {"sampler2D": "FLOAT_2D", "isampler2D": "INT_2D", "usampler2D": "UINT_2D",
            "sampler2DArray": "FLOAT_2D_ARRAY", "usampler2DArray": "UINT_2D_ARRAY"}
IMAGES = {"uimage2DArray": "UINT_2D_ARRAY", "uimage2D": "UINT_2D", "iimage2D": "INT_2D", "image2D": "FLOAT_2D"}
INTERPOLATION = {"smooth": "smooth", "flat": "flat", "noperspective": "no_perspective"}
FORMATS = {("f4", 1): "R32F", ("f4", 2): "RG32F", ("f4", 4): "RGBA32F", ("i4", 1): "R32I",
           ("i4", 2): "RG32I", ("i4", 4): "RGBA32I", ("u4", 1): "R32UI", ("u4", 2): "RG32UI",
           ("u4", 4): "RGBA32UI"}
DEPTH_TESTS = {"<": "LESS", "<=": "LESS_EQUAL", ">": "GREATER", ">=": "GREATER_EQUAL"}


_PARKED: list = []


def park_shader() -> None:
    """Leave a shader Blender keeps for the whole session (a builtin) bound after our draws.
    Blender skips binding a shader whose pointer equals its context's last bound one; one of ours
    left there and then freed would make the next shader allocated at its address draw with the
    freed one's program (seen: a camera bake after bakes at other distances drew no occlusion)."""
    if not _PARKED:
        _PARKED.append(gpu.shader.from_builtin("UNIFORM_COLOR"))
    _PARKED[0].bind()


class GpuPathUnsupported(AOVError, RuntimeError):
    """What a bake asked of the gpu module that it cannot do (the moderngl path can)."""


def create_shader(name: str, vertex: str, fragment: str, pulled: tuple = ()):
    """A GPUShader from two sources (``shader_source.load``; any #version is dropped) whose
    interface is declared in the GLSL. ``pulled``: per-instance attributes ((name, first float,
    count) of ``instance_layout``) read from the ``aov_instances`` texture instead of vertex
    inputs (``pull_instances``). Returns (shader, the vertex stage's declarations, the fragment
    stage's)."""
    vbody, vdecl = shader_source.split_interface(vertex)
    fbody, fdecl = shader_source.split_interface(fragment)
    if pulled:
        vbody = pull_instances(vbody, pulled, {d.name: d.type for d in vdecl if d.kind == "in"})
        vdecl = [d for d in vdecl if not (d.kind == "in" and d.name in {p[0] for p in pulled})] + list(PULL_DECLARATIONS)
    info = gpu.types.GPUShaderCreateInfo()
    samplers, constants, images = [], set(), []
    for d in vdecl + fdecl:
        if d.kind == "sampler" and d.name not in samplers:
            if d.type not in SAMPLERS:
                raise shader_source.ShaderSourceError(f"{name}: sampler type {d.type} not handled")
            info.sampler(len(samplers), SAMPLERS[d.type], d.name)
            samplers.append(d.name)
        elif d.kind == "image" and d.name not in images:
            if d.type not in IMAGES:
                raise shader_source.ShaderSourceError(f"{name}: image type {d.type} not handled")
            info.image(len(images), d.interpolation.upper(), IMAGES[d.type], d.name,
                       qualifiers={"READ", "WRITE", "NO_RESTRICT"})
            images.append(d.name)
        elif d.kind == "uniform" and d.name not in constants:
            info.push_constant(TYPES[d.type], d.name, d.size)
            constants.add(d.name)
    for slot, d in enumerate(x for x in vdecl if x.kind == "in"):
        info.vertex_in(slot, TYPES[d.type], d.name)
    varyings = [d for d in vdecl if d.kind == "out"]
    if varyings:
        interface = gpu.types.GPUStageInterfaceInfo(f"aov_{name}_iface")
        for d in varyings:
            getattr(interface, INTERPOLATION[d.interpolation])(TYPES[d.type], d.name)
        info.vertex_out(interface)
    for d in fdecl:
        if d.kind == "out":
            info.fragment_out(d.location or 0, TYPES[d.type], d.name)
    info.vertex_source(vbody)
    info.fragment_source(fbody)
    return gpu.shader.create_from_info(info), vdecl, fdecl


# the texture and the push constant a vertex stage with pulled instance attributes reads
PULL_DECLARATIONS = (shader_source.Declaration("sampler", "sampler2D", "aov_instances"),
                     shader_source.Declaration("uniform", "int", "aov_instances_per_row"))
_MAIN = re.compile(r"void\s+main\s*\(\s*\)\s*\{")


def pull_instances(body: str, pulled: tuple, types: dict) -> str:
    """The vertex stage ``body`` with its per-instance attributes ``pulled`` ((name, first float,
    count)) made globals that main() first reads from the RGBA32F texture ``aov_instances``:
    instance i is ``texels`` texels from column texels·(i mod per row) of row i div per row, its
    floats in the layout's order (Blender's gpu module has no per-instance vertex attributes)."""
    floats = max(first + count for _name, first, count in pulled)
    texels = -(-floats // 4)
    lines = [f"{types[name]} {name};" for name, _first, _count in pulled]
    lines += ["void aov_pull_instance() {",
              "    int row = gl_InstanceID / aov_instances_per_row;",
              f"    int x = (gl_InstanceID - row * aov_instances_per_row) * {texels};"]
    lines += [f"    vec4 t{k} = texelFetch(aov_instances, ivec2(x + {k}, row), 0);" for k in range(texels)]
    for name, first, count in pulled:
        parts = ", ".join(f"t{(first + j) // 4}.{'xyzw'[(first + j) % 4]}" for j in range(count))
        lines.append(f"    {name} = {types[name]}({parts});")
    lines.append("}")
    found = _MAIN.search(body)
    if found is None:
        raise shader_source.ShaderSourceError("no main() in the vertex stage")
    return (body[:found.start()] + "\n".join(lines) + "\n" + found.group(0) + "\n    aov_pull_instance();"
            + body[found.end():])


def float_buffer(values) -> "gpu.types.Buffer":
    """A FLOAT gpu Buffer of ``values``' bytes (any 4-byte dtype: its bits, unchanged)."""
    flat = np.ascontiguousarray(values).reshape(-1)
    if flat.dtype.itemsize != 4:
        raise ValueError(f"4-byte values expected, got {flat.dtype}")
    flat = flat.view(np.float32)
    return gpu.types.Buffer("FLOAT", flat.size, flat)


def buffer_array(buffer) -> np.ndarray:
    """A FLOAT gpu Buffer's values as a float32 array in their logical order. Blender 4.x's Buffer
    reports strides that are not its memory's order (numpy would read it scrambled): there the
    values go through ``to_list``."""
    view = memoryview(buffer)
    if view.c_contiguous:
        return np.frombuffer(view, dtype=np.float32).reshape(view.shape).copy()
    return np.array(buffer.to_list(), dtype=np.float32)


class _Uniform:
    """``program[name]``: ``.value`` (a number, a tuple, a sampler's unit) or ``.write(bytes)``."""

    def __init__(self, program: "Program", declaration):
        self._program, self.declaration = program, declaration

    @property
    def value(self):
        return self._program.values.get(self.declaration.name)

    @value.setter
    def value(self, value):
        self._program.values[self.declaration.name] = value

    def write(self, data: bytes) -> None:
        kind = "i" if self.declaration.type.startswith(("int", "ivec", "bool")) else "f"
        self._program.values[self.declaration.name] = struct.unpack(f"{len(data) // 4}{kind}", data)


class Program:
    """The uniforms' values of a pair of sources, and their GPUShaders, compiled when first drawn:
    one as declared, one per layout of pulled instance attributes (``pull_instances``)."""

    def __init__(self, vertex: str, fragment: str, name: str = "aov"):
        self._sources, self._name = (vertex, fragment), name
        _body, vdecl = shader_source.split_interface(vertex)
        _body, fdecl = shader_source.split_interface(fragment)
        self._declared = {d.name: d for d in vdecl + fdecl if d.kind in ("uniform", "sampler", "image")}
        self._declared.update({d.name: d for d in PULL_DECLARATIONS})
        self.inputs = [d for d in vdecl if d.kind == "in"]
        self.values: dict = {}
        self._shaders: dict = {}

    @property
    def shader(self):
        return self.variant(())

    def variant(self, pulled: tuple):
        """The GPUShader whose instance attributes ``pulled`` are read from a texture (() none)."""
        if pulled not in self._shaders:  # Blender compiles slowly: once per program and layout
            self._shaders[pulled] = create_shader(self._name, *self._sources, pulled)[0]
        return self._shaders[pulled]

    def __getitem__(self, name: str) -> _Uniform:
        if name not in self._declared:
            raise KeyError(name)
        return _Uniform(self, self._declared[name])

    def get(self, name: str, default=None):
        return self[name] if name in self._declared else default

    def apply(self, units: dict, images: dict | None = None, pulled: tuple = (), extra: dict | None = None):
        """Bind the shader of ``pulled`` and set every uniform given a value (samplers: the
        texture on their unit; images: the texture bound to their image unit), then ``extra``'s
        (name: value, a texture for a sampler); returns the shader."""
        shader = self.variant(pulled)
        shader.bind()
        for name, value in {**self.values, **(extra or {})}.items():
            d = self._declared[name]
            if d.kind == "sampler":
                texture = value if isinstance(value, (Texture, _Bound)) else units.get(value)
                if texture is None:
                    raise GpuPathUnsupported(f"no texture on unit {value} for sampler {name}")
                shader.uniform_sampler(name, texture.gpu)
            elif d.kind == "image":
                if images is None or value not in images:
                    raise GpuPathUnsupported(f"no texture on image unit {value} for image {name}")
                shader.image(name, images[value].gpu)
            elif d.size:
                values = np.asarray(value, dtype=np.float32).reshape(-1)
                shader.uniform_vector_float(shader.uniform_from_name(name), float_buffer(values), 1, len(values))
            elif d.type.startswith(("int", "ivec", "bool", "uint", "uvec")):
                shader.uniform_int(name, value if np.ndim(value) == 0 else tuple(int(v) for v in value))
            else:
                shader.uniform_float(name, float(value) if np.ndim(value) == 0 else tuple(float(v) for v in value))
        return shader

    def release(self) -> None:
        self._shaders.clear()


class Buffer:
    """Vertex data: the bytes, turned into a GPUVertBuf by the vertex array that reads them."""

    def __init__(self, data: bytes):
        self.data = bytes(data)
        self.instances = None  # (texture, per row) of its rows as per-instance data, once drawn so

    def release(self) -> None:
        self.data = b""
        self.instances = None


_LAYOUT = re.compile(r"^(\d+)([fx])(4)?$")


def _parse_layout(layout: str) -> tuple:
    """([(components, is_padding)], per instance) of a moderngl layout of 4-byte floats ('3f 3f 1f',
    '2f 5x4', '3f 3f 3f 1f/i')."""
    instanced = layout.endswith("/i")
    out = []
    for part in layout[:-2].split() if instanced else layout.split():
        found = _LAYOUT.match(part)
        if not found:
            raise GpuPathUnsupported(f"vertex layout {layout!r}: only float attributes (and padding) "
                                     "are drawn on Blender's gpu module")
        count, kind = int(found.group(1)), found.group(2)
        out.append((count, kind == "x"))
    return out, instanced


INSTANCE_TEXELS_PER_ROW = 4096


def instance_texture(data: np.ndarray):
    """(GPUTexture, instances per row) holding instance rows data (n, floats) float32 for
    ``pull_instances``: each instance ceil(floats / 4) RGBA32F texels, bits unchanged."""
    n, floats = data.shape
    texels = -(-floats // 4)
    per_row = max(1, min(max(1, n), INSTANCE_TEXELS_PER_ROW // texels))
    rows = max(1, -(-n // per_row))
    padded = np.zeros((rows * per_row, texels * 4), dtype=np.float32)
    padded[:n, :floats] = data
    return _gpu_texture((per_row * texels, rows), "RGBA32F", float_buffer(padded)), per_row


class VertexArray:
    """A batch of TRIS from one interleaved float buffer (or no buffer: a full-screen triangle);
    a per-instance buffer ('/i') with an index buffer draws the indexed triangles (or the strip's,
    as its render's mode says) once per instance, the instance data pulled from a texture
    (``pull_instances``)."""

    def __init__(self, ctx: "GpuContext", program: Program, content: list, index_buffer=None):
        self._ctx, self.program = ctx, program
        self.fullscreen = not content
        self.pulled, self._instances, self._indices, self._mode = (), None, None, None
        if not content:
            fmt = gpu.types.GPUVertFormat()
            fmt.attr_add(id="aov_unused", comp_type="F32", len=1, fetch_mode="FLOAT")
            vbo = gpu.types.GPUVertBuf(fmt, 3)
            vbo.attr_fill("aov_unused", [0.0, 0.0, 0.0])
            self._batch, self.vertices = gpu.types.GPUBatch(type="TRIS", buf=vbo), 3
            return
        if len(content) != 1:
            raise GpuPathUnsupported("one vertex buffer per vertex array on Blender's gpu module")
        buffer, layout, *names = content[0]
        parts, instanced = _parse_layout(layout)
        if instanced != (index_buffer is not None):
            raise GpuPathUnsupported("on Blender's gpu module an index buffer goes with per-instance data")
        stride = sum(count for count, _pad in parts)
        data = np.frombuffer(buffer.data, dtype=np.float32).reshape(-1, stride)
        declared = {d.name for d in program.inputs}
        columns, at = [], 0
        names = iter(names)
        for count, pad in parts:
            if not pad:
                name = next(names)
                if name in declared:
                    columns.append((name, at, count))
            at += count
        if instanced:
            self._indexed_instances(buffer, data, columns, index_buffer)
            return
        fmt = gpu.types.GPUVertFormat()
        for name, _start, count in columns:
            fmt.attr_add(id=name, comp_type="F32", len=count, fetch_mode="FLOAT")
        self.vertices = len(data)
        vbo = gpu.types.GPUVertBuf(fmt, max(1, len(data)))
        for name, start, count in columns:
            column = np.ascontiguousarray(data[:, start:start + count])
            vbo.attr_fill(name, column if count > 1 else column.reshape(-1))
        self._batch = gpu.types.GPUBatch(type="TRIS", buf=vbo)

    def _indexed_instances(self, buffer: "Buffer", data: np.ndarray, columns: list, index_buffer) -> None:
        """The index buffer kept for the batch its render's mode makes (``_indexed_batch``), its
        instances' data a texture made once per buffer (a kept buffer keeps it)."""
        self._indices = np.frombuffer(index_buffer.data, dtype=np.uint32)
        self.pulled = tuple(columns)
        if buffer.instances is None:
            buffer.instances = instance_texture(data)
        self._instances = buffer.instances
        self.vertices = len(data)

    def _indexed_batch(self, mode) -> None:
        """The batch of the indexed triangles (gl_VertexID: the index): a strip's as a TRIS index
        buffer, wound as GL winds a strip (``prisms.strip_triangles``)."""
        if self._mode == mode:
            return
        indices = self._indices
        tris = strip_triangles(indices) if mode == GpuContext.TRIANGLE_STRIP else indices.reshape(-1, 3)
        fmt = gpu.types.GPUVertFormat()
        fmt.attr_add(id="aov_unused", comp_type="F32", len=1, fetch_mode="FLOAT")
        vbo = gpu.types.GPUVertBuf(fmt, int(indices.max()) + 1)
        vbo.attr_fill("aov_unused", [0.0] * (int(indices.max()) + 1))
        elements = gpu.types.GPUIndexBuf(type="TRIS", seq=[tuple(t) for t in tris.tolist()])
        self._batch, self._mode = gpu.types.GPUBatch(type="TRIS", buf=vbo, elem=elements), mode

    def render(self, mode=None, vertices: int | None = None, instances: int = 1) -> None:
        if self._instances is None and instances != 1:
            raise GpuPathUnsupported("instanced draws need per-instance data on Blender's gpu module path")
        if not self.vertices:
            return
        if self._instances is None:
            self._ctx.draw(self.program, self._batch, self.fullscreen)
            return
        self._indexed_batch(mode)
        texture, per_row = self._instances
        self._ctx.draw(self.program, self._batch, instances=min(int(instances), self.vertices), pulled=self.pulled,
                       extra={"aov_instances": _Bound(texture), "aov_instances_per_row": per_row})

    def release(self) -> None:
        self._batch, self._mode = None, None
        self._instances = None


class _Bound:
    """A bare GPUTexture given to a sampler (``Program.apply``'s extra values)."""

    def __init__(self, texture):
        self.gpu = texture


class Texture:
    """A GPUTexture; ``read()`` gives its texels' bytes (rows bottom to top), as moderngl does."""

    def __init__(self, ctx: "GpuContext", gpu_texture, size: tuple, components: int, dtype: str):
        self._ctx = ctx
        self.gpu, self.size, self.components, self.dtype = gpu_texture, tuple(size), components, dtype
        self.filter = None

    def use(self, location: int = 0) -> None:
        self._ctx.units[location] = self

    def read(self) -> bytes:
        w, h = self.size
        if self.dtype in ("i4", "u4"):  # the gpu module reads integer textures wrongly: via floats
            return self._ctx.read_bits(self)
        # through a framebuffer, every channel: GPUTexture.read() gives one channel in Blender 4.x
        fbo = gpu.types.GPUFrameBuffer(color_slots=(self.gpu,))
        with fbo.bind():
            data = fbo.read_color(0, 0, w, h, self.components, 0, "FLOAT")
        return buffer_array(data).reshape(h, w, -1).tobytes()

    def release(self) -> None:
        self.gpu = None


class TextureArray:
    """A layered R32UI GPUTexture: the union rule's ray masks (moderngl's ``texture_array``):
    cleared to zero, bound to an image unit for the prisms' atomics, read as a sampler by the
    resolve, read back layer by layer (bent normals)."""

    def __init__(self, ctx: "GpuContext", size: tuple):
        self._ctx = ctx
        self.size = tuple(int(v) for v in size)
        self.gpu = gpu.types.GPUTexture(self.size[:2], layers=self.size[2], format="R32UI")
        self.components, self.dtype, self.filter = 1, "u4", None

    def write(self, data: bytes, viewport=None) -> None:
        if any(data):
            raise GpuPathUnsupported("a texture array is only ever cleared on Blender's gpu module")
        self.gpu.clear(format="UINT", value=(0,))

    def bind_to_image(self, unit: int, read: bool = True, write: bool = True) -> None:
        self._ctx.images[unit] = self

    def use(self, location: int = 0) -> None:
        self._ctx.units[location] = self

    def read(self) -> bytes:
        """Every layer's texels (layers, rows bottom to top, columns) as uint32 bytes."""
        return self._ctx.read_layers(self)

    def release(self) -> None:
        self.gpu = None


class Framebuffer:
    """A GPUFrameBuffer with moderngl's per-framebuffer state (viewport, scissor, depth mask)."""

    def __init__(self, ctx: "GpuContext", colors: list, depth: Texture | None):
        self._ctx, self.colors, self.depth = ctx, colors, depth
        self.gpu = gpu.types.GPUFrameBuffer(depth_slot=depth.gpu if depth else None,
                                            color_slots=tuple(t.gpu for t in colors))
        self.size = (colors or [depth])[0].size
        self.viewport = (0, 0, *self.size)
        self.scissor = None
        self.depth_mask = True

    def use(self) -> None:
        self._ctx.bound = self

    def clear(self, red=0.0, green=0.0, blue=0.0, alpha=0.0, depth=None, viewport=None) -> None:
        with self.gpu.bind():
            gpu.state.viewport_set(*(viewport or self.viewport))
            kwargs = {"color": (red, green, blue, alpha)} if self.colors else {}
            if depth is not None and self.depth is not None:
                gpu.state.depth_mask_set(True)
                kwargs["depth"] = float(depth)
            if viewport is not None:
                gpu.state.scissor_test_set(True)
                gpu.state.scissor_set(*viewport)
            self.gpu.clear(**kwargs)
            gpu.state.scissor_test_set(False)

    def release(self) -> None:
        self.gpu = None


class GpuContext:
    """The context the renderers are given (``ctx``): makes the objects above and draws them."""

    TRIANGLES, TRIANGLE_STRIP = "TRIS", "TRI_STRIP"
    NEAREST, LINEAR = "nearest", "linear"
    DEPTH_TEST, CULL_FACE, BLEND = 1, 2, 4
    ZERO, ONE, SRC_COLOR = "zero", "one", "src_color"
    FUNC_ADD = "add"
    ATOMICS_GL, NO_ATOMICS_GL = 430, 410  # about camera_pass.UNION_ATOMICS_GL

    def __init__(self):
        self.units: dict = {}
        self.bound: Framebuffer | None = None
        self._flags = 0
        self.blend_func = (self.ONE, self.ONE)
        self.blend_equation = self.FUNC_ADD
        self.depth_func = "<"
        self.cull_face = "back"
        self.front_face = "ccw"
        self._programs: dict = {}
        self._fullscreen = None
        self.images: dict = {}
        self._clamp = False
        self._atomics = None
        self._barrier = None

    @property
    def version_code(self) -> int:
        """430 where the union rule's camera pass can OR its masks with image atomics here (GL
        features the gpu module lacks come from the GL library: ``gl_library``), 410 elsewhere:
        that pass then runs its receivers through the gather."""
        if self._atomics is None:
            self._atomics = atomics_available()
        return self.ATOMICS_GL if self._atomics else self.NO_ATOMICS_GL

    @property
    def info(self) -> dict:
        return {"GL_RENDERER": gpu.platform.renderer_get(),
                "GL_VERSION": f"{gpu.platform.version_get()} (Blender gpu module, "
                              f"{gpu.platform.backend_type_get()})"}

    error = "GL_NO_ERROR"  # a failed gpu call raises in Python instead

    def enable(self, flags: int) -> None:
        self._flags |= flags

    def disable(self, flags: int) -> None:
        self._flags &= ~flags

    def enable_direct(self, name) -> None:
        if name != GL_DEPTH_CLAMP or not (self._atomics or camera_features()):
            raise GpuPathUnsupported("depth clamp is not available on Blender's gpu module here")
        self._clamp = True

    def disable_direct(self, name) -> None:
        self._clamp = False

    def memory_barrier(self, *_args) -> None:
        """The image atomics' writes made visible to the draws after: the gpu module issues a
        barrier (texture fetch, image access) after each compute dispatch, so one is dispatched."""
        if self.version_code < self.ATOMICS_GL:
            raise GpuPathUnsupported("memory barriers are not available on Blender's gpu module here")
        if self._barrier is None:
            self._barrier = _compute_shader("void main() {}")
        try:
            gpu.compute.dispatch(self._barrier, 1, 1, 1)
        finally:
            park_shader()

    def texture_array(self, size: tuple, components: int = 1, dtype: str = "u4") -> TextureArray:
        if (components, dtype) != (1, "u4") or self.version_code < self.ATOMICS_GL:
            raise GpuPathUnsupported("the union rule's image atomics are not available on Blender's gpu module here")
        return TextureArray(self, size)

    def program(self, vertex_shader: str, fragment_shader: str) -> Program:
        key = (vertex_shader, fragment_shader)
        if key not in self._programs:  # Blender compiles slowly; the renderers ask once per bake
            self._programs[key] = Program(vertex_shader, fragment_shader)
        return self._programs[key]

    def buffer(self, data: bytes) -> Buffer:
        return Buffer(data)

    def vertex_array(self, program: Program, content: list, index_buffer=None, **_kwargs) -> VertexArray:
        return VertexArray(self, program, content, index_buffer)

    def texture(self, size: tuple, components: int, data: bytes | None = None, dtype: str = "f4") -> Texture:
        fmt = FORMATS.get((dtype, components))
        if fmt is None:
            raise GpuPathUnsupported(f"no {components}-component {dtype} texture on Blender's gpu module")
        size = (int(size[0]), int(size[1]))
        if dtype == "f4":
            values = None if data is None else float_buffer(np.frombuffer(data, dtype=np.float32))
            return Texture(self, _gpu_texture(size, fmt, values), size, components, dtype)
        tex = Texture(self, gpu.types.GPUTexture(size, format=fmt), size, components, dtype)
        if data is not None:
            self._copy_bits(tex, data)
        return tex

    def depth_texture(self, size: tuple) -> Texture:
        return Texture(self, gpu.types.GPUTexture(tuple(size), format="DEPTH_COMPONENT32F"), size, 1, "depth")

    def renderbuffer(self, size: tuple) -> Texture:
        return Texture(self, gpu.types.GPUTexture(tuple(size), format="RGBA8"), size, 4, "u1")

    def framebuffer(self, color_attachments=(), depth_attachment=None) -> Framebuffer:
        return Framebuffer(self, list(color_attachments), depth_attachment)

    def finish(self) -> None:
        """Wait for the GPU: one texel of the framebuffer drawn last is read back (all of its
        channels: Blender's Vulkan backend copies whole texels into the buffer it is given)."""
        fbo = self.bound
        if fbo is not None and fbo.gpu is not None and fbo.colors and fbo.colors[0].dtype == "f4":
            with fbo.gpu.bind():
                fbo.gpu.read_color(0, 0, 1, 1, fbo.colors[0].components, 0, "FLOAT")

    def release(self) -> None:
        self._programs.clear()
        self.units.clear()
        self.images.clear()

    # -- drawing -----------------------------------------------------------------------------
    def draw(self, program: Program, batch, fullscreen: bool = False, instances: int | None = None,
             pulled: tuple = (), extra: dict | None = None) -> None:
        """Draw ``batch`` with ``program`` into the current framebuffer under moderngl's state.
        A full-screen triangle limited by a scissor is drawn into a viewport of the scissor's
        rectangle instead (the same fragments: gl_FragCoord is in framebuffer pixels), so that
        the gather's bands leave no scissor state behind in Blender's context."""
        fbo = self.bound
        if fbo is None:
            raise GpuPathUnsupported("no framebuffer bound")
        saved = gpu.state.blend_get(), gpu.state.depth_test_get(), gpu.state.depth_mask_get()
        with fbo.gpu.bind():
            try:
                if fbo.scissor is not None and fullscreen:
                    x, y, w, h = fbo.viewport
                    sx, sy, sw, sh = fbo.scissor
                    if (x, y, w, h) != (0, 0, *fbo.size):
                        raise GpuPathUnsupported("a scissor within a partial viewport")
                    gpu.state.viewport_set(sx, sy, sw, sh)
                elif fbo.scissor is not None:
                    gpu.state.viewport_set(*fbo.viewport)
                    gpu.state.scissor_test_set(True)
                    gpu.state.scissor_set(*fbo.scissor)
                else:
                    gpu.state.viewport_set(*fbo.viewport)
                depth = bool(self._flags & self.DEPTH_TEST)
                gpu.state.depth_test_set(DEPTH_TESTS[self.depth_func] if depth else "NONE")
                gpu.state.depth_mask_set(bool(depth and fbo.depth_mask and fbo.depth is not None))
                gpu.state.blend_set(self._blend() if self._flags & self.BLEND else "NONE")
                gpu.state.face_culling_set(self.cull_face.upper() if self._flags & self.CULL_FACE else "NONE")
                shader = program.apply(self.units, self.images, pulled, extra)
                clamp = self._clamp
                if clamp:
                    gl_library().glEnable(GL_DEPTH_CLAMP)
                try:
                    if instances is None:
                        batch.draw(shader)
                    else:
                        batch.draw_instanced(shader, instance_start=0, instance_count=int(instances))
                finally:
                    if clamp:
                        gl_library().glDisable(GL_DEPTH_CLAMP)
            finally:
                park_shader()
                gpu.state.scissor_test_set(False)
                gpu.state.face_culling_set("NONE")
                gpu.state.blend_set(saved[0])
                gpu.state.depth_test_set(saved[1])
                gpu.state.depth_mask_set(saved[2])

    def _blend(self) -> str:
        modes = {(self.ONE, self.ONE): "ADDITIVE_PREMULT", (self.ZERO, self.SRC_COLOR): "MULTIPLY"}
        mode = modes.get(tuple(self.blend_func))
        if mode is None or self.blend_equation != self.FUNC_ADD:
            raise GpuPathUnsupported(f"blend {self.blend_func} is not available on Blender's gpu module")
        return mode

    def read_bits(self, source: Texture) -> bytes:
        """An integer texture's texels' bytes: a draw writes their bits out as floats, read back."""
        w, h = source.size
        c = source.components
        target = Texture(self, gpu.types.GPUTexture((w, h), format="RGBA32F"), (w, h), 4, "f4")
        sampler = "isampler2D" if source.dtype == "i4" else "usampler2D"
        fragment = (f"uniform {sampler} values;\nlayout(location = 0) out vec4 bits;\n"
                    "void main() { bits = "
                    f"{'int' if source.dtype == 'i4' else 'uint'}BitsToFloat("
                    "texelFetch(values, ivec2(gl_FragCoord.xy), 0)); }\n")
        self._draw_once(fragment, "values", source, target)
        data = np.frombuffer(target.read(), dtype=np.float32).reshape(h, w, 4)[:, :, :c]
        return np.ascontiguousarray(data).tobytes()

    def read_layers(self, source: TextureArray) -> bytes:
        """A layered R32UI texture's texels, layer by layer: each drawn out as float bits."""
        w, h, layers = source.size
        target = Texture(self, gpu.types.GPUTexture((w, h), format="RGBA32F"), (w, h), 4, "f4")
        out = []
        for layer in range(layers):
            fragment = ("uniform usampler2DArray values;\nlayout(location = 0) out vec4 bits;\n"
                        "void main() { bits = vec4(uintBitsToFloat(texelFetch(values, ivec3(ivec2(gl_FragCoord.xy), "
                        f"{layer}), 0).x)); }}\n")
            self._draw_once(fragment, "values", source, target)
            out.append(np.frombuffer(target.read(), dtype=np.float32).reshape(h, w, 4)[:, :, 0])
        return np.ascontiguousarray(np.stack(out)).view(np.uint32).tobytes()

    def _draw_once(self, fragment: str, sampler: str, source: Texture, target: Texture) -> None:
        """One full-screen draw of ``fragment`` reading ``source`` through ``sampler`` into ``target``."""
        program = self.program(shader_source.load("fullscreen.vert"), fragment)
        program.values[sampler] = -1
        fbo = Framebuffer(self, [target], None)
        with fbo.gpu.bind():
            gpu.state.viewport_set(0, 0, *target.size)
            try:
                self._fullscreen_batch().draw(program.apply({-1: source}))
            finally:
                park_shader()

    def _fullscreen_batch(self):
        if self._fullscreen is None:
            self._fullscreen = VertexArray(self, None, [])._batch
        return self._fullscreen

    def _copy_bits(self, target: Texture, data: bytes) -> None:
        """Fill an integer texture with ``data``'s ints: their bits go up as floats and a draw
        writes them out as ints (the gpu module uploads FLOAT buffers only)."""
        w, h = target.size
        c = target.components
        values = np.zeros((h, w, 4), dtype=np.uint32)
        values[:, :, :c] = np.frombuffer(data, dtype=np.uint32).reshape(h, w, c)
        source = Texture(self, _gpu_texture((w, h), "RGBA32F", float_buffer(values)), (w, h), 4, "f4")
        kind = "int" if target.dtype == "i4" else "uint"
        out_type = {("int", 1): "int", ("uint", 1): "uint"}.get((kind, c), f"{kind[0]}vec{c}")
        swizzle = "xyzw"[:c]
        fragment = (f"uniform sampler2D bits;\nlayout(location = 0) out {out_type} value;\n"
                    f"void main() {{ value = floatBitsTo{'Int' if kind == 'int' else 'Uint'}("
                    f"texelFetch(bits, ivec2(gl_FragCoord.xy), 0).{swizzle}); }}\n")
        self._draw_once(fragment, "bits", source, target)


def _gpu_texture(size: tuple, fmt: str, data):
    if data is None:
        return gpu.types.GPUTexture(size, format=fmt)
    return gpu.types.GPUTexture(size, format=fmt, data=data)


GL_DEPTH_CLAMP = 0x864F
_GL = []


def gl_library():
    """The process's OpenGL library (ctypes), for the one state the gpu module does not set,
    depth clamp (Blender's OpenGL state manager never touches it, so it is enabled around a draw
    and disabled after); None where Blender draws with another backend or none is found."""
    if not _GL:
        _GL.append(_load_gl() if gpu.platform.backend_type_get() == "OPENGL" else None)
    return _GL[0]


def _load_gl():
    import ctypes
    import ctypes.util
    import sys
    names = {"win32": ["opengl32"], "darwin": ["/System/Library/Frameworks/OpenGL.framework/OpenGL"]}.get(
        sys.platform, ["libOpenGL.so.0", "libGL.so.1", ctypes.util.find_library("GL")])
    for name in names:
        try:
            lib = ctypes.WinDLL(name) if sys.platform == "win32" else ctypes.CDLL(name)
            lib.glEnable.argtypes = lib.glDisable.argtypes = [ctypes.c_uint]
            return lib
        except (OSError, AttributeError, TypeError):
            continue
    return None


def _compute_shader(source: str):
    info = gpu.types.GPUShaderCreateInfo()
    info.local_group_size(1, 1, 1)
    info.compute_source(source)
    return gpu.shader.create_from_info(info)


PROBE_VERTEX = """in float probe_corner;
in float probe_bit;
flat out int f_bit;
void main() {
    f_bit = int(probe_bit);
    gl_Position = vec4(gl_VertexID == 1 ? 3.0 : -1.0, gl_VertexID == 2 ? 3.0 : -1.0, 0.5, 1.0);
}
"""
PROBE_FRAGMENT = """layout(early_fragment_tests) in;
layout(r32ui) uniform coherent uimage2DArray probe;
flat in int f_bit;
layout(location = 0) out vec4 color;
void main() { imageAtomicOr(probe, ivec3(0, 0, 1), uint(f_bit)); color = vec4(1.0); }
"""


_PROBED: list = []


def camera_features() -> bool:
    """Whether the camera pass's prisms can be drawn here as moderngl draws them: depth clamp,
    per-instance data and image atomics (``_probe_atomics``, tried once per process: the backend
    does not change)."""
    if not _PROBED:
        _PROBED.append(_probe_atomics())
    return _PROBED[0]


def atomics_available() -> bool:
    """Whether the union rule's camera pass ORs its masks with image atomics here
    (``camera_features``); ``AOV_GPU_ATOMICS=0`` says no (the gather route)."""
    import os
    return os.environ.get("AOV_GPU_ATOMICS", "1") != "0" and camera_features()


def _probe_atomics() -> bool:
    """Tried on one pixel, on a context of its own (a pass may ask mid-way, its state bound): two
    instances (data pulled from a texture, an indexed triangle) OR their bits into layer 1 of a
    texture array with image atomics under depth clamp, a barrier (``gpu.compute``), the layers
    read back: 1 | 2. Needs ``GPUShaderCreateInfo.image``, ``gpu.compute`` and the OpenGL library
    (so, Blender's OpenGL backend)."""
    if not (hasattr(gpu, "compute") and hasattr(gpu.types.GPUShaderCreateInfo, "image")) or gl_library() is None:
        return False
    ctx = GpuContext()
    ctx._atomics = True  # for the probe's own calls
    made = []
    try:
        masks = ctx.texture_array((1, 1, 2))
        target = ctx.texture((1, 1), 1)
        fbo = ctx.framebuffer([target])
        made += [masks, target, fbo]
        masks.write(bytes(8))
        masks.bind_to_image(0)
        program = ctx.program(PROBE_VERTEX, PROBE_FRAGMENT)
        program["probe"].value = 0
        vbo = ctx.buffer(np.array([[0.0, 1.0], [0.0, 2.0]], dtype=np.float32).tobytes())
        ibo = ctx.buffer(np.array([0, 1, 2], dtype=np.uint32).tobytes())
        vao = ctx.vertex_array(program, [(vbo, "1f 1f/i", "probe_corner", "probe_bit")], index_buffer=ibo)
        fbo.use()
        ctx.enable_direct(GL_DEPTH_CLAMP)
        vao.render(ctx.TRIANGLES, vertices=3, instances=2)
        ctx.disable_direct(GL_DEPTH_CLAMP)
        ctx.memory_barrier()
        bits = np.frombuffer(masks.read(), dtype=np.uint32)
        return bits.tolist() == [0, 3]
    except Exception:  # noqa: BLE001 - any failure to run it means the gather route
        return False
    finally:
        for obj in made:
            obj.release()
        ctx.release()
