"""Drive a bake's steps: a generator of (fraction, text) that returns its result (the shape of
``CameraPassRenderer.steps``, ``GatherRenderer.steps``, a prepared bake's ``make_steps``).

One helper for the two things every caller does with one: run it to its end (``drive``), and hand
its progress on as a part of a larger bake's (``rescaled``, for ``yield from``). Both close the
generator when they stop early, so that it releases its GL objects.
"""
from __future__ import annotations

from .errors import BakeCancelled


def drive(steps, progress=None, cancelled=None):
    """Run ``steps`` to its end and return its result. ``progress(fraction, text)`` after each
    step; ``cancelled()`` before each: True raises ``BakeCancelled`` (the generator closed)."""
    try:
        while True:
            if cancelled is not None and cancelled():
                raise BakeCancelled("the bake was cancelled")
            try:
                fraction, text = next(steps)
            except StopIteration as done:
                return done.value
            if progress is not None:
                progress(fraction, text)
    finally:
        close = getattr(steps, "close", None)
        if close is not None:
            close()  # a no-op once it has returned; on cancel or error it releases what it made


def rescaled(steps, lo: float, hi: float, label: str | None = None):
    """Re-yield ``steps``' fractions mapped onto [lo, hi] (texts prefixed with ``label``, or kept);
    returns its result: ``result = yield from rescaled(inner, 0.1, 0.9)``."""
    try:
        while True:
            try:
                fraction, text = next(steps)
            except StopIteration as done:
                return done.value
            yield lo + (hi - lo) * fraction, text if label is None else f"{label}: {fraction:.0%}"
    finally:
        steps.close()
