"""Built-in textures (paper Fig. 4 and 10a), stored as JSON data beside this file.

A preset takes overrides of the parameters its operations share (``Op.shared`` in
``core.operations``: a warp's ``frequency``, ``amplitude``, ``octaves``; fur's ``spacing``,
``length``, ``radius``, ``curl``): an override applies to every step of that operation.
``opacity`` is the texture's own; ``seed`` is accepted and belongs to the scene.
``parameters(name)`` lists what a preset accepts, with its values.
"""
from __future__ import annotations

import copy
import json
from functools import lru_cache
from pathlib import Path

from ..operations import OPS
from ..chain import TEXTURE_PARAMS

_DIR = Path(__file__).resolve().parent
OVERRIDES = tuple(k for op in OPS.values() for k in op.shared) + ("opacity", "seed")


def names():
    return sorted(p.stem for p in _DIR.glob("*.json"))


@lru_cache(maxsize=None)
def _read(name):
    path = _DIR / f"{name}.json"
    if not path.exists():
        raise ValueError(f"unknown preset {name!r}; available: {', '.join(names())}")
    return json.loads(path.read_text())


def load(name, **overrides):
    """The texture dict of preset ``name`` with shared-parameter overrides applied."""
    tex = copy.deepcopy(_read(name))
    for key, value in overrides.items():
        if key not in OVERRIDES:
            raise ValueError(f"preset override {key!r} is not one of {OVERRIDES}")
        if key == "opacity":
            tex[key] = value
        for st in tex["chain"]:
            if key in OPS[st["op"]].shared:
                st[key] = value
    return tex


def parameters(name):
    """The overridable parameters preset ``name`` sets, with their values (from the first
    step that sets each), and its opacity."""
    tex = load(name)
    out = {}
    for st in tex["chain"]:
        for key in OPS[st["op"]].shared:
            if key in st:
                out.setdefault(key, float(st[key]))
    out["opacity"] = float(tex.get("opacity", TEXTURE_PARAMS["opacity"].default))
    return out
