"""Whether a texture reads as its name: measures on rendered images (``bench/look.py``).

All measures compare a textured render with the bare soft object's from the same fixed,
orthographic front camera (``object_camera``: image rows are heights), on silhouettes
alpha > 0.5. ``GOALS`` states, per preset, the floor it must meet; the goal beyond the floors
is a look an artist would pick.
"""
from __future__ import annotations

import numpy as np


def object_camera(lo, hi, room=1.8):
    """An orthographic camera looking along +y at the box [lo, hi], z up, with ``room`` times
    the box's larger visible side in view (flames and fur need it)."""
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    c = (lo + hi) / 2
    c[2] = lo[2] + 0.55 * (hi[2] - lo[2])  # a little high: fire rises
    extent = max(hi[0] - lo[0], hi[2] - lo[2])
    depth = float(hi[1] - lo[1]) + extent
    return {"type": "orthographic", "position": [c[0], lo[1] - depth, c[2]], "target": [c[0], c[1], c[2]],
            "up": [0.0, 0.0, 1.0], "size": float(room * extent)}


def _filled(mask):
    """The mask with its holes filled: all but the background reachable from the border."""
    outside = np.zeros(np.add(mask.shape, 2), dtype=bool)
    free = ~np.pad(mask, 1)
    outside[0], outside[-1], outside[:, 0], outside[:, -1] = free[0], free[-1], free[:, 0], free[:, -1]
    while True:  # grow through free pixels, a whole wavefront per pass
        grown = outside.copy()
        grown[1:] |= outside[:-1]
        grown[:-1] |= outside[1:]
        grown[:, 1:] |= outside[:, :-1]
        grown[:, :-1] |= outside[:, 1:]
        grown &= free
        if np.array_equal(grown, outside):
            return ~outside[1:-1, 1:-1]
        outside = grown


def _outline(mask):
    """The silhouette's outer outline in pixels: pixels of the hole-filled mask with a
    4-neighbour outside it (holes, such as a skull's eye sockets, are not outline)."""
    mask = _filled(mask)
    m = np.pad(mask, 1)
    inner = m[1:-1, 1:-1] & m[:-2, 1:-1] & m[2:, 1:-1] & m[1:-1, :-2] & m[1:-1, 2:]
    return int(np.count_nonzero(mask & ~inner))


def measure(img, bare, preset=None):
    """Measures of ``img`` against ``bare`` (straight-alpha RGBA renders, row 0 at the top)."""
    T, B = img[..., 3] > 0.5, bare[..., 3] > 0.5
    rows = np.flatnonzero(B.any(axis=1))
    if rows.size == 0:
        raise ValueError("the bare object is not in view")
    top, bottom = int(rows[0]), int(rows[-1])
    height = bottom - top + 1
    area = max(int(B.sum()), 1)
    t_rows = np.flatnonzero(T.any(axis=1))
    mid = (top + bottom) // 2
    light = (img[..., :3].mean(axis=2) * img[..., 3])
    widest_below = B[mid:bottom + 1].sum(axis=1).max()
    out = {  # light: emitted (or reflected) light above the object's top and below its bottom
        "iou": float((T & B).sum() / max((T | B).sum(), 1)),
        "above": float(T[:top].sum() / area),
        "below": float(T[bottom + 1:].sum() / area),
        "rise": float(max(top - t_rows[0], 0) / height) if t_rows.size else 0.0,
        "light_up": float(light[:top].sum() / area),
        "light_down": float(light[bottom + 1:].sum() / area),
        "width_ratio": float(T[mid].sum() / max(widest_below, 1)),
        "outline": float(_outline(T) / max(_outline(B), 1)),
    }
    out["met"] = meets(out, preset) if preset is not None else None
    return out


def _fire(m):
    return m["rise"] >= 0.15 and m["light_up"] > m["light_down"] and m["width_ratio"] <= 1.3


GOALS = {
    "noise": ("IoU >= 0.55", lambda m: m["iou"] >= 0.55),
    "fractal": ("IoU >= 0.55", lambda m: m["iou"] >= 0.55),
    "camouflage": ("IoU >= 0.55", lambda m: m["iou"] >= 0.55),
    "fur": ("IoU >= 0.55, outline >= 2", lambda m: m["iou"] >= 0.55 and m["outline"] >= 2.0),
    "melt": ("below > above, IoU >= 0.45", lambda m: m["below"] > m["above"] and m["iou"] >= 0.45),
    "fire": ("rise >= 0.15, light up > down, width <= 1.3", _fire),
    "melting_fire": ("rise >= 0.15, light up > down, width <= 1.3", _fire),
}


def meets(m, preset):
    """Whether measures ``m`` meet ``preset``'s floor (True where no floor is stated)."""
    return bool(GOALS[preset][1](m)) if preset in GOALS else True
