"""The lower envelope of parabolas along one axis, vectorised over all its lines.

Felzenszwalb & Huttenlocher, "Distance transforms of sampled functions", Theory of
Computing 8 (2012): f(p) <- min_q f(q) + w**2 (p - q)**2 along a line is the lower envelope
of one parabola per site. Every line of the axis advances together, position by position,
in chunks of lines so that temporaries stay small.
"""
from __future__ import annotations

import threading

import numpy as np

from ..parallel import map_chunks

# Stand-in for "no site on this line": finite, so envelope arithmetic never meets inf - inf,
# and representable in float32, so float32 intermediates can carry it.
BIG = 1e30
CHUNK_VOXELS = 5 << 19  # the most voxels a pass works on at once
# One thread for the envelopes: an envelope step is a dozen NumPy calls on a few thousand
# values each, too short to pay for handing the GIL over (bench/passes.py).
_ENVELOPE_THREADS = 1

def _envelope_lines(f, w, dst, scratch=None, work=np.float64, origin=0):
    """Lower envelope along axis 0 of ``f`` (n + 1, L), all L lines at once, into ``dst``.

    dst[p, l] = min_q f[q + 1, l] + w**2 (p - origin - q)**2 for every row p of ``dst``
    (there may be more rows than n: ``f`` may hold just the positions origin ..
    origin + n - 1 where some line has a site), cast to dst's dtype. Every line must hold
    a site (a value below ``BIG``), so every result is finite. Row 0 of ``f`` is scratch
    (set to 0), so that ``f`` shares row numbers with the stacks below. Every position
    pushes its parabola (``BIG`` stands in for "no site", so no line ever skips), which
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

    float64 arrays keep ``BIG`` for "no site"; float32 arrays hold inf there (each chunk
    is computed in ``work`` precision and rounded once on the way back).
    """
    n = f.shape[axis]
    if n > 32766:
        raise ValueError(f"the exact transform supports up to 32766 voxels per axis, got {f.shape}")
    g = np.moveaxis(f, axis, 0)  # view, (n, a, b)
    a, b = g.shape[1], g.shape[2]
    budget = CHUNK_VOXELS if work == np.float32 else CHUNK_VOXELS // 2  # same bytes either way
    rows = max(1, min(a, budget // max(1, n * b)))
    local = threading.local()

    def chunk(r0):
        if not hasattr(local, "scratch"):
            local.scratch = {}
        blk = g[:, r0:r0 + rows, :]
        live = np.flatnonzero(blk.min(axis=0).ravel() < BIG * 0.5)
        if live.size == 0:
            return  # no site on any line: already "no site" everywhere
        # Only positions where some line has a site push parabolas: after the pass along x,
        # every row without a site is "no site" on all its lines, often half of the array,
        # and each such push costs a pop.
        pos = np.flatnonzero(blk.min(axis=(1, 2)) < BIG * 0.5)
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
            np.minimum(lines, BIG, out=lines)  # inf -> BIG
        _envelope_lines(lines, w, dst, local.scratch, work, origin=q0)
        if dst is not blk:
            blk[:, rr, bb] = dst

    map_chunks(chunk, range(0, a, rows), threads=_ENVELOPE_THREADS)
