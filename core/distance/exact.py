"""Exact Euclidean distance transforms: separable lower envelopes, a band, and brute force.

``edt_squared`` follows Felzenszwalb & Huttenlocher, "Distance transforms of sampled
functions", Theory of Computing 8 (2012): one exact 1-D pass along x, then along y and z
the lower envelope of the parabolas ``f(q) + w**2 (p - q)**2``. Each pass is vectorised
over all lines of the axis at once (the stack of every line advances together, position by
position), in chunks of lines so that temporaries stay small. On a volume that fits one
chunk a pass may instead take a window, min over t of f(p + t) + w**2 t**2 for t = 1, 2, ...
until no voxel can improve, where a pilot on a few lines prices it cheaper (``line_pass``).
"""
from __future__ import annotations

import threading

import numpy as np

from ..parallel import map_chunks

# Stand-in for "no site on this line": finite, so envelope arithmetic never meets inf - inf,
# and representable in float32, so float32 intermediates can carry it.
_BIG = 1e30
_CHUNK_VOXELS = 5 << 19
# One thread for the envelopes: an envelope step is a dozen NumPy calls on a few thousand
# values each, too short to pay for handing the GIL over (two threads measured slower).
_ENVELOPE_THREADS = 1


def _envelope_lines(f, w, dst, scratch=None, work=np.float64, origin=0):
    """Lower envelope along axis 0 of ``f`` (n + 1, L), all L lines at once, into ``dst``.

    dst[p, l] = min_q f[q + 1, l] + w**2 (p - origin - q)**2 for every row p of ``dst``
    (there may be more rows than n: ``f`` may hold just the positions origin ..
    origin + n - 1 where some line has a site), cast to dst's dtype. Every line must hold
    a site (a value below ``_BIG``), so every result is finite. Row 0 of ``f`` is scratch
    (set to 0), so that ``f`` shares row numbers with the stacks below. Every position
    pushes its parabola (``_BIG`` stands in for "no site", so no line ever skips), which
    lets the stacks be linked lists in position-major logs: parabola q lives in row q + 1
    (left boundary ``z``, the row of the parabola below it ``below``), so a push is a
    contiguous row write and the apex is the row number minus one. Row 0 is a sentinel at
    apex -1 that every real parabola beats; its boundary is NaN, so the pop test
    ``s <= z`` never removes it. The envelope is read back from the top, p descending.

    With g = f + w**2 apex**2 (a parabola's value at 0), parabola q beats parabola t from
    ``(g_q - g_t) / (2 w**2 (q - t))`` on; boundaries are kept scaled by 2 w**2, so the
    intersection takes no further product; where 2 w**2 is a power of two (equal spacing,
    2 : 1 : 1) the scaling changes no test, and elsewhere a boundary is still one correctly
    rounded quotient of exact numbers, which is what ``integer_weights`` relies on.
    """
    n, L = f.shape[0] - 1, f.shape[1]
    w2 = work(w * w)
    w2x2 = work(2.0 * w * w)
    z, below = _buffers(scratch, n + 1, L, work)
    # The parabolas' values at x = 0, g = f + w**2 apex**2, are not logged: a pop adds the
    # apex term from a table, and logging g would cost more in memory traffic.
    f[0] = 0
    apex2 = w2 * (np.arange(n + 1, dtype=np.float64) - 1) ** 2
    apex2[0] = np.inf
    apex2 = apex2.astype(work)
    z[0] = np.nan
    z[1] = -np.inf  # the first parabola beats the sentinel everywhere
    below[1:] = np.arange(n, dtype=np.int16)[:, None]  # the default link: the row pushed just before
    rowL = np.arange(n + 1, dtype=np.intp) * L
    ff, zf, bf = f.ravel(), z.ravel(), below.ravel()
    gprev, gq = f[1] + apex2[1], np.empty(L, dtype=work)
    for q in range(1, n):
        # Each line's top is the parabola pushed last (row q), so the first test reads
        # whole rows; only lines that pop follow their links.
        s = z[q + 1]
        np.add(f[q + 1], apex2[q + 1], out=gq)
        np.subtract(gq, gprev, out=s)
        ii = np.flatnonzero(s <= z[q])
        at = rowL[q] + ii
        while ii.size:
            # int16 links index slowly: each is widened once (the same below).
            t = bf[at]
            tp = t.astype(np.intp)
            below[q + 1, ii] = t
            at = rowL[tp] + ii
            si = (gq[ii] - (ff[at] + apex2[tp])) / ((q + 1) - t)
            s[ii] = si
            keep = si <= zf[at]
            ii, at = ii[keep], at[keep]
        gprev, gq = gq, gprev
    # Read back from the top: each line's top parabola (row), its boundary and its value at
    # the apex, kept apart so that only lines that pop read the logs.
    top = np.full(L, n, dtype=np.int16)
    attop = rowL[n] + np.arange(L, dtype=np.intp)
    ztop, ftop = z[n].copy(), f[n].copy()
    d = np.empty(L, dtype=work)
    shape = dst.shape[1:]
    for p in range(dst.shape[0] - 1, -1, -1):
        pl = p - origin
        zp = pl * w2x2
        ii = np.flatnonzero(zp <= ztop)
        while ii.size:
            t = bf[attop[ii]]
            top[ii] = t
            at = rowL[t.astype(np.intp)] + ii
            attop[ii] = at
            ftop[ii] = ff[at]
            zi = zf[at]
            ztop[ii] = zi
            ii = ii[zp <= zi]
        np.subtract(pl + 1, top, out=d, casting="unsafe")
        np.square(d, out=d)
        if w2 != 1:
            d *= w2
        d += ftop
        dst[p] = d.reshape(shape)


def _buffers(scratch, rows, L, work=np.float64):
    """(z, below) work arrays of shape (rows, L), reusing ``scratch`` (a dict) if given.

    Reuse matters: fresh arrays this size cost more in page faults than the pass itself.
    """
    size = rows * L
    if scratch is None:
        scratch = {}
    if scratch.get("size", 0) < size or scratch.get("work") != work:
        # int16 row links: lines are at most 32766 voxels long (checked by envelope_pass).
        scratch.update(size=size, work=work, z=np.empty(size, dtype=work), b=np.empty(size, dtype=np.int16))
    return tuple(scratch[k][:size].reshape(rows, L) for k in ("z", "b"))


def envelope_pass(f, axis, w, work=np.float64):
    """In place: f <- min_q f[..q..] + w**2 (p - q)**2 along ``axis`` of a 3-D array.

    float64 arrays keep ``_BIG`` for "no site"; float32 arrays hold inf there (each chunk
    is computed in ``work`` precision and rounded once on the way back).
    """
    n = f.shape[axis]
    if n > 32766:
        raise ValueError(f"the exact transform supports up to 32766 voxels per axis, got {f.shape}")
    g = np.moveaxis(f, axis, 0)  # view, (n, a, b)
    a, b = g.shape[1], g.shape[2]
    budget = _CHUNK_VOXELS if work == np.float32 else _CHUNK_VOXELS // 2  # same bytes either way
    rows = max(1, min(a, budget // max(1, n * b)))
    local = threading.local()

    def chunk(r0):
        if not hasattr(local, "scratch"):
            local.scratch = {}
        blk = g[:, r0:r0 + rows, :]
        live = np.flatnonzero(blk.min(axis=0).ravel() < _BIG * 0.5)
        if live.size == 0:
            return  # no site on any line: already "no site" everywhere
        # Only positions where some line has a site push parabolas: after the pass along x,
        # every row without a site is "no site" on all its lines, often half of the array,
        # and each such push costs a pop.
        pos = np.flatnonzero(blk.min(axis=(1, 2)) < _BIG * 0.5)
        q0, q1 = int(pos[0]), int(pos[-1]) + 1
        lines = np.empty((q1 - q0 + 1, live.size), dtype=work)
        if live.size == blk.shape[1] * b:
            lines[1:].reshape((q1 - q0,) + blk.shape[1:])[...] = blk[q0:q1]
            dst = blk
        else:  # lines without any site stay as they are
            rr, bb = np.divmod(live, b)
            lines[1:] = blk[q0:q1, rr, bb]
            dst = np.empty((n, live.size), dtype=f.dtype)
        if f.dtype != np.float64:
            np.minimum(lines, _BIG, out=lines)  # inf -> _BIG
        _envelope_lines(lines, w, dst, local.scratch, work, origin=q0)
        if dst is not blk:
            blk[:, rr, bb] = dst

    map_chunks(chunk, range(0, a, rows), threads=_ENVELOPE_THREADS)


# What the two ways of taking a pass cost on a volume that fits one chunk, in ns, fitted to
# the table of bench/passes.py (both ways forced on a dozen volumes): an envelope step
# costs _ENVELOPE_STEP_NS plus _ENVELOPE_LINE_NS per line, a window step _DENSE_NS per voxel
# while every voxel takes it, then _SPARSE_NS per voxel still open, and _WINDOW_STEP_NS in
# calls either way. A window pass switches from the first to the second once fewer than
# _SPARSE_BELOW of the voxels on lines with a site are open; it checks every _CHECK steps.
_ENVELOPE_STEP_NS, _ENVELOPE_LINE_NS = 45_000.0, 25.0
_DENSE_NS, _SPARSE_NS, _WINDOW_STEP_NS = 0.7, 8.5, 15_000.0
_SPARSE_BELOW, _CHECK = 0.1, 3
# The model is rough (on this shared machine one pass's time swings 2x between runs), so a
# window pass is taken only where it promises a clear gain.
_WINDOW_BELOW = 0.75
# "auto" picks by the cost model; tests force "envelope" or "window".
_PASS = "auto"


def line_pass(f, axis, w, w2, work):
    """In place: f <- min_q f[..q..] + w**2 (p - q)**2 along ``axis``, by ``envelope_pass``
    or, on a volume that fits one chunk and holds whole numbers (float32 work), by
    ``window_pass`` where ``window_cost`` predicts it cheaper. Both are exact; which one
    runs changes no bit of the result, only the time."""
    if _PASS == "window" or (_PASS == "auto" and work == np.float32 and f.size <= _CHUNK_VOXELS
                             and window_cost(f, axis, w2) < _WINDOW_BELOW):
        window_pass(f, axis, w2)
    else:
        envelope_pass(f, axis, w, work)


def _window_steps(g, src, tmp, w2, dead):
    """Window steps t = 1, 2, ... on every voxel of ``g`` (n, ...) at once, in place:
    g <- min(g, src[p - t] + w2 t**2, src[p + t] + w2 t**2). Yields (t, open) every
    ``_CHECK`` steps and at the last, ``open`` the number of voxels that a later step could
    still lower (value above w2 (t + 1)**2), less ``dead`` (voxels of lines without a site,
    which stay inf)."""
    n, dt = g.shape[0], g.dtype.type
    for t in range(1, n):
        _window_step(g, src, tmp, t, dt(w2 * t * t))
        if t % _CHECK == 0 or t == n - 1:
            yield t, np.count_nonzero(g > dt(w2 * (t + 1) ** 2)) - dead


def _window_step(g, src, tmp, t, weight):
    """One window step along axis 0, in place: g <- min(g, src[p -+ t] + weight)."""
    np.add(src, weight, out=tmp)  # both directions take the same weight
    np.minimum(g[t:], tmp[:-t], out=g[t:])
    np.minimum(g[:-t], tmp[t:], out=g[:-t])


def window_pass(f, axis, w2):
    """In place: f <- min_t f[p + t] + w2 t**2 along ``axis``, over every t on the line (the
    pass of ``envelope_pass`` with w2 = w**2).

    Each candidate is one sum, so whole numbers below 2**24 in float32 come out exact, as
    from the envelopes. Step t adds the candidates t voxels away on both sides; a voxel
    whose value is at most w2 (t + 1)**2 is final, since every later candidate is larger.
    While many voxels are open all of them take each step (three whole-array operations);
    once fewer than ``_SPARSE_BELOW`` are, the open ones go on alone, by flat index. Where
    distances are short against the lines (a noisy segmentation's dense surface) this
    ends in far fewer steps than the envelopes' one per voxel of line, each of which costs a
    dozen calls or more whatever the number of lines.
    """
    if f.shape[axis] < 2:
        return
    view = np.moveaxis(f, axis, 0)
    # The steps shift whole planes of C-contiguous (n, ...) arrays: shifted along an inner
    # axis the same operations took 1.8x as long (axis 1 of 96**3, float32).
    src = np.array(view, order="C")
    g = view if view.flags.c_contiguous else src.copy()
    _window(g, src, w2)
    if g is not view:
        view[...] = g


def _window(g, src, w2):
    """``window_pass`` along axis 0 of C-contiguous ``g`` (in place), ``src`` its input."""
    n = g.shape[0]
    tmp = np.empty_like(src)
    live = g.min(axis=0) < np.inf
    dead = n * (live.size - np.count_nonzero(live))
    if dead == g.size:
        return  # no site on any line
    for t, m in _window_steps(g, src, tmp, w2, dead):
        if m <= 0:
            return
        if m < _SPARSE_BELOW * (g.size - dead):
            open_ = g > g.dtype.type(w2 * (t + 1) ** 2)
            open_ &= live
            _sparse_window(g, src, np.flatnonzero(open_), w2, t)
            return


def _sparse_window(g, src, idx, w2, t):
    """Window steps t + 1, ... of ``_window`` for the voxels at flat indices ``idx`` of ``g``
    alone, gathering ``src`` t voxels away on both sides."""
    n, dt = g.shape[0], g.dtype.type
    plane = g[0].size
    first = idx % plane
    last = first + (n - 1) * plane
    gf, sf = g.reshape(-1), src.reshape(-1)
    val = gf[idx]
    j, a, b = np.empty_like(idx), np.empty(idx.size, g.dtype), np.empty(idx.size, g.dtype)
    while t < n - 1 and idx.size:
        t += 1
        # Past the line's end the index stays at its end: that candidate was beaten by the
        # end's own, taken at a shorter distance, so no mask is needed.
        np.add(idx, t * plane, out=j)
        np.minimum(j, last, out=j)
        np.take(sf, j, out=a)
        np.subtract(idx, t * plane, out=j)
        np.maximum(j, first, out=j)
        np.take(sf, j, out=b)
        np.minimum(a, b, out=a)
        a += dt(w2 * t * t)
        np.minimum(val, a, out=val)
        if t % _CHECK == 0:
            keep = val > dt(w2 * (t + 1) ** 2)
            gf[idx] = val
            idx, val, first, last = idx[keep], val[keep], first[keep], last[keep]
            j, a, b = j[:idx.size], a[:idx.size], b[:idx.size]
    gf[idx] = val


def window_cost(f, axis, w2):
    """Predicted time of ``window_pass`` over that of ``envelope_pass`` for this pass.

    The window pass's cost follows the distances (how many steps until few voxels are
    open, then how many stay open), which only the data tell: a pilot (``window_work``)
    takes the same steps on every s-th line in both other axes, and the counts of open
    voxels it finds price the pass by the constants above. It stops as soon as that price
    passes ``_WINDOW_BELOW`` of the envelopes' (a ratio above that means "at least"), so a
    volume of long distances learns so early: 0.6 ms on a ball of radius 30 in 96**3, whose
    envelope pass takes 20-30 ms.
    """
    envelope = envelope_ns(f.shape[axis], f.size // max(1, f.shape[axis]))
    return _window_ns(window_work(f, axis, w2, _WINDOW_BELOW * envelope)) / envelope


def envelope_ns(n, lines):
    """The cost model's time of an envelope pass over ``lines`` lines of ``n`` voxels."""
    return n * (_ENVELOPE_STEP_NS + _ENVELOPE_LINE_NS * lines)


def _window_ns(work):
    dense, sparse, steps = work
    return _DENSE_NS * dense + _SPARSE_NS * sparse + _WINDOW_STEP_NS * steps


def window_work(f, axis, w2, limit=np.inf):
    """(dense, sparse, steps) a ``window_pass`` would take, from a pilot on every s-th line
    in both other axes (about 64 lines): voxel steps taken by all voxels together, voxel
    steps of open voxels alone (both scaled to the whole volume), and steps. The pilot
    stops once their price (``_window_ns``) exceeds ``limit`` ns."""
    g = np.moveaxis(f, axis, 0)
    n, lines = g.shape[0], g[0].size
    s = max(1, int(np.sqrt(lines / 64)))
    p = g[:, ::s, ::s].copy()  # never f itself: the pilot writes
    live = np.count_nonzero(p.min(axis=0) < np.inf) if p.size else 0
    if n < 2 or live == 0:
        return 0.0, 0.0, 0
    dead = n * (p[0].size - live)
    scale = f.size / p.size
    work, was_open, dense, done = [0.0, 0.0, 0], n * live, True, 0
    for t, m in _window_steps(p, p.copy(), np.empty_like(p), w2, dead):
        if dense:
            work[0] += (t - done) * f.size
        else:
            work[1] += (t - done) * was_open * scale
        work[2] += t - done
        done, was_open = t, m
        dense = dense and m >= _SPARSE_BELOW * n * live
        if m <= 0 or _window_ns(work) > limit:
            break
    return tuple(work)


def _pass_axes(shape):
    """The order (a, b, c) of the passes: the exact 1-D pass along axis c, then the
    envelopes along b and then a.

    The 1-D pass costs little; an envelope step is a dozen NumPy calls or more whatever the
    number of lines, and while a volume fits one chunk those calls are most of its cost, so
    there the 1-D pass takes the longest axis, which leaves the envelopes fewest steps (the
    VTK head, 93 x 64 x 64: 0.75-0.8x the time along x). Larger volumes keep x: there an
    envelope's cost follows its lines' memory traffic more than its steps, and the CThead
    laid out as 256 x 256 x 99 measured 1.3x slower with the 1-D pass along z.
    """
    if int(np.prod(shape)) > _CHUNK_VOXELS or shape[2] >= max(shape):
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

    float64 marks "no site" with ``_BIG``, float32 with inf. Along x, chunked over z for
    cache; along another axis (small volumes only, see ``_pass_axes``) in one piece.
    """
    axis = axes[2]
    f = np.empty(tuple(sites.shape[a] for a in axes), dtype=dtype)
    none = np.inf if dtype == np.float32 else _BIG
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
        squares(_row_index_distance(sites, far, axis).transpose(axes), f)
        return f
    step = max(1, (_CHUNK_VOXELS // 8) // max(1, sites[0].size))

    def rows(z0):
        squares(_row_index_distance(sites[z0:z0 + step], far), f[z0:z0 + step])

    map_chunks(rows, range(0, sites.shape[0], step))
    return f


def edt_squared(sites, spacing):
    """Exact squared Euclidean distance from every voxel to the nearest True voxel of ``sites``.

    ``spacing`` is (z, y, x). Voxels with no site anywhere get ``inf``. float64 throughout.
    """
    sp = [float(s) for s in spacing]
    f, axes = _passes(sites, sp, [s * s for s in sp], np.float64, np.float64)
    f[f >= _BIG * 0.5] = np.inf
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
    ratio = _unit_ratio(spacing, max_denominator)
    if ratio is None:
        return None
    k, den = ratio
    n = np.asarray(shape, dtype=np.float64)
    if (k * (n - 1) ** 2).sum() >= 2.0 ** 24 or (2 * k * n ** 2).max() >= 2.0 ** 24:
        return None
    return k, float(np.min(spacing)) / np.sqrt(den)


def _unit_ratio(spacing, max_denominator):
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
    bit for bit on squared distances). In that unit a volume that fits one chunk may take a
    pass by a window instead (``line_pass``), whose every candidate is one exact sum; it
    holds up to three more float32 copies of the volume (12 bytes per voxel) while it runs.
    """
    sp = [float(s) for s in spacing]
    ints = integer_weights(sp, sites.shape)
    if ints is None:
        f, axes = _passes(sites, sp, [s * s for s in sp], np.float32, np.float64)
        return _in_original_order(f, axes, np.sqrt)
    k, unit = ints
    f, axes = _passes(sites, np.sqrt(k), k, np.float32, np.float32)
    f = _in_original_order(f, axes, np.sqrt)
    if unit != 1.0:
        f *= np.float32(unit)
    return f


def _window_lines(g, weight, radius, cap):
    """In place on a (n, ...) block: g <- min(cap, min_{|t|<=radius} g[p+t] + weight(t))."""
    src = np.empty_like(g)  # g's own memory order, so every operation below runs along it
    np.copyto(src, g)
    tmp = np.empty_like(g)
    for t in range(1, min(radius, g.shape[0] - 1) + 1):
        _window_step(g, src, tmp, t, weight(t))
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
    ratio = _unit_ratio(spacing, max_denominator)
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
    step = max(1, _CHUNK_VOXELS // max(1, sites.size // max(1, m)))

    table = np.array([min(weight(c, t), cap) for t in range(radii[c] + 2)], dtype=dtype)

    def rows(i0):
        sl = (slice(None),) * across + (slice(i0, i0 + step),)
        np.take(table, _row_index_distance(sites[sl], radii[c] + 1, axis=c), out=f[sl], mode="clip")

    map_chunks(rows, range(0, m, step))
    for axis in [a for a in (1, 0, 2) if a != c]:
        radius = radii[axis]
        if radius <= 0:
            continue
        g = np.moveaxis(f, axis, 0)
        other = 1  # chunk along one of the axes not being windowed
        n_other = g.shape[other]
        cstep = max(1, _CHUNK_VOXELS // max(1, g.size // max(1, n_other)))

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


def _row_index_distance(sites, limit, axis=-1):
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
    # slowly (0.9 ms against 0.2 ms on 96**3).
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


def brute_squared(sites, spacing, max_pairs=2e9):
    """All-pairs reference: squared distance from each voxel to every site, minimised.

    For small volumes and tests only; refuses work above ``max_pairs`` voxel-site pairs.
    """
    sp = np.asarray(spacing, dtype=np.float64)
    pts = np.argwhere(sites).astype(np.float64) * sp
    n_vox = sites.size
    if pts.shape[0] == 0:
        return np.full(sites.shape, np.inf)
    pairs = float(n_vox) * pts.shape[0]
    if pairs > max_pairs:
        raise ValueError(
            f"method='brute' would compare {n_vox} voxels with {pts.shape[0]} surface voxels "
            f"({pairs:.3g} pairs, limit {max_pairs:.3g}); use method='exact' for volumes this large")
    grid = np.indices(sites.shape).reshape(3, -1).T.astype(np.float64) * sp
    out = np.empty(n_vox)
    step = max(1, int(4_000_000 // pts.shape[0]))
    for i in range(0, n_vox, step):
        q = grid[i:i + step]
        d = q[:, None, :] - pts[None, :, :]
        out[i:i + step] = np.einsum("ijk,ijk->ij", d, d).min(axis=1)
    return out.reshape(sites.shape)
