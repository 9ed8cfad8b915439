"""Hypertexture core: distance fields and hypertexture for complex objects.

Pure Python + NumPy (no bpy, no compiled code). Follows Satherley & Jones,
"Hypertexturing complex volume objects", The Visual Computer 18 (2002).
"""
import tomllib
from pathlib import Path

from .field.grid import Grid

__all__ = ["Grid"]
# The extension's manifest holds the version; core ships inside it (and beside it in a checkout).
__version__ = tomllib.loads((Path(__file__).resolve().parents[1] / "blender_manifest.toml").read_text())["version"]
