"""Hypertexture core: distance fields and hypertexture for complex objects.

Pure Python + NumPy (no bpy, no compiled code). Follows Satherley & Jones,
"Hypertexturing complex volume objects", The Visual Computer 18 (2002).
"""
import tomllib
from pathlib import Path

from . import heap
from .field.grid import Grid

heap.keep_freed_memory()

__all__ = ["Grid"]


def _version():
    """The extension's manifest holds the version; core ships inside the extension (and
    beside the manifest in a checkout). A core copied out on its own has none."""
    try:
        return tomllib.loads((Path(__file__).resolve().parents[1] / "blender_manifest.toml").read_text())["version"]
    except (OSError, KeyError, tomllib.TOMLDecodeError):
        return None


__version__ = _version()
