"""Speed against error: the benchmark of issue 6. One command writes bench/REPORT.md,
bench/speed_vs_error.png and bench/results.json (``make bench``; ``make bench-quick`` for a
smoke run of a few minutes whose files go to build/bench-quick/).

    .venv/bin/python bench/run_bench.py [--quick] [--out DIR] [--scenes a,b] [--skip PHASES]
    .venv/bin/python bench/run_bench.py --report-only [--out DIR]   # REPORT.md + PNG from results.json

What is measured (README of the report, bench/report.py, says it again for the reader):

* per scene: AOV methods (linear and step with the exact rule, compensation objects and none, the
  paper rule, sparse sampling 1/2², 1/3², 1/5² with edge-aware upsampling) and Cycles AO at
  1…1024 samples (adaptive off; linear = the K-distance mean), each cell the median seconds over
  ``runs`` runs and RMSE / p99 / bias against the truth of its falloff with the reference's noise
  removed (two seeds, ``core/metrics.error_stats``);
* the camera pass at 1280×720 (Sibenik and the scenes whose budget allows it) and the headline:
  the time Cycles needs to reach AOV's RMSE (interpolated along its measured curve) / AOV's time;
* scaling of AOV with triangles (a decimated bunny instanced in a grid, 10k to 2M) and pixels
  (Sibenik, 0.25 to 8 MP), and of Cycles with pixels (which justifies scaling its times);
* the bare kernel's pairs per second on the same GL and the fraction the full pass reaches;
* vertex and texture bakes (issue 3's functions) where they exist.

Every comparison with a reference uses cameras aligned with it (bench/align.py): a render at
another resolution, shifted by a fraction of a pixel, whose pixel centres are a subset of the
reference's, so error is measured at any resolution against the one committed reference.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
import traceback
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "bench"
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(BENCH))

from align import align, aligned_camera  # noqa: E402

REF_DIRS = [ROOT / "tests" / "references", BENCH / "references"]
SCENES = ("boxes", "room", "layers", "sibenik", "bunny", "curtains")
LADDER = (1, 4, 16, 64, 256, 1024)
K_LINEAR = 16
HD = (1280, 720)
# The issue's texture target: 1024², timed once per scene (linear); errors at the references' 128²
TEXTURE_SIZE = 1024


@dataclasses.dataclass
class Config:
    quick: bool
    scenes: tuple
    runs: int
    eval_width: dict            # scene -> width of the AOV method table (aligned with its reference)
    cycles_width: int           # width of the Cycles ladders
    cycles_width_high: int      # ... for the rungs from high_from samples on (the budget)
    high_from: int
    ladder: tuple
    cycles_runs: int
    hd_scenes: tuple            # scenes measured at HD
    hd: tuple
    hd_runs: int
    sparse: tuple
    cycles_scaling: tuple       # (widths, samples)
    tri_grid: tuple             # grid sides n (n² bunnies)
    tri_base: int               # triangles of the decimated bunny
    tri_width: int
    tri_runs: int
    pixel_mp: tuple
    pixel_runs: int
    micro: tuple                # (width, height, triangles per pixel)
    vertex_scenes: tuple
    texture_size: int
    texture_eval_size: int
    bake_runs: int


def make_config(quick: bool, scenes) -> Config:
    if quick:
        return Config(True, scenes, 1, {s: 80 for s in SCENES}, 80, 80, 16, (1, 4, 16), 1, ("sibenik",),
                      (320, 180), 1, (2, 3, 5), ((80, 160), (1, 4)), (1, 2, 3), 10000, 80, 1,
                      (0.01, 0.02, 0.04), 1, (80, 45, 16), ("boxes",), 64, 64, 1)
    return Config(False, scenes, 3, {"boxes": 320, "room": 320, "layers": 320, "sibenik": 320,
                                     "curtains": 320, "bunny": 160}, 160, 80, 256, LADDER, 3,
                  ("boxes", "room", "sibenik", "curtains"), HD, 3, (2, 3, 5),
                  ((160, 320, 640, 1280), (4, 16)), (1, 2, 3, 5, 7, 10, 14), 10000, 320, 3,
                  (0.25, 0.5, 1.0, 2.0, 4.0, 8.0), 1, (320, 180, 64), ("boxes", "room", "bunny"),
                  TEXTURE_SIZE, 128, 3)


def log(*args):
    print(time.strftime("%H:%M:%S"), *args, flush=True)


# ----------------------------------------------------------------------------- scenes

def load_scene(name: str):
    import bpy

    import scenes
    if name in ("boxes", "room", "layers"):
        bpy.ops.wm.open_mainfile(filepath=str(ROOT / "sample_blends" / f"{name}.blend"), load_ui=False)
        return bpy.context.scene
    return {"sibenik": scenes.load_sibenik, "bunny": scenes.load_bunny_on_floor,
            "curtains": scenes.load_sponza_curtains}[name]()


def scene_available(name: str) -> bool:
    import scenes
    return name in ("boxes", "room", "layers") or scenes.scene_available(
        {"curtains": "sponza_curtains"}.get(name, name))


def find_reference(name: str, quick: bool):
    for folder in REF_DIRS:
        path = folder / f"cycles_{name}.npz"
        if path.is_file():
            return path
    if quick:
        path = ROOT / "tests" / "_artifacts" / "quick_refs" / f"cycles_{name}.npz"
        if path.is_file():
            return path
    return None


def load_reference(name: str, path: Path) -> dict:
    """A Cycles reference's arrays (float64 estimates and coverage) and its referee's artifacts."""
    ref = {k: np.asarray(v) for k, v in np.load(path).items()}
    for key in ("step_a", "step_b", "linear_a", "linear_b", "coverage"):
        ref[key] = ref[key].astype(np.float64)
    ref["artifacts"] = {f: cycles_artifacts(name, f, ref["coverage"].shape) for f in ("step", "linear")}
    return ref


def _reference_maker():
    """tests/references/make_cycles_refs.py with its scene loader swapped for ours."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("make_cycles_refs",
                                                  ROOT / "tests" / "references" / "make_cycles_refs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.load_scene = lambda n: (load_scene(n), f"bench/run_bench.py:load_scene({n!r})")
    return mod


def add_footprint(name: str, path: Path):
    """Adds the footprint (make_cycles_refs.add_footprint) to a reference made before it had one."""
    _reference_maker().add_footprint(name, str(path), log=log)
    return path


def make_reference(name: str, quick: bool):
    """A two-seed Cycles reference made like the committed ones (tests/references/
    make_cycles_refs.py, its loader swapped for ours): bench/references/ (quick:
    tests/_artifacts/quick_refs/, quarter resolution, few samples)."""
    mod = _reference_maker()
    out = ROOT / "tests" / "_artifacts" / "quick_refs" if quick else BENCH / "references"
    mod.make_reference(name, quick=quick, out_dir=str(out), budget_s=240.0,
                       target=mod.NOISE_TARGET * 0.9, K=mod.K_DISTANCES, log=log)
    return out / f"cycles_{name}.npz"


def inputs(name: str):
    import bpy

    from aov_addon.blender.extract import camera_params, extract_soup
    t0 = time.perf_counter()
    scene = load_scene(name)
    t1 = time.perf_counter()
    soup = extract_soup(bpy.context.evaluated_depsgraph_get())
    t2 = time.perf_counter()
    return scene, soup, camera_params(scene), float(scene["aov_delta"]), {"seconds_load": t1 - t0,
                                                                          "seconds_extract": t2 - t1}


# ----------------------------------------------------------------------------- AOV cells

def time_aov(renderer, soup, cam, settings, sparse: int, runs: int):
    """(median seconds, all seconds, last result) of the whole camera pass after extraction, cold:
    no prepared view is reused between runs (``optimisation_cells`` measures reuse)."""
    from aov_addon.core.prepared_view import clear_prepared
    from aov_addon.core.upsample import render_sparse
    small = dataclasses.replace(cam, width=8, height=8)
    render_sparse(renderer, soup, small, settings, 1)  # compiles the programs
    renderer.compile(settings)
    times, result = [], None
    for _ in range(runs):
        clear_prepared()
        t = time.perf_counter()
        result = render_sparse(renderer, soup, cam, settings, sparse)
        times.append(time.perf_counter() - t)
    return statistics.median(times), times, result


def cycles_artifacts(name, falloff, shape):
    """(H, W) bool at the reference's resolution: pixels where the BVH referee
    (tests/references/make_referee.py) contradicts Cycles (its AO rays hitting a coincident twin
    face), as tests/test_cycles_camera.py reads them; all False without a referee file."""
    mask = np.zeros(shape, dtype=bool)
    for folder in REF_DIRS:
        path = folder / f"referee_{name}.npz"
        if path.is_file():
            ref = np.load(path)
            bad = np.abs(ref[falloff] - ref[f"cycles_{falloff}"]) > float(ref["threshold"])
            mask[ref["y"][bad], ref["x"][bad]] = True
            break
    return mask


def errors(image, covered, alignment, ref, falloff):
    """error_stats on every pixel covered in both, and (``*_trusted``) without the pixels where
    the referee contradicts Cycles."""
    from aov_addon.core.metrics import compared_pixels, error_stats, reference_footprint
    a, b = alignment.ref(ref[f"{falloff}_a"]), alignment.ref(ref[f"{falloff}_b"])
    footprint = reference_footprint(ref)
    mask = compared_pixels(covered, alignment.ref(ref["coverage"]),
                           None if footprint is None else alignment.ref(footprint))
    out = error_stats(image, a, b, mask)
    trusted = mask & ~alignment.ref(ref["artifacts"][falloff])
    t = error_stats(image, a, b, trusted)
    out.update({f"{k}_trusted": t[k] for k in ("rmse", "p99", "bias", "max", "pixels")})
    return out


def aov_error(result, alignment, ref, falloff):
    return errors(alignment.own(result.accessibility), alignment.own(result.coverage), alignment, ref,
                  falloff)


def aov_methods(single_object: bool, sparse: tuple):
    """(label, falloff, rule, compensation, sparse k): the default (union) and the rules it replaced
    (per object: the default before it; no compensation: the plain sum), the paper's rule, sparse."""
    out = [("AOV linear", "linear", "exact", "union", 1), ("AOV step", "step", "exact", "union", 1),
           ("AOV linear, per object", "linear", "exact", "objects", 1),
           ("AOV step, per object", "step", "exact", "objects", 1),
           ("AOV linear, no compensation", "linear", "exact", "none", 1),
           ("AOV step, no compensation", "step", "exact", "none", 1)]
    out += [("paper rule linear", "linear", "paper", "objects", 1),
            ("paper rule step", "step", "paper", "objects", 1)]
    out += [(f"AOV linear sparse 1/{k}²", "linear", "exact", "union", k) for k in sparse]
    return out


def hd_methods(sparse: tuple):
    return ([("AOV linear", "linear", "exact", "union", 1), ("AOV step", "step", "exact", "union", 1),
             ("AOV linear, per object", "linear", "exact", "objects", 1),
             ("AOV step, per object", "step", "exact", "objects", 1)]
            + [(f"AOV linear sparse 1/{k}²", "linear", "exact", "union", k) for k in sparse])


def run_aov_cells(renderer, name, soup, cam_ref, delta, ref, width, runs, methods, resolution_tag):
    from aov_addon.core.settings import DEFAULT_LOD, BakeSettings
    factor = width / cam_ref.width
    alignment = align(cam_ref.width, cam_ref.height, factor)
    cam = aligned_camera(cam_ref, alignment)
    rows = []
    for label, falloff, rule, comp, k in methods:
        settings = BakeSettings(delta, falloff, rule, compensation=comp, lod=DEFAULT_LOD)  # the user's default
        median, times, result = time_aov(renderer, soup, cam, settings, k, runs)
        err = aov_error(result, alignment, ref, falloff)
        st = result.stats
        row = dict(scene=name, kind="aov", label=label, falloff=falloff, rule=rule, compensation=comp,
                   sparse=k, width=cam.width, height=cam.height, resolution=resolution_tag,
                   seconds=median, seconds_all=times, prisms=st.get("prisms"),
                   triangles=st.get("triangles"),
                   seconds_prepare=st.get("seconds_prepare"), seconds_gbuffer=st.get("seconds_gbuffer"),
                   seconds_volumes=st.get("seconds_volumes"), seconds_readback=st.get("seconds_readback"),
                   seconds_upsample=st.get("seconds_upsample", 0.0),
                   seconds_gbuffer_full=st.get("seconds_gbuffer_full", 0.0), levels="lod" in st, **err)
        rows.append(row)
        log(f"{name:8s} {cam.width}x{cam.height} {label:32s} {median:8.3f}s rmse {err['rmse']:.4f} "
            f"p99 {err['p99']:.3f} bias {err['bias']:+.4f}")
    return rows


# ----------------------------------------------------------------------------- Cycles cells

class shifted_camera:
    """Adds an alignment's shift to the scene camera for the duration of a with block."""

    def __init__(self, scene, alignment):
        self.data, self.a = scene.camera.data, alignment

    def __enter__(self):
        self.saved = (self.data.shift_x, self.data.shift_y)
        self.data.shift_x += self.a.shift_x
        self.data.shift_y += self.a.shift_y

    def __exit__(self, *exc):
        self.data.shift_x, self.data.shift_y = self.saved


def cycles_once(scene, falloff, delta, samples, seed, width, height):
    """(image, seconds) of one Cycles estimate: step = one render at distance δ; linear = the mean
    of K = min(16, samples) renders at the midpoint distances, samples/K each (K × the
    per-render cost, the price of the K-distance mean)."""
    import cycles_reference as cr
    if falloff == "step":
        res = cr.render(scene, distance=delta, samples=samples, seed=seed, width=width, height=height)
        return res.ao.astype(np.float64), res.seconds
    K = min(K_LINEAR, samples)
    acc, seconds = 0.0, 0.0
    for k, d in enumerate(cr.linear_distances(delta, K)):
        res = cr.render(scene, distance=float(d), samples=samples // K, seed=seed * K + k,
                        width=width, height=height)
        acc = acc + res.ao.astype(np.float64)
        seconds += res.seconds
    return acc / K, seconds


def ladder_smooth(scene, alignment, delta) -> np.ndarray:
    """(h, w) bool the pixels of a ladder rung's resolution whose own samples all lie on one smooth
    surface (``cycles_ao.footprint``): below the reference's resolution its 0.01 px filter spans more
    of the scene, and where it straddles an edge the reference's samples do not, the rung mixes two
    surfaces' AO that the reference does not (a floor under its error: the curtains' 1024 spp at
    80×45 give 0.0072 over every compared pixel, 0.0057 over these; Sibenik's 0.0039 and 0.0019)."""
    import cycles_reference as cr
    from aov_addon.core.tolerance import TOL
    with shifted_camera(scene, alignment):
        angles = cr.footprint(scene, distance=delta, width=alignment.width, height=alignment.height)
    return angles <= TOL.cycles_footprint_degrees


def run_cycles_ladder(scene, name, cam_ref, delta, ref, width, ladder, runs, width_high=None, high_from=None):
    """Cycles' ladder; rungs from ``high_from`` samples on at ``width_high`` (aligned too), each over
    the pixels whose samples, its own and the reference's, all lie on one smooth surface."""
    rows, smooth = [], {}
    for falloff in ("step", "linear"):
        for n in ladder:
            w = width_high if (width_high and high_from and n >= high_from) else width
            alignment = align(cam_ref.width, cam_ref.height, w / cam_ref.width)
            if w not in smooth:
                smooth[w] = ladder_smooth(scene, alignment, delta)
            with shifted_camera(scene, alignment):
                times, errs = [], []
                for run in range(runs):
                    img, sec = cycles_once(scene, falloff, delta, n, 1000 + run, alignment.width,
                                           alignment.height)
                    times.append(sec)
                    errs.append(errors(img, smooth[w], alignment, ref, falloff))
                med = {key: statistics.median(e[key] for e in errs) for key in errs[0]}
                row = dict(scene=name, kind="cycles", label=f"Cycles {falloff}", falloff=falloff,
                           samples=n, renders=(min(K_LINEAR, n) if falloff == "linear" else 1),
                           width=alignment.width, height=alignment.height, seconds=statistics.median(times),
                           seconds_all=times, rmse_all=[e["rmse"] for e in errs], **med)
                rows.append(row)
                log(f"{name:8s} {alignment.width}x{alignment.height} Cycles {falloff:6s} {n:5d} spp "
                    f"{row['seconds']:8.3f}s rmse {row['rmse']:.4f} p99 {row['p99']:.3f} bias {row['bias']:+.4f}")
    # pixel-count probes of this scene's Cycles cost (the time model, report.py): step at twice
    # the width and height, 1 and 16 samples
    import cycles_reference as cr
    for n in (1, 16):
        w, h = 2 * width, 2 * width * cam_ref.height // cam_ref.width
        res = cr.render(scene, distance=delta, samples=n, seed=99, width=w, height=h)
        rows.append(dict(scene=name, kind="cycles_probe", falloff="step", samples=n, renders=1,
                         width=w, height=h, seconds=res.seconds))
        log(f"{name:8s} {w}x{h} Cycles probe {n} spp {res.seconds:.3f}s")
    return rows


def run_cycles_scaling(scene, name, delta, widths, samples, aspect):
    import cycles_reference as cr
    rows = []
    for n in samples:
        for w in widths:
            h = int(round(w / aspect))
            res = cr.render(scene, distance=delta, samples=n, seed=77, width=w, height=h)
            rows.append(dict(scene=name, width=w, height=h, pixels=w * h, samples=n, seconds=res.seconds))
            log(f"cycles scaling {name} {w}x{h} {n} spp {res.seconds:.3f}s")
    return rows


# ----------------------------------------------------------------------------- scaling

def bunny_grid_soup(base, n: int, spacing: float):
    """n × n copies of the bunny part of ``base`` (a TriangleSoup of Bunny + Floor) on one floor
    quad big enough for the grid: a TriangleSoup built from arrays, one object per copy."""
    from aov_addon.core.soup import TriangleSoup
    bunny_id = base.object_names.index("Bunny")
    sel = base.object_index == bunny_id
    P, N = base.positions[sel], base.normals[sel]
    offsets = (np.arange(n) - (n - 1) / 2) * spacing
    parts_p, parts_n, obj = [], [], []
    for i, ox in enumerate(offsets):
        for j, oy in enumerate(offsets):
            parts_p.append(P + np.array([ox, oy, 0.0]))
            parts_n.append(N)
            obj.append(np.full(len(P), i * n + j))
    half = (n * spacing) / 2 + 1.0
    floor = np.array([[[-half, -half, 0], [half, -half, 0], [half, half, 0]],
                      [[-half, -half, 0], [half, half, 0], [-half, half, 0]]], float)
    parts_p.append(floor)
    parts_n.append(np.tile(np.array([0, 0, 1.0], np.float32), (2, 3, 1)))
    obj.append(np.full(2, n * n))
    pos = np.concatenate(parts_p)
    count = len(pos)
    two = np.concatenate([np.tile(base.two_sided[sel], n * n), [True, True]])
    return TriangleSoup(pos, np.concatenate(parts_n), np.concatenate(obj), np.zeros(count),
                        two, np.ones(count), np.ones(count),
                        [f"Bunny{i}" for i in range(n * n)] + ["Floor"])


def run_triangle_scaling(cfg: Config, renderer):
    import bpy

    import scenes
    from aov_addon.blender.extract import camera_params, extract_soup
    from aov_addon.core.settings import BakeSettings
    scene = scenes.load_bunny_on_floor()
    bunny = bpy.data.objects["Bunny"]
    full = len(bunny.data.polygons)
    mod = bunny.modifiers.new("Decimate", "DECIMATE")
    mod.ratio = min(1.0, cfg.tri_base / full)
    bpy.context.view_layer.update()
    base = extract_soup(bpy.context.evaluated_depsgraph_get())
    cam0 = camera_params(scene)
    target = np.array(scenes.BUNNY_CAMERA["target"])
    rows = []
    for n in cfg.tri_grid:
        soup = bunny_grid_soup(base, n, spacing=2.2)
        m = cam0.world_from_camera.copy()
        m[:3, 3] = target + n * (m[:3, 3] - target)
        cam = dataclasses.replace(cam0, world_from_camera=m, width=cfg.tri_width,
                                  height=int(round(cfg.tri_width * 9 / 16)),
                                  clip_end=cam0.clip_end * n, clip_start=cam0.clip_start)
        settings = BakeSettings(scenes.BUNNY_DELTA, "step")
        median, times, result = time_aov(renderer, soup, cam, settings, 1, cfg.tri_runs)
        st = result.stats
        rows.append(dict(grid=n, triangles=int(soup.valid.sum()), prisms=st["prisms"], seconds=median,
                         seconds_all=times, seconds_prepare=st["seconds_prepare"],
                         seconds_gbuffer=st["seconds_gbuffer"], seconds_volumes=st["seconds_volumes"],
                         width=cam.width, height=cam.height))
        log(f"triangle scaling {n}x{n} bunnies {soup.valid.sum():8d} tris {median:8.3f}s "
            f"(prepare {st['seconds_prepare']:.3f}, volumes {st['seconds_volumes']:.3f})")
    return dict(rows=rows, bunny_triangles=int((base.object_index == base.object_names.index("Bunny")).sum()),
                delta=scenes.BUNNY_DELTA, falloff="step", full_bunny=full)


def run_pixel_scaling(cfg: Config, renderer, soup, cam, delta, name):
    from aov_addon.core.settings import BakeSettings
    rows = []
    for mp in cfg.pixel_mp:
        w = int(round(math.sqrt(mp * 1e6 * 16 / 9)))
        h = int(round(w * 9 / 16))
        c = dataclasses.replace(cam, width=w, height=h)
        settings = BakeSettings(delta, "step")
        median, times, result = time_aov(renderer, soup, c, settings, 1, cfg.pixel_runs)
        st = result.stats
        rows.append(dict(width=w, height=h, pixels=w * h, seconds=median, seconds_all=times,
                         seconds_volumes=st["seconds_volumes"], seconds_gbuffer=st["seconds_gbuffer"],
                         seconds_prepare=st["seconds_prepare"], seconds_readback=st["seconds_readback"]))
        log(f"pixel scaling {name} {w}x{h} ({w * h / 1e6:.2f} MP) {median:8.3f}s")
    return dict(scene=name, falloff="step", rows=rows)


# ----------------------------------------------------------------------------- optimisations

def kernel_with_glsl_arctangents(source: str) -> str:
    """shaders/aov_kernel.glsl's text with its own arctangent off: GLSL's atan(y, x) in aov_atan2,
    and each edge's two circle arcs one arctangent each (the kernel before both)."""
    start = source.index("float aov_atan2(float y, float x) {")
    end = source.index("\n}\n", start) + 3
    source = source[:start] + ("float aov_atan2(float y, float x) {\n"
                               "    return (y == 0.0 && x == 0.0) ? 0.0 : atan(y, x);\n}\n") + source[end:]
    start = source.index("    // both arcs turn the same way")
    end = source.index(";\n", source.index("edge.dphi = ", start)) + 2
    arcs = ("    vec3 u1 = a - centre, v1 = arc1_end - centre, u2 = arc2_start - centre, v2 = b - centre;\n"
            "    edge.dphi = aov_atan2(dot(m, cross(u1, v1)), dot(u1, v1))\n"
            "              + aov_atan2(dot(m, cross(u2, v2)), dot(u2, v2));\n")
    return source[:start] + arcs + source[end:]


# the kernels of the Performance work rows that turn a kernel change off: a kept file
# (bench/baseline/README.md) or the current kernel with one change undone
BASELINE_KERNELS = {"before": lambda current: (BENCH / "baseline" / "aov_kernel.glsl").read_text(),
                    "arctangents": kernel_with_glsl_arctangents}


def baseline_shader_dir(kernel: str = "before") -> Path:
    """shaders/ with a kernel of ``BASELINE_KERNELS`` overlaid."""
    import shutil
    target = ROOT / "build" / f"bench-baseline-shaders-{kernel}"
    if target.exists():
        shutil.rmtree(target)
    shutil.copytree(ROOT / "shaders", target)
    current = (ROOT / "shaders" / "aov_kernel.glsl").read_text()
    (target / "aov_kernel.glsl").write_text(BASELINE_KERNELS[kernel](current))
    return target


OPTIMISATIONS = (
    # (label, kept kernel (BASELINE_KERNELS; None: the current one), PassOptions fields of
    # CameraPassRenderer.steps, compensation)
    ("before: exit faces, indexed-array clip", "before",
     dict(entry_faces=False, quad_pairs=False, back_face_culling=False, receiver_culling=False), "objects"),
    ("+ entry faces (depth test rejects receivers in front)", "before",
     dict(quad_pairs=False, back_face_culling=False, receiver_culling=False, face_choice=False), "objects"),
    ("+ closed-form clip, branch-free arcs", None,
     dict(quad_pairs=False, back_face_culling=False, receiver_culling=False, face_choice=False), "objects"),
    ("+ coplanar pairs as quad prisms", None,
     dict(back_face_culling=False, receiver_culling=False, face_choice=False), "objects"),
    ("+ one-sided boxes stop behind their plane (per object: the default before the union)", None,
     dict(receiver_culling=False, face_choice=False), "objects"),
    ("+ receiver bounds cull (optional)", None, dict(receiver_culling=True, face_choice=False), "objects"),
    ("+ union rule, masks by the edge table", None, dict(receiver_culling=False, face_choice=False), "union"),
    ("+ union rule, every ray tested (no edge table)", None,
     dict(receiver_culling=False, mask_direct=True, face_choice=False), "union"),
    ("+ exit faces where the G-buffer sees the receivers behind a prism", None,
     dict(receiver_culling=False), "union"),
    ("defaults with GLSL's atan(y, x) and two arctangents an edge of the ball contour", "arctangents",
     dict(receiver_culling=False), "union"),
    ("defaults, prepared view and GPU buffers reused (unchanged scene and view)", None, dict(reuse=True), "union"),
    ("defaults, prepared view reused, buffers uploaded", None, dict(reuse=True, keep_buffers=False), "union"),
    ("defaults, without frustum culling", None, dict(frustum_culling=False), "union"),
)


def _default_row() -> int:
    """The row of OPTIMISATIONS whose options are the pass's defaults (the current default)."""
    from aov_addon.core.pass_options import PassOptions
    from aov_addon.core.settings import DEFAULT_COMPENSATION
    defaults = dataclasses.asdict(PassOptions())
    for i, (_, kept_kernel, options, compensation) in enumerate(OPTIMISATIONS):
        if (kept_kernel is None and "reuse" not in options and compensation == DEFAULT_COMPENSATION
                and all(defaults[k] == v for k, v in options.items())):
            return i
    raise RuntimeError("no row of OPTIMISATIONS has the pass's defaults")


def _before_union_row() -> int:
    """The row of the per-object default the union replaced (the images the rows before it match)."""
    return next(i for i, row in enumerate(OPTIMISATIONS) if "default before the union" in row[0])


def run_optimisations(cfg: Config, renderer, soup, cam, delta, name):
    """Each optimisation of issue 6 on and off in the same run: the camera pass at cfg.hd, median of
    cfg.hd_runs runs, interleaved (run i of every variant before run i + 1 of any), so that a
    change of load on the machine hits every variant alike; every image is compared with the
    current default's (all variants are exact: the differences are float32 rounding)."""
    from aov_addon.core.camera_pass import CameraPassRenderer
    from aov_addon.core.pass_options import PassOptions
    from aov_addon.core.prepared_view import clear_prepared
    from aov_addon.core.settings import BakeSettings
    from aov_addon.core.steps import drive
    kept = {name: CameraPassRenderer(renderer.ctx, shader_dir=baseline_shader_dir(name))
            for name in BASELINE_KERNELS}
    c = dataclasses.replace(cam, width=cfg.hd[0], height=cfg.hd[1])
    out = []
    for falloff in ("linear", "step"):
        per_object = BakeSettings(delta, falloff, compensation="objects")
        small = dataclasses.replace(c, width=8, height=8)
        for compensation in ("objects", "union"):
            settings = BakeSettings(delta, falloff, compensation=compensation)
            renderer.render(soup, small, settings)  # compiles
            renderer.render(soup, small, settings, PassOptions(mask_direct=compensation == "union"))
            renderer.compile(settings)
        kept["before"].render(soup, small, per_object, PassOptions(quad_pairs=False))  # it has no quads
        kept["arctangents"].render(soup, small, BakeSettings(delta, falloff))
        kept["arctangents"].compile(BakeSettings(delta, falloff))
        times = {v[0]: [] for v in OPTIMISATIONS}
        results = {}
        for _ in range(cfg.hd_runs):
            for label, kept_kernel, options, compensation in OPTIMISATIONS:
                settings = BakeSettings(delta, falloff, compensation=compensation)
                r = renderer if kept_kernel is None else kept[kept_kernel]
                options = {"reuse": False, **options}
                options.setdefault("keep_buffers", options["reuse"])  # cold rows upload everything
                if options["reuse"]:
                    r.render(soup, c, settings)  # keeps the prepared view and its GPU buffers
                else:
                    clear_prepared()
                    r.release_kept()
                t = time.perf_counter()
                result = drive(r.steps(soup, c, settings, PassOptions(**options)))
                times[label].append(time.perf_counter() - t)
                results[label] = result
        now_row = _default_row()
        now = results[OPTIMISATIONS[now_row][0]].accessibility
        before = results[OPTIMISATIONS[_before_union_row()][0]].accessibility
        base = statistics.median(times[OPTIMISATIONS[0][0]])
        for label, _old, _options, compensation in OPTIMISATIONS:
            st = results[label].stats
            median = statistics.median(times[label])
            out.append(dict(scene=name, falloff=falloff, label=label, width=c.width, height=c.height,
                            seconds=median, seconds_all=times[label], speedup_vs_before=base / median,
                            default=label == OPTIMISATIONS[now_row][0],
                            seconds_prepare=st["seconds_prepare"], seconds_gbuffer=st["seconds_gbuffer"],
                            seconds_volumes=st["seconds_volumes"], seconds_readback=st["seconds_readback"],
                            prisms=st["prisms"], quad_prisms=st.get("quad_prisms", 0),
                            prisms_reaching=st.get("prisms_reaching_receivers", st["prisms"]),
                            triangles_drawn=st["triangles_drawn"],
                            gpu_bytes=st["gpu_bytes"], compensation=compensation,
                            # each rule's variants against that rule's default image
                            max_diff_vs_now=float(np.abs(results[label].accessibility
                                                         - (now if compensation == "union" else before)).max())))
            log(f"optimisations {name} {falloff} {label}: {median:.3f}s ({base / median:.2f}x)")
    clear_prepared()
    return out


def loglog_slope(x, y):
    x, y = np.log(np.asarray(x, float)), np.log(np.asarray(y, float))
    if len(x) < 2:
        return float("nan")
    return float(np.polyfit(x, y, 1)[0])


# ----------------------------------------------------------------------------- bakes (issue 3)

def run_bakes(cfg: Config, renderer_ctx):
    """Vertex bakes of every vertex and texture bakes through the UVs, with issue 3's functions
    (tests/bake_scenes.py); error against tests/references/cycles_bake_<scene>.npz where it is."""
    rows = []
    try:
        import bake_scenes
        from aov_addon.core.gather_plan import clear_plans
        from aov_addon.core.metrics import error_stats
        from aov_addon.core.settings import DEFAULT_LOD, BakeSettings
    except Exception as exc:  # the bake layer is missing
        return dict(rows=[], missing=f"vertex/texture bake functions not importable: {exc}")
    for name in cfg.vertex_scenes:
        if name not in bake_scenes.SCENES:
            continue
        try:
            info = bake_scenes.prepare(name)
            refp = ROOT / "tests" / "references" / f"cycles_bake_{name}.npz"
            ref = np.load(refp) if refp.is_file() else None
            for falloff in ("linear", "step"):
                settings = BakeSettings(info.delta, falloff, lod=DEFAULT_LOD)
                times = []
                for _ in range(cfg.bake_runs):
                    clear_plans()  # cold: the grid is binned again
                    t = time.perf_counter()
                    values, stats = bake_scenes.aov_vertex_values(info, settings, ctx=renderer_ctx)
                    times.append(time.perf_counter() - t)
                t = time.perf_counter()
                bake_scenes.aov_vertex_values(info, settings, ctx=renderer_ctx)  # the grid kept
                warm = time.perf_counter() - t
                err = None
                if ref is not None and f"vertex_{falloff}_a" in ref:
                    part = info.reference_slice(json.loads(str(ref["meta"]))["vertex_counts"])
                    a = ref[f"vertex_{falloff}_a"].astype(np.float64)[part]
                    b = ref[f"vertex_{falloff}_b"].astype(np.float64)[part]
                    if a.shape == values.shape:
                        err = error_stats(values, a, b, np.ones(values.shape, bool))
                rows.append(dict(scene=name, target="vertex", falloff=falloff, receivers=len(values),
                                 seconds=statistics.median(times), seconds_all=times, error=err,
                                 reference=refp.name if ref is not None else None))
                rows.append(dict(scene=name, target="vertex, grid kept", falloff=falloff,
                                 receivers=len(values), seconds=warm, seconds_all=[warm], error=err,
                                 reference=refp.name if ref is not None else None))
                log(f"vertex bake {name} {falloff} {len(values)} vertices {statistics.median(times):.3f}s"
                    + (f" rmse {err['rmse']:.4f}" if err else " (no reference)"))
                for size in sorted({cfg.texture_eval_size, cfg.texture_size}):
                    if size > cfg.texture_eval_size and falloff != "linear":
                        continue  # the big texture is timed once per scene, linear
                    runs = cfg.bake_runs if size <= cfg.texture_eval_size else max(1, min(cfg.bake_runs, 1))
                    times = []
                    for _ in range(runs):
                        clear_plans()
                        t = time.perf_counter()
                        acc, cov, st = bake_scenes.aov_texture_values(info, settings, ctx=renderer_ctx,
                                                                      size=size)
                        times.append(time.perf_counter() - t)
                    err = None
                    if ref is not None and f"texture_{falloff}_a" in ref and ref[f"texture_{falloff}_a"].shape == acc.shape:
                        mask = cov & ref["texture_covered"].astype(bool)
                        err = error_stats(acc, ref[f"texture_{falloff}_a"], ref[f"texture_{falloff}_b"], mask)
                    rows.append(dict(scene=name, target=f"texture {size}²", falloff=falloff,
                                     receivers=int(cov.sum()), seconds=statistics.median(times),
                                     seconds_all=times, error=err,
                                     reference=refp.name if (ref is not None and err) else None))
                    log(f"texture bake {name} {falloff} {size}² {statistics.median(times):.3f}s"
                        + (f" rmse {err['rmse']:.4f}" if err else ""))
        except Exception as exc:
            rows.append(dict(scene=name, target="vertex/texture", failed=f"{type(exc).__name__}: {exc}"))
            log(f"bake {name} FAILED: {exc}")
            traceback.print_exc()
    return dict(rows=rows)


# ----------------------------------------------------------------------------- machine

def machine_info(renderer):
    import bpy
    cpu = "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        cpu = platform.processor() or "?"

    def git(*args):
        try:
            return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                                  timeout=10).stdout.strip()
        except Exception:
            return "?"
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    return dict(cpu=cpu, cores=os.cpu_count(), gl_renderer=renderer.renderer,
                blender=bpy.app.version_string, python=platform.python_version(),
                numpy=np.__version__, commit=git("rev-parse", "HEAD"),
                dirty=bool(git("status", "--porcelain", "--untracked-files=no")),
                platform=platform.platform(), load_at_start=load,
                date=time.strftime("%Y-%m-%d %H:%M:%S %Z"))


# ----------------------------------------------------------------------------- main

def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="tiny resolutions, 1 run, short ladders")
    ap.add_argument("--out", default=None, help="folder for REPORT.md, speed_vs_error.png, results.json "
                                                "(default bench/, or build/bench-quick with --quick)")
    ap.add_argument("--scenes", default=",".join(SCENES))
    ap.add_argument("--skip", default="", help="comma list of phases to skip: methods,hd,cycles,"
                                               "cycles_scaling,optimisations,triangles,pixels,limit,bakes")
    ap.add_argument("--report-only", action="store_true", help="rewrite the report from results.json")
    args = ap.parse_args(argv)
    out = Path(args.out) if args.out else (ROOT / "build" / "bench-quick" if args.quick else BENCH)
    out.mkdir(parents=True, exist_ok=True)
    import report
    if args.report_only:
        results = json.loads((out / "results.json").read_text())
        report.write(results, out)
        return 0

    cfg = make_config(args.quick, tuple(s for s in args.scenes.split(",") if s))
    skip = set(filter(None, args.skip.split(",")))
    t_start = time.perf_counter()
    from aov_addon.core.camera_pass import CameraPassRenderer
    renderer = CameraPassRenderer()
    results = dict(config=dataclasses.asdict(cfg), machine=machine_info(renderer), scenes={},
                   phases={}, notes=[])
    log("machine", results["machine"])

    def phase(name, fn, *a):
        if name in skip:
            return None
        t = time.perf_counter()
        try:
            value = fn(*a)
        except Exception as exc:
            log(f"phase {name} FAILED: {exc}")
            traceback.print_exc()
            results["notes"].append(f"phase {name} failed: {type(exc).__name__}: {exc}")
            value = None
        results["phases"][name] = results["phases"].get(name, 0.0) + time.perf_counter() - t
        return value

    for name in cfg.scenes:
        if not scene_available(name):
            results["notes"].append(f"scene {name}: its file is not in ../shared/scenes; skipped")
            continue
        refp = find_reference(name, cfg.quick)
        if refp is None:
            log(f"{name}: no Cycles reference; making one")
            refp = phase("references", make_reference, name, cfg.quick)
            if refp is None:
                continue
        if "footprint" not in np.load(refp):
            phase("references", add_footprint, name, refp)
        ref = load_reference(name, refp)
        scene, soup, cam, delta, load_stats = inputs(name)
        if (cam.width, cam.height) != tuple(ref["coverage"].shape[::-1]):
            cam = dataclasses.replace(cam, width=int(ref["width"]), height=int(ref["height"]))
        entry = dict(delta=delta, triangles=int(soup.valid.sum()), objects=len(soup.object_names),
                     ref_width=cam.width, ref_height=cam.height,
                     reference=str(refp.relative_to(ROOT)),
                     reference_noise_step=float(ref.get("noise_step", np.nan)),
                     reference_noise_linear=float(ref.get("noise_linear", np.nan)),
                     reference_samples=[int(x) for x in np.atleast_1d(ref.get("samples", [0, 0]))],
                     artifact_pixels={f: int(m.sum()) for f, m in ref["artifacts"].items()},
                     **load_stats, rows=[])
        results["scenes"][name] = entry
        single = len(soup.object_names) == 1
        width = min(cfg.eval_width[name], cam.width)
        rows = phase("methods", run_aov_cells, renderer, name, soup, cam, delta, ref, width, cfg.runs,
                     aov_methods(single, cfg.sparse), "eval")
        entry["rows"] += rows or []
        if name in cfg.hd_scenes:
            rows = phase("hd", run_aov_cells, renderer, name, soup, cam, delta, ref, cfg.hd[0],
                         cfg.hd_runs, hd_methods(cfg.sparse), "hd")
            entry["rows"] += rows or []
        rows = phase("cycles", run_cycles_ladder, scene, name, cam, delta, ref, min(cfg.cycles_width, cam.width),
                     cfg.ladder, cfg.cycles_runs, min(cfg.cycles_width_high, cam.width), cfg.high_from)
        entry["rows"] += rows or []
        if name == "sibenik":
            results["cycles_scaling"] = phase("cycles_scaling", run_cycles_scaling, scene, name, delta,
                                              cfg.cycles_scaling[0], cfg.cycles_scaling[1],
                                              cam.width / cam.height)
            results["optimisations"] = phase("optimisations", run_optimisations, cfg, renderer, soup, cam,
                                             delta, name)
            results["pixel_scaling"] = phase("pixels", run_pixel_scaling, cfg, renderer, soup, cam, delta, name)
            import kernel_limit
            small = dataclasses.replace(cam, width=cfg.micro[0], height=cfg.micro[1])
            results["limit"] = phase("limit", kernel_limit.run, renderer, soup, small, delta, cfg.micro, name)
            if results["limit"]:
                results["limit"]["default_pairs"] = {"exact": phase(
                    "limit", kernel_limit.default_pairs, renderer, soup, small, delta, False)}
        if name == "bunny" and "limit" not in skip:
            import kernel_limit
            small = dataclasses.replace(cam, width=cfg.eval_width["bunny"],
                                        height=cfg.eval_width["bunny"] * cam.height // cam.width)
            b = phase("limit", kernel_limit.run, renderer, soup, small, delta, None, name)
            if b:
                # the pairs as the default pass draws them, without and with levels of detail
                b["default_pairs"] = {("levels" if lod else "exact"): phase(
                    "limit", kernel_limit.default_pairs, renderer, soup, small, delta, lod)
                    for lod in (False, True)}
                results.setdefault("limit_other", []).append(b)
        json_dump(results, out)
    results["triangle_scaling"] = phase("triangles", run_triangle_scaling, cfg, renderer)
    results["bakes"] = phase("bakes", run_bakes, cfg, renderer.ctx)
    results["seconds_total"] = time.perf_counter() - t_start
    json_dump(results, out)
    report.write(results, out)
    log(f"done in {results['seconds_total']:.0f}s: {out / 'REPORT.md'}")
    return 0


def json_dump(results, out: Path):
    def default(o):
        if isinstance(o, (np.floating, np.integer)):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, Path):
            return str(o)
        raise TypeError(type(o))
    tmp = out / "results.json.tmp"
    tmp.write_text(json.dumps(results, indent=1, default=default))
    tmp.replace(out / "results.json")


if __name__ == "__main__":
    sys.exit(main())
