"""Runs inside a real Blender GUI with the wheel-free zip (no moderngl): turns the AOV Preview on in
the camera view, waits for its first result and writes the preview module's counters to
WORKDIR/preview.json (test_e2e.py: the Union preview runs the camera pass on the gpu module)."""
import json
import sys
import time

import bpy

OUT = sys.argv[sys.argv.index("--") + 1]
state = {"t": time.time(), "step": 0}


def redraw():
    for win in bpy.context.window_manager.windows:
        for area in win.screen.areas:
            area.tag_redraw()


def step():
    preview = [m for name, m in sys.modules.items() if name.endswith(".aov_addon.blender.preview")]
    if state["step"] == 0:
        bpy.context.scene.aov.preview = True
        for win in bpy.context.window_manager.windows:
            for area in win.screen.areas:
                if area.type == "VIEW_3D":
                    area.spaces[0].region_3d.view_perspective = "CAMERA"
        redraw()
        state["step"] = 1
        return 1.0
    stats = preview[0].stats if preview else {"results": 0, "last_error": "the add-on's preview is not loaded"}
    if stats["results"] == 0 and not stats.get("last_error") and time.time() - state["t"] < 300:
        redraw()
        return 0.5
    with open(OUT, "w") as f:
        json.dump({k: v for k, v in stats.items() if isinstance(v, (int, float, str))}, f)
    bpy.ops.wm.quit_blender()
    return None


bpy.app.timers.register(step, first_interval=2.0)
