"""Loads GLSL sources from ``shaders/``: resolves ``#include "file"`` and injects ``#define``s.

bpy cannot be imported here. The result is one plain string, so the same kernel can be handed to
moderngl, or to Blender's ``gpu`` module (which takes sources without a ``#version`` line).
"""
from __future__ import annotations

import re
from pathlib import Path

SHADER_DIR = Path(__file__).resolve().parents[2] / "shaders"
MAX_INCLUDE_DEPTH = 8
_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"\s*$')
_VERSION = re.compile(r"^\s*#\s*version\b.*$")


class ShaderSourceError(ValueError):
    pass


def _resolve(path: Path, depth: int, stack: tuple) -> list[str]:
    if depth > MAX_INCLUDE_DEPTH:
        raise ShaderSourceError(f"#include nested deeper than {MAX_INCLUDE_DEPTH}: {' -> '.join(stack)}")
    if not path.is_file():
        raise ShaderSourceError(f"shader file not found: {path}")
    out = []
    for number, line in enumerate(path.read_text().splitlines(), 1):
        found = _INCLUDE.match(line)
        if found:
            target = (path.parent / found.group(1)).resolve()
            if str(target) in stack:
                raise ShaderSourceError(f"#include cycle: {' -> '.join(stack + (str(target),))}")
            out.extend(_resolve(target, depth + 1, stack + (str(target),)))
        else:
            out.append(line)
    return out


def format_define(name: str, value) -> str:
    if value is True or value is None:
        return f"#define {name}"
    if isinstance(value, float):
        return f"#define {name} {value!r}"
    return f"#define {name} {value}"


def load(name: str, defines: dict | None = None, version: str | None = "#version 410 core",
         shader_dir: Path | None = None) -> str:
    """The source of ``shaders/<name>`` with includes resolved.

    ``defines`` go right after the ``#version`` line (GLSL requires it first); ``version=None``
    drops any ``#version`` line, as Blender's ``gpu`` module wants.
    """
    root = Path(shader_dir) if shader_dir else SHADER_DIR
    path = (root / name).resolve()
    lines = [line for line in _resolve(path, 0, (str(path),)) if not _VERSION.match(line)]
    head = [version] if version else []
    head += [format_define(k, v) for k, v in (defines or {}).items() if v is not False]
    return "\n".join(head + lines) + "\n"
