"""A prepared bake: what the job layer (``blender/jobs.py``) hands to a worker thread and back.

A bake has three parts, on up to two threads:
1. *prepare* (Blender's main thread): reads Blender data once and checks everything that can fail
   before any GPU work; nothing in the scene changes. It returns a ``PreparedBake``.
2. ``make_steps(ctx)`` (any thread, its own GL context): the engine's generator of
   (fraction, text) that returns the result; it never touches bpy.
3. ``apply(result)`` (main thread): writes the files, image or attribute and returns the stats.
   It is the only part that changes Blender data, so a cancelled or failed bake leaves the scene
   as it was.

bpy is not imported here.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from .steps import drive


@dataclass
class PreparedBake:
    label: str                          # "camera", "vertex", "texture"
    make_steps: object                  # callable(ctx) -> generator of (fraction, text), returns result
    apply: object                       # callable(result) -> dict of stats, "where" and "report"
    triangles: int = 0
    receivers: int = 0
    stats: dict = field(default_factory=dict)       # what the panel's message shows ("size", "objects")
    report: dict = field(default_factory=dict)      # the command line's JSON fields known at prepare
    warnings: list = field(default_factory=list)    # dropped triangles, missing libraries


def run(job: PreparedBake, ctx, progress=None, cancelled=None) -> dict:
    """Run ``job`` to its end on this thread (command line, scripts, tests): its steps on ``ctx``,
    then ``apply``. Returns apply's stats."""
    return job.apply(drive(job.make_steps(ctx), progress, cancelled))
