"""Settings: one PropertyGroup at ``bpy.types.Scene.hypertexture``.

Every number is an ordinary animatable property, so Blender keyframes drive it; the
animation operator reads the properties frame by frame (``bridge.scene_dict``). Texture
parameters start at the chosen preset's values (``core.presets.parameters``) and are sent to
core only where they differ from them, so an untouched preset renders exactly as core's.
"""
import bpy
from bpy.props import (BoolProperty, EnumProperty, FloatProperty, FloatVectorProperty, IntProperty,
                       IntVectorProperty, PointerProperty, StringProperty)

from ..core.texture import presets as _presets
from ..core.texture.operations import OPS
from ..core.scene import DEFAULT
from ..core.field.sources import FIELD_RESOLUTION
from ..core.render.pixels import ADAPTIVE_PARAMS
from ..core.description.schema import BAKE_PARAMS
from ..core.texture.chain import TEXTURE_PARAMS

PRESET_ITEMS = [(n, n.replace("_", " ").title(), f"The {n} preset of core") for n in _presets.names()]
OTHER_ITEMS = [("NONE", "Bare Soft Object", "No texture on the other side: the soft object itself")] + PRESET_ITEMS
DEFAULT_PRESET = DEFAULT["texture"]["preset"]
# Each texture parameter starts at the default preset's value, or the first preset's that has it.
_START = {}
for _name in [DEFAULT_PRESET] + _presets.names():
    for _key, _value in _presets.parameters(_name).items():
        _START.setdefault(_key, _value)
_DECLARED = {**{k: op.params[k] for op in OPS.values() for k in op.shared}, **TEXTURE_PARAMS}


def _texture_param(key, name, soft_max, soft_min=None, description=None):
    """A FloatProperty for a preset parameter: its start value from the presets, its hard
    limits from core's declaration (``core.operations``), the UI's soft range from here."""
    p = _DECLARED[key]
    extra = {"soft_min": soft_min} if soft_min is not None else {}
    return FloatProperty(name=name, default=_START[key], min=max(p.lo, -1e9), max=min(p.hi, 1e9),
                         soft_max=soft_max, description=description or p.doc, **extra)


def _load_preset_values(self, _context):
    for key, value in _presets.parameters(self.preset).items():
        setattr(self, key, value)


def _is_clip_candidate(_self, obj):
    return obj.type in {"MESH", "EMPTY"}


class HypertextureSettings(bpy.types.PropertyGroup):
    # Source
    source: EnumProperty(name="Source", default="SELECTED", items=[
        ("SELECTED", "Selected Meshes", "The selected mesh objects, evaluated (modifiers applied), in world space"),
        ("VOLUME", "Volume File", "A CT or voxel volume: NRRD (.nrrd/.nhdr), or raw with its shape and type"),
    ])
    volume_path: StringProperty(name="Volume", subtype="FILE_PATH", description="NRRD or raw volume file")
    threshold: FloatProperty(name="Threshold", default=0.5, description="Object = voxels at or above this value")
    volume_up: EnumProperty(name="Up", default="z", items=[
        ("z", "+Z", "The scan's head (or top) lies at +z"),
        ("-z", "-Z", "The scan's head lies at -z (slices from the crown down): turned 180 degrees about X"),
    ])
    raw_shape: IntVectorProperty(name="Raw Shape (z, y, x)", size=3, min=0, default=(0, 0, 0),
                                 description="Voxels per axis of a raw file, slowest first")
    raw_dtype: EnumProperty(name="Raw Type", default="uint8", items=[
        (t, t, f"Raw voxels stored as {t}") for t in ("uint8", "int8", "uint16", "int16", "float32")])
    raw_spacing: FloatVectorProperty(name="Raw Spacing (z, y, x)", size=3, min=1e-6, default=(1.0, 1.0, 1.0))
    volume_own_voxels: BoolProperty(name="Scan's Own Voxels", default=True,
                                    description="Build the field on the scan's voxels; off: resample it to the "
                                                "resolution or voxel size below (cubic voxels)")
    resolution: IntProperty(name="Resolution", default=FIELD_RESOLUTION, min=8, max=1024,
                            description="Voxels along the longest side of the field (object and soft region)")
    use_voxel_size: BoolProperty(name="Fixed Voxel Size", default=False)
    voxel_size: FloatProperty(name="Voxel Size", default=0.05, min=1e-5, subtype="DISTANCE")
    texture_unit: EnumProperty(name="Texture Units", default="FEATURE", items=[
        ("FEATURE", "Object Feature Size", "Texture lengths scale with the object's feature size: between its "
                                           "thickness (6 volume / area) and its extent, so thin objects get finer texture"),
        ("SIZE", "Object Size", "Texture lengths scale with the object's largest side"),
        ("WORLD", "World Units", "Texture lengths are world units (metres in a metric scene)"),
    ])
    auto_radii: BoolProperty(name="Radii from Preset", default=True,
                             description="r_inner 0 and r_outer from the preset, in texture units")
    r_inner: FloatProperty(name="r_inner", default=0.0, subtype="DISTANCE",
                           description="Distance inside which the density is 1 (may be negative: into the object)")
    r_outer: FloatProperty(name="r_outer", default=0.1, subtype="DISTANCE",
                           description="Distance beyond which the density is 0")
    # Texture
    preset: EnumProperty(name="Preset", items=PRESET_ITEMS, default=DEFAULT_PRESET, update=_load_preset_values)
    frequency: _texture_param("frequency", "Frequency", 64.0)
    amplitude: _texture_param("amplitude", "Amplitude", 2.0)
    octaves: _texture_param("octaves", "Octaves", 12.0)
    spacing: _texture_param("spacing", "Spacing", 0.5, description="Fur root spacing")
    length: _texture_param("length", "Length", 1.0, description="Fur filament length")
    radius: _texture_param("radius", "Radius", 0.1, description="Fur filament radius")
    curl: _texture_param("curl", "Curl", 50.0, -50.0, description="Fur turns per unit length")
    opacity: _texture_param("opacity", "Opacity", 100.0)
    seed: IntProperty(name="Seed", default=0, min=0)
    # Clipping and blending
    clip_object: PointerProperty(name="Clip Object", type=bpy.types.Object, poll=_is_clip_candidate,
                                 description="The texture applies on one side of this object only")
    clip_shape: EnumProperty(name="Clip Shape", default="PLANE", items=[
        ("PLANE", "Plane", "The object's local XY plane; the texture applies on its +Z side"),
        ("SPHERE", "Sphere", "A sphere at the object (radius: half its largest dimension, or an empty's size)"),
        ("BOX", "Box", "The object's world-space bounding box"),
        ("MESH", "Mesh", "The mesh itself (may be open: sided by its winding number)"),
    ])
    clip_invert: BoolProperty(name="Invert", default=False, description="Apply the texture on the other side")
    blend: FloatProperty(name="Blend Width", default=0.0, min=0.0, subtype="DISTANCE",
                         description="Blend the two sides over this width (0: a hard clip)")
    other_preset: EnumProperty(name="Other Side", items=OTHER_ITEMS, default="NONE")
    # Rendering
    camera: EnumProperty(name="Camera", default="SCENE", items=[
        ("SCENE", "Scene Camera", "The scene's active camera (framed automatically if there is none)"),
        ("AUTO", "Automatic", "Frame the object and its soft region"),
    ])
    width: IntProperty(name="Width", default=DEFAULT["image"]["width"], min=1, max=16384)
    height: IntProperty(name="Height", default=DEFAULT["image"]["height"], min=1, max=16384)
    step: FloatProperty(name="Step (voxels)", default=0.0, min=0.0, max=100.0,
                        description="Ray-marching step in voxels; 0: the texture's own (fur asks for finer)")
    skip: BoolProperty(name="Empty-Space Skipping", default=DEFAULT["march"]["skip"])
    jitter: BoolProperty(name="Jitter", default=DEFAULT["march"]["jitter"])
    adaptive_tolerance: FloatProperty(
        name="Adaptive Pixels", default=ADAPTIVE_PARAMS["tolerance"].default, min=ADAPTIVE_PARAMS["tolerance"].lo,
        max=ADAPTIVE_PARAMS["tolerance"].hi, precision=3,
        description="March a coarse lattice of pixels, then only pixels whose neighbours differ by more than "
                    "this (RGBA); the others are interpolated. 0: march every pixel. 0.02 renders a 1080p "
                    "fire frame two to three times faster, its error unchanged")
    adaptive_levels: IntProperty(
        name="Levels", default=ADAPTIVE_PARAMS["levels"].default, min=ADAPTIVE_PARAMS["levels"].lo,
        max=ADAPTIVE_PARAMS["levels"].hi,
        description="The first lattice marches every 2^levels-th pixel; detail narrower than that many "
                    "pixels between its pixels can be missed. 0: as many as the scene's finest detail spans "
                    "pixels (at 256 x 256 usually none, at 1080p one or two)")
    transparent: BoolProperty(name="Transparent", default=True, description="No background colour (alpha)")
    # Output
    image_name: StringProperty(name="Image", default="Hypertexture")
    output_path: StringProperty(name="Output File", subtype="FILE_PATH", default="",
                                description="Also write the image here (.png or .exr); empty: image datablock only")
    vdb_path: StringProperty(name="VDB File", subtype="FILE_PATH", default="//hypertexture.vdb",
                             description="Where the baked volume goes; relative paths are relative to the .blend "
                                         "file (or to the temporary folder while it is unsaved)")
    bake_voxel_size: FloatProperty(
        name="Bake Voxel Size", default=BAKE_PARAMS["voxel_size"].default, min=0.0, subtype="DISTANCE",
        description="Voxel size of the baked volume; 0: from the texture (its finest length: fur strands, "
                    "the top noise octave) and the field's voxels")
    bake_lighting: EnumProperty(name="Bake Lighting", default=BAKE_PARAMS["lighting"].default.upper(), items=[
        ("BAKED", "Baked", "Lit textures emit the add-on's own shading (the volume looks as the image does; "
                           "it still absorbs and shadows, but lamps do not light it)"),
        ("SCENE", "Scene Lamps", "Lit textures hold their albedo only and Cycles' lamps light them, as fog: "
                                 "physically lit, darker than the add-on's surface-like shading"),
    ])
    bake_detail: FloatProperty(
        name="Bake Detail", default=BAKE_PARAMS["detail"].default, min=BAKE_PARAMS["detail"].lo,
        max=BAKE_PARAMS["detail"].hi, description="Voxels per finest length when the voxel size is 0 "
                                                   "(2: twice as fine, 8 times the voxels)")
    animation_output: EnumProperty(name="Animation Output", default="IMAGES", items=[
        ("IMAGES", "Images", "Numbered images at the scene's output path (####)"),
        ("VOLUMES", "Volumes", "A numbered VDB sequence next to the VDB file, and a Volume object playing it"),
    ])


CLASSES = (HypertextureSettings,)


def register():
    bpy.types.Scene.hypertexture = PointerProperty(type=HypertextureSettings)


def unregister():
    del bpy.types.Scene.hypertexture
