"""Image files through OpenImageIO: float32 RGBA OpenEXR for data, 8-bit PNG for previews.

bpy cannot be imported here. Writers go through a temporary file in the target folder and an
atomic rename, so a failed write never leaves half a file nor touches an existing one.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from . import files
from .errors import AOVError


class ImageWriteError(AOVError, OSError):
    """An image could not be written where it was asked for."""


def _oiio():
    try:
        import OpenImageIO as oiio
    except ImportError as error:
        raise ImageWriteError(f"OpenImageIO is not installed: {error}") from error
    return oiio


# what an output may be, by its name: --out takes float32 OpenEXR (the data) or an 8-bit PNG,
# --preview an 8-bit PNG; every target follows the same rule
OUTPUT_SUFFIXES = {".exr": "float32 OpenEXR", ".png": "8-bit PNG"}
PREVIEW_SUFFIXES = {".png": "8-bit PNG"}


def check_output(path, flag: str = "--out", suffixes: dict = OUTPUT_SUFFIXES, inputs=()) -> Path:
    """``check_writable`` plus the rule for output names: a suffix ``suffixes`` allows (one line
    naming the user's path and what is allowed otherwise), and never one of the ``inputs`` (the
    scene files being baked)."""
    path = check_writable(path)
    if path.suffix.lower() not in suffixes:
        allowed = " or ".join(f"{s} ({what})" for s, what in suffixes.items())
        raise ImageWriteError(f"{flag} {path}: give a {allowed} file")
    for scene in inputs:
        if Path(scene).exists() and path.exists() and os.path.samefile(path, scene):
            raise ImageWriteError(f"{flag} {path} is the scene being baked, which is never overwritten; "
                                  "give another file")
    return path


def check_writable(path, overwrite: bool = True) -> Path:
    """Fail early, before any bake work, if ``path`` cannot be written."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if path.exists() and path.is_dir():
        raise ImageWriteError(f"output path {path} is a folder; give a file name")
    if path.exists() and not path.is_file():
        raise ImageWriteError(f"output path {path} is not a regular file (a device or a pipe); give a file name")
    if path.exists() and not overwrite:
        raise ImageWriteError(f"{path} exists; allow overwriting it or give another name")
    if not folder.is_dir():
        raise ImageWriteError(f"output folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise ImageWriteError(f"output folder {folder} is not writable")
    return path


def _write(path, pixels: np.ndarray, dtype: str, attributes: dict | None = None) -> Path:
    oiio = _oiio()
    path = Path(path)
    pixels = np.ascontiguousarray(pixels)
    h, w, c = pixels.shape
    with files.replacing(path) as tmp:
        spec = oiio.ImageSpec(w, h, c, dtype)
        if c == 4:
            spec.channelnames = ("R", "G", "B", "A")
            spec.alpha_channel = 3
        if path.suffix.lower() == ".exr":
            spec.attribute("compression", "zip")
        # OpenImageIO stamps the time of writing where no DateTime is given: the same bake must
        # give the same bytes (two farm workers, a rerun), so none is written unless asked for
        spec.attribute("DateTime", "")
        for key, value in (attributes or {}).items():
            spec.attribute(key, value)
        out = oiio.ImageOutput.create(tmp)
        if out is None or not out.open(tmp, spec):
            raise ImageWriteError(f"cannot write {path}: {oiio.geterror().replace(tmp, str(path))}")
        ok = out.write_image(pixels)
        out.close()
        if not ok:
            raise ImageWriteError(f"cannot write {path}: {out.geterror().replace(tmp, str(path))}")
    return path


def packed_rgba(accessibilities: list, coverage: np.ndarray) -> np.ndarray:
    """(H, W, 4) float32 of up to four bakes of one view at other distances δ: channel i is the
    i-th's accessibility; A is the coverage where fewer than four are packed, and unused colour
    channels are 1. One bake: ``accessibility_rgba``'s layout (R = G = B)."""
    if len(accessibilities) == 1:
        return accessibility_rgba(accessibilities[0], coverage)
    if not 2 <= len(accessibilities) <= 4:
        raise ValueError(f"one to four distances pack into RGBA, got {len(accessibilities)}")
    out = accessibility_rgba(accessibilities[0], coverage)
    out[..., 1:3] = 1.0
    for i, acc in enumerate(accessibilities[1:], start=1):
        out[..., i] = accessibility_rgba(acc, coverage)[..., 0]
    return out


def accessibility_rgba(accessibility: np.ndarray, coverage: np.ndarray) -> np.ndarray:
    """(H, W, 4) float32: R = G = B = accessibility, A = coverage; NaN never gets through."""
    acc = np.nan_to_num(np.asarray(accessibility, dtype=np.float32), nan=1.0, posinf=1.0, neginf=0.0)
    acc = np.clip(acc, 0.0, 1.0)
    rgba = np.empty(acc.shape + (4,), dtype=np.float32)
    rgba[..., 0] = rgba[..., 1] = rgba[..., 2] = acc
    rgba[..., 3] = np.asarray(coverage, dtype=np.float32)
    return rgba


def write_exr(path, rgba: np.ndarray, attributes: dict | None = None) -> Path:
    """Float32 RGBA OpenEXR, rows top to bottom."""
    return _write(path, np.asarray(rgba, dtype=np.float32), "float", attributes)


def write_png(path, rgba: np.ndarray) -> Path:
    """8-bit PNG preview (sRGB-agnostic: the accessibility value as grey)."""
    rgba = np.asarray(rgba, dtype=np.float32)
    return _write(path, (np.clip(rgba, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8), "uint8")


def read_image(path) -> np.ndarray:
    """(H, W, C) float32 pixels of any image OpenImageIO reads."""
    oiio = _oiio()
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise OSError(f"cannot read {path}: {oiio.geterror()}")
    try:
        pixels = inp.read_image(format="float")
    finally:
        inp.close()
    return np.asarray(pixels, dtype=np.float32)
