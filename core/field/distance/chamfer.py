"""Chamfer distance transforms (paper Sect. 3.1.1, eq. 11): city-block and complete 3x3x3.

Both are the paper's two raster passes: forward (z, y, x ascending) over the neighbours
before the centre, backward over those after it, each voxel taking
``min(D(q) + d_M(q - p))``. Weights are world lengths of the offsets, so anisotropic
spacing is honoured: city-block uses the axis spacings, the complete mask sqrt(sum (s_i o_i)^2)
(1, sqrt 2, sqrt 3 for unit voxels).

Vectorisation: a pass is a min-plus recurrence. Slice-to-slice and row-to-row terms are
whole-array operations; the in-row term ``D(x) = min(D(x), D(x - 1) + w)`` unrolls to
``min_k (E(k) + (x - k) w)``, a cumulative minimum. For the city-block mask the whole
pass is separable that way (a monotone lattice path's cost is its L1 length), so it is
three cumulative minima.
"""
from __future__ import annotations

import numpy as np


def _cummin_linear(a, w, axis, reverse=False):
    """In place along ``axis``: a[i] <- min_{k <= i} a[k] + (i - k) w (k >= i if reverse)."""
    n = a.shape[axis]
    shape = [1] * a.ndim
    shape[axis] = n
    ramp = (np.arange(n, dtype=np.float64) * w).reshape(shape)
    if reverse:
        ramp = ramp[tuple(slice(None, None, -1) if i == axis else slice(None) for i in range(a.ndim))]
    a -= ramp
    view = np.flip(a, axis) if reverse else a
    np.minimum.accumulate(view, axis=axis, out=view)
    a += ramp


def cityblock(surface, spacing):
    """City-block distances (world units) from the surface voxels; inf with no surface."""
    d = np.where(surface, 0.0, np.inf)
    for reverse in (False, True):
        for axis in (2, 1, 0):
            _cummin_linear(d, float(spacing[axis]), axis, reverse)
    return d


def _offsets(spacing, forward):
    """The 13 neighbours before (forward) or after the centre, with their world lengths."""
    out = []
    for dz in (-1, 0, 1):
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                o = (dz, dy, dx)
                if o == (0, 0, 0) or (o < (0, 0, 0)) != forward:
                    continue
                out.append((o, float(np.sqrt(sum((s * c) ** 2 for s, c in zip(spacing, o))))))
    return out


def _shifted_min(dst, src, dy, dx, w):
    """dst[y, x] <- min(dst[y, x], src[y + dy, x + dx] + w) over (y, x) where that exists."""
    ny, nx = dst.shape[-2:]
    ys = slice(max(0, -dy), ny - max(0, dy))
    xs = slice(max(0, -dx), nx - max(0, dx))
    ys2 = slice(ys.start + dy, ys.stop + dy)
    xs2 = slice(xs.start + dx, xs.stop + dx)
    np.minimum(dst[..., ys, xs], src[..., ys2, xs2] + w, out=dst[..., ys, xs])


def chamfer(surface, spacing):
    """Complete 3x3x3 chamfer distances (world units); inf with no surface."""
    d = np.where(surface, 0.0, np.inf)
    nz, ny, nx = d.shape
    wx = float(spacing[2])
    for forward in (True, False):
        offs = _offsets(spacing, forward)
        plane = [(o, w) for o, w in offs if o[0] != 0]
        rows = [(o, w) for o, w in offs if o[0] == 0 and o[1] != 0]
        sz = 1 if forward else -1
        zr = range(nz) if forward else range(nz - 1, -1, -1)
        yr = range(ny) if forward else range(ny - 1, -1, -1)
        for z in zr:
            sl = d[z]
            if 0 <= z + (-sz) < nz:
                prev = d[z - sz]
                for (oz, oy, ox), w in plane:
                    _shifted_min(sl, prev, oy, ox, w)
            for y in yr:
                row = sl[y]
                if 0 <= y - sz < ny:
                    up = sl[y - sz]
                    for (oz, oy, ox), w in rows:
                        lo, hi = max(0, -ox), nx - max(0, ox)
                        np.minimum(row[lo:hi], up[lo + ox:hi + ox] + w, out=row[lo:hi])
                _cummin_linear(row, wx, 0, reverse=not forward)
    return d
