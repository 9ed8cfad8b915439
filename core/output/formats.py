"""Output formats, registered once by name in ``FORMATS``: what each holds, the file
extensions it is known by, and the writer core has for it (None: written through Blender,
by the add-on, which has its image and OpenVDB modules).

    FORMATS["png"].write(path, rgba, view="standard")   # core's own writer (a view transform's display values)
"""
from __future__ import annotations

from dataclasses import dataclass

from ..plugin import Registry
from .png import write_png


@dataclass(frozen=True)
class OutputFormat:
    holds: str  # "image" or "volume"
    extensions: tuple
    write: object = None  # write(path, data, view=...), written atomically; None: Blender writes it
    doc: str = ""


def _complete(name, fmt):
    if fmt.holds not in ("image", "volume") or not fmt.extensions:
        raise ValueError(f"output format {name!r} must hold 'image' or 'volume' and name its extensions")


FORMATS = Registry("output format", complete=_complete)
FORMATS.register("png", OutputFormat("image", (".png",), write_png, "8-bit RGBA PNG, straight alpha, display values (a view transform)"))
FORMATS.register("exr", OutputFormat("image", (".exr",), doc="float RGBA OpenEXR, scene-linear, premultiplied (written through Blender)"))
FORMATS.register("vdb", OutputFormat("volume", (".vdb",), doc="sparse OpenVDB grids (Blender's OpenVDB module)"))


def extensions(holds, core_only=False):
    """The extensions of every format that holds ``holds`` (with ``core_only``: that core writes)."""
    return tuple(e for f in FORMATS.values() if f.holds == holds and (f.write or not core_only) for e in f.extensions)


def format_of(path, holds, where, core_only=False):
    """The name of the format ``path``'s extension names; ValueError naming ``where`` if none does."""
    low = str(path).lower()
    for name, f in FORMATS.items():
        if f.holds == holds and (f.write or not core_only) and low.endswith(f.extensions):
            return name
    raise ValueError(f"{where} must name a {' or '.join(extensions(holds, core_only))} file, got {path}")
