"""Cycles' ambient-occlusion pass as a numpy reference (imports bpy; a test library: the renders
are aov_addon/blender/cycles_ao.py's, re-exported here, with the tests' pairs and checks).

Everything here renders with real Cycles (CPU device) and reads the AO pass back from a multilayer
OpenEXR written to a temporary folder. Every scene setting touched for a render is restored
afterwards (also when the render fails).

Verified semantics of Cycles' AO pass (Blender 4.5.x LTS, ``view_layer.use_pass_ambient_occlusion``;
measured with ``verify_semantics()`` below, numbers in tests/references/README.md):

(a) The pass is the cosine-weighted *accessibility* (1 = nothing hit) with a binary visibility test:
    per camera sample one ray is cast from the primary hit in a cosine-distributed direction about
    the shading normal, with ``tmax = world.light_settings.distance``; the sample adds 1 when that
    ray hits nothing, 0 otherwise, and the pass is the mean over the pixel's samples. Receiver on a
    floor with an (effectively infinite) parallel plane at height h above it: AO(D) = h²/D² for
    D > h and 1 for D < h. Measured at h = 1 (8×8 px, 4096 spp; prediction in brackets):
    D = 0.5 → 1.00000 (1), D = 1.5 → 0.44444 (0.44444), D = 2 → 0.25000 (0.25),
    D = 3 → 0.11111 (0.11111).
(b) The hemisphere is centred on the *shading* normal (the interpolated smooth / custom split normal,
    i.e. the Diffuse closure's normal, ``surface_shader_ao`` in the kernel), not the geometric
    one. Sample directions that point below the geometric surface are traced like any other (4.5
    has no ``dot(Ng, D) > 0`` rejection) and, with nothing below, count as open. Floor whose custom
    normals are tilted 45°, ceiling at h = 1, D = 2: measured 0.4603; shading-normal prediction
    0.4606, with Ng rejection it would be 0.314, geometric normal 0.25. Without the ceiling: 1.
    Caveat: Blender's per-object Shadow Terminator *geometry offset* (default 0.1) lifts the
    origin of grazing rays on smooth-shaded meshes, AO rays included; with it the same case gives
    0.339. ``render`` therefore sets it to 0 on every object by default
    (``terminator_geometry_offset=None`` keeps the scene's values).
(c) Faces are hit from both sides (no back-face culling in Cycles' ray tests): a single-sided
    ceiling whose normal points away from the receiver occludes exactly like one facing it (D = 2:
    0.25000 either way). A receiver seen from its back face gets AO on the side facing the camera
    (Cycles flips N and Ng toward the incoming ray): a flipped floor gives the same 0.25000.
(d) Where no geometry covers the pixel (background) the pass is 0, with transparent film (alpha 0)
    and with opaque film (alpha 1, AO still 0): nothing is accumulated for rays that miss. With the
    minimal pixel filter (width 0.01 px) the camera samples lie within 0.005 px of the pixel centre,
    so coverage is 0 or 1 except on pixels whose centre is that close to a silhouette, where alpha
    and AO both carry the hit fraction (AO = sum over hitting samples / all samples).
Also verified: row 0 of the returned arrays is the top of the image; bounce limits 12 instead of 0
and the scene's own (default) material instead of the override give identical passes.

Falloffs ("truths" for the engine's two falloffs; values are accessibility, 1 = open):

* ``step``   = Cycles AO with distance δ.
* ``linear`` = mean of Cycles AO over K distances δ·(k − 0.5)/K, k = 1..K (midpoint rule for the
  uniform mean over (0, δ]) = 1 − E_hit[max(0, 1 − t/δ)] over cosine-weighted directions, i.e. one
  minus the linear-falloff obscurance. Each distance is rendered with its own seed so that the K
  renders are independent (their noise averages down as 1/√K).

Settings used for every render: CPU device, adaptive sampling off, denoising off, fixed seed
(not animated), Blackman-Harris filter of width 0.01 px, all bounce limits 0 (AO is evaluated at
the primary hit before any bounce), Fast GI off, no time limit, no sample subset/offset,
compositing and sequencer off, border off, resolution percentage 100, transparent film, lights hidden
from the render (they play no part in the AO pass), and by default a material override with a plain
Diffuse BSDF (so the AO normal is the mesh's shading normal and no alpha/transparent-shadow shader can
enter; pass ``override_materials=False`` to keep the scene's own materials), and every object's
Shadow Terminator geometry offset set to 0 (see (b)).
"""
from __future__ import annotations

import bpy
import numpy as np

# the renders themselves are the add-on's (bake --check-cycles uses them too); re-exported here
from aov_addon.blender.cycles_ao import (RECORDED, RenderResult, _ao_setup, _linear_seed,  # noqa: F401
                                         coverage, footprint, last_settings, linear_distances,
                                         linear_truth, render, render_ao)

__all__ = [
    "RenderResult",
    "render",
    "render_ao",
    "coverage",
    "footprint",
    "linear_distances",
    "linear_truth",
    "render_pair",
    "noise_rmse",
    "verify_semantics",
]


def render_pair(scene=None, *, falloff: str = "step", delta: float, samples: int,
                seeds: tuple[int, int] = (1, 2), distances: int = 16, width: int | None = None,
                height: int | None = None, camera=None, return_alpha: bool = False,
                **render_kw):
    """The same reference rendered with two seeds: returns (a, b), each (H, W) float32, or
    (a, b, alpha_a) with ``return_alpha`` (alpha of the first render of ``a``).

    ``falloff='step'``: ``render_ao`` at distance δ with ``samples`` samples;
    ``falloff='linear'``: ``linear_truth`` with ``samples`` samples per distance.
    """
    scene = scene or bpy.context.scene
    out, alphas = [], []
    for sd in seeds:
        if falloff == "step":
            ao, alpha = render_ao(scene, distance=delta, samples=samples, seed=sd, width=width,
                                  height=height, camera=camera, return_alpha=True, **render_kw)
        elif falloff == "linear":
            ao, alpha = linear_truth(scene, delta=delta, distances=distances,
                                     samples_per_distance=samples, seed=sd, width=width,
                                     height=height, camera=camera, return_alpha=True,
                                     **render_kw)
        else:
            raise ValueError(f"unknown falloff {falloff!r}")
        out.append(ao)
        alphas.append(alpha)
    return (out[0], out[1], alphas[0]) if return_alpha else (out[0], out[1])


def noise_rmse(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Per-render noise estimate RMSE(a − b)/√2 over ``mask`` (e.g. coverage > 0.5)."""
    d = np.asarray(a, np.float64) - np.asarray(b, np.float64)
    if mask is not None:
        d = d[np.asarray(mask, bool)]
    return float(np.sqrt(np.mean(d * d)) / np.sqrt(2.0)) if d.size else float("nan")


# ----------------------------------------------------------------------------- verification

def _clear_scene():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return bpy.context.scene


def _plane(name, size, z, flip=False, tilt_normals_deg=None, cuts=1):
    """Axis-aligned square at height z made of cuts×cuts quads, normal +Z (−Z when flipped);
    optional custom normals tilted about +Y by the given angle."""
    xs = np.linspace(-size / 2.0, size / 2.0, cuts + 1)
    verts = [(float(x), float(y), z) for y in xs for x in xs]
    faces = []
    for j in range(cuts):
        for i in range(cuts):
            a, b = j * (cuts + 1) + i, j * (cuts + 1) + i + 1
            c, d = b + cuts + 1, a + cuts + 1
            faces.append((a, b, c, d) if not flip else (a, d, c, b))
    me = bpy.data.meshes.new(name)
    me.from_pydata(verts, [], faces)
    me.update()
    if tilt_normals_deg is not None:
        a = np.radians(tilt_normals_deg)
        n = (float(np.sin(a)), 0.0, float(np.cos(a)) * (-1.0 if flip else 1.0))
        me.shade_smooth()
        me.normals_split_custom_set([n] * len(me.loops))
    ob = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(ob)
    return ob


def _ortho_camera(z, scale, look_up=False):
    cam = bpy.data.cameras.new("cam")
    cam.type = "ORTHO"
    cam.ortho_scale = scale
    cam.clip_start = 0.001
    cam.clip_end = 100.0
    ob = bpy.data.objects.new("cam", cam)
    ob.location = (0.0, 0.0, z)
    ob.rotation_euler = (np.pi, 0.0, 0.0) if look_up else (0.0, 0.0, 0.0)  # default looks down −Z
    bpy.context.scene.collection.objects.link(ob)
    bpy.context.scene.camera = ob
    return ob


def _mc_tilted(alpha_deg, h, D, n=4_000_000, rng=0, reject_below=False):
    """Accessibility for a cosine lobe about a normal tilted by alpha with a ceiling at h and
    nothing below (directions below the floor escape, or count as occluded with
    ``reject_below``, the pre-3.x ``dot(Ng, D) > 0`` rule)."""
    g = np.random.default_rng(rng)
    u1, u2 = g.random(n), g.random(n)
    r, phi = np.sqrt(u1), 2 * np.pi * u2
    x, y, zz = r * np.cos(phi), r * np.sin(phi), np.sqrt(1 - u1)
    a = np.radians(alpha_deg)
    # rotate local (x, y, z) so that z → (sin a, 0, cos a)
    wz = -np.sin(a) * x + np.cos(a) * zz
    occluded = wz > h / D
    if reject_below:
        occluded |= wz <= 0
    return float(1.0 - occluded.mean())


def verify_semantics(samples: int = 4096, res: int = 8, verbose: bool = True) -> dict:
    """Small experiments establishing (a)–(d). Resets Blender to factory settings (empty file)."""
    out = {}

    def ao_mean(**kw):
        r = render(bpy.context.scene, samples=samples, seed=1, width=res, height=res, **kw)
        return float(r.ao.mean()), float(r.alpha.mean()), r

    # (a) floor at z=0, ceiling at z=1 (20×20), camera just below the ceiling looking down
    _clear_scene()
    _plane("floor", 20, 0.0)
    _plane("ceiling", 20, 1.0, flip=True)
    _ortho_camera(0.9, 0.05)
    for D in (0.5, 1.5, 2.0, 3.0):
        m, _, _ = ao_mean(distance=D)
        out[f"a_D{D}"] = (m, 1.0 if D < 1 else 1.0 / D ** 2)
    # max_bounces does not matter: compare with bounces 4 via a plain render at default settings
    # (b) custom normals tilted 45° about +Y; the floor is an 8×8 grid of quads so that the pixels
    # are far from triangle edges
    _clear_scene()
    _plane("floor", 20, 0.0, tilt_normals_deg=45.0, cuts=8)
    _plane("ceiling", 20, 1.0, flip=True)
    _ortho_camera(0.9, 0.05)
    out["b_tilt45_D2 with Blender's default terminator geometry offset 0.1"] = ao_mean(
        distance=2.0, terminator_geometry_offset=None)[0]
    m, _, _ = ao_mean(distance=2.0)
    out["b_tilt45_D2 (measured, shading-N prediction, shading-N with Ng rejection, geometric-N)"] = (
        m, _mc_tilted(45.0, 1.0, 2.0), _mc_tilted(45.0, 1.0, 2.0, reject_below=True), 0.25)
    # (c) ceiling whose normal points away from the receiver (single-sided, seen from behind)
    _clear_scene()
    _plane("floor", 20, 0.0)
    _plane("ceiling", 20, 1.0, flip=False)
    _ortho_camera(0.9, 0.05)
    m, _, _ = ao_mean(distance=2.0)
    out["c_ceiling_backface_D2"] = (m, 0.25)
    # (c') receiver seen from its back face
    _clear_scene()
    _plane("floor", 20, 0.0, flip=True)
    _plane("ceiling", 20, 1.0, flip=True)
    _ortho_camera(0.9, 0.05)
    m, _, _ = ao_mean(distance=2.0)
    out["c_receiver_backface_D2"] = (m, 0.25)
    # (d) background: camera looking up from above the ceiling → nothing
    _clear_scene()
    _plane("floor", 20, 0.0)
    _ortho_camera(0.5, 0.05, look_up=True)
    m, a, _ = ao_mean(distance=2.0)
    out["d_background (ao, alpha), transparent film"] = (m, a)
    m, a, _ = ao_mean(distance=2.0, film_transparent=False)
    out["d_background (ao, alpha), opaque film"] = (m, a)
    # bounce limits and own materials do not change the pass (floor/ceiling case, D = 2)
    _clear_scene()
    _plane("floor", 20, 0.0)
    _plane("ceiling", 20, 1.0, flip=True)
    _ortho_camera(0.9, 0.05)
    out["bounces12_D2"] = ao_mean(distance=2.0, extra_settings={"cycles.max_bounces": 12,
                                                                "cycles.diffuse_bounces": 4})[0]
    out["own_materials_D2"] = ao_mean(distance=2.0, override_materials=False)[0]
    # orientation: a small plane covering only the top half of the image
    _clear_scene()
    me = bpy.data.meshes.new("half")
    me.from_pydata([(-1, 0, 0), (1, 0, 0), (1, 1, 0), (-1, 1, 0)], [], [(0, 1, 2, 3)])
    ob = bpy.data.objects.new("half", me)
    bpy.context.scene.collection.objects.link(ob)
    _ortho_camera(1.0, 1.0)  # camera up = +Y in world
    r = render(bpy.context.scene, distance=1.0, samples=4, seed=1, width=4, height=4)
    out["orientation_alpha_rows"] = r.alpha.mean(axis=1).tolist()
    out["orientation_ao_rows"] = r.ao.mean(axis=1).tolist()
    if verbose:
        for k, v in out.items():
            print(f"{k}: {v}")
    return out


if __name__ == "__main__":  # .venv/bin/python tests/cycles_reference.py
    verify_semantics()
