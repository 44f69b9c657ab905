"""*AOV Preview* in a real Blender 4.3 GUI under Xvfb (the chroot of test_e2e.py, llvmpipe).

sample_blends/boxes.blend from the camera's view: screenshots with the preview off and on, on with
each device (Blender's gpu module, the default, and the standalone moderngl context); for each, the
darkening ratio on/off inside the camera frame correlates ≥ 0.9 with the camera pass baked (in the
same Blender) from the scene's camera at the frame's size and resampled to the screen; in the camera
view and in a user orthographic view (there also with the quadrature rule) the gpu path's
accessibility equals the moderngl path's for the same matrices (mean difference ≤ 0.01); an edit and its undo each recompute it; no Python or GPU
error is printed and the gpu path never falls back; toggling 100 times leaves one handler (one redraw calls it once) and toggling
off leaves none; redrawing an unchanged view starts no new computation.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import time

import numpy as np
import pytest

import claims
from tests.test_e2e import SAMPLES, ROOT, WORK, blender_root, in_root, installed, python_errors, start_xvfb, xwd_to_rgb  # noqa: F401

pytestmark = pytest.mark.e2e

GPU_ERROR = re.compile(r"GPUShader|shader.*(error|failed)|^AOV preview: |ERROR \(gpu", re.I | re.M)


def wait_for(path, blender, deadline):
    while not path.exists():
        assert blender.poll() is None, blender.stdout.read()
        assert time.time() < deadline, f"the driver did not write {path.name}"
        time.sleep(0.2)


def test_viewport_preview_matches_the_bake(installed):
    from aov_addon.core import image_io

    xvfb, display = start_xvfb()
    work = WORK / "viewport"
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    blender = None
    shots = {}
    try:
        blender = in_root("blender", "-p", "0", "0", "1600", "900", SAMPLES / "boxes.blend",
                          "--python", ROOT / "tests" / "e2e_viewport_driver.py", "--", work,
                          env={"DISPLAY": display}, background=True)
        deadline = time.time() + 900
        for name in ("off", "on", "on_moderngl"):
            wait_for(work / f"ready_{name}", blender, deadline)
            time.sleep(1.0)  # the frame after the driver's last change
            shot = subprocess.run(["xwd", "-root", "-silent", "-display", display],
                                  capture_output=True, timeout=60)
            assert shot.returncode == 0, shot.stderr
            shots[name] = xwd_to_rgb(shot.stdout).astype(np.float64)
            (work / f"{name}.done").write_text("")
        output, _ = blender.communicate(timeout=600)
    finally:
        if blender is not None and blender.poll() is None:
            blender.kill()
        xvfb.terminate()
        xvfb.wait(30)
    shutil.copytree(work, ROOT / "build" / "e2e-viewport-last", dirs_exist_ok=True)
    report = json.loads((work / "report.json").read_text())
    assert report["errors"] == [], "\n".join(report["errors"]) + output[-6000:]
    assert not python_errors(output), output
    # the one expected fallback: the union overlap previews on the worker, said once
    union_line = "AOV preview: the Union overlap ORs ray masks with image atomics"
    assert output.count(union_line) == 1, output
    assert not GPU_ERROR.search("\n".join(l for l in output.splitlines() if union_line not in l)), output
    assert report["toggles_max_handlers"] <= 1 and report["handlers_after_toggles"] == 1
    assert report["draws_per_redraw"] == 1 and report["draws_per_redraw_off"] == 0
    assert report["handlers_off"] == 0
    # the gpu path drew "on", the worker "on_moderngl"; redraws of an unchanged view recompute nothing
    assert report["preview_stats"]["gpu_updates"] >= 1 and report["preview_stats"]["jobs"] == 0
    assert report["preview_last_stats"]["path"] == "gpu"
    assert report["preview_moderngl_stats"]["jobs"] >= 1
    for suffix in ("", "_moderngl"):
        stats = report[f"preview{suffix}_stats"]
        assert stats["jobs"] + stats["gpu_updates"] == report[f"updates_after_redraws{suffix}"]
    assert report["gpu_fallback"] == ""
    # the union overlap (image atomics) previews on the standalone worker, saying so once
    assert "standalone GL" in report["union_fallback"] and report["union_last_path"] != "gpu"
    assert abs(report["undo_location_z"] - report["undo_original_z"]) < 1e-6
    assert report["handlers_after_undo"] == 1

    # the camera frame in screen pixels (Blender's window coordinates grow upwards)
    view = report["view_on"]
    assert view == report["view_off"] == report["view_on_moderngl"]
    rx, ry, _rw, _rh = view["region"]
    x0, y0, x1, y1 = view["frame"]
    height = view["window_height"]
    bake = np.load(work / "bake.npy")                      # rows top to bottom
    bh, bw = bake.shape
    margin = 3
    cols = np.arange(int(np.ceil(x0)) + margin, int(np.floor(x1)) - margin)
    rows = np.arange(int(np.ceil(y0)) + margin, int(np.floor(y1)) - margin)   # region y, upwards
    bx = np.clip(((cols + 0.5 - x0) / (x1 - x0) * bw).astype(int), 0, bw - 1)
    by = np.clip(((y1 - (rows + 0.5)) / (y1 - y0) * bh).astype(int), 0, bh - 1)
    screen_rows = height - 1 - (ry + rows)
    screen_cols = rx + cols
    off = shots["off"][screen_rows][:, screen_cols].mean(axis=-1)
    expected = bake[by][:, bx]
    lit = off > 20
    correlations = {}
    for name in ("on", "on_moderngl"):
        on = shots[name][screen_rows][:, screen_cols].mean(axis=-1)
        ratio = np.where(lit, on / np.maximum(off, 1), 1.0)
        correlations[name] = np.corrcoef(ratio[lit], expected[lit])[0, 1]
        img = np.clip(ratio, 0, 1).astype(np.float32)
        image_io.write_png(work / f"ratio_{name}.png", np.dstack([img, img, img, np.ones_like(img)]))
        assert (on <= off + 2).mean() > 0.99, f"the preview ({name}) brightened the viewport"
    (work / "correlation.txt").write_text(json.dumps(correlations) + "\n")
    print("correlations", correlations)
    img = expected.astype(np.float32)
    image_io.write_png(work / "bake_resampled.png", np.dstack([img, img, img, np.ones_like(img)]))
    shutil.copytree(work, ROOT / "build" / "e2e-viewport-last", dirs_exist_ok=True)
    assert lit.mean() > 0.5
    for name, r in correlations.items():
        assert r >= claims.limit("e2e_viewport.correlation"), f"correlation ({name}) {r:.4f}; report {report}"
    limits = {"camera": claims.limit("e2e_viewport.camera"), "ortho": claims.limit("e2e_viewport.ortho"),
              "quadrature": claims.limit("e2e_viewport.ortho")}
    for name, projection in (("camera", "PERSP"), ("ortho", "ORTHO"), ("quadrature", "ORTHO")):
        assert report[f"{name}_projection"] == projection
        assert report[f"{name}_mean_abs_diff"] <= limits[name], {k: v for k, v in report.items() if k.startswith(name)}
        assert report[f"{name}_occluded_fraction"] > 0.02, report
