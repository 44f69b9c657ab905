"""Batches for the bake command: several .blend files and ``--frames A-B`` in one call.

bpy cannot be imported here. ``expand`` turns the command line's scene files, frames and target into one
job per (scene, frame), each with its own output paths:

* ``--frames A-B`` (or a single ``N``) bakes each frame; a path's last run of ``#`` becomes the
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
PATH_ARGS = {"out": ".exr", "preview": ".png", "save": ".blend"}
MAX_FRAMES = 100000


class BatchError(AOVError, ValueError):
    """A batch that cannot run, with a sentence that says what to change."""


def parse_frames(text: str | None) -> list[int] | None:
    """'1-24' → [1, …, 24]; '7' → [7]; None → None (the scene's current frame)."""
    if text is None:
        return None
    match = re.fullmatch(r"\s*(-?\d+)\s*(?:[-:]\s*(-?\d+)\s*)?", str(text))
    if match is None:
        raise BatchError(f"--frames must be A-B or N (whole frame numbers, A ≤ B), got {text!r}")
    first = int(match.group(1))
    last = int(match.group(2)) if match.group(2) is not None else first
    if last < first:
        raise BatchError(f"--frames {text}: the last frame is before the first; write A-B with A ≤ B")
    if last - first + 1 > MAX_FRAMES:
        raise BatchError(f"--frames {text} is more than {MAX_FRAMES} frames; split the batch")
    return list(range(first, last + 1))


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
                if key in seen:
                    raise BatchError(f"{scene} and {seen[key]} would both write {path}; give each "
                                     "its own output (use {name} or a folder, and # for frames)")
                seen[key] = f"{scene}" + (f" frame {frame}" if frame is not None else "")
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
