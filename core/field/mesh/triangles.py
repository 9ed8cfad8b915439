"""Triangle meshes as arrays: checking and triangulating input, per-triangle constants,
and exact point-triangle distances over all Voronoi regions (face, edges, vertices).

Zero-area triangles fall back to their edges, repeated vertices to points, so any soup is
a valid input.
"""
from __future__ import annotations

import numpy as np

from .winding import WindingTree


def unit(v, floor=0.0):
    """Unit vectors along the last axis, and where their length exceeds ``floor`` (else 0)."""
    n = np.sqrt(np.einsum("...j,...j->...", v, v))
    ok = n > floor
    return np.where(ok[..., None], v / np.where(ok, n, 1.0)[..., None], 0.0), ok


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


class Triangles:
    """Per-triangle constants for distance queries (all float64, shape (m, ...))."""

    def __init__(self, v, f):
        a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        self.a, self.b, self.c = a, b, c
        self.e = np.stack([b - a, c - b, a - c], axis=1)  # edges from vertex i to i+1
        n = np.cross(b - a, c - a)
        self.n = n
        nn = np.einsum("ij,ij->i", n, n)
        ee = np.einsum("ijk,ijk->ij", self.e, self.e)
        scale = np.maximum(ee.max(axis=1), 1e-300)
        # Zero-area (collinear or repeated vertices): no face region, only edges/points.
        self.flat = nn <= 1e-24 * scale * scale
        self.inv_nn = np.where(self.flat, 0.0, 1.0 / np.where(self.flat, 1.0, nn))
        self.ee = ee
        self.inv_ee = np.where(ee > 0, 1.0 / np.where(ee > 0, ee, 1.0), 0.0)
        self.m = np.cross(n[:, None, :], self.e)  # in-plane inward edge normals
        self.centroid = (a + b + c) / 3.0
        self.verts = np.stack([a, b, c], axis=1)
        self._tree = None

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



def _pair_d2(tri, ids, px, py, pz):
    """Squared distances for broadcast pairs: triangle rows ``ids`` (T, 1) vs points (T, K)."""
    a = tri.a[ids]  # (T, 1, 3)
    apx, apy, apz = px - a[..., 0], py - a[..., 1], pz - a[..., 2]
    inside = ~tri.flat[ids]
    best = None
    for i in range(3):
        s = tri.verts[ids, i]
        sx, sy, sz = px - s[..., 0], py - s[..., 1], pz - s[..., 2]
        m = tri.m[ids, i]
        inside = inside & (sx * m[..., 0] + sy * m[..., 1] + sz * m[..., 2] >= 0)
        e = tri.e[ids, i]
        dot = sx * e[..., 0] + sy * e[..., 1] + sz * e[..., 2]
        t = np.clip(dot * tri.inv_ee[ids, i], 0.0, 1.0)
        d = sx * sx + sy * sy + sz * sz - t * (2.0 * dot - t * tri.ee[ids, i])
        best = d if best is None else np.minimum(best, d)
    n = tri.n[ids]
    h = apx * n[..., 0] + apy * n[..., 1] + apz * n[..., 2]
    face = h * h * tri.inv_nn[ids]
    out = np.where(inside, np.minimum(face, best), best)
    return np.maximum(out, 0.0)


_BOX_PAIRS = 1 << 20  # candidate pairs of the sweep per chunk


def crossed_faces(tri, f, part=None, across=False):
    """Per triangle: whether another triangle that shares no vertex with it meets it.

    ``f`` indexes vertices by position (``core.field.mesh.weld``), so neighbours across an edge
    or a vertex are left out however the file shares vertices. ``across``: only triangles
    of another connected part (``part``) count. Candidates are pairs whose boxes overlap
    (a sweep along the mesh's longest axis); two triangles not in one plane meet iff an
    edge of one meets the other (an end of their common segment on the planes' line lies
    on an edge of one of them, inside the other), and a segment meets a triangle iff its
    ends are not strictly on one side of the plane and the point where it crosses is
    inside or on the triangle's edges. Coplanar pairs whose boxes overlap count as
    meeting, and so do touching ones: a false "yes" only makes voxels ask for their own
    winding number.
    """
    m = len(tri)
    out = np.zeros(m, dtype=bool)
    if m < 2:
        return out
    lo, hi = tri.verts.min(axis=1), tri.verts.max(axis=1)
    axis = int(np.argmax(hi.max(axis=0) - lo.min(axis=0)))
    order = np.argsort(lo[:, axis], kind="stable")
    lo, hi = lo[order], hi[order]  # sorted by the sweep axis; rows of ``order``
    end = np.searchsorted(lo[:, axis], hi[:, axis], "right")
    count = np.maximum(end - np.arange(m) - 1, 0)  # later boxes starting within this one
    csum = np.cumsum(count)
    others = [np.ascontiguousarray(lo[:, k]) for k in range(3) if k != axis], \
        [np.ascontiguousarray(hi[:, k]) for k in range(3) if k != axis]
    start = 0
    while start < m:
        stop = max(int(np.searchsorted(csum, (csum[start - 1] if start else 0) + _BOX_PAIRS, "right")), start + 1)
        c = count[start:stop]
        i = np.repeat(np.arange(start, stop), c)
        j = i + 1 + np.arange(i.size) - np.repeat(np.cumsum(c) - c, c)
        for low, high in zip(*others):  # one axis at a time: 1-D gathers, fewer pairs each
            keep = (low[i] <= high[j]) & (low[j] <= high[i])
            i, j = i[keep], j[keep]
        a, b = order[i], order[j]
        keep = ~(f[a][:, :, None] == f[b][:, None, :]).any(axis=(1, 2))
        if across:
            keep &= part[a] != part[b]
        a, b = a[keep], b[keep]
        hit = _faces_meet(tri, a, b)
        out[a[hit]] = True
        out[b[hit]] = True
        start = stop
    return out


def _faces_meet(tri, a, b):
    """Whether triangles a and b (paired rows) meet; coplanar pairs count as meeting."""
    V, W = tri.verts[a], tri.verts[b]
    na, nb = tri.n[a], tri.n[b]
    sa = np.einsum("kj,kij->ki", nb, V - W[:, :1])  # a's corners against b's plane
    sb = np.einsum("kj,kij->ki", na, W - V[:, :1])
    scale = np.abs(sa).max(axis=1) + np.abs(sb).max(axis=1)
    flat = (np.abs(sa).max(axis=1) <= 1e-12 * scale) | (np.abs(sb).max(axis=1) <= 1e-12 * scale) | \
        tri.flat[a] | tri.flat[b]
    apart = (sa > 0).all(axis=1) | (sa < 0).all(axis=1) | (sb > 0).all(axis=1) | (sb < 0).all(axis=1)
    meet = flat & ~apart
    test = ~flat & ~apart
    if test.any():
        t = np.flatnonzero(test)
        meet[t] = _edges_meet(V[t], W[t], sa[t], nb[t]) | _edges_meet(W[t], V[t], sb[t], na[t])
    return meet


def _edges_meet(V, W, s, n):
    """Whether any edge of triangles V meets triangles W (plane normal n; s: V's corners'
    signed heights over W's plane, times |n|)."""
    hit = np.zeros(V.shape[0], dtype=bool)
    size = np.concatenate([V, W], axis=1)
    size = (size.max(axis=1) - size.min(axis=1)).max(axis=1)
    slack = np.sqrt(np.einsum("kj,kj->k", n, n)) * size * size
    for i in range(3):
        s0, s1 = s[:, i], s[:, (i + 1) % 3]
        cross = (s0 * s1 <= 0) & (s0 != s1)
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.where(cross, s0 / (s0 - s1), 0.0)
        X = V[:, i] + u[:, None] * (V[:, (i + 1) % 3] - V[:, i])
        inside = cross.copy()
        for e in range(3):  # on or inside each edge, with slack for X's rounding
            A, B = W[:, e], W[:, (e + 1) % 3]
            inside &= np.einsum("kj,kj->k", np.cross(B - A, X - A), n) >= -1e-9 * slack
        hit |= inside
    return hit
