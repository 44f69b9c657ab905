"""Referee for the camera references: where the AOV camera pass and Cycles disagree by more than
0.15 on a pixel, trace that pixel's receiver again with Blender's own BVH (``Scene.ray_cast``, an
independent tracer: origin 1e-5 δ off the surface along the geometric normal, on the side each ray
leaves to, so a coincident twin face is not hit at t ≈ 0 as Cycles' AO rays hit it), 2048
cosine-distributed stratified rays about the shading normal; and
the same at CONTROL covered pixels drawn at random (seeded), chosen without AOV, where the
referee is checked against Cycles.

    .venv/bin/python tests/references/make_referee.py [--only sibenik]

Writes tests/references/referee_<scene>.npz: y, x (disputed pixels), step, linear (BVH
accessibility), cycles_step, cycles_linear; control_y, control_x, control_step, control_linear,
control_cycles_step, control_cycles_linear. Tests treat a disputed pixel as a Cycles artifact when
the referee differs from Cycles by more than 0.15, and assert AOV against the referee there
(tests/test_cycles_camera.py).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT))

THRESHOLD = 0.15
RAYS = 2048
CONTROL = 256


def directions(count: int) -> np.ndarray:
    """(count, 3) stratified cosine-weighted directions about +z (fixed, deterministic)."""
    side = int(np.sqrt(count))
    u, v = np.meshgrid((np.arange(side) + 0.5) / side, (np.arange(side) + 0.5) / side)
    u, v = u.ravel(), v.ravel()
    r, phi = np.sqrt(u), 2 * np.pi * v
    return np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(1 - u)], axis=1)


def bvh_accessibility(scene, depsgraph, result, world, ys, xs, delta: float, local) -> dict:
    """{"step", "linear": (k,)} Blender's BVH accessibility at the camera pass's receivers of
    pixels (ys, xs) (``result``'s position and normal, camera space; world: the camera's world
    matrix): rays ``local`` (directions about +z) about the shading normal, each from 1e-5 δ off the
    surface along its geometric normal, on the side the ray leaves to: as Cycles' rays start on the
    surface and never hit it again, a ray below a tilted shading normal's surface goes on below it."""
    from mathutils import Vector

    out = {"step": [], "linear": []}
    eye = world[:3, 3]
    for y, x in zip(ys, xs):
        p = world[:3, :3] @ result.position[y, x].astype(np.float64) + world[:3, 3]
        n = world[:3, :3] @ result.normal[y, x].astype(np.float64)
        n /= np.linalg.norm(n)
        t = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
        t /= np.linalg.norm(t)
        b = np.cross(n, t)
        geometric = _geometric_normal(scene, depsgraph, eye, p, n)
        hits = np.full(len(local), np.inf)
        for k, (lx, ly, lz) in enumerate(local):
            direction = lx * t + ly * b + lz * n
            origin = Vector(ray_origin(p, direction, geometric, delta))
            ok, location, *_ = scene.ray_cast(depsgraph, origin, Vector(direction), distance=delta)
            if ok:
                hits[k] = (Vector(location) - origin).length
        out["step"].append(1.0 - np.mean(hits < delta))
        out["linear"].append(1.0 - np.mean(np.maximum(0.0, 1.0 - hits / delta)))
    return {f: np.array(v) for f, v in out.items()}


def ray_origin(p: np.ndarray, direction: np.ndarray, geometric: np.ndarray, delta: float) -> np.ndarray:
    """Where a ray from the surface point p leaving along ``direction`` starts: 1e-5 δ off the
    surface along its unit geometric normal, on the side the ray leaves to."""
    return p + (1e-5 * delta if direction @ geometric >= 0.0 else -1e-5 * delta) * geometric


def _geometric_normal(scene, depsgraph, eye, p, n) -> np.ndarray:
    """The unit normal of the face under the receiver p (world), from the camera's ray through it,
    on the side of the shading normal n; n itself where that ray finds no face there."""
    from mathutils import Vector

    view = p - eye
    distance = float(np.linalg.norm(view))
    ok, location, normal, *_ = scene.ray_cast(depsgraph, Vector(eye), Vector(view / distance))
    if not ok or (Vector(location) - Vector(p)).length > 1e-4 * max(distance, 1.0):
        return n
    g = np.array(normal, dtype=np.float64)
    g /= np.linalg.norm(g)
    return g if g @ n >= 0.0 else -g


def main() -> int:
    import bpy

    from aov_addon.blender.extract import camera_params, extract_soup
    from aov_addon.core import camera as camera_model
    from aov_addon.core.camera_pass import CameraPassRenderer
    from aov_addon.core.settings import BakeSettings

    parser = argparse.ArgumentParser()
    parser.add_argument("--only", default="boxes,room,layers,sibenik")
    args = parser.parse_args()
    renderer = CameraPassRenderer()
    local = directions(RAYS)
    for name in args.only.split(","):
        t0 = time.perf_counter()
        if name == "sibenik":
            import scenes
            scene = scenes.load_sibenik()
        else:
            bpy.ops.wm.open_mainfile(filepath=str(ROOT / "sample_blends" / f"{name}.blend"), load_ui=False)
            scene = bpy.context.scene
        depsgraph = bpy.context.evaluated_depsgraph_get()
        soup, cam = extract_soup(depsgraph), camera_params(scene)
        delta = float(scene["aov_delta"])
        ref = np.load(ROOT / "tests" / "references" / f"cycles_{name}.npz")
        cyc = {f: 0.5 * (ref[f"{f}_a"].astype(np.float64) + ref[f"{f}_b"]) for f in ("step", "linear")}
        bad = np.zeros(ref["coverage"].shape, dtype=bool)
        for falloff in ("step", "linear"):
            result = renderer.render(soup, cam, BakeSettings(delta, falloff))
            covered = result.coverage & (ref["coverage"] > 0.5)
            bad |= covered & (np.abs(result.accessibility - cyc[falloff]) > THRESHOLD)
        world = camera_model.normalized_world_from_camera(cam)

        ys, xs = np.nonzero(bad)
        out = bvh_accessibility(scene, depsgraph, result, world, ys, xs, delta, local)
        covered = np.argwhere(result.coverage & (ref["coverage"] > 0.5))
        pick = covered[np.sort(np.random.default_rng(0).choice(len(covered), CONTROL, replace=False))]
        cy, cx = pick[:, 0], pick[:, 1]
        control = bvh_accessibility(scene, depsgraph, result, world, cy, cx, delta, local)
        np.savez_compressed(ROOT / "tests" / "references" / f"referee_{name}.npz",
                            y=ys, x=xs, step=out["step"], linear=out["linear"],
                            cycles_step=cyc["step"][ys, xs], cycles_linear=cyc["linear"][ys, xs],
                            control_y=cy, control_x=cx, control_step=control["step"],
                            control_linear=control["linear"], control_cycles_step=cyc["step"][cy, cx],
                            control_cycles_linear=cyc["linear"][cy, cx], rays=RAYS, threshold=THRESHOLD)
        artifacts = {f: int(np.sum(np.abs(np.array(out[f]) - cyc[f][ys, xs]) > THRESHOLD)) for f in ("step", "linear")}
        print(f"{name}: {len(ys)} disputed pixels, Cycles artifacts {artifacts}, {time.perf_counter() - t0:.0f}s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
