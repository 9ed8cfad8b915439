"""A regular voxel grid: values plus the map between array indices and world space.

Arrays are stored in (z, y, x) order with x fastest, as CT data is. ``spacing`` and
``origin`` follow the array's axis order, as ``scipy.ndimage``'s ``sampling`` does, while
world points are ordinary (x, y, z) triples. The grid does the swap, so callers never do.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def as_spacing(spacing, name="spacing", ndim=3):
    """Validate a per-axis voxel size given in array (z, y, x) order; return a float64 array."""
    s = np.asarray(spacing, dtype=np.float64)
    if s.ndim == 0:
        s = np.full(ndim, float(s))
    if s.shape != (ndim,):
        raise ValueError(f"{name} must be a number or {ndim} numbers in (z, y, x) order, got {spacing!r}")
    if not np.all(np.isfinite(s)) or np.any(s <= 0):
        raise ValueError(f"{name} must be finite and > 0 on every axis, got {tuple(s.tolist())}")
    return s


@dataclass
class Grid:
    """Voxel values with their world placement.

    Attributes
    ----------
    values : ndarray, shape (nz, ny, nx)
    spacing : (3,) float, voxel size along (z, y, x)
    origin : (3,) float, world position of voxel (0, 0, 0)'s centre, in (z, y, x) order
    """

    values: np.ndarray
    spacing: np.ndarray = field(default_factory=lambda: np.ones(3))
    origin: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self):
        self.values = np.asarray(self.values)
        if self.values.ndim != 3:
            raise ValueError(f"Grid values must be 3-D (z, y, x), got shape {self.values.shape}")
        self.spacing = as_spacing(self.spacing)
        o = np.asarray(self.origin, dtype=np.float64)
        if o.shape != (3,) or not np.all(np.isfinite(o)):
            raise ValueError(f"origin must be 3 finite numbers in (z, y, x) order, got {self.origin!r}")
        self.origin = o

    @property
    def shape(self):
        return self.values.shape

    def index_to_world(self, index):
        """Continuous (z, y, x) indices, shape (..., 3) -> world (x, y, z) points."""
        idx = np.asarray(index, dtype=np.float64)
        zyx = self.origin + idx * self.spacing
        return zyx[..., ::-1]

    def world_to_index(self, points):
        """World (x, y, z) points, shape (..., 3) -> continuous (z, y, x) indices."""
        p = np.asarray(points, dtype=np.float64)
        if p.shape[-1] != 3:
            raise ValueError(f"points must have shape (..., 3) in (x, y, z) order, got {p.shape}")
        return (p[..., ::-1] - self.origin) / self.spacing

    def bounds(self):
        """World-space box (lo, hi) of the voxel centres, each an (x, y, z) array."""
        lo = self.index_to_world(np.zeros(3))
        hi = self.index_to_world(np.array(self.shape, dtype=np.float64) - 1)
        return np.minimum(lo, hi), np.maximum(lo, hi)

    def sample(self, points, outside=np.nan):
        """Trilinear interpolation of ``values`` at world (x, y, z) points.

        Points outside the box of voxel centres get ``outside``. Returns float64 with the
        shape of ``points`` minus its last axis.
        """
        inside, base, t = self._cells(points)
        v = self.values.reshape(-1)
        dz, dy, dx = np.where(np.array(self.values.shape) > 1, _strides(self.values.shape), 0)
        tz, ty, tx = t
        sx = 1 - tx  # once, not per corner: a sampler's call makes several of these
        rows = [base, base + dy, base + dz]
        rows.append(rows[2] + dy)
        c00, c01, c10, c11 = (v.take(r) * sx + v.take(r + dx) * tx for r in rows)
        sy = 1 - ty
        c0 = c00 * sy + c01 * ty
        c1 = c10 * sy + c11 * ty
        out = np.where(inside, c0 * (1 - tz) + c1 * tz, outside)
        return out.reshape(np.shape(points)[:-1])

    def corner(self, points, outside=np.nan):
        """``values`` at the lowest corner of each world point's cell (the voxel trilinear
        interpolation there starts from): one lookup instead of eight, for bounds that hold
        at every corner of the cell. Points outside the box of voxel centres get ``outside``."""
        inside, base, _ = self._cells(points, fractions=False)
        out = np.where(inside, self.values.reshape(-1).take(base), outside)
        return out.reshape(np.shape(points)[:-1])

    def _cells(self, points, fractions=True):
        """Where world points fall: (inside the box of voxel centres, flat index of the
        lowest corner of each point's cell, the (z, y, x) fractions within it or None).

        Per axis (``_on_axis``), without gathering the points inside: a point outside (or
        NaN) is clamped onto the grid, so its corner is a valid index and its fractions
        finite, and only ``inside`` tells it apart.
        """
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        shape = self.values.shape
        inside = np.ones(len(p), dtype=bool)
        base = np.zeros(len(p), dtype=np.intp)
        t = [None] * 3
        for g, stride in enumerate(_strides(shape)):  # grid axis g is world axis 2 - g
            on, cell, t[g] = _on_axis((p[:, 2 - g] - self.origin[g]) / self.spacing[g], shape[g])
            inside &= on
            cell = cell.astype(np.intp)
            if stride != 1:
                cell *= stride
            base += cell
        return inside, base, (t if fractions else None)


def _on_axis(i, n):
    """Continuous indices ``i`` along an axis of ``n`` voxels: (whether each lies on the
    grid, the lowest node of the cell that interpolates it, its fraction there). Indices
    off the grid (or NaN) are clamped onto it; on the far face a point interpolates
    inside the last cell."""
    on = np.fmin(np.fmax(i, 0.0), n - 1.0)  # NaN -> 0
    cell = np.minimum(np.floor(on), max(n - 2, 0))
    return on == i, cell, on - cell


def _strides(shape):
    """Element strides of a C-ordered array of ``shape`` (z, y, x)."""
    return np.array([shape[1] * shape[2], shape[2], 1], dtype=np.intp)


def gradient(grid, points):
    """Central differences of ``grid``'s trilinear field at world points (n, 3), with a step
    of half its smallest spacing; a difference reaching outside the grid counts as 0."""
    return sample_gradient(grid, points)[1]


def _three_nodes(i, delta, n):
    """One grid axis of ``sample_gradient``: the continuous indices i - delta, i and
    i + delta (0 < delta <= 1/2) interpolate within three nodes j0, j0 + 1, j0 + 2.

    Returns (j0, the centre's three weights, the weights of (plus - minus), whether i
    lies on the grid, whether i - delta and i + delta both do). Each weight triple is
    that sample's own interpolation (``_on_axis``).
    """
    (in_m, j0, tm), (in_c, cc, tc), (in_p, cp, tp) = [_on_axis(x, n) for x in (i - delta, i, i + delta)]

    def weights(c, t):  # c is j0 or j0 + 1, as 2 delta <= 1
        low = c == j0
        return np.where(low, 1 - t, 0.0), np.where(low, t, 1 - t), np.where(low, 0.0, t)
    wm, wp = (1 - tm, tm, np.zeros_like(tm)), weights(cp, tp)
    return j0.astype(np.intp), weights(cc, tc), tuple(b - a for a, b in zip(wm, wp)), in_c, in_m & in_p


def sample_gradient(grid, points):
    """``grid.sample(points)`` and ``gradient(grid, points)`` in one lookup: (values, NaN
    off the grid; (n, 3) central differences, 0 where one reaches off the grid).

    The seven trilinear samples (p, and p +- e along each axis, e half the smallest
    spacing) all interpolate the 3 x 3 x 3 voxels from each axis's lowest node (2 e is at
    most a voxel), so 27 values are read once instead of 56, and each result is that
    block contracted axis by axis with the samples' weights: equal to the separate
    lookups up to rounding (about 1e-16 relative).
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    shape = grid.values.shape
    e = 0.5 * float(grid.spacing.min())
    axes = [_three_nodes((p[:, 2 - g] - grid.origin[g]) / grid.spacing[g], e / grid.spacing[g], shape[g])
            for g in range(3)]
    nodes = [[np.minimum(j0 + k, shape[g] - 1) * st for k in range(3)]
             for g, ((j0, *_), st) in enumerate(zip(axes, _strides(shape)))]
    centre = [a[1] for a in axes]
    slope = [[w / (2 * e) for w in a[2]] for a in axes]

    def dot(terms, w):
        return terms[0] * w[0] + terms[1] * w[1] + terms[2] * w[2]
    v = grid.values.reshape(-1)
    rows_c, rows_d = [], []  # along x: the centre's and the x difference's, per (z, y) node
    for kz in range(3):
        for ky in range(3):
            row = nodes[0][kz] + nodes[1][ky]
            vals = [v.take(row + nodes[2][kx]) for kx in range(3)]
            rows_c.append(dot(vals, centre[2]))
            rows_d.append(dot(vals, slope[2]))
    planes_c = [dot(rows_c[3 * kz:3 * kz + 3], centre[1]) for kz in range(3)]
    planes_x = [dot(rows_d[3 * kz:3 * kz + 3], centre[1]) for kz in range(3)]
    planes_y = [dot(rows_c[3 * kz:3 * kz + 3], slope[1]) for kz in range(3)]
    on = [a[3] for a in axes]  # (z, y, x)
    across = [a[4] for a in axes]
    inside = on[0] & on[1] & on[2]
    values = np.where(inside, dot(planes_c, centre[0]), np.nan)
    g = np.empty_like(p)
    g[:, 0] = np.where(on[0] & on[1] & across[2], dot(planes_x, centre[0]), 0.0)
    g[:, 1] = np.where(on[0] & across[1] & on[2], dot(planes_y, centre[0]), 0.0)
    g[:, 2] = np.where(across[0] & on[1] & on[2], dot(planes_c, slope[0]), 0.0)
    return values.reshape(np.shape(points)[:-1]), g.reshape(np.shape(points))


def lattice_corner(grid, axes, outside=np.nan):
    """``grid.corner`` at every point of the lattice x * y * z, ``axes`` = (x, y, z) world
    coordinates along each axis: an array (len z, len y, len x). The lowest corner of a
    point's cell depends on each coordinate alone, so it is found once per coordinate."""
    shape = grid.values.shape
    at = []
    for g in range(3):
        on, cell, _ = _on_axis((np.asarray(axes[2 - g], dtype=np.float64) - grid.origin[g]) / grid.spacing[g],
                               shape[g])
        at.append((on, cell.astype(np.intp)))
    (oz, cz), (oy, cy), (ox, cx) = at
    out = grid.values[np.ix_(cz, cy, cx)]
    inside = oz[:, None, None] & oy[None, :, None] & ox[None, None, :]
    return np.where(inside, out, outside)


def lattice_sample_gradient(grid, axes, gradient=True):
    """``sample_gradient`` at every point of the lattice x * y * z (``axes`` as in
    ``lattice_corner``): (values (nz, ny, nx), NaN off the grid; gradient (nz, ny, nx, 3)
    or None without ``gradient``).

    Trilinear interpolation of an axis-aligned lattice is a product of one-dimensional
    ones: the voxels are interpolated along x onto the lattice's x, then along y, then z
    (as ``Grid.sample`` does per point), and each central difference replaces one axis's
    interpolation by the difference of its two shifted ones. A few operations per lattice
    point instead of a 27-voxel gather per point; equal to the pointwise lookups up to
    rounding.
    """
    shape = grid.values.shape
    e = 0.5 * float(grid.spacing.min())
    shifts = (0.0, -e, e) if gradient else (0.0,)
    per = []  # per grid axis (z, y, x): for each shift, (on, cell, next node, fraction)
    for g in range(3):
        c = np.asarray(axes[2 - g], dtype=np.float64)
        row = []
        for dx in shifts:
            on, cell, t = _on_axis((c + dx - grid.origin[g]) / grid.spacing[g], shape[g])
            cell = cell.astype(np.intp)
            row.append((on, cell, np.minimum(cell + 1, shape[g] - 1), t))
        per.append(row)
    lo = min(int(r[1].min()) for r in per[0])  # the voxel planes the lattice's z reaches
    hi = max(int(r[2].max()) for r in per[0]) + 1
    v = grid.values[lo:hi]

    def lerp(a, axis, which, g):
        _, cell, nxt, t = per[g][which]
        if g == 0:
            cell, nxt = cell - lo, nxt - lo
        shape_t = [1, 1, 1]
        shape_t[axis] = -1
        t = t.reshape(shape_t)
        return np.take(a, cell, axis=axis) * (1 - t) + np.take(a, nxt, axis=axis) * t

    def diff(a, axis, g):
        return (lerp(a, axis, 2, g) - lerp(a, axis, 1, g)) / (2 * e)
    ax_c = lerp(v, 2, 0, 2)
    plane_c = lerp(ax_c, 1, 0, 1)
    on = [per[g][0][0] for g in range(3)]
    inside = on[0][:, None, None] & on[1][None, :, None] & on[2][None, None, :]
    values = np.where(inside, lerp(plane_c, 0, 0, 0), np.nan)
    if not gradient:
        return values, None
    across = [per[g][1][0] & per[g][2][0] for g in range(3)]
    z, y, x = [(a[:, None, None], a[None, :, None], a[None, None, :])[i] for i, a in enumerate(on)]
    za, ya, xa = [(a[:, None, None], a[None, :, None], a[None, None, :])[i] for i, a in enumerate(across)]
    g = np.empty(values.shape + (3,))
    g[..., 0] = np.where(z & y & xa, lerp(lerp(diff(v, 2, 2), 1, 0, 1), 0, 0, 0), 0.0)
    g[..., 1] = np.where(z & ya & x, lerp(diff(ax_c, 1, 1), 0, 0, 0), 0.0)
    g[..., 2] = np.where(za & y & x, diff(plane_c, 0, 0), 0.0)
    return values, g


def axis_lipschitz(grid, planes=16):
    """Per world axis (x, y, z): the largest |difference| of neighbouring voxels' values
    over their spacing. Along each axis the trilinear field is piecewise linear with slopes
    that mix those differences, so it changes no faster (an exact distance gives 1). Read
    ``planes`` planes at a time; float32 differences round by at most 2**-24, so the
    bounds are widened by 1e-6."""
    v = grid.values
    worst = np.zeros(3)
    for s in range(0, v.shape[0], planes):
        block = v[s:s + planes + 1]  # one plane of overlap for the first axis
        for g in range(3):
            if block.shape[g] > 1:
                worst[g] = max(worst[g], float(np.abs(np.diff(block, axis=g)).max()))
    return (worst / grid.spacing * (1 + 1e-6))[::-1].copy()


def resample(grid, voxel, chunk=1 << 20):
    """``grid`` on cubic voxels of size ``voxel`` over the same box of voxel centres
    (trilinear; an anisotropic scan becomes isotropic). Returns a float32 Grid."""
    lo, hi = grid.bounds()
    n = np.floor((hi - lo) / voxel + 1e-9).astype(np.int64) + 1  # x, y, z
    if float(np.prod(n.astype(np.float64))) * 4 > 8 << 30:
        raise ValueError(f"field.voxel_size {voxel:.4g} would resample the volume to {n[0]} x {n[1]} x {n[2]} "
                         f"voxels: choose a larger voxel size or a lower resolution")
    out = np.empty(int(np.prod(n)), np.float32)
    shape = tuple(int(x) for x in n[::-1])
    background = float(np.min(grid.values))
    for i in range(0, out.size, chunk):  # world points a chunk at a time: 24 bytes each
        idx = np.stack(np.unravel_index(np.arange(i, min(i + chunk, out.size)), shape), axis=1)
        out[i:i + chunk] = grid.sample(lo + idx[:, ::-1] * voxel, outside=background)
    return Grid(out.reshape(shape), np.full(3, float(voxel)), lo[::-1].copy())


def _window_min_axis(a, axis, n):
    """out[i] = min(a[i], ..., a[i + n - 1]) along ``axis`` (length len - n + 1)."""
    m = np.moveaxis(a, axis, 0)
    # Doubling: after k rounds each entry holds the min of 2^k consecutive entries.
    width = 1
    cur = m
    while 2 * width <= n:
        cur = np.minimum(cur[:-width], cur[width:])
        width *= 2
    out = np.minimum(cur[: len(cur) - (n - width)], cur[n - width:])
    return np.moveaxis(out, 0, axis)


def swept_minimum(grid, lo, hi):
    """Lower bound of min over b in the box [lo, hi] of d(x + b), on the grid's voxels.

    ``lo``/``hi`` are world (x, y, z) offsets. Each voxel gets the minimum over the voxels
    whose offset lies in the box widened by three voxels per side (the widening covers the
    cells of x, of x + b and trilinear interpolation, see ``core.scene``). Outside the grid
    the field is continued as edge value minus the distance to the edge, a lower bound of a
    1-Lipschitz field, so windows that leave the grid stay safe.
    """
    v = np.asarray(grid.values, dtype=np.float32)
    lo_zyx = np.asarray(lo, dtype=np.float64)[::-1]
    hi_zyx = np.asarray(hi, dtype=np.float64)[::-1]
    out = v
    for axis in range(3):
        h = float(grid.spacing[axis])
        a0 = int(np.floor(lo_zyx[axis] / h)) - 3
        a1 = int(np.ceil(hi_zyx[axis] / h)) + 3
        before, after = max(0, -a0), max(0, a1)
        n = out.shape[axis]
        idx = np.arange(-before, n + after)
        ramp = (np.maximum(0, -idx) + np.maximum(0, idx - (n - 1))) * h
        shape = [1, 1, 1]
        shape[axis] = len(idx)
        padded = np.take(out, np.clip(idx, 0, n - 1), axis=axis) - ramp.reshape(shape).astype(np.float32)
        out = _window_min_axis(padded, axis, a1 - a0 + 1)
        sl = [slice(None)] * 3
        sl[axis] = slice(a0 + before, a0 + before + n)
        out = out[tuple(sl)]
    return Grid(out, grid.spacing, grid.origin)
