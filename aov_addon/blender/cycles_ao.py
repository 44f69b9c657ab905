"""Cycles' ambient-occlusion pass as numbers: the reference every AOV result is checked against
(``bake --check-cycles``, the panel's *Check against Cycles*, and the tests' committed references).

Everything renders with real Cycles (CPU device) and reads the AO pass back from a multilayer
OpenEXR written to a temporary folder; every scene setting touched for a render is restored
afterwards (also when the render fails). ``step`` = the AO pass at distance δ; ``linear`` = the
mean of the pass over K distances δ(k − ½)/K (``linear_truth``). The settings, and the verified
semantics of the pass, are in tests/cycles_reference.py's docstring (the tests' copy of this
module's behaviour, measured).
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

TRANSPARENT_BOUNCES = 64   # alpha-masked layers an AO ray passes through (scene materials kept)


def _view_layer(scene) -> "bpy.types.ViewLayer":
    ctx_layer = getattr(bpy.context, "view_layer", None)
    if ctx_layer is not None and bpy.context.scene == scene:
        return ctx_layer
    return scene.view_layers[0]


# Cycles settings read back from the scene during the last render (the references record them)
RECORDED = ("device", "samples", "use_adaptive_sampling", "use_denoising", "seed", "use_animated_seed",
            "time_limit", "use_sample_subset", "sample_offset", "filter_width", "pixel_filter_type")
last_settings: dict = {}


def _ao_world(s: _Settings, scene, distance: float):
    """The world's AO distance set to ``distance`` (a temporary world where the scene has none,
    returned for ``_drop_world``)."""
    created = None
    if scene.world is None:
        created = bpy.data.worlds.new(".aov-cycles-ao")
        s.set(scene, "world", created)
    s.set(scene.world.light_settings, "distance", float(distance))
    return created


def _drop_world(created) -> None:
    if created is not None:
        bpy.data.worlds.remove(created)


def _plain_sampling(s: _Settings, c, samples: int, seed: int) -> None:
    """CPU, ``samples`` a pixel with a fixed ``seed``: no adaptive sampling, denoising, time limit
    or sample subset (the last is Blender 4.4+; 4.3 always uses every sample)."""
    for attr, value in (("device", "CPU"), ("samples", int(samples)), ("use_adaptive_sampling", False),
                        ("use_denoising", False), ("seed", int(seed)), ("use_animated_seed", False),
                        ("time_limit", 0.0)):
        s.set(c, attr, value)
    if hasattr(c, "use_sample_subset"):
        s.set(c, "use_sample_subset", False)
        s.set(c, "sample_offset", 0)


@contextlib.contextmanager
def _ao_setup(scene, *, distance, samples, seed, width, height, camera, override_materials,
              filepath, film_transparent=True, extra_settings=None,
              terminator_geometry_offset=0.0, normals=False):
    s = _Settings()
    created_world = None
    override_mat = None
    try:
        created_world = _ao_world(s, scene, distance)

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
        # Blender 5 picks the multilayer EXR through the media type first; 4.x has no media type
        media = {"media_type": "MULTI_LAYER_IMAGE"} if hasattr(im, "media_type") else {}
        s.set_group(im, {**media, "file_format": "OPEN_EXR_MULTILAYER", "color_depth": "32",
                         "exr_codec": "ZIP"})

        c = scene.cycles
        _plain_sampling(s, c, samples, seed)
        s.set(c, "filter_width", 0.01)
        s.set(c, "pixel_filter_type", "BLACKMAN_HARRIS")
        s.set(c, "use_layer_samples", "IGNORE")
        for attr in ("max_bounces", "diffuse_bounces", "glossy_bounces", "transmission_bounces",
                     "volume_bounces", "transparent_max_bounces"):
            s.set(c, attr, 0)
        if not override_materials:
            # the AO rays pass through a material's alpha only within the transparent bounce
            # limit: at 0 every transparent surface blocks them (tests/test_alpha_cycles.py)
            s.set(c, "transparent_max_bounces", TRANSPARENT_BOUNCES)
        s.set(c, "caustics_reflective", False)
        s.set(c, "caustics_refractive", False)
        s.set(c, "use_fast_gi", False)

        last_settings.clear()
        last_settings.update({k: getattr(c, k, None) for k in RECORDED})
        layer = _view_layer(scene)
        s.set(layer, "use", True)
        s.set(layer, "use_pass_ambient_occlusion", True)
        if normals:
            s.set(layer, "use_pass_normal", True)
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
            _drop_world(created_world)


# ----------------------------------------------------------------------------- EXR reading

def _read_multilayer_exr(path: str) -> dict[str, np.ndarray]:
    """All channels of every subimage, name → (H, W) float32, rows top-to-bottom."""
    from .images import openimageio_available
    if not openimageio_available():
        raise RuntimeError("reading Cycles' AO pass needs OpenImageIO, which this Blender does not bundle")
    import OpenImageIO as oiio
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
    normal: np.ndarray | None = None  # (H, W, 3) float32 the Normal pass (world space), if asked for


def render(scene=None, *, distance: float, samples: int, seed: int, width: int | None = None,
           height: int | None = None, camera=None, override_materials: bool = True,
           film_transparent: bool = True, extra_settings: dict | None = None,
           terminator_geometry_offset: float | None = 0.0, normals: bool = False) -> RenderResult:
    """One Cycles render; returns the AO pass and the coverage alpha of that same render.

    ``extra_settings`` maps dotted paths relative to the scene (``"cycles.max_bounces"``) to
    values applied after the standard ones (and restored like them); for experiments.
    ``terminator_geometry_offset``: every object's Shadow Terminator geometry offset for the render
    (default 0: AO rays start on the surface itself; None keeps the scene's, Blender's default
    being 0.1, which lifts the origin of grazing rays on smooth-shaded meshes); ``normals``: also
    the Normal pass (the shading normal Cycles shades and aims the AO rays with)."""
    scene = scene or bpy.context.scene
    if distance <= 0:
        raise ValueError("distance must be > 0")
    with tempfile.TemporaryDirectory(prefix="cycles_ref_") as tmp:
        with _ao_setup(scene, distance=distance, samples=samples, seed=seed, width=width,
                       height=height, camera=camera,
                       override_materials=override_materials,
                       filepath=os.path.join(tmp, "ao_"), film_transparent=film_transparent,
                       extra_settings=extra_settings,
                       terminator_geometry_offset=terminator_geometry_offset, normals=normals) as layer:
            t0 = time.perf_counter()
            bpy.ops.render.render(write_still=True, scene=scene.name, layer=layer.name)
            seconds = time.perf_counter() - t0
            layer_name = layer.name
        files = glob.glob(os.path.join(tmp, "*.exr"))
        if len(files) != 1:
            raise RuntimeError(f"expected one EXR in {tmp}, found {files}")
        ch = _read_multilayer_exr(files[0])
    try:
        ao = _find_channel(ch, layer_name, "AO", "R")
    except KeyError:  # Blender 5 names the pass in full
        ao = _find_channel(ch, layer_name, "Ambient Occlusion", "R")
    alpha = _find_channel(ch, layer_name, "Combined", "A")
    normal = None if not normals else np.stack(
        [_find_channel(ch, layer_name, "Normal", axis) for axis in "XYZ"], axis=-1).astype(np.float32)
    return RenderResult(ao=ao.astype(np.float32), alpha=alpha.astype(np.float32),
                        seconds=seconds, channels=sorted(ch), normal=normal)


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


FOOTPRINT_SAMPLES = 16


def footprint(scene=None, *, distance: float, width: int | None = None, height: int | None = None,
              camera=None, samples: int = FOOTPRINT_SAMPLES, **render_kw) -> np.ndarray:
    """(H, W) float32 ``metrics.footprint_degrees`` of the view: Cycles' Normal pass of one sample a
    pixel against one of ``samples``, with the references' filter (every sample within 0.005 px of
    the centre). Where it exceeds TOL.cycles_footprint_degrees the samples straddle an edge where
    the normal jumps and the AO pass mixes two surfaces (``metrics.compared_pixels``)."""
    from ..core.metrics import footprint_degrees
    one, many = (render(scene, distance=distance, samples=n, seed=1, width=width, height=height,
                        camera=camera, normals=True, **render_kw).normal for n in (1, samples))
    return footprint_degrees(one, many)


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
