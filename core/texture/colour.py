"""Colour models (``COLOURS``) and the light that shades lit ones (``LIGHT_PARAMS``).

A colour model turns density into colour at each sample: an emissive one is the light
itself (fire: a volume renderer must treat it as emission), a lit one is an albedo that
the sampler shades (Lambert on the density's normal, plus ambient). Every colour is
scene-linear light (Rec.709 primaries, as Blender's "Linear Rec.709" and Cycles): presets
are authored so, and a view transform makes display values only when a picture is written
(``core.output.view``). Register a model with ``COLOURS.register(name, ColourModel(...))``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..plugin import Param, Registry
from .noise import bozo


@dataclass(frozen=True)
class ColourModel:
    """``base(col, p, D, seed) -> rgb``; a lit model is then Lambert-shaded, an emissive one
    is the light itself (it emits, so a volume renderer must treat it as emission)."""
    params: dict
    base: object
    emissive: bool = False
    finest: object = lambda col: np.inf  # the voxel size that resolves its pattern
    doc: str = ""


def _complete(name, model):
    if not callable(model.base):
        raise ValueError(f"colour model {name!r} needs a base(col, p, D, seed) function")


def _ramp(col, p, D, seed):
    s = np.asarray(col["stops"], dtype=np.float64)
    return np.stack([np.interp(D, s[:, 0], s[:, 1 + i]) for i in range(3)], axis=1) * col["emission"]


def _solid(col, p, D, seed):
    return np.broadcast_to(np.asarray(col["rgb"], dtype=np.float64), p.shape)


def _bozo(col, p, D, seed):
    idx = bozo(p * col["frequency"], seed, col["bands"])
    rgbs = col["rgbs"]
    return np.asarray(rgbs, dtype=np.float64)[np.minimum(idx, len(rgbs) - 1)]


COLOURS = Registry("colour model", complete=_complete)
COLOURS.register("ramp", ColourModel(
    {"stops": Param(kind="data", doc="[[D, r, g, b], ...] by density"),
     "emission": Param(1.0, 0, 1e6, label="Emission", soft=(0, 10))}, _ramp, emissive=True,
    doc="emitted light by density along a ramp of colours (fire)"))
COLOURS.register("solid", ColourModel({"rgb": Param((0.6, 0.6, 0.6), kind="vec3", label="Colour")}, _solid,
                                      doc="one colour, lit"))
COLOURS.register("bozo", ColourModel(
    {"rgbs": Param(kind="data", doc="one colour per band"),
     "bands": Param((-0.15, 0.15), kind="data", doc="noise values between bands"),
     "frequency": Param(1.0, 0, 1e6, world="inverse", label="Frequency", soft=(0, 64))}, _bozo,
    finest=lambda col: 0.25 / col["frequency"] if col["frequency"] > 0 else np.inf,
    doc="bands of colour by a noise value (camouflage), lit"))
DEFAULT_COLOUR = {"model": "solid"}
LIGHT_PARAMS = {
    "direction": Param((-0.4, -0.6, 0.7), kind="vec3", doc="towards the light"),
    "ambient": Param(0.25, 0, 1),
    "rgb": Param((1.0, 1.0, 1.0), kind="vec3"),
    "normals": Param("density", kind="choice", choices=("density", "field")),
}
