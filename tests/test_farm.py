"""The farm jobs (farm/openjd/aov_bake, farm/flamenco/aov_bake.js) and the bake's side of their
contract: `openjd check`; the tasks a job enumerates; a whole local run with `openjd run`; two
workers' disjoint halves at once equal one serial run; a task killed mid-bake leaves nothing
partial and its rerun completes the set; the Flamenco compiler under Node gives the expected
command lines; `bake --report` and `aov collect`."""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

import needs

ROOT = Path(__file__).resolve().parents[1]
TEMPLATE = ROOT / "farm" / "openjd" / "aov_bake" / "template.yaml"
FLAMENCO = ROOT / "farm" / "flamenco" / "aov_bake.js"
SCENES = [str(ROOT / "sample_blends" / "boxes.blend"), str(ROOT / "sample_blends" / "room.blend")]
OPENJD = Path(sys.executable).parent / "openjd"


def job_params(outdir, scenes=SCENES, frames="1-5", chunk=2, width=64, height=36, **more):
    params = {"Scenes": json.dumps(scenes), "Frames": frames, "ChunkSize": str(chunk), "OutDir": str(outdir),
              "Width": str(width), "Height": str(height), "Delta": "1.0", "BakeCommand": "python",
              "Python": sys.executable, "AddonPath": str(ROOT), **more}
    return [arg for key, value in params.items() for arg in ("-p", f"{key}={value}")]


def openjd(*args, timeout=600, **popen):
    cmd = [str(OPENJD), *map(str, args)]
    if popen:
        return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def tasks_of(outdir, **kw):
    """The Bake step's tasks, as the Open Job Description model enumerates them."""
    from openjd.model import (StepParameterSpaceIterator, create_job, decode_job_template,
                              preprocess_job_parameters)
    template = decode_job_template(template=yaml.safe_load(TEMPLATE.read_text()),
                                   supported_extensions=["TASK_CHUNKING", "EXPR"])
    args = job_params(outdir, **kw)
    values = dict(a.split("=", 1) for a in args[1::2])
    params = preprocess_job_parameters(job_template=template, job_parameter_values=values,
                                       job_template_dir=TEMPLATE.parent, current_working_dir=ROOT)
    job = create_job(job_template=template, job_parameter_values=params)
    bake = next(step for step in job.steps if step.name == "Bake")
    return [{k: v.value for k, v in task.items()} for task in StepParameterSpaceIterator(space=bake.parameterSpace)]


def digests(folder: Path) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.glob("*.exr"))}


def test_the_template_checks_and_enumerates_one_task_per_scene_and_chunk(tmp_path):
    proc = openjd("check", TEMPLATE)
    assert proc.returncode == 0 and "passes validation" in proc.stdout, proc.stdout + proc.stderr
    assert tasks_of(tmp_path) == [{"Scene": s, "Frame": f} for s in SCENES for f in ("1-2", "3-4", "5-5")]


@needs.bpy
def test_a_local_run_bakes_every_frame_and_collects_them(tmp_path):
    out = tmp_path / "out"
    proc = openjd("run", TEMPLATE, "--step", "Collect", "--run-dependencies", *job_params(out))
    assert proc.returncode == 0, proc.stdout[-4000:]
    names = [f"{stem}_{f:04d}.exr" for stem in ("boxes", "room") for f in range(1, 6)]
    assert sorted(p.name for p in out.glob("*.exr")) == sorted(names)
    assert not list(out.rglob(".aov-*")), "a temporary file was left behind"
    manifest = json.loads((out / "manifest.json").read_text())
    assert [(Path(b["scene"]).name, b["frame"]) for b in manifest["bakes"]] == \
        [(Path(s).name, f) for s in SCENES for f in range(1, 6)]
    for bake in manifest["bakes"]:
        report = json.loads(Path(bake["report"]).read_text())
        assert report["ok"] and bake["frame"] in [b["frame"] for b in report["bakes"]]
        assert [Path(p).name for p in bake["outputs"]] == [f"{Path(bake['scene']).stem}_{bake['frame']:04d}.exr"]


@needs.bpy
def test_two_workers_with_disjoint_halves_equal_one_serial_run(tmp_path):
    serial, parallel = tmp_path / "serial", tmp_path / "parallel"
    assert openjd("run", TEMPLATE, "--step", "Bake", *job_params(serial)).returncode == 0
    tasks = tasks_of(parallel)
    halves = [json.dumps(tasks[0::2]), json.dumps(tasks[1::2])]
    workers = [openjd("run", TEMPLATE, "--step", "Bake", "--tasks", half, *job_params(parallel), popen=True)
               for half in halves]
    for worker in workers:
        output, _ = worker.communicate(timeout=600)
        assert worker.returncode == 0, output[-4000:]
    assert digests(parallel) == digests(serial) and len(digests(serial)) == 10
    collect = openjd("run", TEMPLATE, "--step", "Collect", "--no-run-dependencies", *job_params(parallel))
    assert collect.returncode == 0, collect.stdout[-3000:]


@needs.bpy
def test_a_killed_task_leaves_nothing_partial_and_its_rerun_completes_the_set(tmp_path):
    """One scene, frames 1-2 in one task, at a size where a frame takes seconds: SIGTERM once
    frame 1 is written."""
    size = {"scenes": SCENES[1:], "frames": "1-2", "width": 2048, "height": 1152}
    clean, killed = tmp_path / "clean", tmp_path / "killed"
    assert openjd("run", TEMPLATE, "--step", "Bake", *job_params(clean, **size)).returncode == 0
    task_args = ["bake", SCENES[1], "--frames", "1-2", "--target", "camera", "--falloff", "linear",
                 "--quiet", "--delta", "1.0", "--width", "2048", "--height", "1152",
                 "--out", str(killed / "{name}_####.exr"), "--report", str(killed / "reports" / "room_1-2.json")]
    (killed / "reports").mkdir(parents=True)
    proc = subprocess.Popen([sys.executable, "-m", "aov_addon", *task_args], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first = killed / "room_0001.exr"
    deadline = time.time() + 300
    while not first.exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.02)
    time.sleep(0.5)                 # frame 2 is under way (a frame takes seconds at this size)
    proc.send_signal(signal.SIGTERM)
    _out, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert sorted(p.name for p in killed.iterdir()) == ["reports", "room_0001.exr"], "a partial file is left"
    report = json.loads((killed / "reports" / "room_1-2.json").read_text())
    assert not report["ok"] and report["failed"]["frame"] == 2 and [b["frame"] for b in report["bakes"]] == [1]
    before = (digests(killed), first.stat().st_mtime_ns)
    # the engine retries the task: it rewrites its own frames, and the set is the clean run's
    rerun = openjd("run", TEMPLATE, "--step", "Bake", "--tasks", json.dumps([{"Scene": SCENES[1], "Frame": "1-2"}]),
                   *job_params(killed, **size))
    assert rerun.returncode == 0, rerun.stdout[-3000:]
    assert digests(killed) == digests(clean) and before[0]["room_0001.exr"] == digests(clean)["room_0001.exr"]
    assert not list(killed.rglob(".aov-*"))


@needs.bpy
def test_collect_names_the_missing_frame(tmp_path):
    out = tmp_path / "out"
    tasks = json.dumps([t for t in tasks_of(out) if t["Frame"] != "3-4" or "room" not in t["Scene"]])
    assert openjd("run", TEMPLATE, "--step", "Bake", "--tasks", tasks, *job_params(out)).returncode == 0
    proc = subprocess.run([sys.executable, "-m", "aov_addon", "collect", str(out), "--frames", "1-5",
                           "--scenes", *SCENES], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 2 and "room.blend frame 3" in proc.stderr and "room.blend frame 4" in proc.stderr, proc.stderr
    assert "boxes" not in proc.stderr and not (out / "manifest.json").exists()
    (out / "boxes_0002.exr").unlink()
    proc = subprocess.run([sys.executable, "-m", "aov_addon", "collect", str(out), "--frames", "1-5",
                           "--scenes", SCENES[0]], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 2 and "boxes.blend frame 2" in proc.stderr and "is gone" in proc.stderr


def flamenco(settings: dict) -> dict:
    needs.need(shutil.which("node") is not None, "node, for the Flamenco job compiler (apt install nodejs)")
    proc = subprocess.run(["node", str(ROOT / "tests" / "flamenco_stub.js"), str(FLAMENCO), json.dumps(settings)],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


FLAMENCO_JOB = {"scenes": "/s/a.blend; /s/b.blend", "frames": "1-5", "chunk_size": 2, "target": "camera",
                "objects": "", "texture_size": 1024, "width": 64, "height": 36, "delta": "1.0",
                "falloff": "linear", "out_dir": "/o", "out_pattern": "{name}_####.exr"}


def test_the_flamenco_compiler_gives_the_blender_commands():
    job = flamenco(FLAMENCO_JOB)
    assert job["label"] == "AOV Bake"
    assert set(job["settings"]) >= {"scenes", "frames", "chunk_size", "target", "delta", "falloff", "out_dir", "out_pattern"}
    bakes, collect = job["tasks"][:-1], job["tasks"][-1]
    chunks = ["1,2", "3,4", "5"]        # Flamenco's chunks of 1-5 by 2
    assert [t["name"] for t in bakes] == [f"aov-{s}-{c}" for s in "ab" for c in chunks]
    for task, (scene, chunk) in zip(bakes, [(s, c) for s in "ab" for c in chunks]):
        assert task["commands"] == [["blender", "-b", "-y", f"/s/{scene}.blend", "-c", "aov", "bake",
                                     "--frames", chunk, "--target", "camera", "--falloff", "linear", "--quiet",
                                     "--report", f"/o/reports/{scene}_{chunk}.json", "--delta", "1.0",
                                     "--out", "/o/{name}_####.exr", "--width", "64", "--height", "36"]]
    assert collect["dependencies"] == [t["name"] for t in bakes]
    assert collect["commands"] == [["blender", "-b", "-y", "/s/a.blend", "-c", "aov", "collect", "/o",
                                    "--frames", "1-5", "--scenes", "/s/a.blend", "/s/b.blend"]]
    vertex = flamenco({**FLAMENCO_JOB, "target": "vertex", "objects": "Floor,Box", "delta": "",
                       "out_pattern": "{name}_####.blend", "frames": "3-8,13", "chunk_size": 10})
    assert vertex["tasks"][0]["commands"][0][7:] == [
        "--frames", "3-8,13", "--target", "vertex", "--falloff", "linear", "--quiet",
        "--report", "/o/reports/a_3-8,13.json", "--objects", "Floor,Box", "--save", "/o/{name}_####.blend"]


@needs.bpy
def test_the_flamenco_commands_parse_and_bake_here(tmp_path):
    """The compiled command line for this machine's pip bpy (blender → python -m aov_addon bake
    SCENE): it runs, and its report lists the chunk's frames."""
    job = flamenco({**FLAMENCO_JOB, "scenes": SCENES[0], "out_dir": str(tmp_path), "frames": "1-3,5",
                    "chunk_size": 3})
    line = job["tasks"][0]["commands"][0]
    scene, args = line[3], line[7:]
    proc = subprocess.run([sys.executable, "-m", "aov_addon", "bake", scene, *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    report = json.loads((tmp_path / "reports" / "boxes_1-3.json").read_text())
    assert report["ok"] and [b["frame"] for b in report["bakes"]] == [1, 2, 3]
    assert os.path.isfile(tmp_path / "boxes_0003.exr")
