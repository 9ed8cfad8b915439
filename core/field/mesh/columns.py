"""Per-face arrays reduced over their short axis (a face's three corners or edges)."""
from __future__ import annotations


def across(ufunc, a):
    """``ufunc`` reduced over axis 1 of ``a`` (m, k, ...), a column at a time: on a million
    faces NumPy reduces an axis of three 3-20x slower than it combines three columns."""
    out = ufunc(a[:, 0], a[:, 1])
    for i in range(2, a.shape[1]):
        ufunc(out, a[:, i], out=out)
    return out
