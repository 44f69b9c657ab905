"""Cycles' ambient-occlusion pass as a numpy reference (imports bpy; a test library).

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

import contextlib
import glob
import os
import tempfile
import time
from dataclasses import dataclass, field

import bpy
import numpy as np
import OpenImageIO as oiio

__all__ = [
    "RenderResult",
    "render",
    "render_ao",
    "coverage",
    "linear_distances",
    "linear_truth",
    "render_pair",
    "noise_rmse",
    "verify_semantics",
]


# ----------------------------------------------------------------------------- settings handling

class _Settings:
    """Remembers attribute values before changing them; ``restore`` puts them back in reverse."""

    def __init__(self):
        self._saved: list[tuple[object, str, object]] = []
        self._finally: list = []

    def set_group(self, owner, values: dict) -> None:
        """Set several attributes in the given order and restore them in the same order at the
        very end (for dependent enums such as file_format → color_depth)."""
        old = {attr: getattr(owner, attr) for attr in values}
        for attr, value in values.items():
            setattr(owner, attr, value)

        def undo():
            for attr, value in old.items():
                setattr(owner, attr, value)
        self._finally.append(undo)

    def set(self, owner, attr: str, value) -> None:
        self._saved.append((owner, attr, getattr(owner, attr)))
        setattr(owner, attr, value)

    def restore(self) -> None:
        errors = []
        for owner, attr, value in reversed(self._saved):
            try:
                setattr(owner, attr, value)
            except Exception as exc:  # keep restoring the rest
                errors.append(f"{attr}: {exc}")
        self._saved.clear()
        for undo in self._finally:
            try:
                undo()
            except Exception as exc:
                errors.append(str(exc))
        self._finally.clear()
        if errors:
            raise RuntimeError("could not restore: " + "; ".join(errors))


def _view_layer(scene) -> "bpy.types.ViewLayer":
    ctx_layer = getattr(bpy.context, "view_layer", None)
    if ctx_layer is not None and bpy.context.scene == scene:
        return ctx_layer
    return scene.view_layers[0]


# Cycles settings read back from the scene during the last render (the references record them)
RECORDED = ("device", "samples", "use_adaptive_sampling", "use_denoising", "seed", "use_animated_seed",
            "time_limit", "use_sample_subset", "sample_offset", "filter_width", "pixel_filter_type")
last_settings: dict = {}


@contextlib.contextmanager
def _ao_setup(scene, *, distance, samples, seed, width, height, camera, override_materials,
              filepath, film_transparent=True, extra_settings=None,
              terminator_geometry_offset=0.0):
    s = _Settings()
    created_world = None
    override_mat = None
    try:
        if scene.world is None:
            created_world = bpy.data.worlds.new("cycles_reference_world")
            s.set(scene, "world", created_world)
        world = scene.world
        s.set(world.light_settings, "distance", float(distance))

        if camera is not None:
            s.set(scene, "camera", camera)
        if scene.camera is None:
            raise ValueError(f"scene {scene.name!r} has no camera")

        r = scene.render
        s.set(r, "engine", "CYCLES")
        if width is not None:
            s.set(r, "resolution_x", int(width))
        if height is not None:
            s.set(r, "resolution_y", int(height))
        s.set(r, "resolution_percentage", 100)
        s.set(r, "use_border", False)
        s.set(r, "use_compositing", False)
        s.set(r, "use_sequencer", False)
        s.set(r, "use_motion_blur", False)
        s.set(r, "film_transparent", bool(film_transparent))
        s.set(r, "use_single_layer", True)
        s.set(r, "use_file_extension", True)
        s.set(r, "use_persistent_data", False)
        s.set(r, "filepath", filepath)

        im = r.image_settings
        s.set_group(im, {"file_format": "OPEN_EXR_MULTILAYER", "color_depth": "32",
                         "exr_codec": "ZIP"})

        c = scene.cycles
        s.set(c, "device", "CPU")
        s.set(c, "samples", int(samples))
        s.set(c, "use_adaptive_sampling", False)
        s.set(c, "use_denoising", False)
        s.set(c, "seed", int(seed))
        s.set(c, "use_animated_seed", False)
        s.set(c, "time_limit", 0.0)
        s.set(c, "use_sample_subset", False)
        s.set(c, "sample_offset", 0)
        s.set(c, "filter_width", 0.01)
        s.set(c, "pixel_filter_type", "BLACKMAN_HARRIS")
        s.set(c, "use_layer_samples", "IGNORE")
        for attr in ("max_bounces", "diffuse_bounces", "glossy_bounces", "transmission_bounces",
                     "volume_bounces", "transparent_max_bounces"):
            s.set(c, attr, 0)
        s.set(c, "caustics_reflective", False)
        s.set(c, "caustics_refractive", False)
        s.set(c, "use_fast_gi", False)

        last_settings.clear()
        last_settings.update({k: getattr(c, k) for k in RECORDED})
        layer = _view_layer(scene)
        s.set(layer, "use", True)
        s.set(layer, "use_pass_ambient_occlusion", True)
        if override_materials:
            override_mat = bpy.data.materials.new("cycles_reference_diffuse")
            override_mat.use_nodes = True  # default node tree: Principled BSDF → replace by Diffuse
            nt = override_mat.node_tree
            for n in list(nt.nodes):
                nt.nodes.remove(n)
            diff = nt.nodes.new("ShaderNodeBsdfDiffuse")
            out = nt.nodes.new("ShaderNodeOutputMaterial")
            nt.links.new(diff.outputs["BSDF"], out.inputs["Surface"])
            s.set(layer, "material_override", override_mat)

        for ob in scene.objects:
            if ob.type == "LIGHT" and not ob.hide_render:
                s.set(ob, "hide_render", True)

        if terminator_geometry_offset is not None:
            for ob in scene.objects:
                if (hasattr(ob, "shadow_terminator_geometry_offset")
                        and ob.shadow_terminator_geometry_offset != terminator_geometry_offset):
                    s.set(ob, "shadow_terminator_geometry_offset", float(terminator_geometry_offset))

        for path, value in (extra_settings or {}).items():  # e.g. {"cycles.max_bounces": 4}
            owner_path, attr = path.rsplit(".", 1)
            owner = scene
            for part in owner_path.split("."):
                owner = getattr(owner, part)
            s.set(owner, attr, value)

        yield layer
    finally:
        try:
            s.restore()
        finally:
            if override_mat is not None:
                bpy.data.materials.remove(override_mat)
            if created_world is not None:
                bpy.data.worlds.remove(created_world)


# ----------------------------------------------------------------------------- EXR reading

def _read_multilayer_exr(path: str) -> dict[str, np.ndarray]:
    """All channels of every subimage, name → (H, W) float32, rows top-to-bottom."""
    inp = oiio.ImageInput.open(path)
    if inp is None:
        raise RuntimeError(f"OpenImageIO cannot open {path}: {oiio.geterror()}")
    channels: dict[str, np.ndarray] = {}
    try:
        sub = 0
        while inp.seek_subimage(sub, 0):
            spec = inp.spec()
            px = inp.read_image(0, 0, 0, spec.nchannels, "float")
            if px is None:
                raise RuntimeError(f"cannot read {path}: {inp.geterror()}")
            px = np.asarray(px, dtype=np.float32).reshape(spec.height, spec.width, spec.nchannels)
            for i, name in enumerate(spec.channelnames):
                channels[name] = px[:, :, i].copy()
            sub += 1
    finally:
        inp.close()
    return channels


def _find_channel(channels: dict[str, np.ndarray], layer_name: str, pass_name: str,
                  comp: str) -> np.ndarray:
    for key in (f"{layer_name}.{pass_name}.{comp}", f"{pass_name}.{comp}"):
        if key in channels:
            return channels[key]
    cands = [k for k in channels if k.endswith(f".{pass_name}.{comp}")]
    if len(cands) == 1:
        return channels[cands[0]]
    raise KeyError(f"no {pass_name}.{comp} channel for layer {layer_name!r}; have {sorted(channels)}")


# ----------------------------------------------------------------------------- rendering

@dataclass
class RenderResult:
    ao: np.ndarray          # (H, W) float32, Cycles AO pass (R channel), rows top-to-bottom
    alpha: np.ndarray       # (H, W) float32, Combined alpha with transparent film (coverage)
    seconds: float          # wall time of the render call
    channels: list = field(default_factory=list)  # EXR channel names found


def render(scene=None, *, distance: float, samples: int, seed: int, width: int | None = None,
           height: int | None = None, camera=None, override_materials: bool = True,
           film_transparent: bool = True, extra_settings: dict | None = None,
           terminator_geometry_offset: float | None = 0.0) -> RenderResult:
    """One Cycles render; returns the AO pass and the coverage alpha of that same render.

    ``extra_settings`` maps dotted paths relative to the scene (``"cycles.max_bounces"``) to
    values applied after the standard ones (and restored like them); for experiments.
    ``terminator_geometry_offset``: every object's Shadow Terminator geometry offset for the render
    (default 0: AO rays start on the surface itself; None keeps the scene's, Blender's default
    being 0.1, which lifts the origin of grazing rays on smooth-shaded meshes)."""
    scene = scene or bpy.context.scene
    if distance <= 0:
        raise ValueError("distance must be > 0")
    with tempfile.TemporaryDirectory(prefix="cycles_ref_") as tmp:
        with _ao_setup(scene, distance=distance, samples=samples, seed=seed, width=width,
                       height=height, camera=camera,
                       override_materials=override_materials,
                       filepath=os.path.join(tmp, "ao_"), film_transparent=film_transparent,
                       extra_settings=extra_settings,
                       terminator_geometry_offset=terminator_geometry_offset) as layer:
            t0 = time.perf_counter()
            bpy.ops.render.render(write_still=True, scene=scene.name, layer=layer.name)
            seconds = time.perf_counter() - t0
            layer_name = layer.name
        files = glob.glob(os.path.join(tmp, "*.exr"))
        if len(files) != 1:
            raise RuntimeError(f"expected one EXR in {tmp}, found {files}")
        ch = _read_multilayer_exr(files[0])
    ao = _find_channel(ch, layer_name, "AO", "R")
    alpha = _find_channel(ch, layer_name, "Combined", "A")
    return RenderResult(ao=ao.astype(np.float32), alpha=alpha.astype(np.float32),
                        seconds=seconds, channels=sorted(ch))


def render_ao(scene=None, *, distance: float, samples: int, seed: int, width: int | None = None,
              height: int | None = None, camera=None, return_alpha: bool = False, **render_kw):
    """Cycles' AO pass, (H, W) float32, rows top-to-bottom as the image is viewed; with
    ``return_alpha`` also the coverage alpha of the same render: (ao, alpha).

    ``render_kw``: the further options of ``render`` (override_materials,
    terminator_geometry_offset, ...)."""
    scene = scene or bpy.context.scene
    res = render(scene, distance=distance, samples=samples, seed=seed, width=width,
                 height=height, camera=camera, **render_kw)
    return (res.ao, res.alpha) if return_alpha else res.ao


def coverage(scene=None, *, distance: float = 1.0, samples: int = 4, seed: int = 0,
             width: int | None = None, height: int | None = None, camera=None,
             **render_kw) -> np.ndarray:
    """Alpha (1 where geometry covers the pixel centre), (H, W) float32, from a transparent-film
    render with the same settings as ``render_ao`` (``render_ao(..., return_alpha=True)`` gives it
    from the AO render itself). With the 0.01 px filter it is 0 or 1 except on pixels whose centre
    lies within ~0.005 px of a silhouette, where it is the fraction of samples that hit; there
    the AO pass is likewise the sum over the hitting samples divided by all samples."""
    scene = scene or bpy.context.scene
    return render(scene, distance=distance, samples=samples, seed=seed, width=width,
                  height=height, camera=camera, **render_kw).alpha


def linear_distances(delta: float, K: int) -> np.ndarray:
    """The K midpoints δ·(k − 0.5)/K, k = 1..K."""
    k = np.arange(1, K + 1, dtype=np.float64)
    return float(delta) * (k - 0.5) / K


def _linear_seed(seed: int, k: int, K: int) -> int:
    # disjoint seed blocks per base seed: seed s uses s*K + 0 .. s*K + K-1
    return int(seed) * int(K) + int(k)


def linear_truth(scene=None, *, delta: float, distances: int = 16, samples_per_distance: int,
                 seed: int, width: int | None = None, height: int | None = None, camera=None,
                 return_alpha: bool = False, **render_kw):
    """Linear-falloff truth: mean of Cycles AO over K = ``distances`` midpoint distances in (0, δ].

    Distance k (0-based) is rendered with seed ``seed*K + k``. Returns (H, W) float32, or
    (linear, alpha) with ``return_alpha``.
    """
    scene = scene or bpy.context.scene
    K = int(distances)
    acc = None
    alpha = None
    for k, d in enumerate(linear_distances(delta, K)):
        res = render(scene, distance=float(d), samples=samples_per_distance,
                     seed=_linear_seed(seed, k, K), width=width, height=height,
                     camera=camera, **render_kw)
        acc = res.ao.astype(np.float64) if acc is None else acc + res.ao
        alpha = res.alpha if alpha is None else alpha
    out = (acc / K).astype(np.float32)
    return (out, alpha) if return_alpha else out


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
