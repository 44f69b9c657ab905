"""UV texture bakes into Blender images and files: read the receivers' UV maps, hand the texel
gather to a worker, write.

Thin: the work is ``core.bake_targets.texture_bake_steps``. ``prepare_texture_bake`` (main
thread) reads and checks everything and returns an ``operators.PreparedBake``: ``make_steps(ctx)``
never touches bpy, ``apply(result)`` (main thread) writes the file first, then the image
(``images.store_image``: float, Non-Color, packed), so a cancelled or failed bake leaves every image
as it was. RGBA = (accessibility ×3, coverage before the margin), as the camera pass's EXR.

Several objects bake into one image through their UV maps (an atlas); modifiers are fine here (the
evaluated mesh and its UVs are baked).
"""
from __future__ import annotations

from ..core.bake_targets import check_texture, texture_bake_steps
from ..core.gather import GatherRenderer, Occluders, limits_for_memory
from ..core.settings import BakeSettings
from ..core.uv_raster import MAX_TILE, UVRasterizer
from . import images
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


def prepare_texture_bake(depsgraph, objects, settings: BakeSettings, *, uv_map: str = "",
                         size: int = 1024, margin: int = 16, supersample: int = 1,
                         image_name: str | None = None, out=None, overwrite: bool = False,
                         memory_limit: int | None = None, soup=None, preview=None):
    """A ``PreparedBake`` of ``objects`` (mesh objects or names) into a size² texture.

    ``image_name``: the Blender image to fill (None: none); ``out``: an .exr (or .png) file to
    write (None: none); ``preview``: an 8-bit PNG as well. ``apply(result)`` returns the stats
    (``where``, ``warnings``, ``receivers``…).
    """
    from .operators import PreparedBake

    if objects and isinstance(objects[0], str):
        objects = find_objects(objects)
    if not objects:
        raise TargetError("no mesh to bake; select the meshes that receive the bake")
    size, supersample, margin = check_texture(size, supersample, margin)
    if image_name is None and out is None:
        raise TargetError("the texture bake has nowhere to go; give an image or a file")
    if image_name is not None:
        images.check_image_target(image_name, overwrite)
    uv_names = [uv_map_name(obj, uv_map) for obj in objects]
    meshes = []
    for obj, name in zip(objects, uv_names):
        receiver, _ = read_receiver(obj, depsgraph, uv_name=name)
        if len(receiver.triangles) == 0:
            raise TargetError(f"object {obj.name!r} has no faces to bake")
        meshes.append(receiver)
    if soup is None:
        soup = extract_soup(depsgraph)
    link_to_soup(meshes, soup)
    occluders = Occluders.from_soup(soup, settings)
    limits = limits_for_memory(memory_limit)
    tile = tile_for_memory(memory_limit)
    triangles = int(soup.valid.sum())
    uv_label = repr(uv_names[0]) if len(set(uv_names)) == 1 else "the UV maps"
    attributes = {"aov:delta": str(settings.delta), "aov:falloff": settings.falloff,
                  "aov:target": "texture", "aov:objects": ",".join(o.name for o in objects),
                  "aov:uv": ",".join(uv_names)}

    def make_steps(ctx):
        return texture_bake_steps(GatherRenderer(ctx), UVRasterizer(ctx), meshes, occluders, settings,
                                  size, supersample, margin, uv_name=uv_label, tile=tile, **limits)

    def apply(result):
        rgba = result.rgba()
        where = []
        if out is not None:  # the file first: if it fails, the scene is still untouched
            if str(out).lower().endswith(".png"):
                images.write_png(out, rgba)
            else:
                images.write_exr(out, rgba, attributes)
            where.append(str(out))
        if preview is not None:
            images.write_png(preview, rgba)
            where.append(str(preview))
        if image_name is not None:
            image = images.store_image(image_name, rgba, "texture", overwrite=overwrite)
            where.append(f"image '{image.name}'")
        covered = result.accessibility[result.coverage]
        return {"where": where, "warnings": list(result.warnings),
                "receivers": int(result.stats["receivers"]), "occluders": int(len(occluders)),
                "texels_covered": int(result.coverage.sum()), "size": size,
                "supersample": supersample, "margin": margin, "uv": uv_names,
                "not_receiving": [m.name for m in meshes if not m.receives],
                "mean_accessibility": float(covered.mean()) if covered.size else 1.0,
                "gather": {k: v for k, v in result.stats.items() if not k.startswith("seconds")},
                "timings": {k: v for k, v in result.stats.items() if k.startswith("seconds")}}

    return PreparedBake("texture", make_steps, apply, triangles=triangles,
                        receivers=size * size * supersample * supersample,
                        stats={"size": f"{size}×{size}", "objects": [o.name for o in objects]})


def run_prepared(job, ctx=None, progress=None):
    """Run a ``PreparedBake`` to the end on this thread (command line, scripts, tests): its
    steps on ``ctx`` (a new context when None), then ``apply``. Returns apply's stats."""
    from ..core.gl_context import create_context

    ctx = ctx or create_context()
    steps = job.make_steps(ctx)
    while True:
        try:
            fraction, text = next(steps)
        except StopIteration as done:
            result = done.value
            break
        if progress:
            progress(fraction, text)
    return job.apply(result)


__all__ = ["prepare_texture_bake", "run_prepared", "uv_map_name"]
