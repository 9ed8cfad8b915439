"""Baked slabs into sparse OpenVDB grids (the file Blender's Volume objects read).

Core does not import OpenVDB: the caller passes the module (Blender's bundled ``openvdb``,
``hypertexture_addon.output.openvdb``). Grids are named as Blender expects (density, a fog
volume; color; emission; temperature) and placed in world space with cubic voxels: voxel
(i, j, k) (x, y, z) is centred at ``BakeGrid.origin + voxel * (i, j, k)``.
"""
from __future__ import annotations

import numpy as np


# OpenVDB refuses a linear transform whose determinant (voxel size cubed) is below about
# 3e-15, so voxels smaller than this cannot be written.
MIN_VOXEL = 1.5e-5


def check_voxel(bg):
    """Refuse, before the bake runs, a ``BakeGrid`` whose voxels OpenVDB cannot store."""
    if not bg.voxel >= MIN_VOXEL:
        raise ValueError(f"the bake's voxels ({bg.voxel:.3g} world units) are smaller than OpenVDB stores "
                         f"({MIN_VOXEL:g}): the object is tiny in world units; scale it up (or the scene's "
                         f"unit scale), or set a Bake Voxel Size of at least {MIN_VOXEL:g}")


def _nonzero_box(arr):
    """The smallest (z, y, x) box of ``arr`` (k, ny, nx[, 3]) holding all its non-zero
    voxels, as slices, or None when it has none."""
    hit = arr != 0 if arr.ndim == 3 else (arr[..., 0] != 0) | (arr[..., 1] != 0) | (arr[..., 2] != 0)
    box = []
    for ax in range(3):
        along = np.flatnonzero(hit.any(axis=tuple(a for a in range(3) if a != ax)))
        if not len(along):
            return None
        box.append(slice(int(along[0]), int(along[-1]) + 1))
    return tuple(box)


def _vdb_order(arr):
    """Core's (z, y, x[, 3]) array as VDB's (x, y, z[, 3]), contiguous float32. A vector
    is moved as one 12-byte item, which copies faster than three floats apart."""
    arr = np.asarray(arr, dtype=np.float32)
    if arr.ndim == 3:
        return np.ascontiguousarray(arr.transpose(2, 1, 0))
    items = np.ascontiguousarray(arr).view(np.dtype((np.void, 12))).reshape(arr.shape[:3])
    out = np.ascontiguousarray(items.transpose(2, 1, 0))
    return out.view(np.float32).reshape(out.shape + (3,))


def write(vdb, path, bg, parts):
    """Write the slabs ``parts`` ((k0, {name: array (k, ny, nx[, 3])}), ``core.output.bake.slabs``)
    of the ``BakeGrid`` ``bg`` to ``path``; returns {name: active voxels}.

    Each slab's box of non-zero voxels is copied in at its place with tolerance 0 (the
    default), so only voxels that hold something are active and constant blocks (the
    hidden core) become tiles.
    """
    grids = {}
    for k0, part in parts:
        for name, arr in part.items():
            if name not in grids:
                grids[name] = vdb.Vec3SGrid() if arr.ndim == 4 else vdb.FloatGrid()
            box = _nonzero_box(arr)
            if box is not None:
                z, y, x = (b.start for b in box)
                grids[name].copyFromArray(_vdb_order(arr[box]), (x, y, k0 + z))
    for name, g in grids.items():
        tr = vdb.createLinearTransform(voxelSize=bg.voxel)
        tr.postTranslate(list(bg.origin))  # voxel (0, 0, 0)'s centre
        g.transform = tr
        g.name = name
        if name == "density":
            g.gridClass = vdb.GridClass.FOG_VOLUME
    vdb.write(path, grids=list(grids.values()))
    return {name: int(g.activeVoxelCount()) for name, g in grids.items()}
