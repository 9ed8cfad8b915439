"""Animation (paper Sect. 4.3): keyframe tracks on any number of a scene.

Tracks set numbers anywhere in the scene dict as functions of the frame::

    "animation": {"frames": [1, 24], "tracks": [
        {"path": "texture.frequency", "keys": [[1, 1.0], [24, 4.0]], "interpolation": "linear"}]}

``path`` is dotted, with list indices as numbers ("camera.position.2",
"layers.0.clip.offset", "texture.chain.0.amplitude"). Interpolation: "constant", "linear" or
"smooth" (a cubic Hermite through the keys, flat at the ends and at local extrema,
Fritsch-Carlson limited between, so it never overshoots a key). Before the first key and
after the last the end value holds. ``scene_at(scene, frame)`` gives the static scene of one
frame; it depends on nothing but (scene, frame), so a frame rendered alone equals the same
frame of a sequence.

``frame_path`` numbers output files by frame (``out_0001.png``), for every writer.
"""
from __future__ import annotations

import copy
import os

import numpy as np

INTERPOLATIONS = ("constant", "linear", "smooth")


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


def frame_path(path, frame):
    """``path`` numbered by ``frame``: out.png -> out_0001.png (the extension is kept)."""
    stem, ext = os.path.splitext(path)
    return f"{stem}_{int(frame):04d}{ext}"
