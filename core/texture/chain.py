"""Hypertexture as data: a chain of texture operations (paper eq. 2) plus a colour model.

A texture is a plain dict::

    {"chain": [{"op": "warp", "kind": "turbulence", ...}, {"op": "bias", "b": 0.35}],
     "colour": {"model": "ramp", "stops": [[D, r, g, b], ...]}, "opacity": 8.0}

The operations and their parameters are declared in ``core.texture.operations.OPS``, the
colour models in ``core.texture.colour.COLOURS``, the texture's own keys in
``TEXTURE_PARAMS`` here. Lengths are in texture units
(``core.field.build.texture_unit``: by default the object's feature size) until
``to_world`` scales them. ``opacity`` is the optical depth across the soft region at D = 1,
so the look does not change with the object's size.
"""
from __future__ import annotations

import numpy as np

from ..plugin import Param, check, to_world as _params_to_world
from .colour import COLOURS, DEFAULT_COLOUR
from .operations import OPS

TEXTURE_PARAMS = {
    "opacity": Param(8.0, 0, 1e9, doc="optical depth across the soft region at D = 1", soft=(0, 100)),
    "r_outer": Param(0.12, 1e-6, 10, doc="the soft region's outer radius, texture units"),
    "step": Param(1.0, 1e-3, 100, doc="the march step it asks for where the medium is, in voxels"),
    "stride": Param(0.0, 0, 100, doc="the march's lattice spacing in voxels, refined to the step where a "
                                     "sample shows density; 0: the step (the narrowest feature the lattice "
                                     "must not miss between two samples)"),
}
TEXTURE_KEYS = set(TEXTURE_PARAMS) | {"chain", "colour", "description"}


def validate_texture(tex):
    """A checked copy of a texture dict, every default filled; ValueError names the step and key."""
    if not isinstance(tex, dict):
        raise ValueError(f"texture must be a dict, got {type(tex).__name__}")
    unknown = set(tex) - TEXTURE_KEYS
    if unknown:
        raise ValueError(f"texture: unknown key(s) {sorted(unknown)}; a chain texture takes {sorted(TEXTURE_KEYS)} "
                         f"(parameters such as frequency belong to its steps, or to a preset)")
    out = check(TEXTURE_PARAMS, tex, "texture")
    chain = tex.get("chain", [])
    if not isinstance(chain, list):
        raise ValueError("texture chain must be a list of steps")
    steps = []
    for i, st in enumerate(chain):
        where = f"texture chain step {i}"
        if not isinstance(st, dict) or "op" not in st:
            raise ValueError(f"{where}: each step must be a dict with an 'op'")
        if st["op"] not in OPS:
            raise OPS.unknown(st["op"], where)
        steps.append(check(OPS[st["op"]].params, st, f"{where} ({st['op']})"))
    out["chain"] = steps
    col = tex.get("colour", DEFAULT_COLOUR)
    if not isinstance(col, dict) or col.get("model") not in COLOURS:
        got = col.get("model") if isinstance(col, dict) else col
        raise ValueError(f"texture colour model must be one of {', '.join(map(repr, COLOURS))}, got {got!r}")
    out["colour"] = check(COLOURS[col["model"]].params, col, f"texture colour ({col['model']})")
    return out


def to_world(tex, unit):
    """A checked texture with its lengths in world units (texture units times ``unit``)."""
    out = dict(tex)
    out["chain"] = [_params_to_world(OPS[st["op"]].params, st, unit) for st in tex["chain"]]
    out["colour"] = _params_to_world(COLOURS[tex["colour"]["model"]].params, tex["colour"], unit)
    return out


def is_emissive(tex):
    """Whether a checked texture's colour is emitted light (fire) rather than a lit albedo."""
    return COLOURS[tex["colour"]["model"]].emissive


def flow_velocity(tex):
    """The velocity (x, y, z per second, in the texture's length units) the texture's
    pattern moves at: its flowing steps' flows, weighted by how far each moves points
    (``Op.bound``): fire's one turbulence, or a melting fire's strong upward turbulence over
    its slow drips. Zero for a static texture."""
    steps = [st for st in tex["chain"] if "flow" in st and OPS[st["op"]].bound(st) > 0]
    weights = np.array([OPS[st["op"]].bound(st) for st in steps])
    if not steps or not weights.sum() > 0:
        return np.zeros(3)
    return (weights[:, None] * np.array([st["flow"] for st in steps], dtype=np.float64)).sum(axis=0) / weights.sum()


def displacement_bound(tex):
    """Largest distance the steps can move a point or reach beyond the surface (sum over steps)."""
    return sum(OPS[st["op"]].bound(st) for st in tex["chain"])


def exact_reach(tex):
    """Distance from the surface up to which the steps read the distance field itself."""
    return max([OPS[st["op"]].exact(st) for st in tex["chain"]], default=0.0)


def finest_length(tex):
    """The voxel size that resolves a (world-scaled) texture: the smallest of its steps' and
    its colour model's ``finest`` (infinite when nothing in it has a length)."""
    own = [OPS[st["op"]].finest(st) for st in tex["chain"]]
    return float(min(own + [COLOURS[tex["colour"]["model"]].finest(tex["colour"])]))


def move_bound(tex):
    """Largest distance the position steps can move a lookup (the density steps move none)."""
    return sum(OPS[st["op"]].bound(st) for st in tex["chain"] if OPS[st["op"]].stage == "position")


def surface_reach(tex):
    """How far beyond the surface the density steps make D non-zero by reading the distance
    at the point itself (fur): an isotropic reach, added to the displacement box's."""
    return sum(OPS[st["op"]].bound(st) for st in tex["chain"] if OPS[st["op"]].stage == "density")


def keeps_solid(tex):
    """Whether every step keeps D = 1 at 1 (so the soft object's core stays full density)."""
    return all(OPS[st["op"]].solid(st) for st in tex["chain"])


def displacement_box(tex):
    """Per-axis range [lo, hi] (x, y, z) of the offset q - p that the steps can make.

    Tighter than ``displacement_bound`` where a warp moves one axis only, or one way only
    (turbulence is never negative, so fire's lookups all move down): empty-space skipping
    uses it (``core.field.grid.swept_minimum``). Offsets of successive steps add (a Minkowski sum).
    """
    lo, hi = np.zeros(3), np.zeros(3)
    for st in tex["chain"]:
        a, b = OPS[st["op"]].box(st)
        lo, hi = lo + a, hi + b
    return lo, hi
