"""The one way a bake runs: the panel's operators, ``blender -b … -c aov bake`` and
``python -m aov_addon bake`` all come through here.

* ``prepare(context, target, settings, memory_limit)``: a ``core.prepared.PreparedBake`` of one
  target (``core.options.CameraTarget``, ``VertexTarget`` or ``TextureTarget``) in the open scene,
  read as Cycles renders it (``extract.as_rendered``). The operators hand it to a worker thread
  (``core.worker``); the command line runs it on its own thread.
* ``bake_file(path, frame, kernel, target, progress)``: the command line's bake of one scene file
  and frame: open it, prepare, run with progress, apply, save ``target.save``, and the JSON report.

Everything that can fail is checked in ``prepare``, before any GPU work; ``apply`` is the only part
that changes Blender data or writes files.
"""
from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import bpy
import numpy as np

from ..core import camera as camera_model
from ..core import image_io, lod
from ..core.alpha import ALPHA_NEEDS_UNION
from ..core.errors import BakeError
from ..core.grading import grade
from ..core.grading import report as grading_report
from ..core.options import CameraTarget, KernelOptions
from ..core.packing import delta_attributes, each_delta, packed_report
from ..core.pass_options import CHUNK_PIXELS, PassOptions, prisms_per_draw
from ..core.prepared import PreparedBake, run
from ..core.raymask import bent_normals
from ..core.settings import LOD_NAMES, BakeSettings, check_resolution
from ..core.soup import OBJECT_FALLOFFS, dropped
from . import images
from .bent_outputs import bent_target, check_bent, write_bent_normals
from .blend_files import save_blend
from .extract import as_rendered, camera_params, extract_soup, missing_libraries

# bytes per pixel of the camera pass: two RGBA32F G-buffer targets, depth, two R32F sums, and the
# three arrays read back; bytes per prism in one draw call's instance buffer
CAMERA_BYTES_PER_PIXEL = 16 + 16 + 4 + 4 + 4 + 4 * 9
PRISM_BYTES = 40
MIN_CHUNK = 1024


def prepare(context, target, settings, memory_limit: int | None = None) -> PreparedBake:
    """A prepared bake of ``target`` in ``context.scene`` (main thread; changes nothing).
    ``settings``: a ``BakeSettings``, or a list of up to four that differ in δ, packed into the
    image's channels (camera and texture targets: ``image_io.packed_rgba``)."""
    every = list(settings) if isinstance(settings, (list, tuple)) else [settings]
    if len(every) > 1 and target.kind == "vertex":
        raise BakeError("several distances pack into an image's channels: the camera and texture "
                        "targets, not --target vertex (yet)")
    if len(every) > 4:
        raise BakeError(f"at most four distances pack into R, G, B, A; got {len(every)}")
    mode = LOD_NAMES[every[0].lod]
    with as_rendered(context) as depsgraph:   # the scene Cycles renders, not the viewport's
        soup = extract_soup(depsgraph)
        # levels of detail decided once for this scene (auto: lod.wanted), not again by each pass
        every = [replace(s, lod=lod.wanted(soup, s)) for s in every]
        settings = every[0] if len(every) == 1 else every
        if target.kind == "camera":
            job = _prepare_camera(context.scene, soup, target, every, memory_limit)
        elif target.kind == "vertex":
            from .vertex_bake import prepare_vertex_bake
            job = prepare_vertex_bake(depsgraph, target, settings, memory_limit=memory_limit, soup=soup)
        else:
            from .texture_bake import prepare_texture_bake
            job = prepare_texture_bake(depsgraph, target, settings, memory_limit=memory_limit, soup=soup)
    job.report["dropped_triangles"], job.warnings = dropped(soup)
    # what the levels of detail resolved to (the camera's report adds their prisms) and the mode asked
    job.report["lod"], job.report["lod_mode"] = every[0].lod, mode
    job.warnings += soup.warnings
    if soup.alpha is not None and any(s.compensation != "union" for s in every):
        job.warnings.append(ALPHA_NEEDS_UNION)   # every target bakes them opaque then
    if soup.alpha is not None:   # the triangles whose material's alpha masks them
        job.report["alpha_masked_triangles"] = int((soup.alpha.masked & soup.valid).sum())
        job.report["alpha_images"] = len(soup.alpha.images)
    if soup.object_scales is not None:   # the objects that occlude within a δ of their own
        job.report["distance_scales"] = {name: float(s) for name, s in zip(soup.object_names, soup.object_scales)
                                         if s != 1.0}
    if soup.object_falloffs is not None:  # ... or with a falloff of their own
        job.report["falloffs"] = {name: OBJECT_FALLOFFS[int(f)] for name, f in zip(soup.object_names,
                                                                                  soup.object_falloffs) if f}
    job.warnings += missing_libraries()
    return job


def _memory_chunk(fixed_bytes: int, limit: int | None, what: str, pixels: int = CHUNK_PIXELS) -> int:
    """Prisms per draw call of a pass of ``pixels`` (``prisms_per_draw``) that fit the memory
    limit next to ``fixed_bytes``."""
    chunk = prisms_per_draw(pixels)
    if limit is None:
        return chunk
    if fixed_bytes + MIN_CHUNK * PRISM_BYTES > limit:
        raise BakeError(f"the {what} needs about {fixed_bytes / 2**20:.0f} MB of GPU memory, more than "
                        f"the limit of {limit / 2**20:.0f} MB; lower the resolution or raise "
                        "the GPU memory limit in the add-on's preferences")
    return int(min(chunk, (limit - fixed_bytes) // PRISM_BYTES))


def _camera_view(scene, target: CameraTarget):
    camera_object = None
    if target.camera:
        camera_object = bpy.data.objects.get(target.camera)
        if camera_object is None:
            where = Path(bpy.data.filepath).name or f"scene {scene.name!r}"
            raise BakeError(f"no object named {target.camera!r} in {where}")
    cam = camera_params(scene, camera_object)
    if target.width is not None:
        cam = replace(cam, width=int(target.width), height=int(target.height))
    check_resolution(cam.width, cam.height)
    return cam


def _prepare_camera(scene, soup, target: CameraTarget, every: list, memory_limit) -> PreparedBake:
    from ..core.camera_pass import CameraPassRenderer
    from ..core.upsample import check_sparse, sparse_steps

    if target.image is None and target.out is None:
        raise BakeError("the camera bake has nowhere to go; give an image or a file")
    if target.image is not None:
        images.check_image_target(target.image, target.replace)
    cam = _camera_view(scene, target)
    w, h = cam.width, cam.height
    sparse = check_sparse(target.sparse, w, h)
    if len(soup) == 0 or not soup.valid.any():
        where = Path(bpy.data.filepath).name or "the scene"
        raise BakeError(f"{where} has no visible mesh with faces to bake; show or add the objects to bake")
    chunk = _memory_chunk(w * h * CAMERA_BYTES_PER_PIXEL, memory_limit, f"{w}×{h} camera bake", w * h)

    settings = every[0]
    bent_where = bent_target(target)
    bent = bent_where is not None
    if bent:
        check_bent(settings)
        if sparse > 1 or len(every) > 1:
            raise BakeError("bent normals are baked at every pixel and one distance: drop --sparse and "
                            "the more distances")

    def one_pass(ctx, settings):
        if sparse > 1:
            return sparse_steps(CameraPassRenderer(ctx), soup, cam, settings, sparse)
        return CameraPassRenderer(ctx).steps(soup, cam, settings, PassOptions(chunk=chunk, bent=bent))

    def make_steps(ctx):
        if len(every) == 1:
            return one_pass(ctx, settings)
        return each_delta(ctx, every, lambda ctx, i: one_pass(ctx, every[i]))

    def apply(result):
        results = result if isinstance(result, list) else [result]
        result = results[0]
        rgba = image_io.packed_rgba([grade(r.accessibility, target.intensity, target.contrast) for r in results],
                                    result.coverage)
        where = images.write_outputs(rgba, target, images.bake_attributes(settings, **delta_attributes(every)), "camera")
        report = {**_camera_report(result, settings), **grading_report(target.intensity, target.contrast)}
        if len(every) > 1:
            report.update(packed_report(every, [r.accessibility[r.coverage] for r in results]))
        if bent:
            world = result.normal.reshape(-1, 3) @ camera_model.normalized_world_from_camera(cam)[:3, :3].T
            normals = bent_normals(result.unblocked.reshape(-1, 3), world).reshape(h, w, 3)
            report["bent_normals"] = write_bent_normals(bent_where, normals, result.coverage,
                                                        world.reshape(h, w, 3), settings)
            where += [f"bent normals {w}" for w in report["bent_normals"]["where"]]
        return {"where": where, "prisms": result.stats.get("prisms", 0), "report": report, "result": result}

    report = {"width": int(w), "height": int(h), "sparse": int(sparse)}
    return PreparedBake("camera", make_steps, apply, triangles=int(soup.valid.sum()), receivers=w * h,
                        stats={"size": f"{w}×{h}"}, report=report)


def _camera_report(result, settings: BakeSettings) -> dict:
    """The camera pass's own JSON fields (a sparse pass reports its coarse pass's counts)."""
    from ..core.raymask import json_report

    covered = result.accessibility[result.coverage]
    stats = {k.removeprefix("coarse_"): v for k, v in result.stats.items()}
    report = {"prisms": result.stats["prisms"], "quad_prisms": stats.get("quad_prisms", 0),
              "covered_pixels": int(result.coverage.sum()),
              "mean_accessibility": float(covered.mean()) if covered.size else 1.0,
              "timings": {k: round(v, 6) for k, v in result.stats.items() if k.startswith("seconds_")},
              "gpu_bytes": int(stats.get("gpu_bytes", 0))}
    if "settings_used" in stats:  # a δ far beyond the scene runs at its limit (settings.for_extent)
        report["settings_used"] = stats["settings_used"]
    if settings.compensation == "union":
        report["union"] = json_report(stats)
    if "lod" in stats:  # the levels' prisms of the pass (core/lod.py)
        report["lod"] = stats["lod"]
    return report


def scene_delta(scene) -> float | None:
    """The scene's own δ: the add-on's Scene.aov.delta is stored as the custom property aov_delta."""
    value = scene.get("aov_delta") if hasattr(scene, "get") else None
    if value is None:
        return None
    try:
        return float(value)
    except (TypeError, ValueError):
        raise BakeError(f"the scene's aov_delta property is {value!r}, not a distance; set the AOV "
                        "distance in the scene, or pass --delta") from None


def open_scene(path: Path, frame: int | None):
    """Open ``path`` (never written) at ``frame`` (None: its current frame); returns the scene."""
    try:
        bpy.ops.wm.open_mainfile(filepath=str(Path(path).resolve()), load_ui=False)
    except RuntimeError as error:
        raise BakeError(f"cannot open {path}: {str(error).strip().splitlines()[-1]}") from None
    scene = bpy.context.scene
    if frame is not None:
        scene.frame_set(frame)
    return scene


def bake_file(path: Path, frame: int | None, kernel: KernelOptions, target, progress=None,
              device: str = "auto") -> dict:
    """The command line's bake of one scene file and frame on the GL path ``device`` chooses
    (``gl_device.resolve``); returns the JSON report."""
    from ..core.gl_context import renderer_string
    from . import gl_device

    scene = open_scene(path, frame)
    start = time.perf_counter()
    every = kernel.every_settings(scene_delta(scene) if kernel.delta is None else None)
    settings = every[0]
    path_name = gl_device.resolve(device, target.kind, settings.compensation)
    job = prepare(bpy.context, target, every if len(every) > 1 else settings)
    ctx = gl_device.create(path_name)
    try:
        stats = run(job, ctx, progress)
        gl_renderer = renderer_string(ctx)
    finally:
        ctx.release()
    job.report["gl_path"] = path_name
    if getattr(target, "save", None) is not None:
        if target.kind == "texture" and target.image is not None:
            bpy.data.images[target.image].use_fake_user = True  # else dropped on save: nothing uses it yet
        save_blend(target.save)
    report = _report(job, stats, target, settings, time.perf_counter() - start, gl_renderer)
    if target.check_cycles:
        check = {"camera": check_against_cycles, "vertex": _check_vertex, "texture": _check_texture}[target.kind]
        report["check_cycles"] = check(scene, target, settings, stats, report)
    return report


def _check_vertex(scene, target, settings: BakeSettings, stats: dict, report: dict) -> dict:
    """``--check-cycles`` of a vertex bake (numbers only)."""
    return {**vertex_check(scene, settings, stats, target.check_cycles), "aov_seconds": report["seconds"]}


def _check_texture(scene, target, settings: BakeSettings, stats: dict, report: dict) -> dict:
    """``--check-cycles`` of a texture bake; its error map written to ``target.error_map``."""
    check, error_map = texture_check(scene, settings, stats, target.check_cycles)
    images.write_exr(target.error_map, error_map, images.bake_attributes(
        settings, check="cycles", samples=target.check_cycles))
    return {**check, "aov_seconds": report["seconds"], "error_map": str(target.error_map)}


def vertex_check(scene, settings: BakeSettings, stats: dict, samples: int) -> dict:
    """A vertex bake's applied ``stats`` against Cycles' own AO bake of the same meshes, per vertex."""
    from ..core.metrics import error_stats
    from .cycles_bake import vertex_truth

    a, b, seconds = vertex_truth(scene, stats["objects"], settings, samples)
    values = stats["point_values"]
    return {"samples": int(samples), **error_stats(values, a, b, np.ones(len(values), dtype=bool)),
            "cycles_seconds": round(seconds, 6)}


def texture_check(scene, settings: BakeSettings, stats: dict, samples: int):
    """(stats, error map) of a texture bake's applied ``stats`` against Cycles' own AO bake into
    an image of the same UV maps, over the texels both cover."""
    from .cycles_bake import texture_truth
    from .cycles_check import compare

    result = stats["result"]
    a, b, covered, seconds = texture_truth(scene, stats["objects"], stats["uv"], result.accessibility.shape[0],
                                           settings, samples)
    check, error_map = compare(result.accessibility[::-1], result.coverage[::-1], a, b, covered)
    return {"samples": int(samples), **check, "cycles_seconds": round(seconds, 6)}, error_map


def check_against_cycles(scene, target: CameraTarget, settings: BakeSettings, applied: dict, report: dict) -> dict:
    """The command line's ``--check-cycles`` of a camera bake: the comparison's stats, and its
    error map written to ``target.error_map``."""
    stats, error_map = compare_with_cycles(scene, target, settings, applied["result"], target.check_cycles,
                                           bool(report.get("alpha_masked_triangles")))
    images.write_exr(target.error_map, error_map, images.bake_attributes(
        settings, check="cycles", samples=target.check_cycles))
    return {**stats, "aov_seconds": report["seconds"], "error_map": str(target.error_map)}


def compare_with_cycles(scene, target: CameraTarget, settings: BakeSettings, result, samples: int,
                        alpha: bool = False):
    """(stats, error map (H, W, 4)) of a camera bake's ``result`` against Cycles AO of the same
    view at ``samples`` a pixel (cycles_check; main thread: Cycles renders here); alpha: the scene
    has alpha-masked materials (Cycles then renders with them, not a plain diffuse)."""
    from .cycles_check import compare, cycles_truth

    camera = bpy.data.objects.get(target.camera) if target.camera else None
    height, width = result.accessibility.shape
    a, b, truth_alpha, seconds, footprint = cycles_truth(scene, camera, width, height, settings, samples, alpha)
    stats, error_map = compare(result.accessibility, result.coverage, a, b, truth_alpha, footprint)
    return {"samples": int(samples), **stats, "cycles_seconds": round(seconds, 6)}, error_map


def _report(job: PreparedBake, stats: dict, target, settings: BakeSettings, seconds: float,
            gl_renderer: str) -> dict:
    """The last JSON line of one bake (the command line's contract: README › The bake command)."""
    pixels = {"camera": job.receivers, "texture": int(getattr(target, "size", 0)) ** 2}.get(target.kind, 0)
    report = {"seconds": round(seconds, 6), "triangles": job.triangles, "pixels": pixels,
              "gl_renderer": gl_renderer, "target": target.kind}
    if target.kind != "camera":
        report["receivers"] = int(stats["receivers"])
    report.update({"delta": settings.delta, "falloff": settings.falloff, "rule": settings.rule,
                   "compensation": settings.compensation, "lod": settings.lod})
    report.update(job.report)
    report.update(stats.get("report", {}))
    report["warnings"] = list(dict.fromkeys(job.warnings + list(stats.get("warnings", []))))
    for name in ("out", "preview", "save"):
        if getattr(target, name, None) is not None:
            report[name] = str(getattr(target, name))
    if target.kind == "texture" and target.save is not None:
        report["image"] = target.image
    return report
