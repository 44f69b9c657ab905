"""Writes the small sample scenes of this folder: ``.venv/bin/python sample_blends/make_samples.py``.

boxes.blend : the "boxes correctness" scene (floor quad and six closed boxes), aov_delta = 1.0.
room.blend  : a room interior of open single-sided planes with furniture, aov_delta = 0.5.
layers.blend: layered detail in ONE joined mesh (a tessellated wall with a moulding and a shelf in
              front of it, stacked tiles over a tessellated floor), aov_delta = 0.5.

Everything is built from explicit numbers (no operators that depend on preferences), so running it
again gives the same scenes. Object locations and box sizes are exact binary fractions so that the
scenes stay exact in float32 when translated by the invariance tests. Z is up, one unit is a metre.
A file whose scene is already what this script builds is left alone (see ``fingerprint``);
``--force`` rewrites it anyway. ``--preview DIR`` also renders a Workbench PNG of each scene into DIR.
"""
from __future__ import annotations

import hashlib
import math
import sys
from pathlib import Path

import bpy
import numpy as np
from mathutils import Vector

HERE = Path(__file__).resolve().parent


def reset():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 320, 180
    scene.render.resolution_percentage = 100
    scene.render.pixel_aspect_x = scene.render.pixel_aspect_y = 1.0
    return scene


def mesh_object(name, verts, faces, location=(0.0, 0.0, 0.0), rotation_z_deg=0.0):
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([tuple(map(float, v)) for v in verts], [], [tuple(f) for f in faces])
    mesh.validate()
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    obj.location = location
    obj.rotation_euler = (0.0, 0.0, math.radians(rotation_z_deg))
    bpy.context.scene.collection.objects.link(obj)
    return obj


def box(name, size, location, rotation_z_deg=0.0):
    """A closed box centred on its origin, faces wound outward. size: (x, y, z) extents."""
    hx, hy, hz = (0.5 * s for s in size)
    verts = [(-hx, -hy, -hz), (hx, -hy, -hz), (hx, hy, -hz), (-hx, hy, -hz),
             (-hx, -hy, hz), (hx, -hy, hz), (hx, hy, hz), (-hx, hy, hz)]
    faces = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    return mesh_object(name, verts, faces, location, rotation_z_deg)


def quad(name, corners, location=(0.0, 0.0, 0.0)):
    """One open quad; its normal follows the corners' right-hand winding."""
    return mesh_object(name, corners, [(0, 1, 2, 3)], location)


def camera(location, target, lens, name="Camera"):
    data = bpy.data.cameras.new(name)
    data.lens = lens
    data.sensor_width = 36.0
    data.sensor_fit = "AUTO"
    data.clip_start, data.clip_end = 0.05, 100.0
    obj = bpy.data.objects.new(name, data)
    obj.location = location
    direction = Vector(target) - Vector(location)
    obj.rotation_euler = direction.to_track_quat("-Z", "Y").to_euler()
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.scene.camera = obj
    return obj


def world(ao_distance):
    w = bpy.data.worlds.new("World")
    w.light_settings.distance = ao_distance
    w.color = (0.8, 0.8, 0.8)
    bpy.context.scene.world = w
    return w


def boxes_scene():
    scene = reset()
    scene.name = "Boxes"
    quad("Floor", [(-4, -4, 0), (4, -4, 0), (4, 4, 0), (-4, 4, 0)])
    # (name, size, location, rotation about Z in degrees); the floor is z = 0
    box("BoxBase", (1.0, 1.0, 1.0), (0.0, 0.0, 0.5))                 # a 1 m box ...
    box("BoxStacked", (0.5, 0.5, 0.5), (0.0, 0.0, 1.25), 30.0)       # ... with one on top
    box("BoxBeside", (0.75, 0.75, 0.75), (0.875, 0.0, 0.375))        # touching BoxBase at x = 0.5
    box("BoxLarge", (1.5, 1.5, 1.5), (-2.25, 0.5, 0.75), 20.0)
    box("BoxFloating", (0.5, 0.5, 0.5), (1.75, -1.0, 0.4375))         # 0.1875 m above the floor
    box("BoxSmall", (0.3125, 0.3125, 0.3125), (1.5, 1.25, 0.15625), 45.0)
    target = Vector((-0.25, 0.0, 0.5))
    elevation, azimuth, distance = math.radians(35.0), math.radians(25.0), 7.0
    offset = Vector((math.sin(azimuth) * math.cos(elevation), -math.cos(azimuth) * math.cos(elevation),
                     math.sin(elevation))) * distance
    camera(target + offset, target, lens=28.0)
    world(1.0)
    scene["aov_delta"] = 1.0
    bpy.context.view_layer.update()
    return scene


def room_scene():
    scene = reset()
    scene.name = "Room"
    x0, x1, y0, y1, h = -2.5, 2.5, -2.0, 2.0, 2.5
    # separate open planes, each wound so that its normal faces into the room
    quad("Floor", [(x0, y0, 0), (x1, y0, 0), (x1, y1, 0), (x0, y1, 0)])
    quad("Ceiling", [(x0, y0, h), (x0, y1, h), (x1, y1, h), (x1, y0, h)])
    quad("WallBack", [(x0, y1, 0), (x1, y1, 0), (x1, y1, h), (x0, y1, h)])      # y = 2, faces -y
    quad("WallFront", [(x0, y0, 0), (x0, y0, h), (x1, y0, h), (x1, y0, 0)])     # y = -2, faces +y
    quad("WallLeft", [(x0, y0, 0), (x0, y1, 0), (x0, y1, h), (x0, y0, h)])      # x = -2.5, faces +x
    quad("WallRight", [(x1, y0, 0), (x1, y0, h), (x1, y1, h), (x1, y1, 0)])     # x = 2.5, faces -x
    # table: a thin top plane (double-sided quad) on four box legs
    tx, ty, tz, hw, hd, leg = 0.25, 0.25, 0.75, 0.625, 0.375, 0.0625
    quad("TableTop", [(-hw, -hd, 0), (hw, -hd, 0), (hw, hd, 0), (-hw, hd, 0)], (tx, ty, tz))
    # the legs stop 1/64 m under the top: faces that coincide with it (a leg's top in the table
    # top's plane) make every renderer's answer there arbitrary, Cycles' included
    gap = 0.015625
    for i, (sx, sy) in enumerate([(-1, -1), (1, -1), (1, 1), (-1, 1)]):
        box(f"TableLeg{i}", (leg, leg, tz - gap),
            (tx + sx * (hw - leg), ty + sy * (hd - leg), 0.5 * (tz - gap)))
    # sofa against the left wall: seat block, backrest and two arms
    box("SofaSeat", (0.875, 2.0, 0.4375), (x0 + 0.125 + 0.4375, -0.25, 0.21875))
    box("SofaBack", (0.25, 2.0, 0.875), (x0 + 0.125, -0.25, 0.4375))
    box("SofaArmA", (0.875, 0.25, 0.625), (x0 + 0.125 + 0.4375, -1.375, 0.3125))
    box("SofaArmB", (0.875, 0.25, 0.625), (x0 + 0.125 + 0.4375, 0.875, 0.3125))
    # shelf against the back wall: two sides and four boards
    sx0, sw, sd, sh, board = 0.75, 1.25, 0.375, 1.75, 0.03125
    sy = y1 - 0.5 * sd
    box("ShelfSideA", (board, sd, sh), (sx0, sy, 0.5 * sh))
    box("ShelfSideB", (board, sd, sh), (sx0 + sw, sy, 0.5 * sh))
    for i, z in enumerate([0.125, 0.625, 1.125, 1.71875]):
        box(f"ShelfBoard{i}", (sw - board, sd, board), (sx0 + 0.5 * sw, sy, z))
    camera((2.0, -1.625, 1.625), (-1.0, 1.25, 0.625), lens=20.0)
    world(0.5)
    scene["aov_delta"] = 0.5
    bpy.context.view_layer.update()
    return scene


def grid(x_range, y_range, nx, ny, to_world):
    """(verts, quads) of an nx × ny grid over x_range × y_range, mapped by to_world(u, v)."""
    us = np.linspace(x_range[0], x_range[1], nx + 1)
    vs = np.linspace(y_range[0], y_range[1], ny + 1)
    verts = [to_world(u, v) for v in vs for u in us]
    quads = [(j * (nx + 1) + i, j * (nx + 1) + i + 1, (j + 1) * (nx + 1) + i + 1, (j + 1) * (nx + 1) + i)
             for j in range(ny) for i in range(nx)]
    return verts, quads


def box_part(lo, hi):
    """(verts, faces) of a closed axis-aligned box from corner lo to corner hi, wound outward."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    verts = [(x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0),
             (x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)]
    faces = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    return verts, faces


def layers_scene():
    """Layered detail as real assets have it: every part below is one island of ONE mesh, so no
    per-object rule can tell the layers apart. A back wall (y = 1.5, facing -y) tessellated 8 × 5
    with a moulding 2 cm in front of it and a shelf board, a floor tessellated 8 × 6, and five thin
    tiles stacked over the floor like roof tiles (each 3/32 m above the last, overlapping by half).
    Open parts are two-sided under AUTO, the closed moulding and shelf one-sided."""
    scene = reset()
    scene.name = "Layers"
    parts = [grid((-2.0, 2.0), (-1.5, 1.5), 8, 6, lambda u, v: (u, v, 0.0)),
             grid((-2.0, 2.0), (0.0, 2.5), 8, 5, lambda u, v: (u, 1.5, v)),
             box_part((-2.0, 1.375, 0.875), (2.0, 1.46875, 1.0)),          # moulding
             box_part((0.25, 1.0625, 1.5), (1.5, 1.46875, 1.5625))]        # shelf board
    tilt = math.radians(20.0)
    for k in range(5):
        y0, z0 = -1.0 + 0.25 * k, 0.25 + 0.09375 * k
        parts.append(grid((-1.75, -0.75), (0.0, 0.5), 2, 1,
                          lambda u, v, y0=y0, z0=z0: (u, y0 + v * math.cos(tilt), z0 + v * math.sin(tilt))))
    verts, faces = [], []
    for part_verts, part_faces in parts:
        base = len(verts)
        verts += [tuple(map(float, v)) for v in part_verts]
        faces += [tuple(base + i for i in f) for f in part_faces]
    mesh_object("Asset", verts, faces)
    camera((1.5, -2.25, 1.375), (-0.625, 0.75, 0.5), lens=18.0)
    world(0.5)
    scene["aov_delta"] = 0.5
    bpy.context.view_layer.update()
    return scene


def preview(scene, path):
    """A quick Workbench render, to look at the framing."""
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.display.shading.light = "STUDIO"
    scene.display.shading.show_cavity = False
    scene.render.image_settings.file_format = "PNG"
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)


def fingerprint(scene) -> str:
    """A hash of everything these scenes define: objects, transforms, geometry, camera, settings.

    A .blend is not byte-reproducible (Blender stores memory addresses and a time-seeded face-set
    colour seed per mesh), so an existing file is rewritten only when this hash differs.
    """
    h = hashlib.sha256()

    def put(*values):
        h.update(repr(values).encode())

    render = scene.render
    put(scene.name, render.resolution_x, render.resolution_y, render.resolution_percentage,
        render.pixel_aspect_x, render.pixel_aspect_y, scene.camera.name if scene.camera else None,
        sorted((k, repr(scene[k])) for k in scene.keys()),
        scene.world.light_settings.distance if scene.world else None)
    for obj in sorted(scene.objects, key=lambda o: o.name):
        put(obj.name, obj.type, obj.parent.name if obj.parent else None,
            [tuple(row) for row in obj.matrix_basis])
        if obj.type == "MESH":
            mesh = obj.data
            co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
            mesh.vertices.foreach_get("co", co)
            loops = np.empty(len(mesh.loops), dtype=np.int32)
            mesh.loops.foreach_get("vertex_index", loops)
            sizes = np.empty(len(mesh.polygons), dtype=np.int32)
            mesh.polygons.foreach_get("loop_total", sizes)
            h.update(co.tobytes() + loops.tobytes() + sizes.tobytes())
        elif obj.type == "CAMERA":
            cam = obj.data
            put(cam.type, cam.lens, cam.sensor_width, cam.sensor_height, cam.sensor_fit,
                cam.shift_x, cam.shift_y, cam.ortho_scale, cam.clip_start, cam.clip_end)
    return h.hexdigest()


def existing_fingerprint(path: Path) -> str | None:
    if not path.exists():
        return None
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    return fingerprint(bpy.context.scene)


def main(argv):
    preview_dir = Path(argv[argv.index("--preview") + 1]) if "--preview" in argv else None
    force = "--force" in argv
    for name, build in (("boxes", boxes_scene), ("room", room_scene), ("layers", layers_scene)):
        path = HERE / f"{name}.blend"
        wanted = fingerprint(build())
        if not force and existing_fingerprint(path) == wanted:
            print(f"{path} is up to date")
        else:
            scene = build()
            bpy.context.preferences.filepaths.save_version = 0  # no .blend1 backups
            bpy.ops.wm.save_as_mainfile(filepath=str(path), check_existing=False, compress=True,
                                        relative_remap=False)
            print(f"wrote {path} ({path.stat().st_size} bytes)")
        if preview_dir is not None:
            scene = build()
            preview_dir.mkdir(parents=True, exist_ok=True)
            preview(scene, preview_dir / f"{name}.png")


if __name__ == "__main__":
    main(sys.argv[1:])
