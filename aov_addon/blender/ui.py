"""Panels: the 3D viewport sidebar's *AOV* tab, the same settings in the render properties, and
each object's role in the object properties. Drawing only: no data is read beyond properties."""
from __future__ import annotations

import bpy

from .operators import OPERATOR_OF_TARGET, bake_running, last_check


def draw_scene_settings(layout, context):
    aov = context.scene.aov
    layout.use_property_split = True
    layout.use_property_decorate = False

    col = layout.column()
    col.prop(aov, "delta")
    col.prop(aov, "falloff")
    col.prop(aov, "compensation")
    col.prop(aov, "lod")
    col.prop(aov, "target")

    box = layout.column(heading="")
    if aov.target == "CAMERA":
        box.prop(aov, "camera")
        box.prop(aov, "use_scene_resolution")
        if not aov.use_scene_resolution:
            sub = box.column(align=True)
            sub.prop(aov, "width")
            sub.prop(aov, "height")
        box.prop(aov, "sparse")
    elif aov.target == "VERTEX":
        box.prop(aov, "attribute")
        box.prop(aov, "domain")
        box.prop(aov, "data_type")
        box.prop(aov, "vertex_mode")
    else:
        box.prop(aov, "uv_map", icon="GROUP_UVS")
        box.prop(aov, "texture_size")
        box.prop(aov, "margin")
        box.prop(aov, "supersample")

    if aov.target != "VERTEX":
        layout.prop(aov, "more_deltas")
        out = layout.column()
        row = out.row(heading="Image")
        row.prop(aov, "use_image", text="")
        sub = row.row()
        sub.active = aov.use_image
        sub.prop(aov, "image_name", text="")
        out.prop(aov, "filepath")
    layout.prop(aov, "overwrite")
    col = layout.column(align=True)
    col.prop(aov, "intensity")
    col.prop(aov, "contrast")
    row = layout.row(heading="Bent Normals")
    row.prop(aov, "bent_normals", text="")
    sub = row.row()
    sub.active = aov.bent_normals and (aov.target == "TEXTURE" or (aov.target == "VERTEX" and aov.domain == "CORNER"))
    sub.prop(aov, "bent_space", text="")

    row = layout.row()
    row.scale_y = 1.4
    row.enabled = not bake_running()
    label = {"CAMERA": "Bake Camera Pass", "VERTEX": "Bake to Vertex Colours",
             "TEXTURE": "Bake to Texture"}[aov.target]
    row.operator(OPERATOR_OF_TARGET[aov.target], text=label, icon="RENDER_STILL")
    # every target: Check against Cycles, and its last numbers
    row = layout.row(align=True)
    row.enabled = not bake_running()
    row.prop(aov, "check_samples", text="Samples")
    row.operator("aov.check_cycles", icon="SHADERFX")
    if last_check:
        layout.label(text=f"Cycles {last_check['samples']} spp: RMSE {last_check['rmse']:.4f}, "
                     f"bias {last_check['bias']:+.4f}, AOV {last_check['aov_seconds']:.1f} s, "
                     f"Cycles {last_check['cycles_seconds']:.1f} s", icon="INFO")


def draw_advanced(layout, context):
    aov = context.scene.aov
    layout.use_property_split = True
    layout.use_property_decorate = False
    layout.prop(aov, "rule")
    sub = layout.column()
    sub.active = aov.rule == "exact" and aov.falloff == "linear"
    sub.prop(aov, "nodes")


def draw_object_settings(layout, obj):
    layout.use_property_split = True
    layout.use_property_decorate = False
    layout.prop(obj.aov, "sidedness")
    col = layout.column(heading="Role")
    col.prop(obj.aov, "casts")
    col.prop(obj.aov, "receives")
    layout.prop(obj.aov, "distance_scale")
    layout.prop(obj.aov, "falloff")


class VIEW3D_PT_aov(bpy.types.Panel):
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "AOV"
    bl_label = "Ambient Occlusion Bake"

    def draw(self, context):
        draw_scene_settings(self.layout, context)


def draw_preview(layout, context):
    aov = context.scene.aov
    layout.use_property_split = True
    layout.use_property_decorate = False
    col = layout.column()
    col.active = aov.preview
    col.prop(aov, "delta")
    col.prop(aov, "falloff")
    col.row().prop(aov, "preview_scale", expand=True)
    col.prop(aov, "preview_intensity")
    col.prop(aov, "preview_path")
    if aov.preview:
        from . import preview
        error = preview.stats["last_error"]
        if error:
            layout.label(text=error, icon="ERROR")
        elif preview.stats["results"]:
            layout.label(text=f"last update {preview.stats['last_seconds'] * 1000:.0f} ms",
                         icon="INFO")


class VIEW3D_PT_aov_preview(bpy.types.Panel):
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "AOV"
    bl_label = "AOV Preview"

    def draw_header(self, context):
        self.layout.prop(context.scene.aov, "preview", text="")

    def draw(self, context):
        draw_preview(self.layout, context)


class VIEW3D_PT_aov_advanced(bpy.types.Panel):
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "AOV"
    bl_label = "Advanced"
    bl_parent_id = "VIEW3D_PT_aov"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        draw_advanced(self.layout, context)


class VIEW3D_PT_aov_object(bpy.types.Panel):
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "AOV"
    bl_label = "Active Object"
    bl_parent_id = "VIEW3D_PT_aov"

    @classmethod
    def poll(cls, context):
        return context.object is not None and context.object.type in {"MESH", "CURVE", "SURFACE",
                                                                      "FONT", "META"}

    def draw(self, context):
        draw_object_settings(self.layout, context.object)


class RENDER_PT_aov(bpy.types.Panel):
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "render"
    bl_label = "AOV Ambient Occlusion Bake"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        draw_scene_settings(self.layout, context)


class RENDER_PT_aov_advanced(bpy.types.Panel):
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "render"
    bl_label = "Advanced"
    bl_parent_id = "RENDER_PT_aov"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        draw_advanced(self.layout, context)


class OBJECT_PT_aov(bpy.types.Panel):
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "object"
    bl_label = "AOV Ambient Occlusion"
    bl_options = {"DEFAULT_CLOSED"}

    @classmethod
    def poll(cls, context):
        return VIEW3D_PT_aov_object.poll(context)

    def draw(self, context):
        draw_object_settings(self.layout, context.object)


# parents before their children
CLASSES = (VIEW3D_PT_aov, VIEW3D_PT_aov_advanced, VIEW3D_PT_aov_object, VIEW3D_PT_aov_preview, RENDER_PT_aov,
           RENDER_PT_aov_advanced, OBJECT_PT_aov)
