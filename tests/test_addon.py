"""The Blender add-on in the pip bpy (background mode): registration, settings, operators, undo.

The add-on is loaded as a package (``import aov_addon``, and the repository root as a renamed
package, the way Blender installs an extension); its operators run their blocking path here. The
modal path (progress, Esc) needs a window and is tested in a real Blender (test_e2e.py).
"""
from __future__ import annotations

import importlib.util
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

import needs

bpy = needs.module("bpy")

import aov_addon  # noqa: E402
from aov_addon.blender.images import openimageio_available  # noqa: E402

assert openimageio_available()  # pip OpenImageIO (4.5 line) or Blender's bundled copy (5.x)
from aov_addon import cli  # noqa: E402
from aov_addon.core.image_io import read_image  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
BOXES = ROOT / "sample_blends" / "boxes.blend"
CLASS_NAMES = ("AOV_OT_bake_camera",
               "AOV_OT_bake_vertex", "AOV_OT_bake_texture", "AOV_OT_check_cycles", "AOV_OT_check_gpu", "VIEW3D_PT_aov",
               "VIEW3D_PT_aov_advanced", "VIEW3D_PT_aov_object", "VIEW3D_PT_aov_preview", "RENDER_PT_aov",
              "OBJECT_PT_aov")
HANDLER_LISTS = ("undo_post", "redo_post", "load_post", "depsgraph_update_post", "save_pre")


def blender_state():
    """What registration could leave behind: types, RNA properties, handlers, threads, the draw
    functions appended to the Overlays popover, and every loaded copy's (a renamed package is a
    second copy) preview timers and viewport draw handler."""
    previews = [m for name, m in sorted(sys.modules.items())
                if name.endswith("aov_addon.blender.preview") and m is not None]
    overlay = getattr(bpy.types.VIEW3D_PT_overlay.draw, "_draw_funcs", None) or []
    return {
        "types": sorted(n for n in dir(bpy.types) if "aov" in n.lower()),
        "scene_props": sorted(p.identifier for p in bpy.types.Scene.bl_rna.properties if "aov" in p.identifier),
        "object_props": sorted(p.identifier for p in bpy.types.Object.bl_rna.properties if "aov" in p.identifier),
        "handlers": {name: len(getattr(bpy.app.handlers, name)) for name in HANDLER_LISTS},
        "threads": sorted(t.name for t in threading.enumerate()),
        "ops": sorted(n for n in dir(bpy.ops.aov)),
        "overlay_draw": [f"{f.__module__}.{f.__qualname__}" for f in overlay   # Blender's own draw
                         if not f.__module__.startswith("bl_ui.")],           # is listed once appended
        "timers": [(m.__name__, fn.__name__) for m in previews for fn in (m._poll, m.sync)
                   if bpy.app.timers.is_registered(fn)],
        "draw_handlers": [m.__name__ for m in previews if m._handle is not None],
    }


def test_the_state_sees_what_registration_adds():
    """blender_state can fail: registering changes every part it compares."""
    from aov_addon.blender import preview
    before = blender_state()
    aov_addon.register()
    try:
        bpy.app.timers.register(preview._poll, first_interval=60.0)
        during = blender_state()
    finally:
        if bpy.app.timers.is_registered(preview._poll):
            bpy.app.timers.unregister(preview._poll)
        aov_addon.unregister()
    for key in ("types", "scene_props", "object_props", "handlers", "ops", "overlay_draw", "timers"):
        assert during[key] != before[key], key
    assert "aov_addon.blender.preview.draw_overlay_toggle" in during["overlay_draw"]
    assert blender_state() == before


@pytest.fixture
def addon():
    aov_addon.register()
    yield aov_addon
    aov_addon.unregister()


@pytest.fixture
def boxes(addon):
    bpy.ops.wm.open_mainfile(filepath=str(BOXES))
    scene = bpy.context.scene
    scene.aov.use_scene_resolution = False
    scene.aov.width, scene.aov.height = 64, 36
    yield scene
    bpy.ops.wm.read_factory_settings(use_empty=True)


def pixels(image) -> np.ndarray:
    w, h = image.size
    flat = np.empty(w * h * 4, dtype=np.float32)
    image.pixels.foreach_get(flat)
    return flat.reshape(h, w, 4)[::-1]  # rows top to bottom, as the engine and EXR files


# -- registration ------------------------------------------------------------------------------

def test_register_unregister_ten_times_leaves_nothing():
    from aov_addon.blender import addon as blender_addon
    before = blender_state()
    assert not hasattr(bpy.types.Scene, "aov")
    for _ in range(10):
        aov_addon.register()
        for name in CLASS_NAMES:
            assert hasattr(bpy.types, name), name
        assert all(cls.is_registered for cls in blender_addon.CLASSES)
        assert "aov" in bpy.types.Scene.bl_rna.properties and "aov" in bpy.types.Object.bl_rna.properties
        aov_addon.unregister()
    after = blender_state()
    assert after == before
    for name in CLASS_NAMES:
        assert not hasattr(bpy.types, name), name
    assert not any(cls.is_registered for cls in blender_addon.CLASSES)
    assert blender_addon._cli_handles == []


def test_registered_once_each():
    aov_addon.register()
    try:
        assert bpy.app.handlers.undo_post.count(__import__(
            "aov_addon.blender.images", fromlist=["x"]).free_baked_buffers) == 1
        from aov_addon.blender import addon as blender_addon
        assert len(blender_addon._cli_handles) == 1
    finally:
        aov_addon.unregister()


def test_loads_as_a_renamed_package():
    """Blender installs the extension as bl_ext.REPO.aov: relative imports and __package__ only."""
    name = "aov_renamed_extension"
    spec = importlib.util.spec_from_file_location(name, ROOT / "__init__.py",
                                                  submodule_search_locations=[str(ROOT)])
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
        before = blender_state()
        module.register()
        prefs = sys.modules[f"{name}.aov_addon.blender.preferences"]
        assert prefs.ADDON_ID == name
        assert prefs.AOVPreferences.bl_idname == name and prefs.AOVPreferences.is_registered
        module.unregister()
        assert blender_state() == before
    finally:
        for key in [k for k in sys.modules if k == name or k.startswith(name + ".")]:
            del sys.modules[key]


def test_preferences_default_without_the_addon_system(addon):
    from aov_addon.blender import preferences
    assert preferences.ADDON_ID == "aov_addon"
    backend, limit = preferences.preferences(bpy.context)
    assert backend in ("egl", "default") and limit == preferences.DEFAULT_MEMORY_MB * 2**20


def test_check_gpu_reports_the_renderer(addon):
    from aov_addon.blender import preferences
    assert bpy.ops.aov.check_gpu() == {"FINISHED"}
    assert "OpenGL" in preferences.last_renderer["renderer"] or "|" in preferences.last_renderer["renderer"]


# -- settings ----------------------------------------------------------------------------------

def test_settings_are_the_custom_properties_the_command_line_reads(boxes):
    scene = boxes
    assert scene["aov_delta"] == 1.0 and scene.aov.delta == 1.0   # from the sample file
    scene.aov.delta = 0.25
    assert scene["aov_delta"] == 0.25
    obj = bpy.data.objects[0]
    obj.aov.sidedness = "TWO"
    obj.aov.casts = False
    assert obj["aov_sidedness"] == "TWO"
    assert obj["aov_casts"] in (False, 0) and not isinstance(obj["aov_casts"], str)
    from aov_addon.blender.extract import object_distance_scale, object_settings
    assert object_settings(obj) == (True, False, True)
    assert object_distance_scale(obj) == 1.0
    obj.aov.distance_scale = 2.5
    assert obj["aov_distance_scale"] == 2.5 and object_distance_scale(obj) == 2.5
    from aov_addon.blender.extract import object_falloff
    assert object_falloff(obj) == 0
    obj.aov.falloff = "STEP"
    assert obj["aov_falloff"] == "STEP" and object_falloff(obj) == 2
    from aov_addon.blender.scene_options import settings_from_scene
    s = settings_from_scene(scene)
    assert (s.delta, s.falloff, s.rule, s.compensation, s.lod) == (0.25, "linear", "exact", "union", "auto")
    for mode, lod in (("on", True), ("off", False), ("auto", "auto")):
        scene.aov.lod = mode   # the panel's Levels of Detail reaches the bake's settings
        assert settings_from_scene(scene).lod == lod and type(settings_from_scene(scene).lod) is type(lod)
    # a file saved when it was a checkbox keeps its choice (the stored 0/1 read as the enum's number;
    # Blender 5 keeps add-on properties apart from the custom ones)
    stored_props = scene.bl_system_properties_get() if hasattr(scene, "bl_system_properties_get") else scene
    for stored, mode in ((1, "on"), (0, "off")):
        stored_props["aov"]["lod"] = stored
        assert scene.aov.lod == mode


# -- the camera operator -----------------------------------------------------------------------

def test_bake_camera_image_equals_the_command_line(boxes, tmp_path):
    scene = boxes
    scene.aov.falloff = "step"
    scene.aov.filepath = str(tmp_path / "op.exr")
    assert bpy.ops.aov.bake_camera() == {"FINISHED"}
    image = bpy.data.images["AOV"]
    assert tuple(image.size) == (64, 36)
    assert image.is_float and image.colorspace_settings.name == "Non-Color"
    assert image.packed_file is not None and image["aov_bake"] == "camera"
    got = pixels(image)

    out = tmp_path / "cli.exr"
    assert cli.main(["bake", str(BOXES), "--delta", "1.0", "--falloff", "step", "--width", "64",
                     "--height", "36", "--out", str(out)]) == 0
    expected = read_image(out)
    assert np.array_equal(got, expected)
    assert np.array_equal(read_image(tmp_path / "op.exr"), expected)


def test_bent_normals_from_the_panel_equal_the_command_line(boxes, tmp_path):
    """*Bent Normals*: the camera bake also fills the image 'AOV Bent' and OUT_bent.exr, equal to
    the command line's --bent-normals; the vertex bake an attribute 'AOV_Bent' of unit vectors."""
    scene = boxes
    scene.aov.bent_normals = True
    scene.aov.filepath = str(tmp_path / "op.exr")
    assert bpy.ops.aov.bake_camera() == {"FINISHED"}
    got = pixels(bpy.data.images["AOV Bent"])
    bake_vertex_colours(scene)
    values = attribute_values(bpy.data.objects["Floor"], "AOV_Bent", channels=3)
    assert np.abs(np.linalg.norm(values, axis=1) - 1.0).max() < 1e-5
    out = tmp_path / "cli.exr"
    assert cli.main(["bake", str(BOXES), "--delta", "1.0", "--width", "64", "--height", "36", "--out", str(out),
                     "--bent-normals"]) == 0
    expected = read_image(tmp_path / "cli_bent.exr")
    assert np.array_equal(got, expected) and np.array_equal(read_image(tmp_path / "op_bent.exr"), expected)
    covered = expected[..., 3] > 0.5
    assert np.abs(np.linalg.norm(expected[covered, :3], axis=1) - 1.0).max() < 1e-5


def test_intensity_and_contrast_from_the_panel_equal_the_command_line(boxes, tmp_path):
    """The panel's Intensity and Contrast grade the camera image as --intensity/--contrast do, and
    the vertex colours by the same formula (core/grading.py)."""
    from aov_addon.core.grading import grade
    scene = boxes
    scene.aov.intensity, scene.aov.contrast = 1.8, 1.3
    assert bpy.ops.aov.bake_camera() == {"FINISHED"}
    got = pixels(bpy.data.images["AOV"])
    bake_vertex_colours(scene)
    meshes = [o for o in scene.objects if o.type == "MESH"]
    graded = np.concatenate([attribute_values(o, "AOV") for o in meshes])
    scene.aov.intensity, scene.aov.contrast = 1.0, 1.0
    scene.aov.attribute = "Plain"
    bake_vertex_colours(scene)
    plain = np.concatenate([attribute_values(o, "Plain") for o in meshes])
    assert np.abs(graded - grade(plain, 1.8, 1.3)).max() <= 1e-6 and (graded < plain - 0.02).any()
    out = tmp_path / "cli.exr"
    assert cli.main(["bake", str(BOXES), "--delta", "1.0", "--width", "64", "--height", "36", "--out", str(out),
                     "--intensity", "1.8", "--contrast", "1.3"]) == 0
    # the panel's 1.8 is a float32 property: one ulp apart at most
    assert np.abs(got - read_image(out)).max() <= 1.2e-7


def bake_vertex_colours(scene) -> None:
    """The panel's vertex bake of every mesh of ``scene``."""
    scene.aov.target = "VERTEX"
    for obj in scene.objects:
        obj.select_set(obj.type == "MESH")
    assert bpy.ops.aov.bake_vertex() == {"FINISHED"}


def attribute_values(obj, name, channels=1) -> np.ndarray:
    """(n,) red or (n, channels) of the colour attribute ``name`` of ``obj``."""
    attr = obj.data.color_attributes[name]
    values = np.empty(len(attr.data) * 4, dtype=np.float32)
    attr.data.foreach_get("color", values)
    values = values.reshape(-1, 4)
    return values[:, 0] if channels == 1 else values[:, :channels]


def test_sparse_camera_bake_equals_the_command_line(boxes, tmp_path):
    scene = boxes
    scene.aov.sparse = 2
    assert bpy.ops.aov.bake_camera() == {"FINISHED"}
    got = pixels(bpy.data.images["AOV"])
    out = tmp_path / "cli.exr"
    assert cli.main(["bake", str(BOXES), "--delta", "1.0", "--falloff", "linear", "--width", "64",
                     "--height", "36", "--sparse", "2", "--out", str(out)]) == 0
    expected = read_image(out)
    assert np.array_equal(got, expected)
    full = tmp_path / "full.exr"
    assert cli.main(["bake", str(BOXES), "--delta", "1.0", "--falloff", "linear", "--width", "64",
                     "--height", "36", "--out", str(full)]) == 0
    assert not np.array_equal(read_image(full), expected)  # it did sample sparsely


def test_bake_never_overwrites_unless_asked(boxes):
    scene = boxes
    image = bpy.data.images.new("AOV", 4, 4)
    image.pixels.foreach_set(np.full(64, 0.25, dtype=np.float32))
    with pytest.raises(RuntimeError, match="Overwrite"):
        bpy.ops.aov.bake_camera()
    assert tuple(image.size) == (4, 4) and np.allclose(pixels(image), 0.25, atol=1 / 255)
    scene.aov.overwrite = True
    assert bpy.ops.aov.bake_camera() == {"FINISHED"}
    assert bpy.data.images["AOV"] == image and tuple(image.size) == (64, 36) and image.is_float


@pytest.mark.parametrize("change,needle", [
    (lambda s: setattr(s, "camera", None) or s.id_data.__setattr__("camera", None), "no camera"),
    (lambda s: (setattr(s, "use_image", False), setattr(s, "filepath", "")), "nowhere"),
    (lambda s: setattr(s, "filepath", "/nonexistent-folder/x.exr"), "does not exist"),
    (lambda s: setattr(s, "image_name", " "), "image name"),
])
def test_bake_errors_say_what_to_change_and_change_nothing(boxes, change, needle):
    scene = boxes
    change(scene.aov)
    images = len(bpy.data.images)
    with pytest.raises(RuntimeError, match=needle):
        bpy.ops.aov.bake_camera()
    assert len(bpy.data.images) == images


def test_bake_with_no_mesh(addon):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    cam = bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam"))
    scene.collection.objects.link(cam)
    scene.camera = cam
    with pytest.raises(RuntimeError, match="no visible mesh"):
        bpy.ops.aov.bake_camera()


def test_memory_limit_refuses_before_baking(boxes):
    from aov_addon.blender import jobs
    from aov_addon.core.errors import BakeError
    with pytest.raises(BakeError, match="GPU memory"):
        jobs._memory_chunk(10 * 2**20, 2**20, "test bake")
    assert jobs._memory_chunk(0, 2**30, "test") > 1024


def test_one_undo_step_restores_the_previous_image(boxes):
    scene = boxes
    bpy.ops.ed.undo_push(message="before")
    assert bpy.ops.aov.bake_camera("EXEC_DEFAULT", True) == {"FINISHED"}
    first = pixels(bpy.data.images["AOV"]).copy()
    scene.aov.overwrite = True
    scene.aov.delta = 0.25
    bpy.ops.ed.undo_push(message="settings")
    assert bpy.ops.aov.bake_camera("EXEC_DEFAULT", True) == {"FINISHED"}
    second = pixels(bpy.data.images["AOV"]).copy()
    assert not np.array_equal(first, second)
    bpy.ops.ed.undo()
    assert np.array_equal(pixels(bpy.data.images["AOV"]), first)
    bpy.ops.ed.undo()
    bpy.ops.ed.undo()
    assert "AOV" not in bpy.data.images


def test_vertex_operator_bakes_and_undoes(boxes):
    meshes = [o for o in bpy.context.scene.objects if o.type == "MESH"]
    for obj in bpy.context.scene.objects:
        obj.select_set(obj.type == "MESH")
    bpy.ops.ed.undo_push(message="before")
    assert bpy.ops.aov.bake_vertex("EXEC_DEFAULT", True) == {"FINISHED"}
    for obj in meshes:
        attr = obj.data.color_attributes["AOV"]
        values = np.empty(len(attr.data) * 4, dtype=np.float32)
        attr.data.foreach_get("color", values)
        assert 0.0 <= values.min() and values.max() <= 1.0
    assert min(np.min([d.color[0] for d in o.data.color_attributes["AOV"].data]) for o in meshes) < 0.9
    with pytest.raises(RuntimeError, match="AOV"):  # exists: not replaced unless asked
        bpy.ops.aov.bake_vertex()
    names = [o.name for o in meshes]
    bpy.ops.ed.undo()
    assert all("AOV" not in bpy.data.objects[name].data.color_attributes for name in names)


def test_texture_operator_says_what_to_change(boxes):
    for obj in bpy.context.scene.objects:
        obj.select_set(obj.type == "MESH")
    images = sorted(i.name for i in bpy.data.images)
    bare = [o for o in bpy.context.selected_objects if not o.data.uv_layers]
    assert bare, "the boxes scene has meshes without a UV map"
    layers = {o.name: (sorted(a.name for a in o.data.attributes), len(o.data.uv_layers))
              for o in bpy.context.selected_objects}
    # a clear message that names the object and says what to do; nothing made, nothing changed
    with pytest.raises(RuntimeError, match=r"(?i)object '.+' has no UV map; add one \(UV Editing > Unwrap\)"):
        bpy.ops.aov.bake_texture()
    assert sorted(i.name for i in bpy.data.images) == images
    assert {o.name: (sorted(a.name for a in o.data.attributes), len(o.data.uv_layers))
            for o in bpy.context.selected_objects} == layers
    bpy.ops.object.select_all(action="DESELECT")
    with pytest.raises(RuntimeError, match="select"):
        bpy.ops.aov.bake_texture()


def test_texture_operator_bakes_a_cube(addon):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.mesh.primitive_plane_add(size=6)
    bpy.ops.mesh.primitive_cube_add(size=1, location=(0, 0, 0.5))  # primitives come with UVs
    scene = bpy.context.scene
    scene.aov.texture_size, scene.aov.image_name = 32, "AOV Cube"
    bpy.ops.object.select_all(action="DESELECT")
    bpy.context.object.select_set(True)
    assert bpy.ops.aov.bake_texture() == {"FINISHED"}
    image = bpy.data.images["AOV Cube"]
    assert tuple(image.size) == (32, 32) and image.is_float and image.colorspace_settings.name == "Non-Color"
    assert pixels(image)[..., 3].max() == 1.0


# -- the worker --------------------------------------------------------------------------------

def test_worker_cancel_closes_the_steps():
    from aov_addon.core.worker import BakeCancelled, BakeWorker
    closed = threading.Event()
    started = threading.Event()
    steps_done = []

    def make_steps(_ctx):
        try:
            for i in range(1000):
                started.set()
                steps_done.append(i)
                yield i / 1000, f"step {i}"
                threading.Event().wait(0.01)
        finally:
            closed.set()

    worker = BakeWorker(make_steps).start()
    assert started.wait(30)
    worker.cancel(timeout=30)  # stops after the step it is in
    assert worker.done and closed.is_set() and len(steps_done) < 1000
    with pytest.raises(BakeCancelled):
        worker.outcome()


def test_worker_hands_errors_to_the_caller():
    from aov_addon.core.worker import BakeWorker

    def make_steps(_ctx):
        yield 0.5, "half"
        raise ValueError("broken step")

    worker = BakeWorker(make_steps).start()
    with pytest.raises(ValueError, match="broken step"):
        worker.wait()


def test_eta_text():
    from aov_addon.core.progress import eta_text
    assert "estimating" in eta_text(0.0, 3.0)
    assert eta_text(0.5, 10.0) == "about 10 s left"
    assert eta_text(0.25, 60.0) == "about 3 min left"


# -- files without OpenImageIO -----------------------------------------------------------------

@pytest.mark.parametrize("suffix", [".exr", ".png"])
def test_blender_image_writer_matches_openimageio(addon, tmp_path, suffix):
    from aov_addon.blender import images
    rng = np.random.default_rng(4)
    rgba = rng.random((5, 7, 4), dtype=np.float32)
    rgba[..., 3] = (rgba[..., 3] > 0.5)
    count = len(bpy.data.images)
    path = images._write_with_blender(tmp_path / f"b{suffix}", rgba, "OPEN_EXR" if suffix == ".exr" else "PNG")
    assert len(bpy.data.images) == count
    assert [p.name for p in tmp_path.iterdir()] == [f"b{suffix}"]
    got = read_image(path)
    if suffix == ".exr":
        assert np.array_equal(got, rgba)
    else:  # as OpenImageIO's own preview writer (read back the same way: alpha associated)
        from aov_addon.core import image_io
        reference = read_image(image_io.write_png(tmp_path / "oiio.png", rgba))
        assert np.abs(got - reference).max() <= 1.5 / 255


# -- viewport preview (blender/preview.py; its drawing is tested in test_e2e_viewport.py) -----

def test_preview_toggle_keeps_at_most_one_handler(addon):
    from aov_addon.blender import preview
    scene = bpy.context.scene
    for _ in range(100):
        scene.aov.preview = True
        assert preview.handler_count() == 1
        scene.aov.preview = False
        assert preview.handler_count() == 0
    scene.aov.preview = True
    scene.aov.preview = True
    assert preview.handler_count() == 1
    assert preview.stats["handler_adds"] - preview.stats["handler_removes"] == 1
    assert preview._shader is None and preview._worker is None  # nothing drawn in background mode
    scene.aov.preview = False


def test_preview_survives_file_load_and_unregister_removes_it(boxes, tmp_path):
    from aov_addon.blender import preview
    boxes.aov.preview = True
    path = str(tmp_path / "aov_preview.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path, copy=True)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    assert preview.handler_count() == 0  # the new file does not want it
    bpy.ops.wm.open_mainfile(filepath=path)
    assert bpy.context.scene.aov.preview and preview.handler_count() == 1
    aov_addon.unregister()
    try:
        assert preview.handler_count() == 0 and preview._worker is None
        assert not any(t.name == "aov-preview" for t in threading.enumerate())
    finally:
        aov_addon.register()  # the fixture unregisters


def test_register_with_the_preview_on_leaves_nothing():
    from aov_addon.blender import preview
    before = blender_state()
    for _ in range(10):
        aov_addon.register()
        bpy.context.scene.aov.preview = True
        assert preview.handler_count() == 1
        aov_addon.unregister()
        assert preview.handler_count() == 0
    aov_addon.register()
    bpy.context.scene.aov.preview = False
    aov_addon.unregister()
    assert blender_state() == before


def test_check_against_cycles_reports_and_maps_the_error(boxes):
    """The panel's Check against Cycles: the camera bake and Cycles AO of the same view at the
    Cycles Samples; its numbers are the command line's (blender/jobs.compare_with_cycles), the
    error map is AOV − Cycles, the scene's render settings and the user's Image are left as they were."""
    from aov_addon.blender import operators
    scene = boxes
    scene.aov.check_samples = 32
    scene.aov.falloff = "step"
    before = (scene.render.engine, scene.world.light_settings.distance if scene.world else None,
              scene.render.resolution_x, scene.cycles.samples)
    assert bpy.ops.aov.check_cycles("EXEC_DEFAULT", True) == {"FINISHED"}
    check = dict(operators.last_check)
    assert check["samples"] == 32 and check["pixels"] > 0.5 * 64 * 36
    assert check["rmse"] <= 0.03 and abs(check["bias"]) <= 0.01 and check["rmse_raw"] >= check["rmse"]
    error = pixels(bpy.data.images[operators.CHECK_IMAGE])
    bake = pixels(bpy.data.images[operators.CHECK_BAKE_IMAGE])
    mask = error[..., 3] > 0.5
    assert np.array_equal(error[..., 2][mask], bake[..., 0][mask])
    assert np.abs(error[..., 0] - (error[..., 2] - error[..., 1]))[mask].max() <= 1e-6
    assert (scene.render.engine, scene.world.light_settings.distance if scene.world else None,
            scene.render.resolution_x, scene.cycles.samples) == before
    assert "AOV" not in bpy.data.images        # the panel's own Image target was not written


def test_more_distances_pack_into_the_image_channels(boxes):
    """More Distances: the camera bake's G (and B) channel is the bake at that δ alone."""
    scene = boxes
    scene.aov.delta = 1.0
    scene.aov.more_deltas = (0.5, 2.0, 0.0)
    assert bpy.ops.aov.bake_camera("EXEC_DEFAULT", True) == {"FINISHED"}
    packed = pixels(bpy.data.images["AOV"]).copy()
    scene.aov.more_deltas = (0.0, 0.0, 0.0)
    scene.aov.overwrite = True
    singles = []
    for delta in (1.0, 0.5, 2.0):
        scene.aov.delta = delta
        assert bpy.ops.aov.bake_camera("EXEC_DEFAULT", True) == {"FINISHED"}
        singles.append(pixels(bpy.data.images["AOV"]).copy())
    for i, single in enumerate(singles):
        assert np.array_equal(packed[..., i], single[..., 0]), i
    assert np.array_equal(packed[..., 3], singles[0][..., 3]) and not np.array_equal(packed[..., 0], packed[..., 1])


def test_bakes_at_alternating_distances_repeat_their_bits(boxes):
    """Fifteen camera bakes in one session, the distance changing between them: each distance's
    bakes give the same bits (a shader freed while Blender still held it as bound made a later
    bake's new shader draw with the freed one's program: no occlusion at all)."""
    scene = boxes
    scene.aov.overwrite = True
    first = {}
    for delta in (1.0, 1.0, 0.5, 2.0, 1.0, 0.5, 2.0, 0.5, 1.0, 2.0, 2.0, 0.5, 0.5, 1.0, 1.0):
        scene.aov.delta = delta
        assert bpy.ops.aov.bake_camera("EXEC_DEFAULT", True) == {"FINISHED"}
        bake = pixels(bpy.data.images["AOV"])[..., 0].copy()
        assert bake.min() < 0.9, delta                        # the boxes occlude the floor
        assert np.array_equal(bake, first.setdefault(delta, bake)), delta


def test_check_against_cycles_of_a_vertex_bake(boxes):
    """Check against Cycles with the vertex target: the selected meshes baked as Bake to Vertex
    Colours does, and compared with Cycles' own AO bake of them per vertex; the check's
    temporary attribute is gone afterwards."""
    from aov_addon.blender import operators
    scene = boxes
    scene.aov.target, scene.aov.check_samples, scene.aov.falloff = "VERTEX", 64, "step"
    floor = bpy.data.objects["Floor"]
    for obj in scene.objects:
        obj.select_set(obj is floor)
    assert bpy.ops.aov.check_cycles("EXEC_DEFAULT", True) == {"FINISHED"}
    check = dict(operators.last_check)
    assert check["samples"] == 64 and check["pixels"] == len(floor.data.vertices)
    assert check["rmse"] <= 0.05 and check["cycles_seconds"] > 0
    assert "AOV" in floor.data.color_attributes and len(floor.data.color_attributes) == 1
