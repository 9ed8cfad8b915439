"""Built-in textures (paper Fig. 4 and 10a), stored as JSON data beside this file.

Noise-driven presets share the parameter names ``frequency``, ``amplitude``, ``octaves``
and ``seed``: an override of one of them applies to every warp step of the chain.
"""
from __future__ import annotations

import copy
import json
from pathlib import Path

_DIR = Path(__file__).resolve().parent
SHARED = ("frequency", "amplitude", "octaves")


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
        if key in SHARED:
            for st in tex["chain"]:
                if st["op"] == "warp":
                    st[key] = value * st.get(f"{key}_scale", 1.0)
        elif key in ("opacity",):
            tex[key] = value
        elif key != "seed":
            raise ValueError(f"preset override {key!r} is not one of {SHARED + ('opacity', 'seed')}")
    return tex
