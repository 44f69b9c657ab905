"""The add-on's settings: ``Scene.aov`` (what and how to bake) and ``Object.aov`` (its role).

The settings the command line also reads are stored as the ID's own custom properties, so that
``python -m aov_addon bake`` (no add-on registered) and ``blender -c aov bake`` (add-on enabled) see
the same values in a .blend: ``Scene.aov.delta`` is ``scene["aov_delta"]``, and ``Object.aov``'s
sidedness, casts, receives and the distance scale are ``obj["aov_sidedness"]``, ``obj["aov_casts"]``,
``obj["aov_receives"]``, ``obj["aov_distance_scale"]`` (what ``extract.object_settings`` and
``extract.object_distance_scale`` read). ``scene_options`` turns the
scene's group into frozen settings and targets once; nothing below the operators reads properties.
"""
from __future__ import annotations

import bpy
from bpy.props import (BoolProperty, EnumProperty, FloatProperty, FloatVectorProperty, IntProperty,
                       PointerProperty, StringProperty)

from ..core.kernel import DEFAULT_NODES, MIN_NODES
from ..core.settings import DEFAULT_COMPENSATION, DEFAULT_LOD
from ..core.soup import OBJECT_FALLOFFS

DEFAULT_DELTA = 1.0
SIDEDNESS = ("AUTO", "ONE", "TWO")

# -- custom-property backed values (shared with the command line) ------------------------------


def _custom_float(name, default):
    """(get, set) of a float stored as the ID's custom property ``name``."""
    def get(self):
        return float(self.id_data.get(name, default))

    def set(self, value):
        self.id_data[name] = float(value)
    return get, set


def _custom_enum(name, values):
    """(get, set) of an enum stored as the ID's custom property ``name`` (one of ``values``, upper
    case; anything else reads as the first)."""
    def get(self):
        value = str(self.id_data.get(name, values[0])).upper()
        return values.index(value) if value in values else 0

    def set(self, value):
        self.id_data[name] = values[value]
    return get, set


def _flag(name):
    def get(self):
        return bool(self.id_data.get(name, True))

    def set(self, value):
        self.id_data[name] = bool(value)
    return get, set


OBJECT_FALLOFF = tuple(name.upper() for name in OBJECT_FALLOFFS)   # SCENE, LINEAR, STEP
_get_delta, _set_delta = _custom_float("aov_delta", DEFAULT_DELTA)
_get_sidedness, _set_sidedness = _custom_enum("aov_sidedness", SIDEDNESS)
_get_distance_scale, _set_distance_scale = _custom_float("aov_distance_scale", 1.0)
_get_falloff, _set_falloff = _custom_enum("aov_falloff", OBJECT_FALLOFF)
_get_casts, _set_casts = _flag("aov_casts")
_get_receives, _set_receives = _flag("aov_receives")


def _preview_toggled(self, context):
    from . import preview
    preview.on_toggle(self, context)


def _preview_changed(_self, _context):
    from . import preview
    preview.sync()


def _is_camera(_self, obj):
    return obj.type == "CAMERA"


class AOVObjectSettings(bpy.types.PropertyGroup):
    sidedness: EnumProperty(
        name="Sidedness",
        description="Which side of this object's faces occludes",
        items=[("AUTO", "Auto", "Closed surfaces occlude only in front of their faces, open ones "
                "(planes, cards) from both sides"),
               ("ONE", "One-sided", "Faces occlude only receivers in front of them (normal side)"),
               ("TWO", "Two-sided", "Faces occlude from both sides, as Cycles' rays see them")],
        get=_get_sidedness, set=_set_sidedness)
    casts: BoolProperty(
        name="Casts", description="This object darkens others (and itself) within δ",
        get=_get_casts, set=_set_casts)
    receives: BoolProperty(
        name="Receives", description="This object's surface is darkened by occluders within δ; "
        "off: it stays white in camera bakes and is skipped by vertex and texture bakes",
        get=_get_receives, set=_set_receives)
    distance_scale: FloatProperty(
        name="Distance Scale",
        description="This object occludes within δ times this: below 1 a tighter, above 1 a wider "
        "shadow than the scene's Distance δ (stored as the object's aov_distance_scale)",
        min=0.01, max=100.0, soft_min=0.1, soft_max=10.0, default=1.0,
        get=_get_distance_scale, set=_set_distance_scale)
    falloff: EnumProperty(
        name="Falloff",
        description="How this object's occlusion fades with distance (stored as the object's aov_falloff)",
        items=[("SCENE", "Scene", "The bake's Falloff"),
               ("LINEAR", "Linear", "An occluder at distance t counts 1 − t/δ"),
               ("STEP", "Step", "Every occluder closer than δ counts fully (Cycles AO)")],
        get=_get_falloff, set=_set_falloff)

    @classmethod
    def register(cls):  # Blender calls this when the class is registered
        bpy.types.Object.aov = PointerProperty(type=cls)

    @classmethod
    def unregister(cls):
        del bpy.types.Object.aov


class AOVSceneSettings(bpy.types.PropertyGroup):
    # how AO is computed
    delta: FloatProperty(
        name="Distance δ",
        description="Occlusion distance in scene units: geometry farther than this from a surface "
        "point does not darken it (Cycles' AO distance). Stored as the scene's aov_delta",
        min=1e-6, soft_min=0.001, soft_max=100.0, step=10, precision=3, unit="LENGTH",
        get=_get_delta, set=_set_delta)
    more_deltas: FloatVectorProperty(
        name="More Distances", size=3, default=(0.0, 0.0, 0.0), min=0.0, soft_max=100.0, unit="LENGTH",
        description="Camera and texture bakes: up to three more distances δ, baked into the image's "
        "G, B and A channels (R holds Distance δ; A stays the coverage with fewer than three; 0: unused)")
    falloff: EnumProperty(
        name="Falloff",
        description="How an occluder's distance t weighs its occlusion",
        items=[("linear", "Linear", "An occluder at distance t counts 1 − t/δ (obscurance): smooth, "
                "no hard edge at δ"),
               ("step", "Step", "Every occluder closer than δ counts fully, as Cycles' AO does")],
        default="linear")
    rule: EnumProperty(
        name="Rule",
        description="How one triangle's occlusion is integrated",
        items=[("exact", "Exact", "The triangle clipped to the tangent plane and to the δ-ball, "
                "integrated in closed form"),
               ("quadrature", "Quadrature", "Linear falloff as a Gauss–Legendre sum of exact "
                "step answers over distances (slower; kept for comparison)"),
               ("paper", "Paper", "McGuire 2010: falloff at the nearest distance times the form "
                "factor (faster, less accurate for triangles larger than δ)"),
               ("split", "Split", "The paper's rule on triangles bisected until every edge is ≤ δ/2")],
        default="exact")
    nodes: IntProperty(
        name="Nodes", description="Gauss–Legendre nodes over distance for the Quadrature rule "
        "(more is slower and closer to the exact integral)",
        default=DEFAULT_NODES, min=MIN_NODES, max=16)
    compensation: EnumProperty(
        name="Overlap",
        description="How occlusion from overlapping occluders combines",
        items=[("union", "Union", "Every direction counts once, as a ray sees only the nearest "
                "surface: layered detail of one mesh and of several objects alike (ray masks)"),
               ("objects", "Per object", "Objects occlude independently: accessibility is the "
                "product over objects of (1 − their occlusion); within one object a sum"),
               ("none", "Sum", "The plain sum over all triangles, clamped")],
        default=DEFAULT_COMPENSATION)
    # numbered so that a file saved when this was a checkbox (off 0, on 1) keeps its choice
    lod: EnumProperty(
        name="Levels of Detail",
        description="Triangles under δ/8 stand for the nearest directions only and coarser "
        "clusters of them for the farther ones: faster on finely tessellated meshes, within a few "
        "thousandths of the exact result (Exact rule, Union overlap)",
        items=[("off", "Off", "Every triangle exact", 0),
               ("on", "On", "Levels of detail for every triangle under δ/8", 1),
               ("auto", "Auto", "On where most triangles are under δ/8 (a finely tessellated scene)", 2)],
        default=DEFAULT_LOD)
    target: EnumProperty(
        name="Target", description="What the Bake button bakes",
        items=[("CAMERA", "Camera", "The camera's view, one value per pixel, into an image"),
               ("VERTEX", "Vertex Colours", "The selected meshes' vertices, into a colour attribute"),
               ("TEXTURE", "Texture", "The selected meshes' UV layout, into an image")],
        default="CAMERA")

    # camera target
    camera: PointerProperty(
        name="Camera", type=bpy.types.Object, poll=_is_camera,
        description="Camera to bake from (empty: the scene's active camera)")
    use_scene_resolution: BoolProperty(
        name="Scene Resolution", default=True,
        description="Bake at the render resolution (Output properties, with its percentage)")
    width: IntProperty(name="Width", default=1920, min=1, max=16384, subtype="PIXEL",
                       description="Image width in pixels")
    height: IntProperty(name="Height", default=1080, min=1, max=16384, subtype="PIXEL",
                        description="Image height in pixels")
    check_samples: IntProperty(
        name="Cycles Samples", default=64, min=2, soft_max=4096,
        description="Samples a pixel of the Cycles AO render that Check against Cycles compares with")
    sparse: IntProperty(
        name="Sparse", default=1, min=1, max=16,
        description="Compute one pixel in N×N and upsample edge-aware (depth and normal aware) to "
        "every pixel: faster, less exact near fine detail (1: every pixel)")

    # texture target
    texture_size: IntProperty(name="Size", default=1024, min=1, max=16384, subtype="PIXEL",
                              description="Width and height of the baked texture in pixels")
    uv_map: StringProperty(name="UV Map", default="",
                           description="UV map to bake into (empty: each mesh's active render UV map)")
    margin: IntProperty(name="Margin", default=16, min=0, max=256, subtype="PIXEL",
                        description="Pixels the bake is extended past UV island borders, so mip "
                        "maps and filtering do not bleed the background in")
    supersample: IntProperty(name="Supersample", default=1, min=1, max=4,
                             description="Samples per texel along each axis (anti-aliasing of "
                             "island borders and fine geometry)")

    # vertex target
    attribute: StringProperty(name="Attribute", default="AOV",
                              description="Colour attribute that receives the bake")
    domain: EnumProperty(
        name="Domain", default="POINT",
        items=[("POINT", "Vertex", "One value per vertex"),
               ("CORNER", "Face Corner", "One value per face corner (sharp edges stay sharp)")],
        description="Where the colour attribute stores its values")
    data_type: EnumProperty(
        name="Type", default="FLOAT_COLOR",
        items=[("FLOAT_COLOR", "Float", "32-bit float colour"),
               ("BYTE_COLOR", "Byte", "8-bit colour (smaller, what game engines import)")],
        description="Precision of the colour attribute")
    vertex_mode: EnumProperty(
        name="Sampling", default="point",
        items=[("point", "Point", "One sample at the vertex with its normal, as Cycles bakes"),
               ("area", "Area", "The mean over the faces around the vertex: no aliasing on "
                "low-poly meshes (game and VR assets)")],
        description="How a vertex's value is sampled")

    # results
    image_name: StringProperty(name="Image", default="AOV",
                               description="Blender image that receives camera and texture bakes "
                               "(float, Non-Color, packed into the .blend)")
    use_image: BoolProperty(name="Image", default=True,
                            description="Put the result into a Blender image")
    filepath: StringProperty(name="File", default="", subtype="FILE_PATH",
                             description="Also write the result to this OpenEXR file (empty: no "
                             "file); '//' is the .blend's folder")
    overwrite: BoolProperty(name="Overwrite", default=False,
                            description="Allow the bake to replace the pixels of an existing image, "
                            "the values of an existing attribute or an existing file "
                            "(Ctrl+Z restores an image or attribute)")

    # viewport preview (blender/preview.py)
    preview: BoolProperty(
        name="AOV Preview", default=False, update=_preview_toggled, options=set(),
        description="Multiply the 3D viewport by the accessibility of its view, computed with the "
        "bake's kernel (δ, falloff, rule, overlap above); recomputed when the view or the scene "
        "changes")
    preview_scale: EnumProperty(
        name="Resolution", default="2", update=_preview_changed,
        items=[("1", "1", "Every viewport pixel"),
               ("2", "1/2", "Half the width and height, upsampled edge-aware"),
               ("4", "1/4", "A quarter of the width and height, upsampled edge-aware")],
        description="Resolution the preview is computed at, relative to the viewport")
    preview_path: EnumProperty(
        name="Device", default="GPU", update=_preview_changed,
        items=[("GPU", "Blender GPU", "Blender's gpu module in the viewport's own GPU context "
                "(falls back to the standalone context if its shaders fail to build)"),
               ("MODERNGL", "Standalone GL", "The bake's camera pass on a standalone OpenGL "
                "context on a worker thread, its result uploaded (the UI never waits)")],
        description="Where the preview's kernel runs")
    intensity: FloatProperty(
        name="Intensity", default=1.0, min=0.0, max=16.0, soft_max=4.0, update=_preview_changed,
        description="Grades what the bake writes: the occlusion times this (2: twice as dark, clamped "
        "at black). The reported numbers and the check against Cycles stay ungraded")
    contrast: FloatProperty(
        name="Contrast", default=1.0, min=0.05, max=16.0, soft_max=4.0, update=_preview_changed,
        description="Grades what the bake writes: the accessibility to this power (above 1: darker "
        "mid-tones, open areas stay white)")
    bent_normals: BoolProperty(
        name="Bent Normals", default=False,
        description="Also bake the bent normals (the mean unoccluded direction, cosine-weighted, world "
        "space, RGB = xyz): camera and texture into the image '<Image> Bent' and a file "
        "'<File>_bent.exr', vertex colours into the attribute '<Attribute>_Bent'. Needs the Union rule")
    bent_space: EnumProperty(
        name="Bent Space", default="WORLD",
        items=[("WORLD", "World", "World-space directions"),
               ("TANGENT", "Tangent", "Texture bakes and vertex bakes to face corners: each texel's or "
                "corner's frame from the UV map's tangents (MikkTSpace, as Blender's normal maps)")],
        description="The space of the texture and corner targets' bent normals")
    preview_intensity: FloatProperty(
        name="Intensity", default=1.0, min=0.0, max=1.0, subtype="FACTOR", update=_preview_changed,
        description="How strongly the preview darkens the viewport (1: by the accessibility itself)")

    @classmethod
    def register(cls):
        bpy.types.Scene.aov = PointerProperty(type=cls)

    @classmethod
    def unregister(cls):
        del bpy.types.Scene.aov


# in dependency order, for the add-on's one register_classes_factory tuple
CLASSES = (AOVObjectSettings, AOVSceneSettings)
