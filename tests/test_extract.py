"""aov_addon.blender.extract against Blender itself (headless bpy)."""
from __future__ import annotations

import math

import numpy as np
import pytest

import needs

bpy = needs.module("bpy")
import bmesh  # noqa: E402  (ships with bpy)

from aov_addon.blender.extract import camera_params, extract_soup  # noqa: E402
from aov_addon.core.camera import projection_matrix  # noqa: E402
from aov_addon.core.soup import face_normals  # noqa: E402


pytestmark = pytest.mark.usefixtures("empty_scene")  # conftest.py: factory settings, no objects


def soup(**kwargs):
    return extract_soup(bpy.context.evaluated_depsgraph_get(), **kwargs)


def add_cube(size=2.0, location=(0, 0, 0), name=None, collection=None):
    bpy.ops.mesh.primitive_cube_add(size=size, location=location)
    obj = bpy.context.object
    if name:
        obj.name = name
    if collection is not None:
        for c in list(obj.users_collection):
            c.objects.unlink(obj)
        collection.objects.link(obj)
    return obj


def mesh_object(name, verts, faces=(), collection=None):
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([tuple(map(float, v)) for v in verts], [], [tuple(f) for f in faces])
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    (collection or bpy.context.scene.collection).objects.link(obj)
    return obj


def matrix(obj):
    return np.array(obj.matrix_world, dtype=np.float64)


def local_triangles(mesh):
    """(t, 3, 3) float64 local corners, straight from the mesh (the expected answer)."""
    co = np.array([v.co[:] for v in mesh.vertices], dtype=np.float32).astype(np.float64)
    tris = np.array([t.vertices[:] for t in mesh.loop_triangles])
    return co[tris]


def transform(m, p):
    return p @ m[:3, :3].T + m[:3, 3]


# --- geometry ----------------------------------------------------------------------------------


def test_single_cube():
    add_cube(size=2.0, location=(1.0, 2.0, 3.0))
    s = soup()
    assert len(s) == 12
    assert s.object_names == ["Cube"]
    assert s.positions.dtype == np.float64 and s.normals.dtype == np.float32
    np.testing.assert_array_equal(s.positions.min(axis=(0, 1)), [0.0, 1.0, 2.0])
    np.testing.assert_array_equal(s.positions.max(axis=(0, 1)), [2.0, 3.0, 4.0])
    assert s.valid.all() and not s.two_sided.any() and s.casts.all() and s.receives.all()
    np.testing.assert_allclose(np.linalg.norm(s.normals, axis=2), 1.0, atol=1e-6)


def test_empty_scene_gives_empty_soup():
    bpy.data.objects.new("Empty", None)
    s = soup()
    assert len(s) == 0 and s.positions.shape == (0, 3, 3)


def test_array_modifier_counts():
    cube = add_cube(size=2.0)
    mod = cube.modifiers.new("Array", "ARRAY")
    mod.count = 3
    mod.relative_offset_displace = (1.0, 0.0, 0.0)
    s = soup()
    assert len(s) == 36
    np.testing.assert_allclose(s.positions[..., 0].min(), -1.0)
    np.testing.assert_allclose(s.positions[..., 0].max(), 5.0)
    assert not s.two_sided.any()  # three separate closed boxes are still closed


def test_subdivision_and_array_modifiers_counts():
    cube = add_cube(size=2.0)
    sub = cube.modifiers.new("Subsurf", "SUBSURF")
    sub.levels = 2
    assert len(soup()) == 6 * 4**2 * 2
    arr = cube.modifiers.new("Array", "ARRAY")
    arr.count = 2
    assert len(soup()) == 2 * 6 * 4**2 * 2


def test_collection_instances_are_source_transformed():
    src = bpy.data.collections.new("Src")
    bpy.context.scene.collection.children.link(src)
    cube = add_cube(size=1.0, location=(0.5, 0.25, 0.0), name="Box", collection=src)
    cube.rotation_euler = (0.0, 0.0, 0.3)
    bpy.context.view_layer.layer_collection.children["Src"].exclude = True
    empties = []
    for i, (loc, rz, scale) in enumerate([((10.0, 0.0, 0.0), math.pi / 2, 2.0),
                                           ((-4.0, 3.0, 1.0), 0.0, 0.5)]):
        e = bpy.data.objects.new(f"Empty{i}", None)
        bpy.context.scene.collection.objects.link(e)
        e.instance_type = "COLLECTION"
        e.instance_collection = src
        e.location, e.rotation_euler, e.scale = loc, (0.0, 0.0, rz), (scale,) * 3
        empties.append(e)
    bpy.context.view_layer.update()
    s = soup()
    assert len(s) == 24
    assert s.object_names == ["Box[instance 0 of Empty0]", "Box[instance 0 of Empty1]"]
    local = local_triangles(cube.data)
    for i, e in enumerate(empties):
        expected = transform(matrix(e) @ matrix(cube), local)
        np.testing.assert_allclose(s.positions[s.object_index == i], expected, atol=1e-5)


def add_instance_on_points(obj, instance_size=0.5):
    """Geometry nodes: Instance on Points (a cube on every vertex), the points themselves dropped."""
    tree = bpy.data.node_groups.new("Scatter", "GeometryNodeTree")
    tree.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    gin, gout = tree.nodes.new("NodeGroupInput"), tree.nodes.new("NodeGroupOutput")
    iop = tree.nodes.new("GeometryNodeInstanceOnPoints")
    cube = tree.nodes.new("GeometryNodeMeshCube")
    cube.inputs["Size"].default_value = (instance_size,) * 3
    tree.links.new(gin.outputs["Geometry"], iop.inputs["Points"])
    tree.links.new(cube.outputs["Mesh"], iop.inputs["Instance"])
    tree.links.new(iop.outputs["Instances"], gout.inputs["Geometry"])
    mod = obj.modifiers.new("GN", "NODES")
    mod.node_group = tree
    return mod


def test_geometry_nodes_instance_on_points():
    points = np.array([(0, 0, 0), (1, 0, 0), (0, 2, 0), (3, 3, 1), (-2, 1, 0.5)], dtype=float)
    obj = mesh_object("Points", points)
    obj.location = (0.0, 0.0, 10.0)
    add_instance_on_points(obj, 0.5)
    s = soup()
    assert len(s) == 5 * 12
    assert len(s.object_names) == 5 and len(set(s.object_names)) == 5
    assert all(n.startswith("Points[instance ") for n in s.object_names)
    centres = np.array([s.positions[s.object_index == i].mean(axis=(0, 1)) for i in range(5)])
    expected = points + (0.0, 0.0, 10.0)
    # every instance sits on one point (order is Blender's)
    d = np.linalg.norm(centres[:, None] - expected[None], axis=2)
    assert (d.min(axis=1) < 1e-6).all() and len(set(d.argmin(axis=1))) == 5
    extent = np.ptp(s.positions[s.object_index == 0].reshape(-1, 3), axis=0)
    np.testing.assert_allclose(extent, 0.5, atol=1e-6)


def test_text_and_curve_are_not_counted_twice():
    bpy.ops.object.text_add()
    text = bpy.context.object
    bpy.ops.curve.primitive_bezier_circle_add(location=(0.0, 5.0, 0.0))
    circle = bpy.context.object
    circle.data.bevel_depth = 0.1
    dg = bpy.context.evaluated_depsgraph_get()
    expected = {}
    for obj in (text, circle):
        ev = obj.evaluated_get(dg)
        expected[obj.name] = len(ev.to_mesh().loop_triangles)
        ev.to_mesh_clear()
    s = soup()
    assert s.object_names == [text.name, circle.name]
    assert [int((s.object_index == i).sum()) for i in range(2)] == [expected[text.name],
                                                                    expected[circle.name]]
    assert expected[text.name] > 0 and expected[circle.name] > 0

    # the same text in an instanced collection: once per instance too
    src = bpy.data.collections.new("Src")
    bpy.context.scene.collection.children.link(src)
    src.objects.link(text)
    bpy.context.scene.collection.objects.unlink(text)
    bpy.context.view_layer.layer_collection.children["Src"].exclude = True
    e = bpy.data.objects.new("Empty", None)
    bpy.context.scene.collection.objects.link(e)
    e.instance_type, e.instance_collection = "COLLECTION", src
    s = soup()
    assert sorted(s.object_names) == sorted([circle.name, f"{text.name}[instance 0 of Empty]"])
    assert len(s) == expected[text.name] + expected[circle.name]


# --- normals -----------------------------------------------------------------------------------


def test_flat_and_smooth_cube_normals():
    cube = add_cube(size=2.0, location=(3.0, 0.0, 0.0))
    cube.data.shade_flat()
    s = soup()
    fn = face_normals(s.positions)
    for c in range(3):
        np.testing.assert_allclose(s.normals[:, c], fn, atol=1e-6)
    # axis aligned and outward
    assert np.allclose(np.abs(fn).max(axis=1), 1.0)
    outward = s.positions.mean(axis=1) - (3.0, 0.0, 0.0)
    assert ((fn * outward).sum(axis=1) > 0.9).all()

    cube.data.shade_smooth()
    s = soup()
    radial = s.positions - (3.0, 0.0, 0.0)
    radial /= np.linalg.norm(radial, axis=2, keepdims=True)
    np.testing.assert_allclose(s.normals, radial, atol=1e-6)  # (±1, ±1, ±1)/√3


def test_smooth_sphere_normals_are_radial():
    centre = np.array([1.0, -2.0, 0.5])
    bpy.ops.mesh.primitive_uv_sphere_add(segments=32, ring_count=16, radius=1.5, location=centre)
    sphere = bpy.context.object
    sphere.data.shade_smooth()
    s = soup()
    assert len(s) == 32 * 14 * 2 + 2 * 32
    radial = s.positions - centre
    np.testing.assert_allclose(np.linalg.norm(radial, axis=2), 1.5, rtol=3e-6)  # float32 vertices
    radial /= 1.5
    assert ((s.normals * radial).sum(axis=2) > 0.9995).all()
    # flat: every corner carries the face normal
    sphere.data.shade_flat()
    s = soup()
    fn = face_normals(s.positions)
    np.testing.assert_allclose(s.normals, np.repeat(fn[:, None], 3, axis=1), atol=1e-5)
    assert ((fn * (s.positions.mean(axis=1) - centre)).sum(axis=1) > 0).all()


def test_custom_split_normals_come_through():
    obj = mesh_object("Quad", [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)], [(0, 1, 2, 3)])
    custom = np.array([[0.0, 0.6, 0.8], [0.6, 0.0, 0.8], [0.0, -0.6, 0.8], [-0.6, 0.0, 0.8]])
    obj.data.normals_split_custom_set([tuple(n) for n in custom])  # one per loop
    s = soup()
    tri_loops = np.array([t.loops[:] for t in obj.data.loop_triangles])
    np.testing.assert_allclose(s.normals, custom[tri_loops], atol=2e-3)
    # rotated 90° about X: the normals rotate with the object
    obj.rotation_euler = (math.pi / 2, 0.0, 0.0)
    s = soup()
    rot = matrix(obj)[:3, :3]
    np.testing.assert_allclose(s.normals, custom[tri_loops] @ rot.T, atol=2e-3)


def test_non_uniform_scale_uses_inverse_transpose():
    bpy.ops.mesh.primitive_uv_sphere_add(segments=24, ring_count=12, radius=1.0)
    obj = bpy.context.object
    obj.data.shade_smooth()
    obj.scale = (4.0, 1.0, 0.5)
    s = soup()
    # ellipsoid x²/16 + y² + z²/0.25 = 1: its normal is the gradient (x/16, y, 4z)
    p = s.positions
    grad = p / np.array([16.0, 1.0, 0.25])
    grad /= np.linalg.norm(grad, axis=2, keepdims=True)
    assert ((s.normals * grad).sum(axis=2) > 0.99).all()


def test_mirrored_object_keeps_winding_and_normals_consistent():
    bpy.ops.mesh.primitive_uv_sphere_add(segments=16, ring_count=8, radius=1.0, location=(2, 0, 0))
    sphere = bpy.context.object
    sphere.data.shade_smooth()
    cube = add_cube(size=1.0, location=(-2.0, 0.0, 0.0))
    cube.data.shade_flat()
    for obj in (sphere, cube):
        obj.scale = (-1.0, 1.0, 1.0)
    s = soup()
    fn = face_normals(s.positions)
    centre = np.where((s.object_index == 0)[:, None], [2.0, 0.0, 0.0], [-2.0, 0.0, 0.0])
    outward = s.positions.mean(axis=1) - centre
    # the winding's normal points out of the closed meshes, like the corner normals
    assert ((fn * outward).sum(axis=1) > 0).all()
    assert ((s.normals * fn[:, None]).sum(axis=2) > 0.9).all()
    assert not s.two_sided.any()
    # the mirrored sphere occupies the same points as the unmirrored one
    sphere.scale = (1.0, 1.0, 1.0)
    t = soup()
    a = s.positions[s.object_index == 0].reshape(-1, 3)
    b = t.positions[t.object_index == 0].reshape(-1, 3)
    d = np.linalg.norm(a[:, None] - b[None], axis=2)
    assert d.min(axis=1).max() < 1e-5 and d.min(axis=0).max() < 1e-5


def test_far_away_object_keeps_float64_precision():
    location = np.array([12000.0, -21000.0, 4000.0])
    cube = add_cube(size=0.01, location=tuple(location))
    s = soup()
    local = local_triangles(cube.data)
    # float32 corners plus the float32-exact translation, added in float64: exact
    np.testing.assert_array_equal(s.positions - location, local)
    edges = np.linalg.norm(s.positions[:, 1] - s.positions[:, 0], axis=1)
    lengths = np.linalg.norm(local[:, 1] - local[:, 0], axis=1)
    np.testing.assert_allclose(edges, lengths, rtol=1e-12)
    # in float32 the same sum would lose everything below ~2e-3
    f32 = (local.astype(np.float32) + location.astype(np.float32)).astype(np.float64)
    assert np.abs(f32 - s.positions).max() > 1e-4


# --- visibility, settings ----------------------------------------------------------------------


def test_hidden_and_excluded_objects_are_skipped():
    add_cube(name="Visible")
    add_cube(location=(3, 0, 0), name="NoRender").hide_render = True
    add_cube(location=(6, 0, 0), name="Hidden").hide_set(True)
    excluded = bpy.data.collections.new("Excluded")
    bpy.context.scene.collection.children.link(excluded)
    add_cube(location=(9, 0, 0), name="InExcluded", collection=excluded)
    bpy.context.view_layer.layer_collection.children["Excluded"].exclude = True
    s = soup()
    assert s.object_names == ["Visible"] and len(s) == 12

    # an excluded collection can still be instanced by a visible instancer ...
    e = bpy.data.objects.new("Inst", None)
    bpy.context.scene.collection.objects.link(e)
    e.instance_type, e.instance_collection = "COLLECTION", excluded
    s = soup()
    assert s.object_names == ["Visible", "InExcluded[instance 0 of Inst]"]
    # ... but not by one hidden from the render
    e.hide_render = True
    assert soup().object_names == ["Visible"]


def test_object_filter():
    add_cube(name="A")
    add_cube(location=(3, 0, 0), name="B")
    s = soup(object_filter=lambda o: o.name != "A")
    assert s.object_names == ["B"]


def test_sidedness_rule_closed_cube_open_plane():
    add_cube(name="Cube")
    bpy.ops.mesh.primitive_plane_add(size=4.0, location=(0, 0, -2))
    bpy.context.object.name = "Plane"
    open_box = add_cube(location=(5, 0, 0), name="OpenBox")
    bm = bmesh.new()
    bm.from_mesh(open_box.data)
    bm.faces.ensure_lookup_table()
    bmesh.ops.delete(bm, geom=[bm.faces[0]], context="FACES_ONLY")
    bm.to_mesh(open_box.data)
    bm.free()
    s = soup()
    per_object = {n: s.two_sided[s.object_index == i] for i, n in enumerate(s.object_names)}
    assert s.object_names == ["Cube", "Plane", "OpenBox"]
    assert per_object["Cube"].size == 12 and not per_object["Cube"].any()
    assert per_object["Plane"].size == 2 and per_object["Plane"].all()
    assert per_object["OpenBox"].size == 10 and per_object["OpenBox"].all()

    # explicit settings override AUTO
    bpy.data.objects["Cube"]["aov_sidedness"] = "TWO"
    bpy.data.objects["Plane"]["aov_sidedness"] = "ONE"
    bpy.data.objects["OpenBox"]["aov_casts"] = False
    s = soup()
    assert s.two_sided[s.object_index == 0].all()
    assert not s.two_sided[s.object_index == 1].any()
    assert s.casts.sum() == 14 and s.receives.all()


def test_loose_edge_does_not_open_a_closed_mesh():
    cube = add_cube(name="Cube")
    me = cube.data
    me.vertices.add(2)
    me.vertices[-2].co, me.vertices[-1].co = (3, 0, 0), (4, 0, 0)
    me.edges.add(1)
    me.edges[-1].vertices = (len(me.vertices) - 2, len(me.vertices) - 1)
    me.update()
    assert not soup().two_sided.any()


def test_property_group_settings_are_used():
    class AOVProps(bpy.types.PropertyGroup):
        sidedness: bpy.props.EnumProperty(items=[(k, k, "") for k in ("AUTO", "ONE", "TWO")])
        casts: bpy.props.BoolProperty(default=True)
        receives: bpy.props.BoolProperty(default=True)

    bpy.utils.register_class(AOVProps)
    bpy.types.Object.aov = bpy.props.PointerProperty(type=AOVProps)
    try:
        cube = add_cube()
        cube.aov.sidedness = "TWO"
        cube.aov.receives = False
        cube["aov_sidedness"] = "ONE"  # the property group wins
        s = soup()
        assert s.two_sided.all() and s.casts.all() and not s.receives.any()
    finally:
        del bpy.types.Object.aov
        bpy.utils.unregister_class(AOVProps)


def test_material_index():
    cube = add_cube()
    for name in ("A", "B"):
        cube.data.materials.append(bpy.data.materials.new(name))
    cube.data.polygons.foreach_set("material_index", [0, 1, 0, 1, 1, 1])
    cube.data.update()
    s = soup()
    expected = np.array([cube.data.polygons[t.polygon_index].material_index
                         for t in cube.data.loop_triangles])
    np.testing.assert_array_equal(s.material_index, expected)
    assert s.material_index.sum() == 8


# --- camera ------------------------------------------------------------------------------------


def make_camera(**settings):
    data = bpy.data.cameras.new("Camera")
    cam = bpy.data.objects.new("Camera", data)
    bpy.context.scene.collection.objects.link(cam)
    bpy.context.scene.camera = cam
    cam.location = (1.0, -7.0, 4.0)
    cam.rotation_euler = (1.1, 0.0, 0.2)
    for key, value in settings.items():
        setattr(data, key, value)
    return cam


CAMERA_CASES = {
    "persp-landscape": dict(res=(320, 180), cam={}),
    "persp-portrait": dict(res=(180, 320), cam={}),
    "persp-horizontal-portrait": dict(res=(180, 320), cam=dict(sensor_fit="HORIZONTAL")),
    "persp-vertical-landscape": dict(res=(320, 180), cam=dict(sensor_fit="VERTICAL",
                                                                sensor_height=18.0)),
    "persp-vertical-portrait": dict(res=(200, 300), cam=dict(sensor_fit="VERTICAL")),
    "persp-shift": dict(res=(320, 180), cam=dict(shift_x=0.13, shift_y=-0.21, lens=35.0)),
    "persp-shift-portrait": dict(res=(240, 400), cam=dict(shift_x=-0.2, shift_y=0.1)),
    "persp-pixel-aspect": dict(res=(320, 180), aspect=(2.0, 1.0), cam={}),
    "persp-pixel-aspect-y": dict(res=(320, 180), aspect=(1.0, 3.0), cam=dict(shift_x=0.1)),
    "persp-pixel-aspect-vertical": dict(res=(300, 200), aspect=(1.0, 2.0),
                                        cam=dict(sensor_fit="VERTICAL", shift_y=0.05)),
    "persp-clip": dict(res=(64, 64), cam=dict(clip_start=0.01, clip_end=5000.0, lens=18.0)),
    "ortho-landscape": dict(res=(320, 180), cam=dict(type="ORTHO", ortho_scale=7.5)),
    "ortho-portrait": dict(res=(180, 320), cam=dict(type="ORTHO", ortho_scale=3.0)),
    "ortho-vertical": dict(res=(320, 180), cam=dict(type="ORTHO", sensor_fit="VERTICAL")),
    "ortho-horizontal-portrait": dict(res=(180, 320), cam=dict(type="ORTHO",
                                                                 sensor_fit="HORIZONTAL")),
    "ortho-shift-aspect": dict(res=(320, 180), aspect=(1.5, 1.0),
                               cam=dict(type="ORTHO", shift_x=0.3, shift_y=0.2,
                                        clip_start=0.5, clip_end=80.0)),
}


@pytest.mark.parametrize("case", CAMERA_CASES, ids=list(CAMERA_CASES))
def test_projection_matches_blender(case):
    spec = CAMERA_CASES[case]
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = spec["res"]
    scene.render.resolution_percentage = 100
    scene.render.pixel_aspect_x, scene.render.pixel_aspect_y = spec.get("aspect", (1.0, 1.0))
    cam = make_camera(**spec["cam"])
    params = camera_params(scene)
    assert (params.width, params.height) == spec["res"]
    dg = bpy.context.evaluated_depsgraph_get()
    theirs = np.array(cam.calc_matrix_camera(dg, x=params.width, y=params.height,
                                             scale_x=params.pixel_aspect_x,
                                             scale_y=params.pixel_aspect_y), dtype=np.float64)
    ours = projection_matrix(params)
    scale = np.abs(theirs).max()
    np.testing.assert_allclose(ours, theirs, rtol=1e-5, atol=1e-6 * scale)


def test_camera_params_fields():
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 333, 201
    scene.render.resolution_percentage = 33
    cam = make_camera(lens=42.0, sensor_width=30.0, shift_x=0.25, clip_start=0.2, clip_end=300.0)
    cam.scale = (2.0, 2.0, 2.0)
    bpy.context.view_layer.update()
    p = camera_params(scene)
    assert (p.width, p.height) == (109, 66)  # 333·33/100 = 109.89 and 201·33/100 = 66.33
    assert p.projection == "PERSP" and p.lens == 42.0 and p.sensor_width == 30.0
    assert p.shift_x == 0.25 and p.clip_start == pytest.approx(0.2) and p.clip_end == 300.0
    m = np.array(cam.matrix_world, dtype=np.float64)
    np.testing.assert_allclose(p.world_from_camera[:3, :3], m[:3, :3] / 2.0, atol=1e-7)
    np.testing.assert_array_equal(p.world_from_camera[:3, 3], m[:3, 3])
    assert p.world_from_camera.dtype == np.float64


def test_camera_params_errors():
    with pytest.raises(ValueError, match="has no camera"):
        camera_params(bpy.context.scene)
    cube = add_cube()
    with pytest.raises(ValueError, match="not a camera"):
        camera_params(bpy.context.scene, cube)


# --- the shared real scenes (tests/scenes.py) --------------------------------------------------

from scenes import SIBENIK_DELTA, load_bunny_on_floor, load_sibenik, needs_scene  # noqa: E402


@needs_scene("sibenik")
def test_sibenik_loads_with_the_camera_in_the_nave():
    scene = load_sibenik(width=160, height=90)
    s = soup()
    assert len(s) == 76505 and s.object_names == ["sibenik"]
    assert scene["aov_delta"] == SIBENIK_DELTA
    p = camera_params(scene)
    assert (p.width, p.height) == (160, 90)
    eye = p.world_from_camera[:3, 3]
    # inside: geometry above (vaults), below (floor) and on both sides (the column rows)
    c = s.positions.mean(axis=1)
    near = np.abs(c[:, 0] - eye[0]) < 3.0
    assert (c[near, 2] > eye[2] + 5).any() and (c[near, 2] < 0.5).any()
    assert (c[near, 1] > eye[1] + 3).any() and (c[near, 1] < eye[1] - 3).any()
    # looking along the nave (-x), level within 10°
    view = -p.world_from_camera[:3, 2]
    assert view[0] < -0.98


@needs_scene("bunny")
def test_bunny_stands_on_the_floor():
    scene = load_bunny_on_floor()
    s = soup()
    assert s.object_names == ["Bunny", "Floor"]
    bunny = s.positions[s.object_index == 0].reshape(-1, 3)
    assert (s.object_index == 0).sum() == 69451
    assert abs(bunny[:, 2].min()) < 1e-6  # the location is float32
    np.testing.assert_allclose((bunny.min(axis=0) + bunny.max(axis=0))[:2], 0.0, atol=1e-6)
    assert 1.4 < bunny[:, 2].max() < 1.7
    assert scene["aov_delta"] == 0.25 and scene.camera is not None
