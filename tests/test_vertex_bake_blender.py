"""Vertex-colour bakes in Blender (pip bpy): attributes, modifiers, flags, nothing lost, the command
line, and the bakes against Cycles' AO bakes of the same meshes."""
import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import claims
import needs
from aov_addon.core.gather import Occluders
from aov_addon.core.settings import BakeSettings
from aov_addon.core.tolerance import TOL
from aov_addon.core.steps import drive as run
from test_vertex_bake import numpy_vertex_bake

ROOT = Path(__file__).resolve().parents[1]
bpy = needs.module("bpy")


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
    from aov_addon.blender.vertex_bake import prepare_vertex_bake
    from aov_addon.core.options import VertexTarget
    from aov_addon.core.prepared import run as run_prepared
    job = prepare_vertex_bake(bpy.context.evaluated_depsgraph_get(), VertexTarget(tuple(objects), **kw), settings)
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


def test_blender_vertex_bake_matches_gather(empty_scene, gl_renderer):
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


def test_corner_domain_byte_colour_and_area_mode(empty_scene, gl_renderer):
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


def test_existing_attribute_kept_without_overwrite(empty_scene, gl_renderer):
    from aov_addon.blender.receivers import TargetError
    floor = grid("Floor", n=2)
    cube("Crate")
    attr = floor.data.color_attributes.new("AOV", "FLOAT_COLOR", "POINT")
    attr.data.foreach_set("color", np.full(len(attr.data) * 4, 0.25, dtype=np.float32))
    with pytest.raises(TargetError, match="already has an attribute"):
        bake([floor], BakeSettings(1.0), gl_renderer)
    rgba, _ = colors(floor)
    assert (rgba == 0.25).all()
    bake([floor], BakeSettings(1.0), gl_renderer, replace=True)
    rgba, _ = colors(floor)
    assert (rgba[:, 3] == 1.0).all() and rgba[:, 0].min() < 0.99
    assert [a.name for a in floor.data.color_attributes] == ["AOV"]


def _attribute_names(obj):
    return sorted(a.name for a in obj.data.attributes)


def test_cancel_and_failure_leave_meshes_untouched(empty_scene, gl_renderer):
    from aov_addon.blender.vertex_bake import prepare_vertex_bake
    from aov_addon.core.options import VertexTarget
    floor = grid("Floor", n=4)
    crate = cube("Crate")
    before = (_attribute_names(floor), _attribute_names(crate))
    job = prepare_vertex_bake(bpy.context.evaluated_depsgraph_get(), VertexTarget((floor, crate)), BakeSettings(1.0))
    steps = job.make_steps(gl_renderer.ctx)
    next(steps)
    steps.close()                               # cancelled: nothing was written
    assert (_attribute_names(floor), _attribute_names(crate)) == before
    # a failure while writing (the second mesh changed since the bake started) rolls back the first
    job = prepare_vertex_bake(bpy.context.evaluated_depsgraph_get(), VertexTarget((floor, crate)), BakeSettings(1.0))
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


def test_topology_modifiers_are_refused_deformations_are_baked(empty_scene, gl_renderer):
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


def test_casts_and_receives_flags(empty_scene, gl_renderer):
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


def test_shared_mesh_and_bad_names_are_clear_errors(empty_scene, gl_renderer):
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
# "scene.falloff.rmse" (Cycles' noise removed) and ".bias" of the defaults (union rule): the
# table of docs/accuracy.md ("Vertex and texture bakes", from bench/bake_targets.py) with headroom
# (tests/claims.py); issue 3's targets are 0.02 (linear), 0.04 (step)
LIMITS = claims.group("bake.vertex")
CASES = sorted({tuple(key.split(".")[:2]) for key in LIMITS})


@pytest.mark.parametrize("name,falloff", CASES)
def test_vertex_bake_against_cycles(name, falloff, gl_renderer):
    import bake_scenes
    from aov_addon.core.metrics import error_stats
    path = REFS / f"cycles_bake_{name}.npz"
    needs.need(path.exists(), f"{path.name} (tests/references/make_cycles_bake_refs.py)")
    if name == "bunny":
        needs.shared_scene("bunny")
    ref = np.load(path)
    meta = json.loads(str(ref["meta"]))
    info = bake_scenes.prepare(name)
    values, _ = bake_scenes.aov_vertex_values(info, BakeSettings(info.delta, falloff), gl_renderer.ctx)
    part = info.reference_slice(meta["vertex_counts"])
    a = ref[f"vertex_{falloff}_a"].astype(np.float64)[part]
    b = ref[f"vertex_{falloff}_b"].astype(np.float64)[part]
    assert len(values) == len(a)
    stats = error_stats(values, a, b, np.ones(len(a), bool))
    assert stats["rmse"] <= LIMITS[f"{name}.{falloff}.rmse"], stats
    assert abs(stats["bias"]) <= LIMITS[f"{name}.{falloff}.bias"] < LIMITS[f"{name}.{falloff}.rmse"], stats
