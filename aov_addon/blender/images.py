"""Bake results into Blender images and image files.

``store_image`` puts an (H, W, 4) RGBA array (rows top to bottom, the engine's layout) into a float,
Non-Color Blender image with a fake user (so saving the .blend keeps it before any material uses
it) and packs it, so the pixels live in the .blend and the global undo step
holds them: after Ctrl+Z the packed data is the previous bake's and ``undo_post`` frees the cached
pixels so Blender reads them again (Blender keeps image caches across undo otherwise).

``write_exr``/``write_png`` write files through OpenImageIO where Python can import it (the pip
``bpy`` and Blender's own builds bundle it; ``bpy.utils.expose_bundled_modules`` exposes it for
the pip module) and through Blender's image API where it cannot (distribution builds of Blender
that use the system's Python). Both go through a temporary file and a rename.
"""
from __future__ import annotations

from pathlib import Path

import bpy
import numpy as np

from ..core import files, image_io
from ..core.errors import AOVError

BAKE_TAG = "aov_bake"  # custom property on images this add-on wrote: the target that made them


class ImageTargetError(AOVError, ValueError):
    """The result cannot go where the settings say, with a sentence that says what to change."""


def check_image_target(name: str, overwrite: bool) -> None:
    """Fail before any bake work if the image ``name`` may not receive the result."""
    if not name.strip():
        raise ImageTargetError("the image name is empty; type a name for the result image")
    image = bpy.data.images.get(name)
    if image is None:
        return
    if not overwrite:
        raise ImageTargetError(f"an image named {name!r} exists; tick Overwrite to replace its "
                               "pixels, or type another image name")
    if not image.is_float and image.source == "GENERATED":
        return  # a byte image made in Blender: converted to float below
    if image.source not in ("GENERATED", "FILE"):
        raise ImageTargetError(f"image {name!r} is a {image.source.lower()} image; type another "
                               "image name")


def store_image(name: str, rgba: np.ndarray, target: str, overwrite: bool = False):
    """Create or (with ``overwrite``) refill the image ``name`` with ``rgba`` (H, W, 4) float32."""
    check_image_target(name, overwrite)
    h, w = rgba.shape[:2]
    image = bpy.data.images.get(name)
    if image is None:
        image = bpy.data.images.new(name, w, h, alpha=True, float_buffer=True, is_data=True)
    else:
        image.source = "GENERATED"  # its packed data, if any, is replaced by pack() below
        image.use_generated_float = True
        image.generated_width, image.generated_height = w, h
        if tuple(image.size) != (w, h):
            image.scale(w, h)
    image.colorspace_settings.name = "Non-Color"
    image.alpha_mode = "STRAIGHT"
    flat = np.ascontiguousarray(rgba[::-1], dtype=np.float32).reshape(-1)  # Blender: bottom up
    image.pixels.foreach_set(flat)
    image.pack()
    # a fake user: nothing else uses a baked image until the user wires it into a material, and
    # Blender drops images with no users when the file is saved
    image.use_fake_user = True
    image[BAKE_TAG] = target
    image.update()
    return image


@bpy.app.handlers.persistent
def free_baked_buffers(*_args):
    """undo_post / redo_post: reread the pixels of baked images from their (restored) packed data."""
    for image in bpy.data.images:
        if image.get(BAKE_TAG) and image.packed_file is not None:
            image.buffers_free()


HANDLERS = (("undo_post", free_baked_buffers), ("redo_post", free_baked_buffers))


# -- files -------------------------------------------------------------------------------------

def openimageio_available() -> bool:
    try:
        import OpenImageIO  # noqa: F401
        return True
    except ImportError:
        pass
    expose = getattr(bpy.utils, "expose_bundled_modules", None)  # the pip module's bundled copy
    if expose is None:
        return False
    expose()
    try:
        import OpenImageIO  # noqa: F401, F811
        return True
    except ImportError:
        return False


def write_exr(path, rgba: np.ndarray, attributes: dict | None = None) -> Path:
    """Float32 RGBA OpenEXR, rows top to bottom (``attributes`` need OpenImageIO)."""
    if openimageio_available():
        return image_io.write_exr(path, rgba, attributes)
    return _write_with_blender(path, rgba, "OPEN_EXR")


def write_png(path, rgba: np.ndarray) -> Path:
    if openimageio_available():
        return image_io.write_png(path, rgba)
    return _write_with_blender(path, np.clip(rgba, 0.0, 1.0), "PNG")


def _write_with_blender(path, rgba: np.ndarray, file_format: str) -> Path:
    """Write through a temporary Blender image, removed afterwards; the data is left as it was."""
    path = Path(path)
    h, w = rgba.shape[:2]
    image = bpy.data.images.new(".aov-write", w, h, alpha=True, float_buffer=file_format == "OPEN_EXR",
                                is_data=True)
    try:
        with files.replacing(path) as tmp:
            image.colorspace_settings.name = "Non-Color"
            image.pixels.foreach_set(np.ascontiguousarray(rgba[::-1], dtype=np.float32).reshape(-1))
            image.filepath_raw = tmp
            image.file_format = file_format
            image.save()
    finally:
        bpy.data.images.remove(image)
    return path


def bake_attributes(settings, **more) -> dict:
    """The metadata every baked EXR carries (``aov:delta``, ``aov:falloff``, then ``more``)."""
    return {"aov:delta": str(settings.delta), "aov:falloff": settings.falloff,
            **{f"aov:{k}": str(v) for k, v in more.items()}}


def write_outputs(rgba: np.ndarray, target, attributes: dict, kind: str) -> list:
    """Write a baked image where ``target`` (a camera or texture target) says: the files first
    (``out``: .exr, or .png; ``preview``: .png), so that if one fails the scene is still untouched,
    then the Blender image ``target.image``. Returns where it went."""
    where = []
    if target.out is not None:
        if str(target.out).lower().endswith(".png"):
            write_png(target.out, rgba)
        else:
            write_exr(target.out, rgba, attributes)
        where.append(str(target.out))
    if target.preview is not None:
        write_png(target.preview, rgba)
        where.append(str(target.preview))
    if target.image is not None:
        image = store_image(target.image, rgba, kind, overwrite=target.replace)
        where.append(f"image '{image.name}'")
    return where
