"""Where bent normals go: the checks before a bake and the image, file or report after it.

The camera and texture targets write them as an RGBA image (RGB = xyz, A = covered) to an OpenEXR
and/or a Blender float image (``images.write_outputs``); the vertex target as a colour attribute
(``vertex_bake``). They come from the union rule's ray masks (``core.raymask.bent_normals``).
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from ..core.errors import BakeError
from ..core.settings import BakeSettings
from . import images


def check_bent(settings: BakeSettings) -> None:
    if settings.compensation != "union":
        raise BakeError("bent normals come from the union rule's ray masks; set the overlap rule to Union")


def bent_target(target):
    """Where a camera or texture target's bent normals go (``images.write_outputs``' target), or
    None; their Blender image checked now, before the bake."""
    if target.bent_normals is None and target.bent_image is None:
        return None
    if target.bent_image is not None:
        images.check_image_target(target.bent_image, target.replace)
    return SimpleNamespace(out=target.bent_normals, preview=None, image=target.bent_image, replace=target.replace)


def write_bent_normals(where, normals, covered, shading, settings: BakeSettings, space: str = "world") -> dict:
    """Write (H, W, 3) bent normals (rows top to bottom) where ``bent_target`` says: RGB = xyz,
    A = covered (uncovered: 0); returns the JSON's ``bent_normals``: where, space and, given the
    shading normals (H, W, 3), the bent normals' mean tilt from them in degrees."""
    rgba = np.zeros(normals.shape[:2] + (4,), dtype=np.float32)
    rgba[covered, :3] = normals[covered]
    rgba[..., 3] = covered
    attributes = images.bake_attributes(settings, **{"pass": "bent normals", "space": space})
    report = {"where": images.write_outputs(rgba, where, attributes, "bent normals"), "space": space}
    if where.out is not None:
        report["out"] = str(where.out)
    if shading is not None and covered.any():
        n = shading[covered] / np.maximum(np.linalg.norm(shading[covered], axis=1), 1e-30)[:, None]
        tilt = np.degrees(np.arccos(np.clip(np.sum(normals[covered] * n, axis=1), -1.0, 1.0)))
        report["mean_tilt_degrees"] = round(float(tilt.mean()), 4)
    return report
