"""core.shading_normals: Cycles' one normal per (split) vertex, on meshes small enough to check
by hand, and the invariant that corner normals which already agree per vertex come back as they
were. Cycles itself is the reference in tests/test_shading_normals_blender.py."""
import numpy as np

from aov_addon.core.shading_normals import cycles_corner_normals, split_edges

UP, SIDE, TILT = (0.0, 0.0, 1.0), (0.0, 1.0, 0.0), (0.0, 0.6, 0.8)


def mesh(faces, normals, sharp_edges=(), sharp_faces=(), tri_order=None):
    """The arrays of a mesh of triangles ``faces`` (vertex triples) with a normal per corner,
    edges numbered in order of appearance; sharp_edges: vertex pairs; tri_order: the loop
    triangles' order (default: the faces')."""
    edges, corner_edge = {}, []
    for face in faces:
        for k in range(3):
            key = frozenset((face[k], face[(k + 1) % 3]))
            corner_edge.append(edges.setdefault(key, len(edges)))
    sharp = np.zeros(len(edges), dtype=bool)
    for pair in sharp_edges:
        sharp[edges[frozenset(pair)]] = True
    flat = np.zeros(len(faces), dtype=bool)
    flat[list(sharp_faces)] = True
    size = np.full(len(faces), 3)
    corner_edge = np.array(corner_edge)
    order = range(len(faces)) if tri_order is None else tri_order
    return dict(corner_normals=np.array(normals, dtype=np.float32).reshape(-1, 3),
                corner_vert=np.array(faces).ravel(), corner_edge=corner_edge,
                face_start=np.arange(len(faces)) * 3, face_size=size,
                split=split_edges(sharp, flat, corner_edge, size),
                edge_verts=np.array([sorted(e) for e in edges]),
                tri_corners=np.array([[3 * f, 3 * f + 1, 3 * f + 2] for f in order]))


def test_fans_meeting_at_a_vertex_without_an_edge_take_the_last_corners_normal():
    # a floor triangle and a wall triangle that share vertex 0 only (a T-junction)
    arrays = mesh([(0, 1, 2), (0, 3, 4)], [UP] * 3 + [SIDE] * 3)
    out = cycles_corner_normals(**arrays)
    np.testing.assert_array_equal(out, np.array([SIDE, UP, UP, SIDE, SIDE, SIDE], dtype=np.float32))
    # the loop triangles the other way round: the floor is written last
    out = cycles_corner_normals(**mesh([(0, 1, 2), (0, 3, 4)], [UP] * 3 + [SIDE] * 3, tri_order=[1, 0]))
    np.testing.assert_array_equal(out[[0, 3]], np.array([UP, UP], dtype=np.float32))


def test_a_split_edge_at_the_vertex_splits_it_into_its_fans():
    # the same two triangles, with an edge of the floor at vertex 0 marked sharp: Cycles splits
    # vertex 0, and the fans (joined by no edge) keep their own normals
    arrays = mesh([(0, 1, 2), (0, 3, 4)], [UP] * 3 + [SIDE] * 3, sharp_edges=[(0, 1)])
    np.testing.assert_array_equal(cycles_corner_normals(**arrays), arrays["corner_normals"])


def test_custom_normals_that_differ_inside_one_smooth_fan_become_one():
    # four triangles around vertex 0 joined by their edges, each with its own normal at vertex 0
    faces = [(0, 1, 2), (0, 2, 3), (0, 3, 4), (0, 4, 1)]
    corner = [UP, TILT, SIDE, (1.0, 0.0, 0.0)]
    normals = [[corner[f], UP, UP] for f in range(4)]
    out = cycles_corner_normals(**mesh(faces, normals))
    np.testing.assert_array_equal(out[[0, 3, 6, 9]], np.tile(np.float32(corner[3]), (4, 1)))
    # a crease through the fan (edges 0-1 and 0-3 sharp): two fans, each its own last corner
    out = cycles_corner_normals(**mesh(faces, normals, sharp_edges=[(0, 1), (0, 3)]))
    np.testing.assert_array_equal(out[[0, 3, 6, 9]], np.array([corner[1], corner[1], corner[3], corner[3]],
                                                              dtype=np.float32))


def test_a_flat_face_keeps_its_own_normals():
    faces = [(0, 1, 2), (0, 2, 3)]
    normals = [[UP] * 3, [SIDE] * 3]
    out = cycles_corner_normals(**mesh(faces, normals, sharp_faces=[0]))
    np.testing.assert_array_equal(out, np.array(normals, dtype=np.float32).reshape(-1, 3))
    # without the flat face they share the edge 0-2 and its vertices take the last face's normal
    out = cycles_corner_normals(**mesh(faces, normals))
    np.testing.assert_array_equal(out[[0, 2]], np.array([SIDE, SIDE], dtype=np.float32))


def test_normals_that_agree_per_vertex_come_back_unchanged():
    # a 6 × 6 grid of quads as triangles with random sharp edges: where every corner of a vertex
    # has that vertex's normal, Cycles' one normal per vertex is the same one
    rng = np.random.default_rng(3)
    n = 7
    faces = []
    for i in range(n - 1):
        for j in range(n - 1):
            a, b, c, d = i * n + j, i * n + j + 1, (i + 1) * n + j + 1, (i + 1) * n + j
            faces += [(a, b, c), (a, c, d)]
    per_vertex = rng.normal(size=(n * n, 3))
    per_vertex /= np.linalg.norm(per_vertex, axis=1, keepdims=True)
    normals = per_vertex[np.array(faces).ravel()]
    pairs = [(f[k], f[(k + 1) % 3]) for f in faces for k in range(3)]
    sharp = [pairs[i] for i in rng.choice(len(pairs), 20, replace=False)]
    arrays = mesh(faces, normals, sharp_edges=sharp, tri_order=rng.permutation(len(faces)))
    np.testing.assert_array_equal(cycles_corner_normals(**arrays), arrays["corner_normals"])
