"""Declared parameters: what a plugin (a texture operation, a colour model, a clip shape) takes.

Every plugin states each parameter once, with its default, its allowed range and how it
scales to world units; validation, default filling, world scaling, the command line and the
Blender add-on all read these declarations, so a default or a bound lives in one place
(the model is Mitsuba 3's plugin properties).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

REQUIRED = object()


@dataclass(frozen=True)
class Param:
    """One parameter. ``kind``: "number", "vec3" (three finite numbers), "choice" (one of
    ``choices``) or "data" (a list or dict passed through). ``world``: "length" scales with
    the texture unit (amplitudes, radii), "inverse" against it (frequencies), None not at all.
    """
    default: object = REQUIRED
    lo: float = -np.inf
    hi: float = np.inf
    kind: str = "number"
    choices: tuple = ()
    world: str | None = None
    doc: str = ""


def _number(v, key, where, p):
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: '{key}' must be a number, got {v!r}") from None
    if not (p.lo <= x <= p.hi):
        raise ValueError(f"{where}: '{key}' must lie in [{p.lo}, {p.hi}], got {x}")
    return x


def _vec3(v, key, where):
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        a = None
    if a is None or a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{where}: '{key}' must be 3 finite numbers (x, y, z), got {v!r}")
    return [float(x) for x in a]


def check(params, given, where):
    """A copy of the dict ``given`` with every declared parameter checked and defaults filled.

    Keys that are not declared are kept as they are (the caller decides whether they are
    allowed); raises ValueError naming ``where``, the key and the allowed range.
    """
    out = dict(given)
    for key, p in params.items():
        v = given.get(key, p.default)
        if v is REQUIRED or v is None and p.default is REQUIRED:
            raise ValueError(f"{where}: needs '{key}'" + (f" ({p.doc})" if p.doc else ""))
        if p.kind == "number":
            v = _number(v, key, where, p)
        elif p.kind == "vec3":
            v = _vec3(v, key, where)
        elif p.kind == "choice" and v not in p.choices:
            raise ValueError(f"{where}: '{key}' must be one of {', '.join(map(repr, p.choices))}, got {v!r}")
        out[key] = v
    return out


def to_world(params, values, unit):
    """``values`` (checked) with lengths times ``unit`` and frequencies divided by it."""
    out = dict(values)
    for key, p in params.items():
        if p.world == "length":
            out[key] = float(values[key]) * unit
        elif p.world == "inverse":
            out[key] = float(values[key]) / unit
    return out
