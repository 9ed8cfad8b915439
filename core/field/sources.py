"""Sources: what a scene's object is (``SOURCES``: a built-in shape, a mesh, a volume), how
each is checked and loaded, and the object's own length for textures (``feature_size``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import io, shapes
from ..plugin import Param, Registry, check
from .cache import fingerprint
from .distance import segment
from .grid import Grid
from .mesh.triangles import check_mesh

SHAPES = {"dodecahedron": shapes.dodecahedron, "icosphere": lambda: shapes.icosphere(3), "box": shapes.box_mesh}


@dataclass(frozen=True)
class SourceType:
    """``params``: its declared keys (checked by ``check_source``); ``check(src)``: further
    conditions; ``load(src)`` -> ("mesh", (V, F)) or ("volume", Grid)."""
    params: dict
    load: object
    check: object = None
    doc: str = ""


VOLUME_UP = ("z", "-z")
FIELD_RESOLUTION = 96  # a mesh field's voxels along the longest side, unless the scene says


def _check_mesh(src):
    if not src.get("path") and src.get("vertices") is None:
        raise ValueError("a mesh source needs a 'path' or 'vertices' and 'faces'")


def _load_volume(src):
    g = io.read_volume(src["path"], **(src.get("raw") or {}))
    values, spacing = g.values, (1.0, 1.0, 1.0) if src.get("isotropic") else g.spacing
    if src.get("up", "z") == "-z":  # a scan whose head is at -z: turned 180 degrees about x (no mirror)
        values = values[::-1, ::-1]
    return "volume", Grid(values, spacing, g.origin)


def _complete(name, source):
    if not callable(source.load):
        raise ValueError(f"source type {name!r} needs a load function")


# Where an object stands in a scene of several: scaled about the origin, then moved.
PLACEMENT = {"scale": Param(1.0, 1e-6, 1e6, doc="a uniform scale about the origin"),
             "translate": Param((0.0, 0.0, 0.0), kind="vec3", doc="a move (x, y, z), after the scale")}

SOURCES = Registry("source type", complete=_complete)
SOURCES.register("shape", SourceType(
    {"name": Param("dodecahedron", kind="choice", choices=tuple(SHAPES)), **PLACEMENT},
    lambda src: ("mesh", SHAPES[src.get("name", "dodecahedron")]()), doc="a built-in shape"))
SOURCES.register("mesh", SourceType(
    {"path": Param(None, kind="path", doc=f"a mesh file ({io.MESH_FORMATS})"),
     "vertices": Param(None, kind="data"), "faces": Param(None, kind="data"),
     "up": Param(None, kind="choice", choices=io.UP_AXES, doc="the file's up axis (OBJ: y, others: z)"),
     **PLACEMENT},
    lambda src: ("mesh", io.mesh_arrays(src, "source")), _check_mesh, doc="a triangle mesh, open or closed"))
SOURCES.register("volume", SourceType(
    {"path": Param(kind="path", doc=f"{io.NRRD}, or raw with 'raw': {{shape, dtype, spacing}}"),
     "threshold": Param(doc="object = voxels at or above this value"),
     "up": Param("z", kind="choice", choices=VOLUME_UP, items=(
         ("z", "+Z", "The scan's head (or top) lies at +z"),
         ("-z", "-Z", "The scan's head lies at -z (slices from the crown down): turned 180 degrees about X"))),
     "isotropic": Param(False, kind="bool", doc="ignore the file's spacing: unit voxels"),
     "raw": Param(None, kind="data", doc="a raw file's shape (z, y, x), dtype and spacing"), **PLACEMENT},
    _load_volume, doc="a CT or voxel volume and its threshold"))


def check_source(src):
    if not isinstance(src, dict) or src.get("type") not in SOURCES:
        got = src.get("type") if isinstance(src, dict) else src
        raise ValueError(f"source.type must be one of {', '.join(map(repr, SOURCES))}, got {got!r}")
    kind = SOURCES[src["type"]]
    check(kind.params, src, f"source ({src['type']})")
    if kind.check is not None:
        kind.check(src)


def feature_size(volume, area):
    """The object's own length for textures: U = sqrt(t e), at least e / 5.

    t = 6 V / A is its thickness: the diameter of a ball with the object's volume-to-surface
    ratio (a ball's diameter, a cube's side, 1.5 times a long rod's diameter, 3 times a
    plate's thickness). e = sqrt(A / pi) is its extent: the diameter of a sphere of the same
    area. For a ball both are the diameter. Thin objects (a chess king, a skull's bone) get
    texture finer than a ball of their size, but not as fine as their wall thickness alone,
    which on a CT shell would fall below the scan's voxels. Sheets and open meshes enclose
    little or no volume: there the floor e / 5 takes over.
    """
    if not area > 0:
        return 0.0
    extent = float(np.sqrt(area / np.pi))
    return max(float(np.sqrt(6.0 * volume / area * extent)), 0.2 * extent)


def _mesh_feature_size(v, f):
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    volume = abs(float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum())) / 6.0  # divergence theorem
    area = float(np.linalg.norm(np.cross(b - a, c - a), axis=1).sum()) / 2.0
    return feature_size(volume, area)


def _volume_feature_size(mask, spacing):
    """Object voxels' volume, and their boundary faces' area divided by 3/2 (the mean of
    |nx| + |ny| + |nz| over directions: a staircase overstates a smooth surface by that)."""
    h = [float(x) for x in spacing]
    faces = [np.count_nonzero(np.diff(np.pad(mask, [(1, 1) if i == ax else (0, 0) for i in range(3)]).astype(np.int8),
                                      axis=ax)) for ax in range(3)]
    area = (faces[0] * h[1] * h[2] + faces[1] * h[0] * h[2] + faces[2] * h[0] * h[1]) / 1.5
    return feature_size(np.count_nonzero(mask) * h[0] * h[1] * h[2], area)


def place(kind, data, src):
    """A loaded source scaled and moved as its ``scale`` and ``translate`` say."""
    k = float(src.get("scale", 1.0))
    t = np.asarray(src.get("translate", (0.0, 0.0, 0.0)), dtype=np.float64)
    if k == 1.0 and not t.any():
        return data
    if kind == "mesh":
        v, f = data
        return np.asarray(v, dtype=np.float64) * k + t, f
    return Grid(data.values, np.asarray(data.spacing) * k, np.asarray(data.origin) * k + t[::-1])


def load_source(src):
    """(kind, payload, lo, hi, feature): ('mesh', (V, F)) or ('volume', Grid), the object's
    box, and its ``feature_size``."""
    kind, data = SOURCES[src["type"]].load(src)
    data = place(kind, data, src)
    if kind == "mesh":
        v, f = check_mesh(*data)
        return kind, data, v.min(axis=0), v.max(axis=0), _mesh_feature_size(v, f)
    mask = segment(data.values, src["threshold"])
    idx = np.argwhere(mask)
    if idx.size == 0:
        raise ValueError("source.threshold leaves no object voxels in the volume")
    lo, hi = data.index_to_world(idx.min(axis=0)), data.index_to_world(idx.max(axis=0))
    return kind, data, np.minimum(lo, hi), np.maximum(lo, hi), _volume_feature_size(mask, data.spacing)


def texture_unit(s, loaded):
    """The world length of one texture unit: the object's feature size (the default), its
    largest side (``"unit": "size"``), or a length given in world units (``"unit": 0.5``)."""
    _, _, lo, hi, feature = loaded
    mode = s.get("unit", "feature")
    if mode == "feature":
        return feature if feature > 0 else float((hi - lo).max())
    if mode == "size":
        return float((hi - lo).max())
    return float(mode)


def cached_source(src, cache):
    return cache.get(("source", fingerprint(src)), lambda: load_source(src))
