"""Vertex-colour bakes: receivers from plain arrays against the camera pass and the numpy kernel,
then the Blender layer (attributes, modifiers, flags, nothing lost) and the command line."""
import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from aov_addon.core import camera as camera_model
from aov_addon.core.bake_targets import (ReceiverMesh, inset_corner_positions, vertex_bake_steps,
                                         vertex_receivers)
from aov_addon.core.gather import GatherRenderer, Occluders, gather_numpy
from aov_addon.core.settings import BakeSettings
from aov_addon.core.tolerance import TOL
from geometry import boxes_camera, boxes_soup

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def gather(gl_renderer):
    return GatherRenderer(gl_renderer.ctx)


def run(steps):
    while True:
        try:
            next(steps)
        except StopIteration as done:
            return done.value


@pytest.mark.parametrize("falloff,compensation", [("linear", "objects"), ("step", "none"),
                                                  ("linear", "union"), ("step", "union")])
def test_gather_at_camera_receivers_equals_camera_pass(renderer, gather, falloff, compensation):
    """The vertex path at a receiver equals the camera pass at the pixel that sees it: take the
    camera pass's G-buffer (position and normal per pixel), move it to world space, gather."""
    soup = boxes_soup()
    cam = boxes_camera(48, 27)
    settings = BakeSettings(1.0, falloff, compensation=compensation)
    result = renderer.render(soup, cam, settings)
    world_from_camera = np.linalg.inv(camera_model.camera_from_world(cam))
    rot, shift = world_from_camera[:3, :3], world_from_camera[:3, 3]
    ys, xs = np.nonzero(result.coverage)
    pos = result.position[ys, xs].astype(np.float64) @ rot.T + shift
    nrm = result.normal[ys, xs].astype(np.float64) @ rot.T
    got = gather.run(pos, nrm, Occluders.from_soup(soup, settings), settings).accessibility
    want = result.accessibility[ys, xs]
    assert len(ys) > 500 and (want < 0.8).sum() > 30
    assert np.abs(got - want).max() <= TOL.gather_vs_camera


def quad_mesh(name="quad", n=3, size=2.0, z=0.0):
    """An n×n grid of quads (two loop triangles each), corners in face order, normal +z."""
    xs = np.linspace(-size / 2, size / 2, n + 1)
    verts = np.array([(x, y, z) for y in xs for x in xs])
    corner_vertex, tris = [], []
    for j in range(n):
        for i in range(n):
            a = j * (n + 1) + i
            base = len(corner_vertex)
            corner_vertex += [a, a + 1, a + n + 2, a + n + 1]
            tris += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    normals = np.tile([0.0, 0.0, 1.0], (len(corner_vertex), 1))
    return ReceiverMesh(name, verts, corner_vertex, normals, tris)


def test_point_receivers_share_smooth_vertices_and_average_corners():
    mesh = quad_mesh(n=2)
    rec = vertex_receivers(mesh, "point")
    assert len(rec.positions) == len(mesh.vertex_positions)        # one normal per vertex
    acc = np.linspace(0.1, 0.9, len(rec.positions))
    corner, point = rec.assemble(acc)
    # every corner of a vertex gets that vertex's sample, and the point value is their mean
    for v in range(len(mesh.vertex_positions)):
        corners = np.nonzero(mesh.corner_vertex == v)[0]
        assert np.allclose(corner[corners], corner[corners][0])
        assert np.isclose(point[v], corner[corners].mean(), atol=1e-6)
    # flat shading: per-corner normals differ, so a vertex gets one receiver per normal
    mesh.corner_normals[:4] = [0.0, 0.6, 0.8]
    assert len(vertex_receivers(mesh, "point").positions) > len(mesh.vertex_positions)


def test_area_receivers_cover_each_face_evenly():
    mesh = quad_mesh(n=1, size=2.0)
    rec = vertex_receivers(mesh, "area", area_samples=6)
    assert len(rec.positions) == 2 * 3 * 6
    # the samples' weights add up to the mesh area, and their centroid is the face's centroid
    assert np.isclose(rec.sample_weight.sum(), 4.0)
    assert np.allclose((rec.positions * rec.sample_weight[:, None]).sum(axis=0) / 4.0, [0, 0, 0], atol=1e-12)
    corner, point = rec.assemble(np.ones(len(rec.positions)))
    assert (corner == 1.0).all() and (point == 1.0).all()


def numpy_vertex_bake(mesh, occ, settings, mode="point", area_samples=6):
    """The float64 reference of vertex_bake_steps for one mesh: (corner, point)."""
    rec = vertex_receivers(mesh, mode, area_samples, TOL.corner_inset * settings.delta)
    own = np.full(len(rec.positions), mesh.object_index)
    acc, contact = gather_numpy(rec.positions, rec.normals, occ, settings, receiver_object=own,
                                return_contact=True)
    if mode != "point":
        return rec.assemble(acc)
    corners = np.nonzero(contact[rec.sample_receiver] & ~rec.inset_done)[0]
    pos = inset_corner_positions(mesh, corners, TOL.corner_inset * settings.delta)
    values = gather_numpy(pos, mesh.corner_normals[corners], occ, settings,
                          receiver_object=np.full(len(corners), mesh.object_index))
    return rec.assemble(acc, corners, values)


def crease_mesh(delta, nx=4, ny=4, nz=4):
    """One mesh (object 0): a floor (z = 0, x in [0, 4δ], y in [−2δ, 2δ], facing +z) and a wall
    (x = 0, z up to 4δ, facing +x) welded along their shared edge, flat-shaded; returns
    (mesh, occluders' soup, crease vertices)."""
    from aov_addon.core.soup import TriangleSoup
    ys = np.linspace(-2 * delta, 2 * delta, ny + 1)
    xs = np.linspace(0.0, 4 * delta, nx + 1)
    zs = np.linspace(0.0, 4 * delta, nz + 1)
    floor_id = {(i, j): len(ys) * i + j for i in range(nx + 1) for j in range(ny + 1)}
    verts = [(x, y, 0.0) for x in xs for y in ys]
    wall_id = {(j, 0): floor_id[(0, j)] for j in range(ny + 1)}
    for k in range(1, nz + 1):
        for j in range(ny + 1):
            wall_id[(j, k)] = len(verts)
            verts.append((0.0, ys[j], zs[k]))
    corner_vertex, normals, tris = [], [], []

    def quad(a, b, c, d, n):
        base = len(corner_vertex)
        corner_vertex.extend([a, b, c, d])
        normals.extend([n] * 4)
        tris.extend([(base, base + 1, base + 2), (base, base + 2, base + 3)])

    for i in range(nx):
        for j in range(ny):
            quad(floor_id[(i, j)], floor_id[(i + 1, j)], floor_id[(i + 1, j + 1)], floor_id[(i, j + 1)], (0, 0, 1))
    for j in range(ny):
        for k in range(nz):
            quad(wall_id[(j, k)], wall_id[(j + 1, k)], wall_id[(j + 1, k + 1)], wall_id[(j, k + 1)], (1, 0, 0))
    mesh = ReceiverMesh("crease", verts, corner_vertex, normals, tris, object_index=0)
    soup = TriangleSoup.from_positions(mesh.triangle_positions(), two_sided=True, names=["crease"])
    return mesh, soup, np.array([floor_id[(0, j)] for j in range(ny + 1)])


@pytest.mark.parametrize("falloff", ["step", "linear"])
def test_crease_vertices_take_the_limit_from_inside_their_faces(gather, falloff):
    """A floor and a wall welded in one mesh (the receiver is its own occluder). Exactly at a crease
    vertex both faces are edge-on (what the bake gave before: 1.0); from inside the floor face the
    wall blocks the half of the hemisphere towards it, from inside the wall the floor blocks the
    lower half. So a crease vertex's corners tend to 0.5 (both falloffs: the blocking face is at
    distance → 0, where the linear weight is 1). The bake equals the float64 kernel at the inset
    corners within TOL.gather_vs_camera, and the inset's own error is small: at a tenth of it the
    kernel moves < 2e-3 (step; linear, whose weight 1 − t/δ of the hits at t ∝ inset adds
    O(inset·log(1/inset)): < 5e-3)."""
    delta = 0.5
    mesh, soup, crease = crease_mesh(delta)
    settings = BakeSettings(delta, falloff)
    occ = Occluders.from_soup(soup, settings)
    results, stats = run(vertex_bake_steps(gather, [mesh], occ, settings, "point"))
    (res,) = results
    corner_ref, point_ref = numpy_vertex_bake(mesh, occ, settings, "point")
    assert np.abs(res.corner - corner_ref).max() <= TOL.gather_vs_camera
    assert np.abs(res.point - point_ref).max() <= TOL.gather_vs_camera
    # the crease vertices in the middle of the wall (≥ δ from its ends): every corner ≈ 0.5
    middle = crease[1:-1]
    corners = np.nonzero(np.isin(mesh.corner_vertex, middle))[0]
    ref_corners = gather_numpy(inset_corner_positions(mesh, corners, 1e-4 * delta),
                               mesh.corner_normals[corners], occ, settings,
                               receiver_object=np.zeros(len(corners), int))
    limit_error = 2e-3 if falloff == "step" else 5e-3
    assert np.abs(res.corner[corners] - ref_corners).max() < limit_error
    assert np.abs(ref_corners - 0.5).max() < 1e-3
    assert np.abs(res.point[middle] - 0.5).max() < limit_error
    # exactly at the vertex (the old behaviour) both faces are edge-on: fully open
    at_vertex = gather_numpy(mesh.vertex_positions[middle], np.tile([0.0, 0.0, 1.0], (len(middle), 1)), occ,
                             settings, receiver_object=np.zeros(len(middle), int))
    assert (at_vertex > 0.99).all()
    # a vertex where the floor is flat all around keeps one shared receiver at the vertex
    far = int(np.argmin(np.linalg.norm(mesh.vertex_positions - [4 * delta, 0.0, 0.0], axis=1)))
    assert res.point[far] == 1.0
    rec = vertex_receivers(mesh, "point", inset=TOL.corner_inset * delta)
    flat = ~np.isin(mesh.corner_vertex, crease)
    assert not rec.inset_done[flat & (mesh.vertex_positions[mesh.corner_vertex][:, 0] > 0)].any()
    assert rec.inset_done[np.isin(mesh.corner_vertex, crease)].all()


def test_vertex_bake_steps_against_numpy(gather):
    soup = boxes_soup()
    settings = BakeSettings(1.0, "linear")
    occ = Occluders.from_soup(soup, settings)
    floor = quad_mesh("floor", n=6, size=4.0)
    floor.object_index = 0          # it lies on the soup's floor, its own object
    for mode in ("point", "area"):
        results, stats = run(vertex_bake_steps(gather, [floor], occ, settings, mode, area_samples=2))
        want_corner, want_point = numpy_vertex_bake(floor, occ, settings, mode, area_samples=2)
        assert np.abs(results[0].point - want_point).max() <= TOL.gl_vs_numpy
        assert np.abs(results[0].corner - want_corner).max() <= TOL.gl_vs_numpy
        if mode == "point":   # the floor vertices on box0's and box1's footprint borders
            assert 0 < stats["contact_corners"] < len(floor.corner_vertex)
    # the floor vertex at the origin is under box0: its walls count from inside (linear: ~0.74)
    centre = np.argmin(np.linalg.norm(floor.vertex_positions, axis=1))
    assert results[0].point[centre] < 0.8


# -- Blender ---------------------------------------------------------------------------------

bpy = pytest.importorskip("bpy")


@pytest.fixture
def scene():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    yield bpy.context.scene
    bpy.ops.wm.read_factory_settings(use_empty=True)


def grid(name, n=8, size=4.0, z=0.0):
    xs = np.linspace(-size / 2, size / 2, n + 1)
    verts = [(float(x), float(y), z) for y in xs for x in xs]
    faces = [(j * (n + 1) + i, j * (n + 1) + i + 1, (j + 1) * (n + 1) + i + 1, (j + 1) * (n + 1) + i)
             for j in range(n) for i in range(n)]
    me = bpy.data.meshes.new(name)
    me.from_pydata(verts, [], faces)
    me.update()
    obj = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def cube(name, size=1.0, location=(0, 0, 0.5)):
    bpy.ops.mesh.primitive_cube_add(size=size, location=location)
    obj = bpy.context.object
    obj.name = name
    return obj


def bake(objects, settings, gl_renderer, **kw):
    from aov_addon.blender.targets import prepare_vertex_bake, run_prepared
    job = prepare_vertex_bake(bpy.context.evaluated_depsgraph_get(), objects, settings, **kw)
    return run_prepared(job, gl_renderer.ctx)


def colors(obj, name="AOV"):
    attr = obj.data.color_attributes[name]
    out = np.empty(len(attr.data) * 4, dtype=np.float32)
    attr.data.foreach_get("color", out)
    return out.reshape(-1, 4), attr


def world_vertices(obj):
    me = obj.data
    co = np.empty(len(me.vertices) * 3, dtype=np.float32)
    me.vertices.foreach_get("co", co)
    m = np.array(obj.matrix_world, dtype=np.float64)
    return co.reshape(-1, 3).astype(np.float64) @ m[:3, :3].T + m[:3, 3]


def expected_point_values(obj, settings):
    """The float64 reference of a point-mode POINT bake of ``obj`` in the current scene: its
    receivers (corner inset, own object) gathered by gather_numpy."""
    from aov_addon.blender.extract import extract_soup
    from aov_addon.blender.receivers import link_to_soup, read_receiver
    depsgraph = bpy.context.evaluated_depsgraph_get()
    soup = extract_soup(depsgraph)
    rec, _ = read_receiver(obj, depsgraph)
    link_to_soup([rec], soup)
    _, point = numpy_vertex_bake(rec, Occluders.from_soup(soup, settings), settings)
    return point, rec


def test_blender_vertex_bake_matches_gather(scene, gl_renderer):
    floor = grid("Floor")
    cube("Crate")
    settings = BakeSettings(1.0, "step")
    stats = bake([floor], settings, gl_renderer)
    rgba, attr = colors(floor)
    assert attr.domain == "POINT" and attr.data_type == "FLOAT_COLOR"
    assert floor.data.color_attributes.active_color.name == "AOV"
    assert (rgba[:, 3] == 1.0).all() and np.array_equal(rgba[:, 0], rgba[:, 1])
    pos = world_vertices(floor)
    want, _ = expected_point_values(floor, settings)
    assert np.abs(rgba[:, 0] - want).max() <= TOL.gl_vs_numpy
    # no light leak: the floor vertices under the crate (on its coincident bottom face) are black,
    # as in Cycles; those on its footprint's border are partly dark
    under = np.all(np.abs(pos[:, :2]) < 0.49, axis=1)
    border = np.all(np.abs(pos[:, :2]) < 0.51, axis=1) & ~under
    assert under.sum() == 1 and (rgba[under, 0] == 0.0).all()
    assert border.sum() == 8 and (rgba[border, 0] < 0.6).all()
    assert stats["receivers"] >= len(floor.data.vertices) and stats["where"]


def test_corner_domain_byte_colour_and_area_mode(scene, gl_renderer):
    floor = grid("Floor", n=4)
    crate = cube("Crate")
    settings = BakeSettings(1.0, "linear")
    bake([floor, crate], settings, gl_renderer, domain="CORNER", data_type="BYTE_COLOR")
    rgba, attr = colors(crate)
    assert attr.domain == "CORNER" and attr.data_type == "BYTE_COLOR" and len(rgba) == 24
    # a byte attribute holds the linear value to 8 bits (sRGB encoded)
    bake([crate], settings, gl_renderer, attribute="AOVf", domain="CORNER")
    exact, _ = colors(crate, "AOVf")
    assert np.abs(rgba[:, 0] - exact[:, 0]).max() < 0.01
    bake([floor], settings, gl_renderer, attribute="AOVa", mode="area", area_samples=6)
    area, _ = colors(floor, "AOVa")
    point, _ = colors(floor, "AOV")
    assert area.shape[0] == len(floor.data.vertices) == 25 and point.shape[0] == 4 * 16
    # area mode: a vertex next to the crate is the mean over its faces, lighter than the point
    # sample in the crease, and both stay 1 where nothing is within δ
    pos = world_vertices(floor)
    near = np.argmin(np.linalg.norm(pos - [0.5, 0.0, 0.0], axis=1))
    assert 0.0 < area[near, 0] < 1.0
    far = np.linalg.norm(pos[:, :2], axis=1) > 2.6
    assert far.any() and (area[far, 0] == 1.0).all()


def test_existing_attribute_kept_without_overwrite(scene, gl_renderer):
    from aov_addon.blender.receivers import TargetError
    floor = grid("Floor", n=2)
    cube("Crate")
    attr = floor.data.color_attributes.new("AOV", "FLOAT_COLOR", "POINT")
    attr.data.foreach_set("color", np.full(len(attr.data) * 4, 0.25, dtype=np.float32))
    with pytest.raises(TargetError, match="already has an attribute"):
        bake([floor], BakeSettings(1.0), gl_renderer)
    rgba, _ = colors(floor)
    assert (rgba == 0.25).all()
    bake([floor], BakeSettings(1.0), gl_renderer, overwrite=True)
    rgba, _ = colors(floor)
    assert (rgba[:, 3] == 1.0).all() and rgba[:, 0].min() < 0.99
    assert [a.name for a in floor.data.color_attributes] == ["AOV"]


def _attribute_names(obj):
    return sorted(a.name for a in obj.data.attributes)


def test_cancel_and_failure_leave_meshes_untouched(scene, gl_renderer):
    from aov_addon.blender.targets import prepare_vertex_bake
    floor = grid("Floor", n=4)
    crate = cube("Crate")
    before = (_attribute_names(floor), _attribute_names(crate))
    job = prepare_vertex_bake(bpy.context.evaluated_depsgraph_get(), [floor, crate], BakeSettings(1.0))
    steps = job.make_steps(gl_renderer.ctx)
    next(steps)
    steps.close()                               # cancelled: nothing was written
    assert (_attribute_names(floor), _attribute_names(crate)) == before
    # a failure while writing (the second mesh changed since the bake started) rolls back the first
    job = prepare_vertex_bake(bpy.context.evaluated_depsgraph_get(), [floor, crate], BakeSettings(1.0))
    result = run(job.make_steps(gl_renderer.ctx))
    import bmesh
    bm = bmesh.new()
    bm.from_mesh(crate.data)
    bm.verts.ensure_lookup_table()
    bmesh.ops.delete(bm, geom=[bm.verts[0]], context="VERTS")
    bm.to_mesh(crate.data)
    bm.free()
    with pytest.raises(Exception, match="changed while baking"):
        job.apply(result)
    assert _attribute_names(floor) == before[0]
    assert "AOV" not in crate.data.attributes


def test_topology_modifiers_are_refused_deformations_are_baked(scene, gl_renderer):
    from aov_addon.blender.extract import extract_soup
    from aov_addon.blender.receivers import TargetError
    floor = grid("Floor", n=4)
    crate = cube("Crate")
    crate.modifiers.new("Smooth it", "SUBSURF")
    with pytest.raises(TargetError, match="Smooth it"):
        bake([crate], BakeSettings(1.0), gl_renderer)
    assert "AOV" not in crate.data.attributes
    crate.modifiers.clear()
    # a deforming modifier: the floor lifted 0.25 by a Displace is baked where it now is, its
    # middle inside the crate
    lift = floor.modifiers.new("Lift", "DISPLACE")
    lift.direction = "Z"
    lift.strength = 0.5
    settings = BakeSettings(1.0, "linear")
    bake([floor], settings, gl_renderer)
    rgba, _ = colors(floor)
    want, rec = expected_point_values(floor, settings)
    assert np.abs(rec.vertex_positions - world_vertices(floor)).max() > 0.05   # it did move
    centre = np.argmin(np.linalg.norm(rec.vertex_positions[:, :2], axis=1))
    assert np.isclose(rec.vertex_positions[centre, 2], 0.25) and rgba[centre, 0] < 0.8
    assert np.abs(rgba[:, 0] - want).max() <= TOL.gl_vs_numpy


def test_casts_and_receives_flags(scene, gl_renderer):
    floor = grid("Floor", n=4)
    crate = cube("Crate")
    crate["aov_casts"] = False
    stats = bake([floor], BakeSettings(1.0), gl_renderer)
    rgba, _ = colors(floor)
    assert (rgba[:, 0] == 1.0).all()          # the only occluder does not cast
    crate["aov_casts"] = True
    floor["aov_receives"] = False
    stats = bake([floor], BakeSettings(1.0), gl_renderer, attribute="B")
    rgba, _ = colors(floor, "B")
    assert (rgba[:, 0] == 1.0).all() and stats["not_receiving"] == ["Floor"]


def test_shared_mesh_and_bad_names_are_clear_errors(scene, gl_renderer):
    from aov_addon.blender.receivers import TargetError
    a = cube("A")
    b = bpy.data.objects.new("B", a.data)
    bpy.context.scene.collection.objects.link(b)
    with pytest.raises(TargetError, match="share the mesh"):
        bake([a, b], BakeSettings(1.0), gl_renderer)
    with pytest.raises(TargetError, match="no object named"):
        bake(["Nope"], BakeSettings(1.0), gl_renderer)
    with pytest.raises(TargetError, match="reserve|uses itself"):
        bake([a], BakeSettings(1.0), gl_renderer, attribute="position")


# -- the command line ------------------------------------------------------------------------

def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "aov_addon", *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)


def _digest(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def test_cli_vertex_target(tmp_path):
    scene = ROOT / "sample_blends" / "boxes.blend"
    before = _digest(scene)
    out = tmp_path / "baked.blend"
    proc = run_cli("bake", scene, "--target", "vertex", "--objects", "Floor,BoxBase,BoxLarge",
                   "--delta", "1.0", "--falloff", "linear", "--domain", "CORNER", "--save", out)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    for key in ("seconds", "triangles", "pixels", "gl_renderer", "receivers"):
        assert key in report
    assert report["target"] == "vertex" and report["receivers"] >= 4 + 24 + 24   # + contact corners
    assert _digest(scene) == before and out.is_file()
    check = subprocess.run([sys.executable, "-c", f"""
import bpy, numpy as np
bpy.ops.wm.open_mainfile(filepath={str(out)!r})
a = bpy.data.objects['BoxBase'].data.color_attributes['AOV']
v = np.empty(len(a.data) * 4, np.float32); a.data.foreach_get('color', v)
print(a.domain, len(a.data), float(v.reshape(-1, 4)[:, 0].min()))
"""], capture_output=True, text=True, timeout=120)
    domain, count, low = check.stdout.strip().splitlines()[-1].split()
    assert domain == "CORNER" and int(count) == 24 and float(low) < 0.95
    # errors: one line, nothing written
    x = tmp_path / "x.blend"
    for args, needle in [(["--objects", "Floor", "--save", scene], "never overwritten"),
                         (["--objects", "Nope", "--save", x], "Nope"),
                         (["--objects", "Floor"], "--save"),
                         (["--save", x], "--objects"),
                         (["--objects", "Floor", "--save", x, "--out", tmp_path / "a.exr"], "--out")]:
        proc = run_cli("bake", scene, "--target", "vertex", "--delta", "1.0", *args)
        assert proc.returncode != 0 and needle in proc.stderr, proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.blend").exists() and _digest(scene) == before


# -- against Cycles AO bakes ---------------------------------------------------------------------

REFS = ROOT / "tests" / "references"
# RMSE (Cycles' noise removed) per (scene, falloff) of the defaults (union rule): the values measured
# by bench/bake_targets.py (README "Vertex and texture bakes") with ~20 % headroom; issue 3's targets
# are 0.02 (linear), 0.04 (step). Measured: boxes 0.0004 / 0.0011, room 0.0014 / 0.0019, bunny
# 0.0011 / 0.0022 (step / linear)
VERTEX_RMSE = {("boxes", "step"): 0.0008, ("boxes", "linear"): 0.0014,
               ("room", "step"): 0.0018, ("room", "linear"): 0.0024,
               ("bunny", "step"): 0.0015, ("bunny", "linear"): 0.0027}


@pytest.mark.parametrize("name,falloff", sorted(VERTEX_RMSE))
def test_vertex_bake_against_cycles(name, falloff, gl_renderer):
    import bake_scenes
    from aov_addon.core.metrics import error_stats
    from scenes import scene_available
    path = REFS / f"cycles_bake_{name}.npz"
    if not path.exists():
        pytest.skip(f"{path.name} not generated (tests/references/make_cycles_bake_refs.py)")
    if name == "bunny" and not scene_available("bunny"):
        pytest.skip("the bunny is not in ../shared/scenes")
    ref = np.load(path)
    meta = json.loads(str(ref["meta"]))
    info = bake_scenes.prepare(name)
    values, _ = bake_scenes.aov_vertex_values(info, BakeSettings(info.delta, falloff), gl_renderer.ctx)
    part = info.reference_slice(meta["vertex_counts"])
    a = ref[f"vertex_{falloff}_a"].astype(np.float64)[part]
    b = ref[f"vertex_{falloff}_b"].astype(np.float64)[part]
    assert len(values) == len(a)
    stats = error_stats(values, a, b, np.ones(len(a), bool))
    assert stats["rmse"] <= VERTEX_RMSE[(name, falloff)], stats
    assert abs(stats["bias"]) <= VERTEX_RMSE[(name, falloff)], stats
