"""The 3D View sidebar panel ("Hypertexture" tab) and the user presets menu.

``draw_settings`` lays the panel out on any layout-like object, so tests can record which
properties it shows for every preset: the scene's hypertextured objects, the active
object's own settings (``Object.hypertexture``), then the scene's (``Scene.hypertexture``). Its texture rows, clip rows and the values a user
preset saves come from core's registries, as the properties do (``props``).
"""
import bpy
from bl_operators.presets import AddPresetBase
from bpy.types import Menu, Operator, Panel

from ..core.description.control import CLIP_SHAPES
from ..core.field import io
from ..core.texture import presets as _presets
from ..core.texture.operations import OPS
from .bridge import clip_active, hypertextured
from .props import owner, saved_look

PRESET_DIR = "hypertexture"


def preset_values():
    """What a user preset saves, in this order (the preset first: choosing it resets the
    rest): the texture, every operation's shared parameters, the clip's shape and its own
    parameters, and the look's other settings."""
    ops = [f"ops.{name}.{key}" for name, op in OPS.items() for key in op.shared]
    clips = [f"clips.{name}.{key}" for name, shape in CLIP_SHAPES.items() for key in shape.user]
    return (["preset", *ops, "opacity", "seed", "texture_unit", "auto_radii", "r_inner", "r_outer",
             "clip_shape", *clips, "clip_invert", "other_preset", "blend"])


class HYPERTEXTURE_MT_presets(Menu):
    bl_label = "Hypertexture Presets"
    preset_subdir = PRESET_DIR
    preset_operator = "script.execute_preset"
    draw = Menu.draw_preset


class HYPERTEXTURE_OT_preset_add(AddPresetBase, Operator):
    """Save the active object's texture settings as a preset of your own (or remove one)"""
    bl_idname = "hypertexture.preset_add"
    bl_label = "Add Hypertexture Preset"
    preset_menu = "HYPERTEXTURE_MT_presets"
    preset_defines = ["ht = bpy.context.object.hypertexture"]
    preset_subdir = PRESET_DIR

    @property
    def preset_values(self):
        return [f"ht.{k}" for k in preset_values()]


def draw_objects(layout, scene, active):
    """The scene's hypertextured objects (a row each: on or off, its name to show its
    settings, its preset), and the active object's switch."""
    box = layout.box()
    box.label(text="Objects", icon="OUTLINER_OB_GROUP_INSTANCE")
    if saved_look(scene.hypertexture):
        col = box.column()
        col.alert = True
        col.label(text="This file's settings were made for the selection,", icon="ERROR")
        col.label(text="and nothing was selected when it was saved: select")
        col.label(text="the objects they were for, then Apply Saved Settings")
        col.operator("hypertexture.apply_saved", icon="PASTEDOWN")
    for obj in hypertextured(scene):
        row = box.row(align=True)
        row.prop(obj.hypertexture, "enabled", text="")
        row.operator("hypertexture.activate", text=obj.name, depress=obj == active,
                     icon="VOLUME_DATA" if obj.hypertexture.source == "VOLUME" else "MESH_DATA").name = obj.name
        row.label(text=obj.hypertexture.preset.replace("_", " ").title())
    if active is not None:
        box.prop(active.hypertexture, "enabled", text=f"Hypertexture on {active.name}")
    box.operator("hypertexture.enable_selected", icon="ADD")


def draw_look(layout, ht):
    """An object's own settings ``ht``: source, texture, clipping."""
    box = layout.box()
    box.label(text="Source", icon="MESH_DATA")
    box.prop(ht, "source", text="")
    if ht.source == "VOLUME":
        box.prop(ht, "volume_path")
        box.prop(ht, "threshold")
        box.prop(ht, "volume_up")
        if ht.volume_path and not io.is_nrrd(ht.volume_path):
            box.prop(ht, "raw_shape")
            box.prop(ht, "raw_dtype")
            box.prop(ht, "raw_spacing")
        box.prop(ht, "volume_own_voxels")
    if ht.source != "VOLUME" or not ht.volume_own_voxels:
        box.prop(ht, "use_voxel_size")
        box.prop(ht, "voxel_size" if ht.use_voxel_size else "resolution")
    box.prop(ht, "texture_unit")
    box.prop(ht, "auto_radii")
    if not ht.auto_radii:
        row = box.row(align=True)
        row.prop(ht, "r_inner")
        row.prop(ht, "r_outer")

    box = layout.box()
    box.label(text="Texture", icon="TEXTURE")
    row = box.row(align=True)
    row.menu("HYPERTEXTURE_MT_presets", text="User Presets")
    row.operator("hypertexture.preset_add", text="", icon="ADD")
    row.operator("hypertexture.preset_add", text="", icon="REMOVE").remove_active = True
    box.prop(ht, "preset")
    for key in _presets.parameters(ht.preset):
        box.prop(*owner(ht, key))
    box.prop(ht, "seed")

    box = layout.box()
    box.label(text="Clipping and Blending", icon="MOD_BOOLEAN")
    box.prop(ht, "clip_shape")
    shape = CLIP_SHAPES[ht.clip_shape]
    if shape.needs_object:
        box.prop(ht, "clip_object")
    for key in shape.user:
        box.prop(getattr(ht.clips, ht.clip_shape), key)
    if clip_active(ht):
        box.prop(ht, "clip_invert")
        box.prop(ht, "blend")
        box.prop(ht, "other_preset")

    box = layout.box()
    box.label(text="Bake", icon="VOLUME_DATA")
    row = box.row(align=True)
    row.prop(ht, "bake_voxel_size")
    row.prop(ht, "bake_detail")


def draw_output(layout, settings, active=None):
    """The scene's settings: camera, image, march, outputs, and the operators."""
    box = layout.box()
    box.label(text="Output", icon="RENDER_STILL")
    box.prop(settings, "camera")
    row = box.row(align=True)
    row.prop(settings, "width")
    row.prop(settings, "height")
    row = box.row(align=True)
    row.prop(settings, "step")
    row.prop(settings, "stride")
    row = box.row(align=True)
    row.prop(settings, "skip")
    row.prop(settings, "jitter")
    row.prop(settings, "transparent")
    row = box.row(align=True)
    row.prop(settings, "adaptive_tolerance")
    sub = row.row(align=True)
    sub.active = settings.adaptive_tolerance > 0
    sub.prop(settings, "adaptive_levels")
    box.prop(settings, "image_name")
    box.prop(settings, "output_path")
    box.operator("hypertexture.render_image", icon="RENDER_STILL")
    box.prop(settings, "vdb_path")
    box.prop(settings, "bake_lighting")
    box.prop(settings, "hide_source")
    row = box.row(align=True)
    row.operator("hypertexture.bake_volume", icon="VOLUME_DATA")
    if active is not None and active.hypertexture.enabled:
        op = row.operator("hypertexture.bake_volume", text=f"Bake {active.name} Only")
        op.only_active = True
    box.prop(settings, "animation_output")
    box.operator("hypertexture.render_animation", icon="RENDER_ANIMATION")


def draw_settings(layout, scene, active):
    """The panel's contents: the objects, the active object's own settings, the scene's."""
    draw_objects(layout, scene, active)
    if active is not None and active.hypertexture.enabled:
        draw_look(layout, active.hypertexture)
    draw_output(layout, scene.hypertexture, active)


class HYPERTEXTURE_PT_main(Panel):
    bl_idname = "HYPERTEXTURE_PT_main"
    bl_label = "Hypertexture"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Hypertexture"

    def draw(self, context):
        draw_settings(self.layout, context.scene, context.active_object)


CLASSES = (HYPERTEXTURE_MT_presets, HYPERTEXTURE_OT_preset_add, HYPERTEXTURE_PT_main)
