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


def pytest_configure(config):
    config.addinivalue_line("markers", "e2e: end-to-end tests in a real Blender (chroot, Xvfb); run after the fast suite")
    config.addinivalue_line("markers", "slow: the long fuzzing runs (pytest -m slow); not in CI")
