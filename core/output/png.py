"""PNG output with the standard library only (zlib), for use outside Blender.

A PNG holds display values: ``write_png`` sends scene-linear images through a view
transform (``core.output.view``; the sRGB transfer function, Blender's Standard, unless told).
"""
from __future__ import annotations

import struct
import zlib

import numpy as np

from ..field.io import atomic_write
from .view import to_display


def to_uint8(rgba):
    """Float RGBA (or RGB) in [0, 1] -> uint8, rounded; values outside are clamped."""
    a = np.asarray(rgba)
    if a.dtype == np.uint8:
        return a
    return np.round(np.clip(np.nan_to_num(a, nan=0.0), 0.0, 1.0) * 255.0).astype(np.uint8)


def encode_png(image):
    """PNG bytes of an (H, W, 3|4) image, row 0 at the top (8 bits per channel)."""
    a = to_uint8(image)
    if a.ndim != 3 or a.shape[2] not in (3, 4):
        raise ValueError(f"image must have shape (H, W, 3) or (H, W, 4), got {a.shape}")
    h, w, c = a.shape
    raw = np.zeros((h, 1 + w * c), dtype=np.uint8)  # filter byte 0 per row
    raw[:, 1:] = a.reshape(h, w * c)

    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    colour = 6 if c == 4 else 2
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, colour, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw.tobytes(), 6)) + chunk(b"IEND", b""))


def write_png(path, image, view="standard"):
    """Write a scene-linear, straight-alpha image as PNG under ``view``
    (``core.output.view.to_display``), through a temporary file renamed into place."""
    atomic_write(path, encode_png(to_display(image, view)))


def read_png(path):
    """Read back an 8-bit RGB/RGBA PNG with unfiltered rows (as ``write_png`` makes)."""
    data = open(path, "rb").read()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError(f"{path}: not a PNG file")
    pos, idat, w = 8, b"", None
    while pos < len(data):
        n, tag = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        if tag == b"IHDR":
            w, h, depth, colour = struct.unpack(">IIBB", body[:10])
            if depth != 8 or colour not in (2, 6):
                raise ValueError(f"{path}: only 8-bit RGB/RGBA PNGs are read here")
            c = 4 if colour == 6 else 3
        elif tag == b"IDAT":
            idat += body
        pos += 12 + n
    raw = np.frombuffer(zlib.decompress(idat), dtype=np.uint8).reshape(h, 1 + w * c)
    if np.any(raw[:, 0] != 0):
        raise ValueError(f"{path}: filtered PNG rows are not supported by this reader")
    return raw[:, 1:].reshape(h, w, c)
