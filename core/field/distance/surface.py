"""Segmentation, surface extraction and inside/outside classification (paper eqs. 7-10)."""
from __future__ import annotations

import numpy as np


def segment(volume, threshold=None):
    """Object mask ``S = {f >= threshold}`` (eq. 7); a boolean ``volume`` is the mask itself.

    Raises ValueError for a non-3-D volume, NaN values, or a missing threshold.
    """
    f = np.asarray(volume)
    if f.ndim != 3:
        hint = " (use volume[None] for a 2-D image)" if f.ndim == 2 else ""
        raise ValueError(f"volume must be a 3-D array in (z, y, x) order, got ndim={f.ndim}{hint}")
    if f.dtype == np.bool_:
        return f
    if threshold is None:
        raise ValueError("threshold is required unless volume is a boolean mask")
    t = float(threshold)
    if np.isnan(t):
        raise ValueError("threshold must be a number, got NaN")
    if not (np.issubdtype(f.dtype, np.integer) or np.issubdtype(f.dtype, np.floating)):
        raise ValueError(f"volume dtype must be boolean, integer or float, got {f.dtype}")
    if f.dtype.kind == "f" and np.isnan(f).any():
        n = int(np.isnan(f).sum())
        raise ValueError(f"volume contains {n} NaN value(s); replace them before thresholding")
    return f >= t


def erode26(mask):
    """Voxels of ``mask`` whose 26 in-array neighbours all lie in ``mask``.

    Positions outside the array count as inside, so the array's border never creates
    surface: an object touching the border is open there, as in the paper's data.
    The 3x3x3 cube erosion is separable, so it is three 1-D erosions.
    """
    # Two buffers in the array's own (C) order: copies of moved axes would transpose the
    # memory, and every later pass would then stride through it.
    a, b = mask.copy(), np.empty_like(mask)
    for axis in range(3):
        def cut(s):
            return tuple(s if i == axis else slice(None) for i in range(3))
        b[...] = a
        np.logical_and(b[cut(slice(1, None))], a[cut(slice(None, -1))], out=b[cut(slice(1, None))])
        np.logical_and(b[cut(slice(None, -1))], a[cut(slice(1, None))], out=b[cut(slice(None, -1))])
        a, b = b, a
    return a


def surface_voxels(mask):
    """Surface voxels S0 (eq. 8): in the object with a 26-neighbour outside it."""
    return mask & ~erode26(mask)


def classify(mask, surface):
    """Classification C (eq. 9): -1 inside, 0 on the surface, +1 outside, as int8.

    The paper writes "inside" as f > tau; we use the mask itself (f >= tau and not a surface
    voxel) so that voxels equal to the threshold are never both object and outside.
    """
    c = np.ones(mask.shape, dtype=np.int8)
    c[mask] = -1
    c[surface] = 0
    return c
