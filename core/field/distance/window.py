"""A pass taken by a window instead of the envelopes, and the cost model that picks one.

On a volume that fits one chunk, a pass may instead take a window: f(p) <- min over t of
f(p + t) + w**2 t**2 for t = 1, 2, ... until no voxel can improve. Every candidate is one
sum in the pass's working precision: in float32 whole units it is exact, and in float64
(a scan's slices, whose spacing shares no unit with its pixels) it is the envelope's own
sum for that candidate, so the window returns the least candidate where the envelopes
return the one their boundaries pick, which is the same one up to float64 rounding of
those boundaries (no voxel of the tests' volumes differs). Only the time differs, and a
pilot on a few lines prices it (``window_cost``).
"""
from __future__ import annotations

import numpy as np

from . import envelope

# What the two ways of taking a pass cost on a volume that fits one chunk, in ns, fitted to
# the tables of bench/passes.py (both ways forced on a dozen volumes), per working
# precision: an envelope step costs ENVELOPE_STEP plus ENVELOPE_LINE per line, a window step
# DENSE per voxel while every voxel takes it, then SPARSE per voxel still open, and
# WINDOW_STEP in calls either way. A window pass switches from the first to the second once
# fewer than _SPARSE_BELOW of the voxels on lines with a site are open; it checks every
# _CHECK steps.
COSTS_NS = {
    "float32": {"ENVELOPE_STEP": 28_600.0, "ENVELOPE_LINE": 9.1, "DENSE": 0.24, "SPARSE": 3.5, "WINDOW_STEP": 9_700.0},
    "float64": {"ENVELOPE_STEP": 54_000.0, "ENVELOPE_LINE": 7.7, "DENSE": 0.50, "SPARSE": 3.1, "WINDOW_STEP": 30_000.0},
}
_SPARSE_BELOW, _CHECK = 0.1, 3
# The model is rough (bench/passes.py shows how rough), so a window pass is taken only
# where it promises a clear gain.
_WINDOW_BELOW = 0.75
# "auto" picks by the cost model; tests force "envelope" or "window".
_PASS = "auto"


def line_pass(f, axis, w, w2, work):
    """In place: f <- min_q f[..q..] + w**2 (p - q)**2 along ``axis``, by ``envelope_pass``
    or, on a float32 volume (inf: no site) that fits one chunk, by ``window_pass`` where
    ``window_cost`` predicts it cheaper, either in ``work`` precision. Both are exact
    (module docstring); which one runs changes only the time."""
    if _PASS == "window" or (_PASS == "auto" and f.dtype == np.float32 and f.size <= envelope.CHUNK_VOXELS
                             and window_cost(f, axis, w2, work) < _WINDOW_BELOW):
        window_pass(f, axis, w2, work)
    else:
        envelope.envelope_pass(f, axis, w, work)


def _window_steps(g, src, tmp, w2, dead):
    """Window steps t = 1, 2, ... on every voxel of ``g`` (n, ...) at once, in place:
    g <- min(g, src[p - t] + w2 t**2, src[p + t] + w2 t**2). Yields (t, open) every
    ``_CHECK`` steps and at the last, ``open`` the number of voxels that a later step could
    still lower (value above w2 (t + 1)**2), less ``dead`` (voxels of lines without a site,
    which stay inf)."""
    n, dt = g.shape[0], g.dtype.type
    for t in range(1, n):
        window_step(g, src, tmp, t, dt(w2 * (t * t)))
        if t % _CHECK == 0 or t == n - 1:
            yield t, np.count_nonzero(g > dt(w2 * (t + 1) ** 2)) - dead


def window_step(g, src, tmp, t, weight):
    """One window step along axis 0, in place: g <- min(g, src[p -+ t] + weight)."""
    np.add(src, weight, out=tmp)  # both directions take the same weight
    np.minimum(g[t:], tmp[:-t], out=g[t:])
    np.minimum(g[:-t], tmp[t:], out=g[:-t])


def window_pass(f, axis, w2, work=None):
    """In place: f <- min_t f[p + t] + w2 t**2 along ``axis``, over every t on the line (the
    pass of ``envelope_pass`` with w2 = w**2), each candidate summed in ``work`` (default:
    f's dtype) and the result rounded once into f.

    Each candidate is one sum, so whole numbers below 2**24 in float32 come out exact, as
    from the envelopes; in float64 it is the envelopes' sum f[q] + (p - q)**2 w2. Step t
    adds the candidates t voxels away on both sides; a voxel whose value is at most
    w2 (t + 1)**2 is final, since every later candidate is larger.
    While many voxels are open all of them take each step (three whole-array operations);
    once fewer than ``_SPARSE_BELOW`` are, the open ones go on alone, by flat index. Where
    distances are short against the lines (a noisy segmentation's dense surface) this
    ends in far fewer steps than the envelopes' one per voxel of line, each of which costs a
    dozen calls or more whatever the number of lines.
    """
    if f.shape[axis] < 2:
        return
    view = np.moveaxis(f, axis, 0)
    work = f.dtype if work is None else np.dtype(work)
    # The steps shift whole planes of C-contiguous (n, ...) arrays: shifted along an inner
    # axis the same operations stride through memory and take longer.
    src = np.array(view, dtype=work, order="C")
    g = view if view.flags.c_contiguous and view.dtype == work else src.copy()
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
        a += dt(w2 * (t * t))
        np.minimum(val, a, out=val)
        if t % _CHECK == 0:
            keep = val > dt(w2 * (t + 1) ** 2)
            gf[idx] = val
            idx, val, first, last = idx[keep], val[keep], first[keep], last[keep]
            j, a, b = j[:idx.size], a[:idx.size], b[:idx.size]
    gf[idx] = val


def window_cost(f, axis, w2, work=np.float32):
    """Predicted time of ``window_pass`` over that of ``envelope_pass`` for this pass, both
    in ``work`` precision (``COSTS_NS``).

    The window pass's cost follows the distances (how many steps until few voxels are
    open, then how many stay open), which only the data tell: a pilot (``window_work``)
    takes the same steps on every s-th line in both other axes, and the counts of open
    voxels it finds price the pass by the constants above. It stops as soon as that price
    passes ``_WINDOW_BELOW`` of the envelopes' (a ratio above that means "at least"), so a
    volume of long distances learns so early, at a small share of an envelope pass's time.
    """
    costs = COSTS_NS[np.dtype(work).name]
    env_ns = envelope_ns(f.shape[axis], f.size // max(1, f.shape[axis]), costs)
    return window_ns(window_work(f, axis, w2, _WINDOW_BELOW * env_ns, costs), costs) / env_ns


def envelope_ns(n, lines, costs=COSTS_NS["float32"]):
    """The cost model's time of an envelope pass over ``lines`` lines of ``n`` voxels."""
    return n * (costs["ENVELOPE_STEP"] + costs["ENVELOPE_LINE"] * lines)


def window_ns(work, costs=COSTS_NS["float32"]):
    """The cost model's time of a window pass that does ``work`` (``window_work``)."""
    dense, sparse, steps = work
    return costs["DENSE"] * dense + costs["SPARSE"] * sparse + costs["WINDOW_STEP"] * steps


def window_work(f, axis, w2, limit=np.inf, costs=COSTS_NS["float32"]):
    """(dense, sparse, steps) a ``window_pass`` would take, from a pilot on every s-th line
    in both other axes (about 64 lines): voxel steps taken by all voxels together, voxel
    steps of open voxels alone (both scaled to the whole volume), and steps. The pilot
    stops once their price (``window_ns`` at ``costs``) exceeds ``limit`` ns. The counts
    do not depend on the precision: the pilot steps in f's own."""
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
        if m <= 0 or window_ns(work, costs) > limit:
            break
    return tuple(work)
