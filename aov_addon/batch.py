"""Batches for the bake command: several .blend files and ``--frames A-B`` in one call.

bpy cannot be imported here. ``expand`` turns the command line's scene files, frames and target into one
job per (scene, frame), each with its own output paths:

* ``--frames`` (``A-B``, ``N``, or a farm engine's list ``1-3,5,7-20:2``) bakes each frame; a path's last run of ``#`` becomes the
  frame number padded to the run's length, as in Blender's output paths (``out/shot_####.exr`` →
  ``out/shot_0001.exr``); a path without ``#`` gets ``_`` and four digits before its extension
  (``out/shot.exr`` → ``out/shot_0001.exr``). Negative frames read ``-001``, as Blender writes them.
* Several .blend files need an output per file: ``{name}`` in a path is the .blend's name without
  its extension, and a path that is an existing folder (or ends with ``/``) means
  ``FOLDER/{name}.exr`` (``.png`` for ``--preview``, ``.blend`` for ``--save``).
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass, replace
from pathlib import Path

from .core.errors import AOVError

# argument name -> the extension a folder output gets
PATH_ARGS = {"out": ".exr", "preview": ".png", "save": ".blend", "error_map": "_cycles_error.exr",
             "bent_normals": "_bent.exr"}
MAX_FRAMES = 100000


class BatchError(AOVError, ValueError):
    """A batch that cannot run, with a sentence that says what to change."""


_ITEM = re.compile(r"\s*(-?\d+)\s*(?:-\s*(-?\d+)\s*(?::\s*(\d+)\s*)?)?")
_LEGACY_RANGE = re.compile(r"\s*(-?\d+)\s*:\s*(-?\d+)\s*")    # 'A:B', read as A-B (as before)


def parse_frames(text: str | None) -> list[int] | None:
    """The frames of ``text``, in its order, each once; None → None (the scene's current frame).

    Items separated by commas, each ``N``, ``A-B`` or ``A-B:S`` (every S-th frame from A to B):
    what farm engines hand a task (Flamenco's chunks ``1,2``, ``5``, ``3-8,13``; Open Job
    Description's ``5-5``, ``1-3,5,7-20:2``). ``A:B`` alone is the range A-B."""
    if text is None:
        return None
    frames: dict[int, None] = {}
    for item in str(text).split(","):
        legacy = _LEGACY_RANGE.fullmatch(item)
        match = _ITEM.fullmatch(item)
        if legacy is None and match is None:
            raise BatchError(f"--frames {text!r}: each item must be N, A-B or A-B:STEP (whole frame "
                             "numbers, A ≤ B), separated by commas, e.g. 1-3,5,7-20:2")
        first, last, step = (legacy.group(1), legacy.group(2), None) if legacy else match.groups()
        first = int(first)
        last = int(last) if last is not None else first
        step = int(step) if step is not None else 1
        if last < first:
            raise BatchError(f"--frames {text}: {item.strip()} ends before it starts; write A-B with A ≤ B")
        if step < 1:
            raise BatchError(f"--frames {text}: the step of {item.strip()} must be at least 1")
        if len(frames) + (last - first) // step + 1 > MAX_FRAMES:
            raise BatchError(f"--frames {text} is more than {MAX_FRAMES} frames; split the batch")
        frames.update(dict.fromkeys(range(first, last + 1, step)))
    return list(frames)


def frame_path(path: str, frame: int) -> str:
    """The path of one frame (see the module's docstring)."""
    folder, name = os.path.split(path)
    runs = list(re.finditer(r"#+", name))
    if runs:
        run = runs[-1]
        name = f"{name[:run.start()]}{frame:0{len(run.group())}d}{name[run.end():]}"
    else:
        stem, suffix = os.path.splitext(name)
        name = f"{stem}_{frame:04d}{suffix}"
    return os.path.join(folder, name)


def _is_folder(path: str) -> bool:
    return path.endswith(("/", os.sep)) or Path(path).is_dir()


def scene_path(template: str, scene: str, suffix: str, several: bool) -> str:
    """One scene's path from ``template`` ({name} or a folder; a plain file for one scene)."""
    name = Path(scene).stem
    if _is_folder(template):
        return os.path.join(template, name + suffix)
    if "{name}" in template:
        return template.replace("{name}", name)
    if several:
        raise BatchError(f"several .blend files were given but {template!r} names one file; "
                         "give a folder or put {name} in the path (e.g. out/{name}.exr)")
    return template


@dataclass(frozen=True)
class Job:
    """One bake of a batch: a scene file, a frame (None: its current one) and the target with
    this bake's own output paths."""
    scene: str
    frame: int | None
    target: object


def expand(scenes, frames: str | None, target) -> list[Job]:
    """One job per (scene, frame) of ``scenes`` (paths) and ``frames`` ('A-B', 'N' or None), each
    with its own output paths (``target``'s ``out``, ``preview``, ``save`` as templates). Two bakes
    never write the same file."""
    frame_list = parse_frames(frames)
    several = len(scenes) > 1
    jobs, seen = [], {}
    for scene in scenes:
        for frame in (frame_list or [None]):
            paths = {}
            for arg, suffix in PATH_ARGS.items():
                template = getattr(target, arg, None)
                if template is None:
                    continue
                path = scene_path(str(template), str(scene), suffix, several)
                if frame is not None:
                    path = frame_path(path, frame)
                key = os.path.normcase(os.path.abspath(path))
                label = f"{scene}" + (f" frame {frame}" if frame is not None else "")
                if key in seen and seen[key][0] == label:
                    raise BatchError(f"--{seen[key][1].replace('_', '-')} and --{arg.replace('_', '-')} name the "
                                     f"same file {path}; they must be different files")
                if key in seen:
                    raise BatchError(f"{scene} and {seen[key][0]} would both write {path}; give each "
                                     "its own output (use {name} or a folder, and # for frames)")
                seen[key] = (label, arg)
                paths[arg] = Path(path)
            jobs.append(Job(str(scene), frame, replace(target, **paths)))
    return jobs


def summary(reports: list[dict]) -> dict:
    """The last JSON line of a batch: totals, and every bake's own report under ``bakes``."""
    return {
        "seconds": round(sum(r["seconds"] for r in reports), 6),
        "triangles": sum(r["triangles"] for r in reports),
        "pixels": sum(r.get("pixels", 0) for r in reports),
        "gl_renderer": reports[-1]["gl_renderer"] if reports else "",
        "bakes": reports,
    }
