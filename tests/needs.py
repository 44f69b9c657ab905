"""What a test needs that a machine may lack: a shared scene, bpy, root, a generated reference.

Where it is missing the test is skipped, and scripts/test.sh lists every skip at its end. With
``AOV_STRICT=1`` (scripts/test.sh sets it, so CI) the test fails instead: a claim that CI is meant
to check is never left unchecked in silence. One exception: a machine without the ``../shared``
folder at all (the scenes live outside the repository) skips the scene tests, and lists them.
"""
from __future__ import annotations

import os

import pytest

STRICT = os.environ.get("AOV_STRICT") == "1"


def need(present: bool, what: str, strict: bool = True) -> None:
    """Skip (fail under AOV_STRICT=1, unless ``strict`` is false) the running test unless ``present``."""
    if present:
        return
    if STRICT and strict:
        pytest.fail(f"missing under AOV_STRICT=1: {what}", pytrace=False)
    pytest.skip(f"missing: {what}")


def shared_scene(name: str) -> None:
    """``need`` the shared scene ``name``: strict where the ../shared folder exists at all (a
    machine without it skips, and lists, the scene tests)."""
    from scenes import SCENES, scene_available, scene_path
    need(scene_available(name), f"{scene_path(name)} (../shared/scenes)", strict=SCENES.is_dir())


def module(name: str):
    """``pytest.importorskip`` for a whole test module, an error at collection under AOV_STRICT=1."""
    if STRICT:
        try:
            return __import__(name)
        except ImportError as exc:
            raise pytest.UsageError(f"missing under AOV_STRICT=1: module {name} ({exc})") from exc
    return pytest.importorskip(name)


def scene(name: str):
    """A mark: the test needs ``../shared/scenes``' scene ``name`` (checked in conftest.py)."""
    return pytest.mark.needs_scene(name)


def _bpy_importable() -> bool:
    try:
        import bpy  # noqa: F401
    except ImportError:
        return False
    return True


# a mark: the test needs bpy, in this process or in the command line it runs (checked in conftest.py)
bpy = pytest.mark.needs_bpy
