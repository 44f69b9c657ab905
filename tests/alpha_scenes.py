"""Two small scenes whose AO depends on a material's image alpha, built in the running Blender.

    leaf_card  a 2×2 m opaque floor at z = 0 and, 0.25 m above it, a 1×1 m card whose Principled
               Alpha is a procedural leaf (an ellipse: alpha 1 inside, 0 outside, a soft edge of
               about 2.5 texels) read straight from an Image Texture: fractional alpha.
    fence      the floor and a 1.6 × 0.8 m vertical plane standing on it at y = 0 whose alpha is a
               grid of bars, clipped by Math Greater Than 0.5 (Blender 4.2+'s alpha clipping).

Each resets Blender to an empty scene first (call it before anything else of a test), packs its
image into the .blend (so a saved file keeps it), sets an orthographic camera, the resolution and
the world's AO distance 0.5, and returns a dict of the objects it made. Imports bpy; no tests here.
"""
from __future__ import annotations

import math

import bpy
import numpy as np

AO_DISTANCE = 0.5


def _reset():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return bpy.context.scene


def _principled_material(name: str):
    """A new node material: its Principled BSDF (left opaque) on the Material Output."""
    material = bpy.data.materials.new(name)
    material.use_nodes = True
    return material, material.node_tree.nodes["Principled BSDF"]


def _alpha_image(name: str, alpha: np.ndarray):
    """A packed RGBA byte image whose alpha channel is ``alpha`` (h, w), row 0 = the bottom."""
    h, w = alpha.shape
    image = bpy.data.images.new(name, w, h, alpha=True)
    rgba = np.empty((h, w, 4), dtype=np.float32)
    rgba[..., :3] = (0.2, 0.5, 0.1)
    rgba[..., 3] = alpha
    image.pixels.foreach_set(rgba.ravel())
    image.pack()  # into the .blend: a generated image would otherwise be lost on save
    return image


def _image_texture(material, image):
    """An Image Texture node of ``image`` in ``material`` (its Vector unlinked: the default UV map)."""
    tex = material.node_tree.nodes.new("ShaderNodeTexImage")
    tex.image = image
    tex.location = (-600, 0)
    return tex


def _plane(name: str, verts, uvs, material=None):
    """A one-quad mesh object (verts (4, 3), uvs (4, 2) per corner) with UV map ``UVMap``."""
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([tuple(map(float, v)) for v in verts], [], [(0, 1, 2, 3)])
    layer = mesh.uv_layers.new(name="UVMap")
    layer.uv.foreach_set("vector", np.asarray(uvs, dtype=np.float32).ravel())
    mesh.update()
    if material is not None:
        mesh.materials.append(material)
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def _floor():
    """The 2×2 m opaque floor at z = 0, facing up."""
    material, _ = _principled_material("Floor")
    return _plane("Floor", [(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)],
                  [(0, 0), (1, 0), (1, 1), (0, 1)], material)


def _camera(location, rotation, ortho_scale: float):
    data = bpy.data.cameras.new("Camera")
    data.type = "ORTHO"
    data.ortho_scale = ortho_scale
    obj = bpy.data.objects.new("Camera", data)
    obj.location = location
    obj.rotation_euler = rotation
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.scene.camera = obj
    return obj


def _render_settings(scene, resolution: int):
    scene.render.resolution_x = scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    if scene.world is None:
        scene.world = bpy.data.worlds.new("World")
    scene.world.light_settings.distance = AO_DISTANCE


def leaf_alpha(size: int = 64) -> np.ndarray:
    """(size, size) float32 alpha of a leaf: an ellipse (semi-axes 0.3 across, 0.45 along, in UV)
    at the centre, 1 inside, 0 outside, falling linearly over about 2.5 texels at its edge."""
    c = (np.arange(size, dtype=np.float64) + 0.5) / size  # texel centres in UV
    v, u = np.meshgrid(c, c, indexing="ij")  # row = v (row 0 at the bottom), column = u
    a, b = 0.30, 0.45
    r = np.hypot((u - 0.5) / a, (v - 0.5) / b)
    texels = (r - 1.0) * min(a, b) * size  # about the distance outside the edge, in texels
    return np.clip(0.5 - texels / 2.5, 0.0, 1.0).astype(np.float32)


def bars_alpha(width: int = 64, height: int = 32, period: int = 16, bar: int = 4) -> np.ndarray:
    """(height, width) float32 alpha of a grid: 1 on ``bar``-texel-wide vertical and horizontal
    bars every ``period`` texels (starting at texel 0), 0 between."""
    rows = (np.arange(height) % period) < bar
    cols = (np.arange(width) % period) < bar
    return (rows[:, None] | cols[None, :]).astype(np.float32)


def leaf_card(size: int = 64, resolution: int = 64) -> dict:
    """The floor and the leaf card 0.25 m above it (``size``² texel image, fractional alpha), seen
    straight down from z = 3 (orthographic, 2.2 m across). Returns {floor, card, camera}."""
    scene = _reset()
    floor = _floor()
    material, principled = _principled_material("Leaf")
    tex = _image_texture(material, _alpha_image("Leaf", leaf_alpha(size)))
    material.node_tree.links.new(tex.outputs["Alpha"], principled.inputs["Alpha"])
    h = 0.25
    card = _plane("Card", [(-0.5, -0.5, h), (0.5, -0.5, h), (0.5, 0.5, h), (-0.5, 0.5, h)],
                  [(0, 0), (1, 0), (1, 1), (0, 1)], material)
    camera = _camera((0.0, 0.0, 3.0), (0.0, 0.0, 0.0), 2.2)
    _render_settings(scene, resolution)
    return {"floor": floor, "card": card, "camera": camera}


def fence(width: int = 64, height: int = 32, threshold: float = 0.5, resolution: int = 64) -> dict:
    """The floor and a 1.6 × 0.8 m fence standing on it at y = 0 (x -0.8..0.8, z 0..0.8; UV 0..1
    over it), its bars image clipped by Math Greater Than ``threshold``; seen from above and in
    front (-y) at 45°, orthographic, 2.2 m across, aimed at the fence's base. Returns {floor,
    fence, camera}."""
    scene = _reset()
    floor = _floor()
    material, principled = _principled_material("Fence")
    tex = _image_texture(material, _alpha_image("Bars", bars_alpha(width, height)))
    greater = material.node_tree.nodes.new("ShaderNodeMath")
    greater.operation = "GREATER_THAN"
    greater.inputs[1].default_value = threshold
    greater.location = (-300, 0)
    links = material.node_tree.links
    links.new(tex.outputs["Alpha"], greater.inputs[0])
    links.new(greater.outputs[0], principled.inputs["Alpha"])
    obj = _plane("Fence", [(-0.8, 0, 0), (0.8, 0, 0), (0.8, 0, 0.8), (-0.8, 0, 0.8)],
                 [(0, 0), (1, 0), (1, 1), (0, 1)], material)
    # rotated 45° about x, the camera's -z view points at +y and down: from (0, -3, 3) at the origin
    camera = _camera((0.0, -3.0, 3.0), (math.radians(45.0), 0.0, 0.0), 2.2)
    _render_settings(scene, resolution)
    return {"floor": floor, "fence": obj, "camera": camera}
