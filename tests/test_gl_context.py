"""The one context factory (core/gl_context.py): GL 4.1 core on this machine's Mesa, and where no
context can be made, one line that says what to install."""
import sys

import pytest

from aov_addon.core.errors import AOVError
from aov_addon.core.gl_context import REQUIRED_GL, GLUnavailable, create_context


def test_a_context_of_the_required_version(gl_renderer):
    # the session's own context (a second one made here would leave none current after its release)
    assert gl_renderer.ctx.version_code >= REQUIRED_GL


def test_without_moderngl_it_names_the_zip_of_this_python(monkeypatch):
    monkeypatch.setitem(sys.modules, "moderngl", None)   # import moderngl now raises ImportError
    with pytest.raises(GLUnavailable) as caught:
        create_context()
    py = f"{sys.version_info[0]}.{sys.version_info[1]}"
    message = str(caught.value)
    assert isinstance(caught.value, AOVError) and "\n" not in message
    assert f"Python {py}" in message and f"build_extension.sh --python {py}" in message


def test_a_backend_that_cannot_start_says_what_to_install():
    with pytest.raises(GLUnavailable, match="libegl1"):
        create_context("no-such-backend")
