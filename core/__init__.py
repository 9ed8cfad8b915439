"""Hypertexture core: distance fields and hypertexture for complex objects.

Pure Python + NumPy (no bpy, no compiled code). Follows Satherley & Jones,
"Hypertexturing complex volume objects", The Visual Computer 18 (2002).
"""
from .field.grid import Grid

__all__ = ["Grid"]
__version__ = "0.1.0"
