"""The view transform: scene-linear light as a display shows it.

Core renders scene-linear light (Rec.709 primaries, Blender's "Linear Rec.709"), as Cycles
does; colours in presets are authored in it. A picture file holds display values, made by a
view transform, as Blender's "Save as Render" makes them from the scene's view settings:

* ``"standard"`` (the default): the sRGB transfer function (IEC 61966-2-1), values clipped to
  [0, 1]: Blender's "Standard" view on an sRGB display, to the last 8-bit step;
* ``"raw"``: the values unchanged (data, not a picture);
* any other name: that view of the default display of the OpenColorIO config the ``OCIO``
  environment variable names, as every OCIO tool reads it (``pip install opencolorio``).
  With Blender's own config (``<blender>/datafiles/colormanagement/config.ocio``), ``AgX``,
  ``Filmic``, ``Khronos PBR Neutral`` ... are Blender's own to the last 8-bit step.

A view applies to straight colour (alpha unchanged), as Blender's does when it saves a
transparent render.
"""
from __future__ import annotations

import functools
import os

import numpy as np

BUILTIN = ("standard", "raw")


def srgb_encode(x):
    """Linear light -> sRGB-encoded values (IEC 61966-2-1), clipped to [0, 1]."""
    x = np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def srgb_decode(v):
    """sRGB-encoded values -> linear light (the inverse of ``srgb_encode`` on [0, 1])."""
    v = np.asarray(v, dtype=np.float64)
    return np.where(v <= 0.04045, v / 12.92, np.power((np.maximum(v, 0.0) + 0.055) / 1.055, 2.4))


@functools.lru_cache(maxsize=8)
def _ocio(view, config_path):
    try:
        import PyOpenColorIO as ocio
    except ImportError:
        raise ValueError(f"the view {view!r} needs OpenColorIO (pip install opencolorio); without it the views "
                         f"are {', '.join(BUILTIN)}") from None
    try:
        config = ocio.Config.CreateFromFile(config_path)
    except Exception as e:  # OCIO raises its own exception type
        raise ValueError(f"OCIO={config_path}: not an OpenColorIO config ({e})") from None
    display = config.getDefaultDisplay()
    views = list(config.getViews(display))
    if view not in views:
        raise ValueError(f"the view {view!r} is not in {config_path} (display {display!r}: {', '.join(views)})")
    proc = config.getProcessor(ocio.ROLE_SCENE_LINEAR, display, view, ocio.TRANSFORM_DIR_FORWARD)
    return proc.getDefaultCPUProcessor()


def check_view(view):
    """``view`` checked before any work: a built-in name, or a view of the ``OCIO`` config."""
    if not isinstance(view, str) or not view:
        raise ValueError(f"a view must be a name ({', '.join(BUILTIN)}, or a view of the OCIO config), got {view!r}")
    if view.lower() in BUILTIN:
        return view.lower()
    config = os.environ.get("OCIO")
    if not config:
        raise ValueError(f"the view {view!r} is not built in ({', '.join(BUILTIN)}): set the OCIO environment "
                         f"variable to an OpenColorIO config that has it (Blender's: "
                         f"datafiles/colormanagement/config.ocio)")
    _ocio(view, config)
    return view


def to_display(rgba, view="standard"):
    """Straight-alpha scene-linear RGBA (H, W, 4) or RGB -> display values in [0, 1] under
    ``view`` (float64; alpha unchanged). uint8 input is already display values."""
    a = np.asarray(rgba)
    if a.dtype == np.uint8:
        return a
    view = check_view(view)
    out = np.array(a, dtype=np.float64)
    rgb = np.nan_to_num(out[..., :3], nan=0.0, posinf=0.0, neginf=0.0)
    if view == "standard":
        out[..., :3] = srgb_encode(rgb)
    elif view == "raw":
        out[..., :3] = rgb
    else:
        flat = np.ascontiguousarray(rgb.reshape(-1, 3), dtype=np.float32)
        _ocio(view, os.environ["OCIO"]).applyRGB(flat)
        out[..., :3] = np.clip(flat.reshape(rgb.shape), 0.0, 1.0)
    return out
