"""Evaluated depsgraph and camera → ``TriangleSoup`` and ``CameraParams``.

This is the only place that reads geometry out of Blender. Every mesh is read with ``foreach_get``
into preallocated numpy arrays, once per mesh datablock (instances share their data), and placed in
the world in float64: ``matrix_world`` is converted to a float64 array and applied to the float32
local coordinates, so a scene far from the origin keeps its precision.

What is extracted: every object instance of the evaluated depsgraph (modifiers applied, collection
and geometry-nodes instances expanded) that has faces, less the objects hidden from the render
(``hide_render`` of the original), those not visible in the view layer (non-instances; an instance
is visible when its instancer is) and those of excluded collections (they are not in the depsgraph).
Curves, surfaces, text and metaballs are evaluated by Blender into a mesh that the depsgraph lists as
an instance of the object itself; ``to_mesh()`` is used only where that mesh is missing.
"""
from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass

import bpy
import numpy as np

from ..core.alpha import AlphaImage, TriangleAlpha, fit_images
from ..core.errors import BakeError
from ..core.soup import OBJECT_FALLOFFS, CameraParams, TriangleSoup
from ..core.topology import closed_faces
from ..core.transform import normal_matrix
from .alpha_materials import corner_uvs, material_alpha
from .shading import shading_normals

__all__ = ["extract_soup", "camera_params", "object_settings", "as_rendered", "missing_libraries"]


def missing_libraries() -> list:
    """One warning per linked library file that is missing: what the scene links from it is an
    empty placeholder, so it is not baked (nor rendered)."""
    return [f"the linked library {lib.filepath!r} is missing: what the scene links from it is not baked"
            for lib in bpy.data.libraries if lib.is_missing]

# modifiers whose subdivision level has a render twin
_LEVELS = {"SUBSURF": ("levels", "render_levels"), "MULTIRES": ("levels", "render_levels")}


@contextmanager
def as_rendered(context):
    """The scene as a render evaluates it, for the duration of the block; yields its evaluated
    depsgraph. A bake must see what Cycles renders, and a script cannot ask Blender for a render
    depsgraph, so the viewport's settings are set to the render's and put back afterwards, however
    the block ends: each object's and collection's *Disable in Viewports* follows its *Disable in
    Renders*, the view layer's eye icons (objects, collections) are opened (a render ignores them),
    each modifier's viewport switch follows its render switch, and Subdivision and Multiresolution
    use their render levels. Excluded collections stay excluded, as in a render."""
    scene, view_layer = context.scene, context.view_layer
    undo = []

    def put(owner, attr, value):
        old = getattr(owner, attr)
        if old != value:
            undo.append(("attr", owner, attr, old))
            setattr(owner, attr, value)

    def layer_collections(lc):
        yield lc
        for child in lc.children:
            yield from layer_collections(child)

    try:
        for lc in layer_collections(view_layer.layer_collection):
            if not lc.exclude:
                put(lc, "hide_viewport", False)
                put(lc.collection, "hide_viewport", lc.collection.hide_render)
        in_layer = set(view_layer.objects)
        for obj in scene.objects:
            put(obj, "hide_viewport", obj.hide_render)
            if obj in in_layer and obj.hide_get(view_layer=view_layer):
                undo.append(("eye", obj, None, True))
                obj.hide_set(False, view_layer=view_layer)
            for mod in obj.modifiers:
                put(mod, "show_viewport", mod.show_render)
                if mod.type in _LEVELS:
                    viewport, render = _LEVELS[mod.type]
                    put(mod, viewport, getattr(mod, render))
        view_layer.update()
        yield context.evaluated_depsgraph_get()
    finally:
        for kind, owner, attr, old in reversed(undo):
            if kind == "eye":
                owner.hide_set(True, view_layer=view_layer)
            else:
                setattr(owner, attr, old)
        if undo:
            view_layer.update()

# Blender fills unused persistent-id levels of an instance with INT_MAX.
_NO_ID = 2**31 - 1
# Object types that Blender evaluates into a mesh without being meshes.
_GEOMETRY_TYPES = {"CURVE", "FONT", "SURFACE", "META"}
_SIDEDNESS = {"AUTO", "ONE", "TWO"}


@dataclass
class _MeshData:
    """One mesh datablock's triangles, in its local space."""

    co: np.ndarray            # (v, 3) float32 vertex positions
    tri_verts: np.ndarray     # (t, 3) int32 vertex indices
    tri_normals: np.ndarray   # (t, 3, 3) float32 corner normals
    material: np.ndarray      # (t,) int32
    closed: np.ndarray        # (t,) bool: the triangle's connected surface is closed
    uvs: dict | None = None   # UV map name (None: the active-render one) -> (t, 3, 2) float32


@dataclass
class _Placement:
    matrix: list              # the world matrix's 16 numbers, row by row
    object_index: int
    two_sided: bool | None    # None: AUTO (decided by the mesh's closedness)
    casts: bool
    receives: bool
    scale: float = 1.0        # its distance scale as an occluder (object_distance_scale)
    falloff: int = 0          # its falloff as an occluder (object_falloff: soup.OBJECT_FALLOFFS)
    alphas: tuple = ()        # per material slot: its MaterialAlpha or None (opaque)


def _read_mesh(mesh, uv_maps=()) -> _MeshData | None:
    """Read a mesh's triangles with ``foreach_get``; None when it has no faces. uv_maps: the UV
    maps (names, None for the active-render one) its alpha-masked materials look up."""
    nt = len(mesh.loop_triangles)
    if nt == 0:
        return None
    nv, nl, ne = len(mesh.vertices), len(mesh.loops), len(mesh.edges)
    co = np.empty(nv * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    tri_verts = np.empty(nt * 3, dtype=np.int32)
    mesh.loop_triangles.foreach_get("vertices", tri_verts)
    tri_loops = np.empty(nt * 3, dtype=np.int32)
    mesh.loop_triangles.foreach_get("loops", tri_loops)
    material = np.empty(nt, dtype=np.int32)
    mesh.loop_triangles.foreach_get("material_index", material)
    edge_index = np.empty(nl, dtype=np.int32)
    mesh.loops.foreach_get("edge_index", edge_index)
    corner_normals = shading_normals(mesh, edge_index, tri_loops)
    npoly = len(mesh.polygons)
    loop_total = np.empty(npoly, dtype=np.int32)
    mesh.polygons.foreach_get("loop_total", loop_total)
    tri_polygon = np.empty(nt, dtype=np.int32)
    mesh.loop_triangles.foreach_get("polygon_index", tri_polygon)
    # Loose edges (no face) make no surface and no hole: they do not open a mesh. Polygons' loops
    # are stored contiguously in polygon order, so the polygon of each loop is a repeat.
    face_of_loop = np.repeat(np.arange(npoly), loop_total)
    closed = closed_faces(face_of_loop, edge_index, npoly, ne)[tri_polygon]
    return _MeshData(
        co=co.reshape(nv, 3),
        tri_verts=tri_verts.reshape(nt, 3),
        tri_normals=corner_normals[tri_loops.reshape(nt, 3)],
        material=material,
        closed=closed,
        uvs={name: corner_uvs(mesh, tri_loops.reshape(nt, 3), name) for name in uv_maps} or None,
    )


def _prop(props, name):
    return getattr(props, name) if props is not None and hasattr(props, name) else None


def object_settings(obj) -> tuple[bool | None, bool, bool]:
    """(two_sided, casts, receives) of an original object; two_sided None means AUTO.

    Read from the ``aov`` property group when the add-on registered it, else from the custom
    properties ``aov_sidedness`` ('AUTO', 'ONE', 'TWO'), ``aov_casts`` and ``aov_receives``.
    """
    props = getattr(obj, "aov", None)
    side = _prop(props, "sidedness")
    if side is None:
        side = obj.get("aov_sidedness", "AUTO")
    side = str(side).upper()
    if side not in _SIDEDNESS:
        raise BakeError(f"object {obj.name!r}: aov_sidedness is {side!r}; it must be one of "
                         f"{sorted(_SIDEDNESS)}")
    casts = _prop(props, "casts")
    receives = _prop(props, "receives")
    casts = bool(obj.get("aov_casts", True)) if casts is None else bool(casts)
    receives = bool(obj.get("aov_receives", True)) if receives is None else bool(receives)
    two_sided = None if side == "AUTO" else side == "TWO"
    return two_sided, casts, receives


def object_distance_scale(obj) -> float:
    """An original object's distance scale as an occluder (it occludes within δ times it): the
    ``aov`` group's *Distance Scale*, else the custom property ``aov_distance_scale`` (1 without)."""
    value = _prop(getattr(obj, "aov", None), "distance_scale")
    if value is None:
        value = obj.get("aov_distance_scale", 1.0)
    try:
        scale = float(value)
    except (TypeError, ValueError):
        scale = float("nan")
    if not (np.isfinite(scale) and scale > 0.0):
        raise BakeError(f"object {obj.name!r}: aov_distance_scale is {value!r}; it must be a number > 0 "
                         "(1: the scene's Distance δ)")
    return scale


def object_falloff(obj) -> int:
    """An original object's falloff as an occluder, a code of ``soup.OBJECT_FALLOFFS`` (0: the
    bake's): the ``aov`` group's *Falloff*, else the custom property ``aov_falloff`` ('SCENE',
    'LINEAR' or 'STEP')."""
    value = _prop(getattr(obj, "aov", None), "falloff")
    if value is None:
        value = obj.get("aov_falloff", "SCENE")
    name = str(value).lower()
    if name not in OBJECT_FALLOFFS:
        raise BakeError(f"object {obj.name!r}: aov_falloff is {value!r}; it must be one of SCENE, LINEAR, STEP")
    return OBJECT_FALLOFFS.index(name)


def _place(data: _MeshData, placements: list[_Placement]):
    """World triangles of every placement of one mesh: positions, normals, flags (batched)."""
    k = len(placements)
    m = np.array([p.matrix for p in placements], dtype=np.float64).reshape(k, 4, 4)
    a = m[:, :3, :3]
    t = m[:, :3, 3]
    verts = np.einsum("kij,vj->kvi", a, data.co.astype(np.float64)) + t[:, None, :]
    positions = verts[:, data.tri_verts]                          # (k, t, 3, 3)
    normals_by, det = normal_matrix(a)      # core/transform.py: the cofactor matrix, no inverse
    normals = np.einsum("kij,tcj->ktci", normals_by, data.tri_normals.astype(np.float64))
    length = np.linalg.norm(normals, axis=-1, keepdims=True)
    normals = np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)
    # A mirroring matrix flips the winding: swap two corners so the right-hand-rule face normal
    # agrees with the (correctly transformed) corner normals again.
    mirrored = det < 0
    if mirrored.any():
        positions[mirrored] = positions[mirrored][:, :, [0, 2, 1]]
        normals[mirrored] = normals[mirrored][:, :, [0, 2, 1]]
    nt = len(data.tri_verts)
    alpha = _placed_alpha(data, placements)
    per = lambda values, dtype: np.repeat(np.asarray(values, dtype=dtype), nt)  # noqa: E731
    two_sided = np.concatenate([~data.closed if p.two_sided is None else np.full(nt, p.two_sided)
                                for p in placements])
    return (
        positions.reshape(k * nt, 3, 3),
        normals.astype(np.float32).reshape(k * nt, 3, 3),
        per([p.object_index for p in placements], np.int32),
        np.tile(data.material, k),
        two_sided,
        per([p.casts for p in placements], bool),
        per([p.receives for p in placements], bool),
        alpha,
    )


def _placed_alpha(data: _MeshData, placements: list[_Placement]) -> TriangleAlpha | None:
    """The alpha of every placement's triangles (their material slots' ``MaterialAlpha``, the
    mesh's UVs of each one's map), or None where every one is opaque."""
    if not any(any(a is not None for a in p.alphas) for p in placements):
        return None
    nt = len(data.tri_verts)
    parts, images, index = [], [], {}
    for p in placements:
        part = TriangleAlpha.opaque(nt)
        slot = np.clip(data.material, 0, max(len(p.alphas) - 1, 0))
        for i, a in enumerate(p.alphas):
            uv = None if a is None or data.uvs is None else data.uvs.get(a.uv_map)
            rows = slot == i
            if a is None or uv is None or not rows.any():
                continue
            if a.image is not None:
                key = (a.image_name, a.nearest, a.extension)
                if key not in index:
                    index[key] = len(images)
                    images.append(AlphaImage(a.image, a.nearest, a.extension))
                part.image[rows] = index[key]
            part.uv[rows] = uv[rows]
            part.factor[rows] = a.factor
            part.clip[rows] = a.clip
        parts.append((part, nt))
    out = TriangleAlpha.concatenate(parts)   # the parts' image indices are already the shared ones
    out.images = fit_images(images)
    return out


def extract_soup(depsgraph, *, object_filter=None) -> TriangleSoup:
    """Every visible triangle of the evaluated ``depsgraph``, in world space.

    object_filter : optional callable(original_object) -> bool; False leaves the object out (for
    an instance, the object is the instanced one).
    ``object_names`` has one entry per object instance: an object's name, or
    ``"Name[instance K of Instancer]"`` for the K-th instance (0-based) an instancer made.
    """
    reader = _SoupReader(depsgraph, object_filter)
    for inst in depsgraph.object_instances:
        reader.visit(inst)
    reader.read_pending()
    return reader.soup()


class _SoupReader:
    """One pass over a depsgraph's object instances: each mesh read once, its placements grouped."""

    def __init__(self, depsgraph, object_filter):
        self.depsgraph, self.object_filter = depsgraph, object_filter
        self.view_layer = depsgraph.view_layer
        self.meshes: dict = {}      # cache key -> _MeshData | None
        self.groups: dict = {}      # cache key -> [_Placement]
        self.names: list = []       # per entry: (name, instancer pointer, instancer name) or None
        self.covered: set = set()   # (object, instancer) pairs whose evaluated mesh was listed
        self.pending: list = []     # non-mesh entries that may need to_mesh()
        self.visible: dict = {}     # (original pointer, check view layer) -> bool
        self.settings: dict = {}    # original pointer -> object_settings()
        self.alphas: dict = {}      # material pointer -> MaterialAlpha or None
        self.warnings: list = []    # sentences about materials whose alpha is not modelled

    def is_visible(self, orig, check_view_layer: bool) -> bool:
        key = (orig.as_pointer(), check_view_layer)
        if key not in self.visible:
            ok = not orig.hide_render
            if ok and check_view_layer:
                ok = bool(orig.visible_get(view_layer=self.view_layer))
            self.visible[key] = ok
        return self.visible[key]

    def _entry(self, inst):
        """(original object, instancer or None, whether it is its own geometry, pair) of a
        visible instance the filter keeps; None otherwise."""
        orig = inst.object.original
        if inst.is_instance:
            parent = inst.parent.original
            if not self.is_visible(parent, True) or not self.is_visible(orig, False):
                return None
            # Curves, text... list their evaluated mesh as an instance of themselves.
            self_geometry = (parent.as_pointer() == orig.as_pointer()
                             and parent.type != "MESH" and inst.persistent_id[1] == _NO_ID)
            pair = (orig.as_pointer(), None if self_geometry else parent.as_pointer())
        else:
            if not inst.show_self or not self.is_visible(orig, True):
                return None
            parent, self_geometry = None, False
            pair = (orig.as_pointer(), None)
        if self.object_filter is not None and not self.object_filter(orig):
            return None
        return orig, parent, self_geometry, pair

    def material_alphas(self, obj) -> tuple:
        """Per material slot of ``obj``: its MaterialAlpha (None: opaque), each material read once;
        () where every one is opaque. A graph not understood adds its warning once."""
        out = []
        for slot in obj.material_slots:
            mat = slot.material
            if mat is None:
                out.append(None)
                continue
            if mat.as_pointer() not in self.alphas:
                a = material_alpha(mat)
                if a is not None and a.warning:
                    self.warnings.append(a.warning)
                self.alphas[mat.as_pointer()] = None if a is None or a.warning else a
            out.append(self.alphas[mat.as_pointer()])
        return tuple(out) if any(a is not None for a in out) else ()

    def _mesh_key(self, inst, orig, is_mesh: bool, pair, uv_maps=frozenset()):
        obj, data = inst.object, inst.object.data
        if is_mesh:
            key = ("mesh", data.as_pointer(), tuple(sorted(uv_maps, key=str)))
            if key not in self.meshes:
                self.meshes[key] = _read_mesh(data, uv_maps)
            self.covered.add(pair)
        elif inst.is_instance:
            # An instance's object only lives during this step of the iteration: read it now,
            # and drop it below if Blender listed its evaluated mesh as well.
            key = ("to_mesh", orig.as_pointer(), data.as_pointer() if data else 0)
            if key not in self.meshes:
                self.meshes[key] = _read_mesh(obj.to_mesh(), uv_maps)
                obj.to_mesh_clear()
        else:
            key = ("to_mesh", orig.as_pointer(), 0)
        return key

    def visit(self, inst) -> None:
        is_mesh = isinstance(inst.object.data, bpy.types.Mesh)
        if not is_mesh and inst.object.type not in _GEOMETRY_TYPES:
            return
        entry = self._entry(inst)
        if entry is None:
            return
        orig, parent, self_geometry, pair = entry
        alphas = self.material_alphas(inst.object)
        key = self._mesh_key(inst, orig, is_mesh, pair, {a.uv_map for a in alphas if a is not None})
        if self.meshes.get(key, True) is None:
            return
        name = (orig.name, None, None) if parent is None or self_geometry else \
            (orig.name, parent.as_pointer(), parent.name)
        if orig.as_pointer() not in self.settings:
            self.settings[orig.as_pointer()] = (*object_settings(orig), object_distance_scale(orig),
                                                object_falloff(orig))
        mw = inst.matrix_world  # float32; unpacked flat (np.array(Matrix) is ten times slower)
        placement = _Placement([*mw[0], *mw[1], *mw[2], *mw[3]], len(self.names),
                               *self.settings[orig.as_pointer()], alphas)
        self.names.append(name)
        if is_mesh:
            self.groups.setdefault(key, []).append(placement)
        else:
            self.pending.append((pair, key, placement, None if inst.is_instance else orig))

    def read_pending(self) -> None:
        """Non-mesh objects: dropped where the depsgraph listed their evaluated mesh, else read."""
        for pair, key, placement, original in self.pending:
            if pair in self.covered:
                self.names[placement.object_index] = None      # its mesh came through the depsgraph
                continue
            if key not in self.meshes:                         # a non-instance: evaluate it now
                evaluated = original.evaluated_get(self.depsgraph)
                self.meshes[key] = _read_mesh(evaluated.to_mesh(), {a.uv_map for a in placement.alphas if a})
                evaluated.to_mesh_clear()
            if self.meshes[key] is None:
                self.names[placement.object_index] = None
                continue
            self.groups.setdefault(key, []).append(placement)

    def soup(self) -> TriangleSoup:
        chunks = [_place(self.meshes[key], placements) for key, placements in self.groups.items()]
        if not chunks:
            return TriangleSoup.empty()
        alphas = [(chunk[7], len(chunk[0])) for chunk in chunks]
        fields = [np.concatenate(parts) for parts in zip(*[chunk[:7] for chunk in chunks])]
        # Renumber the objects without the dropped entries and keep the depsgraph's order.
        keep = [i for i, n in enumerate(self.names) if n is not None]
        instance_count: dict = {}       # instancer pointer -> instances so far
        final_names = []
        for i in keep:
            name, parent_pointer, parent_name = self.names[i]
            if parent_pointer is not None:
                k = instance_count.get(parent_pointer, 0)
                instance_count[parent_pointer] = k + 1
                name = f"{name}[instance {k} of {parent_name}]"
            final_names.append(name)
        renumber = np.full(len(self.names), -1, dtype=np.int32)
        renumber[keep] = np.arange(len(keep), dtype=np.int32)
        fields[2] = renumber[fields[2]]
        order = np.argsort(fields[2], kind="stable")
        positions, normals, object_index, material, two_sided, casts, receives = [f[order] for f in fields]
        alpha = None
        if any(a is not None for a, _ in alphas):
            alpha = TriangleAlpha.concatenate(alphas).take(order).with_seeds(np.arange(len(order)))
        scales, falloffs = np.ones(len(self.names)), np.zeros(len(self.names), np.int8)
        for placements in self.groups.values():
            for p in placements:
                scales[p.object_index], falloffs[p.object_index] = p.scale, p.falloff
        return TriangleSoup(positions, normals, object_index, material, two_sided, casts, receives,
                            final_names, object_scales=scales[keep], object_falloffs=falloffs[keep],
                            alpha=alpha, warnings=list(self.warnings))


def camera_params(scene, camera_object=None) -> CameraParams:
    """The camera of ``scene`` (or ``camera_object``) and the scene's render size, as numbers."""
    cam_obj = scene.camera if camera_object is None else camera_object
    if cam_obj is None:
        raise BakeError(f"the scene {scene.name!r} has no camera; add one and make it the "
                         "active camera (Scene properties > Camera), or name one with --camera")
    if cam_obj.type != "CAMERA":
        kind = cam_obj.type.lower()
        raise BakeError(f"{cam_obj.name!r} is {'an' if kind[0] in 'aeiou' else 'a'} {kind} object, not a "
                         "camera; name a camera with --camera")
    matrix = np.array(cam_obj.matrix_world, dtype=np.float64)
    if not np.isfinite(matrix).all() or (np.linalg.norm(matrix[:3, :3], axis=0) < 1e-12).any():
        raise BakeError(f"camera {cam_obj.name!r} has a zero or non-finite scale or location; give it a "
                         "non-zero scale (its view does not depend on it)")
    cam = cam_obj.data
    if cam.type not in ("PERSP", "ORTHO"):
        raise BakeError(f"camera {cam_obj.name!r} is {cam.type}; only perspective and "
                         "orthographic cameras are supported.")
    render = scene.render
    # Blender's BKE_render_resolution: integer arithmetic, rounding down.
    width = render.resolution_x * render.resolution_percentage // 100
    height = render.resolution_y * render.resolution_percentage // 100
    matrix = np.array(cam_obj.matrix_world, dtype=np.float64)
    for i in range(3):  # the view ignores the camera's scale (Blender normalizes the axes)
        length = np.linalg.norm(matrix[:3, i])
        if length > 0:
            matrix[:3, i] /= length
    return CameraParams(
        world_from_camera=matrix,
        projection=cam.type,
        lens=float(cam.lens),
        sensor_width=float(cam.sensor_width),
        sensor_height=float(cam.sensor_height),
        sensor_fit=cam.sensor_fit,
        shift_x=float(cam.shift_x),
        shift_y=float(cam.shift_y),
        ortho_scale=float(cam.ortho_scale),
        clip_start=float(cam.clip_start),
        clip_end=float(cam.clip_end),
        width=int(width),
        height=int(height),
        pixel_aspect_x=float(render.pixel_aspect_x),
        pixel_aspect_y=float(render.pixel_aspect_y),
    )
