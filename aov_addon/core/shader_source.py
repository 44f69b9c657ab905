"""Loads GLSL sources from ``shaders/``: resolves ``#include "file"`` and injects ``#define``s.

bpy cannot be imported here. The result is one plain string, so the same kernel can be handed to
moderngl, or to Blender's ``gpu`` module (which takes sources without a ``#version`` line).
"""
from __future__ import annotations

import re
from dataclasses import dataclass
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


# -- the interface of a shader, for Blender's GPUShaderCreateInfo ------------------------------
# Blender's gpu module declares a shader's inputs, outputs, samplers and uniforms (push constants)
# in Python and takes only the rest of the source. ``split_interface`` reads those declarations
# from a source that ``load`` made (so the same files serve moderngl and Blender) and returns the
# source without them. Declarations inside #if/#ifdef blocks count only where the block is taken
# (evaluated from the #defines in the source: ``defined(X)``, !, &&, ||, 0/1).

_DECL = re.compile(
    r"^\s*(?:layout\s*\(\s*location\s*=\s*(?P<location>\d+)\s*\)\s*)?"
    r"(?P<qualifier>(?:(?:flat|smooth|noperspective)\s+)?(?:in|out)|uniform)\s+"
    r"(?P<type>\w+)\s+(?P<name>\w+)\s*(?:\[\s*(?P<size>\w+)\s*\])?\s*;\s*(?://.*)?$")
_DIRECTIVE = re.compile(r"^\s*#\s*(\w+)\s*(.*?)\s*(?://.*)?$")
# an image for load/store and atomics: its format, memory qualifiers, type and name
_IMAGE = re.compile(
    r"^\s*layout\s*\(\s*(?P<format>\w+)\s*\)\s*uniform\s+(?:(?:coherent|volatile|restrict)\s+)*"
    r"(?P<type>[iu]?image\w+)\s+(?P<name>\w+)\s*;\s*(?://.*)?$")


@dataclass(frozen=True)
class Declaration:
    """kind: 'in', 'out', 'uniform', 'sampler' or 'image'; interpolation: 'smooth', 'flat' or
    'noperspective' for ins and outs, an image's format ('r32ui'); location: a fragment output's
    layout location or None; size: an array's length (0 for none)."""

    kind: str
    type: str
    name: str
    interpolation: str = "smooth"
    location: int | None = None
    size: int = 0


def _condition(expression: str, defined: dict) -> bool:
    text = re.sub(r"defined\s*\(\s*(\w+)\s*\)|defined\s+(\w+)",
                  lambda m: " 1 " if (m.group(1) or m.group(2)) in defined else " 0 ", expression)
    text = text.replace("&&", " and ").replace("||", " or ")
    text = re.sub(r"!(?!=)", " not ", text)
    if not re.fullmatch(r"[\s01()]*(?:(?:and|or|not)[\s01()]*)*", text):
        raise ShaderSourceError(f"cannot evaluate #if {expression!r} for the shader's interface")
    return bool(eval(text, {"__builtins__": {}}))  # only 0, 1, and/or/not and brackets remain


def split_interface(source: str) -> tuple[str, list[Declaration]]:
    """(source without its interface declarations and #version, the declarations in order)."""
    defined: dict = {}
    stack: list[list[bool]] = []          # per open #if: [taken now, some branch taken]
    body, decls = [], []
    for line in source.splitlines():
        active = all(entry[0] for entry in stack)
        directive = _DIRECTIVE.match(line)
        if directive:
            word, rest = directive.group(1), directive.group(2)
            if word in ("if", "ifdef", "ifndef"):
                value = (_condition(rest, defined) if word == "if" else
                         (rest.split()[0] in defined) == (word == "ifdef")) if active else False
                stack.append([value, value])
            elif word == "elif":
                taken = not stack[-1][1] and _condition(rest, defined)
                stack[-1] = [taken, stack[-1][1] or taken]
            elif word == "else":
                stack[-1] = [not stack[-1][1], True]
            elif word == "endif":
                stack.pop()
            elif word == "version":
                continue
            elif active and word == "define":
                name, _, value = rest.partition(" ")
                defined[re.sub(r"\(.*", "", name)] = value.strip()
            elif active and word == "undef":
                defined.pop(rest.split()[0], None)
            body.append(line)
            continue
        image = _IMAGE.match(line)
        if image:
            if active:
                decls.append(Declaration("image", image.group("type"), image.group("name"), image.group("format")))
            continue
        found = _DECL.match(line)
        if not found:
            body.append(line)
            continue
        if not active:
            continue
        qualifier = found.group("qualifier").split()
        size = found.group("size") or "0"
        size = int(defined.get(size, size)) if not size.isdigit() else int(size)
        kind = qualifier[-1]
        if kind == "uniform" and re.match(r"[iu]?sampler", found.group("type")):
            kind = "sampler"
        location = found.group("location")
        decls.append(Declaration(kind, found.group("type"), found.group("name"),
                                 qualifier[0] if len(qualifier) == 2 else "smooth",
                                 int(location) if location is not None else None, size))
    if stack:
        raise ShaderSourceError("unterminated #if in the shader source")
    return "\n".join(body) + "\n", decls
