"""Saving the baked scene (``--save OUT.blend``): through a temporary file and a rename, checked
complete (Blender reports success for a file a full disk cut short)."""
from __future__ import annotations

import os
from pathlib import Path

from ..core import files


def save_blend(path: Path) -> Path:
    """Save the open file as a copy at ``path`` through a temporary file and a rename."""
    import bpy

    # no placeholder file: Blender would keep a backup of it (.blend1) beside the saved file
    with files.replacing(path, suffix=".blend", create=False) as tmp:
        try:
            bpy.ops.wm.save_as_mainfile(filepath=tmp, copy=True, check_existing=False)
        except RuntimeError as error:
            # Blender reports a failed write as "Error: Success" when the disk is full
            said = str(error).strip().splitlines()[-1] if str(error).strip() else ""
            why = "the disk may be full" if not said or said.endswith("Success") else said.replace(tmp, str(path))
            raise OSError(f"cannot save {path}: {why}") from None
        if not blend_complete(tmp):
            # Blender reports success for a file a full disk cut short
            raise OSError(f"cannot save {path}: the file came out incomplete (the disk may be full)")
    return path


def blend_complete(path) -> bool:
    """Whether a saved .blend ends with its ENDB block (plain, or zstd-compressed as Blender 3+
    writes it); True where the compressed form cannot be read here."""
    with open(path, "rb") as f:
        head = f.read(4)
        if head == b"\x28\xb5\x2f\xfd":
            try:
                import zstandard
            except ImportError:
                return True
            f.seek(0)
            tail = b""
            try:
                with zstandard.ZstdDecompressor().stream_reader(f, read_across_frames=True) as reader:
                    while chunk := reader.read(1 << 20):
                        tail = (tail + chunk)[-64:]
            except zstandard.ZstdError:
                return False
        else:
            f.seek(0, os.SEEK_END)
            f.seek(max(0, f.tell() - 64))
            tail = f.read()
    return b"ENDB" in tail
