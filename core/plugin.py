"""Plugins: registered once by name, each declaring its parameters (the model is Mitsuba 3's).

Every kind of plugin (texture operations, colour models, clip shapes, source types, output
formats, presets) has one ``Registry``. A plugin states each parameter once as a ``Param``:
its default, its allowed range, how it scales to world units, and what a user interface
shows (label, slider range, menu items). Validation (``check``), world scaling
(``to_world``), the command line's help and the Blender add-on's properties, panel rows and
user presets are all read from these declarations, so a default, a bound or a label lives
in one place.
"""
from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

REQUIRED = object()
KINDS = ("number", "int", "bool", "vec3", "choice", "path", "data")


@dataclass(frozen=True)
class Param:
    """One parameter.

    ``kind``: "number", "int", "bool", "vec3" (three finite numbers), "choice" (one of
    ``choices``), "path" (a file name) or "data" (a list or dict passed through, never shown
    in a user interface). ``world``: "length" scales with the texture unit (amplitudes,
    radii), "inverse" against it (frequencies), None not at all. For user interfaces:
    ``label`` (default: the key, capitalised), ``soft`` = (lo, hi), the range a slider
    spans (default: the hard range), and ``items``, one (value, label, description) per
    choice (default: the choices themselves).
    """
    default: object = REQUIRED
    lo: float = -np.inf
    hi: float = np.inf
    kind: str = "number"
    choices: tuple = ()
    world: str | None = None
    doc: str = ""
    label: str = ""
    soft: tuple | None = None
    items: tuple = ()

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"Param kind must be one of {KINDS}, got {self.kind!r}")
        if self.items and tuple(i[0] for i in self.items) != tuple(self.choices):
            raise ValueError(f"Param items {[i[0] for i in self.items]} must list the choices {list(self.choices)}")

    def ui_label(self, key):
        return self.label or key.replace("_", " ").title()

    def ui_items(self):
        """(value, label, description) for every choice."""
        return self.items or tuple((c, str(c).replace("_", " ").title(), "") for c in self.choices)

    def ui_range(self):
        return self.soft if self.soft is not None else (self.lo, self.hi)


class Registry(Mapping):
    """The plugins of one kind, by name. ``register(name, plugin)`` once (a second time
    raises); ``unregister(name)``. ``complete(name, plugin)``, if given, raises at
    registration on a plugin that lacks what every user of this kind needs."""

    def __init__(self, kind, complete=None):
        self.kind, self._complete, self._items = kind, complete, {}

    def register(self, name, plugin):
        if not isinstance(name, str) or not name.isidentifier():
            raise ValueError(f"a {self.kind} needs a name that is an identifier, got {name!r}")
        if name in self._items:
            raise ValueError(f"{self.kind} {name!r} is registered twice")
        if self._complete is not None:
            self._complete(name, plugin)
        self._items[name] = plugin
        return plugin

    def unregister(self, name):
        if name not in self._items:
            raise ValueError(f"{self.kind} {name!r} is not registered")
        del self._items[name]

    def unknown(self, name, where):
        """The ValueError for a name that is not registered, listing those that are."""
        return ValueError(f"{where}: unknown {self.kind} {name!r}; known: {', '.join(self._items)}")

    def __getitem__(self, name):
        return self._items[name]

    def __iter__(self):
        return iter(self._items)

    def __len__(self):
        return len(self._items)


def _number(v, key, where, p):
    if isinstance(v, bool):
        raise ValueError(f"{where}: '{key}' must be a number, got {v!r}")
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


def check_value(p, v, key, where):
    """One value checked against its declaration (numbers as float, vec3 as a list)."""
    if p.kind == "number":
        return _number(v, key, where, p)
    if p.kind == "int":
        x = _number(v, key, where, p)
        if x != int(x):
            raise ValueError(f"{where}: '{key}' must be a whole number, got {v!r}")
        return int(x)
    if p.kind == "bool":
        if not isinstance(v, (bool, np.bool_)):
            raise ValueError(f"{where}: '{key}' must be true or false, got {v!r}")
        return bool(v)
    if p.kind == "vec3":
        return _vec3(v, key, where)
    if p.kind == "choice" and v not in p.choices:
        raise ValueError(f"{where}: '{key}' must be one of {', '.join(map(repr, p.choices))}, got {v!r}")
    if p.kind == "path" and v is not None and not isinstance(v, (str, os.PathLike)):
        raise ValueError(f"{where}: '{key}' must be a file name, got {v!r}")
    return v


def check(params, given, where):
    """A copy of the dict ``given`` with every declared parameter checked and defaults filled.

    Keys that are not declared are kept as they are (the caller decides whether they are
    allowed); raises ValueError naming ``where``, the key and the allowed range. A
    parameter whose default is None is optional: None is then kept unchecked.
    """
    out = dict(given)
    for key, p in params.items():
        v = given.get(key, p.default)
        if v is REQUIRED or v is None and p.default is REQUIRED:
            raise ValueError(f"{where}: needs '{key}'" + (f" ({p.doc})" if p.doc else ""))
        out[key] = None if v is None and p.default is None else check_value(p, v, key, where)
    return out


def to_world(params, values, unit):
    """``values`` (checked) with lengths times ``unit`` and frequencies divided by it."""
    out = dict(values)
    for key, p in params.items():
        if p.world == "length" and p.kind == "vec3":
            out[key] = [float(x) * unit for x in values[key]]
        elif p.world == "length":
            out[key] = float(values[key]) * unit
        elif p.world == "inverse":
            out[key] = float(values[key]) / unit
    return out
