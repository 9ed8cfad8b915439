"""The scene description: one JSON-serialisable dict from source to image, and ``render``.

    {
      "source": {"type": "shape", "name": "dodecahedron"}          # or
                {"type": "mesh", "path": "pawn.obj"}                # OBJ, OFF, STL (PLY via trimesh)
                {"type": "volume", "path": "head.nhdr", "threshold": 150.5, "isotropic": false},
      "field": {"resolution": 96} | {"voxel_size": 0.02},        # voxels along the longest side
      "r_inner": 0.0, "r_outer": 0.15,                            # world units (default: from size)
      "texture": {"preset": "fire", "frequency": 3.0, ...} | {"chain": [...], "colour": {...}},
                 # texture lengths (amplitude, 1/frequency) are in object units: largest side = 1
      "camera": {"type": "perspective", "position": [...], "target": [...], "up": [0, 0, 1], "fov": 40},
      "light": {"direction": [-0.4, -0.6, 0.7], "ambient": 0.25},
      "image": {"width": 256, "height": 256, "background": [0.02, 0.02, 0.03]},   # null: transparent
      "march": {"step": null, "skip": true, "jitter": true, "epsilon": 0.001},     # step: world units
      "seed": 0
    }

Everything is optional; missing parts take the defaults above (the built-in default scene
is a fire hypertexture on a dodecahedron). The distance field is computed only within the
band the texture can reach: r_outer plus the chain's largest displacement.
"""
from __future__ import annotations

import copy
import time

import numpy as np

from . import presets
from .grid import Grid
from .march import camera_rays, march, ray_box
from .soft import check_radii
from .texture import displacement_bound, make_sampler, validate_texture

DEFAULT = {
    "source": {"type": "shape", "name": "dodecahedron"},
    "field": {"resolution": 96},
    "texture": {"preset": "fire"},
    "image": {"width": 256, "height": 256, "background": [0.02, 0.02, 0.03]},
    "march": {"skip": True, "jitter": True, "epsilon": 1e-3},
    "seed": 0,
}
_KEYS = {"source", "field", "r_inner", "r_outer", "texture", "camera", "light", "image", "march", "seed"}


def default_scene():
    return copy.deepcopy(DEFAULT)


_WHOLE = ("source", "texture", "camera")  # replaced as a whole, never merged key by key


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
    if "preset" in tex:
        over = {k: v for k, v in tex.items() if k != "preset"}
        return validate_texture(presets.load(tex["preset"], **over))
    return validate_texture(tex)


def validate(scene):
    """Fill defaults and check a scene; raises ValueError naming the bad field."""
    if not isinstance(scene, dict):
        raise ValueError(f"a scene must be a JSON object (dict), got {type(scene).__name__}")
    unknown = set(scene) - _KEYS
    if unknown:
        raise ValueError(f"unknown scene key(s) {sorted(unknown)}; known: {sorted(_KEYS)}")
    s = _merge(DEFAULT, scene)
    src = s["source"]
    if src.get("type") not in ("shape", "mesh", "volume"):
        raise ValueError(f"source.type must be 'shape', 'mesh' or 'volume', got {src.get('type')!r}")
    if src["type"] in ("mesh", "volume") and not src.get("path"):
        raise ValueError(f"source.path is required for a {src['type']} source")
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
    s["texture_resolved"] = resolve_texture(s["texture"])
    return s


def _load_source(src):
    """(kind, payload): ('mesh', (V, F)) or ('volume', Grid)."""
    from . import io, shapes
    if src["type"] == "shape":
        name = src.get("name", "dodecahedron")
        makers = {"dodecahedron": shapes.dodecahedron, "icosphere": lambda: shapes.icosphere(3),
                  "box": shapes.box_mesh}
        if name not in makers:
            raise ValueError(f"source.name must be one of {sorted(makers)}, got {name!r}")
        return "mesh", makers[name]()
    if src["type"] == "mesh":
        return "mesh", io.read_mesh(src["path"])
    g = io.read_volume(src["path"])
    if src.get("isotropic"):
        g = Grid(g.values, (1.0, 1.0, 1.0), g.origin)
    return "volume", g


def build_field(s):
    """(grid, r_inner, r_outer, max displacement, texture in world units) for a validated scene.

    The texture comes back with its lengths scaled to the object, ready for ``render``; reuse
    the whole tuple as ``render(scene, field=...)`` to render variations without rebuilding.
    """
    from .distance import distance_field, segment
    from .mesh import mesh_distance_field
    kind, data = _load_source(s["source"])
    if kind == "mesh":
        v = np.asarray(data[0], dtype=np.float64)
        lo, hi = v.min(axis=0), v.max(axis=0)
    else:
        g = data
        idx = np.argwhere(segment(g.values, s["source"]["threshold"]))
        if idx.size == 0:
            raise ValueError("source.threshold leaves no object voxels in the volume")
        lo, hi = g.index_to_world(idx.min(axis=0)), g.index_to_world(idx.max(axis=0))
        lo, hi = np.minimum(lo, hi), np.maximum(lo, hi)
    size = float((hi - lo).max())
    r_inner = float(s.get("r_inner", 0.0))
    # Default soft region: the texture's own (object units), else 12 % of the object's size.
    r_outer = float(s.get("r_outer", r_inner + float(s["texture_resolved"].get("r_outer", 0.12)) * size))
    check_radii(r_inner, r_outer)
    tex = _to_world(s["texture_resolved"], size)
    amax = displacement_bound(tex)
    reach = r_outer + amax
    f = s["field"]
    if kind == "volume":
        h = float(data.spacing.min())  # a volume brings its own voxels
    else:
        h = float(f["voxel_size"]) if "voxel_size" in f else (size + 2 * reach) / int(f.get("resolution", 96))
    # A few voxels beyond the reach, so empty-space skipping has room to see (see render).
    band = reach + 8 * h
    if kind == "mesh":
        grid = mesh_distance_field(data[0], data[1], h, band)
    else:
        grid = distance_field(data, s["source"]["threshold"], band=band)
    return grid, r_inner, r_outer, amax, tex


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


def render(scene, field=None):
    """Render a scene dict. Returns (rgba float32 (H, W, 4), info dict).

    ``field``: an optional ``build_field`` result to reuse (same source, radii and texture).
    """
    s = validate(scene)
    t0 = time.perf_counter()
    grid, r_inner, r_outer, amax, tex = field if field is not None else build_field(s)
    t_field = time.perf_counter() - t0
    h = float(grid.spacing.min())
    m = s["march"]
    # Default step: the texture's own (in voxels; fine detail such as fur asks for less), else one voxel.
    step = float(m["step"]) if m.get("step") is not None else float(tex.get("step", 1.0)) * h
    lo, hi = grid.bounds()
    if s.get("camera"):
        cam = s["camera"]
    else:  # frame the object and its soft region, not the whole padded grid
        pad = (hi - lo) / 2 - (r_outer + 0.5 * amax)
        c = (lo + hi) / 2
        cam = _auto_camera(c - np.maximum(pad, (hi - lo) * 0.25), c + np.maximum(pad, (hi - lo) * 0.25))
    W, H = s["image"]["width"], s["image"]["height"]
    org, dirs = camera_rays(cam, W, H)
    tn, tf = ray_box(org, dirs, lo, hi)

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

    sample = make_sampler(tex, distance, gradient, r_inner, r_outer, s.get("light"), int(s.get("seed", 0)))
    # Trilinear interpolation of a 1-Lipschitz field is within h*sqrt(3) of it (a weighted
    # mean of corners at most a cell diagonal away). So D(x) > 0 needs the true distance at
    # x below r_outer + amax + h sqrt 3, and everything within
    # d(p) - r_outer - amax - 2 h sqrt 3 of p is empty: a safe sphere-tracing step.
    slack = 2.0 * np.sqrt(3.0) * h

    def skip(p):
        d = grid.sample(p)
        return np.where(np.isnan(d), 0.0, d - r_outer - amax - slack)

    sigma = float(tex.get("opacity", 8.0)) / (r_outer - r_inner)
    jit = _jitter(W * H, int(s.get("seed", 0))) if m.get("jitter", True) else None
    t1 = time.perf_counter()
    rgba, stats = march(org, dirs, tn, tf, sample, step, skip if m.get("skip", True) else None, jit,
                        float(m.get("epsilon", 1e-3)), sigma)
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
    info = {"field_seconds": t_field, "march_seconds": t_march, "samples": stats["samples"],
            "skipped": stats["skipped"], "steps": stats["steps"], "grid": grid.shape, "voxel_size": h,
            "step": step, "r_inner": r_inner, "r_outer": r_outer, "max_displacement": amax}
    return img.astype(np.float32), info
