"""Built-in textures (paper Fig. 4 and 10a), stored as JSON data beside this file.

Noise-driven presets share the parameter names ``frequency``, ``amplitude``, ``octaves``
and ``seed``: an override of one of them applies to every warp step of the chain. Fur
takes ``spacing``, ``length``, ``radius`` and ``curl`` the same way; ``opacity`` is the
texture's own. ``parameters(name)`` lists what a preset accepts, with its values.
"""
from __future__ import annotations

import copy
import json
from pathlib import Path

_DIR = Path(__file__).resolve().parent
SHARED = ("frequency", "amplitude", "octaves")
FUR = ("spacing", "length", "radius", "curl")


def names():
    return sorted(p.stem for p in _DIR.glob("*.json"))


def load(name, **overrides):
    """The texture dict of preset ``name`` with shared-parameter overrides applied."""
    path = _DIR / f"{name}.json"
    if not path.exists():
        raise ValueError(f"unknown preset {name!r}; available: {', '.join(names())}")
    tex = json.loads(path.read_text())
    tex = copy.deepcopy(tex)
    for key, value in overrides.items():
        if key in SHARED or key in FUR:
            op = "warp" if key in SHARED else "fur"
            for st in tex["chain"]:
                if st["op"] == op:
                    st[key] = value * st.get(f"{key}_scale", 1.0)
        elif key in ("opacity",):
            tex[key] = value
        elif key != "seed":
            raise ValueError(f"preset override {key!r} is not one of {SHARED + FUR + ('opacity', 'seed')}")
    return tex


def parameters(name):
    """The overridable parameters of preset ``name`` and their values (first step's)."""
    tex = load(name)
    out = {}
    for keys, op in ((SHARED, "warp"), (FUR, "fur")):
        step = next((st for st in tex["chain"] if st["op"] == op), None)
        if step is not None:
            for key in keys:
                if key in step:
                    out[key] = float(step[key]) / float(step.get(f"{key}_scale", 1.0))
    out["opacity"] = float(tex.get("opacity", 8.0))
    return out
