"""A material's alpha as Cycles renders it, read into plain data (``MaterialAlpha``).

Cycles' AO rays pass through a surface in proportion to its shader's alpha. Cycles ignores the
EEVEE settings (``blend_method``, ``alpha_threshold``); it uses the Principled BSDF's Alpha as a
fractional transparency. The shapes of graph understood here, behind the material output that
Cycles picks, with reroutes and muted nodes followed the way Cycles follows them:

    Principled Alpha  <- constant                               factor = the constant
    Principled Alpha  <- Image Texture.Alpha                    image alpha, fractional
    Principled Alpha  <- Math GREATER_THAN(image alpha, t)      image alpha clipped at t
    Principled Alpha  <- Math LESS_THAN(t, image alpha)         the same
    Principled Alpha  <- Math ROUND(image alpha)                clipped at 0.5
    Image Texture.Vector <- nothing / UV Map / Texture Coordinate.UV

Any other surface shader is opaque; anything else feeding Alpha or Vector is treated as opaque with
a ``warning`` sentence that says which material and node. ``corner_uvs`` reads the UVs the image
is looked up with. Imports bpy.
"""
from __future__ import annotations

from dataclasses import dataclass

import bpy
import numpy as np

__all__ = ["MaterialAlpha", "material_alpha", "corner_uvs"]

FRACTIONAL = -1.0  # MaterialAlpha.clip: no threshold, the alpha is used as it is


@dataclass(frozen=True)
class MaterialAlpha:
    """The alpha of one material; ``image`` (h, w) float32 is its Image Texture's alpha channel,
    row 0 = the bottom row (Blender's pixel order, v = 0), or None for a constant ``factor``."""
    factor: float             # constant alpha (the unlinked Principled Alpha); 1.0 with an image
    image: np.ndarray | None  # (h, w) float32 image alpha, row 0 at v = 0; None for a constant
    image_name: str | None
    nearest: bool             # the Image Texture node's interpolation is 'Closest'
    extension: str            # the node's extension: 'REPEAT', 'EXTEND', 'CLIP' or 'MIRROR'
    uv_map: str | None        # the UV Map node's map on the Vector input; None: the active-render one
    clip: float               # -1.0: the alpha is fractional; else t: alpha = 1 where alpha > t, else 0
    warning: str | None       # one sentence where the graph is not understood (then: opaque)


class _NotUnderstood(Exception):
    """A graph this module does not model; its one argument is the sentence for ``warning``."""


def _warned(sentence: str) -> MaterialAlpha:
    """An opaque MaterialAlpha that carries ``sentence``."""
    return MaterialAlpha(factor=1.0, image=None, image_name=None, nearest=False, extension="REPEAT",
                         uv_map=None, clip=FRACTIONAL, warning=sentence)


def _constant(value: float, clip: float) -> MaterialAlpha | None:
    """A constant alpha ``value``, through the threshold ``clip``; None where it is opaque."""
    value = min(max(float(value), 0.0), 1.0)  # Cycles' Principled BSDF saturates its Alpha
    if clip != FRACTIONAL:
        value = 1.0 if value > clip else 0.0
    if value >= 1.0:
        return None
    return MaterialAlpha(factor=value, image=None, image_name=None, nearest=False, extension="REPEAT",
                         uv_map=None, clip=FRACTIONAL, warning=None)


def _node_text(material, node) -> str:
    return f"material {material.name!r}: node {node.name!r} ({node.bl_idname})"


def _first_link(socket):
    """The link into the input ``socket`` that Cycles uses, or None: Cycles skips muted links,
    invalid ones (loops) and those from hidden-by-the-node (disabled) sockets."""
    for link in socket.links:
        if link.is_valid and not link.is_muted and link.from_socket.enabled:
            return link
    return None


def _source(material, socket):
    """The output socket whose value reaches the input ``socket``, or None where it is unlinked.

    Reroutes are passed through, and so are muted nodes (through their internal links, the way
    Cycles and Blender pass a muted node's input on)."""
    link = _first_link(socket)
    for _ in range(1000):  # a guard: links that loop are invalid, but be sure
        if link is None:
            return None
        out, node = link.from_socket, link.from_node
        if isinstance(node, bpy.types.NodeReroute):
            link = _first_link(node.inputs[0])
            if link is None:
                # a dangling reroute feeds its own default, not the socket's: not modelled
                raise _NotUnderstood(f"{_node_text(material, node)} is a reroute connected to nothing")
            continue
        if node.mute:
            passed = [il for il in node.internal_links if il.to_socket == out]
            if not passed:
                raise _NotUnderstood(f"{_node_text(material, node)} is muted and passes nothing on")
            link = _first_link(passed[0].from_socket)
            if link is None:
                raise _NotUnderstood(f"{_node_text(material, node)} is muted and passes on an unlinked input")
            continue
        return out
    raise _NotUnderstood(f"material {material.name!r}: its node links loop")


def _output_node(tree):
    """The material output Cycles renders: ``get_output_node('CYCLES')`` prefers an output whose
    target is Cycles over one for All, and the active one among equals (Blender's own rule)."""
    return tree.get_output_node("CYCLES")


def _has_transparent(material, socket, depth: int = 0) -> bool:
    """Whether a Transparent BSDF reaches the shader input ``socket`` through Mix/Add Shaders."""
    out = _source(material, socket)
    if out is None or depth > 64:
        return False
    node = out.node
    if isinstance(node, bpy.types.ShaderNodeBsdfTransparent):
        return True
    if isinstance(node, (bpy.types.ShaderNodeMixShader, bpy.types.ShaderNodeAddShader)):
        return any(_has_transparent(material, s, depth + 1) for s in node.inputs if s.type == "SHADER")
    return False


def _principled(material):
    """The Principled BSDF on the Cycles output's Surface, or None where the surface is another
    shader (opaque). Transparency made by mixing in a Transparent BSDF is not modelled."""
    output = _output_node(material.node_tree)
    if output is None:
        return None
    surface = output.inputs["Surface"]
    out = _source(material, surface)
    if out is None:
        return None
    node = out.node
    if isinstance(node, bpy.types.ShaderNodeBsdfPrincipled):
        return node
    if isinstance(node, bpy.types.ShaderNodeGroup):
        raise _NotUnderstood(f"{_node_text(material, node)} is a node group on the surface; groups are "
                             "not looked into, so it is treated as opaque")
    if _has_transparent(material, surface):
        raise _NotUnderstood(f"{_node_text(material, node)} makes the surface transparent with a "
                             "Transparent BSDF, which is not modelled; use the Principled BSDF's Alpha")
    return None


def _is_image_alpha(out) -> bool:
    """Whether the output socket ``out`` is an Image Texture's Alpha."""
    return (out is not None and isinstance(out.node, bpy.types.ShaderNodeTexImage)
            and out.identifier == "Alpha")


def _clipped_image(material, out):
    """(the Image Texture node, threshold t or FRACTIONAL) behind the Principled Alpha's source ``out``."""
    node = out.node
    if _is_image_alpha(out):
        return node, FRACTIONAL
    if isinstance(node, bpy.types.ShaderNodeMath):
        a, b = _source(material, node.inputs[0]), _source(material, node.inputs[1])
        if node.operation == "GREATER_THAN" and _is_image_alpha(a) and b is None:
            return a.node, float(node.inputs[1].default_value)  # alpha > t
        if node.operation == "LESS_THAN" and a is None and _is_image_alpha(b):
            return b.node, float(node.inputs[0].default_value)  # t < alpha, the same test
        if node.operation == "ROUND" and _is_image_alpha(a):
            # round(a) = floor(a + 0.5) = 1 for a >= 0.5; '>' 0.5 differs only at exactly 0.5
            return a.node, 0.5
    raise _NotUnderstood(f"{_node_text(material, node)} feeds the Principled BSDF's Alpha in a way that "
                         "is not understood (only an Image Texture's Alpha, or it through Math Greater "
                         "Than / Less Than a constant or Round); treated as opaque")


def _uv_map(material, tex) -> str | None:
    """The UV map named on the Image Texture ``tex``'s Vector input; None: the active-render one."""
    out = _source(material, tex.inputs["Vector"])
    if out is None:
        return None  # Cycles' Image Texture looks up the default (active render) UV map
    node = out.node
    if isinstance(node, bpy.types.ShaderNodeUVMap) and not node.from_instancer:
        return node.uv_map or None
    if isinstance(node, bpy.types.ShaderNodeTexCoord) and out.identifier == "UV" and not node.from_instancer:
        return None
    raise _NotUnderstood(f"{_node_text(material, node)} gives the coordinates of image texture "
                         f"{tex.name!r}; only a UV map is understood, so it is treated as opaque")


def _has_pixels(image) -> bool:
    """Whether ``image`` has pixel data, loading it first (a file image loads on first access)."""
    if not image.has_data:
        try:
            image.pixels[0]
        except (IndexError, RuntimeError):
            pass  # a missing file: no pixels, nothing raised worth passing on
    return bool(image.has_data) and image.size[0] > 0 and image.size[1] > 0


def _pixels_alpha(image) -> np.ndarray | None:
    """(h, w) float32 alpha channel of ``image``, row 0 = the bottom row; None where it has no
    alpha channel (fewer than 4 channels: alpha 1)."""
    w, h = image.size
    channels = image.channels
    if channels < 4:
        return None
    buf = np.empty(w * h * channels, dtype=np.float32)
    image.pixels.foreach_get(buf)  # rows from the bottom (v = 0) up, RGBA interleaved
    return np.ascontiguousarray(buf.reshape(h, w, channels)[..., 3])


def _image_alpha(material, tex, clip: float) -> MaterialAlpha | None:
    """The alpha of Image Texture ``tex`` through threshold ``clip``; None where it is opaque."""
    image = tex.image
    if image is None:
        # Cycles renders a node without an image as the 'missing' colour, alpha 1
        raise _NotUnderstood(f"{_node_text(material, tex)} has no image; treated as opaque")
    if tex.projection != "FLAT":
        raise _NotUnderstood(f"{_node_text(material, tex)} uses {tex.projection.lower()} projection, "
                             "which is not modelled; treated as opaque")
    if image.source not in ("FILE", "GENERATED"):
        raise _NotUnderstood(f"image {image.name!r} of material {material.name!r} is a "
                             f"{image.source.lower()} image, which is not modelled; treated as opaque")
    if image.alpha_mode == "NONE":
        return _constant(1.0, clip)  # Cycles ignores the image's alpha channel: alpha 1
    if not _has_pixels(image):
        raise _NotUnderstood(f"image {image.name!r} has no pixels (material {material.name!r}); "
                             "treated as opaque")
    alpha = _pixels_alpha(image)
    if alpha is None:
        return _constant(1.0, clip)
    # STRAIGHT, PREMUL and CHANNEL_PACKED all leave the alpha channel itself as it is stored
    seen = alpha if clip == FRACTIONAL else (alpha > clip)
    if seen.min() >= 1:
        return None  # alpha 1 everywhere: opaque
    if clip != FRACTIONAL and not seen.any():
        return _constant(0.0, FRACTIONAL)  # clipped away everywhere: fully transparent
    # the coordinates matter only now that the image does (an opaque one needs none)
    return MaterialAlpha(factor=1.0, image=alpha, image_name=image.name,
                         nearest=tex.interpolation == "Closest", extension=tex.extension,
                         uv_map=_uv_map(material, tex), clip=clip, warning=None)


def _alpha(material) -> MaterialAlpha | None:
    """material_alpha's work; raises _NotUnderstood for graphs it does not model."""
    if not material.use_nodes or material.node_tree is None:
        return None  # Cycles renders a node-less material as an opaque diffuse
    principled = _principled(material)
    if principled is None:
        return None
    socket = principled.inputs["Alpha"]
    out = _source(material, socket)
    if out is None:
        return _constant(socket.default_value, FRACTIONAL)
    tex, clip = _clipped_image(material, out)
    if clip != FRACTIONAL and clip < 0:
        return None  # alpha >= 0 > t everywhere: opaque (and -1.0 is taken: it means fractional)
    return _image_alpha(material, tex, clip)


def material_alpha(material) -> MaterialAlpha | None:
    """The alpha Cycles renders ``material`` with; None where it is opaque for Cycles' AO (alpha 1
    everywhere, no nodes, or no material). A graph not understood gives an opaque MaterialAlpha
    (factor 1, no image) whose ``warning`` says why."""
    if material is None:
        return None
    try:
        return _alpha(material)
    except _NotUnderstood as exc:
        return _warned(str(exc))


def _layer(mesh, uv_map: str | None):
    """The UV layer ``uv_map`` of ``mesh``, or its active-render one for None; None if absent."""
    layers = mesh.uv_layers
    if uv_map is not None:
        return layers.get(uv_map)
    for layer in layers:
        if layer.active_render:
            return layer
    return layers[0] if len(layers) else None


def corner_uvs(mesh, tri_loops: np.ndarray, uv_map: str | None) -> np.ndarray | None:
    """(t, 3, 2) float32 UVs of each loop triangle's corners; ``tri_loops`` (t, 3) int32 loop indices
    (``mesh.loop_triangles.foreach_get("loops", ...)``). ``uv_map`` None: the active-render UV map,
    the one an Image Texture with nothing on its Vector uses. None when the mesh has no such layer
    (a named map it lacks included: Cycles then reads zeros; the caller treats it as opaque)."""
    layer = _layer(mesh, uv_map)
    if layer is None:
        return None
    uv = np.empty(len(mesh.loops) * 2, dtype=np.float32)
    try:
        layer.uv.foreach_get("vector", uv)  # Blender 3.5+: the UV attribute's own vectors
    except AttributeError:
        layer.data.foreach_get("uv", uv)  # older Blender: MeshUVLoop
    return uv.reshape(-1, 2)[np.asarray(tri_loops, dtype=np.int64)]
