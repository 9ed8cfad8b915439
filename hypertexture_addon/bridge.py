"""From Blender data to core's scene description (plain dicts and NumPy arrays).

``scene_dict(context)`` is the one place the properties map onto core: every object with
Hypertexture enabled, each with its own settings (``object_dict``), and the scene's. The
operators render what it returns through ``core.scene``, exactly as the command line would.
"""
import math

import bpy
import numpy as np

from ..core.description.control import CLIP_SHAPES, ClipObject
from ..core.description.schema import BAKE_PARAMS
from ..core.field import io
from ..core.scene import DEFAULT, FieldCache, two_sided
from ..core.texture import presets as _presets
from ..core.texture.chain import TEXTURE_PARAMS
from ..core.texture.operations import OPS
from ..core.texture.soft import check_radii
from .props import owner

# Fields are keyed by what they depend on (mesh data in world space, voxel size, band), so
# texture edits and animation frames reuse them across operator calls.
CACHE = FieldCache(capacity=6)


def mesh_arrays(obj, depsgraph):
    """World-space (vertices (n, 3) float64, triangles (m, 3) int64) of an evaluated mesh object."""
    ev = obj.evaluated_get(depsgraph)
    me = ev.to_mesh()
    try:
        me.calc_loop_triangles()
        v = np.empty(len(me.vertices) * 3, np.float32)
        me.vertices.foreach_get("co", v)
        f = np.empty(len(me.loop_triangles) * 3, np.int32)
        me.loop_triangles.foreach_get("vertices", f)
        m = np.array(ev.matrix_world, dtype=np.float64)
    finally:
        ev.to_mesh_clear()
    v = v.reshape(-1, 3).astype(np.float64) @ m[:3, :3].T + m[:3, 3]
    return v, f.reshape(-1, 3).astype(np.int64)


# Object types whose evaluated geometry is a mesh (a curve with a bevel or an extrusion,
# text, a surface, metaballs): Blender renders their faces, and so do we.
GEOMETRY = {"MESH", "CURVE", "SURFACE", "FONT", "META"}


def _a(word):
    return ("an " if word[:1] in "aeiou" else "a ") + word


def hypertextured(scene):
    """The scene's objects with Hypertexture enabled, by name (what renders and bakes,
    whatever is selected, so a saved file renders the same anywhere)."""
    return sorted((o for o in scene.objects if o.hypertexture.enabled), key=lambda o: o.name)


def object_mesh(obj, depsgraph):
    """An object's evaluated triangles in world space, with clear errors."""
    if obj.type not in GEOMETRY:
        raise ValueError(f"'{obj.name}' is {_a(obj.type.lower())}, not a mesh: hypertexture takes objects with "
                         "faces (meshes, curves with a bevel or an extrusion, text), or a volume file as the "
                         "object's Source")
    v, f = mesh_arrays(obj, depsgraph)
    if len(f) == 0:
        hint = " (give a curve a bevel depth or an extrusion)" if obj.type == "CURVE" else ""
        raise ValueError(f"'{obj.name}' has no faces: hypertexture needs a surface{hint}")
    return v, f


def _placement(obj):
    """A volume file's place: the object's location and uniform scale (core moves and
    scales a scan; it does not turn one)."""
    loc, rot, scale = obj.matrix_world.decompose()
    k = float(scale[0])
    even = all(math.isclose(k, float(x), rel_tol=1e-6) for x in scale)
    if abs(rot.angle) > 1e-6 or not even:
        raise ValueError(f"'{obj.name}' holds a volume file, which it can move and scale evenly but not turn or "
                         "stretch: clear its rotation and give it one scale on all axes")
    out = {}
    if k != 1.0:
        out["scale"] = k
    if any(loc):
        out["translate"] = [float(x) for x in loc]
    return out


def _source(context, obj, ht):
    if ht.source == "VOLUME":
        path = bpy.path.abspath(ht.volume_path)
        if not ht.volume_path:
            raise ValueError(f"'{obj.name}': its Source is a volume file: set the file (NRRD, or raw with its shape)")
        src = {"type": "volume", "path": path, "threshold": float(ht.threshold), "up": ht.volume_up,
               **_placement(obj)}
        if not io.is_nrrd(path):
            if min(ht.raw_shape) < 1:
                raise ValueError(f"'{obj.name}': a raw volume needs its shape (z, y, x): set Raw Shape, or use "
                                 "an NRRD file")
            src["raw"] = {"shape": list(ht.raw_shape), "dtype": ht.raw_dtype, "spacing": list(ht.raw_spacing)}
        return src
    v, f = object_mesh(obj, context.evaluated_depsgraph_get())
    return {"type": "mesh", "vertices": v, "faces": f}


def source_objects(objs):
    """Of the objects ``objs``, those whose surface is their source (a volume file's holder is not)."""
    return [o for o in objs if o.hypertexture.source == "OBJECT"]


def hide_sources(objs, settings):
    """After a bake: hide the source objects ``objs`` from renders (the Volume object takes
    their place; a surface inside it would poke through the flames), if the scene's
    ``settings`` say so. Returns the names hidden."""
    if not settings.hide_source:
        return []
    hidden = [o for o in objs if not o.hide_render]
    for o in hidden:
        o.hide_render = True
    return [o.name for o in hidden]


def _value(v, p):
    """A property's value as the Param declares it (Blender hands over floats and strings)."""
    if p.kind == "number":
        return float(v)
    if p.kind == "int":
        return int(v)
    if p.kind == "bool":
        return bool(v)
    if p.kind == "vec3":
        return [float(x) for x in v]
    return v


def _differs(mine, theirs):
    if isinstance(mine, list):
        return len(mine) != len(theirs) or any(_differs(a, float(b)) for a, b in zip(mine, theirs))
    if isinstance(mine, float) and isinstance(theirs, (int, float)) and not isinstance(theirs, bool):
        return not math.isclose(mine, float(theirs), rel_tol=1e-6, abs_tol=1e-9)
    return mine != theirs


def texture(name, ht):
    """A preset with the overrides that differ from its own values, keyed per operation."""
    tex = {"preset": name}
    for key, value in _presets.parameters(name).items():
        op, dot, param = key.partition(".")
        decl = OPS[op].params[param] if dot else TEXTURE_PARAMS[key]
        mine = _value(getattr(*owner(ht, key)), decl)
        if _differs(mine, value):
            if dot:
                tex.setdefault(op, {})[param] = mine
            else:
                tex[key] = mine
    return tex


def clip_object(obj, context):
    """A Blender object as the plain data clip shapes read (``core...control.ClipObject``)."""
    return ClipObject(obj.name, obj.type, np.array(obj.matrix_world, dtype=np.float64),
                      tuple(float(x) for x in obj.dimensions),
                      np.array([tuple(c) for c in obj.bound_box], dtype=np.float64), float(obj.empty_display_size),
                      lambda: mesh_arrays(obj, context.evaluated_depsgraph_get()))


def _own(ht):
    """The chosen clip shape's own parameters (those a user sets beside the object)."""
    shape = CLIP_SHAPES[ht.clip_shape]
    group = getattr(ht.clips, ht.clip_shape, None)
    own = {}
    for key in shape.user:
        value = _value(getattr(group, key), shape.params[key])
        own[key] = bpy.path.abspath(value) if shape.params[key].kind == "path" and value else value
    return own


def clip_active(ht):
    """Whether the settings clip: a shape that takes an object has one, a shape that does
    not has its own parameters set."""
    shape = CLIP_SHAPES[ht.clip_shape]
    if shape.needs_object:
        return ht.clip_object is not None
    return all(v not in ("", None) for v in _own(ht).values())


def clip_surface(ht, context):
    """The settings' clip as a core clip surface (world space), by the shape's adapter."""
    shape = CLIP_SHAPES[ht.clip_shape]
    obj = clip_object(ht.clip_object, context) if shape.needs_object else None
    return {"type": ht.clip_shape, **shape.from_object(obj, _own(ht))}


def camera_dict(cam_obj, width, height):
    """A Blender camera as core's camera (fov is vertical, as in core.render.march)."""
    m = cam_obj.matrix_world
    pos = np.array(m.translation, dtype=np.float64)
    fwd = -np.array(m.col[2][:3], dtype=np.float64)
    up = np.array(m.col[1][:3], dtype=np.float64)
    cam = cam_obj.data
    aspect = width / height
    if cam.type == "ORTHO":
        # ortho_scale spans the larger side (AUTO fit); core's size is the vertical extent.
        size = cam.ortho_scale / aspect if aspect >= 1 else cam.ortho_scale
        return {"type": "orthographic", "position": pos.tolist(), "target": (pos + fwd).tolist(),
                "up": up.tolist(), "size": float(size)}
    fit = cam.sensor_fit
    if fit == "VERTICAL" or (fit == "AUTO" and aspect < 1):
        sensor = cam.sensor_height if fit == "VERTICAL" else cam.sensor_width
        half_v = math.atan(sensor / 2 / cam.lens)
    else:
        half_v = math.atan(math.tan(math.atan(cam.sensor_width / 2 / cam.lens)) / aspect)
    return {"type": "perspective", "position": pos.tolist(), "target": (pos + fwd).tolist(),
            "up": up.tolist(), "fov": math.degrees(2 * half_v)}


def _field(ht):
    if ht.source == "VOLUME" and ht.volume_own_voxels:
        return {}  # the scan's own voxels
    return {"voxel_size": float(ht.voxel_size)} if ht.use_voxel_size else {"resolution": int(ht.resolution)}


def object_dict(context, obj):
    """One object of core's scene from its own settings (``Object.hypertexture``)."""
    ht = obj.hypertexture
    if ht.clip_object == obj and CLIP_SHAPES[ht.clip_shape].needs_object:
        raise ValueError(f"'{obj.name}' is its own clip object: clip it with another object (a plane, an empty)")
    entry = {"name": obj.name, "source": _source(context, obj, ht), "texture": texture(ht.preset, ht),
             "seed": int(ht.seed), "field": _field(ht)}
    if ht.texture_unit != "FEATURE":
        entry["unit"] = {"SIZE": "size", "WORLD": 1.0}[ht.texture_unit]
    if not ht.auto_radii:
        entry["r_inner"], entry["r_outer"] = check_radii(ht.r_inner, ht.r_outer)
    if clip_active(ht):
        # The panel's parameters belong to the main preset; the other side takes its preset as is.
        other = None if ht.other_preset == "NONE" else {"preset": ht.other_preset}
        entry["layers"] = two_sided(clip_surface(ht, context), other, ht.blend, ht.clip_invert)
    bake = {}
    if ht.bake_voxel_size > 0:
        bake["voxel_size"] = float(ht.bake_voxel_size)
    if ht.bake_detail != BAKE_PARAMS["detail"].default:
        bake["detail"] = float(ht.bake_detail)
    if bake:
        entry["bake"] = bake
    return entry


def scene_dict(context, objs=None):
    """Core's scene description at the current frame: the scene's settings, and every
    hypertextured object (or just ``objs``) with its own."""
    settings = context.scene.hypertexture
    objs = hypertextured(context.scene) if objs is None else objs
    if not objs:
        raise ValueError("No object has Hypertexture: pick an object and tick Hypertexture in the sidebar's "
                         "Hypertexture tab (or press Enable on Selected)")
    render = context.scene.render
    s = {"objects": [object_dict(context, o) for o in objs],
         "fps": render.fps / render.fps_base, "frame": float(context.scene.frame_current),
         "image": {"width": int(settings.width), "height": int(settings.height),
                   "background": None if settings.transparent else DEFAULT["image"]["background"]},
         "march": {"skip": bool(settings.skip), "jitter": bool(settings.jitter)}}
    if settings.step > 0:  # 0: the texture's own step
        s["march"]["step_voxels"] = float(settings.step)
    if settings.stride > 0:
        s["march"]["stride_voxels"] = float(settings.stride)
    if settings.adaptive_tolerance > 0:
        s["march"]["adaptive"] = {"tolerance": float(settings.adaptive_tolerance),
                                  "levels": int(settings.adaptive_levels)}
    cam = context.scene.camera
    if settings.camera == "SCENE" and cam is not None and cam.type == "CAMERA":
        s["camera"] = camera_dict(cam, settings.width, settings.height)
    sun = scene_sun(context)
    if sun is not None:
        s["light"] = {"direction": sun_direction(sun)}
    if settings.bake_lighting.lower() != BAKE_PARAMS["lighting"].default:
        s["bake"] = {"lighting": settings.bake_lighting.lower()}
    return s


def scene_sun(context):
    """The scene's strongest sun lamp that renders, or None."""
    suns = [o for o in context.scene.objects
            if o.type == "LIGHT" and o.data.type == "SUN" and not o.hide_render]
    return max(suns, key=lambda o: o.data.energy, default=None)


def sun_direction(obj):
    """Towards a sun lamp (core's light direction): a sun shines down its local -Z axis."""
    z = np.array(obj.matrix_world.col[2][:3], dtype=np.float64)
    return (z / np.linalg.norm(z)).tolist()
