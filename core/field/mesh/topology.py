"""A mesh's topology and what the sign of its field needs from it: vertices welded by
position, snapping, and the sign carried from band voxels to the rest of the grid."""
from __future__ import annotations

import numpy as np

from ..parallel import map_chunks
from .columns import across


def weld(v, f):
    """Faces re-indexed so that vertices at one position share one index.

    CAD exports (STL) give every triangle its own three vertices; keyed by index, every
    edge would be a rim, and the sign would have to close the whole mesh with caps.
    """
    return _groups(v)[f]


def _groups(v):
    """Per row of ``v`` (n, 3), a number shared by the rows of one value and no other.

    Rows all distinct (a mesh that is welded already, as Blender's are) keep their own index:
    a hash of the three coordinates' bits, sorted (a million vertices: 8 ms), shows no two
    alike, and equal rows always hash alike. Otherwise the number of the row's distinct value
    in sorted order, as ``np.unique(v, axis=0, return_inverse=True)`` gives it, three times
    faster (a lexsort of the columns, not a sort of the rows as bytes: 73 ms)."""
    v = v + 0.0  # -0.0 and 0.0 are one position
    bits = v.view(np.uint64)
    h = np.zeros(len(v), dtype=np.uint64)
    for i in range(3):
        h = _mix(h ^ bits[:, i])
    h.sort()
    if not (h[1:] == h[:-1]).any():
        return np.arange(len(v), dtype=np.int64)
    order = np.lexsort((v[:, 2], v[:, 1], v[:, 0]))
    s = np.take(v, order, axis=0)
    new = np.r_[True, across(np.logical_or, s[1:] != s[:-1])]
    inv = np.empty(len(v), np.int64)
    inv[order] = np.cumsum(new) - 1
    return inv


def _mix(z):
    """SplitMix64's finalizer (Steele et al. 2014): every bit of ``z`` (uint64) moves every bit out."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


def snap(v, tolerance):
    """Vertices that round to the same cell of size ``tolerance`` moved to their mean, so
    that nearly coincident corners (a soup written with rounding) become one point; the
    faces keep their indices. Distances change by about ``tolerance`` at most."""
    _, inv, counts = np.unique(np.round(v / tolerance), axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    mean = np.zeros((len(counts), 3))
    np.add.at(mean, inv, v)
    return (mean / counts[:, None])[inv]


def propagate_sign(inside_seed, seeded):
    """Sign of the city-block-nearest seed voxel for every voxel (ties: outside).

    Keys are 2 x distance + inside bit, swept forward and back along each axis; int32
    (half the memory traffic) unless the grid is long enough for its distances to need more.
    """
    kind = np.int32 if 2 * sum(inside_seed.shape) < 1 << 29 else np.int64
    big = kind(1 << 30) if kind is np.int32 else kind(1 << 62)
    key = np.where(seeded, inside_seed.astype(kind), big)

    def sweep(a, reverse):  # a: (n, ...) lines along axis 0
        n = a.shape[0]
        ramp = (2 * np.arange(n, dtype=kind)).reshape((n,) + (1,) * (a.ndim - 1))
        if reverse:
            ramp = ramp[::-1]
        b = a - ramp
        b = np.flip(b, 0) if reverse else b
        np.minimum.accumulate(b, axis=0, out=b)
        b = np.flip(b, 0) if reverse else b
        b += ramp
        np.minimum(a, b, out=a)

    for axis in range(3):
        a = np.moveaxis(key, axis, 0)
        halves = np.array_split(np.arange(a.shape[1]), 2)  # independent lines, two threads
        for reverse in (False, True):
            map_chunks(lambda h: sweep(a[:, h[0]:h[-1] + 1], reverse), [h for h in halves if h.size])
    return (key & 1).astype(bool) & (key < big)
