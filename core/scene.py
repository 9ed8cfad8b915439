"""The scene description: one JSON-serialisable dict from source to image, and ``render``.

    {
      "source": {"type": "shape", "name": "dodecahedron"}          # or
                {"type": "mesh", "path": "pawn.obj"}                # OBJ, OFF, STL (PLY via trimesh)
                {"type": "mesh", "vertices": [[x, y, z], ...], "faces": [[i, j, k], ...]}
                {"type": "volume", "path": "head.nhdr", "threshold": 150.5, "isotropic": false},
                {"type": "volume", "path": "head.raw", "threshold": 0.5,
                 "raw": {"shape": [z, y, x], "dtype": "uint8", "spacing": [dz, dy, dx]}},
      "field": {"resolution": 96} | {"voxel_size": 0.02},        # voxels along the longest side
      "r_inner": 0.0, "r_outer": 0.15,                            # world units (default: from size)
      "texture": {"preset": "fire", "frequency": 3.0, ...} | {"chain": [...], "colour": {...}},
                 # texture lengths (amplitude, 1/frequency) are in object units: largest side = 1
      "layers": [{"texture": {...}, "clip": {"type": "plane", "normal": [0, 0, 1], "offset": 0,
                  "invert": false}, "blend": 0.1}],            # over "texture", in order (core.control)
      "camera": {"type": "perspective", "position": [...], "target": [...], "up": [0, 0, 1], "fov": 40},
      "light": {"direction": [-0.4, -0.6, 0.7], "ambient": 0.25, "normals": "density"},
                 # normals: "density" (-grad D, 3 more evaluations per lit sample) or "field"
      "image": {"width": 256, "height": 256, "background": [0.02, 0.02, 0.03]},   # null: transparent
      "march": {"step": null, "skip": true, "jitter": true, "epsilon": 0.001},     # step: world units
                 # (or "step_voxels"; default: the texture's own, about one voxel)
      "seed": 0,
      "animation": {"frames": [1, 24], "tracks": [{"path": "texture.frequency",
                    "keys": [[1, 1.0], [24, 4.0]], "interpolation": "linear"}]}
    }

Everything is optional; missing parts take the defaults above (the built-in default scene
is a fire hypertexture on a dodecahedron). A layer's texture of ``{"chain": []}`` is the
bare soft object; ``blend`` is a width in world units (0: a hard clip). The distance field
is computed only within the band the textures can reach: r_outer plus the largest
displacement of any texture in any frame, so every frame of an animation shares one field
(and one automatic camera). Inline mesh arrays may be NumPy arrays when the scene is built
in memory (the Blender add-on does so); files hold lists.
"""
from __future__ import annotations

import copy
import hashlib
import json
import os
import time
from collections import OrderedDict
from dataclasses import dataclass, field as _dc_field

import numpy as np

from . import control, presets
from .grid import Grid, swept_minimum
from .march import camera_rays, march, ray_box
from .soft import check_radii
from .texture import displacement_bound, displacement_box, fur_reach, make_sampler, validate_texture

DEFAULT = {
    "source": {"type": "shape", "name": "dodecahedron"},
    "field": {"resolution": 96},
    "texture": {"preset": "fire"},
    "image": {"width": 256, "height": 256, "background": [0.02, 0.02, 0.03]},
    "march": {"skip": True, "jitter": True, "epsilon": 1e-3},
    "seed": 0,
}
_KEYS = {"source", "field", "r_inner", "r_outer", "texture", "layers", "camera", "light", "image",
         "march", "seed", "animation"}
BARE = {"chain": []}  # the soft object itself, untextured


def default_scene():
    return copy.deepcopy(DEFAULT)


_WHOLE = ("source", "texture", "camera", "layers")  # replaced as a whole, never merged key by key


def _merge(base, over):
    out = copy.deepcopy(base)
    for k, v in (over or {}).items():
        if isinstance(v, dict) and isinstance(out.get(k), dict) and k not in _WHOLE:
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def resolve_texture(tex):
    """A texture spec (preset name with overrides, or a full chain) -> a full texture dict."""
    if tex is None:
        tex = BARE
    if not isinstance(tex, dict):
        raise ValueError(f"a texture must be a dict (a preset name with overrides, or a chain), got {tex!r}")
    if "preset" in tex:
        over = {k: v for k, v in tex.items() if k != "preset"}
        return validate_texture(presets.load(tex["preset"], **over))
    return validate_texture(copy.deepcopy(tex))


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
        control.validate_clip(layer["clip"])
        try:
            width = float(layer.get("blend", 0.0))
        except (TypeError, ValueError):
            width = np.nan
        if not (np.isfinite(width) and width >= 0):
            raise ValueError(f"layers[{i}].blend must be a width >= 0 in world units (0: a hard clip), "
                             f"got {layer.get('blend')!r}")
        out.append(resolve_texture(layer.get("texture")))
    return out


def validate(scene, frame=None):
    """Fill defaults and check a scene (at ``frame``, if animated); raises ValueError naming the bad field."""
    if not isinstance(scene, dict):
        raise ValueError(f"a scene must be a JSON object (dict), got {type(scene).__name__}")
    unknown = set(scene) - _KEYS
    if unknown:
        raise ValueError(f"unknown scene key(s) {sorted(unknown)}; known: {sorted(_KEYS)}")
    if scene.get("animation"):
        start, _ = control.validate_animation(scene["animation"], _merge(DEFAULT, _static(scene)))
        scene = control.scene_at(_merge(DEFAULT, scene), start if frame is None else frame)
    s = _merge(DEFAULT, _static(scene))
    src = s["source"]
    if src.get("type") not in ("shape", "mesh", "volume"):
        raise ValueError(f"source.type must be 'shape', 'mesh' or 'volume', got {src.get('type')!r}")
    if src["type"] == "mesh" and not src.get("path") and src.get("vertices") is None:
        raise ValueError("a mesh source needs a 'path' or 'vertices' and 'faces'")
    if src["type"] == "volume" and not src.get("path"):
        raise ValueError("source.path is required for a volume source")
    if src["type"] == "volume" and src.get("threshold") is None:
        raise ValueError("source.threshold is required for a volume source")
    img = s["image"]
    for key in ("width", "height"):
        v = img.get(key)
        if not isinstance(v, int) or not 1 <= v <= 16384:
            raise ValueError(f"image.{key} must be a whole number from 1 to 16384, got {v!r}")
    f = s["field"]
    if "voxel_size" in f and not (float(f["voxel_size"]) > 0):
        raise ValueError(f"field.voxel_size must be > 0, got {f['voxel_size']}")
    if "voxel_size" not in f and not (8 <= int(f.get("resolution", 96)) <= 1024):
        raise ValueError(f"field.resolution must be from 8 to 1024, got {f.get('resolution')}")
    m = s["march"]
    if m.get("step") is not None and not float(m["step"]) > 0:
        raise ValueError(f"march.step must be > 0 (world units), got {m['step']}")
    if m.get("step_voxels") is not None and not 0.01 <= float(m["step_voxels"]) <= 100:
        raise ValueError(f"march.step_voxels must lie in [0.01, 100] (voxels), got {m['step_voxels']}")
    if not 0 < float(m.get("epsilon", 1e-3)) < 1:
        raise ValueError(f"march.epsilon must lie in (0, 1), got {m.get('epsilon')}")
    cam = s.get("camera")
    if cam is not None:
        if not isinstance(cam, dict):
            raise ValueError("camera must be an object with position and target")
        if cam.get("type", "perspective") not in ("perspective", "orthographic"):
            raise ValueError(f"camera.type must be 'perspective' or 'orthographic', got {cam.get('type')!r}")
        for key in ("position", "target") + (("up",) if "up" in cam else ()):
            v = cam.get(key)
            if not (isinstance(v, (list, tuple)) and len(v) == 3 and all(np.isfinite(float(x)) for x in v)):
                raise ValueError(f"camera.{key} must be 3 finite numbers (x, y, z), got {v!r}")
        if not 0 < float(cam.get("fov", 40.0)) < 180:
            raise ValueError(f"camera.fov must lie in (0, 180) degrees, got {cam.get('fov')}")
    light = s.get("light")
    if light is not None:
        if not isinstance(light, dict):
            raise ValueError("light must be an object (direction, ambient, rgb, normals)")
        if light.get("normals", "density") not in ("density", "field"):
            raise ValueError(f"light.normals must be 'density' or 'field', got {light.get('normals')!r}")
        d = np.asarray(light.get("direction", (-0.4, -0.6, 0.7)), dtype=np.float64)
        if d.shape != (3,) or not np.all(np.isfinite(d)) or not np.linalg.norm(d) > 0:
            raise ValueError(f"light.direction must be 3 finite numbers, not all 0, got {light.get('direction')!r}")
        if not 0 <= float(light.get("ambient", 0.25)) <= 1:
            raise ValueError(f"light.ambient must lie in [0, 1], got {light.get('ambient')}")
    s["texture_resolved"] = resolve_texture(s["texture"])
    s["layers_resolved"] = _validate_layers(s.get("layers", []))
    return s


def _static(scene):
    return {k: v for k, v in scene.items() if k != "animation"}


# ---- sources and fields ------------------------------------------------------------------

class FieldCache:
    """Loaded sources, distance fields and clip fields, keyed by what they depend on.

    A key holds the source (file path with its size and modification time, or a hash of
    inline arrays), the voxel size and the band; nothing else changes a field, so texture
    edits and animation frames reuse it. Keeps the ``capacity`` most recent entries.
    """

    def __init__(self, capacity=8):
        self.capacity = capacity
        self._items = OrderedDict()
        self._small = OrderedDict()
        self.hits = self.misses = 0

    def memo(self, key, make):
        """Small derived values (an animation's reach): kept apart, so they never evict a field."""
        if key not in self._small:
            self._small[key] = make()
            while len(self._small) > 64:
                self._small.popitem(last=False)
        return self._small[key]

    def get(self, key, make):
        if key in self._items:
            self._items.move_to_end(key)
            self.hits += 1
            return self._items[key]
        self.misses += 1
        value = make()
        self._items[key] = value
        while len(self._items) > self.capacity:
            self._items.popitem(last=False)
        return value


def _fingerprint(obj):
    """A stable key for a source or clip dict: files by path, size and mtime; arrays by hash."""
    def enc(v):
        if isinstance(v, dict):
            return {k: enc(x) for k, x in sorted(v.items())}
        if isinstance(v, (list, tuple)) and len(v) > 16:
            v = np.asarray(v)
        if isinstance(v, np.ndarray):
            a = np.ascontiguousarray(v)
            return f"array{a.shape}{a.dtype}:{hashlib.sha1(a.view(np.uint8)).hexdigest()}"
        if isinstance(v, (list, tuple)):
            return [enc(x) for x in v]
        return v
    out = enc(obj)
    if isinstance(obj, dict) and obj.get("path"):
        try:
            st = os.stat(obj["path"])
            out["_file"] = [st.st_size, st.st_mtime_ns]
        except OSError:
            pass
    return json.dumps(out, sort_keys=True, default=str)


def _mesh_arrays(src, what):
    from . import io
    if src.get("path"):
        return io.read_mesh(src["path"])
    if src.get("faces") is None:
        raise ValueError(f"{what}: inline 'vertices' need 'faces' too")
    return np.asarray(src["vertices"], dtype=np.float64), np.asarray(src["faces"])


def _load_source(src):
    """(kind, payload, lo, hi): ('mesh', (V, F)) or ('volume', Grid), and the object's box."""
    from . import io, shapes
    from .distance import segment
    if src["type"] == "shape":
        name = src.get("name", "dodecahedron")
        makers = {"dodecahedron": shapes.dodecahedron, "icosphere": lambda: shapes.icosphere(3),
                  "box": shapes.box_mesh}
        if name not in makers:
            raise ValueError(f"source.name must be one of {sorted(makers)}, got {name!r}")
        kind, data = "mesh", makers[name]()
    elif src["type"] == "mesh":
        kind, data = "mesh", _mesh_arrays(src, "source")
    else:
        g = io.read_volume(src["path"], **(src.get("raw") or {}))
        if src.get("isotropic"):
            g = Grid(g.values, (1.0, 1.0, 1.0), g.origin)
        kind, data = "volume", g
    if kind == "mesh":
        from .mesh import check_mesh
        v = check_mesh(*data)[0]
        return kind, data, v.min(axis=0), v.max(axis=0)
    idx = np.argwhere(segment(data.values, src["threshold"]))
    if idx.size == 0:
        raise ValueError("source.threshold leaves no object voxels in the volume")
    lo, hi = data.index_to_world(idx.min(axis=0)), data.index_to_world(idx.max(axis=0))
    return kind, data, np.minimum(lo, hi), np.maximum(lo, hi)


@dataclass
class Field:
    """A distance field built for a scene (``build_field``), reusable across renders.

    ``reach``: r_outer plus the largest displacement it was built for (the band is wider);
    ``view``: the box the automatic camera frames; ``size``: the object's largest side (the
    texture's object unit); ``box``: the object's own bounds.
    """
    grid: Grid
    size: float
    reach: float
    view: tuple
    box: tuple
    memo: dict = _dc_field(default_factory=dict, repr=False)


def _radii(s, size):
    r_inner = float(s.get("r_inner", 0.0))
    # Default soft region: the texture's own (object units), else 12 % of the object's size.
    r_outer = float(s.get("r_outer", r_inner + float(s["texture_resolved"].get("r_outer", 0.12)) * size))
    return check_radii(r_inner, r_outer)


def _textures(s, size):
    """World-scaled textures: the base, then each layer's."""
    return [_to_world(s["texture_resolved"], size)] + [_to_world(t, size) for t in s["layers_resolved"]]


def _reach(s, size):
    """(reach of the texture, reach the camera frames, distance up to which it reads d exactly)."""
    r_inner, r_outer = _radii(s, size)
    texs = _textures(s, size)
    amax = max(displacement_bound(t) for t in texs)
    fur = max([fur_reach(st) for t in texs for st in t.get("chain", []) if st["op"] == "fur"], default=0.0)
    return r_outer + amax, r_outer + 0.5 * amax, max(r_outer, fur)


def build_field(s, cache=None, reach=None):
    """The distance field (a ``Field``) of a validated scene, exact within the band it needs.

    ``reach``: (band reach, framing reach, exact reach) to build for instead of the scene's
    own (``_reach``), e.g. the largest over an animation. Reuse the result as
    ``render(scene, field=...)``.
    """
    from .distance import distance_field
    from .mesh import mesh_distance_field
    cache = cache if cache is not None else FieldCache(capacity=2)
    skey = _fingerprint(s["source"])
    kind, data, lo, hi = cache.get(("source", skey), lambda: _load_source(s["source"]))
    size = float((hi - lo).max())
    reach, frame_reach, r_exact = reach if reach is not None else _reach(s, size)
    f = s["field"]
    if kind == "volume":
        h = float(data.spacing.min())  # a volume brings its own voxels
    else:
        h = float(f["voxel_size"]) if "voxel_size" in f else (size + 2 * reach) / int(f.get("resolution", 96))
    # The grid reaches a few voxels beyond the reach, so empty-space skipping has room to see
    # (see render). Mesh distances are exact only where the soft object reads them (r_outer,
    # or a fur filament's extent, plus the cells trilinear lookups and normals touch); beyond,
    # a lower bound serves skipping.
    band = reach + 8 * h
    if kind == "mesh":
        exact = max(r_exact, 0.0) + 3 * float(np.sqrt(3.0)) * h
        pad = np.full(3, band)
        grid = cache.get(("field", skey, h, band, exact), lambda: mesh_distance_field(
            data[0], data[1], h, min(exact, band), bounds=(lo - pad, hi + pad), far="edt"))
    else:
        grid = cache.get(("field", skey, band),
                         lambda: distance_field(data, s["source"]["threshold"], band=band))
    glo, ghi = grid.bounds()
    c, half = (glo + ghi) / 2, (ghi - glo) / 2
    pad = np.maximum(half - frame_reach, (ghi - glo) * 0.25)
    return Field(grid, size, reach, (c - pad, c + pad), (lo, hi))


def _scene_reach(scene, s, field_size):
    """(band, framing) reach of a scene: over all its frames when it is animated."""
    if not scene.get("animation"):
        return _reach(s, field_size)
    out = [_reach(validate(scene, fr), field_size) for fr in control.frames(scene)]
    return tuple(max(r[i] for r in out) for i in range(3))


def _to_world(tex, size):
    """Texture lengths are in object units (the object's largest side = 1): scale them."""
    tex = copy.deepcopy(tex)
    for st in tex.get("chain", []):
        if st["op"] == "warp":
            st["amplitude"] = float(st.get("amplitude", 0.1)) * size
            st["frequency"] = float(st.get("frequency", 1.0)) / size
        elif st["op"] == "fur":
            for key in ("spacing", "length", "radius"):
                st[key] = float(st.get(key, {"spacing": 0.03, "length": 0.1, "radius": 0.006}[key])) * size
            st["curl"] = float(st.get("curl", 0.0)) / size
        elif st["op"] == "sine":
            st["frequency"] = float(st.get("frequency", 1.0)) / size
    col = tex.get("colour", {})
    if col.get("model") == "bozo":
        col["frequency"] = float(col.get("frequency", 1.0)) / size
    return tex


def _auto_camera(lo, hi):
    c = (lo + hi) / 2
    radius = float(np.linalg.norm(hi - lo)) / 2
    d = np.array([0.55, -1.0, 0.45])
    d /= np.linalg.norm(d)
    fov = 35.0
    dist = radius / np.sin(np.radians(fov) / 2) * 1.02
    return {"type": "perspective", "position": (c + d * dist).tolist(), "target": c.tolist(),
            "up": [0.0, 0.0, 1.0], "fov": fov}


def _jitter(n, seed):
    """Deterministic per-pixel offsets in [0, 1): an integer hash of (pixel, seed)."""
    with np.errstate(over="ignore"):  # wrapping multiplication is the point of the hash
        return _mix(np.arange(n, dtype=np.uint64) + np.uint64(seed % (1 << 32)) * np.uint64(0x9E3779B97F4A7C15))


def _mix(x):
    x ^= x >> np.uint64(33)
    x *= np.uint64(0xFF51AFD7ED558CCD)
    x ^= x >> np.uint64(33)
    x *= np.uint64(0xC4CEB9FE1A85EC53)
    x ^= x >> np.uint64(33)
    return (x >> np.uint64(11)).astype(np.float64) / float(1 << 53)


def _clip_weight(layer, fld, cache, what):
    """p -> layer weight in [0, 1] for one layer's clip surface and blend width."""
    surf = layer["clip"]
    width = float(layer.get("blend", 0.0))
    grid = fld.grid
    if surf["type"] in ("plane", "sphere", "box"):
        def dist(p):
            return control.analytic_distance(surf, p)
    else:
        h = float(grid.spacing.min())
        if surf["type"] == "mesh":
            from .mesh import mesh_distance_field
            band = width / 2 + 3 * h  # exact where the blend needs it; beyond, the sign
            key = ("clip", _fingerprint({k: v for k, v in surf.items() if k != "invert"}),
                   tuple(np.round(grid.origin, 9)), grid.shape, h, band)
            clip = cache.get(key, lambda: mesh_distance_field(
                *_mesh_arrays(surf, what), h, band,
                bounds=grid.bounds(), shape=grid.shape))
        else:
            from . import io
            clip = cache.get(("clip", _fingerprint(surf)), lambda: io.read_volume(surf["path"]))
            lo, hi = fld.box
            control.check_covers(clip, lo - fld.reach, hi + fld.reach, what)

        def dist(p):
            return control.grid_distance(clip, p)
    invert = bool(surf.get("invert", False))

    def weight(p):
        w = control.blend_weight(np.nan_to_num(dist(p), nan=-np.inf), width)
        return 1.0 - w if invert else w
    return weight


class Cancelled(Exception):
    """Raised by a progress callback to stop a render or bake; nothing is returned or written."""


@dataclass
class _Medium:
    """What render and bake share for one frame: the field, the sampler, the skip bound."""
    s: dict
    field: Field
    sample: object
    skip: object
    sigma: float
    step: float
    r_inner: float
    r_outer: float
    amax: float
    t_field: float


def _medium(scene, frame, field, cache, light=None):
    s = validate(scene, frame)
    t0 = time.perf_counter()
    if field is None:
        kind, data, lo, hi = cache.get(("source", _fingerprint(s["source"])), lambda: _load_source(s["source"]))
        size = float((hi - lo).max())
        # Every frame of an animation needs the same reach (all frames'): find it once.
        reach = cache.memo(("reach", _fingerprint(scene), size), lambda: _scene_reach(scene, s, size))
        field = build_field(s, cache, reach)
    t_field = time.perf_counter() - t0
    grid = field.grid
    r_inner, r_outer = _radii(s, field.size)
    texs = _textures(s, field.size)
    amax = max(displacement_bound(t) for t in texs)
    if r_outer + amax > field.reach * (1 + 1e-9):
        raise ValueError(f"the field given was built for a reach of {field.reach:.4g} but this scene needs "
                         f"{r_outer + amax:.4g} (r_outer + displacement): build it for this scene")
    h = float(grid.spacing.min())
    m = s["march"]
    # Default step: the texture's own (in voxels; fine detail such as fur asks for less), else one voxel.
    if m.get("step") is not None:
        step = float(m["step"])
    elif m.get("step_voxels") is not None:
        step = float(m["step_voxels"]) * h
    else:
        step = min(float(t.get("step", 1.0)) for t in texs) * h

    def distance(p):
        return grid.sample(p)

    def gradient(p):
        e = 0.5 * h
        g = np.empty_like(p)
        for i in range(3):
            dp = np.zeros(3)
            dp[i] = e
            a, b = grid.sample(p + dp), grid.sample(p - dp)
            g[:, i] = np.nan_to_num(a - b) / (2 * e)
        return g

    seed = int(s.get("seed", 0))
    light = light if light is not None else s.get("light")
    normal_step = 0.5 * h if (light or {}).get("normals", "density") == "density" else None

    def sampler(t):
        return make_sampler(t, distance, gradient, r_inner, r_outer, light, seed, normal_step)

    def sigma(t):
        return float(t.get("opacity", 8.0)) / (r_outer - r_inner)

    sample = sampler(texs[0])
    if s.get("layers"):
        layers = [(_clip_weight(layer, field, cache, f"layers[{i}].clip"), sampler(t), sigma(t))
                  for i, (layer, t) in enumerate(zip(s["layers"], texs[1:]))]
        sample = control.layered_sampler(sample, sigma(texs[0]), layers)
    # Skipping (Hart 1996). D(p) > 0 needs the trilinear field below r_outer at q = p + b for
    # an offset b in the textures' displacement box B, so at a grid corner c of q's cell,
    # which is exact there; d is 1-Lipschitz, so for |x - p| <= t some point of p + B
    # (widened by a cell) lies within r_outer + t of the surface. ``swept_minimum`` G holds,
    # at each voxel, the minimum of the field over that box widened by three cells in all
    # (the cells of p, of p + b and of its nearest voxel), so every such point y has
    # d(y) >= G - |h| (|h| the cell diagonal), at all corners of p's cell and hence at their
    # trilinear mean. Jumping t <= G(p) - |h| - r_outer is therefore safe.
    boxes = [displacement_box(t) for t in texs]
    key = (tuple(np.min([b[0] for b in boxes], axis=0)), tuple(np.max([b[1] for b in boxes], axis=0)))
    slack = float(np.linalg.norm(grid.spacing))

    def skip(p):
        if key not in field.memo:
            field.memo[key] = swept_minimum(grid, key[0], key[1])
        d = field.memo[key].sample(p)
        return np.where(np.isnan(d), 0.0, d - r_outer - slack)

    return _Medium(s, field, sample, skip, sigma(texs[0]), step, r_inner, r_outer, amax, t_field)


def render(scene, field=None, frame=None, cache=None, progress=None):
    """Render a scene dict (at ``frame``, if animated). Returns (rgba float32 (H, W, 4), info dict).

    ``field``: an optional ``build_field`` result to reuse (same source and field settings,
    built for at least this scene's reach); ``cache``: a ``FieldCache`` shared between calls,
    so fields are built once per source, voxel size and band; ``progress(fraction)`` is
    called as rays finish and may raise ``Cancelled``.
    """
    cache = cache if cache is not None else FieldCache(capacity=4)
    md = _medium(scene, frame, field, cache)
    s, grid = md.s, md.field.grid
    m = s["march"]
    lo, hi = grid.bounds()
    cam = s.get("camera") or _auto_camera(*md.field.view)
    W, H = s["image"]["width"], s["image"]["height"]
    org, dirs = camera_rays(cam, W, H)
    tn, tf = ray_box(org, dirs, lo, hi)
    jit = _jitter(W * H, int(s.get("seed", 0))) if m.get("jitter", True) else None
    t1 = time.perf_counter()
    rgba, stats = march(org, dirs, tn, tf, md.sample, md.step, md.skip if m.get("skip", True) else None, jit,
                        float(m.get("epsilon", 1e-3)), md.sigma, progress=progress)
    t_march = time.perf_counter() - t1
    img = rgba.reshape(H, W, 4)
    bg = s["image"].get("background")
    if bg is not None:
        img = img.copy()
        img[..., :3] += (1.0 - img[..., 3:4]) * np.asarray(bg, dtype=np.float64)
        img[..., 3] = 1.0
    else:  # straight alpha for files
        a = img[..., 3:4]
        img = np.concatenate([np.where(a > 0, img[..., :3] / np.where(a > 0, a, 1), 0), a], axis=2)
    info = {"field_seconds": md.t_field, "march_seconds": t_march, "samples": stats["samples"],
            "skipped": stats["skipped"], "steps": stats["steps"], "grid": grid.shape,
            "voxel_size": float(grid.spacing.min()), "step": md.step, "r_inner": md.r_inner,
            "r_outer": md.r_outer, "max_displacement": md.amax, "camera": cam}
    return img.astype(np.float32), info


def bake(scene, field=None, frame=None, cache=None, progress=None, chunk=1 << 18):
    """The hypertexture as a volume on the field's voxels, for a volume renderer (OpenVDB).

    Returns (density, colour, info): ``density`` a Grid of float32 extinction per world unit
    (sigma * D, so a volume shader of density 1 gives the optical depth ``render`` uses),
    ``colour`` a float32 (nz, ny, nx, 3) array: the emission of emissive (ramp) textures,
    else the unlit albedo (the volume renderer does the lighting). Voxels the skip bound
    proves empty are set to 0 without evaluating the texture.
    """
    cache = cache if cache is not None else FieldCache(capacity=4)
    light = {**(validate(scene, frame).get("light") or {}), "ambient": 1.0, "normals": "field"}
    md = _medium(scene, frame, field, cache, light=light)
    grid = md.field.grid
    t1 = time.perf_counter()
    n = int(np.prod(grid.shape))
    ext = np.zeros(n, np.float32)
    rgb = np.zeros((n, 3), np.float32)
    idx = np.stack(np.unravel_index(np.arange(n), grid.shape), axis=1)
    pts = grid.index_to_world(idx.astype(np.float64))
    live = np.flatnonzero(md.skip(pts) <= 0)
    del idx
    for k in range(0, len(live), chunk):
        if progress is not None:
            progress(k / max(len(live), 1))
        sel = live[k:k + chunk]
        out = md.sample(pts[sel])
        ext[sel] = out[2] if len(out) > 2 else md.sigma * out[0]
        rgb[sel] = out[1]
    if progress is not None:
        progress(1.0)
    density = Grid(ext.reshape(grid.shape), grid.spacing, grid.origin)
    info = {"field_seconds": md.t_field, "bake_seconds": time.perf_counter() - t1, "voxels": n,
            "evaluated": int(len(live)), "grid": grid.shape, "voxel_size": float(grid.spacing.min())}
    return density, rgb.reshape(grid.shape + (3,)), info


def render_frames(scene, cache=None, frames=None, progress=None):
    """Render an animated scene frame by frame: yields (frame, rgba, info).

    Every frame renders exactly as ``render(scene, frame=N)`` alone would; the distance
    field is built once (for the largest reach of any frame) and shared.
    """
    cache = cache if cache is not None else FieldCache(capacity=4)
    for fr in (frames if frames is not None else control.frames(scene)):
        img, info = render(scene, frame=fr, cache=cache, progress=progress)
        yield fr, img, info
