"""The command line's ``--target vertex`` and ``--target texture`` (cli.py dispatches here).

    bake SCENE.blend --target vertex --objects NAME[,NAME…] --delta D --falloff linear|step
         [--attribute AOV] [--domain POINT|CORNER] [--vertex-mode point|area]
         [--color-type FLOAT_COLOR|BYTE_COLOR] [--replace] --save OUT.blend
    bake SCENE.blend --target texture --objects NAME --uv UVMAP --size N [--margin PX]
         [--supersample S] --delta D --falloff linear|step --out OUT.exr [--preview P.png]
         [--save OUT.blend [--image NAME]] [--replace]

Every argument and path is checked before the scene is baked; SCENE.blend is never written (a
``--save`` that names it is an error), ``--save`` writes through a temporary file and a rename.
The report is the camera pass's JSON object (``seconds``, ``triangles``, ``pixels`` — the texels
of a texture, 0 for a vertex bake —, ``gl_renderer``, …) with ``receivers`` added.
"""
from __future__ import annotations

import os
import re
import sys
import time
from pathlib import Path

from ..core import files, image_io
from ..core.bake_targets import check_texture
from ..core.settings import BakeSettings


def _names(values) -> list[str]:
    """The object names of every --objects value (one string or a list of them): split at commas,
    a backslash-escaped comma (A\\,B) kept in the name."""
    if values is None:
        return []
    out = []
    for text in [values] if isinstance(values, str) else values:
        parts = re.split(r"(?<!\\),", text)
        out += [p.replace("\\,", ",").strip() for p in parts if p.strip()]
    return out


def _check_save(save, scene_path: Path, error):
    if save is None:
        return None
    save = image_io.check_writable(save)
    if save.suffix.lower() != ".blend":
        raise error(f"--save must name a .blend file, got {save}")
    same = save.resolve() == scene_path.resolve()
    if not same and save.exists():
        same = os.path.samefile(save, scene_path)
    if same:
        raise error(f"--save {save} is the scene being baked, which is never overwritten; "
                    "give another file")
    return save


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


def check_arguments(args, scene_path: Path, error):
    """Everything checkable without Blender: returns (objects, out, preview, save)."""
    objects = _names(getattr(args, "objects", None))
    if not objects:
        raise error(f"--target {args.target} needs --objects NAME[,NAME…], the meshes that receive the bake")
    if args.delta is not None:
        BakeSettings(args.delta, args.falloff, args.rule, args.nodes, args.compensation)
    save = _check_save(getattr(args, "save", None), scene_path, error)
    out = preview = None
    if args.target == "vertex":
        if save is None:
            raise error("--target vertex writes colour attributes into the scene: give --save OUT.blend "
                        "(SCENE.blend itself is never written)")
        for flag in ("out", "preview", "uv", "size", "image"):
            if getattr(args, flag, None) is not None:
                raise error(f"--{flag} is for the camera and texture targets, not --target vertex")
    else:
        if args.out is None:
            raise error("--target texture needs --out OUT.exr (or .png)")
        if getattr(args, "size", None) is None:
            raise error("--target texture needs --size N, the texture's width and height in texels")
        check_texture(args.size, getattr(args, "supersample", None) or 1,
                      16 if getattr(args, "margin", None) is None else args.margin)
        out = image_io.check_output(args.out, "--out", inputs=[scene_path])
        preview = (image_io.check_output(args.preview, "--preview", image_io.PREVIEW_SUFFIXES, [scene_path])
                   if args.preview else None)
        paths = [p.resolve() for p in (out, preview, save) if p is not None]
        if len(set(paths)) != len(paths):
            raise error("--out, --preview and --save must be different files")
        if getattr(args, "image", None) is not None and save is None:
            raise error("--image names the Blender image of the saved scene: give --save OUT.blend too")
    if args.width is not None or args.height is not None or args.camera is not None:
        raise error(f"--width, --height and --camera are for the camera target, not --target {args.target}")
    return objects, out, preview, save


def bake_target(args, scene_path: Path, scene_delta, error) -> dict:
    """Run one vertex or texture bake from parsed arguments; returns the JSON-able report.

    ``scene_delta(scene)``: the scene's own δ (cli._scene_delta); ``error``: the exception class
    of a bake that cannot run (cli.BakeError)."""
    objects, out, preview, save = check_arguments(args, scene_path, error)

    import bpy

    from ..core.gather import GatherRenderer  # noqa: F401  (GL errors surface as one line)
    from ..core.gl_context import create_context, renderer_string
    from .extract import as_rendered, extract_soup
    from .receivers import TargetError
    from .texture_bake import prepare_texture_bake, run_prepared
    from .vertex_bake import prepare_vertex_bake

    try:
        bpy.ops.wm.open_mainfile(filepath=str(scene_path.resolve()), load_ui=False)
    except RuntimeError as err:
        raise error(f"cannot open {scene_path}: {str(err).strip().splitlines()[-1]}") from None
    start = time.perf_counter()
    scene = bpy.context.scene
    if getattr(args, "frame", None) is not None:
        scene.frame_set(args.frame)
    delta = args.delta if args.delta is not None else scene_delta(scene)
    if delta is None:
        raise error("no --delta given and the scene has no AOV distance set; pass --delta in scene units")
    settings = BakeSettings(delta, args.falloff, args.rule, args.nodes, args.compensation)
    # the scene Cycles renders, not the viewport's: its receivers and occluders are read inside
    with as_rendered(bpy.context) as depsgraph:
        soup = extract_soup(depsgraph)
        replace = bool(getattr(args, "replace", False))
        try:
            if args.target == "vertex":
                job = prepare_vertex_bake(
                    depsgraph, objects, settings, attribute=args.attribute or "AOV",
                    domain=args.domain or "POINT", data_type=args.color_type or "FLOAT_COLOR",
                    mode=args.vertex_mode or "point", overwrite=replace, soup=soup)
            else:
                image = None
                if save is not None:
                    image = args.image or f"AOV_{objects[0]}"
                job = prepare_texture_bake(
                    depsgraph, objects, settings, uv_map=args.uv or "", size=args.size,
                    margin=16 if args.margin is None else args.margin, supersample=args.supersample or 1,
                    image_name=image, out=out, overwrite=replace, soup=soup, preview=preview)
        except (TargetError, ValueError) as err:
            raise error(str(err)) from None
    ctx = create_context()
    stats = run_prepared(job, ctx)
    if save is not None:
        if args.target == "texture":  # an image nothing uses yet is dropped on save without this
            bpy.data.images[args.image or f"AOV_{objects[0]}"].use_fake_user = True
        save_blend(save)
    seconds = time.perf_counter() - start
    report = {
        "seconds": round(seconds, 6),
        "triangles": int(soup.valid.sum()),
        "pixels": int(args.size) ** 2 if args.target == "texture" else 0,
        "gl_renderer": renderer_string(ctx),
        "target": args.target,
        "receivers": int(stats["receivers"]),
        "delta": settings.delta,
        "falloff": settings.falloff,
        "rule": settings.rule,
        "compensation": settings.compensation,
        "objects": objects,
        "occluders": int(stats["occluders"]),
        "mean_accessibility": float(stats["mean_accessibility"]),
        "not_receiving": stats.get("not_receiving", []),
        "timings": {k: round(float(v), 6) for k, v in stats.get("timings", {}).items()},
    }
    if settings.compensation == "union":
        from ..core.raymask import json_report
        report["union"] = json_report({})
    from ..core.soup import dropped
    from .extract import missing_libraries
    report["dropped_triangles"], warnings = dropped(soup)
    report["warnings"] = warnings + missing_libraries()
    for warning in report["warnings"]:
        print(f"aov: warning: {warning}", file=sys.stderr)
    if args.target == "vertex":
        report.update({"attribute": args.attribute or "AOV", "domain": args.domain or "POINT",
                       "vertex_mode": args.vertex_mode or "point",
                       "color_type": args.color_type or "FLOAT_COLOR",
                       "vertices": stats["vertices"], "corners": stats["corners"]})
    else:
        report.update({"uv": stats["uv"], "size": stats["size"], "margin": stats["margin"],
                       "supersample": stats["supersample"], "covered_texels": stats["texels_covered"],
                       "warnings": stats["warnings"], "out": str(out)})
        if preview is not None:
            report["preview"] = str(preview)
        if save is not None:
            report["image"] = args.image or f"AOV_{objects[0]}"
    if save is not None:
        report["save"] = str(save)
    return report
