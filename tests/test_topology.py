"""Closed-surface detection on plain index arrays (no Blender)."""
import numpy as np

from aov_addon.core.topology import closed_faces, connected_components


def cube_faces(offset=0):
    """Quads of a cube over vertices offset..offset+7."""
    q = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    return [tuple(v + offset for v in f) for f in q]


def corner_arrays(faces):
    edges = {}
    face_of_corner, edge_of_corner = [], []
    for fi, f in enumerate(faces):
        for i in range(len(f)):
            key = tuple(sorted((f[i], f[(i + 1) % len(f)])))
            edge_of_corner.append(edges.setdefault(key, len(edges)))
            face_of_corner.append(fi)
    return np.array(face_of_corner), np.array(edge_of_corner), len(faces), len(edges)


def test_components_of_a_chain_and_islands():
    a = np.arange(0, 999)
    b = a + 1
    labels = connected_components(1000, a, b)
    assert (labels == 0).all()
    labels = connected_components(6, np.array([0, 2, 4]), np.array([1, 3, 5]))
    assert list(labels) == [0, 0, 2, 2, 4, 4]


def test_closed_cube_beside_an_open_plane():
    cube = cube_faces(0)
    plane = [(8, 9, 10, 11)]
    open_box = cube_faces(12)[:5]           # a box with its lid missing
    faces = cube + plane + open_box
    closed = closed_faces(*corner_arrays(faces))
    assert closed[:6].all()
    assert not closed[6]
    assert not closed[7:].any()


def test_weld_gives_equal_positions_one_id_and_different_ones_none():
    """A jittered grid's corners (the grid coordinates that collided under a product hash of the
    coordinates' words), repeated in random order, −0.0 as 0.0: one id per distinct position, and
    the same ids as numpy's exact unique."""
    from aov_addon.core.topology import corner_keys, weld
    rng = np.random.default_rng(4)
    g = np.linspace(-0.4, 0.4, 17)
    grid = np.stack(np.meshgrid(g, g, [0.0], indexing="ij"), axis=-1).reshape(-1, 3)
    grid[rng.random(len(grid)) < 0.3] += rng.uniform(-0.01, 0.01, 3)
    corners = grid[rng.integers(0, len(grid), 5000)]
    corners[corners == 0.0] = -0.0
    ids = weld(corners)
    _, exact = np.unique(corners + 0.0, axis=0, return_inverse=True)
    exact = exact.reshape(-1)
    assert ids.max() + 1 == exact.max() + 1 == len(np.unique(corners + 0.0, axis=0))
    # the same partition: each id one exact position and each exact position one id
    assert len(np.unique(np.stack([ids, exact], axis=1), axis=0)) == exact.max() + 1
    keys = corner_keys(np.unique(corners + 0.0, axis=0))
    assert len(np.unique(keys)) == len(keys)
