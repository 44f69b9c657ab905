"""Generate the committed Cycles references of the camera pass (one compressed npz per scene).

    .venv/bin/python tests/references/make_cycles_refs.py [--only NAME] [--quick] [--out DIR]

Scenes: ``boxes``, ``room`` and ``layers`` (sample_blends/<name>.blend) and ``sibenik``
(``tests/scenes.py: load_sibenik()``). δ is each scene's custom property ``aov_delta``; the
resolution is the scene's own.

For each scene and falloff the script
1. renders the coverage (alpha) once, which also times the per-render overhead;
2. renders a pilot pair (two seeds) at a few samples to measure the noise RMSE(a − b)/√2 over
   covered pixels and the cost per sample;
3. picks the sample count that the pilot predicts for ``--target`` noise (noise ∝ 1/√N, which is
   conservative for Cycles' quasi-Monte-Carlo sampler), capped by the time budget;
4. renders the final pair and measures its noise.

Output ``tests/references/cycles_<scene>.npz``: ``step_a``, ``step_b``, ``linear_a``, ``linear_b``,
``coverage`` (float16, (H, W), rows top-to-bottom) and metadata (see ``README.md``).
``--quick`` makes small low-sample references in tests/_artifacts/quick_refs (a smoke test; it never
overwrites the committed files unless ``--out`` says so).
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
TESTS = os.path.dirname(HERE)
ROOT = os.path.dirname(TESTS)
sys.path.insert(0, TESTS)
sys.path.insert(0, ROOT)

import bpy  # noqa: E402

import cycles_reference as cr  # noqa: E402

SCENES = ("boxes", "room", "sibenik", "layers")
SEEDS = (1, 2)
K_DISTANCES = 16
NOISE_TARGET = 0.006


# ----------------------------------------------------------------------------- scene loading

def _load_module(path, name):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def load_scene(name: str):
    """Open the scene and return (bpy scene, description of its source)."""
    if name in ("boxes", "room", "layers"):
        path = os.path.join(ROOT, "sample_blends", f"{name}.blend")
        if not os.path.exists(path):
            raise FileNotFoundError(path)
        bpy.ops.wm.open_mainfile(filepath=path)
        return bpy.context.scene, f"sample_blends/{name}.blend"
    if name == "sibenik":
        path = os.path.join(TESTS, "scenes.py")
        if not os.path.exists(path):
            raise FileNotFoundError(path)
        mod = _load_module(path, "aov_test_scenes")
        if not hasattr(mod, "load_sibenik"):
            raise FileNotFoundError(f"{path} has no load_sibenik()")
        bpy.ops.wm.read_factory_settings(use_empty=True)
        res = mod.load_sibenik()
        scene = res if isinstance(res, bpy.types.Scene) else bpy.context.scene
        if isinstance(res, tuple):
            scene = next((r for r in res if isinstance(r, bpy.types.Scene)), bpy.context.scene)
        return scene, "tests/scenes.py:load_sibenik() (../shared/scenes/sibenik/sibenik.obj)"
    raise ValueError(f"unknown scene {name!r}; known: {SCENES}")


def scene_delta(scene) -> float:
    for owner in (scene, scene.camera):
        if owner is not None and "aov_delta" in owner.keys():
            return float(owner["aov_delta"])
    raise KeyError(f"scene {scene.name!r} has no custom property 'aov_delta'")


# ----------------------------------------------------------------------------- sample choice

def _round_samples(n: float, lo: int = 16) -> int:
    n = max(lo, int(np.ceil(n)))
    return int(16 * np.ceil(n / 16))  # multiples of 16


def choose_samples(noise_pilot, n_pilot, target, t_overhead, t_per_sample, renders, budget_s):
    """Samples per render so that noise ≈ target (∝ 1/√N) and ``renders`` renders fit budget_s."""
    want = n_pilot * (noise_pilot / target) ** 2
    cap = (budget_s / renders - t_overhead) / max(t_per_sample, 1e-12)
    n = min(want, cap)
    return _round_samples(n), _round_samples(want), int(max(16, 16 * np.floor(cap / 16)))


# ----------------------------------------------------------------------------- previews

def write_png(path: str, img: np.ndarray) -> None:
    """8-bit RGB PNG of a float image in [0, 1] ((H, W) grey or (H, W, 3)); no dependencies."""
    import struct
    import zlib

    a = (np.clip(np.nan_to_num(np.asarray(img, np.float64)), 0, 1) * 255 + 0.5).astype(np.uint8)
    if a.ndim == 2:
        a = np.stack([a] * 3, axis=-1)
    h, w, _ = a.shape
    raw = b"".join(b"\x00" + a[y].tobytes() for y in range(h))

    def chunk(tag, data):
        return (struct.pack(">I", len(data)) + tag + data
                + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF))

    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
                + chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b""))


def write_previews(folder: str, name: str, results: dict, cov: np.ndarray) -> str:
    """One PNG per scene: [step | linear] over [coverage | 0.5 + 10·(step_a − step_b)]."""
    os.makedirs(folder, exist_ok=True)
    step = (results["step_a"] + results["step_b"]) / 2
    lin = (results["linear_a"] + results["linear_b"]) / 2
    diff = 0.5 + 10 * (results["step_a"] - results["step_b"])
    grid = np.block([[step, lin], [cov, diff]])
    path = os.path.join(folder, f"cycles_{name}.png")
    write_png(path, grid)
    return path


# ----------------------------------------------------------------------------- one scene

def make_reference(name: str, *, quick: bool, out_dir: str, budget_s: float, target: float,
                   K: int, terminator_offset: float | None = 0.0, preview_dir: str | None = None,
                   log=print) -> dict:
    t_scene0 = time.perf_counter()
    scene, source = load_scene(name)
    delta = scene_delta(scene)
    W, H = scene.render.resolution_x, scene.render.resolution_y
    if quick:
        W, H = max(1, W // 4), max(1, H // 4)
    log(f"[{name}] {source}: {W}x{H}, delta={delta:g}, camera={scene.camera.name}")

    common = dict(width=W, height=H, terminator_geometry_offset=terminator_offset)
    # per-render overhead and a first coverage (1 sample per pixel: the 0.01 px filter puts every
    # sample within 0.005 px of the pixel centre); the stored coverage is the alpha of step_a
    t0 = time.perf_counter()
    cov_res = cr.render(scene, distance=delta, samples=1, seed=0, **common)
    t_overhead = time.perf_counter() - t0
    mask = cov_res.alpha > 0.5
    log(f"[{name}] coverage {mask.mean():.4f} of pixels; overhead per render {t_overhead:.2f}s; "
        f"EXR channels {cov_res.channels}")
    if not mask.any():
        raise RuntimeError(f"{name}: camera sees no geometry")

    meta: dict = {}
    results: dict = {}

    # ---- step
    n_pilot = 8 if quick else 64
    t0 = time.perf_counter()
    pa, pb = cr.render_pair(scene, falloff="step", delta=delta, samples=n_pilot, seeds=SEEDS,
                            **common)
    t_pilot = (time.perf_counter() - t0) / 2
    tps = max(t_pilot - t_overhead, 1e-3) / n_pilot
    noise_pilot = cr.noise_rmse(pa, pb, mask)
    if quick:
        n_step, want, cap = 16, 16, 16
    else:
        n_step, want, cap = choose_samples(noise_pilot, n_pilot, target, t_overhead, tps, 2,
                                           budget_s)
    log(f"[{name}] step pilot: {n_pilot} spp, noise {noise_pilot:.4f}, {t_pilot:.1f}s/render, "
        f"{tps * 1e3:.2f} ms/spp → {n_step} spp (noise wants {want}, budget allows {cap})")
    t0 = time.perf_counter()
    sa, sb, cov = cr.render_pair(scene, falloff="step", delta=delta, samples=n_step, seeds=SEEDS,
                                 return_alpha=True, **common)
    t_step = time.perf_counter() - t0
    mask = cov > 0.5
    partial = int(np.count_nonzero((cov > 0) & (cov < 1)))
    noise_step = cr.noise_rmse(sa, sb, mask)
    log(f"[{name}] step: {n_step} spp x2 in {t_step:.1f}s, noise {noise_step:.4f}, "
        f"mean AO {np.mean((sa + sb)[mask]) / 2:.4f}; coverage {mask.mean():.4f}, "
        f"{partial} silhouette pixels with 0 < alpha < 1")
    results.update(step_a=sa, step_b=sb)
    meta.update(partial_coverage_pixels=partial, samples_step=n_step, seconds_step=t_step, noise_step=noise_step,
                pilot_step_samples=n_pilot, pilot_step_noise=noise_pilot,
                step_samples_wanted=want, step_samples_budget_cap=cap)

    # ---- linear
    n_pilot_lin = 4 if quick else 8
    t0 = time.perf_counter()
    la, lb = cr.render_pair(scene, falloff="linear", delta=delta, samples=n_pilot_lin,
                            seeds=SEEDS, distances=K, **common)
    t_pilot_lin = (time.perf_counter() - t0) / (2 * K)
    tps_lin = max(t_pilot_lin - t_overhead, 1e-3) / n_pilot_lin
    noise_pilot_lin = cr.noise_rmse(la, lb, mask)
    if quick:
        n_lin, want_l, cap_l = 4, 4, 4
    else:
        # samples per distance; 2K renders
        want_l = n_pilot_lin * (noise_pilot_lin / target) ** 2
        cap_l = (budget_s / (2 * K) - t_overhead) / max(tps, 1e-12)  # δ is the longest distance
        n_lin = max(4, int(np.ceil(min(want_l, cap_l) / 4) * 4))  # multiples of 4
        want_l, cap_l = int(np.ceil(want_l)), int(cap_l)
    log(f"[{name}] linear pilot: K={K} x {n_pilot_lin} spp, noise {noise_pilot_lin:.4f}, "
        f"{t_pilot_lin:.2f}s/render → {n_lin} spp per distance (noise wants {want_l}, "
        f"budget allows {cap_l})")
    t0 = time.perf_counter()
    la, lb = cr.render_pair(scene, falloff="linear", delta=delta, samples=n_lin, seeds=SEEDS,
                            distances=K, **common)
    t_lin = time.perf_counter() - t0
    noise_lin = cr.noise_rmse(la, lb, mask)
    log(f"[{name}] linear: K={K} x {n_lin} spp x2 in {t_lin:.1f}s, noise {noise_lin:.4f}, "
        f"mean {np.mean((la + lb)[mask]) / 2:.4f}")
    results.update(linear_a=la, linear_b=lb)
    meta.update(samples_linear_per_distance=n_lin, seconds_linear=t_lin, noise_linear=noise_lin,
                pilot_linear_samples=n_pilot_lin, pilot_linear_noise=noise_pilot_lin,
                linear_samples_wanted=want_l, linear_samples_budget_cap=cap_l)

    seconds_total = time.perf_counter() - t_scene0
    seeds_linear = np.array([[cr._linear_seed(s, k, K) for k in range(K)] for s in SEEDS])
    info = dict(
        scene=name, source=source, blender_version=bpy.app.version_string,
        cycles_device="CPU", threads=int(scene.render.threads),
        sampling_pattern=str(scene.cycles.sampling_pattern), filter_width=0.01,
        cycles_settings={k: v for k, v in cr.last_settings.items() if k not in ("samples", "seed")},
        override_materials=True, noise_target=target, quick=quick,
        shadow_terminator_geometry_offset=("scene" if terminator_offset is None
                                           else float(terminator_offset)),
        date=time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        note="values are accessibility (1 = open); step = Cycles AO pass at distance delta; "
             "linear = mean of the AO pass over distances delta*(k-0.5)/K, k=1..K; "
             "noise = RMSE(a-b)/sqrt(2) over coverage>0.5; coverage = alpha of the step_a "
             "render (fractional on pixels whose centre is within ~0.005 px of a silhouette, "
             "where the AO pass is likewise scaled by the hit fraction)",
    )
    foot = cr.footprint(scene, distance=delta, **common)
    os.makedirs(out_dir, exist_ok=True)
    path = os.path.join(out_dir, f"cycles_{name}.npz")
    f16 = lambda a: np.asarray(a, dtype=np.float16)  # noqa: E731
    np.savez_compressed(
        path,
        step_a=f16(results["step_a"]), step_b=f16(results["step_b"]),
        linear_a=f16(results["linear_a"]), linear_b=f16(results["linear_b"]),
        coverage=f16(cov), footprint=f16(foot),
        delta=np.float64(delta), width=np.int32(W), height=np.int32(H),
        samples_step=np.int32(meta["samples_step"]),
        samples_linear_per_distance=np.int32(meta["samples_linear_per_distance"]),
        samples=np.array([meta["samples_step"], meta["samples_linear_per_distance"]], np.int32),
        K=np.int32(K), distances=cr.linear_distances(delta, K),
        seeds=np.array(SEEDS, np.int32), seeds_step=np.array(SEEDS, np.int32),
        seeds_linear=seeds_linear.astype(np.int32),
        noise_step=np.float64(meta["noise_step"]), noise_linear=np.float64(meta["noise_linear"]),
        noise_target=np.float64(target), noise_limit=np.float64(NOISE_TARGET),
        shadow_terminator_geometry_offset=np.array(info["shadow_terminator_geometry_offset"]),
        seconds_step=np.float64(meta["seconds_step"]),
        seconds_linear=np.float64(meta["seconds_linear"]),
        seconds=np.float64(seconds_total),
        blender_version=np.array(bpy.app.version_string),
        scene=np.array(name), source=np.array(source),
        info_json=np.array(json.dumps({**info, **{k: (float(v) if isinstance(v, float) else v)
                                                   for k, v in meta.items()}})),
    )
    if preview_dir:
        write_previews(preview_dir, name, results, cov)
    log(f"[{name}] wrote {path} ({os.path.getsize(path) / 1024:.0f} KiB) in {seconds_total:.0f}s")
    return {**info, **meta, "path": path, "seconds": seconds_total, "delta": delta,
            "width": W, "height": H}


def add_footprint(name: str, path: str, terminator_offset: float | None = 0.0, log=print) -> None:
    """Adds (or replaces) the ``footprint`` of an existing reference (``cycles_reference.footprint``
    of its scene at its resolution), keeping every other array as it is."""
    scene, source = load_scene(name)
    ref = dict(np.load(path))
    W, H = int(ref["width"]), int(ref["height"])
    foot = cr.footprint(scene, distance=float(ref["delta"]), width=W, height=H,
                        terminator_geometry_offset=terminator_offset)
    ref["footprint"] = np.asarray(foot, dtype=np.float16)
    np.savez_compressed(path, **ref)
    log(f"[{name}] {path}: footprint over 1 degree at {int((foot > 1.0).sum())} of {W * H} pixels")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--only", choices=SCENES, action="append",
                    help="scene to make (repeatable); default all")
    ap.add_argument("--quick", action="store_true", help="quarter resolution, few samples")
    ap.add_argument("--out", default=None, help="output folder (default tests/references, or "
                                                "tests/_artifacts/quick_refs with --quick)")
    ap.add_argument("--budget", type=float, default=240.0,
                    help="seconds per scene per falloff for the final pair (default 240)")
    ap.add_argument("--target", type=float, default=NOISE_TARGET * 0.9,
                    help="noise the sample count aims at (default 0.9 x 0.006)")
    ap.add_argument("--distances", type=int, default=K_DISTANCES, help="K (default 16)")
    ap.add_argument("--keep-terminator-offset", action="store_true",
                    help="keep the objects' Shadow Terminator geometry offset (Blender default "
                         "0.1) instead of rendering with 0")
    ap.add_argument("--footprint-only", action="store_true",
                    help="only add the footprint (Normal passes) to the existing references")
    ap.add_argument("--preview", default=None, metavar="DIR",
                    help="also write a PNG preview of each scene to DIR")
    args = ap.parse_args(argv)
    out = args.out or (os.path.join(TESTS, "_artifacts", "quick_refs") if args.quick else HERE)
    names = args.only or list(SCENES)
    if args.footprint_only:
        for name in names:
            path = os.path.join(out, f"cycles_{name}.npz")
            if os.path.exists(path):
                add_footprint(name, path, None if args.keep_terminator_offset else 0.0)
        return 0
    summary = []
    for name in names:
        try:
            summary.append(make_reference(name, quick=args.quick, out_dir=out, budget_s=args.budget,
                                          target=args.target, K=args.distances,
                                          terminator_offset=(None if args.keep_terminator_offset
                                                             else 0.0),
                                          preview_dir=args.preview))
        except FileNotFoundError as exc:
            print(f"[{name}] SKIPPED: missing {exc}")
    for s in summary:
        flag = "" if max(s["noise_step"], s["noise_linear"]) <= NOISE_TARGET else "  ABOVE 0.006"
        print(f"{s['scene']}: step {s['samples_step']} spp noise {s['noise_step']:.4f}; linear "
              f"{s['samples_linear_per_distance']} spp x K={args.distances} noise "
              f"{s['noise_linear']:.4f}; {s['seconds']:.0f}s{flag}")
    return 0


if __name__ == "__main__":
    # allow `blender -b -P make_cycles_refs.py -- args` as well as plain python
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    sys.exit(main(argv))
