"""Soft objects: density 1 inside, 0 outside, a linear ramp across the soft region.

``soft_sphere`` is Perlin & Hoffert's sphere (paper eq. 1), linear in |p|^2;
``soft_object`` is Satherley & Jones' version for a distance field (eq. 14), linear in the
distance d itself: D = 1 for d <= r_inner, 0 for d >= r_outer, (r_outer - d)/(r_outer - r_inner)
between. With a signed field, d < 0 inside, so r_inner may be negative (the soft region
then reaches into the object).
"""
from __future__ import annotations

import numpy as np


def check_radii(r_inner, r_outer):
    ri, ro = float(r_inner), float(r_outer)
    if not (np.isfinite(ri) and np.isfinite(ro)):
        raise ValueError(f"r_inner and r_outer must be finite, got {r_inner}, {r_outer}")
    if not ri < ro:
        raise ValueError(f"r_inner must be smaller than r_outer, got r_inner={ri} >= r_outer={ro}")
    return ri, ro


def soft_object(d, r_inner, r_outer):
    """Eq. 14 on distances ``d`` (array); NaN distances (outside the grid) give 0."""
    ri, ro = check_radii(r_inner, r_outer)
    d = np.asarray(d, dtype=np.float64)
    out = np.clip((ro - d) / (ro - ri), 0.0, 1.0)
    return np.where(np.isnan(d), 0.0, out)


def soft_sphere(points, r_inner, r_outer, centre=(0.0, 0.0, 0.0)):
    """Eq. 1: (r_o^2 - |p|^2) / (r_o^2 - r_i^2), clamped, for points (..., 3)."""
    ri, ro = check_radii(r_inner, r_outer)
    if ri < 0:
        raise ValueError(f"a soft sphere needs r_inner >= 0, got {ri}")
    p = np.asarray(points, dtype=np.float64) - np.asarray(centre, dtype=np.float64)
    r2 = np.einsum("...j,...j->...", p, p)
    return np.clip((ro * ro - r2) / (ro * ro - ri * ri), 0.0, 1.0)
