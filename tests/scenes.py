"""The real test scenes of ``../shared/scenes``, loaded into Blender for tests and benchmarks.

The meshes are read where they lie (``/work/shared/scenes`` beside the repository); they are never
copied into the repository (their licences do not allow it, see each folder's PROVENANCE.txt).
``scene_available`` needs no Blender, so it can drive the ``needs_scene`` mark; the loaders import
bpy. Every loader resets Blender to an empty scene, so call it before anything else of a test.

    from scenes import load_sibenik, needs_scene
    @needs_scene("sibenik")
    def test_something():
        scene = load_sibenik()
"""
from __future__ import annotations

from pathlib import Path

SCENES = Path(__file__).resolve().parents[2] / "shared" / "scenes"

# short names for the files the loaders read
FILES = {
    "sibenik": "sibenik/sibenik.obj",
    "bunny": "classics/stanford-bunny.obj",
    "teapot": "classics/teapot.obj",
    "suzanne": "classics/suzanne.obj",
    "cornell": "classics/cornell.obj",
    "tudorhouse": "classics/tudorhouse.obj",
    "sponza_ivy": "intel_sponza/ivy/sponza_ivy.gltf",
    "sponza_curtains": "intel_sponza/curtains/sponza_curtains.gltf",
}

# Sibenik: the central nave runs along -x towards the altar; its column rows stand at y = ±4
# (8 m between their axes), the outer walls at y ≈ -8.5 and +8, the floor at z = 0.
SIBENIK_CAMERA = dict(location=(25.0, 0.0, 4.0), target=(-10.0, 0.0, 6.0), lens=18.0)
SIBENIK_DELTA = 0.4  # 1/20 of the 8 m nave
# The bunny is scaled ×10 (about 1.55 m long, 1.54 m tall) and stands on the floor at z = 0.
BUNNY_SCALE = 10.0
BUNNY_DELTA = 0.25
BUNNY_CAMERA = dict(location=(2.75, -5.5, 2.25), target=(0.0, 0.0, 0.6875), lens=50.0)
# Sponza curtains (glTF, Y up, imported Z up): two rows of hanging cloth along y ≈ ±3.5 m,
# 16 m long, rods at z ≈ 4 m. Seen along the y < 0 row from its +x end, with the floor.
CURTAINS_CAMERA = dict(location=(6.0, -9.0, 3.0), target=(-1.0, -2.5, 2.0), lens=24.0)
CURTAINS_DELTA = 0.3


def scene_path(name: str) -> Path:
    """The file of a short name (see FILES) or of a path relative to the scenes folder."""
    return SCENES / FILES.get(name, name)


def scene_available(name: str) -> bool:
    """True when the scene's file (a short name of FILES, or a relative path) is present."""
    return scene_path(name).is_file()


def needs_scene(name: str):
    """A mark for a test that needs the scene ``name``: conftest.py skips it where the scene is
    missing, and fails it under AOV_STRICT=1 (tests/needs.py)."""
    import pytest

    return pytest.mark.needs_scene(name)


def _reset():
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    return bpy.context.scene


IMPORT_TRIES = 5


def mesh_digest(objects) -> str:
    """A digest of the objects' meshes (in import order): vertex positions, loop starts and corner
    vertices."""
    import hashlib

    import numpy as np

    h = hashlib.sha1()
    for ob in objects:
        me = ob.data
        if me is None or not hasattr(me, "loops"):
            continue
        for collection, attr, count in ((me.vertices, "co", 3 * len(me.vertices)),
                                        (me.polygons, "loop_start", len(me.polygons)),
                                        (me.loops, "vertex_index", len(me.loops))):
            values = np.empty(count, dtype=np.float32 if attr == "co" else np.int32)
            collection.foreach_get(attr, values)
            h.update(values.tobytes())
    return h.hexdigest()


def _remove(objects) -> None:
    """Remove the objects with their meshes and the materials only they used."""
    import bpy

    for ob in objects:
        mesh = ob.data
        materials = [m for m in getattr(mesh, "materials", []) if m is not None]
        bpy.data.objects.remove(ob)
        if mesh is not None and mesh.users == 0:
            bpy.data.meshes.remove(mesh)
        for material in materials:
            if material.users == 0:
                bpy.data.materials.remove(material)


def _import_obj(name: str):
    """Import a Y-up OBJ with Z up in Blender; returns the new objects. Blender 4.5's OBJ importer
    now and then (3 of 40 imports of Sibenik here) shifts a run of faces' corners by one triangle
    (26,493 corners: one face lost, another doubled), so a scene compared with references made in
    another process is imported until two imports agree, and that one is kept."""
    import bpy

    path = scene_path(name)
    if not path.is_file():
        raise FileNotFoundError(f"{path} is not there: the shared scenes are expected in {SCENES}")
    imports = []
    for _ in range(IMPORT_TRIES):
        before = set(bpy.data.objects)
        bpy.ops.wm.obj_import(filepath=str(path), forward_axis="NEGATIVE_Z", up_axis="Y")
        new = [o for o in bpy.data.objects if o not in before]
        digest = mesh_digest(new)
        agreed = next((objs for d, objs in imports if d == digest), None)
        imports.append((digest, new))
        if agreed is not None:
            break
    else:
        raise RuntimeError(f"{path.name}: no two of {IMPORT_TRIES} imports agree")
    names = [(ob.name, ob.data.name if ob.data is not None else None) for ob in imports[0][1]]
    for _, objs in imports:
        if objs is not agreed:
            _remove(objs)
    for ob, (name, data_name) in zip(agreed, names):   # the names the first import gave
        ob.name = name
        if data_name is not None:
            ob.data.name = data_name
    return agreed


def _setup(scene, width, height, delta, camera, clip=(0.05, 500.0)):
    import bpy
    from mathutils import Vector

    scene.render.resolution_x, scene.render.resolution_y = int(width), int(height)
    scene.render.resolution_percentage = 100
    scene.render.pixel_aspect_x = scene.render.pixel_aspect_y = 1.0
    data = bpy.data.cameras.new("Camera")
    data.lens = camera["lens"]
    data.sensor_fit = "AUTO"
    data.clip_start, data.clip_end = clip
    cam = bpy.data.objects.new("Camera", data)
    cam.location = camera["location"]
    direction = Vector(camera["target"]) - Vector(camera["location"])
    cam.rotation_euler = direction.to_track_quat("-Z", "Y").to_euler()
    scene.collection.objects.link(cam)
    scene.camera = cam
    world = bpy.data.worlds.new("World")
    world.light_settings.distance = delta
    scene.world = world
    scene["aov_delta"] = float(delta)
    bpy.context.view_layer.update()
    return scene


def load_sibenik(width: int = 320, height: int = 180):
    """The Sibenik cathedral (one object, 76,505 triangles after Blender drops the zero-area ones),
    seen from the entrance end of the nave towards the altar: columns, floor and arches.
    ``aov_delta`` = SIBENIK_DELTA (0.4 m). Returns the scene."""
    scene = _reset()
    _import_obj("sibenik")
    return _setup(scene, width, height, SIBENIK_DELTA, SIBENIK_CAMERA, clip=(0.05, 200.0))


def load_bunny_on_floor(width: int = 320, height: int = 180):
    """The Stanford bunny (69,451 triangles, open at its base), scaled ×10 and standing on an open
    6×6 m floor quad, seen from the front-right and a little above. ``aov_delta`` = BUNNY_DELTA
    (0.25 m). Returns the scene."""
    import bpy
    import numpy as np

    scene = _reset()
    (bunny,) = _import_obj("bunny")
    bunny.name = "Bunny"
    bunny.scale = (BUNNY_SCALE,) * 3
    bpy.context.view_layer.update()
    # put it on the floor, centred: from the world bounding box of its vertices
    me = bunny.data
    co = np.empty(len(me.vertices) * 3, dtype=np.float32)
    me.vertices.foreach_get("co", co)
    m = np.array(bunny.matrix_world, dtype=np.float64)
    world = co.reshape(-1, 3).astype(np.float64) @ m[:3, :3].T + m[:3, 3]
    lo, hi = world.min(axis=0), world.max(axis=0)
    shift = np.array([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]])
    bunny.location = tuple(np.array(bunny.location) + shift)
    floor = bpy.data.meshes.new("Floor")
    floor.from_pydata([(-3.0, -3.0, 0.0), (3.0, -3.0, 0.0), (3.0, 3.0, 0.0), (-3.0, 3.0, 0.0)],
                      [], [(0, 1, 2, 3)])
    floor.update()
    scene.collection.objects.link(bpy.data.objects.new("Floor", floor))
    return _setup(scene, width, height, BUNNY_DELTA, BUNNY_CAMERA, clip=(0.05, 100.0))


def load_sponza_curtains(width: int = 320, height: int = 180):
    """The Intel Sponza curtains (glTF: rods, hanging and draped cloth; 55,090 triangles in three
    objects, most of it open cloth, so two-sided) on an open 20×12 m floor quad laid at the lowest
    point of the cloth, seen along one row of curtains. The missing textures only make the importer
    warn (geometry is complete). ``aov_delta`` = CURTAINS_DELTA (0.3 m). Returns the scene."""
    import bpy
    import numpy as np

    scene = _reset()
    path = scene_path("sponza_curtains")
    if not path.is_file():
        raise FileNotFoundError(f"{path} is not there: the shared scenes are expected in {SCENES}")
    before = set(bpy.data.objects)
    bpy.ops.import_scene.gltf(filepath=str(path))
    bpy.context.view_layer.update()
    low = np.inf
    for obj in (o for o in bpy.data.objects if o not in before and o.type == "MESH"):
        me = obj.data
        co = np.empty(len(me.vertices) * 3, dtype=np.float32)
        me.vertices.foreach_get("co", co)
        m = np.array(obj.matrix_world, dtype=np.float64)
        low = min(low, float((co.reshape(-1, 3).astype(np.float64) @ m[:3, :3].T + m[:3, 3])[:, 2].min()))
    floor = bpy.data.meshes.new("Floor")
    floor.from_pydata([(-10.0, -6.0, low), (10.0, -6.0, low), (10.0, 6.0, low), (-10.0, 6.0, low)],
                      [], [(0, 1, 2, 3)])
    floor.update()
    scene.collection.objects.link(bpy.data.objects.new("Floor", floor))
    return _setup(scene, width, height, CURTAINS_DELTA, CURTAINS_CAMERA, clip=(0.05, 100.0))


# Scenes no setting was tuned on (bench/untuned.py): δ about a sixth of the subject's height, a
# floor at its lowest point (four times its extent) unless it is a room, the camera framing it
# from the front-right and above (a room: from inside, near one wall).
UNTUNED = {
    "teapot": dict(delta=0.5, floor=True),
    "suzanne": dict(delta=0.3, floor=True),
    "tudorhouse": dict(delta=150.0, floor=True),
    "cornell": dict(delta=2.0, floor=False,
                    camera=dict(location=(0.0, -4.8, 5.0), target=(0.0, 5.0, 4.0), lens=14.0)),
    "sponza_ivy": dict(delta=0.3, floor=True),
}


def _world_corners(objects):
    """(k, 3) float64: the world positions of the mesh objects' vertices."""
    import numpy as np

    out = []
    for obj in (o for o in objects if o.type == "MESH"):
        co = np.empty(len(obj.data.vertices) * 3, dtype=np.float32)
        obj.data.vertices.foreach_get("co", co)
        m = np.array(obj.matrix_world, dtype=np.float64)
        out.append(co.reshape(-1, 3).astype(np.float64) @ m[:3, :3].T + m[:3, 3])
    return np.concatenate(out)


def load_untuned(name: str, width: int = 320, height: int = 180):
    """One of UNTUNED's scenes as it comes (OBJ Y-up imported Z-up; glTF as Blender imports it)
    with its floor and camera; ``aov_delta`` = its δ. Returns the scene."""
    import bpy
    import numpy as np

    spec = UNTUNED[name]
    scene = _reset()
    if name == "sponza_ivy":
        path = scene_path(name)
        if not path.is_file():
            raise FileNotFoundError(f"{path} is not there: the shared scenes are expected in {SCENES}")
        before = set(bpy.data.objects)
        bpy.ops.import_scene.gltf(filepath=str(path))
        objects = [o for o in bpy.data.objects if o not in before]
    else:
        objects = _import_obj(name)
    bpy.context.view_layer.update()
    p = _world_corners(objects)
    lo, hi = p.min(axis=0), p.max(axis=0)
    centre, radius = 0.5 * (lo + hi), 0.5 * float(np.linalg.norm(hi - lo))
    if spec["floor"]:
        r = 2.0 * float(max(hi[0] - lo[0], hi[1] - lo[1]))
        floor = bpy.data.meshes.new("Floor")
        floor.from_pydata([(centre[0] - r, centre[1] - r, lo[2]), (centre[0] + r, centre[1] - r, lo[2]),
                           (centre[0] + r, centre[1] + r, lo[2]), (centre[0] - r, centre[1] + r, lo[2])],
                          [], [(0, 1, 2, 3)])
        floor.update()
        scene.collection.objects.link(bpy.data.objects.new("Floor", floor))
    camera = spec.get("camera")
    if camera is None:
        # 35 mm lens: the vertical half-angle of a 16:9 frame is about 16°, so 3.3 radii hold it
        away = np.array([1.2, -1.8, 0.9]) / np.linalg.norm([1.2, -1.8, 0.9])
        camera = dict(location=tuple(centre + 3.3 * radius * away), target=tuple(centre), lens=35.0)
    return _setup(scene, width, height, spec["delta"], camera, clip=(radius * 1e-3, radius * 20.0))


def split_loose_parts() -> int:
    """Every mesh object of the scene but the floor split into its loose parts (Blender's
    Separate › By Loose Parts), one object each; returns the mesh objects after."""
    import bpy

    meshes = [o for o in bpy.context.scene.objects if o.type == "MESH" and o.name != "Floor"]
    for obj in meshes:
        bpy.ops.object.select_all(action="DESELECT")
        obj.select_set(True)
        bpy.context.view_layer.objects.active = obj
        bpy.ops.object.mode_set(mode="EDIT")
        bpy.ops.mesh.select_all(action="SELECT")
        bpy.ops.mesh.separate(type="LOOSE")
        bpy.ops.object.mode_set(mode="OBJECT")
    bpy.context.view_layer.update()
    return sum(1 for o in bpy.context.scene.objects if o.type == "MESH")


def preview(scene, path):
    """Render a quick Workbench look at the scene's framing to ``path`` (PNG)."""
    import bpy

    scene.render.engine = "BLENDER_WORKBENCH"
    scene.display.shading.light = "STUDIO"
    scene.display.shading.show_cavity = False
    scene.render.image_settings.file_format = "PNG"
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    return Path(path)


__all__ = ["SCENES", "FILES", "scene_path", "scene_available", "needs_scene", "load_sibenik",
           "load_bunny_on_floor", "load_sponza_curtains", "preview", "SIBENIK_CAMERA", "SIBENIK_DELTA", "BUNNY_CAMERA",
           "BUNNY_DELTA", "BUNNY_SCALE", "CURTAINS_CAMERA", "CURTAINS_DELTA", "UNTUNED", "load_untuned", "split_loose_parts"]
