"""Bent normals baked by the command line against the mean unoccluded direction that Blender's
BVH ray tracer finds (mathutils.bvhtree, cosine-distributed rays of length δ: the step falloff),
at pixels of the room's camera bake found by tracing the camera's own rays."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

import claims
import needs
from aov_addon.core.image_io import read_image

ROOT = Path(__file__).resolve().parents[1]
ROOM = ROOT / "sample_blends" / "room.blend"
bpy = needs.module("bpy")
pytestmark = needs.bpy
W, H = 64, 36


def _scene_bvh():
    from mathutils.bvhtree import BVHTree
    depsgraph = bpy.context.evaluated_depsgraph_get()
    verts, polys = [], []
    for obj in bpy.context.scene.objects:
        if obj.type != "MESH":
            continue
        ev = obj.evaluated_get(depsgraph)
        me = ev.to_mesh()
        base = len(verts)
        verts += [tuple(obj.matrix_world @ v.co) for v in me.vertices]
        polys += [tuple(base + i for i in p.vertices) for p in me.polygons]
        ev.to_mesh_clear()
    return BVHTree.FromPolygons(verts, polys)


def _pixel_rays(scene):
    """(origin (3,), directions (H, W, 3)) of the camera's rays through the pixel centres."""
    cam = scene.camera
    frame = [cam.matrix_world @ v for v in cam.data.view_frame(scene=scene)]  # tr, br, bl, tl
    tr, br, bl, tl = (np.array(v) for v in frame)
    u = (np.arange(W) + 0.5) / W
    v = (np.arange(H) + 0.5) / H
    top = tl[None] + (tr - tl)[None] * u[:, None]
    bottom = bl[None] + (br - bl)[None] * u[:, None]
    points = top[None] + (bottom - top)[None] * v[:, None, None]        # rows top to bottom
    eye = np.array(cam.matrix_world.translation)
    d = points - eye
    return eye, d / np.linalg.norm(d, axis=-1, keepdims=True)


def _traced_bent(bvh, x, n, delta, rays, rng):
    """The mean unoccluded direction over ``rays`` cosine-distributed rays of length δ."""
    from mathutils import Vector
    t = np.cross(n, [0.0, 0.0, 1.0] if abs(n[2]) < 0.9 else [1.0, 0.0, 0.0])
    t /= np.linalg.norm(t)
    b = np.cross(n, t)
    r = np.sqrt(rng.random(rays))
    phi = 2 * np.pi * rng.random(rays)
    local = np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(1 - r * r)], axis=1)
    dirs = local[:, :1] * t + local[:, 1:2] * b + local[:, 2:3] * n
    start = Vector(x + n * 1e-4 * delta)
    open_sum = np.zeros(3)
    for d in dirs:
        hit = bvh.ray_cast(start, Vector(d), delta)
        if hit[0] is None:
            open_sum += d
    length = np.linalg.norm(open_sum)
    return open_sum / length if length > 0 else n


def test_bent_normals_match_blenders_ray_tracer(tmp_path):
    out = tmp_path / "room.exr"
    proc = subprocess.run([sys.executable, "-m", "aov_addon", "bake", str(ROOM), "--width", str(W), "--height",
                           str(H), "--falloff", "step", "--out", str(out), "--bent-normals", "--quiet"],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert report["bent_normals"]["space"] == "world" and report["bent_normals"]["mean_tilt_degrees"] > 1.0
    baked = read_image(tmp_path / "room_bent.exr")
    bpy.ops.wm.open_mainfile(filepath=str(ROOM))
    scene = bpy.context.scene
    delta = float(scene["aov_delta"])
    bvh = _scene_bvh()
    from mathutils import Vector
    eye, dirs = _pixel_rays(scene)
    rng = np.random.default_rng(7)
    errors = []
    for y, x in zip(rng.integers(0, H, 120), rng.integers(0, W, 120)):
        location, normal, _index, _distance = bvh.ray_cast(Vector(eye), Vector(dirs[y, x]))
        if location is None or baked[y, x, 3] < 0.5:
            continue
        n = np.array(normal)
        if np.dot(n, dirs[y, x]) > 0:
            n = -n   # seen from behind: shaded flipped, as the G-buffer does
        traced = _traced_bent(bvh, np.array(location), n, delta, 2048, rng)
        got = baked[y, x, :3] / np.linalg.norm(baked[y, x, :3])
        errors.append(np.degrees(np.arccos(np.clip(np.dot(traced, got), -1.0, 1.0))))
    errors = np.array(errors)
    assert len(errors) > 80
    assert np.median(errors) < claims.limit("bent.bvh_median_degrees")
    assert np.percentile(errors, 90) < claims.limit("bent.bvh_p90_degrees")


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "aov_addon", "bake", *map(str, args), "--quiet"], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)


def test_vertex_and_texture_bent_normals_and_their_errors(tmp_path):
    """The vertex bake's bent attribute holds unit world vectors that bend away from the walls
    (the room's floor corners never point out through them, the open ones into the room); wrong
    combinations are one line, nothing written."""
    saved = tmp_path / "v.blend"
    proc = _cli(ROOM, "--target", "vertex", "--objects", "Floor", "--save", saved, "--bent-attribute", "Bent")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1])["bent_normals"] == {"attribute": "Bent", "space": "world"}
    bpy.ops.wm.open_mainfile(filepath=str(saved))
    floor = bpy.data.objects["Floor"]
    attr = floor.data.color_attributes["Bent"]
    values = np.empty(len(attr.data) * 4, dtype=np.float32)
    attr.data.foreach_get("color", values)
    bent = values.reshape(-1, 4)[:, :3]
    assert np.abs(np.linalg.norm(bent, axis=1) - 1.0).max() < 1e-5
    corners = np.array([tuple(floor.matrix_world @ v.co) for v in floor.data.vertices])
    inward = -corners[:, :2] / np.linalg.norm(corners[:, :2], axis=1)[:, None]
    into = np.sum(bent[:, :2] * inward, axis=1)
    assert (into > -1e-6).all() and (into > 0.2).sum() >= 2   # never out through the walls; most bend in
    for args, words in ((["--compensation", "objects", "--bent-normals"], "union rule's ray masks"),
                        (["--bent-attribute", "B"], "--bent-attribute is for --target vertex"),
                        (["--sparse", "2", "--bent-normals"], "every pixel and one distance")):
        out = tmp_path / "x.exr"
        proc = _cli(ROOM, "--width", 16, "--height", 9, "--out", out, *args)
        assert proc.returncode == 2 and not out.exists() and not (tmp_path / "x_bent.exr").exists()
        assert words in proc.stderr.strip().splitlines()[-1], proc.stderr


ROTATED_UV_SCENE = """
import bpy, sys
bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene["aov_delta"] = 1.0
me = bpy.data.meshes.new("Plane")
me.from_pydata([(-2, -2, 0), (2, -2, 0), (2, 2, 0), (-2, 2, 0)], [], [(0, 1, 2, 3)])
uv = me.uv_layers.new(name="UVMap")
# u = (y + 2) / 4, v = (2 - x) / 4: the tangent is +y, the bitangent −x
for loop in me.loops:
    x, y, _z = me.vertices[loop.vertex_index].co
    uv.data[loop.index].uv = ((y + 2) / 4, (2 - x) / 4)
plane = bpy.data.objects.new("Plane", me)
scene.collection.objects.link(plane)
bpy.ops.mesh.primitive_cube_add(size=1, location=(0.8, 0.3, 0.5))
bpy.ops.wm.save_as_mainfile(filepath=sys.argv[-1])
"""


def test_tangent_space_bent_normals_follow_the_uv_frame(tmp_path):
    """A plane whose UV map's tangent is +y and bitangent −x: its tangent-space bent normals are the
    world ones as (w·T, w·B, w·N) = (w_y, −w_x, w_z), texel for texel; the JSON says the space."""
    scene = tmp_path / "rotated.blend"
    subprocess.run([sys.executable, "-c", ROTATED_UV_SCENE, str(scene)], check=True, capture_output=True,
                   timeout=300)
    got = {}
    for space in ("world", "tangent"):
        out = tmp_path / f"{space}.exr"
        proc = _cli(scene, "--target", "texture", "--objects", "Plane", "--size", 32, "--delta", "1.0", "--out", out,
                    "--bent-normals", "--bent-space", space)
        assert proc.returncode == 0, proc.stderr
        assert json.loads(proc.stdout.strip().splitlines()[-1])["bent_normals"]["space"] == space
        got[space] = read_image(tmp_path / f"{space}_bent.exr")
    world, tangent = got["world"], got["tangent"]
    covered = world[..., 3] > 0.5
    want = np.stack([world[..., 1], -world[..., 0], world[..., 2]], axis=-1)
    assert np.abs(tangent[..., :3] - want)[covered].max() < claims.limit("bent.tangent_frame")
    assert (np.abs(world[covered, 0]) > 0.2).sum() > 20     # the cube bends them: the test can tell
    proc = _cli(ROOM, "--width", 8, "--height", 8, "--out", tmp_path / "c.exr", "--bent-normals", "--bent-space", "tangent")
    assert proc.returncode == 2 and "--bent-space tangent is for the texture and vertex targets" in proc.stderr


ROTATED_UV_GRID = """
import bpy, sys
bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene["aov_delta"] = 1.0
n = 8
verts = [(-2 + 4 * i / n, -2 + 4 * j / n, 0) for j in range(n + 1) for i in range(n + 1)]
faces = [(j * (n + 1) + i, j * (n + 1) + i + 1, (j + 1) * (n + 1) + i + 1, (j + 1) * (n + 1) + i)
         for j in range(n) for i in range(n)]
me = bpy.data.meshes.new("Grid")
me.from_pydata(verts, [], faces)
uv = me.uv_layers.new(name="UVMap")
for loop in me.loops:   # the tangent +y, the bitangent −x
    x, y, _z = me.vertices[loop.vertex_index].co
    uv.data[loop.index].uv = ((y + 2) / 4, (2 - x) / 4)
scene.collection.objects.link(bpy.data.objects.new("Grid", me))
bpy.ops.mesh.primitive_cube_add(size=1, location=(0.8, 0.3, 0.5))
bpy.ops.wm.save_as_mainfile(filepath=sys.argv[-1])
"""


def test_vertex_tangent_space_bent_normals_are_per_corner(tmp_path):
    """Corner-domain bent normals in tangent space are the world ones in each corner's UV frame
    ((w_y, −w_x, w_z) on a grid whose tangent is +y); the POINT domain refuses tangent space."""
    scene = tmp_path / "grid.blend"
    subprocess.run([sys.executable, "-c", ROTATED_UV_GRID, str(scene)], check=True, capture_output=True, timeout=300)
    got = {}
    for space in ("world", "tangent"):
        saved = tmp_path / f"{space}.blend"
        proc = _cli(scene, "--target", "vertex", "--objects", "Grid", "--domain", "CORNER", "--delta", "1.0",
                    "--save", saved, "--bent-attribute", "Bent", "--bent-space", space)
        assert proc.returncode == 0, proc.stderr
        assert json.loads(proc.stdout.strip().splitlines()[-1])["bent_normals"]["space"] == space
        bpy.ops.wm.open_mainfile(filepath=str(saved))
        attr = bpy.data.objects["Grid"].data.color_attributes["Bent"]
        values = np.empty(len(attr.data) * 4, dtype=np.float32)
        attr.data.foreach_get("color", values)
        got[space] = values.reshape(-1, 4)[:, :3]
    world, tangent = got["world"], got["tangent"]
    want = np.stack([world[:, 1], -world[:, 0], world[:, 2]], axis=1)
    assert np.abs(tangent - want).max() < claims.limit("bent.tangent_frame")
    assert (np.abs(world[:, 0]) > 0.2).sum() > 8      # the cube bends them: the test can tell
    proc = _cli(scene, "--target", "vertex", "--objects", "Grid", "--save", tmp_path / "p.blend",
                "--bent-attribute", "Bent", "--bent-space", "tangent")
    assert proc.returncode == 2 and "bake them to the CORNER domain" in proc.stderr
