"""Exact Euclidean distance transforms by separable passes (``edt``, ``edt_squared``).

Felzenszwalb & Huttenlocher, "Distance transforms of sampled functions", Theory of
Computing 8 (2012): one exact 1-D pass along one axis (the distance to the row's nearest
site), then along the other two the lower envelope of the parabolas f(q) + w**2 (p - q)**2
(``core.field.distance.envelope``), or on small volumes a window (``...window``).
"""
from __future__ import annotations

import numpy as np

from . import envelope
from ..parallel import map_chunks
from .window import line_pass

def _pass_axes(shape):
    """The order (a, b, c) of the passes: the exact 1-D pass along axis c, then the
    envelopes along b and then a.

    The 1-D pass costs little; an envelope step is a dozen NumPy calls or more whatever the
    number of lines, and while a volume fits one chunk those calls are most of its cost, so
    there the 1-D pass takes the longest axis, which leaves the envelopes fewest steps.
    Larger volumes keep x: there an envelope's cost follows its lines' memory traffic more
    than its steps (docs/benchmarks.md has the measurements behind both).
    """
    if int(np.prod(shape)) > envelope.CHUNK_VOXELS or shape[2] >= max(shape):
        return (0, 1, 2)
    c = int(np.argmax(shape))
    return tuple(a for a in range(3) if a != c) + (c,)


def _in_original_order(f, axes, fn=None):
    """``fn(f)`` (default: f itself) laid out again in the sites' axis order, contiguous."""
    if axes == (0, 1, 2):
        return f if fn is None else fn(f, out=f)
    view = f.transpose(np.argsort(axes))
    return np.ascontiguousarray(view) if fn is None else fn(view, order="C")


def _row_squared(sites, w2, dtype, axes=(0, 1, 2)):
    """Squared distance along axis ``axes[2]`` (weight ``w2``, its squared spacing) to the
    nearest site of the row, in ``dtype``, laid out as ``sites.transpose(axes)``.

    float64 marks "no site" with ``envelope.BIG``, float32 with inf. Along x, chunked over z for
    cache; along another axis (small volumes only, see ``_pass_axes``) in one piece.
    """
    axis = axes[2]
    f = np.empty(tuple(sites.shape[a] for a in axes), dtype=dtype)
    none = np.inf if dtype == np.float32 else envelope.BIG
    far = (1 << 13) if sites.shape[axis] < 8000 else (1 << 29)
    table = None
    if far < (1 << 14):  # short rows: a table of the values, made by the same products
        table = np.arange(far + 1, dtype=dtype)
        table *= table
        table *= dtype(w2)
        table[far] = none

    def squares(d, out):
        if table is not None:
            np.take(table, d, out=out, mode="clip")  # d past far reads table[far] ("none")
            return
        np.multiply(d, dtype(1), out=out, casting="unsafe")
        np.multiply(out, out, out=out)
        out *= dtype(w2)  # integer weights stay exact: the square first, then the weight
        out[d >= far] = none

    if axis != 2:
        squares(row_index_distance(sites, far, axis).transpose(axes), f)
        return f
    step = max(1, (envelope.CHUNK_VOXELS // 8) // max(1, sites[0].size))

    def rows(z0):
        squares(row_index_distance(sites[z0:z0 + step], far), f[z0:z0 + step])

    map_chunks(rows, range(0, sites.shape[0], step))
    return f


def edt_squared(sites, spacing):
    """Exact squared Euclidean distance from every voxel to the nearest True voxel of ``sites``.

    ``spacing`` is (z, y, x). Voxels with no site anywhere get ``inf``. float64 throughout.
    """
    sp = [float(s) for s in spacing]
    f, axes = _passes(sites, sp, [s * s for s in sp], np.float64, np.float64)
    f[f >= envelope.BIG * 0.5] = np.inf
    return _in_original_order(f, axes)


def _passes(sites, w, w2, dtype, work):
    """The separable passes with weights ``w`` and squared weights ``w2`` (z, y, x): squared
    distances in ``dtype`` (envelopes computed in ``work``), laid out as
    ``sites.transpose(axes)``; returns (f, axes), the axes from ``_pass_axes``."""
    a, b, c = axes = _pass_axes(sites.shape)
    f = _row_squared(sites, w2[c], dtype, axes)
    line_pass(f, 1, w[b], w2[b], work)
    line_pass(f, 0, w[a], w2[a], work)
    return f, axes


def integer_weights(spacing, shape, max_denominator=1024):
    """Integer weights k (z, y, x) and a length u with spacing**2 = k u**2, when float32
    envelopes are exact for them; else None.

    In units of u every squared distance is an integer sum of k_i d_i**2, which float32 holds
    exactly below 2**24. Along an axis of weight k and n voxels the envelopes compare
    boundaries z = 2 k s (s where one parabola starts to beat another) with each other and
    with 2 k p at voxels p; z is a ratio of such integers with a denominator below n, so a
    z that is not a whole number lies at least 1/n from every whole number, and float32
    rounds z (within the line, |z| < 2 k n) by at most 2 k n 2**-24. When 2 k n**2 < 2**24
    that is less: a voxel is never assigned another parabola than in exact arithmetic
    (ties aside, where both give the same value), and two boundaries that round alike are
    less than 2/n apart, so a parabola popped between them is the least at no voxel.
    Equal spacing gives k = 1; 2 : 1 : 1 gives (4, 1, 1); the VTK head's 1.5 : 3.2 : 3.2
    gives (225, 1024, 1024) in units of 0.1.
    """
    ratio = unit_ratio(spacing, max_denominator)
    if ratio is None:
        return None
    k, den = ratio
    n = np.asarray(shape, dtype=np.float64)
    if (k * (n - 1) ** 2).sum() >= 2.0 ** 24 or (2 * k * n ** 2).max() >= 2.0 ** 24:
        return None
    return k, float(np.min(spacing)) / np.sqrt(den)


def unit_ratio(spacing, max_denominator):
    """(k, den): whole numbers k (z, y, x) with spacing**2 = k (min spacing)**2 / den, for
    the least den up to ``max_denominator`` that makes them whole; else None."""
    sq = np.asarray(spacing, dtype=np.float64) ** 2
    r = sq / sq.min()
    dens = np.arange(1, max_denominator + 1, dtype=np.float64)[:, None]
    k = np.round(r * dens)
    whole = np.flatnonzero(np.all(np.abs(r * dens - k) <= 1e-9 * k, axis=1))
    if not whole.size:
        return None
    return k[whole[0]], int(whole[0]) + 1


def edt(sites, spacing):
    """Exact Euclidean distance (float32) to the nearest True voxel of ``sites``; inf if none.

    Between passes the squared distances are held in float32, and each envelope is
    computed in float64: about 4 bytes per voxel plus bounded chunks. When the squared
    spacings are small integer multiples of one unit (equal spacing, 2 : 1 : 1, ...;
    ``integer_weights``) the work is in that unit, where every squared distance is an
    integer below 2**24, which float32 holds exactly; the envelopes then run in float32 too
    (twice as fast) and the result is scaled once at the end. A parabola intersection is a
    ratio of such integers, correctly rounded: an integer one is exact, and a non-integer
    one lies farther from every integer than float32's rounding moves it, so no voxel is
    assigned a different parabola than in exact arithmetic (the tests compare with SciPy
    bit for bit on squared distances). A volume that fits one chunk may take a pass by a
    window instead (``line_pass``), whose every candidate is one sum in the pass's
    precision; it holds up to three more copies of the volume in that precision (12 bytes
    per voxel in float32, 24 in float64) while it runs.
    """
    sp = [float(s) for s in spacing]
    ints = integer_weights(sp, sites.shape)
    if ints is None:
        return _two_in_units(sites, sp)
    k, unit = ints
    f, axes = _passes(sites, np.sqrt(k), k, np.float32, np.float32)
    f = _in_original_order(f, axes, np.sqrt)
    if unit != 1.0:
        f *= np.float32(unit)
    return f


def _two_in_units(sites, sp):
    """``edt`` where the three squared spacings share no unit: when the first two passes'
    do (a scan's in-plane spacing, 0.957 : 0.957 beside slices 1.5 apart), those two run in
    their unit, where their sums are whole numbers below 2**24 and float32 is exact (and the
    window may take the second), and are scaled once into world units (one rounding, as
    the float path rounds each pass's result); the last pass then works in float64 on
    them, by the envelopes or, on a small volume where it is cheaper, by a window
    (``line_pass``), as everywhere else."""
    usual = _pass_axes(sites.shape)
    orders = [usual] + [(a, *(x for x in range(3) if x != a)) for a in range(3) if a != usual[0]]  # each axis last
    pair = None
    for axes in orders:
        pair = integer_weights([sp[axes[1]], sp[axes[2]]], (sites.shape[axes[1]], sites.shape[axes[2]]))
        if pair is not None:
            break
    a, b, c = axes
    if pair is None:
        f, axes = _passes(sites, sp, [s * s for s in sp], np.float32, np.float64)
        return _in_original_order(f, axes, np.sqrt)
    (kb, kc), unit = pair
    f = _row_squared(sites, kc, np.float32, axes)
    line_pass(f, 1, np.sqrt(kb), kb, np.float32)
    f *= np.float32(unit * unit)
    line_pass(f, 0, sp[a], sp[a] * sp[a], np.float64)
    return _in_original_order(f, axes, np.sqrt)


def row_index_distance(sites, limit, axis=-1):
    """Distance in voxels along ``axis`` to the nearest site where it is below ``limit``;
    elsewhere (farther, or no site on the row) some value of at least ``limit``, which the
    callers map to "far" (a table lookup with mode "clip", or a comparison).

    Along the last axis by accumulation; along another one plane by plane, which NumPy
    runs faster there than an accumulation (whose inner loop would be the strided axis).
    """
    axis = axis % sites.ndim
    n = sites.shape[axis]
    small = n < 8000 and limit < (1 << 14)  # int16 halves the memory traffic
    itype = np.int16 if small else np.int32
    big = itype(1 << 14) if small else itype(1 << 30)
    i = np.arange(n, dtype=itype).reshape((-1,) + (1,) * (sites.ndim - 1 - axis))
    # where(sites, i, -big) and where(sites, i, big) by products: NumPy's where broadcasts i
    # several times slower.
    left = sites.astype(bool, copy=False).astype(itype)
    right = left.copy()
    left *= i + big
    left -= big
    right *= i - big
    right += big
    if axis == sites.ndim - 1:
        np.maximum.accumulate(left, axis=-1, out=left)
        back = right[..., ::-1]  # the nearest site at or after each voxel, in place
        np.minimum.accumulate(back, axis=-1, out=back)
    else:
        lo, hi = np.moveaxis(left, axis, 0), np.moveaxis(right, axis, 0)
        for p in range(1, n):
            np.maximum(lo[p], lo[p - 1], out=lo[p])
        for p in range(n - 2, -1, -1):
            np.minimum(hi[p], hi[p + 1], out=hi[p])
    np.subtract(i, left, out=left)
    np.subtract(right, i, out=right)
    np.minimum(left, right, out=left)
    return left
