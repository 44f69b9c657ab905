"""Cycles' own AO bake of the vertex and texture targets, for ``bake --check-cycles`` (cycles_check
compares): ``bpy.ops.object.bake(type="AO")`` into a temporary colour attribute or image, CPU,
adaptive sampling and denoising off, every setting, selection, material and attribute it touches
put back afterwards. Semantics (binary AO up to the world's AO distance, both faces occlude, the
shading normal): tests/test_cycles_semantics.py.
"""
from __future__ import annotations

import contextlib
import time

import bpy
import numpy as np

from .cycles_ao import _ao_world, _drop_world, _linear_seed, _plain_sampling, _Settings
from .cycles_check import truth_distances

ATTRIBUTE = ".aov-cycles-check"
IMAGE = ".aov-cycles-check"


@contextlib.contextmanager
def _baking(scene, objects, samples: int, seed: int, distance: float):
    """Cycles set for an AO bake of ``objects`` (selected, the first active); all put back."""
    s = _Settings()
    created_world = None
    try:
        created_world = _ao_world(s, scene, distance)
        s.set(scene.render, "engine", "CYCLES")
        _plain_sampling(s, scene.cycles, samples, seed)
        for ob in scene.objects:
            if getattr(ob, "shadow_terminator_geometry_offset", 0.0) != 0.0:
                s.set(ob, "shadow_terminator_geometry_offset", 0.0)
        layer = bpy.context.view_layer
        selected = [ob for ob in scene.objects if ob.select_get()]
        active = layer.objects.active
        for ob in selected:
            ob.select_set(False)
        for ob in objects:
            ob.select_set(True)
        layer.objects.active = objects[0]
        try:
            yield
        finally:
            for ob in objects:
                ob.select_set(False)
            for ob in selected:
                ob.select_set(True)
            layer.objects.active = active
    finally:
        try:
            s.restore()
        finally:
            _drop_world(created_world)


def corner_to_point(values, corner_vertex, vertices: int) -> np.ndarray:
    """(v,) the mean over each vertex's corners (what a POINT attribute gets from a corner bake)."""
    total = np.bincount(corner_vertex, weights=values, minlength=vertices)
    count = np.bincount(corner_vertex, minlength=vertices)
    return np.where(count > 0, total / np.maximum(count, 1), 1.0)


def _vertex_pass(objects) -> np.ndarray:
    out = []
    for ob in objects:
        me = ob.data
        attr = me.color_attributes[ATTRIBUTE]
        rgba = np.empty(len(attr.data) * 4, dtype=np.float32)
        attr.data.foreach_get("color", rgba)
        corner_vertex = np.empty(len(me.loops), dtype=np.int32)
        me.loops.foreach_get("vertex_index", corner_vertex)
        out.append(corner_to_point(rgba.reshape(-1, 4)[:, 0].astype(np.float64), corner_vertex, len(me.vertices)))
    return np.concatenate(out)


def vertex_truth(scene, objects, settings, samples: int):
    """(a, b, seconds): Cycles' per-vertex AO of ``objects`` (their vertices in order), in two
    half bakes with other seeds."""
    distances, per = truth_distances(settings, samples)
    actives = {}
    for ob in objects:
        me = ob.data
        actives[ob.name] = me.color_attributes.active_color_name
        me.color_attributes.new(ATTRIBUTE, "FLOAT_COLOR", "CORNER")
        me.color_attributes.active_color = me.color_attributes[ATTRIBUTE]
    t0 = time.perf_counter()
    truths = []
    try:
        for seed in (1, 2):
            total = 0.0
            for i, distance in enumerate(distances):
                with _baking(scene, objects, per, _linear_seed(seed, i, len(distances)), distance):
                    bpy.ops.object.bake(type="AO", target="VERTEX_COLORS")
                total = total + _vertex_pass(objects)
            truths.append(total / len(distances))
    finally:
        for ob in objects:
            attrs = ob.data.color_attributes
            if ATTRIBUTE in attrs:
                attrs.remove(attrs[ATTRIBUTE])
            if actives[ob.name] in attrs:
                attrs.active_color = attrs[actives[ob.name]]
    return truths[0], truths[1], time.perf_counter() - t0


@contextlib.contextmanager
def _image_target(objects, size: int, uv_names):
    """A float image in a temporary material on every object, active for the bake, and their UV
    maps active; all put back."""
    image = bpy.data.images.new(IMAGE, size, size, alpha=True, float_buffer=True, is_data=True)
    image.colorspace_settings.name = "Non-Color"
    mat = bpy.data.materials.new(IMAGE)
    mat.use_nodes = True
    node = mat.node_tree.nodes.new("ShaderNodeTexImage")
    node.image = image
    mat.node_tree.nodes.active = node
    saved = []
    try:
        for ob, uv in zip(objects, uv_names):
            me = ob.data
            saved.append((ob, list(me.materials), me.uv_layers.active.name if me.uv_layers.active else None))
            me.materials.clear()
            me.materials.append(mat)
            me.uv_layers.active = me.uv_layers[uv]
        yield image
    finally:
        for ob, materials, uv in saved:
            ob.data.materials.clear()
            for m in materials:
                ob.data.materials.append(m)
            if uv is not None:
                ob.data.uv_layers.active = ob.data.uv_layers[uv]
        bpy.data.materials.remove(mat)
        bpy.data.images.remove(image)


def texture_truth(scene, objects, uv_names, size: int, settings, samples: int):
    """(a, b, covered, seconds): Cycles' AO texture (size², rows top to bottom) of ``objects``
    through their UV maps, in two half bakes; ``covered``: the texels a face covers."""
    distances, per = truth_distances(settings, samples)
    t0 = time.perf_counter()
    truths, covered = [], None
    with _image_target(objects, size, uv_names) as image:
        for seed in (1, 2):
            total = 0.0
            for i, distance in enumerate(distances):
                image.pixels.foreach_set(np.full(size * size * 4, -1.0, dtype=np.float32))
                with _baking(scene, objects, per, _linear_seed(seed, i, len(distances)), distance):
                    bpy.ops.object.bake(type="AO", target="IMAGE_TEXTURES", margin=0, use_clear=False)
                px = np.empty(size * size * 4, dtype=np.float32)
                image.pixels.foreach_get(px)
                value = px.reshape(size, size, 4)[::-1, :, 0].astype(np.float64)
                covered = value >= 0 if covered is None else covered & (value >= 0)
                total = total + value
            truths.append(total / len(distances))
    return truths[0], truths[1], covered, time.perf_counter() - t0
