"""``python -m aov_addon bake …`` and ``blender -b … -c aov bake …``: one implementation.

The contract scripts rely on (keep it stable, extend it compatibly):

    bake SCENE.blend --target camera [--camera NAME] --delta D --falloff linear|step
         [--width W --height H] --out OUT.exr [--preview OUT.png] [--rule exact|quadrature|paper|split]
         [--compensation union|objects|none] [--nodes N] [--sparse K] [--lod [auto|on|off]]

writes a float32 RGBA OpenEXR (R = G = B = accessibility, A = coverage, rows top to bottom) and
prints, as its last stdout line, one JSON object with at least ``seconds`` (the bake after the
scene is loaded), ``triangles``, ``pixels`` and ``gl_renderer``. Errors exit non-zero with one
line on stderr; nothing is written half-way.

``main(argv) -> int`` is what tests and the Blender CLI command call.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import sys
import threading
from dataclasses import replace
from pathlib import Path

from .core.errors import AOVError, BakeError
from .core.kernel import DEFAULT_NODES, FALLOFFS
from .core.options import DEVICES, TARGETS, CameraTarget, KernelOptions, TextureTarget, VertexTarget
from .core.progress import Progress
from .core.settings import COMPENSATIONS, DEFAULT_COMPENSATION, DEFAULT_LOD, LOD_MODES, RULES, check_resolution


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise BakeError(message)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="aov", description="Bake ambient occlusion with Ambient Occlusion Volumes.")
    sub = parser.add_subparsers(dest="command", required=True)
    bake = sub.add_parser("bake", help="bake accessibility from a .blend file")
    bake.add_argument("scene", nargs="*", help=".blend file(s) to read (never modified); inside "
                      "`blender -b SCENE.blend -c aov bake`, the file Blender opened")
    bake.add_argument("--frames", help="bake these frames of an animated scene, one file per frame: "
                      "A-B, N, or a list such as 1-3,5,7-20:2 (every 2nd from 7 to 20; what farm "
                      "engines give a task); the last run of # in an output path is the frame number, "
                      "else _0001 is added before the extension; with several .blend files, {name} in "
                      "a path or a folder gives each file its own outputs")
    bake.add_argument("--target", choices=TARGETS, default="camera")
    bake.add_argument("--camera", help="camera object name (default: the scene's active camera)")
    bake.add_argument("--delta", type=_deltas, help="occlusion distance δ in scene units "
                      "(default: the scene's AOV setting or custom property aov_delta); up to four "
                      "separated by commas (0.25,0.5,1,2) bake into the R, G, B, A of one image "
                      "(camera and texture targets; A stays the coverage for fewer than four)")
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
    bake.add_argument("--lod", nargs="?", choices=tuple(LOD_MODES), const="on", default=DEFAULT_LOD,
                      help="occluder levels of detail: triangles under δ/8 stand for the nearest "
                      "directions only, coarser clusters of them for the farther ones (faster on "
                      "finely tessellated meshes; the exact rule with the union). auto (the default): "
                      "on where most triangles are under δ/8; --lod alone: on")
    bake.add_argument("--sparse", type=int, default=1,
                      help="camera: compute one pixel in K×K and upsample edge-aware to every pixel "
                      "(the paper's sparse sampling; default 1: every pixel)")
    bake.add_argument("--width", type=int, help="pixels (default: the scene's render resolution)")
    bake.add_argument("--height", type=int)
    bake.add_argument("--out", help="OpenEXR file to write (camera and texture targets)")
    bake.add_argument("--preview", help="also write an 8-bit PNG preview here")
    bake.add_argument("--check-cycles", type=_positive_int, metavar="SPP",
                      help="camera: also render Cycles AO of the same view at SPP samples a pixel "
                      "(adaptive sampling off) and report RMSE, bias and both times under "
                      "check_cycles in the JSON, with an error map")
    bake.add_argument("--error-map", help="with --check-cycles: the error map's OpenEXR (R = AOV − "
                      "Cycles, G = Cycles, B = AOV, A = compared; default OUT_cycles_error.exr)")
    bake.add_argument("--intensity", type=float, default=1.0,
                      help="grade what the bake writes: the occlusion times this (default 1; 2: twice as "
                      "dark, clamped at black); the JSON's numbers stay the ungraded ones")
    bake.add_argument("--contrast", type=float, default=1.0,
                      help="grade what the bake writes: the accessibility to this power (default 1; "
                      "above 1: darker mid-tones, open areas stay white)")
    bake.add_argument("--bent-normals", nargs="?", const="", metavar="OUT_bent.exr",
                      help="camera, texture: also write the bent normals (the mean unoccluded "
                      "direction, cosine-weighted, world space: RGB = xyz, A = covered) to this "
                      "OpenEXR (default: beside --out, OUT_bent.exr); needs the union rule")
    bake.add_argument("--bent-space", choices=("world", "tangent"), default="world",
                      help="texture, vertex (CORNER domain): the bent normals in world space (default) or "
                      "in each texel's or corner's tangent frame (the UV map's MikkTSpace tangents, as "
                      "Blender's normal maps; vertex: --uv names the map)")
    bake.add_argument("--bent-attribute", type=_name, help="vertex: also bake the bent normals (world "
                      "space xyz in RGB) into this colour attribute; needs the union rule")
    bake.add_argument("--report", help="also write this bake's JSON report (a batch's: every bake, "
                      "and which failed) to this file, whole or not at all, on success and on failure "
                      "(for farm engines; see aov collect)")
    bake.add_argument("--device", choices=DEVICES, default="auto",
                      help="the GL path: gpu (Blender's own gpu module: the UI, or Blender 5.x in "
                      "background; no wheels), moderngl (a standalone context; Blender 4.2-4.5, pip "
                      "bpy) or auto (default: moderngl where installed, else gpu); the JSON's gl_path "
                      "says which ran")
    bake.add_argument("--quiet", action="store_true",
                      help="no progress on stderr (by default: a bar on a terminal, a line every "
                      "few seconds in a log); stdout's last line is the JSON report either way")
    # vertex and texture targets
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
    collect = sub.add_parser("collect", help="a farm job's last step: check that every scene and frame "
                             "was baked (OUTDIR/reports/*.json, from bake --report) and write OUTDIR/manifest.json")
    collect.add_argument("outdir", help="the job's output folder")
    collect.add_argument("--scenes", nargs="+", required=True, help="the job's .blend files")
    collect.add_argument("--frames", help="the job's frames, as for bake --frames")
    return parser


def _deltas(text: str) -> tuple:
    values = tuple(float(part) for part in text.split(","))
    if not 1 <= len(values) <= 4:
        raise argparse.ArgumentTypeError(f"one to four distances, got {len(values)}")
    return values


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _name(text: str) -> str:
    if not text.strip():
        raise argparse.ArgumentTypeError("must not be empty")
    return text


def options(args) -> tuple[KernelOptions, object]:
    """The parsed arguments as frozen options (the namespace goes no further than this module);
    everything checkable without the scene is checked here."""
    first, *more = args.delta if args.delta is not None else (None,)
    kernel = KernelOptions(first, args.falloff, args.rule, args.nodes, args.compensation, tuple(more),
                           LOD_MODES[args.lod])
    if args.delta is not None:
        kernel.every_settings()
    if more and args.target == "vertex":
        raise BakeError("several distances pack into an image's channels: the camera and texture "
                        "targets, not --target vertex (yet)")
    from .core.grading import check_grading
    grading = dict(zip(("intensity", "contrast"), check_grading(args.intensity, args.contrast)))
    if args.bent_space != "world" and args.target == "camera":
        raise BakeError("--bent-space tangent is for the texture and vertex targets (a UV map's tangents); "
                        "the camera's bent normals are in world space")
    if args.target == "camera":
        return kernel, replace(_camera_target(args), **grading)
    if args.width is not None or args.height is not None or args.camera is not None:
        raise BakeError(f"--width, --height and --camera are for the camera target, not --target {args.target}")
    objects = tuple(_names(args.objects))
    if not objects:
        raise BakeError(f"--target {args.target} needs --objects NAME[,NAME…], the meshes that receive the bake")
    if args.target == "vertex":
        return kernel, replace(_vertex_target(args, objects), **grading)
    return kernel, replace(_texture_target(args, objects), **grading)


def _camera_target(args) -> CameraTarget:
    from .core.upsample import check_sparse
    if args.out is None:
        raise BakeError("the camera target needs --out OUT.exr")
    if (args.width is None) != (args.height is None):
        raise BakeError("give both --width and --height, or neither")
    if args.width is not None:
        check_resolution(args.width, args.height)
    check_sparse(args.sparse, args.width or 1 << 20, args.height or 1 << 20)
    check = _check_samples(args)
    return CameraTarget(camera=args.camera, width=args.width, height=args.height, sparse=args.sparse,
                        out=args.out, preview=args.preview, check_cycles=check,
                        error_map=(args.error_map or _beside(args.out, "_cycles_error")) if check else None,
                        bent_normals=_bent_path(args))


def _bent_path(args):
    """--bent-normals' file (None: not asked; '' given alone: OUT_bent.exr beside --out)."""
    if args.bent_attribute is not None:
        raise BakeError("--bent-attribute is for --target vertex; the camera and texture targets take "
                        "--bent-normals [FILE]")
    if args.bent_normals is None:
        return None
    if args.compensation != "union":
        raise BakeError("bent normals come from the union rule's ray masks: drop --compensation "
                        f"{args.compensation}")
    return args.bent_normals or _beside(args.out, "_bent")


def _check_samples(args) -> int:
    """--check-cycles' samples (0: no check), checked."""
    if args.check_cycles is not None and args.check_cycles < 2:
        raise BakeError(f"--check-cycles needs at least 2 samples a pixel (two half renders), got {args.check_cycles}")
    if args.error_map and not args.check_cycles:
        raise BakeError("--error-map goes with --check-cycles SPP")
    return args.check_cycles or 0


def _beside(path: str, tag: str) -> str:
    """``path`` with ``tag`` before its extension, as .exr (a folder stays a folder: batch.py names it)."""
    if path.endswith(("/", os.sep)) or Path(path).is_dir():
        return path
    stem, _suffix = os.path.splitext(path)
    return stem + tag + ".exr"


def _vertex_target(args, objects) -> VertexTarget:
    if args.save is None:
        raise BakeError("--target vertex writes colour attributes into the scene: give --save OUT.blend "
                        "(SCENE.blend itself is never written)")
    for flag in ("out", "preview", "size", "image", "bent_normals"):
        if getattr(args, flag) is not None:
            raise BakeError(f"--{flag.replace('_', '-')} is for the camera and texture targets, not --target vertex")
    if args.uv is not None and not (args.bent_attribute and args.bent_space == "tangent"):
        raise BakeError("--uv is for the texture target (and a vertex bake's tangent-space bent normals)")
    if args.bent_attribute is not None and args.compensation != "union":
        raise BakeError("bent normals come from the union rule's ray masks: drop --compensation "
                        f"{args.compensation}")
    if args.error_map:
        raise BakeError("--error-map is an image of the camera or texture check; a vertex check reports "
                        "its numbers only")
    return VertexTarget(objects=objects, attribute=args.attribute or "AOV", domain=args.domain or "POINT",
                        mode=args.vertex_mode or "point", data_type=args.color_type or "FLOAT_COLOR",
                        replace=args.replace, save=args.save, check_cycles=_check_samples(args),
                        bent_attribute=args.bent_attribute, bent_space=args.bent_space, bent_uv=args.uv or "")


def _texture_target(args, objects) -> TextureTarget:
    from .core.bake_targets import check_texture
    if args.out is None:
        raise BakeError("--target texture needs --out OUT.exr (or .png)")
    if args.size is None:
        raise BakeError("--target texture needs --size N, the texture's width and height in texels")
    margin = 16 if args.margin is None else args.margin
    check_texture(args.size, args.supersample or 1, margin)
    if args.image is not None and args.save is None:
        raise BakeError("--image names the Blender image of the saved scene: give --save OUT.blend too")
    image = (args.image or f"AOV_{objects[0]}") if args.save is not None else None
    check = _check_samples(args)
    return TextureTarget(objects=objects, uv=args.uv or "", size=args.size, margin=margin,
                         supersample=args.supersample or 1, out=args.out, preview=args.preview,
                         image=image, replace=args.replace, save=args.save, check_cycles=check,
                         error_map=(args.error_map or _beside(args.out, "_cycles_error")) if check else None,
                         bent_normals=_bent_path(args), bent_space=args.bent_space)


def _names(values) -> list[str]:
    """The object names of every --objects value: split at commas, a backslash-escaped comma
    (A\\,B) kept in the name."""
    out = []
    for text in values or []:
        parts = re.split(r"(?<!\\),", text)
        out += [p.replace("\\,", ",").strip() for p in parts if p.strip()]
    return out


def checked(job):
    """``job`` (batch.Job) with its scene file and output paths checked, before any bake: the
    paths as the target's Paths, never the scene being baked, ``--preview`` ≠ ``--out``."""
    from .core import image_io
    scene, target = Path(job.scene), job.target
    if scene.is_dir():
        raise BakeError(f"{scene} is a folder; give the .blend file to bake")
    if not scene.is_file():
        raise BakeError(f"scene file not found: {scene}")
    paths = {}
    if getattr(target, "out", None) is not None:
        paths["out"] = image_io.check_output(target.out, "--out", inputs=[scene])
    if getattr(target, "preview", None) is not None:
        paths["preview"] = image_io.check_output(target.preview, "--preview", image_io.PREVIEW_SUFFIXES, [scene])
    if getattr(target, "save", None) is not None:
        paths["save"] = _check_save(target.save, scene)
    if getattr(target, "error_map", None) is not None:
        paths["error_map"] = image_io.check_output(target.error_map, "--error-map", {".exr": "float32 OpenEXR"},
                                                   [scene])
    if getattr(target, "bent_normals", None) is not None:
        paths["bent_normals"] = image_io.check_output(target.bent_normals, "--bent-normals",
                                                      {".exr": "float32 OpenEXR"}, [scene])
    resolved = [p.resolve() for p in paths.values()]
    if len(set(resolved)) != len(resolved):
        raise BakeError("--out, --preview, --error-map, --bent-normals and --save must be different files")
    return replace(job, target=replace(target, **paths))


def _check_save(save, scene_path: Path) -> Path:
    from .core import image_io
    save = image_io.check_writable(save)
    if save.suffix.lower() != ".blend":
        raise BakeError(f"--save must name a .blend file, got {save}")
    same = save.resolve() == scene_path.resolve()
    if not same and save.exists():
        same = os.path.samefile(save, scene_path)
    if same:
        raise BakeError(f"--save {save} is the scene being baked, which is never overwritten; "
                        "give another file")
    return save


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
    """Every (scene, frame) of the command line (batch.py): all scene files and outputs are
    checked before the first bake. With more than one bake each prints its own JSON line (with
    ``scene`` and ``frame``) as it ends, and the returned last line is ``batch.summary``. With
    ``--report`` the bakes' reports also go to that file, and which one failed (farm.py)."""
    from . import batch
    from .core import image_io
    kernel, target = options(args)
    scenes = args.scene or [_loaded_blend()]
    jobs = [checked(job) for job in batch.expand(scenes, args.frames, target)]
    report_path = None
    if args.report:  # its folder is made: a farm task's reports/ may not exist yet
        Path(args.report).parent.mkdir(parents=True, exist_ok=True)
        report_path = image_io.check_writable(args.report)
    from .blender.jobs import bake_file  # only here: the checks above work without Blender
    reports, failed = [], None
    try:
        for job in jobs:
            failed = {"scene": str(job.scene), "frame": job.frame, "error": "interrupted"}
            report = _bake_one(bake_file, job, kernel, args.quiet, args.device)
            failed = None
            if len(jobs) > 1:
                log(json.dumps(report, allow_nan=False))
            reports.append(report)
    except BaseException as error:
        if failed is not None and not isinstance(error, (KeyboardInterrupt, Interrupted)):
            failed["error"] = str(error) or type(error).__name__
        raise
    finally:
        if report_path is not None:
            from .farm import write_report
            write_report(report_path, scenes, args.frames, reports, failed)
    return reports[0] if len(jobs) == 1 else batch.summary(reports)


def _bake_one(bake_file, job, kernel, quiet: bool, device: str = "auto") -> dict:
    label = Path(job.scene).name + (f" frame {job.frame}" if job.frame is not None else "")
    progress = None if quiet else Progress(label)
    try:
        report = bake_file(Path(job.scene), job.frame, kernel, job.target, progress, device)
    finally:
        if progress is not None:
            progress.close()
    for warning in report["warnings"]:
        print(f"aov: warning: {warning}", file=sys.stderr)
    if job.frame is not None:
        report["frame"] = job.frame
    report["scene"] = str(job.scene)
    return report


def collect(args) -> dict:
    """``aov collect``: farm.collect on the parsed arguments."""
    from .farm import collect as collect_reports
    return collect_reports(args.outdir, args.scenes, args.frames)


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
        report = bake_all(args) if args.command == "bake" else collect(args)
    except (Interrupted, KeyboardInterrupt) as stop:
        from .core import files
        files.remove_partial()
        signum = getattr(stop, "signum", signal.SIGINT)
        print(f"aov: interrupted by {signal.Signals(signum).name}; nothing was written", file=sys.stderr)
        return 128 + int(signum)
    except SystemExit as exit_:  # --help
        return int(exit_.code or 0)
    except (AOVError, OSError) as error:
        print(f"aov: error: {error}", file=sys.stderr)
        return 2
    except Exception as error:  # GL or Blender failures: one line, non-zero
        print(f"aov: error: {type(error).__name__}: {error}", file=sys.stderr)
        return 1
    finally:
        for signum, handler in previous.items():
            # None: a handler Python did not install (Blender's own); the default is what is left
            signal.signal(signum, signal.SIG_DFL if handler is None else handler)
    _flush_native_output()
    print(json.dumps(report, allow_nan=False))
    return 0


def _flush_native_output() -> None:
    """Flush C stdio's buffers, so that what Blender printed (a shader compiler's note) comes
    before the report, which must be the last line."""
    sys.stdout.flush()
    if os.name == "posix":
        import ctypes
        try:
            ctypes.CDLL(None).fflush(None)
        except (OSError, AttributeError):
            pass
