"""Adaptive pixels: march a coarse lattice of pixels, then only those its neighbours disagree on.

Image-space refinement in the manner of Whitted's (1980) adaptive supersampling, run
coarse to fine: with ``levels`` L, the pixels whose row and column are multiples of
s = 2**L are marched first. Each halving of s then adds the pixels half-way between known
ones: on rows between two known pixels s apart, on columns likewise, and at cell centres
between the four known corners. A new pixel whose neighbours all lie in the image and
differ by at most ``tolerance`` in every premultiplied RGBA channel takes their mean; the
others are marched, all of a level's in one run (so a level costs one march, whatever its
size). So every interpolated pixel lies within the range of neighbours that agree to
``tolerance``, and edges, silhouettes and fine structure that show at the lattice are
marched at full resolution. What the lattice cannot see is a feature narrower than s
pixels lying wholly between its pixels: choose L so that the scene's finest detail spans
at least 2**L pixels, which ``levels`` 0 (the default) does by itself (``auto_levels``): at
1920 x 1080 a voxel often spans ten pixels or more, at 256 x 256 about one, and then every
pixel is marched.
"""
from __future__ import annotations

import numpy as np

from ..plugin import Param, check

MAX_LEVELS = 6
ADAPTIVE_PARAMS = {
    "tolerance": Param(0.0, 0, 1, doc="largest RGBA difference between neighbours that are interpolated; 0: off"),
    "levels": Param(0, 0, MAX_LEVELS, doc="the first lattice marches every 2**levels-th pixel of each row and "
                                          "column; 0: as the scene's finest detail on screen allows (auto_levels)"),
}


def check_adaptive(spec, where="march.adaptive"):
    """A checked ``{"tolerance", "levels"}`` dict (None: off)."""
    if spec is None:
        return check(ADAPTIVE_PARAMS, {}, where)
    if not isinstance(spec, dict) or set(spec) - set(ADAPTIVE_PARAMS):
        raise ValueError(f"{where} must be an object with keys {sorted(ADAPTIVE_PARAMS)} (or none), got {spec!r}")
    out = check(ADAPTIVE_PARAMS, spec, where)
    if int(out["levels"]) != out["levels"]:
        raise ValueError(f"{where}: 'levels' must be a whole number from 0 to {MAX_LEVELS}, got {out['levels']!r}")
    out["levels"] = int(out["levels"])
    return out


def auto_levels(detail_pixels):
    """Levels whose first lattice (every 2**L-th pixel) is no coarser than the scene's finest
    detail as it shows on screen (``detail_pixels``, at the farthest the object reaches): the
    criterion a bake's voxels meet (``core.output.bake``), on the screen. floor(log2 of it); 0
    (every pixel marched) below two pixels."""
    if not np.isfinite(detail_pixels) or detail_pixels < 2:
        return 0
    return int(min(MAX_LEVELS, np.floor(np.log2(detail_pixels))))


def _halving(s):
    """The pixels that halving spacing ``s`` adds: (row offset, column offset, neighbours)."""
    h = s // 2
    return [((0, h), [(0, -h), (0, h)]),
            ((h, 0), [(-h, 0), (h, 0)]),
            ((h, h), [(-h, -h), (-h, h), (h, -h), (h, h)])]


def refine(march_pixels, width, height, tolerance, levels=2):
    """An image (height, width, 4) of premultiplied RGBA, marching as few pixels as the
    tolerance lets (module docstring).

    ``march_pixels(flat pixel indices, (start, end)) -> rgba (k, 4)`` marches those pixels
    (row-major indices; possibly none); (start, end) is the share of the whole run this call
    is, for progress. Returns (image, number of pixels marched).
    """
    s = 2 ** int(levels)
    img = np.zeros((height, width, 4))
    n_runs = 1 + int(levels)
    runs = 0

    def marched(rows, cols):
        nonlocal runs
        img[rows, cols] = march_pixels(rows * width + cols, (runs / n_runs, (runs + 1) / n_runs))
        runs += 1
        return rows.size

    rows, cols = np.meshgrid(np.arange(0, height, s), np.arange(0, width, s), indexing="ij")
    count = marched(rows.ravel(), cols.ravel())
    while s > 1:
        todo = []
        known = np.ascontiguousarray(img[::s, ::s])  # the pixels s apart, side by side: neighbours read whole rows
        for (dy, dx), nbrs in _halving(s):
            # The new pixels, and each neighbour as a slice of the known ones: neighbours past
            # the image's far edges leave the last row or column of new pixels without them.
            new = img[dy::s, dx::s]
            at = [((dy + oy) // s, (dx + ox) // s) for oy, ox in nbrs]
            ny = min([new.shape[0]] + [known.shape[0] - ky for ky, _ in at])
            nx = min([new.shape[1]] + [known.shape[1] - kx for _, kx in at])
            views = [known[ky:ky + ny, kx:kx + nx] for ky, kx in at]
            first, second = views[:2]
            hi, lo, total = np.maximum(first, second), np.minimum(first, second), first + second
            for v in views[2:]:  # in order, as a mean over a stack would add them
                np.maximum(hi, v, out=hi)
                np.minimum(lo, v, out=lo)
                total += v
            hi -= lo
            agree = hi[..., 0] <= tolerance  # channel by channel: NumPy reduces a short axis slowly
            for c in range(1, hi.shape[-1]):
                agree &= hi[..., c] <= tolerance
            total /= len(views)
            np.copyto(new[:ny, :nx], total, where=agree[..., None])
            march_here = np.ones(new.shape[:2], dtype=bool)
            march_here[:ny, :nx] = ~agree
            r, c = np.nonzero(march_here)
            todo.append((dy + r * s, dx + c * s))
        count += marched(np.concatenate([t[0] for t in todo]), np.concatenate([t[1] for t in todo]))
        s //= 2
    return img, count
