"""The scenes of the vertex and texture bake references, prepared identically for Cycles and for us.

``prepare(name)`` opens the scene and returns a ``BakeScene``: which objects receive the vertex
bake, which object the texture bake and through which UV map, δ, and the texture size. Receivers
with too few vertices to measure anything (a floor that is one quad) are replaced by a grid of the
same rectangle with a planar UV map ``UVMap`` (from explicit numbers, so it is the same every time).

    boxes  sample_blends/boxes.blend: the Floor as a 48×48 grid, BoxBase and BoxLarge (flat-shaded,
           8 vertices and 24 corners each); texture: the Floor, 128².
    room   sample_blends/room.blend: Floor 40×32, WallBack 40×20, TableTop; texture: the Floor, 128².
    bunny  tests/scenes.py load_bunny_on_floor(): the Bunny (smooth, ~35k vertices) and its Floor as
           a 48×48 grid; texture: the Floor, 128².

Imports bpy.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import bpy
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENES = ("boxes", "room", "bunny")


@dataclass
class BakeScene:
    name: str
    delta: float
    vertex_objects: list      # object names (the references hold their values in this order)
    texture_object: str
    uv: str
    size: int
    compared: list | None = None   # the vertex objects tests and the bench compare (None: all)

    def compared_objects(self) -> list:
        return list(self.compared or self.vertex_objects)

    def reference_slice(self, counts) -> np.ndarray:
        """(k,) indices into the references' per-vertex arrays of ``compared_objects``;
        ``counts``: the references' vertex count per vertex object."""
        starts = np.cumsum([0] + list(counts))
        return np.concatenate([np.arange(starts[i], starts[i + 1]) for i, n in enumerate(self.vertex_objects)
                               if n in self.compared_objects()])


def grid_from_quad(obj, nx: int, ny: int, uv_name: str = "UVMap"):
    """Replace a one-quad mesh by an nx × ny grid of the same rectangle, with a planar UV map
    covering [0, 1]² (u along the quad's first edge). Keeps the object, its transform and name."""
    me = obj.data
    co = np.array([v.co[:] for v in me.vertices], dtype=np.float64)
    if len(co) != 4 or len(me.polygons) != 1:
        raise ValueError(f"{obj.name!r} is not a single quad")
    a, b, c, d = co[list(me.polygons[0].vertices)]
    us = np.linspace(0.0, 1.0, nx + 1)
    vs = np.linspace(0.0, 1.0, ny + 1)
    verts = []
    for v in vs:
        for u in us:
            p = (1 - u) * (1 - v) * a + u * (1 - v) * b + u * v * c + (1 - u) * v * d
            verts.append(tuple(float(x) for x in p))
    faces = [(j * (nx + 1) + i, j * (nx + 1) + i + 1, (j + 1) * (nx + 1) + i + 1, (j + 1) * (nx + 1) + i)
             for j in range(ny) for i in range(nx)]
    grid = bpy.data.meshes.new(me.name + "_grid")
    grid.from_pydata(verts, [], faces)
    grid.update()
    layer = grid.uv_layers.new(name=uv_name)
    loops = np.empty(len(grid.loops), dtype=np.int32)
    grid.loops.foreach_get("vertex_index", loops)
    uv = np.stack(np.meshgrid(us, vs), axis=-1).reshape(-1, 2)[loops]
    layer.uv.foreach_set("vector", uv.astype(np.float32).ravel())
    obj.data = grid
    bpy.data.meshes.remove(me)
    return obj


def prepare(name: str) -> BakeScene:
    """Open and prepare scene ``name`` (resets Blender)."""
    if name in ("boxes", "room"):
        bpy.ops.wm.open_mainfile(filepath=str(ROOT / "sample_blends" / f"{name}.blend"), load_ui=False)
        scene = bpy.context.scene
        delta = float(scene["aov_delta"])
        if name == "boxes":
            grid_from_quad(bpy.data.objects["Floor"], 48, 48)
            out = BakeScene(name, delta, ["Floor", "BoxBase", "BoxLarge"], "Floor", "UVMap", 128)
        else:
            grid_from_quad(bpy.data.objects["Floor"], 40, 32)
            grid_from_quad(bpy.data.objects["WallBack"], 40, 20)
            out = BakeScene(name, delta, ["Floor", "WallBack", "TableTop"], "Floor", "UVMap", 128)
    elif name == "bunny":
        import scenes
        scene = scenes.load_bunny_on_floor()
        grid_from_quad(bpy.data.objects["Floor"], 48, 48)
        # the bunny itself (flat-shaded: 208k corners, ~6,800 triangles within δ of each) takes
        # ~15 minutes on llvmpipe; tests and the bench compare its floor's vertices
        out = BakeScene(name, float(scene["aov_delta"]), ["Bunny", "Floor"], "Floor", "UVMap", 128,
                        compared=["Floor"])
    else:
        raise ValueError(f"unknown scene {name!r}; known: {SCENES}")
    bpy.context.view_layer.update()
    return out


def corner_to_point(values: np.ndarray, corner_vertex: np.ndarray, vertices: int) -> np.ndarray:
    """(v,) mean over each vertex's corners of per-corner values (l,): what a POINT-domain colour
    attribute holds after a per-corner bake (Cycles averages the corners of a vertex); the
    add-on's own (its Cycles check uses it too)."""
    from aov_addon.blender.cycles_bake import corner_to_point as add_on
    return add_on(values, corner_vertex, vertices)


def aov_vertex_values(info: BakeScene, settings, ctx=None, mode: str = "point") -> tuple[np.ndarray, dict]:
    """Our per-vertex values of ``info.compared_objects()`` (concatenated, as the references'
    ``reference_slice``), stats."""
    from aov_addon.blender.extract import extract_soup
    from aov_addon.blender.vertex_bake import read_vertex_receivers
    from aov_addon.core.bake_targets import vertex_bake_steps
    from aov_addon.core.gather import GatherRenderer, Occluders
    from aov_addon.core.steps import drive

    depsgraph = bpy.context.evaluated_depsgraph_get()
    from aov_addon.blender.receivers import link_to_soup
    meshes = read_vertex_receivers(depsgraph, [bpy.data.objects[n] for n in info.compared_objects()])
    soup = extract_soup(depsgraph)
    link_to_soup(meshes, soup)
    occ = Occluders.from_soup(soup, settings)
    results, stats = drive(vertex_bake_steps(GatherRenderer(ctx), meshes, occ, settings, mode))
    return np.concatenate([r.point for r in results]).astype(np.float64), stats


def aov_texture_values(info: BakeScene, settings, ctx=None, supersample: int = 1, size=None):
    """Our (N, N) texture of ``info.texture_object`` (rows bottom to top), coverage, stats."""
    from aov_addon.blender.extract import extract_soup
    from aov_addon.blender.receivers import read_receiver
    from aov_addon.core.bake_targets import texture_bake_steps
    from aov_addon.core.gather import GatherRenderer, Occluders
    from aov_addon.core.steps import drive
    from aov_addon.core.uv_raster import UVRasterizer

    depsgraph = bpy.context.evaluated_depsgraph_get()
    from aov_addon.blender.receivers import link_to_soup
    mesh, _ = read_receiver(bpy.data.objects[info.texture_object], depsgraph, uv_name=info.uv)
    soup = extract_soup(depsgraph)
    link_to_soup([mesh], soup)
    occ = Occluders.from_soup(soup, settings)
    gather = GatherRenderer(ctx)
    result = drive(texture_bake_steps(gather, UVRasterizer(gather.ctx), mesh, occ, settings,
                                     size or info.size, supersample, margin=0))
    return result.accessibility.astype(np.float64), result.coverage, result.stats
