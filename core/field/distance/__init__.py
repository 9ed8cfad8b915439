"""Distance fields from voxel volumes (paper Sect. 3.1-3.2).

``distance_field`` segments a volume (eq. 7), takes its surface voxels (eq. 8/12),
classifies inside and outside (eq. 9) and returns the signed distance (eq. 10) to the
nearest surface-voxel centre in world units, by any transform of the paper or exactly.
"""
from __future__ import annotations

import numpy as np

from ..grid import Grid, as_spacing
from .band import edt_squared_band
from .brute import brute_squared
from .chamfer import chamfer, cityblock
from .exact import edt
from .surface import classify, segment, surface_voxels
from .vector import VECTOR_METHODS, vector_distance, vector_sites

METHODS = ("cityblock", "chamfer", "evdt", "vcvdt", "vcvdt8", "exact", "brute")

__all__ = ["distance_field", "unsigned_distance", "METHODS", "segment", "surface_voxels",
           "classify", "vector_sites"]


def unsigned_distance(surface, spacing=(1, 1, 1), method="exact", band=None):
    """Distance (float32, world units) from every voxel to the nearest True voxel of ``surface``.

    ``band`` (world units, or None): with the exact method, distances are exact up to
    ``band`` and equal to ``band`` beyond it (a lower bound there); other methods are
    clamped the same way. Voxels with no surface voxel at all get +inf.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}; got {method!r}")
    sp = as_spacing(spacing)
    surface = np.ascontiguousarray(surface, dtype=bool)
    if band is not None:
        band = float(band)
        if not band > 0 or not np.isfinite(band):
            raise ValueError(f"band must be a positive finite distance in world units or None, got {band}")
    if method == "exact":
        if band is not None and surface.any():
            return edt_squared_band(surface, sp, band, root=True)
        d = edt(surface, sp)
    elif method == "brute":
        d = np.sqrt(brute_squared(surface, sp)).astype(np.float32)
    elif method == "cityblock":
        d = cityblock(surface, sp).astype(np.float32)
    elif method == "chamfer":
        d = chamfer(surface, sp).astype(np.float32)
    else:
        d = vector_distance(surface, sp, method)
    if band is not None:
        np.minimum(d, np.float32(band), out=d)
    return d


def distance_field(volume, threshold=None, method="exact", spacing=(1, 1, 1), signed=True, band=None,
                   progress=None):
    """Signed distance field of a voxel volume (Satherley & Jones 2002, eqs. 7-10).

    Parameters
    ----------
    volume : ndarray (z, y, x), boolean mask, or Grid
        The data f. A boolean array is the object mask S itself. A Grid supplies its own
        spacing (then leave ``spacing`` at its default) and the result is a Grid too.
    threshold : float
        S = {f >= threshold} (eq. 7). Not needed for a boolean mask.
    method : str
        "exact" (default; separable exact Euclidean transform, Felzenszwalb & Huttenlocher
        2012), "vcvdt" (4-pass) and "vcvdt8" (8-pass vector-city VDT, Sect. 3.2), "evdt"
        (Mullikin 1992), "chamfer" (complete 3x3x3, 1/sqrt2/sqrt3), "cityblock", or "brute"
        (all pairs; small volumes only, refused above 2e9 voxel-surface pairs).
    spacing : float or 3 floats
        Voxel size along (z, y, x); all methods weight offsets by it.
    signed : bool
        Negative inside the object (eq. 10). Surface voxels are 0.
    band : float or None
        World distance up to which values must be exact; beyond it the exact method
        returns +-band (a lower bound of the magnitude, right sign) and is much faster.
    progress : optional ``progress(fraction)``, called between stages; it may raise to cancel.

    Returns
    -------
    float32 ndarray of the volume's shape (or a Grid with it): the distance from each
    voxel centre to the nearest surface-voxel centre (surface voxels: in S with a
    26-neighbour outside S; the array border is not a surface, so an object touching it
    is open there). With no surface voxel at all (empty volume, threshold above the
    maximum, or an object filling the array) every voxel is +inf outside / -inf inside.
    """
    grid = volume if isinstance(volume, Grid) else None
    if grid is not None:
        if not np.allclose(as_spacing(spacing), 1.0):
            raise ValueError("spacing comes from the Grid; leave the spacing argument at its default")
        spacing = grid.spacing
        volume = grid.values
    tick = progress if progress is not None else (lambda x: None)
    mask = segment(volume, threshold)
    tick(0.1)
    surf = surface_voxels(np.ascontiguousarray(mask))
    tick(0.3)
    d = unsigned_distance(surf, spacing, method, band)
    tick(0.9)
    if signed:
        inside = mask & ~surf
        np.negative(d, out=d, where=inside)
    if grid is not None:
        return Grid(d, grid.spacing.copy(), grid.origin.copy())
    return d
