"""Vertex-colour bakes into Blender meshes: read the receivers, hand the gather to a worker, write.

Thin: the work is ``core.bake_targets.vertex_bake_steps``. ``prepare_vertex_bake`` (main thread)
reads and checks everything and returns a ``core.prepared.PreparedBake``: its ``make_steps(ctx)``
never touches bpy (it runs on the bake's own thread and GL context), its ``apply(result)`` (main
thread) is the only part that changes Blender data, so a cancelled or failed bake leaves every
mesh as it was.

Writing (``write_attributes``): per mesh a new colour attribute (``FLOAT_COLOR`` or
``BYTE_COLOR``, domain ``POINT`` or ``CORNER``) under a temporary name, filled with
R = G = B = accessibility, A = 1 (linear values: a byte attribute stores them sRGB-encoded, as
Blender stores colours, and the Color Attribute node reads the linear value back), then renamed
once every mesh's attribute is complete. An existing attribute of that name is an error unless
``overwrite`` is set; it is removed only at that point. The new attribute becomes the mesh's
active colour attribute.

Modifiers: deforming modifiers (armature, shape keys, displace…) count: the values are baked at
the deformed positions onto the original vertices. Modifiers that change the topology (subdivision,
mirror, boolean…) leave no vertex-to-vertex mapping, and the bake refuses with a message that
names them (never a silent wrong result); a texture bake handles them.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..core.bake_targets import AREA_SAMPLES, DOMAINS, VERTEX_MODES, tangent_space, vertex_bake_steps
from ..core.gather import GatherRenderer, limits_for_memory
from ..core.gather_plan import Occluders
from ..core.grading import grade
from ..core.grading import report as grading_report
from ..core.options import VertexTarget
from ..core.prepared import PreparedBake
from ..core.raymask import bent_normals, json_report
from ..core.settings import BakeSettings
from .bent_outputs import check_bent
from .extract import extract_soup
from .texture_bake import uv_map_name
from .receivers import TargetError, find_objects, link_to_soup, read_receiver, topology_matches, topology_message

COLOR_TYPES = ("FLOAT_COLOR", "BYTE_COLOR")
_TEMP_SUFFIX = ".aov-baking"
_RESERVED = ("position", "sharp_face", "material_index", "normal")


def check_target(objects, attribute: str, domain: str, color_type: str, overwrite: bool):
    """Every error a vertex bake would hit when writing, before any work."""
    if not attribute or not isinstance(attribute, str) or not attribute.strip():
        raise TargetError("the colour attribute needs a name")
    if attribute.startswith(".") or attribute in _RESERVED:
        raise TargetError(f"{attribute!r} is a name Blender uses itself; choose another attribute name")
    if domain not in DOMAINS:
        raise TargetError(f"domain must be one of {', '.join(DOMAINS)}, got {domain!r}")
    if color_type not in COLOR_TYPES:
        raise TargetError(f"colour type must be one of {', '.join(COLOR_TYPES)}, got {color_type!r}")
    meshes = {}
    for obj in objects:
        me = obj.data
        if obj.library is not None or me.library is not None:
            raise TargetError(f"object {obj.name!r} or its mesh is linked from a library; make it local first")
        if me.as_pointer() in meshes:
            raise TargetError(f"objects {meshes[me.as_pointer()]!r} and {obj.name!r} share the mesh "
                              f"{me.name!r}, which can hold only one bake; make them single user "
                              "(Object > Relations > Make Single User)")
        meshes[me.as_pointer()] = obj.name
        existing = me.attributes.get(attribute)
        if existing is not None and not overwrite:
            raise TargetError(f"mesh {me.name!r} of {obj.name!r} already has an attribute "
                              f"{attribute!r}; choose another name or allow overwriting it")
        if me.uv_layers.get(attribute) is not None:
            raise TargetError(f"{attribute!r} is a UV map of {obj.name!r}; choose another attribute name")


def write_attributes(objects, results, attribute: str, domain: str, color_type: str,
                     overwrite: bool) -> None:
    """Write every result (``VertexBakeResult``s in the order of ``objects``), all or nothing."""
    check_target(objects, attribute, domain, color_type, overwrite)
    made = []
    try:
        for obj, res in zip(objects, results):
            me = obj.data
            values = res.values(domain)
            expected = len(me.vertices) if domain == "POINT" else len(me.loops)
            if len(values) != expected:
                raise TargetError(f"{obj.name!r} changed while baking ({expected} {domain.lower()}s, "
                                  f"the bake has {len(values)}); bake again")
            temp = attribute + _TEMP_SUFFIX
            while me.attributes.get(temp) is not None:
                temp += "_"
            attr = me.color_attributes.new(temp, color_type, domain)
            made.append((me, temp))
            rgba = np.ones((len(values), 4), dtype=np.float32)
            if np.ndim(values) == 2:   # vectors (bent normals): xyz in RGB
                rgba[:, :3] = np.nan_to_num(values, nan=0.0).clip(-1.0, 1.0)
            else:
                rgba[:, :3] = np.nan_to_num(values, nan=1.0).clip(0.0, 1.0)[:, None]
            attr.data.foreach_set("color", rgba.ravel())
    except BaseException:
        for me, temp in made:
            a = me.attributes.get(temp)
            if a is not None:
                me.attributes.remove(a)
        raise
    for me, temp in made:
        old = me.attributes.get(attribute)
        if old is not None:
            me.attributes.remove(old)
        me.attributes[temp].name = attribute
        me.color_attributes.active_color = me.color_attributes[attribute]
        me.update()


def corner_tangent_space(vectors: np.ndarray, mesh) -> np.ndarray:
    """(l, 3) float32 unit world vectors per corner in each corner's tangent frame (its MikkTSpace
    tangent, ``core.bake_targets.tangent_space``)."""
    t = np.asarray(mesh.corner_tangents, dtype=np.float64)
    out = tangent_space(vectors, mesh.corner_normals.astype(np.float64), t[:, :3], t[:, 3])
    return bent_normals(out, out)


def read_vertex_receivers(depsgraph, objects, tangent_uv: str | None = None):
    """ReceiverMeshes of ``objects`` whose topology maps back to the original mesh; with
    ``tangent_uv`` (a UV map name, "": each one's active render UV map) their corner tangents."""
    meshes = []
    for obj in objects:
        if tangent_uv is None:
            receiver, arrays = read_receiver(obj, depsgraph)
        else:
            receiver, arrays = read_receiver(obj, depsgraph, uv_name=uv_map_name(obj, tangent_uv), tangents=True)
        if not topology_matches(obj, arrays):
            raise TargetError(topology_message(obj, arrays))
        meshes.append(receiver)
    return meshes


def prepare_vertex_bake(depsgraph, target: VertexTarget, settings: BakeSettings,
                        memory_limit: int | None = None, soup=None) -> PreparedBake:
    """A ``PreparedBake`` of ``target.objects`` (mesh objects or names) into a colour attribute.

    ``make_steps(ctx)`` returns the generator of ``core.bake_targets.vertex_bake_steps``;
    ``apply(result)`` writes the attributes and returns the stats (``where``, ``receivers``…).
    ``soup``: the occluders' TriangleSoup if the caller extracted it already.
    """
    objects = list(target.objects)
    if objects and isinstance(objects[0], str):
        objects = find_objects(objects)
    if not objects:
        raise TargetError("no mesh to bake; select the meshes that receive the bake")
    if target.mode not in VERTEX_MODES:
        raise TargetError(f"vertex mode must be one of {', '.join(VERTEX_MODES)}, got {target.mode!r}")
    if target.area_samples not in AREA_SAMPLES:
        raise TargetError(f"area samples must be one of {AREA_SAMPLES}, got {target.area_samples!r}")
    attribute, domain, data_type, overwrite = target.attribute, target.domain, target.data_type, target.replace
    check_target(objects, attribute, domain, data_type, overwrite)
    bent = target.bent_attribute
    if bent is not None:
        check_bent(settings)
        if bent == attribute:
            raise TargetError(f"the bent normals need an attribute of their own, not {attribute!r}")
        check_target(objects, bent, domain, "FLOAT_COLOR", overwrite)
    tangent = bent is not None and target.bent_space == "tangent"
    if tangent and domain != "CORNER":
        raise TargetError("tangent-space bent normals are per face corner (each corner has its own "
                          "tangent frame): bake them to the CORNER domain")
    meshes = read_vertex_receivers(depsgraph, objects, target.bent_uv if tangent else None)
    if soup is None:
        soup = extract_soup(depsgraph)
    link_to_soup(meshes, soup)
    occluders = Occluders.from_soup(soup, settings)
    limits = limits_for_memory(memory_limit)
    names = [o.name for o in objects]

    def make_steps(ctx):
        return vertex_bake_steps(GatherRenderer(ctx), meshes, occluders, settings, target.mode,
                                 target.area_samples, bent=bent is not None, **limits)

    def apply(result):
        results, stats = result
        live = [o for o in objects if o.name in names]
        if len(live) != len(objects):
            raise TargetError("a receiver object was removed while baking; bake again")
        graded = [replace(r, corner=grade(r.corner, target.intensity, target.contrast),
                          point=grade(r.point, target.intensity, target.contrast)) for r in results]
        write_attributes(objects, graded, attribute, domain, data_type, overwrite)
        if bent is not None:
            vectors = [r.bent for r in results]
            if tangent:
                vectors = [replace(v, corner=corner_tangent_space(v.corner, m)) for v, m in zip(vectors, meshes)]
            write_attributes(objects, vectors, bent, domain, "FLOAT_COLOR", overwrite)
        values = np.concatenate([r.values(domain) for r in results]) if results else np.ones(1)
        timings = {k: v for k, v in stats.items() if k.startswith("seconds")}
        report = {"occluders": int(len(occluders)), "mean_accessibility": float(values.mean()),
                  "not_receiving": [m.name for m in meshes if not m.receives],
                  "timings": {k: round(float(v), 6) for k, v in timings.items()},
                  "vertices": int(stats["vertices"]), "corners": int(stats["corners"]),
                  **grading_report(target.intensity, target.contrast)}
        if settings.compensation == "union":
            report["union"] = json_report({})
        if bent is not None:
            report["bent_normals"] = {"attribute": bent, "space": target.bent_space if tangent else "world"}
        where = [f"attribute '{attribute}' of {', '.join(names)}"]
        if bent is not None:
            where.append(f"bent normals in attribute '{bent}'")
        return {"where": where,
                "receivers": int(stats["receivers"]), "vertices": int(stats["vertices"]),
                "corners": int(stats["corners"]), "occluders": int(len(occluders)),
                "not_receiving": report["not_receiving"], "mean_accessibility": report["mean_accessibility"],
                "gather": {k: v for k, v in stats.items() if not k.startswith("seconds")},
                "timings": timings, "report": report, "objects": objects,
                "point_values": np.concatenate([r.values("POINT") for r in results]) if results else np.ones(0)}

    report = {"objects": names, "attribute": attribute, "domain": domain, "vertex_mode": target.mode,
              "color_type": data_type}
    return PreparedBake("vertex", make_steps, apply, triangles=int(soup.valid.sum()),
                        receivers=sum(len(m.corner_vertex) for m in meshes), stats={"objects": names},
                        report=report)
