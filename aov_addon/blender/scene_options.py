"""The panel's properties (``Scene.aov``, the selection) as the frozen options the job layer takes:
read once when an operator starts or the preview redraws; nothing below reads properties."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import bpy

from ..core import image_io
from ..core.errors import BakeError
from ..core.grading import check_grading
from ..core.options import CameraTarget, TextureTarget, VertexTarget
from ..core.settings import LOD_MODES, BakeSettings


def settings_from_scene(scene) -> BakeSettings:
    """The scene's AOV settings as the frozen ``BakeSettings`` (raises ``SettingsError``)."""
    aov = scene.aov
    return BakeSettings(aov.delta, aov.falloff, aov.rule, aov.nodes, aov.compensation,
                        LOD_MODES[aov.lod])


def every_settings_from_scene(scene) -> list[BakeSettings]:
    """``settings_from_scene`` at Distance δ and at each non-zero of More Distances (packed into
    the image's channels)."""
    first = settings_from_scene(scene)
    return [first] + [BakeSettings(d, first.falloff, first.rule, first.nodes, first.compensation, first.lod)
                      for d in scene.aov.more_deltas if d > 0]


def _output_file(aov):
    """The panel's File path, checked writable (an existing file only with Overwrite), or None."""
    if not aov.use_image and not aov.filepath:
        raise BakeError("the bake has nowhere to go; tick Image or give a File path")
    if not aov.filepath:
        return None
    try:
        return image_io.check_writable(bpy.path.abspath(aov.filepath), overwrite=aov.overwrite)
    except OSError as error:
        raise BakeError(f"{error}; change the File path") from None


def _bent_file(out, overwrite: bool):
    """The bent normals' file beside the panel's File (OUT_bent.exr), checked writable, or None."""
    if out is None:
        return None
    path = Path(out).with_name(Path(out).stem + "_bent.exr")
    try:
        return image_io.check_writable(path, overwrite=overwrite)
    except OSError as error:
        raise BakeError(f"{error}; change the File path") from None


def _selected_meshes(context) -> tuple:
    objects = tuple(o for o in context.selected_objects if o.type == "MESH")
    if not objects:
        raise BakeError("no mesh is selected; select the meshes that receive the bake")
    return objects


def camera_view_from_scene(context) -> CameraTarget:
    """The panel's camera view (camera, resolution, sparse), with no output yet."""
    aov = context.scene.aov
    size = {} if aov.use_scene_resolution else {"width": int(aov.width), "height": int(aov.height)}
    return CameraTarget(camera=aov.camera.name if aov.camera else None, sparse=int(aov.sparse), **size)


def target_from_scene(context, kind: str):
    """The target of the panel's bake ``kind`` ("camera", "vertex", "texture")."""
    aov = context.scene.aov
    intensity, contrast = check_grading(aov.intensity, aov.contrast)
    grading = {"intensity": intensity, "contrast": contrast}
    if kind == "vertex":
        return VertexTarget(objects=_selected_meshes(context), attribute=aov.attribute, domain=aov.domain,
                            mode=aov.vertex_mode, data_type=aov.data_type, replace=aov.overwrite,
                            bent_attribute=f"{aov.attribute}_Bent" if aov.bent_normals else None,
                            bent_space=aov.bent_space.lower() if aov.domain == "CORNER" else "world", **grading)
    out = _output_file(aov)
    image = aov.image_name if aov.use_image else None
    bent = {}
    if aov.bent_normals:
        bent = {"bent_image": f"{image} Bent" if image else None,
                "bent_normals": _bent_file(out, aov.overwrite)}
    if kind == "camera":
        return replace(camera_view_from_scene(context), out=out, image=image, replace=aov.overwrite, **bent,
                       **grading)
    return TextureTarget(objects=_selected_meshes(context), uv=aov.uv_map, size=aov.texture_size,
                         margin=aov.margin, supersample=aov.supersample, out=out, image=image,
                         replace=aov.overwrite, bent_space=aov.bent_space.lower(), **bent, **grading)
