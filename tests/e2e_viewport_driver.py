"""Runs inside a real Blender GUI (test_e2e_viewport.py starts it under Xvfb with the extension
enabled): blender boxes.blend --python tests/e2e_viewport_driver.py -- WORKDIR

Puts the 3D viewport in the camera's view (frame centred), writes WORKDIR/view.json (region and
camera frame in screen pixels) and WORKDIR/ready_off, waits for the test's screenshot (off.done),
turns *AOV Preview* on (Device: Blender GPU, the default), waits for its result to be drawn, writes
ready_on, waits for on.done; does the same with Device: Standalone GL (ready_on_moderngl,
on_moderngl.done); then, in a user orthographic view, compares the gpu path's accessibility (read
back from its texture) with the moderngl path's for the same matrices, and once more with the
quadrature rule; moves an object and undoes
it (the preview recomputes, one handler); toggles the preview 100 times and checks that one handler is left (one redraw = one draw call),
times redraws with the preview off and on, bakes the camera pass of the camera (in this Blender, on
a worker thread) at the camera frame's size into WORKDIR/bake.npy, writes WORKDIR/report.json and
quits.
"""
import importlib
import json
import sys
import time
import traceback
from pathlib import Path

import bpy
import numpy as np

WORK = Path(sys.argv[sys.argv.index("--") + 1])
report = {"errors": []}
state = {"phase": "start", "t": time.time()}


def module(name):
    import addon_utils
    mods = [m.__name__ for m in addon_utils.modules() if m.__name__.endswith(".aov")]
    if not mods:
        raise RuntimeError("the aov extension is not enabled")
    return importlib.import_module(mods[0] + ".aov_addon." + name)


def view3d():
    win = bpy.context.window_manager.windows[0]
    for area in win.screen.areas:
        if area.type == "VIEW_3D":
            region = next(r for r in area.regions if r.type == "WINDOW")
            return win, area, region
    raise RuntimeError("no 3D viewport")


def redraw_seconds(iterations=10):
    win, area, region = view3d()
    with bpy.context.temp_override(window=win, area=area, region=region):
        t0 = time.perf_counter()
        bpy.ops.wm.redraw_timer(type="DRAW", iterations=iterations)
        return (time.perf_counter() - t0) / iterations


def setup_view():
    win, area, region = view3d()
    space = area.spaces.active
    space.region_3d.view_perspective = "CAMERA"
    space.show_gizmo = False
    for obj in bpy.context.scene.objects:
        obj.select_set(False)
    with bpy.context.temp_override(window=win, area=area, region=region):
        bpy.ops.view3d.view_center_camera()
    aov = bpy.context.scene.aov
    aov.falloff, aov.preview_scale, aov.preview_intensity = "linear", "2", 1.0
    # the gpu path's checks run the per-object overlap; the union's preview falls back to the
    # standalone worker (phase "union")
    aov.compensation = "objects"


def frame_rect():
    from bpy_extras.view3d_utils import location_3d_to_region_2d
    win, area, region = view3d()
    scene = bpy.context.scene
    cam = scene.camera
    corners = [cam.matrix_world @ v for v in cam.data.view_frame(scene=scene)]
    rv3d = area.spaces.active.region_3d
    pts = np.array([tuple(location_3d_to_region_2d(region, rv3d, c)) for c in corners])
    return {"window_height": win.height, "region": [region.x, region.y, region.width, region.height],
            "frame": [float(pts[:, 0].min()), float(pts[:, 1].min()), float(pts[:, 0].max()),
                      float(pts[:, 1].max())]}


def bake(width, height):
    extract = module("blender.extract")
    props = module("blender.scene_options")
    camera_pass = module("core.camera_pass")
    worker = module("core.worker")
    import dataclasses
    scene = bpy.context.scene
    cam = dataclasses.replace(extract.camera_params(scene), width=width, height=height)
    soup = extract.extract_soup(bpy.context.evaluated_depsgraph_get())
    settings = props.settings_from_scene(scene)
    job = worker.BakeWorker(lambda ctx: camera_pass.CameraPassRenderer(ctx).steps(soup, cam, settings))
    result = job.start().wait()
    np.save(WORK / "bake.npy", result.accessibility)


def drawn_state(preview):
    _win, _area, region = view3d()
    region_state = preview._regions.get(region.as_pointer())
    return region_state if region_state is not None and region_state.texture is not None and \
        region_state.key == region_state.submitted else None


def moderngl_accessibility(soup, cam, settings, scale):
    viewport = module("core.viewport")
    worker = viewport.PreviewWorker()
    try:
        worker.submit(viewport.PreviewJob("check", soup, cam, settings, scale))
        deadline = time.time() + 300
        while time.time() < deadline:
            result = worker.take()
            if result is not None:
                if result.error:
                    raise RuntimeError(result.error)
                return result.accessibility
            time.sleep(0.1)
        raise RuntimeError("the moderngl check did not finish")
    finally:
        worker.stop()


def compare_paths(name):
    """The gpu path's texture of the current view against the moderngl path on the same matrices."""
    preview = module("blender.preview")
    props = module("blender.scene_options")
    extract = module("blender.extract")
    win, area, region = view3d()
    rv3d = area.spaces.active.region_3d
    region_state = drawn_state(preview)
    if region_state is None or not region_state.accessibility:
        raise RuntimeError(f"{name}: no gpu result drawn: {preview.stats}")
    w, h = region_state.size
    buffer = region_state.texture.read()
    report[f"{name}_buffer_dimensions"] = list(buffer.dimensions) if hasattr(buffer.dimensions, "__len__") else buffer.dimensions
    got = np.array(buffer.to_list(), dtype=np.float32).reshape(h, w)[::-1]
    with bpy.context.temp_override(window=win, area=area, region=region):
        cam = preview._camera(bpy.context, region, rv3d)
    scene = bpy.context.scene
    soup = extract.extract_soup(bpy.context.evaluated_depsgraph_get())
    want = moderngl_accessibility(soup, cam, props.settings_from_scene(scene), int(scene.aov.preview_scale))
    np.save(WORK / f"{name}_gpu.npy", got)
    np.save(WORK / f"{name}_moderngl.npy", want)
    varied = want < 0.999
    report[f"{name}_projection"] = cam.projection
    report[f"{name}_mean_abs_diff"] = float(np.abs(got - want).mean())
    report[f"{name}_correlation"] = float(np.corrcoef(got[varied | (got < 0.999)].ravel(),
                                                      want[varied | (got < 0.999)].ravel())[0, 1])
    report[f"{name}_occluded_fraction"] = float(varied.mean())


def step():
    try:
        return _step()
    except Exception:
        report["errors"].append(traceback.format_exc())
        finish()
        return None


def _step():
    phase = state["phase"]
    preview = module("blender.preview")
    if phase == "start":
        setup_view()
        state["phase"] = "off"
        return 1.0
    if phase == "off":
        report["view_off"] = frame_rect()
        report["redraw_off_s"] = redraw_seconds()
        (WORK / "ready_off").write_text("")
        state["phase"] = "wait_off"
        return 0.2
    if phase == "wait_off":
        if not (WORK / "off.done").exists():
            return 0.2
        bpy.context.scene.aov.preview = True
        state.update(phase="computing", started=time.time())
        return 0.2
    if phase in ("computing", "computing_moderngl"):
        suffix = "" if phase == "computing" else "_moderngl"
        if drawn_state(preview) is None:
            if time.time() - state["started"] > 300:
                raise RuntimeError(f"the preview was not drawn in 300 s: {preview.stats}")
            return 0.2
        report[f"preview{suffix}_seconds"] = time.time() - state["started"]
        report[f"preview{suffix}_stats"] = {k: v for k, v in preview.stats.items() if k != "last_stats"}
        report[f"preview{suffix}_last_stats"] = preview.stats["last_stats"]
        report[f"redraw_on{suffix}_s"] = redraw_seconds()  # the cached result: no recomputation
        report[f"updates_after_redraws{suffix}"] = preview.stats["jobs"] + preview.stats["gpu_updates"]
        report[f"view_on{suffix}"] = frame_rect()
        (WORK / f"ready_on{suffix}").write_text("")
        state["phase"] = f"wait_on{suffix}"
        return 0.5
    if phase == "wait_on":
        if not (WORK / "on.done").exists():
            return 0.2
        bpy.context.scene.aov.preview_path = "MODERNGL"
        state.update(phase="computing_moderngl", started=time.time())
        return 0.2
    if phase == "wait_on_moderngl":
        if not (WORK / "on_moderngl.done").exists():
            return 0.2
        bpy.context.scene.aov.preview_path = "GPU"
        state.update(phase="back_to_gpu", started=time.time())
        return 0.2
    if phase == "back_to_gpu":
        if drawn_state(preview) is None or not drawn_state(preview).accessibility:
            if time.time() - state["started"] > 300:
                raise RuntimeError(f"the gpu path did not draw again: {preview.stats}")
            return 0.2
        compare_paths("camera")
        # a user orthographic view from the front, computed by the gpu path, against moderngl
        _win, area, _region = view3d()
        rv3d = area.spaces.active.region_3d
        rv3d.view_perspective = "ORTHO"
        rv3d.view_rotation = (0.8, 0.45, 0.2, 0.35)
        rv3d.view_distance = 14.0
        rv3d.view_location = (0.0, 0.0, 0.5)
        state.update(phase="ortho", started=time.time())
        return 0.5
    if phase == "ortho":
        if drawn_state(preview) is None or not rv3d_is_ortho():
            if time.time() - state["started"] > 300:
                raise RuntimeError(f"the ortho view was not drawn: {preview.stats}")
            return 0.2
        compare_paths("ortho")
        # the quadrature rule: its Gauss-Legendre nodes as push-constant arrays
        aov = bpy.context.scene.aov
        state["rule"] = aov.rule
        aov.rule = "quadrature"
        state.update(phase="quadrature", started=time.time())
        return 0.5
    if phase == "quadrature":
        if drawn_state(preview) is None or not drawn_state(preview).accessibility:
            if time.time() - state["started"] > 300:
                raise RuntimeError(f"the quadrature rule was not drawn: {preview.stats}")
            return 0.2
        compare_paths("quadrature")
        bpy.context.scene.aov.rule = state["rule"]
        # an edit and its undo: each recomputes the preview, one handler stays
        before = preview.stats["gpu_updates"]
        obj = next(o for o in bpy.context.scene.objects if o.type == "MESH" and o.name != "Floor")
        report["undo_object"] = obj.name
        report["undo_original_z"] = obj.location.z
        bpy.ops.ed.undo_push(message="AOV test: before the move")
        obj.location.z += 0.5
        bpy.ops.ed.undo_push(message="AOV test: move")
        state.update(phase="moved", started=time.time(), before=before, obj=obj.name)
        return 0.5
    if phase == "moved":
        if preview.stats["gpu_updates"] == state["before"] or drawn_state(preview) is None:
            if time.time() - state["started"] > 300:
                raise RuntimeError(f"the move was not recomputed: {preview.stats}")
            return 0.2
        win, area, region = view3d()
        with bpy.context.temp_override(window=win, area=area, region=region):
            bpy.ops.ed.undo()
        state.update(phase="undone", started=time.time(), before=preview.stats["gpu_updates"])
        return 0.5
    if phase == "undone":
        if preview.stats["gpu_updates"] == state["before"] or drawn_state(preview) is None:
            if time.time() - state["started"] > 300:
                raise RuntimeError(f"the undo was not recomputed: {preview.stats}")
            return 0.2
        report["undo_location_z"] = bpy.context.scene.objects[state["obj"]].location.z
        report["handlers_after_undo"] = preview.handler_count()
        report["gpu_fallback"] = preview.stats["gpu_fallback"]
        bpy.context.scene.aov.compensation = "union"
        state.update(phase="union", started=time.time(), before=preview.stats["jobs"])
        return 0.5
    if phase == "union":
        if preview.stats["jobs"] == state["before"] or drawn_state(preview) is None:
            if time.time() - state["started"] > 300:
                raise RuntimeError(f"the union overlap was not previewed: {preview.stats}")
            return 0.2
        report["union_fallback"] = preview.stats["gpu_fallback"]
        report["union_last_path"] = preview.stats["last_stats"].get("path")
        aov = bpy.context.scene.aov
        aov.compensation = "objects"
        most = 0
        for i in range(100):
            aov.preview = not aov.preview
            most = max(most, preview.handler_count())
        aov.preview = True
        report["toggles_max_handlers"] = most
        report["handlers_after_toggles"] = preview.handler_count()
        before = preview.stats["draws"]
        redraw_seconds(iterations=1)
        report["draws_per_redraw"] = preview.stats["draws"] - before
        aov.preview = False
        before = preview.stats["draws"]
        redraw_seconds(iterations=1)
        report["draws_per_redraw_off"] = preview.stats["draws"] - before
        report["handlers_off"] = preview.handler_count()
        x0, y0, x1, y1 = report["view_on"]["frame"]
        bake(max(8, round(x1 - x0)), max(8, round(y1 - y0)))
        finish()
        return None
    return None


def rv3d_is_ortho():
    _win, area, _region = view3d()
    return not area.spaces.active.region_3d.is_perspective


def finish():
    (WORK / "report.json").write_text(json.dumps(report, default=str))
    bpy.ops.wm.quit_blender()


bpy.app.timers.register(step, first_interval=2.0)
