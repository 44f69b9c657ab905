"""Runs inside a real Blender GUI (test_e2e.py starts it under Xvfb with the extension enabled):
blender SCENE.blend --enable-event-simulate --python tests/e2e_gui_driver.py -- WORKDIR

Runs each bake operator with INVOKE_DEFAULT (the modal path), then one that it cancels with a
simulated Esc, shows the AOV sidebar tab, writes WORKDIR/gui.json (and each result as .npy), waits
for the test to take its screenshot (WORKDIR/shot.done) and quits.
"""
import json
import sys
import time
import traceback
from pathlib import Path

import bpy
import numpy as np

WORK = Path(sys.argv[sys.argv.index("--") + 1])
report = {"steps": [], "errors": []}
state = {"phase": "start", "t": time.time(), "progress_seen": 0}


def addon_operators():
    import addon_utils
    mods = [m.__name__ for m in addon_utils.modules() if m.__name__.endswith(".aov")]
    report["addon_module"] = mods
    return mods


def view3d():
    win = bpy.context.window_manager.windows[0]
    for area in win.screen.areas:
        if area.type == "VIEW_3D":
            region = next(r for r in area.regions if r.type == "WINDOW")
            return win, area, region
    raise RuntimeError("no 3D viewport")


def show_panel():
    win, area, _region = view3d()
    space = area.spaces.active
    space.show_region_ui = True
    sidebar = next(r for r in area.regions if r.type == "UI")
    try:
        sidebar.active_panel_category = "AOV"
    except (AttributeError, TypeError) as error:  # read-only in some versions
        report["tab"] = f"could not select the tab: {error}"
    for other in win.screen.areas:
        other.tag_redraw()


def invoke(idname):
    win, area, region = view3d()
    module, name = idname.split(".")
    op = getattr(getattr(bpy.ops, module), name)
    with bpy.context.temp_override(window=win, area=area, region=region):
        return op("INVOKE_DEFAULT")


def running():
    import importlib
    ops = importlib.import_module(report["addon_module"][0] + ".aov_addon.blender.operators")
    return ops.bake_running()


def save_image(name, path):
    image = bpy.data.images[name]
    w, h = image.size
    px = np.empty(w * h * 4, dtype=np.float32)
    image.pixels.foreach_get(px)
    np.save(path, px.reshape(h, w, 4)[::-1])


PLAN = []  # (label, setup, operator, check)


def setup_camera():
    aov = bpy.context.scene.aov
    aov.use_scene_resolution = False
    aov.width, aov.height = 64, 36
    aov.image_name, aov.overwrite, aov.falloff = "AOV Camera", False, "linear"
    aov.bent_normals = True
    aov.target = "CAMERA"


def check_camera():
    import importlib
    assert "AOV Camera" in bpy.data.images, "no camera image"
    assert "AOV Camera Bent" in bpy.data.images, "no bent normals image"
    save_image("AOV Camera", WORK / "gui_camera.npy")
    save_image("AOV Camera Bent", WORK / "gui_camera_bent.npy")
    prefs = importlib.import_module(report["addon_module"][0] + ".aov_addon.blender.preferences")
    report["camera_backend"] = prefs.last_renderer["backend"]  # "gpu": Blender's gpu module ran it


def setup_own():
    """The object panel's Distance Scale and Falloff on BoxLarge, the scene's Levels of Detail."""
    setup_camera()
    obj = bpy.data.objects["BoxLarge"]
    obj.aov.distance_scale, obj.aov.falloff = 1.6, "STEP"
    aov = bpy.context.scene.aov
    aov.lod, aov.image_name = "on", "AOV Own"


def check_own():
    assert "AOV Own" in bpy.data.images, "no image of the bake with the objects' own settings"
    save_image("AOV Own", WORK / "gui_own.npy")
    obj = bpy.data.objects["BoxLarge"]
    assert abs(obj["aov_distance_scale"] - 1.6) < 1e-6 and obj["aov_falloff"] == "STEP"
    obj.aov.distance_scale, obj.aov.falloff = 1.0, "SCENE"
    bpy.context.scene.aov.lod = "auto"


def setup_cancel():
    aov = bpy.context.scene.aov
    aov.width, aov.height = 1920, 1080
    aov.image_name = "AOV Cancelled"


def check_cancel():
    assert "AOV Cancelled" not in bpy.data.images, "the cancelled bake left an image"
    assert "AOV Cancelled Bent" not in bpy.data.images, "the cancelled bake left a bent normals image"


def selected_meshes():
    for obj in bpy.context.scene.objects:
        obj.select_set(obj.type == "MESH")


def setup_vertex():
    selected_meshes()
    aov = bpy.context.scene.aov
    aov.attribute, aov.target = "AOV", "VERTEX"


def check_vertex():
    meshes = [o for o in bpy.context.scene.objects if o.type == "MESH"]
    assert all("AOV" in o.data.color_attributes for o in meshes), "no colour attribute"
    assert all("AOV_Bent" in o.data.color_attributes for o in meshes), "no bent normals attribute"
    values = {}
    for o in meshes:
        attr = o.data.color_attributes["AOV"]
        v = np.empty(len(attr.data) * 4, dtype=np.float32)
        attr.data.foreach_get("color", v)
        values[o.name] = v.reshape(-1, 4)[:, 0]
    np.savez(WORK / "gui_vertex.npz", **values)


def setup_texture():
    obj = bpy.data.objects["BoxLarge"]
    for other in bpy.context.scene.objects:
        other.select_set(other is obj)
    bpy.context.view_layer.objects.active = obj
    win, area, region = view3d()
    with bpy.context.temp_override(window=win, area=area, region=region, active_object=obj,
                                   object=obj, selected_objects=[obj], edit_object=obj):
        bpy.ops.object.mode_set(mode="EDIT")
        bpy.ops.mesh.select_all(action="SELECT")
        bpy.ops.uv.smart_project()
        bpy.ops.object.mode_set(mode="OBJECT")
    aov = bpy.context.scene.aov
    aov.image_name, aov.texture_size, aov.target = "AOV Texture", 64, "TEXTURE"


def check_texture():
    assert "AOV Texture" in bpy.data.images, "no texture image"
    save_image("AOV Texture", WORK / "gui_texture.npy")


def targets_available():
    import importlib.util
    return importlib.util.find_spec(report["addon_module"][0] + ".aov_addon.blender.jobs") is not None


def step():
    try:
        return _step()
    except Exception:
        report["errors"].append(traceback.format_exc())
        finish()
        return None


def _step():
    phase = state["phase"]
    if phase == "start":
        if not addon_operators():
            raise RuntimeError("the aov extension is not enabled")
        PLAN.append(("camera", setup_camera, "aov.bake_camera", check_camera, False))
        PLAN.append(("own", setup_own, "aov.bake_camera", check_own, False))
        PLAN.append(("cancel", setup_cancel, "aov.bake_camera", check_cancel, True))
        if targets_available():
            PLAN.append(("vertex", setup_vertex, "aov.bake_vertex", check_vertex, False))
            PLAN.append(("texture", setup_texture, "aov.bake_texture", check_texture, False))
        show_panel()
        state["phase"] = "next"
        return 0.5
    if phase == "next":
        if not PLAN:
            setup_camera()
            show_panel()
            (WORK / "gui.json").write_text(json.dumps(report))
            state["phase"] = "screenshot"
            return 0.5
        label, setup, idname, check, cancel = PLAN[0]
        setup()
        result = invoke(idname)
        report["steps"].append({"label": label, "invoke": sorted(result), "t": time.time()})
        if cancel:  # queued now, before the bake's first timer event
            win, _area, _region = view3d()
            win.event_simulate(type="ESC", value="PRESS")
            win.event_simulate(type="ESC", value="RELEASE")
        state.update(phase="wait", started=time.time())
        return 0.05
    if phase == "wait":
        label, _setup, _idname, check, cancel = PLAN[0]
        if running():
            if time.time() - state["started"] > 60:
                raise RuntimeError(f"{label} bake did not finish in 60 s")
            return 0.1
        check()
        report["steps"][-1]["seconds"] = time.time() - state["started"]
        PLAN.pop(0)
        state["phase"] = "next"
        return 0.2
    if phase == "screenshot":
        if (WORK / "shot.done").exists() or time.time() - state["t"] > 600:
            finish()
            return None
        return 0.2
    return None


def finish():
    (WORK / "gui.json").write_text(json.dumps(report))
    bpy.ops.wm.quit_blender()


bpy.app.timers.register(step, first_interval=2.0)
