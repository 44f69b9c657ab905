"""Runs inside a real Blender GUI (``bench/viewport_fps.py --gui`` starts it under Xvfb with the
extension installed): blender --python bench/viewport_gui_driver.py -- OUT.json SCENES

Per scene (a sample .blend, or ``sibenik`` built by tests/scenes.py) and preview scale 1, 2, 4: the
scene camera's view at 1280×720 (orbited 1° between runs), computed by the preview's two paths in
this Blender: the gpu module (``blender.gpu_preview``, inside a POST_PIXEL draw handler that one
``wm.redraw_timer`` redraw calls; timed to the GPU's end by one texel read back) and the moderngl
worker (``core.viewport.PreviewWorker``, submit to result). The first run of each is a warm-up
(shader builds) and not counted; the median of the rest. Also the gpu result's mean difference
from and correlation with the moderngl result of the same view (the baked camera pass at scale 1).
Writes OUT.json and quits.
"""
import importlib
import json
import statistics
import sys
import time
import traceback
from pathlib import Path

import bpy
import numpy as np

ARGS = sys.argv[sys.argv.index("--") + 1:]
OUT = Path(ARGS[0])
SCENES = ARGS[1].split(",")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
W, H = 1280, 720
RUNS = 4
results = {"rows": [], "errors": []}
_job = {}


def module(name):
    import addon_utils
    mods = [m.__name__ for m in addon_utils.modules() if m.__name__.endswith(".aov")]
    return importlib.import_module(mods[0] + ".aov_addon." + name)


def view3d():
    win = bpy.context.window_manager.windows[0]
    for area in win.screen.areas:
        if area.type == "VIEW_3D":
            return win, area, next(r for r in area.regions if r.type == "WINDOW")
    raise RuntimeError("no 3D viewport")


def _handler():
    if not _job or "done" in _job:
        return
    try:
        t0 = time.perf_counter()
        frame = _job["core"].prepare(_job["soup"], _job["view"], _job["proj"], W, H, _job["settings"],
                                     clip_end=_job["clip_end"])
        t1 = time.perf_counter()
        texture, stats = _job["renderer"].render(frame, _job["settings"], _job["scale"])
        _job["seconds"] = time.perf_counter() - t0
        _job["seconds_prepare"] = t1 - t0
        _job["stats"] = stats
        if _job.get("read"):
            _job["acc"] = np.array(texture.read().to_list(), dtype=np.float32).reshape(H, W)[::-1]
    except Exception:
        _job["error"] = traceback.format_exc()
    _job["done"] = True


def gpu_update(**job):
    _job.clear()
    _job.update(job)
    win, area, region = view3d()
    with bpy.context.temp_override(window=win, area=area, region=region):
        bpy.ops.wm.redraw_timer(type="DRAW", iterations=1)
    if "error" in _job:
        raise RuntimeError(_job["error"])
    if "done" not in _job:
        raise RuntimeError("the draw handler did not run")
    return dict(_job)


def moderngl_update(worker, viewport, soup, cam, settings, scale):
    t0 = time.perf_counter()
    worker.submit(viewport.PreviewJob(time.time(), soup, cam, settings, scale))
    while True:
        result = worker.take()
        if result is not None:
            break
        time.sleep(0.01)
    if result.error:
        raise RuntimeError(result.error)
    return time.perf_counter() - t0, result


def orbit(matrix, degrees):
    a = np.radians(degrees)
    rz = np.array([[np.cos(a), -np.sin(a), 0, 0], [np.sin(a), np.cos(a), 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    return rz @ matrix


def bench_scene(name):
    extract = module("blender.extract")
    camera = module("core.camera")
    viewport = module("core.viewport")
    core = module("core.gpu_preview")
    settings_mod = module("core.settings")
    renderer = module("blender.gpu_preview").GpuPreviewRenderer()
    if name == "sibenik":
        # tests.scenes.load_sibenik, but keeping the window and the extension (no factory reset)
        from tests import scenes
        bpy.ops.wm.open_mainfile(filepath=str(ROOT / "sample_blends" / "boxes.blend"))
        for obj in list(bpy.data.objects):
            bpy.data.objects.remove(obj)
        win, area, region = view3d()
        with bpy.context.temp_override(window=win, area=area, region=region):
            bpy.ops.wm.obj_import(filepath=str(scenes.scene_path("sibenik")), forward_axis="NEGATIVE_Z",
                                  up_axis="Y")
        scene = scenes._setup(bpy.context.scene, W, H, scenes.SIBENIK_DELTA, scenes.SIBENIK_CAMERA,
                              clip=(0.05, 200.0))
    else:
        bpy.ops.wm.open_mainfile(filepath=str(ROOT / "sample_blends" / f"{name}.blend"))
        scene = bpy.context.scene
    t0 = time.perf_counter()
    soup = extract.extract_soup(bpy.context.evaluated_depsgraph_get())
    extract_s = time.perf_counter() - t0
    import dataclasses
    base = dataclasses.replace(extract.camera_params(scene), width=W, height=H)
    settings = settings_mod.BakeSettings(float(scene.get("aov_delta", 1.0)), "linear")
    worker = viewport.PreviewWorker()
    try:
        for scale in (1, 2, 4):
            gpu_s, mgl_s, row = [], [], {}
            for run in range(RUNS):
                view = orbit(camera.camera_from_world(base), run)
                proj = camera.projection_matrix(base).astype(np.float32)
                cam = viewport.camera_from_matrices(view, proj, W, H, clip_end=base.clip_end)
                last = run == RUNS - 1 or (run >= 2 and gpu_s[-1] > 8)
                g = gpu_update(core=core, renderer=renderer, soup=soup, view=view, proj=proj,
                               settings=settings, scale=scale, clip_end=base.clip_end, read=last)
                m, result = moderngl_update(worker, viewport, soup, cam, settings, scale)
                if run:
                    gpu_s.append(g["seconds"])
                    mgl_s.append(m)
                if last:
                    if "acc" not in g:
                        raise RuntimeError(f"no readback: {sorted(g)}")
                    diff = np.abs(g["acc"] - result.accessibility)
                    varied = (result.accessibility < 0.999) | (g["acc"] < 0.999)
                    row = {"mean_abs_diff": float(diff.mean()), "p99_abs_diff": float(np.quantile(diff, 0.99)),
                           "correlation": float(np.corrcoef(g["acc"][varied], result.accessibility[varied])[0, 1]),
                           "prepare_s": g["seconds_prepare"], "prisms": g["stats"]["prisms"],
                           "groups": g["stats"]["groups"]}
                    break
            row.update(scene=name, triangles=int(soup.valid.sum()), scale=scale,
                       gpu_s=statistics.median(gpu_s), moderngl_s=statistics.median(mgl_s),
                       runs=len(gpu_s), extract_s=extract_s, gl_renderer=worker.gl_renderer)
            results["rows"].append(row)
            print("AOV-BENCH", json.dumps(row), flush=True)
    finally:
        worker.stop()


def main():
    try:
        import gpu
        backend = getattr(gpu.platform, "backend_type_get", lambda: "?")()
        results["gpu_renderer"] = f"{gpu.platform.vendor_get()} {gpu.platform.renderer_get()} ({backend})"
        for name in SCENES:
            bench_scene(name)
    except Exception:
        results["errors"].append(traceback.format_exc())
    OUT.write_text(json.dumps(results, indent=1))
    bpy.ops.wm.quit_blender()
    return None


bpy.types.SpaceView3D.draw_handler_add(_handler, (), "WINDOW", "POST_PIXEL")
bpy.app.timers.register(main, first_interval=2.0, persistent=True)
