"""Presets (paper Fig. 4 and 10a): named textures, registered once in ``PRESETS``.

The built-in ones are JSON data beside this file; ``register(name, texture)`` adds another
(checked first). A scene names one with overrides of the parameters its operations share
(``Op.shared`` in ``core.texture.operations``), keyed by operation, each applying to every
step of that operation::

    {"preset": "fire", "warp": {"frequency": 3.0, "octaves": 5}, "opacity": 4.0}

A bare shared name (``"frequency": 3.0``) is shorthand for every operation that shares it.
``opacity`` is the texture's own; ``seed`` is accepted and belongs to the scene.
``parameters(name)`` lists what a preset sets, keyed "op.param" (and "opacity").
"""
from __future__ import annotations

import copy
import json
from pathlib import Path

from ...plugin import Registry
from ..chain import TEXTURE_PARAMS, validate_texture
from ..operations import OPS

_DIR = Path(__file__).resolve().parent
OWN = ("opacity",)  # the texture's own overrides; "seed" is accepted too, and belongs to the scene


def _complete(name, tex):
    validate_texture(tex)


PRESETS = Registry("preset", complete=_complete)


def register(name, texture):
    """Add a preset (a texture dict: chain, colour, opacity, ...), validated first."""
    return PRESETS.register(name, copy.deepcopy(texture))


def unregister(name):
    PRESETS.unregister(name)


for _path in sorted(_DIR.glob("*.json")):
    register(_path.stem, json.loads(_path.read_text()))


def names():
    return sorted(PRESETS)


def shared():
    """Every override a preset can take: "op.param" for each operation's shared
    parameters, then the texture's own ("opacity")."""
    return [f"{name}.{key}" for name, op in OPS.items() for key in op.shared] + list(OWN)


def _set_shared(tex, op, key, value):
    for st in tex["chain"]:
        if st["op"] == op:
            st[key] = value


def load(name, **overrides):
    """The texture dict of preset ``name`` with its overrides applied (see the module)."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; available: {', '.join(names())}")
    tex = copy.deepcopy(PRESETS[name])
    for key, value in overrides.items():
        if key in OPS and OPS[key].shared:
            if not isinstance(value, dict) or set(value) - set(OPS[key].shared):
                raise ValueError(f"preset override {key!r} must be an object with some of "
                                 f"{', '.join(OPS[key].shared)}, got {value!r}")
            if not any(st["op"] == key for st in tex["chain"]):
                raise ValueError(f"preset {name!r} has no {key} step to override (its steps: "
                                 f"{', '.join(st['op'] for st in tex['chain']) or 'none'})")
            for k, v in value.items():
                _set_shared(tex, key, k, v)
        elif key == "opacity":
            tex[key] = value
        elif key == "seed":
            continue
        elif any(key in op.shared for op in OPS.values()):
            for op_name, op in OPS.items():
                if key in op.shared:
                    _set_shared(tex, op_name, key, value)
        else:
            raise ValueError(f"preset override {key!r} is not one of {', '.join(shared())} "
                             f"(an operation's as {{\"op\": {{\"param\": value}}}}, or a shared name alone)")
    return tex


def parameters(name):
    """The overridable parameters preset ``name`` sets, keyed "op.param", with their values
    (from the first step of that operation that sets each), and its "opacity"."""
    tex = load(name)
    out = {}
    for st in tex["chain"]:
        for key in OPS[st["op"]].shared:
            if key in st:
                out.setdefault(f"{st['op']}.{key}", st[key])
    out["opacity"] = float(tex.get("opacity", TEXTURE_PARAMS["opacity"].default))
    return out
