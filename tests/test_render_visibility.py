"""Bakes see the scene Cycles renders, not the viewport's: render visibility of
objects and collections, the view layer's eye icons, modifiers' render switches and Subdivision's
render levels (blender/extract.py: as_rendered), checked against a Cycles render of the same file;
and the scene is left exactly as it was."""
import numpy as np
import pytest

import claims
import needs

bpy = needs.module("bpy")

from aov_addon.blender.extract import as_rendered, camera_params, extract_soup  # noqa: E402
from aov_addon.core.settings import BakeSettings  # noqa: E402

DELTA = 1.0


def cube(name, location, collection=None, size=0.8):
    bpy.ops.mesh.primitive_cube_add(size=size, location=location)
    obj = bpy.context.object
    obj.name = name
    if collection is not None:
        for c in obj.users_collection:
            c.objects.unlink(obj)
        collection.objects.link(obj)
    return obj


def build():
    """A floor and an object for each case; returns the names whose occlusion a render shows and
    those it does not."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 64, 36
    bpy.ops.mesh.primitive_plane_add(size=8)
    bpy.context.object.name = "Floor"
    disabled_in_viewport = cube("DisabledInViewport", (-2.4, 0.8, 0.4))
    disabled_in_viewport.hide_viewport = True
    eye_closed = cube("EyeClosed", (-0.8, 0.8, 0.4))
    eye_closed.hide_set(True)
    not_rendered = cube("NotRendered", (0.8, 0.8, 0.4))
    not_rendered.hide_render = True
    no_render = bpy.data.collections.new("NoRender")
    scene.collection.children.link(no_render)
    no_render.hide_render = True
    cube("InNoRender", (2.4, 0.8, 0.4), no_render)
    viewport_only = cube("ViewportOnlyArray", (-1.6, -1.2, 0.4), size=0.5)
    mod = viewport_only.modifiers.new("Array", "ARRAY")
    mod.count, mod.show_viewport, mod.show_render = 3, True, False
    render_only = cube("RenderOnlyArray", (1.0, -1.2, 0.4), size=0.5)
    mod = render_only.modifiers.new("Array", "ARRAY")
    mod.count, mod.show_viewport, mod.show_render = 3, False, True
    smooth = cube("Subdivided", (0.0, -2.6, 0.4), size=0.6)
    mod = smooth.modifiers.new("Subdivision", "SUBSURF")
    mod.levels, mod.render_levels = 0, 2
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    cam.location = (0.0, -7.5, 6.0)
    cam.rotation_euler = (0.9, 0.0, 0.0)
    cam.data.lens = 24
    scene.camera = cam
    world = bpy.data.worlds.new("World")
    world.light_settings.distance = DELTA
    scene.world = world
    bpy.context.view_layer.update()
    return scene


def flags(scene):
    """Everything as_rendered touches, to check that it is put back."""
    out = []
    for obj in scene.objects:
        out.append((obj.name, obj.hide_viewport, obj.hide_render, obj.hide_get(),
                    [(m.name, m.show_viewport, m.show_render, getattr(m, "levels", None)) for m in obj.modifiers]))
    for coll in bpy.data.collections:
        out.append((coll.name, coll.hide_viewport, coll.hide_render))
    return out


def triangles_by_object(soup):
    names = np.array(soup.object_names)[soup.object_index]
    return {name: int((names == name).sum()) for name in set(names.tolist())}


def test_bakes_extract_what_a_render_shows_and_put_the_scene_back():
    scene = build()
    before = flags(scene)
    viewport = triangles_by_object(extract_soup(bpy.context.evaluated_depsgraph_get()))
    with as_rendered(bpy.context) as depsgraph:
        rendered = triangles_by_object(extract_soup(depsgraph))
    assert flags(scene) == before
    assert set(rendered) == {"Floor", "DisabledInViewport", "EyeClosed", "ViewportOnlyArray",
                             "RenderOnlyArray", "Subdivided"}
    assert rendered["ViewportOnlyArray"] == 12 and rendered["RenderOnlyArray"] == 36
    assert rendered["Subdivided"] == 12 * 16                     # render levels 2: 6 × 16 quads
    # the viewport's evaluation, what bakes used to read, differs in every case
    assert "DisabledInViewport" not in viewport and "EyeClosed" not in viewport
    assert viewport["ViewportOnlyArray"] == 36 and viewport["RenderOnlyArray"] == 12
    assert viewport["Subdivided"] == 12
    # a failing block puts it back too
    with pytest.raises(RuntimeError):
        with as_rendered(bpy.context):
            raise RuntimeError("cancelled")
    assert flags(scene) == before


def test_bake_matches_a_cycles_render_of_the_same_file(renderer):
    """Our camera bake (step) from the rendered scene against Cycles AO of the file (128 spp, two
    seeds, their noise removed); the viewport's scene, what bakes used to read, is far off."""
    import cycles_reference as cr
    from aov_addon.core.metrics import compared_pixels, error_stats
    scene = build()
    cam = camera_params(scene)
    settings = BakeSettings(DELTA, "step")
    with as_rendered(bpy.context) as depsgraph:
        ours = renderer.render(extract_soup(depsgraph), cam, settings)
    old = renderer.render(extract_soup(bpy.context.evaluated_depsgraph_get()), cam, settings)
    a, alpha = cr.render_ao(scene, distance=DELTA, samples=128, seed=1, return_alpha=True)
    b = cr.render_ao(scene, distance=DELTA, samples=128, seed=2)
    now = error_stats(ours.accessibility, a, b, compared_pixels(ours.coverage, alpha))
    before = error_stats(old.accessibility, a, b, compared_pixels(old.coverage, alpha))
    print("rendered scene", now["rmse"], "viewport scene", before["rmse"])
    assert (ours.coverage != (alpha > 0.5)).mean() < 0.02
    assert now["rmse"] <= claims.limit("render.visibility"), now
    assert before["rmse"] > 0.05 > 10 * now["rmse"], (before, now)      # measured 0.115
