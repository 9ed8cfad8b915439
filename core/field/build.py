"""The distance field a scene needs: only where its textures can reach (r_outer plus the
largest displacement), exact where the soft object reads it, cached (``core.field.cache``).

``reach`` finds what the world-scaled textures need of the field, ``build_field`` builds it
for a validated scene's source (``core.field.sources``).
"""
from __future__ import annotations

from dataclasses import dataclass, field as _dc_field

import numpy as np

from ..texture.chain import displacement_bound, displacement_box, exact_reach, surface_reach, to_world
from ..texture.soft import check_radii
from .cache import FieldCache, fingerprint
from .distance import distance_field
from .grid import Grid, resample
from .mesh.distance import mesh_distance_field
from .sources import FIELD_RESOLUTION, cached_source, texture_unit


@dataclass
class Field:
    """A distance field built for a scene (``build_field``), reusable across renders.

    ``reach``: r_outer plus the largest displacement it was built for (the band is wider);
    ``room``: the box (lo, hi) where the textures can make D non-zero (``reach``);
    ``view``: the box the automatic camera frames; ``unit``: the world length of one texture
    unit (``texture_unit``); ``box``: the object's own bounds; ``memo``: what renders derive
    from the grid (skip bounds, Lipschitz constants), each under a key naming what else it
    depends on; ``build_field`` keeps it with the grid's cache entry, so later renders reuse it.
    """
    grid: Grid
    unit: float
    reach: float
    room: tuple
    view: tuple
    box: tuple
    memo: dict = _dc_field(default_factory=dict, repr=False)


def radii(s, unit):
    """(r_inner, r_outer) in world units: the scene's, else the texture's r_outer times ``unit``."""
    r_inner = float(s.get("r_inner", 0.0))
    r_outer = float(s.get("r_outer", r_inner + s["texture_resolved"]["r_outer"] * unit))
    return check_radii(r_inner, r_outer)


def world_textures(s, unit):
    """World-scaled textures: the base, then each layer's."""
    return [to_world(t, unit) for t in [s["texture_resolved"]] + s["layers_resolved"]]


def reach(s, unit):
    """What the textures need of the field: (reach of the texture, reach the camera frames,
    distance up to which it reads d exactly, and per axis how far beyond the object's box
    (below, above; x, y, z) D can be non-zero).

    D(p) > 0 needs d(p + b) < r_outer for an offset b in the displacement box [b_lo, b_hi],
    so p lies within [lo - r_outer - b_hi, hi + r_outer - b_lo]: fire, whose lookups move
    down, reaches far above the object and only r_outer below it. Fur reaches its strands'
    length beyond that on every side (``surface_reach``).
    """
    r_inner, r_outer = radii(s, unit)
    texs = world_textures(s, unit)
    amax = max(displacement_bound(t) for t in texs)
    boxes = [displacement_box(t) for t in texs]
    out = r_outer + max(surface_reach(t) for t in texs)
    below = out + np.max([b[1] for b in boxes], axis=0)
    above = out - np.min([b[0] for b in boxes], axis=0)
    return (r_outer + amax, r_outer + 0.5 * amax, max([r_outer] + [exact_reach(t) for t in texs]),
            tuple(below.tolist()), tuple(above.tolist()))


def combine_needs(needs):
    """The needs of several frames together: the largest of each."""
    return (max(n[0] for n in needs), max(n[1] for n in needs), max(n[2] for n in needs),
            tuple(np.max([n[3] for n in needs], axis=0).tolist()), tuple(np.max([n[4] for n in needs], axis=0).tolist()))


def volume_voxels(volume, f, key, cache):
    """A scan's voxels for its field: its own unless the scene's ``field`` asks for others
    (``voxel_size``, or ``resolution`` voxels along the longest side), then resampled to
    cubic voxels of that size (``core.field.grid.resample``), once per source and size."""
    if "voxel_size" in f:
        h = float(f["voxel_size"])
    elif "resolution" in f:
        lo, hi = volume.bounds()
        h = float((hi - lo).max()) / int(f["resolution"])
    else:
        return volume
    return cache.get(("resampled", key, h), lambda: resample(volume, h))


def room_for(volume, lo, hi):
    """``volume`` grown with background (its smallest value) to cover the world box [lo, hi],
    so textures reaching past the scan's edge (flames above a skull, drips below a jaw) have
    room. Only the sides that need it grow; an object cut by a grown side is closed there
    (repeating the edge values instead would extend a cut neck into a column)."""
    glo, ghi = volume.bounds()
    h = volume.spacing[::-1]  # x, y, z
    before = np.ceil(np.maximum(glo - lo, 0) / h - 1e-9).astype(int)[::-1]  # z, y, x
    after = np.ceil(np.maximum(hi - ghi, 0) / h - 1e-9).astype(int)[::-1]
    if not (before.any() or after.any()):
        return volume
    values = np.pad(volume.values, list(zip(before.tolist(), after.tolist())), constant_values=volume.values.min())
    return Grid(values, volume.spacing, volume.origin - before * volume.spacing)


def build_field(s, cache=None, needs=None, progress=None):
    """The distance field (a ``Field``) of a validated scene, exact within the band it needs.

    ``needs``: what to build for (``reach``) instead of the scene's own, e.g. the largest
    over an animation (``combine_needs``). Reuse the result as
    ``render(scene, field=...)``. ``progress(fraction)`` is called while a distance field is
    computed (not when it comes from the cache) and may raise to cancel.
    """
    cache = cache if cache is not None else FieldCache(capacity=2)
    skey = fingerprint(s["source"])
    loaded = cached_source(s["source"], cache)
    kind, data, lo, hi, _ = loaded
    size, unit = float((hi - lo).max()), texture_unit(s, loaded)
    band_reach, frame_reach, r_exact, below, above = needs if needs is not None else reach(s, unit)
    f = s["field"]
    if kind == "volume":
        data = volume_voxels(data, f, skey, cache)
        h = float(data.spacing.min())
    else:
        h = float(f["voxel_size"]) if "voxel_size" in f else (size + 2 * band_reach) / int(
            f.get("resolution", FIELD_RESOLUTION))
    # The grid reaches a few voxels beyond the reach, so empty-space skipping has room to see
    # (see core.render). Mesh distances are exact only where the soft object reads them
    # (r_outer, or a fur filament's extent, plus the cells trilinear lookups and normals
    # touch); beyond, a lower bound serves skipping.
    band = band_reach + 8 * h
    if kind == "mesh":
        exact = max(r_exact, 0.0) + 3 * float(np.sqrt(3.0)) * h
        pad = np.full(3, band)
        gkey = ("field", skey, h, band, exact)
        grid = cache.get(gkey, lambda: mesh_distance_field(
            data[0], data[1], h, min(exact, band), bounds=(lo - pad, hi + pad), far="edt", progress=progress))
    else:
        # The scan's own voxels, grown where the texture reaches past its edge (plus the
        # cells skipping looks through).
        vol = room_for(data, lo - np.asarray(below) - 8 * h, hi + np.asarray(above) + 8 * h)
        gkey = ("field", skey, band, vol.shape, tuple(vol.origin), tuple(vol.spacing))
        grid = cache.get(gkey, lambda: distance_field(vol, s["source"]["threshold"], band=band, progress=progress))
    # The camera frames the object and about half of what the texture can reach, on the
    # sides where it reaches (fire's flames above, not below).
    view = (lo - np.minimum(below, frame_reach), hi + np.minimum(above, frame_reach))
    # What renders derive from the grid (skip bounds, Lipschitz constants) lives with its cache
    # entry: every key in it names what else it depends on, so later renders reuse it.
    return Field(grid, unit, band_reach, (lo - np.asarray(below), hi + np.asarray(above)), view, (lo, hi),
                 cache.extras(gkey))
