"""Triangle meshes as arrays: checking and triangulating input, per-triangle constants,
and exact point-triangle distances over all Voronoi regions (face, edges, vertices).

Zero-area triangles fall back to their edges, repeated vertices to points, so any soup is
a valid input.
"""
from __future__ import annotations

import numpy as np

from ..parallel import map_chunks
from .columns import across
from .winding import WindingTree


def unit(v, floor=0.0):
    """Unit vectors along the last axis, and where their length exceeds ``floor`` (else 0)."""
    n = np.sqrt(np.einsum("...j,...j->...", v, v))
    ok = n > floor
    return np.where(ok[..., None], v / np.where(ok, n, 1.0)[..., None], 0.0), ok


def cross(x, y):
    """x cross y along the last axis, broadcast: np.cross's general path costs 3x this."""
    out = np.empty(np.broadcast_shapes(x.shape, y.shape))
    out[..., 0] = x[..., 1] * y[..., 2] - x[..., 2] * y[..., 1]
    out[..., 1] = x[..., 2] * y[..., 0] - x[..., 0] * y[..., 2]
    out[..., 2] = x[..., 0] * y[..., 1] - x[..., 1] * y[..., 0]
    return out


def triangulate(faces):
    """Fan-triangulate polygons: an (m, k) int array or a list of index sequences -> (t, 3)."""
    if isinstance(faces, np.ndarray) and faces.ndim == 2:
        polys = [faces] if faces.shape[1] == 3 else None
        if polys is None:
            k = faces.shape[1]
            if k < 3:
                raise ValueError(f"faces need at least 3 vertices each, got shape {faces.shape}")
            return np.concatenate([faces[:, [0, i, i + 1]] for i in range(1, k - 1)]).astype(np.int64)
        return faces.astype(np.int64)
    tris = []
    for f in faces:
        f = list(f)
        if len(f) < 3:
            raise ValueError(f"a face needs at least 3 vertices, got {f}")
        tris.extend((f[0], f[i], f[i + 1]) for i in range(1, len(f) - 1))
    return np.asarray(tris, dtype=np.int64).reshape(-1, 3)


def check_mesh(vertices, faces):
    """Validate and convert: (n, 3) finite float64 vertices, (m, 3) int64 faces in range."""
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"vertices must have shape (n, 3), got {v.shape}")
    if v.shape[0] == 0:
        raise ValueError("the mesh is empty: it has no vertices")
    bad = ~np.isfinite(v).all(axis=1)
    if bad.any():
        raise ValueError(f"vertices must be finite; {int(bad.sum())} vertex(es) hold NaN or inf, "
                         f"the first at index {int(np.flatnonzero(bad)[0])}")
    f = triangulate(faces) if not (isinstance(faces, np.ndarray) and faces.ndim == 2 and faces.shape[1] == 3) \
        else np.asarray(faces)
    if f.size == 0:
        raise ValueError("the mesh is empty: it has no faces")
    if not np.issubdtype(f.dtype, np.integer):
        if not np.all(np.equal(np.mod(f, 1), 0)):
            raise ValueError("face indices must be integers")
    f = f.astype(np.int64)
    if f.min() < 0 or f.max() >= v.shape[0]:
        raise ValueError(f"face indices must lie in [0, {v.shape[0] - 1}] (the vertex count), "
                         f"got values from {int(f.min())} to {int(f.max())}")
    return v, f


# Faces a slice of ``Triangles``'s fill: its temporaries stay in cache (a million faces on two
# threads 75 -> 59 ms against eighths of the mesh), and a small mesh is one slice (a 35-face cap
# in eighths on a pool of threads took 1.1 ms, 0.05 ms in one; a scan's sign builds a dozen).
_FILL_SLICE = 1 << 15


class Triangles:
    """Per-triangle constants for distance queries (all float64, shape (m, ...))."""

    def __init__(self, v, f):
        # The corners once, (m, 3, 3); a, b and c are views of them, the edges formed when
        # asked (a million faces cost about 220 bytes each here, the most of a mesh field's
        # memory). Filled in slices on the worker threads: each slice's NumPy work frees the GIL.
        v = np.asarray(v, dtype=np.float64)
        m = len(f)
        self.verts = np.empty((m, 3, 3))
        self.n, self.ee, self.inv_ee = np.empty((m, 3)), np.empty((m, 3)), np.empty((m, 3))
        self.m = np.empty((m, 3, 3))
        self.flat, self.inv_nn = np.empty(m, dtype=bool), np.empty(m)
        map_chunks(lambda lo: self._fill(v, f, slice(lo, lo + _FILL_SLICE)), range(0, m, _FILL_SLICE))
        self.a, self.b, self.c = self.verts[:, 0], self.verts[:, 1], self.verts[:, 2]
        self._tree = None

    def _fill(self, v, f, rows):
        V = self.verts[rows]
        V[...] = np.take(v, f[rows], axis=0)
        e = np.roll(V, -1, axis=1) - V
        n = self.n[rows]
        n[...] = cross(e[:, 0], -e[:, 2])
        nn = np.einsum("ij,ij->i", n, n)
        ee = self.ee[rows]
        ee[...] = np.einsum("ijk,ijk->ij", e, e)
        scale = np.maximum(across(np.maximum, ee), 1e-300)
        # Zero-area (collinear or repeated vertices): no face region, only edges/points.
        flat = nn <= 1e-24 * scale * scale
        self.flat[rows] = flat
        self.inv_nn[rows] = np.where(flat, 0.0, 1.0 / np.where(flat, 1.0, nn))
        self.inv_ee[rows] = np.where(ee > 0, 1.0 / np.where(ee > 0, ee, 1.0), 0.0)
        self.m[rows] = cross(n[:, None, :], e)  # in-plane inward edge normals

    @property
    def e(self):
        """Edges from corner i to corner i + 1, (m, 3, 3): formed when asked, not kept."""
        return np.roll(self.verts, -1, axis=1) - self.verts

    @property
    def centroid(self):
        return self.verts.mean(axis=1)

    def __len__(self):
        return self.a.shape[0]

    def tree(self):
        """The mesh's ``WindingTree``, built on first use."""
        if self._tree is None:
            self._tree = WindingTree(self)
        return self._tree


def _closest(tri, idx, p):
    """Exact squared distance, offset p - q from the closest point q, and its region, from
    points p (k, 3) to triangles idx. Region codes: 0 face, 1..3 edge i-1 (vertex i-1 to
    i), 4..6 vertex i-4. Written per component: the (k, 3) temporaries cost more than
    the arithmetic."""
    V, E, M = tri.verts[idx], tri.e[idx], tri.m[idx]
    inv_ee = tri.inv_ee[idx]
    px, py, pz = p[:, 0], p[:, 1], p[:, 2]
    best = np.full(len(idx), np.inf)
    wx = wy = wz = np.zeros(len(idx))
    region = np.zeros(len(idx), dtype=np.int8)
    inside = ~tri.flat[idx]
    for i in range(3):
        sx, sy, sz = px - V[:, i, 0], py - V[:, i, 1], pz - V[:, i, 2]
        inside &= sx * M[:, i, 0] + sy * M[:, i, 1] + sz * M[:, i, 2] >= 0
        ex, ey, ez = E[:, i, 0], E[:, i, 1], E[:, i, 2]
        t = np.clip((sx * ex + sy * ey + sz * ez) * inv_ee[:, i], 0.0, 1.0)
        dx, dy, dz = sx - t * ex, sy - t * ey, sz - t * ez
        d = dx * dx + dy * dy + dz * dz
        take = d < best
        best = np.where(take, d, best)
        wx, wy, wz = np.where(take, dx, wx), np.where(take, dy, wy), np.where(take, dz, wz)
        reg = np.where(t <= 0, 4 + i, np.where(t >= 1, 4 + (i + 1) % 3, 1 + i)).astype(np.int8)
        region = np.where(take, reg, region)
    n = tri.n[idx]
    h = (px - V[:, 0, 0]) * n[:, 0] + (py - V[:, 0, 1]) * n[:, 1] + (pz - V[:, 0, 2]) * n[:, 2]
    hn = h * tri.inv_nn[idx]
    use = inside & (h * hn <= best)
    best = np.where(use, h * hn, best)
    w = np.stack([np.where(use, hn * n[:, 0], wx), np.where(use, hn * n[:, 1], wy),
                  np.where(use, hn * n[:, 2], wz)], axis=1)
    return best, w, np.where(use, 0, region).astype(np.int8)


def point_triangle_distance(points, a, b, c):
    """Exact Euclidean distance from each point to the triangle (a, b, c) of the same row.

    All Voronoi regions are handled; degenerate triangles fall back to segments or points.
    """
    p = np.atleast_2d(np.asarray(points, dtype=np.float64))
    v = np.concatenate([np.atleast_2d(a), np.atleast_2d(b), np.atleast_2d(c)]).astype(np.float64)
    m = np.atleast_2d(a).shape[0]
    f = np.stack([np.arange(m), np.arange(m, 2 * m), np.arange(2 * m, 3 * m)], axis=1)
    tri = Triangles(v, f)
    idx = np.broadcast_to(np.arange(m), (p.shape[0],)) if m > 1 else np.zeros(p.shape[0], dtype=np.intp)
    return np.sqrt(_closest(tri, idx, p)[0])



_CHUNK = 1 << 13  # pairs per step: the kernel's dozen temporaries then stay in cache (6x faster than 1M)


def _pair_d2(tri, ids, px, py, pz):
    """Exact squared distances for pairs: triangles ``ids`` (n,) against points (px, py, pz),
    each (n,). Rows of the per-triangle constants are gathered whole (one take per array,
    not one per component)."""
    ids = np.asarray(ids).ravel()
    out = np.empty(ids.size)
    V9, M9 = tri.verts.reshape(-1, 9), tri.m.reshape(-1, 9)
    for lo in range(0, ids.size, _CHUNK):
        t = ids[lo:lo + _CHUNK]
        x, y, z = px[lo:lo + _CHUNK], py[lo:lo + _CHUNK], pz[lo:lo + _CHUNK]
        V, M = np.take(V9, t, axis=0), np.take(M9, t, axis=0)
        E = np.roll(V, -3, axis=1) - V  # edge i from corner i to i + 1, as the constants' own
        N, ee, inv_ee = np.take(tri.n, t, axis=0), np.take(tri.ee, t, axis=0), np.take(tri.inv_ee, t, axis=0)
        inside = ~np.take(tri.flat, t)
        best = None
        for i in range(3):
            sx, sy, sz = x - V[:, 3 * i], y - V[:, 3 * i + 1], z - V[:, 3 * i + 2]
            inside &= sx * M[:, 3 * i] + sy * M[:, 3 * i + 1] + sz * M[:, 3 * i + 2] >= 0
            dot = sx * E[:, 3 * i] + sy * E[:, 3 * i + 1] + sz * E[:, 3 * i + 2]
            s = np.clip(dot * inv_ee[:, i], 0.0, 1.0)
            d = sx * sx + sy * sy + sz * sz - s * (2.0 * dot - s * ee[:, i])
            best = d if best is None else np.minimum(best, d)
            if i == 0:
                h = sx * N[:, 0] + sy * N[:, 1] + sz * N[:, 2]
        face = h * h * np.take(tri.inv_nn, t)
        out[lo:lo + _CHUNK] = np.maximum(np.where(inside, np.minimum(face, best), best), 0.0)
    return out
