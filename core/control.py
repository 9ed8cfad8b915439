"""Controlling hypertexture (paper Sect. 4): clipping surfaces, blending, animation.

Clip surfaces are data. Each gives a signed distance s(p) in world units, positive on the
side where its texture applies::

    {"type": "plane", "normal": [nx, ny, nz], "offset": D}   s = (n.p + D) / |n|
    {"type": "sphere", "center": [x, y, z], "radius": r}     s = r - |p - c|       (inside)
    {"type": "box", "min": [x, y, z], "max": [x, y, z]}      s = -sdf_box(p)       (inside)
    {"type": "mesh", "path": "barrel.obj"} or {"type": "mesh", "vertices": V, "faces": F}
                                                             s = -sdf_mesh(p)      (inside)
    {"type": "field", "path": "clip.nrrd"}                   s = -value(p)  (a signed distance
                                                             volume, negative inside, as
                                                             ``python -m core field`` writes)

``"invert": true`` swaps the sides. A mesh clip may be open (a hairline drawn as a sheet):
its side comes from the generalized winding number (see ``core.mesh``).

Blending (4.2): a layer's weight is w = S((s + width/2) / width), S the quintic
smootherstep 6t^5 - 15t^4 + 10t^3 clamped to [0, 1]: exactly 0 and 1 beyond -+width/2,
C2 between, and width 0 gives the hard clip w = [s >= 0]. Inverting gives 1 - w, so the two
sides of one surface always sum to one. What is blended is the medium, not only its colour:
density D = (1 - w) D_a + w D_b (the inner-surface test uses it), extinction
(1 - w) sigma_a D_a + w sigma_b D_b, and colour weighted by each texture's extinction share,
so a texture that is empty at a point does not dilute the other's colour.

Animation (4.3): tracks set numbers anywhere in the scene dict as functions of the frame::

    "animation": {"frames": [1, 24], "tracks": [
        {"path": "texture.frequency", "keys": [[1, 1.0], [24, 4.0]], "interpolation": "linear"}]}

``path`` is dotted, with list indices as numbers ("camera.position.2",
"layers.0.clip.offset", "texture.chain.0.amplitude"). Interpolation: "constant", "linear" or
"smooth" (a cubic Hermite through the keys, flat at the ends and at local extrema,
Fritsch-Carlson limited between, so it never overshoots a key). Before the first key and
after the last the end value holds. ``scene_at(scene, frame)`` gives the static scene of one
frame; it depends on nothing but (scene, frame), so a frame rendered alone equals the same
frame of a sequence.
"""
from __future__ import annotations

import copy

import numpy as np

CLIP_TYPES = ("plane", "sphere", "box", "mesh", "field")
INTERPOLATIONS = ("constant", "linear", "smooth")


def _vec3(surface, key):
    v = surface.get(key)
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        a = None
    if a is None or a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"clip {surface.get('type')}: '{key}' must be 3 finite numbers (x, y, z), got {v!r}")
    return a


def _finite(surface, key, default=None):
    v = surface.get(key, default)
    try:
        x = float(v)
    except (TypeError, ValueError):
        x = np.nan
    if not np.isfinite(x):
        raise ValueError(f"clip {surface.get('type')}: '{key}' must be a finite number, got {v!r}")
    return x


def validate_clip(surface):
    """Check a clip-surface dict; raises ValueError naming the bad key."""
    if not isinstance(surface, dict):
        raise ValueError(f"a clip surface must be a dict with a 'type', got {type(surface).__name__}")
    kind = surface.get("type")
    if kind not in CLIP_TYPES:
        raise ValueError(f"clip type must be one of {CLIP_TYPES}, got {kind!r}")
    if kind == "plane":
        if not np.linalg.norm(_vec3(surface, "normal")) > 0:
            raise ValueError("clip plane: 'normal' must not be zero")
        _finite(surface, "offset", 0.0)
    elif kind == "sphere":
        _vec3(surface, "center")
        if not _finite(surface, "radius") > 0:
            raise ValueError(f"clip sphere: 'radius' must be > 0, got {surface['radius']}")
    elif kind == "box":
        if np.any(_vec3(surface, "max") < _vec3(surface, "min")):
            raise ValueError(f"clip box: 'min' must not exceed 'max' on any axis, got {surface['min']}, {surface['max']}")
    elif kind == "mesh":
        if not surface.get("path") and surface.get("vertices") is None:
            raise ValueError("clip mesh needs a 'path' (OBJ, OFF, STL, PLY) or 'vertices' and 'faces'")
    elif not surface.get("path"):
        raise ValueError("clip field needs a 'path' to a signed distance volume (.nrrd/.nhdr)")
    return surface


def analytic_distance(surface, points):
    """Signed distance s(p), positive where the texture applies, for plane/sphere/box."""
    p = np.asarray(points, dtype=np.float64)
    kind = surface["type"]
    if kind == "plane":
        n = _vec3(surface, "normal")
        return (p @ n + float(surface.get("offset", 0.0))) / np.linalg.norm(n)
    if kind == "sphere":
        return float(surface["radius"]) - np.linalg.norm(p - _vec3(surface, "center"), axis=-1)
    if kind == "box":
        lo, hi = _vec3(surface, "min"), _vec3(surface, "max")
        c, half = (lo + hi) / 2, (hi - lo) / 2
        q = np.abs(p - c) - half
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
        inside = np.minimum(q.max(axis=-1), 0.0)
        return -(outside + inside)
    raise ValueError(f"clip type {kind!r} is not analytic: it needs a distance grid")


def grid_distance(grid, points):
    """s(p) from a signed distance grid (negative inside): -value, trilinear."""
    return -grid.sample(points)


def check_covers(clip_grid, lo, hi, what="clip field"):
    """Refuse a clip grid that does not cover the box [lo, hi] the texture lives in."""
    clo, chi = clip_grid.bounds()
    tol = 1e-6 * float(np.max(chi - clo))
    if np.any(clo > lo + tol) or np.any(chi < hi - tol):
        raise ValueError(
            f"{what} covers {np.round(clo, 4).tolist()}..{np.round(chi, 4).tolist()} (x, y, z) but the "
            f"object's soft region spans {np.round(lo, 4).tolist()}..{np.round(hi, 4).tolist()}: compute it "
            f"over at least that box (it is resampled trilinearly, so its voxels may differ)")


def blend_weight(s, width):
    """Layer weight from the signed clip distance ``s``: smootherstep over [-width/2, width/2]."""
    width = float(width)
    if not (np.isfinite(width) and width >= 0):
        raise ValueError(f"blend width must be a finite length >= 0 (world units), got {width}")
    s = np.asarray(s, dtype=np.float64)
    if width == 0:
        return (s >= 0).astype(np.float64)
    t = np.clip(s / width + 0.5, 0.0, 1.0)
    return np.minimum(t * t * t * (t * (6.0 * t - 15.0) + 10.0), 1.0)  # rounding may pass 1 near t = 1


def layered_sampler(base, sigma_base, layers):
    """Compose texture samplers over a base: p -> (density, rgb, extinction).

    ``base(p) -> (D, rgb)``; ``layers`` = [(weight(p) -> w in [0, 1], sample, sigma), ...],
    applied in order, each over the result so far. A sampler runs only on the points its
    weight reaches (w > 0 for a layer, w < 1 for what lies under it), and points of weight
    exactly 0 or 1 take the underlying or the layer's values unchanged.
    """
    def sample(p):
        n = len(p)
        ws = [weight(p) for weight, _, _ in layers]
        # What is under layer i is hidden where some later layer has weight 1.
        need = np.ones(n, dtype=bool)
        needs = []
        for w in reversed(ws):
            needs.append(need & (w > 0))
            need = need & (w < 1)
        needs.reverse()
        D = np.zeros(n)
        rgb = np.zeros((n, 3))
        ext = np.zeros(n)
        if need.any():
            D[need], rgb[need] = base(p[need])
            ext[need] = sigma_base * D[need]
        for (_, fn, sig), w, m in zip(layers, ws, needs):
            if not m.any():
                continue
            d_l, c_l = fn(p[m])
            e_l = sig * d_l
            wm = w[m]
            full = wm >= 1
            mix_d = (1 - wm) * D[m] + wm * d_l
            mix_e = (1 - wm) * ext[m] + wm * e_l
            share = np.where(mix_e > 0, wm * e_l / np.where(mix_e > 0, mix_e, 1.0), wm)
            mix_c = (1 - share)[:, None] * rgb[m] + share[:, None] * c_l
            D[m] = np.where(full, d_l, mix_d)
            ext[m] = np.where(full, e_l, mix_e)
            rgb[m] = np.where(full[:, None], c_l, mix_c)
        return D, rgb, ext

    return sample


# ---- animation ---------------------------------------------------------------------------

def _split(path):
    if not isinstance(path, str) or not path:
        raise ValueError(f"animation track path must be a dotted name such as 'texture.frequency', got {path!r}")
    return [int(k) if k.isdigit() else k for k in path.split(".")]


def _parent(scene, path):
    """The container holding the last key of ``path``, and that key."""
    keys = _split(path)
    node = scene
    for i, k in enumerate(keys[:-1]):
        try:
            node = node[k]
        except (KeyError, IndexError, TypeError):
            raise ValueError(f"animation track path {path!r}: {'.'.join(map(str, keys[:i + 1]))!r} is not in "
                             f"the scene (set it, or a parent such as a camera, first)") from None
    last = keys[-1]
    if isinstance(node, list):
        if not isinstance(last, int) or not 0 <= last < len(node):
            raise ValueError(f"animation track path {path!r}: index {last} is outside the list of {len(node)}")
    elif not isinstance(node, dict):
        raise ValueError(f"animation track path {path!r} does not name a number in the scene")
    elif isinstance(last, int):
        raise ValueError(f"animation track path {path!r}: {last} indexes a dict")
    return node, last


def validate_animation(anim, scene):
    """Check an animation dict against its scene; returns (start, end)."""
    start, end = frame_range(anim)
    tracks = anim.get("tracks", [])
    if not isinstance(tracks, list):
        raise ValueError("animation.tracks must be a list")
    for i, tr in enumerate(tracks):
        where = f"animation track {i}"
        if not isinstance(tr, dict):
            raise ValueError(f"{where} must be a dict with 'path' and 'keys'")
        if tr.get("interpolation", "linear") not in INTERPOLATIONS:
            raise ValueError(f"{where}: interpolation must be one of {INTERPOLATIONS}, got {tr.get('interpolation')!r}")
        keys = tr.get("keys")
        try:
            k = np.asarray(keys, dtype=np.float64)
        except (TypeError, ValueError):
            k = np.zeros((0, 0))
        if k.ndim != 2 or k.shape[1] != 2 or len(k) == 0 or not np.all(np.isfinite(k)):
            raise ValueError(f"{where}: keys must be a non-empty list of [frame, value] pairs of finite numbers, got {keys!r}")
        if np.any(np.diff(k[:, 0]) <= 0):
            raise ValueError(f"{where} ({tr.get('path')}): keyframes must be in strictly increasing frame order, "
                             f"got frames {k[:, 0].tolist()}")
        node, last = _parent(scene, tr.get("path"))
        old = node.get(last) if isinstance(node, dict) else node[last]
        if old is not None and (isinstance(old, bool) or not isinstance(old, (int, float))):
            raise ValueError(f"{where}: {tr['path']!r} holds {old!r}, not a number")
    return start, end


def frame_range(anim):
    """(start, end) of an animation dict, checked."""
    if not isinstance(anim, dict):
        raise ValueError("animation must be a dict with 'frames' and 'tracks'")
    fr = anim.get("frames", [1, 1])
    if not (isinstance(fr, (list, tuple)) and len(fr) == 2
            and all(isinstance(x, int) and not isinstance(x, bool) for x in fr) and 0 <= fr[0] <= fr[1]):
        raise ValueError(f"animation.frames must be [start, end], whole numbers 0 <= start <= end, got {fr!r}")
    return fr[0], fr[1]


def _smooth_slopes(x, y):
    """Hermite slopes: flat at the ends and at extrema, Fritsch-Carlson limited elsewhere."""
    m = np.zeros(len(x))
    if len(x) < 3:
        return m
    delta = np.diff(y) / np.diff(x)
    inner = (np.sign(delta[:-1]) == np.sign(delta[1:])) & (delta[:-1] != 0)
    cr = (y[2:] - y[:-2]) / (x[2:] - x[:-2])
    lim = 3.0 * np.minimum(np.abs(delta[:-1]), np.abs(delta[1:]))
    m[1:-1] = np.where(inner, np.sign(cr) * np.minimum(np.abs(cr), lim), 0.0)
    return m


def evaluate_track(keys, frame, interpolation="linear"):
    """The value of a keyframed track at ``frame`` (a key's own frame gives its value exactly)."""
    k = np.asarray(keys, dtype=np.float64)
    x, y = k[:, 0], k[:, 1]
    f = float(frame)
    if f <= x[0]:
        return float(y[0])
    if f >= x[-1]:
        return float(y[-1])
    i = int(np.searchsorted(x, f, side="right")) - 1
    if f == x[i]:
        return float(y[i])
    if interpolation == "constant":
        return float(y[i])
    dx = x[i + 1] - x[i]
    t = (f - x[i]) / dx
    if interpolation == "linear":
        return float(y[i] + t * (y[i + 1] - y[i]))
    m = _smooth_slopes(x, y)
    h00, h10 = 2 * t ** 3 - 3 * t ** 2 + 1, t ** 3 - 2 * t ** 2 + t
    h01, h11 = -2 * t ** 3 + 3 * t ** 2, t ** 3 - t ** 2
    return float(h00 * y[i] + h10 * dx * m[i] + h01 * y[i + 1] + h11 * dx * m[i + 1])


def scene_at(scene, frame):
    """The static scene of one frame: every track's value set, the animation removed."""
    out = copy.deepcopy({k: v for k, v in scene.items() if k != "animation"})
    anim = scene.get("animation")
    if not anim:
        return out
    validate_animation(anim, out)
    for tr in anim.get("tracks", []):
        node, last = _parent(out, tr["path"])
        node[last] = evaluate_track(tr["keys"], frame, tr.get("interpolation", "linear"))
    return out


def frames(scene):
    """The frame numbers of a scene's animation (one frame, 1, without an animation)."""
    anim = scene.get("animation")
    if not anim:
        return [1]
    start, end = frame_range(anim)
    return list(range(start, end + 1))
