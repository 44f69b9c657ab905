"""Frames per second of the viewport preview's recomputation (what a changed view or scene costs),
at 1280×720 and the preview scales 1, 1/2, 1/4, for the sample scenes and Sibenik.

    .venv/bin/python bench/viewport_fps.py [--scenes boxes,room,sibenik] [--out bench/viewport_fps.md]
    .venv/bin/python bench/viewport_fps.py --gui [--scenes boxes,room,sibenik] [--out bench/viewport_gui.md]

``--gui`` (root: the Blender 4.3 chroot of tests/test_e2e.py, under Xvfb) builds and installs the
extension and runs bench/viewport_gui_driver.py in a real Blender GUI: both preview paths, the gpu
module's (in a draw handler) and the moderngl worker's, on the same views in the same run.

Runs in the pip bpy (background), through the same path as the add-on's preview worker: the scene
camera's view and projection matrices → ``core.viewport.camera_from_matrices`` →
``core.viewport.render_preview`` (the camera pass at 1/scale, the full-resolution G-buffer, the
edge-aware upsampling, read back to numpy) on the standalone moderngl context (llvmpipe here). The
upload of the result as a gpu texture and its draw are timed in the real GUI by
tests/test_e2e_viewport.py (a redraw with and without the preview). Each measurement is the median
of up to 3 runs, the camera orbited by 1° between runs.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

W, H = 1280, 720


def gui(scenes: str, out: str) -> None:
    """Both paths in a real Blender 4.3 GUI under Xvfb (see the module docstring)."""
    work = ROOT / "build" / "bench-gui"
    home = f"/tmp/aov-bench-gui-home-{os.getpid()}"
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    env = {**os.environ, "AOV_HOME": home, "AOV_BIND": str((ROOT.parent / "shared").resolve())}
    root_cmd = ["bash", str(ROOT / "scripts" / "in_blender_root.sh")]
    version = subprocess.run(root_cmd + ["python3", "-c", "import sys; print('%d.%d' % sys.version_info[:2])"],
                             env=env, capture_output=True, text=True, check=True).stdout.strip()
    build = subprocess.run(["bash", str(ROOT / "scripts" / "build_extension.sh"), "--python", version,
                            "--blender-min", "4.2.0", "--out", str(work)], cwd=ROOT, capture_output=True,
                           text=True, check=True)
    zip_path = build.stdout.strip().splitlines()[-1]
    subprocess.run(root_cmd + ["blender", "-b", "--command", "extension", "install-file", "--enable",
                               "-r", "user_default", zip_path], env=env, check=True, capture_output=True)
    read_fd, write_fd = os.pipe()
    xvfb = subprocess.Popen(["Xvfb", "-displayfd", str(write_fd), "-screen", "0", "1600x900x24",
                             "-nolisten", "tcp"], pass_fds=(write_fd,), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    os.close(write_fd)
    with os.fdopen(read_fd) as pipe:
        display = ":" + pipe.readline().strip()
    report = work / "report.json"
    try:
        proc = subprocess.run(root_cmd + ["blender", "-p", "0", "0", "1600", "900", "--python",
                                          str(ROOT / "bench" / "viewport_gui_driver.py"), "--", str(report), scenes],
                              env={**env, "DISPLAY": display}, capture_output=True, text=True, timeout=3600)
    finally:
        xvfb.terminate()
        xvfb.wait(30)
        subprocess.run(["rm", "-rf", home])
    (work / "blender.log").write_text(proc.stdout + proc.stderr)
    data = json.loads(report.read_text())
    if not data["rows"]:
        raise SystemExit("\n".join(data["errors"]) or "no results")
    lines = [f"Blender GPU: {data['gpu_renderer']}; moderngl: {data['rows'][0]['gl_renderer']}", "",
             "| scene | triangles | scale | gpu module s | updates/s | moderngl s | updates/s | gpu vs moderngl: mean diff | p99 | correlation |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in data["rows"]:
        scale = f"1/{r['scale']}" if r["scale"] > 1 else "1"
        lines.append(f"| {r['scene']} | {r['triangles']:,} | {scale} | {r['gpu_s']:.3f} | {1 / r['gpu_s']:.2f} | "
                     f"{r['moderngl_s']:.3f} | {1 / r['moderngl_s']:.2f} | {r['mean_abs_diff']:.5f} | "
                     f"{r['p99_abs_diff']:.4f} | {r['correlation']:.4f} |")
    lines += ["", "Runs per cell (after one warm-up): " + ", ".join(
        f"{r['scene']} 1/{r['scale']}: {r['runs']}" for r in data["rows"])]
    Path(out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    if data["errors"]:
        raise SystemExit("\n".join(data["errors"]))


def load(name):
    if name == "sibenik":
        from tests.scenes import load_sibenik
        return load_sibenik(W, H)
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "sample_blends" / f"{name}.blend"))
    return bpy.context.scene


def orbit(matrix, degrees):
    a = np.radians(degrees)
    rz = np.array([[np.cos(a), -np.sin(a), 0, 0], [np.sin(a), np.cos(a), 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    return rz @ matrix


def readback_seconds(renderer):
    ctx = renderer.ctx
    texs = [ctx.texture((W, H), 4, dtype="f4"), ctx.texture((W, H), 4, dtype="f4"),
            ctx.texture((W, H), 1, dtype="f4")]
    ctx.finish()
    t0 = time.perf_counter()
    for _ in range(5):
        for t in texs:
            t.read()
    seconds = (time.perf_counter() - t0) / 5
    for t in texs:
        t.release()
    return seconds


def main(argv=None):
    parser = argparse.ArgumentParser()
    parser.add_argument("--scenes", default="boxes,room,sibenik")
    parser.add_argument("--out", default=None)
    parser.add_argument("--gui", action="store_true", help="both paths in a real Blender GUI (root)")
    args = parser.parse_args(argv)
    if args.gui:
        return gui(args.scenes, args.out or str(ROOT / "bench" / "viewport_gui.md"))
    args.out = args.out or str(ROOT / "bench" / "viewport_fps.md")
    global bpy, camera_params, extract_soup, camera_model, BakeSettings, camera_from_matrices, render_preview
    import bpy
    from aov_addon.blender.extract import camera_params, extract_soup
    from aov_addon.core import camera as camera_model
    from aov_addon.core.camera_pass import CameraPassRenderer
    from aov_addon.core.settings import BakeSettings
    from aov_addon.core.viewport import camera_from_matrices, render_preview
    renderer = CameraPassRenderer()
    rows = []
    for name in args.scenes.split(","):
        scene = load(name)
        t0 = time.perf_counter()
        soup = extract_soup(bpy.context.evaluated_depsgraph_get())
        extract_s = time.perf_counter() - t0
        base = camera_params(scene)
        base_view = camera_model.camera_from_world(base)
        settings = BakeSettings(float(scene.get("aov_delta", 1.0)), "linear")
        for scale in (1, 2, 4):
            times, last = [], {}
            for run in range(4):
                view = orbit(base_view, run)
                cam0 = type(base)(**{**base.__dict__, "width": W, "height": H})
                proj = camera_model.projection_matrix(cam0).astype(np.float32)
                cam = camera_from_matrices(view, proj, W, H, clip_end=cam0.clip_end)
                t = time.perf_counter()
                _acc, last = render_preview(renderer, soup, cam, settings, scale)
                times.append(time.perf_counter() - t)
                if times[-1] > 8 and run >= 1:
                    break
            times = times[1:] if len(times) > 1 else times   # the first run compiles programs
            s = statistics.median(times)
            up = last.get("seconds_readback", 0.0)
            gfull = last.get("seconds_gbuffer_full_and_upsample", 0.0)
            rows.append((name, int(soup.valid.sum()), f"1/{scale}" if scale > 1 else "1", s, 1 / s,
                         last.get("coarse_seconds_volumes", last.get("seconds_volumes", 0.0)), gfull, up,
                         extract_s))
            print(rows[-1], flush=True)
    rb = readback_seconds(renderer)
    lines = [f"Renderer: {renderer.renderer}", "",
             "| scene | triangles | scale | seconds per update | updates/s | prisms s | fine G-buffer + upsample s | readback s | extract s |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        lines.append(f"| {r[0]} | {r[1]:,} | {r[2]} | {r[3]:.3f} | {r[4]:.2f} | {r[5]:.3f} | {r[6]:.3f} | {r[7]:.3f} | {r[8]:.3f} |")
    lines += ["", f"Readback of two RGBA32F and one R32F 1280×720 textures: {rb * 1000:.1f} ms"]
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
