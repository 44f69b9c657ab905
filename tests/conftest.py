import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(Path(__file__).resolve().parent) not in sys.path:
    sys.path.insert(0, str(Path(__file__).resolve().parent))  # tests' own helper modules


@pytest.fixture(scope="session")
def gl_renderer():
    """One shared camera-pass renderer (one GL context) for the session."""
    from aov_addon.core.camera_pass import CameraPassRenderer
    renderer = CameraPassRenderer()
    yield renderer


@pytest.fixture
def renderer(gl_renderer):
    """The shared renderer, checked for leftover GL errors before and after each test."""
    from aov_addon.core.gl_context import check_errors
    check_errors(gl_renderer.ctx, "left by an earlier test")
    yield gl_renderer
    check_errors(gl_renderer.ctx, "left by this test")


@pytest.fixture
def empty_scene():
    """Blender's factory settings with no objects, before and after the test."""
    import bpy
    bpy.ops.wm.read_factory_settings(use_empty=True)
    yield bpy.context.scene
    bpy.ops.wm.read_factory_settings(use_empty=True)


def pytest_configure(config):
    config.addinivalue_line("markers", "e2e: end-to-end tests in a real Blender (chroot, Xvfb); run after the fast suite")
    config.addinivalue_line("markers", "slow: the long fuzzing runs (pytest -m slow); not in CI")
    config.addinivalue_line("markers", "needs_scene(name): needs ../shared/scenes' scene (tests/needs.py)")
    config.addinivalue_line("markers", "needs_bpy: needs bpy, here or in the command line it runs (tests/needs.py)")


def pytest_runtest_setup(item):
    from needs import _bpy_importable, need, shared_scene
    if item.get_closest_marker("needs_bpy") is not None:
        need(_bpy_importable(), "bpy (the pip bpy: scripts/setup.sh)")
    for mark in item.iter_markers("needs_scene"):
        shared_scene(mark.args[0])


def pytest_runtest_logreport(report):
    """Every skip, one line each, into $AOV_SKIPPED_LOG (scripts/test.sh prints them at its end)."""
    log = os.environ.get("AOV_SKIPPED_LOG")
    if log and report.skipped and not hasattr(report, "wasxfail"):
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
        with open(log, "a", encoding="utf-8") as f:
            f.write(f"{report.nodeid}: {reason.removeprefix('Skipped: ')}\n")


def pytest_collectreport(report):
    pytest_runtest_logreport(report)
