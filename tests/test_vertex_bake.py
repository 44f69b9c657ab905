"""Vertex-colour bakes without Blender: receivers from plain arrays against the camera pass and the
numpy kernel (the Blender layer: test_vertex_bake_blender.py)."""
import numpy as np
import pytest

import claims

from aov_addon.core import camera as camera_model
from aov_addon.core.bake_targets import (ReceiverMesh, inset_corner_positions, vertex_bake_steps,
                                         vertex_receivers)
from aov_addon.core.gather import GatherRenderer, Occluders, gather_numpy
from aov_addon.core.settings import BakeSettings
from aov_addon.core.steps import drive
from aov_addon.core.tolerance import TOL
from geometry import boxes_camera, boxes_soup



@pytest.fixture(scope="module")
def gather(gl_renderer):
    return GatherRenderer(gl_renderer.ctx)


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
                                return_contact=True, receiver_face=rec.faces)
    if mode != "point":
        return rec.assemble(acc)
    corners = np.nonzero(contact[rec.sample_receiver] & ~rec.inset_done)[0]
    pos = inset_corner_positions(mesh, corners, TOL.corner_inset * settings.delta)
    values = gather_numpy(pos, mesh.corner_normals[corners], occ, settings,
                          receiver_object=np.full(len(corners), mesh.object_index),
                          receiver_face=mesh.corner_face_normals()[corners])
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
    results, stats = drive(vertex_bake_steps(gather, [mesh], occ, settings, "point"))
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
    limit_error = {"step": claims.limit("crease.step"), "linear": claims.limit("crease.linear")}[falloff]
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
        results, stats = drive(vertex_bake_steps(gather, [floor], occ, settings, mode, area_samples=2))
        want_corner, want_point = numpy_vertex_bake(floor, occ, settings, mode, area_samples=2)
        assert np.abs(results[0].point - want_point).max() <= TOL.gl_vs_numpy
        assert np.abs(results[0].corner - want_corner).max() <= TOL.gl_vs_numpy
        if mode == "point":   # the floor vertices on box0's and box1's footprint borders
            assert 0 < stats["contact_corners"] < len(floor.corner_vertex)
    # the floor vertex at the origin is under box0: its walls count from inside (linear: ~0.74)
    centre = np.argmin(np.linalg.norm(floor.vertex_positions, axis=1))
    assert results[0].point[centre] < 0.8


def card_meshes(delta, n=4, size=None, share=False):
    """A square card (n×n quads, size 2δ, tilted, 0.7δ above nothing) modelled with both sides:
    its faces and the same faces reversed (on the same vertices with ``share``, else on copies of
    them), flat-shaded. Returns (one mesh with both sides, the two sides as two meshes)."""
    size = 2.0 * delta if size is None else size
    xs = np.linspace(-size / 2, size / 2, n + 1)
    rot = np.array([[0.96, -0.16, 0.23], [0.2, 0.97, -0.13], [-0.2, 0.17, 0.965]])
    rot = np.linalg.qr(rot)[0]
    flat = np.array([(x, y, 0.0) for y in xs for x in xs])
    verts = flat @ rot.T + [0.3 * delta, -0.2 * delta, 0.7 * delta]
    quads = [(j * (n + 1) + i, j * (n + 1) + i + 1, (j + 1) * (n + 1) + i + 1, (j + 1) * (n + 1) + i)
             for j in range(n) for i in range(n)]
    offset = 0 if share else len(verts)
    back = [tuple(offset + v for v in reversed(q)) for q in quads]

    def mesh(name, faces, points, index):
        corner_vertex, normals, tris = [], [], []
        for f in faces:
            base = len(corner_vertex)
            p = points[list(f)]
            nrm = np.cross(p[1] - p[0], p[2] - p[0])
            corner_vertex += list(f)
            normals += [nrm / np.linalg.norm(nrm)] * 4
            tris += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
        return ReceiverMesh(name, points, corner_vertex, normals, tris, object_index=index)

    both_points = verts if share else np.concatenate([verts, verts])
    joined = mesh("card", quads + back, both_points, 0)
    front = mesh("front", quads, verts, 0)
    behind = mesh("back", [tuple(v - offset for v in f) for f in back], verts, 1)
    return joined, front, behind


def soup_of(meshes):
    from aov_addon.core.soup import TriangleSoup
    return TriangleSoup.concatenate([TriangleSoup.from_positions(m.triangle_positions(), two_sided=True,
                                                                 names=[m.name]) for m in meshes])


@pytest.mark.parametrize("share", [False, True])
def test_twin_faces_occlude_as_another_objects_face(gather, share):
    """A card modelled with both sides in one plane (its faces and the same faces reversed): as
    two objects each side lies on the other object's face and bakes to 0; as one mesh each side
    lies on a twin of its own (a face of its object facing against its own) and bakes to 0 too, as
    Cycles does not care how geometry is split into objects. GL against the float64 twin."""
    delta = 0.5
    settings = BakeSettings(delta, "step")
    joined, front, behind = card_meshes(delta, share=share)
    occ_joined = Occluders.from_soup(soup_of([joined]), settings)
    occ_split = Occluders.from_soup(soup_of([front, behind]), settings)
    (one,), _ = drive(vertex_bake_steps(gather, [joined], occ_joined, settings, "point"))
    two, _ = drive(vertex_bake_steps(gather, [front, behind], occ_split, settings, "point"))
    split = np.concatenate([r.corner for r in two])
    assert len(one.corner) == len(split) == 2 * 4 * 16
    assert np.abs(one.corner - split).max() <= 1e-6 and one.corner.max() == 0.0
    want, _ = numpy_vertex_bake(joined, occ_joined, settings)
    assert np.abs(one.corner - want).max() <= TOL.gl_vs_numpy


def test_twin_rule_needs_a_face_against_the_receivers_own(gather):
    """Only a face facing against the receiver's own face blocks it: a same-facing copy of the
    card (one object) leaves it open (1: nothing else within δ), as does a flat grid whose faces
    wind either way; a corner whose shading normal points behind its face (flipped custom
    normals) is still told by its face: blocked by the twin."""
    delta = 0.5
    settings = BakeSettings(delta, "step")
    joined, front, _ = card_meshes(delta)
    copy = ReceiverMesh("copies", np.concatenate([front.vertex_positions] * 2),
                        np.concatenate([front.corner_vertex, front.corner_vertex + len(front.vertex_positions)]),
                        np.concatenate([front.corner_normals] * 2),
                        np.concatenate([front.triangles, front.triangles + len(front.corner_vertex)]),
                        object_index=0)
    mixed = quad_mesh("mixed", n=4)
    mixed.object_index = 0
    flipped = np.arange(len(mixed.triangles)) % 3 == 0   # every third loop triangle wound the other way
    mixed.triangles[flipped] = mixed.triangles[flipped][:, [0, 2, 1]]
    for mesh in (copy, mixed):
        occ = Occluders.from_soup(soup_of([mesh]), settings)
        (res,), stats = drive(vertex_bake_steps(gather, [mesh], occ, settings, "point"))
        assert res.corner.min() == 1.0, mesh.name
        want, _ = numpy_vertex_bake(mesh, occ, settings)
        assert want.min() == 1.0
    reversed_normals = ReceiverMesh("card", joined.vertex_positions, joined.corner_vertex,
                                    -joined.corner_normals, joined.triangles, object_index=0)
    occ = Occluders.from_soup(soup_of([reversed_normals]), settings)
    (res,), _ = drive(vertex_bake_steps(gather, [reversed_normals], occ, settings, "point"))
    assert res.corner.max() == 0.0


def t_junction_mesh(delta, n=4):
    """One mesh (object 0), flat-shaded: a floor (z = 0, x and y in [−2δ, 2δ], facing +z) and a
    wall (x = 0, z up to 2δ, facing +x) standing on it along the floor's vertices at x = 0 without
    sharing them (the floor runs on under both sides: every floor vertex is flat)."""
    from aov_addon.core.soup import TriangleSoup
    s = np.linspace(-2 * delta, 2 * delta, 2 * n + 1)
    zs = np.linspace(0.0, 2 * delta, n + 1)
    verts = [(x, y, 0.0) for x in s for y in s]
    floor_id = {(i, j): i * len(s) + j for i in range(len(s)) for j in range(len(s))}
    wall_id = {}
    for k in range(n + 1):
        for j in range(len(s)):
            wall_id[(j, k)] = len(verts)
            verts.append((0.0, s[j], zs[k]))
    corner_vertex, normals, tris = [], [], []

    def quad(ids, nrm):
        base = len(corner_vertex)
        corner_vertex.extend(ids)
        normals.extend([nrm] * 4)
        tris.extend([(base, base + 1, base + 2), (base, base + 2, base + 3)])

    for i in range(len(s) - 1):
        for j in range(len(s) - 1):
            quad([floor_id[(i, j)], floor_id[(i + 1, j)], floor_id[(i + 1, j + 1)], floor_id[(i, j + 1)]], (0, 0, 1))
    for j in range(len(s) - 1):
        for k in range(n):
            quad([wall_id[(j, k)], wall_id[(j + 1, k)], wall_id[(j + 1, k + 1)], wall_id[(j, k + 1)]], (1, 0, 0))
    mesh = ReceiverMesh("tee", verts, corner_vertex, normals, tris, object_index=0)
    soup = TriangleSoup.from_positions(mesh.triangle_positions(), two_sided=True, names=["tee"])
    return mesh, soup


def test_t_junction_in_one_mesh_bakes_at_the_limit_inside_each_face(gather):
    """Where a wall of the same mesh stands on flat floor vertices without sharing them, the
    vertex receiver is in contact with the wall (a face of its own object crossing its tangent
    plane), and its corners are baked inside their faces, as at a welded crease: 0.5 on the floor
    on either side of the wall, in the wall's middle (at the vertex itself the wall is edge-on:
    1.0). GL against the float64 twin; the floor's corners away from the wall share one receiver."""
    delta = 0.5
    settings = BakeSettings(delta, "step")
    mesh, soup = t_junction_mesh(delta)
    occ = Occluders.from_soup(soup, settings)
    (res,), stats = drive(vertex_bake_steps(gather, [mesh], occ, settings, "point"))
    corner_ref, _ = numpy_vertex_bake(mesh, occ, settings)
    assert np.abs(res.corner - corner_ref).max() <= TOL.gather_vs_camera
    p = mesh.vertex_positions[mesh.corner_vertex]
    floor_corner = np.arange(len(p)) < 4 * 64
    base = floor_corner & (np.abs(p[:, 0]) < 1e-9) & (np.abs(p[:, 1]) < 1.01 * delta)
    assert base.sum() == 4 * 5 and np.abs(res.corner[base] - 0.5).max() < claims.limit("crease.step")
    far = floor_corner & (np.abs(p[:, 0]) > 1.5 * delta)
    assert res.corner[far].min() > 0.99 and stats["contact_corners"] < floor_corner.sum()
