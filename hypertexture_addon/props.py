"""Settings: each object's own at ``Object.hypertexture`` (its source, texture, clip, field),
the scene's at ``Scene.hypertexture`` (camera, image, march, outputs), generated from core's registries.

Every number is an ordinary animatable property, so Blender keyframes drive it; the
animation operator reads the properties frame by frame (``bridge.scene_dict``). What core's
plugins declare is generated at registration (``build``), so an operation, clip shape or
preset registered in core before the add-on registers appears with no other change:

* the preset menus, from ``core.texture.presets``;
* each texture operation's shared parameters at ``ops.<op>.<param>`` (``warp.frequency`` is
  ``object.hypertexture.ops.warp.frequency``), with the label, range and slider range its
  ``Param`` declares; ``opacity`` from the texture's own declaration;
* the clip shape menu from ``CLIP_SHAPES``, and each shape's user parameters at
  ``clips.<shape>.<param>``.

Texture parameters start at the default preset's values (else the first preset's that sets
them, else the declaration's default) and are sent to core only where they differ from the
chosen preset's, so an untouched preset renders exactly as core's.
"""
import bpy
from bpy.props import (BoolProperty, EnumProperty, FloatProperty, FloatVectorProperty, IntProperty,
                       IntVectorProperty, PointerProperty, StringProperty)

from ..core.description.control import CLIP_SHAPES
from ..core.description.schema import BAKE_PARAMS, DEFAULT, FIELD_PARAMS, IMAGE_PARAMS, MARCH_PARAMS
from ..core.field import io
from ..core.field.sources import SOURCES
from ..core.output.formats import extensions
from ..core.plugin import REQUIRED
from ..core.render.pixels import ADAPTIVE_PARAMS
from ..core.texture import presets as _presets
from ..core.texture.chain import TEXTURE_PARAMS
from ..core.texture.operations import OPS

_VOLUME = SOURCES["volume"].params
DEFAULT_PRESET = DEFAULT["texture"]["preset"]
_BIG = 1e9  # Blender's float properties take finite limits


# Blender 5 warns about '//' paths set from scripts unless a path property says it takes them
# (an option older versions do not have).
_PATH_OPTIONS = ({"PATH_SUPPORTS_BLEND_RELATIVE"}
                 if "is_path_supports_blend_relative" in bpy.types.Property.bl_rna.properties else set())


def _prop(key, p, default=None, **extra):
    """A bpy property for a core ``Param``: its label, description, limits, slider range and
    menu items as declared; ``default`` instead of the declared one where given."""
    value = p.default if default is None else default
    if value is REQUIRED or value is None:  # nothing declared: the kind's empty value
        value = {"choice": p.choices[0] if p.choices else "", "bool": False, "path": "", "vec3": (0.0, 0.0, 0.0)
                 }.get(p.kind, max(p.lo, min(p.hi, 0.0)))
    common = {"name": p.ui_label(key), "description": p.doc, **extra}
    if p.kind == "choice":
        return EnumProperty(items=[(str(v), label, doc) for v, label, doc in p.ui_items()], default=str(value),
                            **common)
    if p.kind == "bool":
        return BoolProperty(default=bool(value), **common)
    if p.kind == "path":
        return StringProperty(subtype="FILE_PATH", default=value or "", options=_PATH_OPTIONS, **common)
    if p.kind == "vec3":
        return FloatVectorProperty(size=3, default=tuple(value), **common)
    if p.kind not in ("number", "int"):
        raise ValueError(f"'{key}' is a {p.kind} parameter, which a panel cannot show")
    lo, hi = max(p.lo, -_BIG), min(p.hi, _BIG)
    slo, shi = p.ui_range()
    limits = {"min": lo, "max": hi, "soft_min": min(max(slo, lo), hi), "soft_max": max(min(shi, hi), lo)}
    if p.kind == "int":
        return IntProperty(**{"default": int(value), **{k: int(v) for k, v in limits.items()}, **common})
    return FloatProperty(**{"default": float(value), **limits, **common})


def owner(ht, key):
    """(data, attribute) holding the preset parameter ``key`` ("op.param" or "opacity")."""
    op, dot, name = key.partition(".")
    return (getattr(ht.ops, op), name) if dot else (ht, key)


def _start_values():
    """Each shared parameter's start: the default preset's value, else the first preset's."""
    start = {}
    for name in [DEFAULT_PRESET] + _presets.names():
        for key, value in _presets.parameters(name).items():
            start.setdefault(key, value)
    return start


def _load_preset_values(self, _context):
    for key, value in _presets.parameters(self.preset).items():
        setattr(*owner(self, key), value)


def _is_clip_candidate(_self, obj):
    return obj.type in {"MESH", "EMPTY"}


def _group(name, annotations):
    return type(name, (bpy.types.PropertyGroup,), {"__annotations__": annotations, "__module__": __name__})


class _Look:
    """An object's own settings (``Object.hypertexture``) that are the add-on's own (not
    generated from a registry): its source, field, texture unit, radii, seed, clip, bake voxels."""
    enabled: BoolProperty(name="Hypertexture", default=False,
                          description="Render and bake this object with hypertexture (every enabled object of "
                                      "the scene, whatever is selected)")
    source: EnumProperty(name="Source", default="OBJECT", items=[
        ("OBJECT", "This Object", "The object's surface, evaluated (modifiers applied, curves and text as "
                                  "Blender renders them), in world space"),
        ("VOLUME", "Volume File", f"A CT or voxel volume ({io.NRRD}, or raw with its shape and type), moved and "
                                  "scaled with this object (an empty, say)"),
    ])
    volume_path: StringProperty(name="Volume", subtype="FILE_PATH", options=_PATH_OPTIONS,
                                description=f"{io.NRRD} or raw volume file")
    threshold: FloatProperty(name="Threshold", default=0.5, description=_VOLUME["threshold"].doc.capitalize())
    volume_up: EnumProperty(name="Up", default=_VOLUME["up"].default, items=_VOLUME["up"].ui_items())
    raw_shape: IntVectorProperty(name="Raw Shape (z, y, x)", size=3, min=0, default=(0, 0, 0),
                                 description="Voxels per axis of a raw file, slowest first")
    raw_dtype: EnumProperty(name="Raw Type", default=io.RAW_DTYPES[0], items=[
        (t, t, f"Raw voxels stored as {t}") for t in io.RAW_DTYPES])
    raw_spacing: FloatVectorProperty(name="Raw Spacing (z, y, x)", size=3, min=1e-6, default=(1.0, 1.0, 1.0))
    volume_own_voxels: BoolProperty(name="Scan's Own Voxels", default=True,
                                    description="Build the field on the scan's voxels; off: resample it to the "
                                                "resolution or voxel size below (cubic voxels)")
    resolution: _prop("resolution", FIELD_PARAMS["resolution"])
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
    # Texture (the preset menus, opacity and the operations' parameters are generated)
    seed: IntProperty(name="Seed", default=0, min=0)
    # Clipping and blending (the shape menu and the shapes' own parameters are generated)
    clip_object: PointerProperty(name="Clip Object", type=bpy.types.Object, poll=_is_clip_candidate,
                                 description="The texture applies on one side of this object only")
    clip_invert: BoolProperty(name="Invert", default=False, description="Apply the texture on the other side")
    blend: FloatProperty(name="Blend Width", default=0.0, min=0.0, subtype="DISTANCE",
                         description="Blend the two sides over this width (0: a hard clip)")
    bake_voxel_size: FloatProperty(
        name="Bake Voxel Size", default=BAKE_PARAMS["voxel_size"].default, min=0.0, subtype="DISTANCE",
        description="Voxel size of this object's baked volume; 0: from its texture (its finest length: fur "
                    "strands, the top noise octave) and its field's voxels")
    bake_detail: FloatProperty(
        name="Bake Detail", default=BAKE_PARAMS["detail"].default, min=BAKE_PARAMS["detail"].lo,
        max=BAKE_PARAMS["detail"].hi, description="Voxels per finest length when the voxel size is 0 "
                                                   "(2: twice as fine, 8 times the voxels)")


class _Scene:
    """The scene-wide settings (``Scene.hypertexture``): camera, image, march, outputs."""
    # Rendering
    camera: EnumProperty(name="Camera", default="SCENE", items=[
        ("SCENE", "Scene Camera", "The scene's active camera (framed automatically if there is none)"),
        ("AUTO", "Automatic", "Frame the object and its soft region"),
    ])
    # A hard maximum beyond core's, so a size too large is refused with the limit and the
    # memory it needs (core.render.frame) instead of being clamped without a word.
    width: _prop("width", IMAGE_PARAMS["width"], max=1 << 20)
    height: _prop("height", IMAGE_PARAMS["height"], max=1 << 20)
    step: FloatProperty(name="Step (voxels)", default=0.0, min=0.0, max=MARCH_PARAMS["step_voxels"].hi,
                        description="Ray-marching step in voxels where the medium is; 0: the texture's own "
                                    "(fire and fur ask for finer)")
    stride: FloatProperty(name="Stride (voxels)", default=0.0, min=0.0, max=MARCH_PARAMS["stride_voxels"].hi,
                          description="The lattice rays walk, refined to the step where a sample has density "
                                      "(density narrower than this between two samples can be missed); "
                                      "0: the texture's own")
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
    output_path: StringProperty(name="Output File", subtype="FILE_PATH", default="", options=_PATH_OPTIONS,
                                description=f"Also write the image here ({' or '.join(extensions('image'))}); "
                                            "empty: image datablock only")
    vdb_path: StringProperty(name="VDB File", subtype="FILE_PATH", default="//hypertexture.vdb",
                             options=_PATH_OPTIONS,
                             description="Where baked volumes go, one per object with its name added "
                                         "(hypertexture_Suzanne.vdb); relative paths are relative to the .blend "
                                         "file (or to the temporary folder while it is unsaved)")
    bake_lighting: EnumProperty(name="Bake Lighting", default=BAKE_PARAMS["lighting"].default.upper(), items=[
        ("BAKED", "Baked", "Lit textures emit the add-on's own shading (the volume looks as the image does; "
                           "it still absorbs and shadows, but lamps do not light it)"),
        ("SCENE", "Scene Lamps", "Lit textures hold their albedo only and Cycles' lamps light them, as fog: "
                                 "physically lit, darker than the add-on's surface-like shading"),
    ])
    hide_source: BoolProperty(name="Hide Source in Renders", default=True,
                              description="After a bake, hide the source objects from renders: the Volume "
                                          "object takes their place, and a surface inside it would poke "
                                          "through the hypertexture (they stay visible in the viewport)")
    animation_output: EnumProperty(name="Animation Output", default="IMAGES", items=[
        ("IMAGES", "Images", "Numbered images at the scene's output path (####)"),
        ("VOLUMES", "Volumes", "A numbered VDB sequence next to the VDB file, and a Volume object playing it"),
    ])


CLASSES = []  # filled by build(): the property groups, in registration order


def build():
    """Generate the property groups from core's registries as they are now (``CLASSES``)."""
    start = _start_values()
    ops = {name: _group(f"HYPERTEXTURE_PG_op_{name}",
                        {k: _prop(k, op.params[k], start.get(f"{name}.{k}")) for k in op.shared})
           for name, op in OPS.items() if op.shared}
    clips = {name: _group(f"HYPERTEXTURE_PG_clip_{name}", {k: _prop(k, shape.params[k]) for k in shape.user})
             for name, shape in CLIP_SHAPES.items() if shape.user}
    ops_group = _group("HYPERTEXTURE_PG_ops", {n: PointerProperty(type=c) for n, c in ops.items()})
    clips_group = _group("HYPERTEXTURE_PG_clips", {n: PointerProperty(type=c) for n, c in clips.items()})
    items = [(n, n.replace("_", " ").title(), f"The {n} preset of core") for n in _presets.names()]
    generated = {
        "preset": EnumProperty(name="Preset", items=items, default=DEFAULT_PRESET, update=_load_preset_values),
        "other_preset": EnumProperty(name="Other Side", default="NONE", items=[
            ("NONE", "Bare Soft Object", "No texture on the other side: the soft object itself")] + items),
        "opacity": _prop("opacity", TEXTURE_PARAMS["opacity"], start.get("opacity")),
        "ops": PointerProperty(type=ops_group),
        "clip_shape": EnumProperty(name="Clip Shape", default="plane", items=[
            (n, shape.label or n.title(), shape.doc) for n, shape in CLIP_SHAPES.items()]),
        "clips": PointerProperty(type=clips_group),
    }
    look = _group("HypertextureObjectSettings", {**_Look.__annotations__, **generated})
    settings = _group("HypertextureSettings", dict(_Scene.__annotations__))
    CLASSES[:] = [*ops.values(), ops_group, *clips.values(), clips_group, look, settings]
    return settings


def saved_look(ht):
    """Object settings a file saved on the scene before they moved onto objects (ID
    properties the scene's group no longer declares), as plain values; parameters from
    before the operations' groups (``frequency``) go to every operation sharing the name."""
    look = set(CLASSES[-2].__annotations__)
    out = {}
    for key in ht.keys():
        value = ht[key]
        value = value.to_dict() if hasattr(value, "to_dict") else value
        if key == "ops":
            for name, values in value.items():
                out.setdefault("ops", {}).setdefault(name, {}).update(values)
        elif key in look:
            out[key] = value
        for name, op in OPS.items():
            if key in op.shared:
                out.setdefault("ops", {}).setdefault(name, {}).setdefault(key, value)
    return out


def apply_look(obj, look):
    """``saved_look`` values onto ``obj``'s own settings, which are then enabled."""
    for key, value in look.items():
        obj.hypertexture[key] = value
    obj.hypertexture.enabled = True


def forget_look(ht):
    """Remove what ``saved_look`` read from the scene's group."""
    look = set(CLASSES[-2].__annotations__)
    for key in [k for k in ht.keys() if k in look or any(k in op.shared for op in OPS.values())]:
        del ht[key]


@bpy.app.handlers.persistent
def migrate(_file=None):
    """Files saved while the settings lived on the scene and the selection was the source:
    the look goes onto the objects selected when the file was saved (the ones it was used
    with), or, for a volume file, onto a new empty; those objects are enabled. Where none
    was selected the saved settings wait, and the panel says to select the objects and
    press Apply Saved Settings (``HYPERTEXTURE_OT_apply_saved``)."""
    for scene in bpy.data.scenes:
        look = saved_look(scene.hypertexture)
        if not look or any(o.hypertexture.enabled for o in scene.objects):
            continue
        if look.get("source") == 1:  # the volume file (the second item then as now)
            empty = bpy.data.objects.new("Hypertexture Volume Source", None)
            scene.collection.objects.link(empty)
            targets = [empty]
        else:
            layer = scene.view_layers[0]
            clip = look.get("clip_object")
            targets = [o for o in scene.objects if o.select_get(view_layer=layer) and o != clip
                       and o.type in {"MESH", "CURVE", "SURFACE", "FONT", "META"}]
        if targets:
            for obj in targets:
                apply_look(obj, look)
            forget_look(scene.hypertexture)


def register():
    bpy.types.Object.hypertexture = PointerProperty(type=CLASSES[-2])
    bpy.types.Scene.hypertexture = PointerProperty(type=CLASSES[-1])
    bpy.app.handlers.load_post.append(migrate)


def unregister():
    if migrate in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(migrate)
    del bpy.types.Scene.hypertexture
    del bpy.types.Object.hypertexture
