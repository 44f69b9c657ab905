"""``python -m aov_addon bake …`` and ``blender -b … -c aov bake …``: one implementation.

The contract scripts rely on (keep it stable, extend it compatibly):

    bake SCENE.blend --target camera [--camera NAME] --delta D --falloff linear|step
         [--width W --height H] --out OUT.exr [--preview OUT.png] [--rule exact|quadrature|paper|split]
         [--compensation union|objects|none] [--nodes N] [--sparse K]

writes a float32 RGBA OpenEXR (R = G = B = accessibility, A = coverage, rows top to bottom) and
prints, as its last stdout line, one JSON object with at least ``seconds`` (the bake after the
scene is loaded), ``triangles``, ``pixels`` and ``gl_renderer``. Errors exit non-zero with one
line on stderr; nothing is written half-way.

``main(argv) -> int`` is what tests and the Blender CLI command call.
"""
from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from pathlib import Path

from .core.kernel import DEFAULT_NODES, FALLOFFS
from .core.settings import COMPENSATIONS, DEFAULT_COMPENSATION, RULES, BakeSettings, SettingsError, check_resolution

TARGETS = ("camera", "vertex", "texture")


class BakeError(RuntimeError):
    """A bake that cannot run, with a sentence that says what to change."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise BakeError(message)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="aov", description="Bake ambient occlusion with Ambient Occlusion Volumes.")
    sub = parser.add_subparsers(dest="command", required=True)
    bake = sub.add_parser("bake", help="bake accessibility from a .blend file")
    bake.add_argument("scene", nargs="*", help=".blend file(s) to read (never modified); inside "
                      "`blender -b SCENE.blend -c aov bake`, the file Blender opened")
    bake.add_argument("--frames", help="bake frames A-B (or N) of an animated scene, one file per "
                      "frame: the last run of # in an output path is the frame number, else _0001 "
                      "is added before the extension; with several .blend files, {name} in a path "
                      "or a folder gives each file its own outputs")
    bake.add_argument("--target", choices=TARGETS, default="camera")
    bake.add_argument("--camera", help="camera object name (default: the scene's active camera)")
    bake.add_argument("--delta", type=float, help="occlusion distance δ in scene units "
                      "(default: the scene's AOV setting or custom property aov_delta)")
    bake.add_argument("--falloff", choices=FALLOFFS, default="linear",
                      help="linear: weight 1 − t/δ; step: occluders within δ count fully (Cycles AO)")
    bake.add_argument("--rule", choices=RULES, default="exact",
                      help="exact: triangle clipped to the δ-ball, closed form; quadrature: linear "
                      "as Gauss–Legendre over radii; paper: McGuire's g(d)·form factor; "
                      "split: paper on triangles bisected to edges ≤ δ/2")
    bake.add_argument("--nodes", type=int, default=DEFAULT_NODES,
                      help="Gauss–Legendre nodes of the quadrature rule")
    bake.add_argument("--compensation", choices=COMPENSATIONS, default=DEFAULT_COMPENSATION,
                      help="union: every direction counts once, as a ray sees the nearest surface "
                      "(the default); objects: occluding objects combine as independent "
                      "(1 − Π(1 − AOᵢ)); none: plain sum")
    bake.add_argument("--sparse", type=int, default=1,
                      help="camera: compute one pixel in K×K and upsample edge-aware to every pixel "
                      "(the paper's sparse sampling; default 1: every pixel)")
    bake.add_argument("--width", type=int, help="pixels (default: the scene's render resolution)")
    bake.add_argument("--height", type=int)
    bake.add_argument("--out", help="OpenEXR file to write (camera and texture targets)")
    bake.add_argument("--preview", help="also write an 8-bit PNG preview here")
    bake.add_argument("--overwrite", action="store_true", default=True, help=argparse.SUPPRESS)
    # vertex and texture targets (blender/cli_targets.py)
    bake.add_argument("--objects", action="append",
                      help="vertex, texture: the receiving meshes, NAME[,NAME…]; repeat it, or write "
                      r"a comma in a name as \, (--objects 'A\,B')")
    bake.add_argument("--save", help="vertex, texture: write the baked scene to this new .blend "
                      "(never SCENE.blend)")
    bake.add_argument("--replace", action="store_true",
                      help="vertex, texture: allow replacing an existing attribute or image of that name")
    bake.add_argument("--attribute", type=_name, help="vertex: colour attribute name (default AOV)")
    bake.add_argument("--domain", choices=("POINT", "CORNER"), help="vertex: POINT (default) or CORNER")
    bake.add_argument("--vertex-mode", choices=("point", "area"),
                      help="vertex: point (default, one sample at the vertex, as Cycles) or area "
                      "(mean over the surrounding faces)")
    bake.add_argument("--color-type", choices=("FLOAT_COLOR", "BYTE_COLOR"),
                      help="vertex: float (default) or byte colour attribute")
    bake.add_argument("--uv", help="texture: UV map name (default: the active render UV map)")
    bake.add_argument("--size", type=int, help="texture: width and height in texels")
    bake.add_argument("--margin", type=int, help="texture: margin in texels (default 16)")
    bake.add_argument("--supersample", type=_positive_int, help="texture: samples per texel along each axis (default 1)")
    bake.add_argument("--image", type=_name, help="texture with --save: name of the Blender image (default AOV_<object>)")
    return parser


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _name(text: str) -> str:
    if not text.strip():
        raise argparse.ArgumentTypeError("must not be empty")
    return text


def _scene_delta(scene):
    # the add-on's Scene.aov.delta is stored as this custom property (blender/properties.py)
    value = scene.get("aov_delta") if hasattr(scene, "get") else None
    if value is None:
        return None
    try:
        return float(value)
    except (TypeError, ValueError):
        raise BakeError(f"the scene's aov_delta property is {value!r}, not a distance; set the AOV "
                        "distance in the scene, or pass --delta") from None


def bake(args, log=print) -> dict:
    """Run one bake from parsed arguments; returns the JSON-able report."""
    from .core import image_io

    scene_path = Path(args.scene)
    if scene_path.is_dir():
        raise BakeError(f"{scene_path} is a folder; give the .blend file to bake")
    if not scene_path.is_file():
        raise BakeError(f"scene file not found: {scene_path}")
    if args.target != "camera":  # vertex and texture bakes
        from .blender.cli_targets import bake_target
        return bake_target(args, scene_path, _scene_delta, BakeError)
    if args.out is None:
        raise BakeError("the camera target needs --out OUT.exr")
    if args.delta is not None:
        BakeSettings(args.delta, args.falloff, args.rule, args.nodes, args.compensation)
    if (args.width is None) != (args.height is None):
        raise BakeError("give both --width and --height, or neither")
    if args.width is not None:
        check_resolution(args.width, args.height)
    from .core.upsample import check_sparse
    try:
        check_sparse(args.sparse, args.width or 1 << 20, args.height or 1 << 20)
    except ValueError as error:
        raise BakeError(str(error)) from None
    out = image_io.check_output(args.out, "--out", inputs=[scene_path])
    preview = (image_io.check_output(args.preview, "--preview", image_io.PREVIEW_SUFFIXES, [scene_path])
               if args.preview else None)
    if preview is not None and preview.resolve() == out.resolve():
        raise BakeError("--preview must be another file than --out")

    import bpy  # only here: the rest of the command line works without Blender

    from .blender import images as image_files  # OpenImageIO, or Blender's writer where it is missing
    from .blender.extract import as_rendered, camera_params, extract_soup

    try:
        bpy.ops.wm.open_mainfile(filepath=str(scene_path.resolve()), load_ui=False)
    except RuntimeError as error:
        raise BakeError(f"cannot open {scene_path}: {str(error).strip().splitlines()[-1]}") from None
    start = time.perf_counter()
    scene = bpy.context.scene
    if getattr(args, "frame", None) is not None:
        scene.frame_set(args.frame)
    delta = args.delta if args.delta is not None else _scene_delta(scene)
    if delta is None:
        raise BakeError("no --delta given and the scene has no AOV distance set; pass --delta in scene units")
    settings = BakeSettings(delta, args.falloff, args.rule, args.nodes, args.compensation)

    camera_object = None
    if args.camera:
        camera_object = bpy.data.objects.get(args.camera)
        if camera_object is None:
            raise BakeError(f"no object named {args.camera!r} in {scene_path.name}")
    try:
        cam = camera_params(scene, camera_object)
    except ValueError as error:
        raise BakeError(str(error)) from None
    if args.width is not None:
        from dataclasses import replace
        cam = replace(cam, width=int(args.width), height=int(args.height))
    check_resolution(cam.width, cam.height)
    try:
        check_sparse(args.sparse, cam.width, cam.height)
    except ValueError as error:
        raise BakeError(str(error)) from None

    with as_rendered(bpy.context) as depsgraph:   # the scene Cycles renders, not the viewport's
        soup = extract_soup(depsgraph)
    if len(soup) == 0 or not soup.valid.any():
        raise BakeError(f"{scene_path.name} has no visible mesh with faces to bake")

    from .core.camera_pass import CameraPassRenderer
    from .core.upsample import render_sparse
    renderer = CameraPassRenderer()
    result = render_sparse(renderer, soup, cam, settings, args.sparse)
    rgba = image_io.accessibility_rgba(result.accessibility, result.coverage)
    image_files.write_exr(out, rgba, {"aov:delta": str(settings.delta), "aov:falloff": settings.falloff})
    if preview is not None:
        image_files.write_png(preview, rgba)
    seconds = time.perf_counter() - start
    covered = result.accessibility[result.coverage]
    report = {
        "seconds": round(seconds, 6),
        "triangles": int(soup.valid.sum()),
        "pixels": int(cam.width * cam.height),
        "gl_renderer": renderer.renderer,
        "target": "camera",
        "width": int(cam.width),
        "height": int(cam.height),
        "delta": settings.delta,
        "falloff": settings.falloff,
        "rule": settings.rule,
        "compensation": settings.compensation,
        "sparse": int(args.sparse),
        "prisms": result.stats["prisms"],
        "quad_prisms": result.stats.get("quad_prisms", result.stats.get("coarse_quad_prisms", 0)),
        "covered_pixels": int(result.coverage.sum()),
        "mean_accessibility": float(covered.mean()) if covered.size else 1.0,
        "out": str(out),
        "timings": {k: round(v, 6) for k, v in result.stats.items() if k.startswith("seconds_")},
    }
    from .blender.extract import missing_libraries
    from .core.soup import dropped
    report["dropped_triangles"], warnings = dropped(soup)
    report["warnings"] = warnings + missing_libraries()
    for warning in report["warnings"]:
        print(f"aov: warning: {warning}", file=sys.stderr)
    stats = {k.removeprefix("coarse_"): v for k, v in result.stats.items()}  # a sparse pass's coarse pass
    report["gpu_bytes"] = int(stats.get("gpu_bytes", 0))
    if "settings_used" in stats:  # a δ far beyond the scene runs at its limit (settings.for_extent)
        report["settings_used"] = stats["settings_used"]
    if settings.compensation == "union":
        from .core.raymask import json_report
        report["union"] = json_report(stats)
    if preview is not None:
        report["preview"] = str(preview)
    return report


def _loaded_blend() -> str:
    """The .blend Blender opened (``blender -b SCENE.blend -c aov bake …``)."""
    try:
        import bpy
    except ImportError:
        bpy = None
    path = bpy.data.filepath if bpy is not None else ""
    if not path:
        raise BakeError("give the .blend file to bake: bake SCENE.blend …, or blender -b SCENE.blend -c aov bake …")
    return path


def bake_all(args, log=print) -> dict:
    """Every (scene, frame) of the command line (batch.py): all scene files and output folders are
    checked before the first bake. With more than one bake each prints its own JSON line (with
    ``scene`` and ``frame``) as it ends, and the returned last line is ``batch.summary``."""
    from . import batch
    from .core import image_io

    if not args.scene:
        args.scene = [_loaded_blend()]
    try:
        jobs = batch.expand(args)
    except batch.BatchError as error:
        raise BakeError(str(error)) from None
    for job in jobs:
        if Path(job.scene).is_dir():
            raise BakeError(f"{job.scene} is a folder; give the .blend file to bake")
        if not Path(job.scene).is_file():
            raise BakeError(f"scene file not found: {job.scene}")
        for arg in batch.PATH_ARGS:
            if getattr(job, arg, None):
                if arg in ("out", "preview"):
                    image_io.check_output(getattr(job, arg), f"--{arg}", image_io.OUTPUT_SUFFIXES if arg == "out"
                                          else image_io.PREVIEW_SUFFIXES, [job.scene])
                else:
                    image_io.check_writable(getattr(job, arg))
    reports = []
    for job in jobs:
        report = bake(job)
        if job.frame is not None:
            report["frame"] = job.frame
        if len(jobs) > 1:
            report["scene"] = str(job.scene)
            log(json.dumps(report, allow_nan=False))
        reports.append(report)
    return reports[0] if len(jobs) == 1 else batch.summary(reports)


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived: unwind (every output's temporary file goes with its with-block)."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def _interrupt(signum, _frame):
    raise Interrupted(signum)


def main(argv=None) -> int:
    """The command line; SIGINT and SIGTERM end it with one line, no partial file left, and
    128 + the signal's number (130, 143), as shells expect."""
    import signal
    argv = list(sys.argv[1:] if argv is None else argv)
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGINT, signal.SIGTERM):
            previous[signum] = signal.signal(signum, _interrupt)
    try:
        args = build_parser().parse_args(argv)
        report = bake_all(args)
    except (Interrupted, KeyboardInterrupt) as stop:
        from .core import files
        files.remove_partial()
        signum = getattr(stop, "signum", signal.SIGINT)
        print(f"aov: interrupted by {signal.Signals(signum).name}; nothing was written", file=sys.stderr)
        return 128 + int(signum)
    except SystemExit as exit_:  # --help
        return int(exit_.code or 0)
    except (BakeError, SettingsError, OSError) as error:
        print(f"aov: error: {error}", file=sys.stderr)
        return 2
    except Exception as error:  # GL or Blender failures: one line, non-zero
        print(f"aov: error: {type(error).__name__}: {error}", file=sys.stderr)
        return 1
    finally:
        for signum, handler in previous.items():
            # None: a handler Python did not install (Blender's own); the default is what is left
            signal.signal(signum, signal.SIG_DFL if handler is None else handler)
    print(json.dumps(report, allow_nan=False))
    return 0
