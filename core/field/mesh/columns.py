"""Per-face arrays past NumPy's slow paths: reductions over their short axis (a face's three
corners or edges), and the order of their integer keys."""
from __future__ import annotations

import numpy as np


def across(ufunc, a):
    """``ufunc`` reduced over axis 1 of ``a`` (m, k, ...), a column at a time: on a million
    faces NumPy reduces an axis of three 3-20x slower than it combines three columns."""
    out = ufunc(a[:, 0], a[:, 1])
    for i in range(2, a.shape[1]):
        ufunc(out, a[:, i], out=out)
    return out


def sort_order(keys, below):
    """(``keys`` sorted, the order that sorts them) for int64 keys in [0, below), ties in
    their first order. Where a key and its position fit in 63 bits together, one sort of the
    two packed: NumPy sorts int64 with SIMD but argsorts them without (3.9M keys: 24 against
    78 ms). Otherwise a stable argsort."""
    keys = np.asarray(keys, dtype=np.int64)
    shift = max(int(keys.size - 1).bit_length(), 1)
    if int(below - 1).bit_length() + shift > 63:
        order = np.argsort(keys, kind="stable")
        return keys[order], order
    packed = np.sort((keys << shift) | np.arange(keys.size, dtype=np.int64))
    order = packed & ((1 << shift) - 1)
    packed >>= shift
    return packed, order


def _leads(sorted_keys):
    """Where each run of equal sorted keys starts."""
    lead = np.empty(sorted_keys.size, dtype=bool)
    lead[:1] = True
    np.not_equal(sorted_keys[1:], sorted_keys[:-1], out=lead[1:])
    return lead


def unique_inverse(keys, below):
    """``np.unique(keys, return_inverse=True)`` for int64 keys in [0, below), by
    ``sort_order`` (a million faces' edges 112 -> 45 ms)."""
    sorted_keys, order = sort_order(keys, below)
    lead = _leads(sorted_keys)
    inverse = np.empty(sorted_keys.size, dtype=np.int64)
    inverse[order] = np.cumsum(lead) - 1
    return sorted_keys[lead], inverse


def unique_first(keys, below):
    """``np.unique(keys, return_index=True)`` for int64 keys in [0, below): the sorted
    distinct keys and where each first occurs (``sort_order``'s ties keep their order)."""
    sorted_keys, order = sort_order(keys, below)
    lead = _leads(sorted_keys)
    return sorted_keys[lead], order[lead]
