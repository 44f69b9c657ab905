"""The add-on's errors: one base class that the command line and the operators catch.

An ``AOVError`` is a bake that cannot run or finish for a reason the user can act on; its message
is one sentence that says what to change. The command line prints it as one line and exits 2;
an operator reports it in the status bar. Anything else that escapes is a bug or a GL failure and
is reported with its type.
"""
from __future__ import annotations


class AOVError(Exception):
    """A bake that cannot run, with a sentence that says what to change."""


class BakeError(AOVError, ValueError):
    """Arguments, settings or scene data that do not make a bake."""


class GPUMemoryError(AOVError, MemoryError):
    """The bake does not fit the GPU memory limit (or a bound on its pieces)."""


class BakeCancelled(AOVError):
    """The bake was cancelled before it finished (Esc, Ctrl-C, a closed window)."""
