"""Generate the committed Cycles references of the vertex and texture bakes (one npz per scene).

    .venv/bin/python tests/references/make_cycles_bake_refs.py [--only NAME] [--samples N]
        [--linear-samples N] [--distances K] [--out DIR] [--verify]

Scenes (``tests/bake_scenes.py``): ``boxes``, ``room`` (sample_blends) and ``bunny``
(``tests/scenes.py: load_bunny_on_floor()``), prepared exactly as the tests prepare them.

What Cycles bakes (Blender 4.5, ``bpy.ops.object.bake(type='AO')``; ``--verify`` measures it): the
cosine-weighted accessibility with binary visibility up to **the World's AO distance**
(``world.light_settings.distance``, the same setting as the AO render pass; there is no distance on
the bake operator). Floor under an infinite ceiling at h = 1, baked into vertex colours at 256
samples: D = 0.5 → 1.0000 (1), 1.5 → 0.4444 (h²/D² = 0.4444), 2 → 0.2501 (0.25), 3 → 0.1109
(0.1111). A vertex-colour bake samples each face corner at its vertex with the corner's shading
normal; we bake into a CORNER attribute and store per-vertex means of the corners (what a POINT
attribute holds). Image bakes write only texels whose centre a face covers (margin 0 here).

Settings of every bake: CPU, adaptive sampling off, denoising off, fixed seed, every object's
Shadow Terminator geometry offset 0 (AO rays start on the surface, as the engine's receivers do).
``step`` = Cycles AO at distance δ; ``linear`` = the mean over K distances δ(k − ½)/K of Cycles
AO, distance k with seed s·K + k. Two seeds (1, 2) of each, for the noise removal of
``core/metrics.error_stats``.

Output ``tests/references/cycles_bake_<scene>.npz`` (float16): ``vertex_step_a/b``,
``vertex_linear_a/b`` ((v,) per vertex, objects concatenated in ``vertex_objects`` order),
``texture_step_a/b``, ``texture_linear_a/b`` ((N, N), rows bottom to top, as Blender's images),
``texture_covered`` ((N, N) bool, texels Cycles baked) and metadata (samples, seconds, noise).
"""
from __future__ import annotations

import argparse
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

import bake_scenes  # noqa: E402

SEEDS = (1, 2)
last_settings: dict = {}     # RECORDED as the last bake read them back
K_DISTANCES = 8


RECORDED = ("device", "use_adaptive_sampling", "use_denoising", "use_animated_seed", "time_limit")


def setup_cycles(scene, samples: int, seed: int, distance: float) -> dict:
    """Set the bake's Cycles settings; returns the RECORDED ones read back from the scene."""
    scene.render.engine = "CYCLES"
    c = scene.cycles
    c.device = "CPU"
    c.samples = int(samples)
    c.use_adaptive_sampling = False
    c.use_denoising = False
    c.seed = int(seed)
    c.use_animated_seed = False
    c.time_limit = 0.0
    if scene.world is None:
        scene.world = bpy.data.worlds.new("World")
    scene.world.light_settings.distance = float(distance)
    for ob in scene.objects:
        if hasattr(ob, "shadow_terminator_geometry_offset"):
            ob.shadow_terminator_geometry_offset = 0.0
    return {k: getattr(c, k) for k in RECORDED}


def select_only(objects):
    for ob in bpy.context.scene.objects:
        ob.select_set(False)
    for ob in objects:
        ob.select_set(True)
    bpy.context.view_layer.objects.active = objects[0]


def corner_vertex(obj):
    me = obj.data
    out = np.empty(len(me.loops), dtype=np.int32)
    me.loops.foreach_get("vertex_index", out)
    return out


def bake_vertices(objects, samples, seed, distance):
    """Per-vertex values (objects concatenated): the mean over each vertex's corners of a CORNER bake."""
    scene = bpy.context.scene
    last_settings.update(setup_cycles(scene, samples, seed, distance))
    for ob in objects:
        me = ob.data
        if "CyclesAO" not in me.color_attributes:
            me.color_attributes.new("CyclesAO", "FLOAT_COLOR", "CORNER")
        me.color_attributes.active_color = me.color_attributes["CyclesAO"]
    select_only(objects)
    t0 = time.perf_counter()
    bpy.ops.object.bake(type="AO", target="VERTEX_COLORS")
    seconds = time.perf_counter() - t0
    values = []
    for ob in objects:
        attr = ob.data.color_attributes["CyclesAO"]
        rgba = np.empty(len(attr.data) * 4, dtype=np.float32)
        attr.data.foreach_get("color", rgba)
        values.append(bake_scenes.corner_to_point(rgba.reshape(-1, 4)[:, 0].astype(np.float64),
                                                  corner_vertex(ob), len(ob.data.vertices)))
    return np.concatenate(values), seconds


def texture_target(obj, size):
    """A float image node, active in the object's (new) material, for an image bake."""
    image = bpy.data.images.get("CyclesAO_tex")
    if image is None:
        image = bpy.data.images.new("CyclesAO_tex", size, size, alpha=True, float_buffer=True, is_data=True)
        image.colorspace_settings.name = "Non-Color"
    mat = bpy.data.materials.get("CyclesAO_mat")
    if mat is None:
        mat = bpy.data.materials.new("CyclesAO_mat")
        mat.use_nodes = True
        node = mat.node_tree.nodes.new("ShaderNodeTexImage")
        node.image = image
        mat.node_tree.nodes.active = node
    obj.data.materials.clear()
    obj.data.materials.append(mat)
    return image


def bake_texture(obj, size, samples, seed, distance):
    """(N, N) values (rows bottom to top) and the texels baked; unbaked texels keep −1."""
    scene = bpy.context.scene
    last_settings.update(setup_cycles(scene, samples, seed, distance))
    image = texture_target(obj, size)
    image.pixels.foreach_set(np.full(size * size * 4, -1.0, dtype=np.float32))
    select_only([obj])
    t0 = time.perf_counter()
    bpy.ops.object.bake(type="AO", target="IMAGE_TEXTURES", margin=0, use_clear=False)
    seconds = time.perf_counter() - t0
    px = np.empty(size * size * 4, dtype=np.float32)
    image.pixels.foreach_get(px)
    r = px.reshape(size, size, 4)[:, :, 0]
    return r.astype(np.float64), r >= 0.0, seconds


def linear_mean(bake, delta, K, seed, **kw):
    total, seconds, covered = None, 0.0, None
    for k in range(K):
        d = delta * (k + 0.5) / K
        out = bake(distance=d, seed=seed * K + k, **kw)
        values, t = out[0], out[-1]
        if len(out) == 3:
            covered = out[1] if covered is None else covered & out[1]
        total = values if total is None else total + values
        seconds += t
    return total / K, covered, seconds


def noise(a, b, mask=None):
    d = a - b if mask is None else (a - b)[mask]
    return float(np.sqrt(np.mean(d * d) / 2.0))


def make(name, samples, linear_samples, K, out_dir):
    info = bake_scenes.prepare(name)
    scene = bpy.context.scene
    objects = [bpy.data.objects[n] for n in info.vertex_objects]
    tex_obj = bpy.data.objects[info.texture_object]
    data, meta = {}, {"scene": name, "delta": info.delta, "vertex_objects": info.vertex_objects,
                      "vertex_counts": [len(o.data.vertices) for o in objects],
                      "texture_object": info.texture_object, "uv": info.uv, "size": info.size,
                      "samples_step": samples, "samples_linear_per_distance": linear_samples,
                      "distances": K, "seeds": list(SEEDS), "blender": bpy.app.version_string,
                      "seconds": {}, "cycles_settings": last_settings}
    for s, seed in zip("ab", SEEDS):
        v, t = bake_vertices(objects, samples, seed, info.delta)
        data[f"vertex_step_{s}"] = v
        meta["seconds"][f"vertex_step_{s}"] = t
        v, _, t = linear_mean(lambda distance, seed: bake_vertices(objects, linear_samples, seed, distance),
                              info.delta, K, seed)
        data[f"vertex_linear_{s}"] = v
        meta["seconds"][f"vertex_linear_{s}"] = t
        print(f"{name}: vertex bakes, seed {seed}: {meta['seconds']}", flush=True)
    covered = None
    for s, seed in zip("ab", SEEDS):
        img, cov, t = bake_texture(tex_obj, info.size, samples, seed, info.delta)
        data[f"texture_step_{s}"] = img
        covered = cov if covered is None else covered & cov
        meta["seconds"][f"texture_step_{s}"] = t
        img, cov, t = linear_mean(lambda distance, seed: bake_texture(tex_obj, info.size, linear_samples,
                                                                      seed, distance),
                                  info.delta, K, seed)
        data[f"texture_linear_{s}"] = img
        covered &= cov
        meta["seconds"][f"texture_linear_{s}"] = t
        print(f"{name}: texture bakes, seed {seed}: {meta['seconds']}", flush=True)
    meta["noise_rmse"] = {
        "vertex_step": noise(data["vertex_step_a"], data["vertex_step_b"]),
        "vertex_linear": noise(data["vertex_linear_a"], data["vertex_linear_b"]),
        "texture_step": noise(data["texture_step_a"], data["texture_step_b"], covered),
        "texture_linear": noise(data["texture_linear_a"], data["texture_linear_b"], covered),
    }
    arrays = {k: np.asarray(v, dtype=np.float16) for k, v in data.items()}
    arrays["texture_covered"] = covered
    path = os.path.join(out_dir, f"cycles_bake_{name}.npz")
    np.savez_compressed(path, meta=json.dumps(meta), **arrays)
    print(json.dumps(meta, indent=1), flush=True)
    return path


def _grid(name, z, flip=False, tilt_normals_deg=None, cuts=4, half=2.0):
    """A square of cuts×cuts quads at height z (normal +Z, −Z when flipped), optionally smooth with
    custom normals tilted about +Y."""
    xs = np.linspace(-half, half, cuts + 1)
    n = cuts + 1
    faces = [(j * n + i, j * n + i + 1, (j + 1) * n + i + 1, (j + 1) * n + i) for j in range(cuts) for i in range(cuts)]
    me = bpy.data.meshes.new(name)
    me.from_pydata([(float(x), float(y), z) for y in xs for x in xs], [],
                   [f[::-1] for f in faces] if flip else faces)
    me.update()
    if tilt_normals_deg is not None:
        a = np.radians(tilt_normals_deg)
        me.shade_smooth()
        me.normals_split_custom_set([(float(np.sin(a)), 0.0, float(np.cos(a)))] * len(me.loops))
    ob = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(ob)
    return ob


def semantics(samples=256):
    """What Cycles' AO bake computes, on a floor (vertices within 1.5 of the centre) under a 40×40
    ceiling at h = 1: {case: (measured, prediction)}. Binary cosine-weighted visibility up to the
    World's AO distance D (h²/D²); a ceiling seen from its back occludes as from its front; the
    hemisphere follows the corner's shading (custom) normal."""
    from cycles_reference import _mc_tilted
    out = {}

    def inner_mean(floor, distance):
        values, _ = bake_vertices([floor], samples, 1, distance)
        co = np.array([v.co[:] for v in floor.data.vertices])
        inner = (np.abs(co[:, 0]) < 1.5) & (np.abs(co[:, 1]) < 1.5)
        return float(values[inner].mean())

    for flip_ceiling, tilt in ((True, None), (False, None), (True, 45.0)):
        bpy.ops.wm.read_factory_settings(use_empty=True)
        floor = _grid("floor", 0.0, tilt_normals_deg=tilt)
        _grid("ceiling", 1.0, flip=flip_ceiling, cuts=1, half=20.0)
        if tilt is not None:
            out["shading_normal_D2"] = (inner_mean(floor, 2.0), _mc_tilted(tilt, 1.0, 2.0))
        elif flip_ceiling:
            for d in (0.5, 1.5, 2.0, 3.0):
                out[f"binary_D{d}"] = (inner_mean(floor, d), min(1.0, 1.0 / d ** 2))
        else:
            out["ceiling_back_face_D2"] = (inner_mean(floor, 2.0), 0.25)
    return out


def verify(samples=256):
    for case, (measured, predicted) in semantics(samples).items():
        print(f"{case}: {measured:.4f} (prediction {predicted:.4f})")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", help="one scene of " + ", ".join(bake_scenes.SCENES))
    parser.add_argument("--samples", type=int, default=1024, help="samples of each step bake")
    parser.add_argument("--linear-samples", type=int, default=256, help="samples per distance (linear)")
    parser.add_argument("--distances", type=int, default=K_DISTANCES, help="K, distances of linear")
    parser.add_argument("--out", default=HERE)
    parser.add_argument("--verify", action="store_true", help="only measure the bake's AO distance")
    args = parser.parse_args(argv)
    if args.verify:
        verify()
        return
    for name in ([args.only] if args.only else bake_scenes.SCENES):
        make(name, args.samples, args.linear_samples, args.distances, args.out)


if __name__ == "__main__":
    main()
