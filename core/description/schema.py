"""The scene description's schema: defaults, merging and validation (the keys: docs/scene-format.md).

``validate(scene, frame)`` fills the defaults, checks every part and resolves the textures
(a preset with overrides, or a chain) into checked texture dicts: ``texture_resolved`` and
``layers_resolved``. Errors are ValueErrors naming the field and the allowed values.
"""
from __future__ import annotations

import copy

import numpy as np

from . import animation, objects
from ..field.sources import FIELD_RESOLUTION, check_source
from ..plugin import Param, check
from ..render.march import FOV
from ..render.pixels import check_adaptive
from ..texture import presets
from ..texture.chain import validate_texture
from ..texture.colour import LIGHT_PARAMS
from .control import BARE, validate_clip

IMAGE_PARAMS = {
    "width": Param(256, 1, 16384, kind="int", doc="pixels"),
    "height": Param(256, 1, 16384, kind="int", doc="pixels"),
}
FIELD_PARAMS = {
    "resolution": Param(FIELD_RESOLUTION, 8, 1024, kind="int",
                        doc="Voxels along the longest side of the field (object and soft region)"),
    "voxel_size": Param(None, 0, np.inf, doc="world units; instead of a resolution"),
}
TIME_PARAMS = {  # scene time: seconds = (frame - 1) / fps, so frame 1 is time 0
    "fps": Param(24.0, 1e-3, 1e4, doc="frames per second"),
    "frame": Param(1.0, -1e9, 1e9, doc="the frame shown when the scene is not animated"),
}
MARCH_PARAMS = {
    "step_voxels": Param(None, 0.01, 100, doc="the ray-marching step in voxels where the medium is "
                                              "(default: the texture's own)"),
    "stride_voxels": Param(None, 0.01, 100, doc="the march's lattice spacing in voxels, refined to the step "
                                                "where a sample shows density (default: the texture's own)"),
}
DEFAULT = {
    "source": {"type": "shape", "name": "dodecahedron"},
    "field": {},  # a mesh: FIELD_RESOLUTION; a volume: its own voxels unless given
    "texture": {"preset": "fire"},
    "image": {"width": IMAGE_PARAMS["width"].default, "height": IMAGE_PARAMS["height"].default,
              "background": [0.0015, 0.0015, 0.0023]},
    "march": {"skip": True, "jitter": True, "epsilon": 1e-3},
    "seed": 0,
}
KEYS = {"objects", "name", "source", "field", "unit", "r_inner", "r_outer", "texture", "layers", "camera", "light",
        "image", "march", "bake", "seed", "fps", "frame", "animation"}
BAKE_PARAMS = {  # a baked volume's voxels (core.output.bake)
    "voxel_size": Param(0.0, 0, 1e9, doc="world units; 0: from the texture's finest length"),
    "detail": Param(1.0, 0.05, 16, doc="voxels per finest length, when voxel_size is 0"),
    "memory": Param(0.0, 0, 1e6, doc="most memory a bake may take, GiB; 0: three quarters of what is free"),
    "lighting": Param("baked", kind="choice", choices=("baked", "scene"),
                      doc="lit textures: 'baked' emits core's own shading (the image as rendered); "
                          "'scene' holds the albedo only, for the volume renderer's lamps to light"),
}
_WHOLE = ("source", "texture", "camera", "layers")  # replaced as a whole, never merged key by key


def default_scene():
    return copy.deepcopy(DEFAULT)


def merge(base, over):
    """``over`` on top of ``base``, dicts merged key by key except the ``_WHOLE`` parts."""
    out = copy.deepcopy(base)
    for k, v in (over or {}).items():
        if isinstance(v, dict) and isinstance(out.get(k), dict) and k not in _WHOLE:
            out[k] = merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def resolve_texture(tex):
    """A texture spec (preset name with overrides, or a full chain) -> a checked texture dict."""
    if tex is None:
        tex = BARE
    if not isinstance(tex, dict):
        raise ValueError(f"a texture must be a dict (a preset name with overrides, or a chain), got {tex!r}")
    if "preset" in tex:
        over = {k: v for k, v in tex.items() if k != "preset"}
        return validate_texture(presets.load(tex["preset"], **over))
    return validate_texture(tex)


def _validate_layers(layers):
    if not isinstance(layers, list):
        raise ValueError("layers must be a list of {texture, clip, blend} objects")
    out = []
    for i, layer in enumerate(layers):
        if not isinstance(layer, dict) or "clip" not in layer:
            raise ValueError(f"layers[{i}] must be an object with a 'clip' surface (and a texture, a blend width)")
        unknown = set(layer) - {"texture", "clip", "blend"}
        if unknown:
            raise ValueError(f"layers[{i}]: unknown key(s) {sorted(unknown)}; known: blend, clip, texture")
        validate_clip(layer["clip"])
        try:
            width = float(layer.get("blend", 0.0))
        except (TypeError, ValueError):
            width = np.nan
        if not (np.isfinite(width) and width >= 0):
            raise ValueError(f"layers[{i}].blend must be a width >= 0 in world units (0: a hard clip), "
                             f"got {layer.get('blend')!r}")
        out.append(resolve_texture(layer.get("texture")))
    return out


def _validate_camera(cam):
    if not isinstance(cam, dict):
        raise ValueError("camera must be an object with position and target")
    if cam.get("type", "perspective") not in ("perspective", "orthographic"):
        raise ValueError(f"camera.type must be 'perspective' or 'orthographic', got {cam.get('type')!r}")
    for key in ("position", "target") + (("up",) if "up" in cam else ()):
        v = cam.get(key)
        if not (isinstance(v, (list, tuple)) and len(v) == 3 and all(np.isfinite(float(x)) for x in v)):
            raise ValueError(f"camera.{key} must be 3 finite numbers (x, y, z), got {v!r}")
    if not 0 < float(cam.get("fov", FOV)) < 180:
        raise ValueError(f"camera.fov must lie in (0, 180) degrees, got {cam.get('fov')}")


def _validate_light(light):
    if not isinstance(light, dict):
        raise ValueError("light must be an object (direction, ambient, rgb, normals)")
    full = check(LIGHT_PARAMS, light, "light")
    if not np.linalg.norm(full["direction"]) > 0:
        raise ValueError(f"light: 'direction' must not be zero, got {light.get('direction')!r}")


def _validate_unit(unit):
    if unit in ("feature", "size"):
        return
    try:
        ok = float(unit) > 0 and np.isfinite(float(unit)) and not isinstance(unit, bool)
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"unit must be 'feature' (the object's feature size, the default), 'size' (its largest "
                         f"side) or a length > 0 in world units, got {unit!r}")


def _validate_view(s):
    """The scene-wide settings: image, march, camera, light."""
    img = s["image"]
    for key, p in IMAGE_PARAMS.items():
        v = img.get(key)
        if isinstance(v, bool) or not isinstance(v, int) or not p.lo <= v <= p.hi:
            raise ValueError(f"image.{key} must be a whole number from {p.lo} to {p.hi}, got {v!r}")
    m = s["march"]
    for key in ("step", "stride"):
        if m.get(key) is not None and not float(m[key]) > 0:
            raise ValueError(f"march.{key} must be > 0 (world units), got {m[key]}")
    for key in ("step_voxels", "stride_voxels"):
        sv = MARCH_PARAMS[key]
        if m.get(key) is not None and not sv.lo <= float(m[key]) <= sv.hi:
            raise ValueError(f"march.{key} must lie in [{sv.lo}, {sv.hi}] (voxels), got {m[key]}")
    if not 0 < float(m.get("epsilon", 1e-3)) < 1:
        raise ValueError(f"march.epsilon must lie in (0, 1), got {m.get('epsilon')}")
    check_adaptive(m.get("adaptive"))
    check(TIME_PARAMS, {k: s[k] for k in TIME_PARAMS if k in s}, "scene")
    if s.get("camera") is not None:
        _validate_camera(s["camera"])
    if s.get("light") is not None:
        _validate_light(s["light"])


def _validate_object(s):
    """An object's own settings: its source, texture unit, field and bake."""
    check_source(s["source"])
    _validate_unit(s.get("unit", "feature"))
    f = s["field"]
    if not isinstance(f, dict):
        raise ValueError(f"field must be an object (resolution or voxel_size), got {f!r}")
    if "voxel_size" in f and not (float(f["voxel_size"]) > 0):
        raise ValueError(f"field.voxel_size must be > 0, got {f['voxel_size']}")
    res = FIELD_PARAMS["resolution"]
    if "voxel_size" not in f and not (res.lo <= int(f.get("resolution", res.default)) <= res.hi):
        raise ValueError(f"field.resolution must be from {res.lo} to {res.hi}, got {f.get('resolution')}")
    b = s.get("bake", {})
    if not isinstance(b, dict) or set(b) - set(BAKE_PARAMS):
        raise ValueError(f"bake must be an object with keys {sorted(BAKE_PARAMS)}, got {b!r}")
    s["bake"] = check(BAKE_PARAMS, b, "bake")


def scene_time(s, frame=None):
    """Scene seconds at ``frame`` (else the scene's own ``frame``): (frame - 1) / fps."""
    times = check(TIME_PARAMS, {k: s[k] for k in TIME_PARAMS if k in s}, "scene")
    return (float(times["frame"] if frame is None else frame) - 1.0) / times["fps"]


def static(scene):
    """The scene without its animation."""
    return {k: v for k, v in scene.items() if k != "animation"}


def _validate_objects(scene, frame):
    """A scene of several objects: its scene-wide settings, then each object's scene
    (``core.description.objects.split``) checked alone, errors naming the object."""
    parts = objects.split(scene)
    _validate_view(merge(DEFAULT, {k: v for k, v in static(scene).items() if k != "objects"}))
    names, checked = [], []
    for i, (name, own) in enumerate(parts):
        try:
            checked.append(validate(own, frame))
        except ValueError as e:
            raise ValueError(f"objects[{i}] ({name}): {e}") from None
        names.append(name)
    first = checked[0]
    return {**{k: first[k] for k in ("image", "march", "seed", "time") if k in first},
            **{k: first.get(k) for k in ("camera", "light")}, "objects": checked, "names": names}


def validate(scene, frame=None):
    """Fill defaults and check a scene (at ``frame``, if animated); raises ValueError naming the bad field.

    A scene of several objects (``objects``) gives the scene-wide settings (image, march,
    seed, camera, light) with ``objects``, each object's own checked scene, and ``names``."""
    if not isinstance(scene, dict):
        raise ValueError(f"a scene must be a JSON object (dict), got {type(scene).__name__}")
    unknown = set(scene) - KEYS
    if unknown:
        raise ValueError(f"unknown scene key(s) {sorted(unknown)}; known: {sorted(KEYS)}")
    if objects.is_multi(scene):
        return _validate_objects(scene, frame)
    if scene.get("animation"):
        start, _ = animation.validate_animation(scene["animation"], merge(DEFAULT, static(scene)))
        scene = animation.scene_at(merge(DEFAULT, scene), start if frame is None else frame)
    s = merge(DEFAULT, static(scene))
    _validate_view(s)
    _validate_object(s)
    s["time"] = scene_time(s, frame)
    s["texture_resolved"] = resolve_texture(s["texture"])
    s["layers_resolved"] = _validate_layers(s.get("layers", []))
    return s
