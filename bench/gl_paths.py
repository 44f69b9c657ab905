"""Seconds per bake of each GL path (Blender's gpu module, moderngl) and how far apart they are.

    .venv313/bin/python bench/gl_paths.py            # writes bench/gl_paths.md and .json

Runs in a Python whose bpy has ``gpu.init()`` (pip bpy 5.x: ``.venv313``). Each path runs in a
process of its own (one process cannot hold Blender's GPU context and a standalone moderngl one on
the same thread): the scene is loaded, the job prepared once, baked once to compile the shaders,
then RUNS times; the median is reported. Cases: Sibenik 320×180 camera (needs ../shared/scenes) on
both union routes (image atomics, the default on both paths where they run; the gather, where a
gpu module has none: ``AOV_GPU_ATOMICS=0``), the room's every-vertex bake and its floor texture at
256² (sample_blends/room.blend).
"""
from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RUNS = 5
CASES = ("sibenik_camera_320x180", "room_vertex", "room_texture_256")


def _scene(case: str):
    import bpy
    import numpy as np
    sys.path.insert(0, str(ROOT / "tests"))
    from aov_addon.core.options import CameraTarget, TextureTarget, VertexTarget
    if case.startswith("sibenik"):
        import scenes
        scenes.load_sibenik(320, 180)
        return CameraTarget(width=320, height=180, out=Path("/tmp/aov_gl_paths.exr"))
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "sample_blends" / "room.blend"), load_ui=False)
    meshes = tuple(o.name for o in bpy.data.objects if o.type == "MESH")
    if case == "room_vertex":
        return VertexTarget(objects=meshes)
    me = bpy.data.objects["Floor"].data  # a planar UV map from above
    layer = me.uv_layers.new(name="UVMap")
    corner = np.array([loop.vertex_index for loop in me.loops])
    co = np.array([v.co[:] for v in me.vertices])[corner][:, :2]
    layer.uv.foreach_set("vector", ((co - co.min(0)) / (co.max(0) - co.min(0))).astype(np.float32).ravel())
    return TextureTarget(objects=("Floor",), size=256, out=Path("/tmp/aov_gl_paths_tex.exr"))


def one_path(case: str, path: str) -> dict:
    """In this process: the case baked on ``path``; its seconds and values."""
    import bpy
    import numpy as np
    sys.path.insert(0, str(ROOT))
    from aov_addon.blender import gl_device, jobs
    from aov_addon.core.options import KernelOptions
    from aov_addon.core.steps import drive
    target = _scene(case)
    settings = KernelOptions().settings(jobs.scene_delta(bpy.context.scene))
    if path.startswith("gpu"):
        assert not gl_device.gpu_module_reason()
    if path == "moderngl_gather":  # moderngl without image atomics: the camera's gather route
        from aov_addon.core.camera_pass import CameraPassRenderer
        CameraPassRenderer.image_atomics = property(lambda self: False)
    if path == "gpu_gather":  # a gpu module without image atomics (Vulkan, Metal)
        import os
        os.environ["AOV_GPU_ATOMICS"] = "0"
    ctx = gl_device.create(path.split("_")[0])
    job = jobs.prepare(bpy.context, target, settings)
    seconds, result = [], None
    for run in range(RUNS + 1):
        t0 = time.perf_counter()
        result = drive(job.make_steps(ctx))
        if run:  # the first compiles the shaders
            seconds.append(time.perf_counter() - t0)
    values = _values(result)
    return {"case": case, "path": path, "seconds": seconds, "median": statistics.median(seconds),
            "values": values.tolist(), "renderer": ctx.info.get("GL_RENDERER", "?")}


def _values(result):
    import numpy as np
    if hasattr(result, "accessibility"):
        return np.asarray(result.accessibility, dtype=np.float64).ravel()
    parts = result[0] if isinstance(result, tuple) else result
    return np.concatenate([np.ravel(getattr(p, "corner", getattr(p, "accessibility", p))) for p in parts])


def main() -> int:
    import numpy as np
    rows = []
    for case in CASES:
        if case.startswith("sibenik") and not (ROOT.parent / "shared" / "scenes").is_dir():
            print(f"{case}: skipped (no ../shared/scenes)")
            continue
        got = {}
        routes = (("atomics", "gpu", "moderngl"), ("gather", "gpu_gather", "moderngl_gather")) \
            if "camera" in case else (("", "gpu", "moderngl"),)
        for path in [p for _route, *pair in routes for p in pair]:
            out = subprocess.run([sys.executable, __file__, "--one", case, path], capture_output=True,
                                 text=True, check=True)
            got[path] = json.loads(out.stdout.strip().splitlines()[-1])
        for route, gpu_path, gl_path in routes:
            diff = np.abs(np.array(got[gpu_path]["values"]) - np.array(got[gl_path]["values"]))
            # against moderngl's default (its atomics route): what a user of each path gets
            default = np.abs(np.array(got[gpu_path]["values"]) - np.array(got["moderngl"]["values"]))
            rows.append({"case": case + (f" ({route} route)" if route else ""), "gpu": got[gpu_path]["median"],
                         "moderngl": got[gl_path]["median"], "max_diff": float(diff.max()),
                         "p99_diff": float(np.percentile(diff, 99)), "over_1e-4": int((diff > 1e-4).sum()),
                         "vs_default_max_diff": float(default.max()), "values": len(diff),
                         "renderer": got["gpu"]["renderer"]})
            print(rows[-1])
    (ROOT / "bench" / "gl_paths.json").write_text(json.dumps(rows, indent=1) + "\n")
    lines = [f"# Seconds per bake of each GL path ({RUNS} runs, median; `bench/gl_paths.py`)", "",
             f"Renderer: {rows[0]['renderer'] if rows else '?'}; pip bpy {_bpy_version()}.", "",
             "Each row: both paths on the same route; *max |Δ| against moderngl's default*: the gpu path's "
             "values against moderngl's own route (image atomics for the camera).", "",
             "| case | gpu module (s) | moderngl (s) | gpu ÷ moderngl | max \\|Δ\\| | p99 \\|Δ\\| | \\|Δ\\| > 1e-4 "
             "| max \\|Δ\\| against moderngl's default | values |",
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for r in rows:
        lines.append(f"| {r['case']} | {r['gpu']:.3f} | {r['moderngl']:.3f} | {r['gpu'] / r['moderngl']:.2f} | "
                     f"{r['max_diff']:.1e} | {r['p99_diff']:.1e} | {r['over_1e-4']} | {r['vs_default_max_diff']:.1e} | "
                     f"{r['values']} |")
    (ROOT / "bench" / "gl_paths.md").write_text("\n".join(lines) + "\n")
    return 0


def _bpy_version() -> str:
    out = subprocess.run([sys.executable, "-c", "import bpy; print(bpy.app.version_string)"],
                         capture_output=True, text=True)
    return out.stdout.strip().splitlines()[-1] if out.stdout.strip() else "?"


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "--one":
        print(json.dumps(one_path(sys.argv[2], sys.argv[3])))
        sys.exit(0)
    sys.exit(main())
