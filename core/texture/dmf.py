"""Density modulation functions (paper Sect. 2.2, eqs. 4-5) and their fast alternatives.

All take and return densities in [0, 1], elementwise over arrays, and never produce NaN
at the ends of their ranges.
"""
from __future__ import annotations

import numpy as np

_LOG_HALF = np.log(0.5)


def _unit(t):
    return np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0)


def _check_param(name, value, lo=0.0, hi=1.0):
    v = float(value)
    if not (lo <= v <= hi) or np.isnan(v):
        raise ValueError(f"{name} must lie in [{lo}, {hi}], got {value}")
    return v


def bias(b, t):
    """Perlin's bias (eq. 4): t ** (ln b / ln 1/2). bias(b, 1/2) = b; bias(1/2, t) = t.

    bias(b, 0) = 0 for every b in (0, 1], including b = 1 (where 0 ** 0 would give 1 and
    turn empty space opaque); b = 0 gives 0 below t = 1.
    """
    b = _check_param("bias b", b)
    t = _unit(t)
    if b == 0.0:
        return np.where(t >= 1.0, 1.0, 0.0)
    k = np.log(b) / _LOG_HALF
    with np.errstate(divide="ignore"):
        out = np.where(t > 0, np.exp(k * np.log(np.where(t > 0, t, 1.0))), 0.0)
    return out


def gain(g, t):
    """Perlin's gain (eq. 5): two bias curves meeting at t = 1/2.

    gain(g, 1/4) = (1 - g) / 2, gain(g, 1/2) = 1/2, gain(g, 3/4) = (1 + g) / 2.
    """
    g = _check_param("gain g", g)
    t = _unit(t)
    lo = bias(1.0 - g, 2.0 * t) / 2.0
    hi = 1.0 - bias(1.0 - g, 2.0 - 2.0 * t) / 2.0
    return np.where(t < 0.5, lo, hi)


_EPS = 1e-9


def schlick_bias(a, t):
    """Schlick's fast bias (Graphics Gems IV, VI.3): t / ((1/a - 2)(1 - t) + 1).

    Matches Perlin's at t = 1/2 (value a); a is clamped to [1e-9, 1 - 1e-9] so a = 0 or 1
    gives the limiting step, never NaN.
    """
    a = float(np.clip(_check_param("schlick bias a", a), _EPS, 1 - _EPS))
    t = _unit(t)
    return t / ((1.0 / a - 2.0) * (1.0 - t) + 1.0)


def schlick_gain(a, t):
    """Schlick's fast gain. Note: its parameter runs the other way from Perlin's gain:
    Schlick G(1/4) = a/2 while Perlin gain(1/4) = (1 - g)/2, so a plays the role of 1 - g.
    """
    a_ = _check_param("schlick gain a", a)
    t = _unit(t)
    lo = schlick_bias(a_, 2.0 * t) / 2.0
    hi = (schlick_bias(1.0 - a_, 2.0 * t - 1.0) + 1.0) / 2.0
    return np.where(t < 0.5, lo, hi)
