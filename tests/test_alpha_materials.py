"""aov_addon.blender.alpha_materials against Blender itself (headless bpy): materials built here."""
from __future__ import annotations

import numpy as np
import pytest

import needs

bpy = needs.module("bpy")

from aov_addon.blender.alpha_materials import MaterialAlpha, corner_uvs, material_alpha  # noqa: E402


@pytest.fixture(autouse=True)
def empty():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    yield
    bpy.ops.wm.read_factory_settings(use_empty=True)


def principled_material(name="M"):
    material = bpy.data.materials.new(name)
    material.use_nodes = True
    return material, material.node_tree.nodes["Principled BSDF"]


def alpha_image(alpha, name="A"):
    """A float RGBA image (exact values, no 8-bit rounding) whose alpha is ``alpha`` (h, w), row 0 first."""
    h, w = alpha.shape
    image = bpy.data.images.new(name, w, h, alpha=True, float_buffer=True)
    rgba = np.zeros((h, w, 4), dtype=np.float32)
    rgba[..., 3] = alpha
    image.pixels.foreach_set(rgba.ravel())
    return image


def ramp(h=3, w=5):
    """(h, w) distinct alphas in (0, 1); row 0 smallest, so an upside-down read shows."""
    return ((np.arange(h * w, dtype=np.float32) + 1) / (h * w + 1)).reshape(h, w)


def image_material(alpha=None, name="M"):
    """(material, principled, image texture node) with the texture's Alpha not yet linked."""
    material, principled = principled_material(name)
    tex = material.node_tree.nodes.new("ShaderNodeTexImage")
    tex.image = alpha_image(ramp() if alpha is None else alpha)
    return material, principled, tex


def link(material, out, into):
    material.node_tree.links.new(out, into)


def math_node(material, operation, constant_index, value):
    node = material.node_tree.nodes.new("ShaderNodeMath")
    node.operation = operation
    node.inputs[constant_index].default_value = value
    return node


# ---------------------------------------------------------------------------- constants

def test_constant_alpha_is_the_factor():
    material, principled = principled_material()
    principled.inputs["Alpha"].default_value = 0.3
    got = material_alpha(material)
    assert got == MaterialAlpha(factor=np.float32(0.3).item(), image=None, image_name=None, nearest=False,
                                extension="REPEAT", uv_map=None, clip=-1.0, warning=None)


def test_alpha_one_is_opaque():
    material, principled = principled_material()
    assert principled.inputs["Alpha"].default_value == 1.0
    assert material_alpha(material) is None


def test_alpha_zero_is_fully_transparent():
    material, principled = principled_material()
    principled.inputs["Alpha"].default_value = 0.0
    got = material_alpha(material)
    assert got.factor == 0.0 and got.image is None and got.warning is None


def test_no_nodes_and_other_shaders_are_opaque():
    assert material_alpha(bpy.data.materials.new("plain")) is None
    assert material_alpha(None) is None
    material, principled = principled_material()
    principled.inputs["Alpha"].default_value = 0.2
    diffuse = material.node_tree.nodes.new("ShaderNodeBsdfDiffuse")
    link(material, diffuse.outputs[0], material.node_tree.nodes["Material Output"].inputs["Surface"])
    assert material_alpha(material) is None


def test_transparent_mix_is_opaque_with_a_warning():
    material, principled = principled_material("Mixed")
    nodes = material.node_tree.nodes
    mix, transparent = nodes.new("ShaderNodeMixShader"), nodes.new("ShaderNodeBsdfTransparent")
    link(material, transparent.outputs[0], mix.inputs[1])
    link(material, principled.outputs[0], mix.inputs[2])
    link(material, mix.outputs[0], nodes["Material Output"].inputs["Surface"])
    got = material_alpha(material)
    assert got.factor == 1.0 and got.image is None
    assert "'Mixed'" in got.warning and "Transparent BSDF" in got.warning


def test_the_cycles_output_is_followed_not_the_eevee_one():
    material, principled = principled_material()
    nodes = material.node_tree.nodes
    nodes["Material Output"].target = "EEVEE"
    cycles = nodes.new("ShaderNodeOutputMaterial")
    cycles.target = "CYCLES"
    half = nodes.new("ShaderNodeBsdfPrincipled")
    half.inputs["Alpha"].default_value = 0.5
    link(material, half.outputs[0], cycles.inputs["Surface"])
    principled.inputs["Alpha"].default_value = 0.25  # on the EEVEE output: not what Cycles sees
    assert material_alpha(material).factor == 0.5


# ---------------------------------------------------------------------------- images

def test_image_alpha_is_the_pixels_bottom_row_first():
    alpha = ramp()
    material, principled, tex = image_material(alpha)
    link(material, tex.outputs["Alpha"], principled.inputs["Alpha"])
    got = material_alpha(material)
    assert got.image.dtype == np.float32 and got.image.shape == (3, 5)
    np.testing.assert_array_equal(got.image, alpha)  # row 0 written first = Blender's bottom row (v = 0)
    assert (got.factor, got.image_name, got.clip, got.uv_map, got.warning) == (1.0, "A", -1.0, None, None)
    assert (got.nearest, got.extension) == (False, "REPEAT")


def test_bottom_row_is_v_zero_in_blender():
    # one check of Blender's own convention: a pixel written first is the one at v = 0 (bottom)
    image = bpy.data.images.new("probe", 2, 2, alpha=True, float_buffer=True)
    px = np.zeros((2, 2, 4), np.float32)
    px[0, 0] = (1, 0, 0, 1)  # first pixel of the buffer
    image.pixels.foreach_set(px.ravel())
    assert tuple(image.pixels[:4]) == (1.0, 0.0, 0.0, 1.0)


def test_interpolation_extension_and_alpha_modes():
    material, principled, tex = image_material()
    link(material, tex.outputs["Alpha"], principled.inputs["Alpha"])
    tex.interpolation, tex.extension = "Closest", "CLIP"
    for mode in ("STRAIGHT", "PREMUL", "CHANNEL_PACKED"):
        tex.image.alpha_mode = mode
        got = material_alpha(material)
        assert (got.nearest, got.extension) == (True, "CLIP")
        np.testing.assert_array_equal(got.image, ramp())
    tex.image.alpha_mode = "NONE"  # Cycles ignores the alpha channel
    assert material_alpha(material) is None


def test_image_with_alpha_one_everywhere_is_opaque():
    material, principled, tex = image_material(np.ones((4, 4), np.float32))
    link(material, tex.outputs["Alpha"], principled.inputs["Alpha"])
    assert material_alpha(material) is None


def test_image_without_pixels_is_opaque_with_a_warning():
    material, principled, tex = image_material()
    missing = bpy.data.images.new("Missing", 4, 4, alpha=True)
    missing.source = "FILE"
    missing.filepath = "/nonexistent/missing.png"
    tex.image = missing
    link(material, tex.outputs["Alpha"], principled.inputs["Alpha"])
    got = material_alpha(material)
    assert got.image is None and got.factor == 1.0
    assert "image 'Missing' has no pixels" in got.warning


def test_greater_than_clips():
    material, principled, tex = image_material()
    greater = math_node(material, "GREATER_THAN", 1, 0.4)
    link(material, tex.outputs["Alpha"], greater.inputs[0])
    link(material, greater.outputs[0], principled.inputs["Alpha"])
    got = material_alpha(material)
    assert got.clip == np.float32(0.4).item() and got.warning is None
    np.testing.assert_array_equal(got.image, ramp())  # the image itself; the caller applies the clip


def test_less_than_with_the_image_second_clips():
    material, principled, tex = image_material()
    less = math_node(material, "LESS_THAN", 0, 0.25)
    link(material, tex.outputs["Alpha"], less.inputs[1])
    link(material, less.outputs[0], principled.inputs["Alpha"])
    assert material_alpha(material).clip == 0.25


def test_less_than_with_the_image_first_is_not_understood():
    material, principled, tex = image_material()
    less = math_node(material, "LESS_THAN", 1, 0.25)  # alpha < t: inverted, not a clip
    link(material, tex.outputs["Alpha"], less.inputs[0])
    link(material, less.outputs[0], principled.inputs["Alpha"])
    got = material_alpha(material)
    assert got.image is None and "Math" in got.warning


def test_round_clips_at_one_half():
    material, principled, tex = image_material()
    rnd = math_node(material, "ROUND", 1, 0.0)
    link(material, tex.outputs["Alpha"], rnd.inputs[0])
    link(material, rnd.outputs[0], principled.inputs["Alpha"])
    assert material_alpha(material).clip == 0.5


def test_clip_thresholds_outside_the_alpha_range():
    material, principled, tex = image_material()
    greater = math_node(material, "GREATER_THAN", 1, -0.1)
    link(material, tex.outputs["Alpha"], greater.inputs[0])
    link(material, greater.outputs[0], principled.inputs["Alpha"])
    assert material_alpha(material) is None  # alpha > -0.1 everywhere
    greater.inputs[1].default_value = 1.0
    got = material_alpha(material)  # alpha > 1 nowhere: fully transparent
    assert got.factor == 0.0 and got.image is None and got.warning is None


def test_uv_map_node_names_the_uv_map():
    material, principled, tex = image_material()
    link(material, tex.outputs["Alpha"], principled.inputs["Alpha"])
    uv = material.node_tree.nodes.new("ShaderNodeUVMap")
    uv.uv_map = "Second"
    link(material, uv.outputs["UV"], tex.inputs["Vector"])
    assert material_alpha(material).uv_map == "Second"
    uv.uv_map = ""
    assert material_alpha(material).uv_map is None


def test_texture_coordinate_uv_is_the_default_map_and_others_warn():
    material, principled, tex = image_material()
    link(material, tex.outputs["Alpha"], principled.inputs["Alpha"])
    coords = material.node_tree.nodes.new("ShaderNodeTexCoord")
    link(material, coords.outputs["UV"], tex.inputs["Vector"])
    got = material_alpha(material)
    assert got.uv_map is None and got.warning is None and got.image is not None
    link(material, coords.outputs["Object"], tex.inputs["Vector"])
    got = material_alpha(material)
    assert got.image is None and "Texture Coordinate" in got.warning


def test_reroutes_are_followed():
    material, principled, tex = image_material()
    nodes = material.node_tree.nodes
    r1, r2, r3 = (nodes.new("NodeReroute") for _ in range(3))
    greater = math_node(material, "GREATER_THAN", 1, 0.5)
    link(material, tex.outputs["Alpha"], r1.inputs[0])
    link(material, r1.outputs[0], greater.inputs[0])
    link(material, greater.outputs[0], r2.inputs[0])
    link(material, r2.outputs[0], principled.inputs["Alpha"])
    uv = nodes.new("ShaderNodeUVMap")
    uv.uv_map = "Leaves"
    link(material, uv.outputs["UV"], r3.inputs[0])
    link(material, r3.outputs[0], tex.inputs["Vector"])
    got = material_alpha(material)
    assert (got.clip, got.uv_map, got.warning) == (0.5, "Leaves", None)
    np.testing.assert_array_equal(got.image, ramp())


def test_muted_nodes_pass_their_input_on():
    material, principled, tex = image_material()
    greater = math_node(material, "GREATER_THAN", 1, 0.4)
    link(material, tex.outputs["Alpha"], greater.inputs[0])
    link(material, greater.outputs[0], principled.inputs["Alpha"])
    greater.mute = True  # a muted Math passes its first input on: the image alpha, unclipped
    got = material_alpha(material)
    assert got.clip == -1.0 and got.warning is None
    np.testing.assert_array_equal(got.image, ramp())


def test_node_group_on_the_surface_warns():
    material, principled = principled_material("Grouped")
    group = material.node_tree.nodes.new("ShaderNodeGroup")
    group.node_tree = bpy.data.node_groups.new("Shading", "ShaderNodeTree")
    group.node_tree.interface.new_socket("Shader", in_out="OUTPUT", socket_type="NodeSocketShader")
    link(material, group.outputs[0], material.node_tree.nodes["Material Output"].inputs["Surface"])
    got = material_alpha(material)
    assert got.image is None and "node group" in got.warning


def test_muted_links_are_ignored():
    material, principled = principled_material()
    principled.inputs["Alpha"].default_value = 0.75
    tex = material.node_tree.nodes.new("ShaderNodeTexImage")
    tex.image = alpha_image(ramp())
    material.node_tree.links.new(tex.outputs["Alpha"], principled.inputs["Alpha"]).is_muted = True
    assert material_alpha(material).factor == 0.75 and material_alpha(material).image is None


def test_unsupported_node_warns_and_is_opaque():
    material, principled = principled_material("Leafy")
    noise = material.node_tree.nodes.new("ShaderNodeTexNoise")
    link(material, noise.outputs["Fac"], principled.inputs["Alpha"])
    got = material_alpha(material)
    assert isinstance(got.warning, str) and "'Leafy'" in got.warning and noise.name in got.warning
    assert got.factor == 1.0 and got.image is None


def test_image_color_into_alpha_warns():
    material, principled, tex = image_material()
    link(material, tex.outputs["Color"], principled.inputs["Alpha"])
    assert "Image Texture" in material_alpha(material).warning


# ---------------------------------------------------------------------------- UVs

def two_layer_plane():
    """A 1×1 quad (corners (0,0) (1,0) (1,1) (0,1)) with UV layers First = the corners' xy, active
    render, and Second = the corners' xy mirrored in u."""
    mesh = bpy.data.meshes.new("Plane")
    mesh.from_pydata([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)], [], [(0, 1, 2, 3)])
    first, second = mesh.uv_layers.new(name="First"), mesh.uv_layers.new(name="Second")
    xy = np.array([(0, 0), (1, 0), (1, 1), (0, 1)], np.float32)
    first.uv.foreach_set("vector", xy.ravel())
    second.uv.foreach_set("vector", (xy * (-1, 1) + (1, 0)).astype(np.float32).ravel())
    mesh.update()
    mesh.calc_loop_triangles()
    tri = np.empty(len(mesh.loop_triangles) * 3, np.int32)
    mesh.loop_triangles.foreach_get("loops", tri)
    return mesh, tri.reshape(-1, 3), xy


def test_corner_uvs_of_the_active_render_map():
    mesh, tri, xy = two_layer_plane()
    assert mesh.uv_layers["First"].active_render
    got = corner_uvs(mesh, tri, None)
    assert got.dtype == np.float32 and got.shape == (2, 3, 2)
    # loop i of the quad is its corner i, so each triangle's UVs are those corners' xy
    np.testing.assert_array_equal(got, xy[tri])
    co = np.array([v.co[:2] for v in mesh.vertices], np.float32)
    tri_verts = np.array([t.vertices[:] for t in mesh.loop_triangles])
    np.testing.assert_array_equal(got, co[tri_verts])


def test_corner_uvs_pick_the_named_map_and_follow_active_render():
    mesh, tri, xy = two_layer_plane()
    mirrored = xy * (-1, 1) + (1, 0)
    np.testing.assert_array_equal(corner_uvs(mesh, tri, "Second"), mirrored[tri])
    mesh.uv_layers["Second"].active_render = True
    np.testing.assert_array_equal(corner_uvs(mesh, tri, None), mirrored[tri])
    np.testing.assert_array_equal(corner_uvs(mesh, tri, "First"), xy[tri])
    assert corner_uvs(mesh, tri, "Absent") is None


def test_corner_uvs_of_primitive_plane_and_no_layer():
    bpy.ops.mesh.primitive_plane_add(size=2.0)
    mesh = bpy.context.object.data
    mesh.calc_loop_triangles()
    tri = np.empty(len(mesh.loop_triangles) * 3, np.int32)
    mesh.loop_triangles.foreach_get("loops", tri)
    tri = tri.reshape(-1, 3)
    corner_vertex = np.array([loop.vertex_index for loop in mesh.loops])
    co = np.array([v.co[:2] for v in mesh.vertices], np.float32)
    # the primitive's UVs span 0..1 over its -1..1 square: uv = (xy + 1) / 2 at every corner
    np.testing.assert_array_equal(corner_uvs(mesh, tri, None), ((co[corner_vertex] + 1) / 2)[tri])
    bare = bpy.data.meshes.new("Bare")
    bare.from_pydata([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [], [(0, 1, 2)])
    assert corner_uvs(bare, np.zeros((1, 3), np.int32), None) is None


# ---------------------------------------------------------------------------- scenes

def test_alpha_scenes_smoke():
    import alpha_scenes
    objects = alpha_scenes.leaf_card()
    assert material_alpha(objects["floor"].active_material) is None
    leaf = material_alpha(objects["card"].active_material)
    assert leaf.warning is None and leaf.clip == -1.0 and leaf.image.shape == (64, 64)
    assert leaf.image.min() == 0.0 and leaf.image.max() == 1.0
    assert 0 < np.count_nonzero((leaf.image > 0) & (leaf.image < 1)) < 64 * 64 / 4  # a soft edge only
    assert bpy.data.images[leaf.image_name].packed_file is not None
    assert bpy.context.scene.world.light_settings.distance == 0.5

    objects = alpha_scenes.fence()
    bars = material_alpha(objects["fence"].active_material)
    assert bars.warning is None and bars.clip == 0.5 and bars.image.shape == (32, 64)
    np.testing.assert_array_equal(bars.image, alpha_scenes.bars_alpha())
    assert bpy.data.images[bars.image_name].packed_file is not None
    assert bpy.context.scene.camera is objects["camera"]
