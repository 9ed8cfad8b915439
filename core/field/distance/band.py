"""The banded exact transform: exact distances up to a band, the band beyond it.

Every partial result is capped at band**2; a voxel's nearest site within the band lies
within the band along each axis, so a min over a +-band window per axis is exact there.
"""
from __future__ import annotations

import numpy as np

from . import envelope
from ..parallel import map_chunks
from .exact import row_index_distance, unit_ratio
from .window import window_step

def _window_lines(g, weight, radius, cap):
    """In place on a (n, ...) block: g <- min(cap, min_{|t|<=radius} g[p+t] + weight(t))."""
    src = np.empty_like(g)  # g's own memory order, so every operation below runs along it
    np.copyto(src, g)
    tmp = np.empty_like(g)
    for t in range(1, min(radius, g.shape[0] - 1) + 1):
        window_step(g, src, tmp, t, weight(t))
    np.minimum(g, cap, out=g)


def edt_squared_band(sites, spacing, band, root=False):
    """Squared distances, exact where the true distance is <= ``band``, else exactly band**2
    (with ``root``: their square roots, float32 both).

    Every partial result is capped at ``band**2``. The nearest site of a voxel within the
    band lies within ``band`` along each axis, so a min over a +-band window per axis is
    exact there; everywhere else each pass yields the cap, which is a lower bound of the
    true value. The work is a few whole-array operations per voxel of window, independent
    of how far the far voxels are, on the sites' box widened by the band (``_band_box``).
    When the squared spacings are whole multiples k of one unit u**2 (``_band_units``), the
    passes run on those whole numbers, capped just past the band, in uint8 or uint16 (a
    quarter or half of float32's memory traffic, and exact), and a table of the few values
    they can take turns them into float32 (roots included) in one lookup; else in float32,
    which is exact enough: values never exceed band**2.
    """
    sp = np.asarray(spacing, dtype=np.float64)
    cap = np.float32(float(band) ** 2)
    box = _band_box(sites, sp, band)
    if box is None:
        return _band_squared(sites, sp, band, cap, root)
    # only voxels this near the sites along every axis can be within the band
    f = np.full(sites.shape, np.sqrt(cap) if root else cap, dtype=np.float32)
    f[box] = _band_squared(np.ascontiguousarray(sites[box]), sp, band, cap, root)
    return f


def _band_squared(sites, sp, band, cap, root):
    """``edt_squared_band`` on the whole of ``sites``."""
    units = _band_units(sp, band)
    if units is None:
        f = _band_passes(sites, sp, band, np.float32, cap, lambda axis, t: np.float32((sp[axis] * t) ** 2))
        return np.sqrt(f, out=f) if root else f
    k, u2, beyond, dtype = units
    v = _band_passes(sites, sp, band, dtype, beyond, lambda axis, t: dtype(k[axis] * t * t))
    table = np.arange(beyond + 1, dtype=np.float32)  # every value the passes leave: 0 .. beyond
    if u2 != 1.0:
        table *= np.float32(u2)
    table[beyond] = cap
    if root:
        np.sqrt(table, out=table)
    return np.take(table, v)


def _band_units(spacing, band, max_denominator=1024):
    """(k, u**2, beyond, dtype) when spacing**2 = k u**2 with whole k (z, y, x) and every
    partial sum of a band transform fits ``dtype`` (uint8 or uint16): squared distances in
    units of u**2 are then whole numbers, those within the band at most band**2 / u**2, and
    ``beyond`` (one more) stands for every value past the band. Else None."""
    ratio = unit_ratio(spacing, max_denominator)
    if ratio is None:
        return None
    k, den = ratio
    u2 = float(np.min(spacing)) ** 2 / den
    beyond = int(np.floor(float(band) ** 2 / u2 * (1 + 1e-12))) + 1
    # A pass adds at most k t**2 <= beyond to a value capped at beyond.
    for dtype in (np.uint8, np.uint16):
        if 2 * beyond < np.iinfo(dtype).max:
            return k.astype(np.int64), u2, beyond, dtype
    return None


def _band_passes(sites, sp, band, dtype, cap, weight):
    """The band transform's passes in ``dtype``: along the axis of the widest window (in
    voxels; x among equals) each row's squared distance ``weight(axis, t)`` for the t voxels
    to the nearest site (by a table, t clipped just past the band), then along the other two
    a min over +-radius of value + ``weight(axis, t)``; everything capped at ``cap``.

    The rows' pass costs the same for any window, a window pass one step per voxel of
    radius, so the widest window is the one the rows' pass takes (the VTK head's band of 8
    voxels: 8 along z, 3 along y and x, so 6 window steps instead of 11).
    """
    radii = [int(np.floor(band / s)) for s in sp]
    c = 2 if radii[2] >= max(radii) else int(np.argmax(radii))
    f = np.empty(sites.shape, dtype=dtype)
    across = 0 if c != 0 else 1  # the rows' pass is chunked along another axis
    m = sites.shape[across]
    step = max(1, envelope.CHUNK_VOXELS // max(1, sites.size // max(1, m)))

    table = np.array([min(weight(c, t), cap) for t in range(radii[c] + 2)], dtype=dtype)

    def rows(i0):
        sl = (slice(None),) * across + (slice(i0, i0 + step),)
        np.take(table, row_index_distance(sites[sl], radii[c] + 1, axis=c), out=f[sl], mode="clip")

    map_chunks(rows, range(0, m, step))
    for axis in [a for a in (1, 0, 2) if a != c]:
        radius = radii[axis]
        if radius <= 0:
            continue
        g = np.moveaxis(f, axis, 0)
        other = 1  # chunk along one of the axes not being windowed
        n_other = g.shape[other]
        cstep = max(1, envelope.CHUNK_VOXELS // max(1, g.size // max(1, n_other)))

        def work(c0, g=g, other=other, axis=axis, radius=radius, cstep=cstep):
            sl = [slice(None)] * 3
            sl[other] = slice(c0, c0 + cstep)
            _window_lines(g[tuple(sl)], lambda t: weight(axis, t), radius, dtype(cap))

        map_chunks(work, range(0, n_other, cstep))
    return f


def _band_box(sites, spacing, band):
    """The sites' bounding box widened by ``band`` on every axis (slices), or None if that is
    (nearly) the whole array. A voxel outside it is more than ``band`` from every site along
    one axis alone."""
    box, shape = [], sites.shape
    for axis in range(3):
        hit = np.flatnonzero(sites.any(axis=tuple(a for a in range(3) if a != axis)))
        if not hit.size:
            return None
        r = int(np.floor(band / spacing[axis]))
        box.append(slice(max(0, int(hit[0]) - r), min(shape[axis], int(hit[-1]) + r + 1)))
    kept = np.prod([s.stop - s.start for s in box]) / max(1, sites.size)
    return tuple(box) if kept < 0.9 else None
