"""The camera pass shades with the normals Cycles renders (blender/shading.py, core/shading_normals.py), checked
against Cycles' own Normal pass: a floor and a wall that meet at a vertex but share no edge (a
T-junction, as on the Sibenik cathedral), smooth-shaded with a sharp edge elsewhere, so that the
mesh's normals are per corner and Cycles shades the floor near that vertex with the wall's normal
where Blender's corner normals (what it read before) keep the floor's."""
import numpy as np
import pytest

import needs

bpy = needs.module("bpy")

import cycles_reference as cr  # noqa: E402
from aov_addon.blender import extract  # noqa: E402
from aov_addon.blender.extract import camera_params, extract_soup  # noqa: E402
from aov_addon.core.settings import BakeSettings  # noqa: E402

SIZE = 64


def build():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    verts = [(0, 0, 0), (2, 0, 0), (2, 2, 0), (0, 2, 0),        # the floor
             (3, 2, 0), (1.5, 2, 1.5)]                            # the wall: its bottom edge 3 → 4
    faces = [(0, 1, 2), (0, 2, 3), (3, 4, 5)]                     # passes through floor vertex 2
    mesh = bpy.data.meshes.new("floor_and_wall")
    mesh.from_pydata(verts, [], faces)
    mesh.shade_smooth()
    edge = next(e for e in mesh.edges if set(e.vertices) == {0, 1})
    edge.use_edge_sharp = True   # per-corner normals: Cycles splits edges, then one normal a vertex
    mesh.update()
    obj = bpy.data.objects.new("floor_and_wall", mesh)
    scene.collection.objects.link(obj)
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    cam.location = (1.0, -1.5, 2.5)
    cam.rotation_euler = (0.9, 0.0, 0.0)
    scene.camera = cam
    scene.render.resolution_x = scene.render.resolution_y = SIZE
    bpy.context.view_layer.update()
    return scene, mesh


def world_normals(result, scene):
    """(H, W, 3) the pass's G-buffer normals in world space, unit."""
    rotation = np.array(scene.camera.matrix_world)[:3, :3]
    n = result.normal.astype(np.float64) @ rotation.T
    return n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-30)


def angles(ours, cycles, covered):
    cycles = cycles / np.maximum(np.linalg.norm(cycles, axis=-1, keepdims=True), 1e-30)
    cosine = np.clip((ours * cycles).sum(-1), -1.0, 1.0)
    return np.degrees(np.arccos(cosine))[covered]


def test_the_camera_pass_shades_with_the_normals_cycles_renders(renderer, monkeypatch):
    scene, mesh = build()
    assert mesh.normals_domain == "CORNER"
    cycles = cr.render(scene, distance=1.0, samples=4, seed=1, normals=True)
    settings = BakeSettings(1.0, "step")
    ours = renderer.render(extract_soup(bpy.context.evaluated_depsgraph_get()), camera_params(scene), settings)
    covered = ours.coverage & (cycles.alpha > 0.999)
    assert covered.sum() > SIZE * SIZE // 4
    now = angles(world_normals(ours, scene), cycles.normal, covered)
    # Blender's corner normals, as the pass read them before
    monkeypatch.setattr(extract, "shading_normals", lambda m, *a: _corner_normals(m))
    old = renderer.render(extract_soup(bpy.context.evaluated_depsgraph_get()), camera_params(scene), settings)
    before = angles(world_normals(old, scene), cycles.normal, covered)
    print("pixels", covered.sum(), "now: worst", now.max(), "over 0.5°", (now > 0.5).mean(),
          "before: worst", before.max(), "over 5°", (before > 5.0).mean())
    assert (before > 5.0).mean() > 0.05      # the floor near the T-junction: Cycles has the wall's
    # every covered pixel within float32 interpolation of Cycles' normal, but a pixel centre that
    # falls on an edge (either face's normal is right there)
    assert (now > 0.5).mean() < 0.01
    assert np.percentile(now, 99) < 0.1


def _corner_normals(mesh):
    values = np.empty(len(mesh.loops) * 3, dtype=np.float32)
    mesh.corner_normals.foreach_get("vector", values)
    return values.reshape(-1, 3)


@pytest.fixture(autouse=True, scope="module")
def _empty_scene_after():
    yield
    bpy.ops.wm.read_factory_settings(use_empty=True)
