"""UV texture bakes into Blender images and files: read the receivers' UV maps, hand the texel
gather to a worker, write.

Thin: the work is ``core.bake_targets.texture_bake_steps``. ``prepare_texture_bake`` (main
thread) reads and checks everything and returns a ``core.prepared.PreparedBake``: ``make_steps(ctx)``
never touches bpy, ``apply(result)`` (main thread) writes the file first, then the image
(``images.store_image``: float, Non-Color, packed), so a cancelled or failed bake leaves every image
as it was. RGBA = (accessibility ×3, coverage before the margin), as the camera pass's EXR.

Several objects bake into one image through their UV maps (an atlas); modifiers are fine here (the
evaluated mesh and its UVs are baked).
"""
from __future__ import annotations

from ..core.bake_targets import check_texture, texture_bake_steps
from ..core.gather import GatherRenderer, limits_for_memory
from ..core.gather_plan import Occluders
from ..core.grading import grade
from ..core.grading import report as grading_report
from ..core.image_io import packed_rgba
from ..core.packing import delta_attributes, each_delta, packed_report
from ..core.options import TextureTarget
from ..core.prepared import PreparedBake
from ..core.raymask import bent_normals, json_report
from ..core.uv_raster import MAX_TILE, UVRasterizer
from . import images
from .bent_outputs import bent_target, check_bent, write_bent_normals
from .extract import extract_soup
from .receivers import TargetError, find_objects, link_to_soup, read_receiver


def uv_map_name(obj, uv_map: str) -> str:
    """``uv_map``, or the object's active render UV map when empty; a clear error without one."""
    if uv_map:
        return uv_map
    layers = obj.data.uv_layers
    for layer in layers:
        if layer.active_render:
            return layer.name
    raise TargetError(f"object {obj.name!r} has no UV map; add one (UV Editing > Unwrap) before "
                      "baking a texture")


def tile_for_memory(limit: int | None) -> int:
    """UV G-buffer tile side for a GPU memory budget (20 bytes per sample, a quarter of it)."""
    if limit is None:
        return MAX_TILE
    return int(max(64, min(MAX_TILE, (int(limit) // 4 // 20) ** 0.5)))


def prepare_texture_bake(depsgraph, target: TextureTarget, settings,
                         memory_limit: int | None = None, soup=None) -> PreparedBake:
    """A ``PreparedBake`` of ``target.objects`` (mesh objects or names) into a size² texture:
    the Blender image ``target.image`` and/or the file ``target.out`` (.exr or .png), and an 8-bit
    PNG ``target.preview``. ``settings``: a ``BakeSettings``, or a list of up to four at other δ,
    packed into the channels (``image_io.packed_rgba``). ``apply(result)`` returns the stats
    (``where``, ``warnings``, ``receivers``…)."""
    every = list(settings) if isinstance(settings, (list, tuple)) else [settings]
    settings = every[0]
    objects = list(target.objects)
    if objects and isinstance(objects[0], str):
        objects = find_objects(objects)
    if not objects:
        raise TargetError("no mesh to bake; select the meshes that receive the bake")
    size, supersample, margin = check_texture(target.size, target.supersample, target.margin)
    if target.image is None and target.out is None:
        raise TargetError("the texture bake has nowhere to go; give an image or a file")
    if target.image is not None:
        images.check_image_target(target.image, target.replace)
    uv_names = [uv_map_name(obj, target.uv) for obj in objects]
    meshes = []
    tangent = target.bent_space == "tangent" and (target.bent_normals is not None or target.bent_image is not None)
    if target.bent_space not in ("world", "tangent"):
        raise TargetError(f"the bent normals' space must be world or tangent, got {target.bent_space!r}")
    for obj, name in zip(objects, uv_names):
        receiver, _ = read_receiver(obj, depsgraph, uv_name=name, tangents=tangent)
        if len(receiver.triangles) == 0:
            raise TargetError(f"object {obj.name!r} has no faces to bake")
        meshes.append(receiver)
    if soup is None:
        soup = extract_soup(depsgraph)
    link_to_soup(meshes, soup)
    occluders = [Occluders.from_soup(soup, s) for s in every]
    limits = limits_for_memory(memory_limit)
    tile = tile_for_memory(memory_limit)
    uv_label = repr(uv_names[0]) if len(set(uv_names)) == 1 else "the UV maps"
    names = [o.name for o in objects]

    bent_where = bent_target(target)
    bent = bent_where is not None
    if bent:
        check_bent(settings)
        if len(every) > 1:
            raise TargetError("bent normals are baked at one distance: drop the more distances")

    def one_pass(ctx, i):
        return texture_bake_steps(GatherRenderer(ctx), UVRasterizer(ctx), meshes, occluders[i], every[i],
                                  size, supersample, margin, uv_name=uv_label, tile=tile, bent=bent,
                                  bent_space=target.bent_space, **limits)

    def make_steps(ctx):
        if len(every) == 1:
            return one_pass(ctx, 0)
        return each_delta(ctx, every, one_pass)

    def apply(result):
        results = result if isinstance(result, list) else [result]
        result = results[0]
        rgba = packed_rgba([grade(r.accessibility[::-1], target.intensity, target.contrast) for r in results],
                           result.coverage[::-1])   # rows top to bottom, as the EXR
        where = images.write_outputs(rgba, target, images.bake_attributes(
            settings, target="texture", objects=",".join(names), uv=",".join(uv_names), **delta_attributes(every)),
            "texture")
        covered = result.accessibility[result.coverage]
        stats = {"where": where, "warnings": list(result.warnings),
                 "receivers": int(result.stats["receivers"]), "occluders": int(len(occluders[0])),
                 "texels_covered": int(result.coverage.sum()), "size": size,
                 "supersample": supersample, "margin": margin, "uv": uv_names,
                 "not_receiving": [m.name for m in meshes if not m.receives],
                 "mean_accessibility": float(covered.mean()) if covered.size else 1.0,
                 "gather": {k: v for k, v in result.stats.items() if not k.startswith("seconds")},
                 "timings": {k: v for k, v in result.stats.items() if k.startswith("seconds")}}
        report = {k: stats[k] for k in ("occluders", "mean_accessibility", "not_receiving", "uv")}
        report.update(grading_report(target.intensity, target.contrast))
        report.update({"timings": {k: round(float(v), 6) for k, v in stats["timings"].items()},
                       "covered_texels": stats["texels_covered"]})
        if settings.compensation == "union":
            report["union"] = json_report({})
        if len(every) > 1:
            report.update(packed_report(every, [r.accessibility[r.coverage] for r in results]))
        if bent:
            mean = result.unblocked[::-1].reshape(-1, 3)     # rows top to bottom, as the EXR
            normals = bent_normals(mean, mean).reshape(size, size, 3)
            report["bent_normals"] = write_bent_normals(bent_where, normals, result.filled[::-1], None, settings,
                                                        target.bent_space)
            stats["where"] += [f"bent normals {w}" for w in report["bent_normals"]["where"]]
        return {**stats, "report": report, "result": result, "objects": objects}

    return PreparedBake("texture", make_steps, apply, triangles=int(soup.valid.sum()),
                        receivers=size * size * supersample * supersample,
                        stats={"size": f"{size}×{size}", "objects": names},
                        report={"objects": names, "size": size, "margin": margin, "supersample": supersample})


__all__ = ["prepare_texture_bake", "uv_map_name"]
