"""Generalized winding numbers of triangle meshes (Jacobson et al., SIGGRAPH 2013).

w(x) = sum of the triangles' signed solid angles seen from x, over 4 pi: 1 inside a closed
mesh, 0 outside, and a smooth answer for open meshes and soups. Large meshes use Barill et
al.'s dipole far field ("Fast winding numbers for soups and clouds", SIGGRAPH 2018) over a
kd-tree of triangle clusters.
"""
from __future__ import annotations

import numpy as np

from ..parallel import map_chunks


def solid_angle(tri, idx, x):
    """Signed solid angle of triangles ``idx`` seen from points x (broadcast), van Oosterom-Strackee.

    Written out per component: the (k, m, 3) temporaries of cross/einsum cost more than the arithmetic.
    """
    A, B, C = tri.a[idx], tri.b[idx], tri.c[idx]
    ax, ay, az = A[..., 0] - x[..., 0], A[..., 1] - x[..., 1], A[..., 2] - x[..., 2]
    bx, by, bz = B[..., 0] - x[..., 0], B[..., 1] - x[..., 1], B[..., 2] - x[..., 2]
    cx, cy, cz = C[..., 0] - x[..., 0], C[..., 1] - x[..., 1], C[..., 2] - x[..., 2]
    la = np.sqrt(ax * ax + ay * ay + az * az)
    lb = np.sqrt(bx * bx + by * by + bz * bz)
    lc = np.sqrt(cx * cx + cy * cy + cz * cz)
    num = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)
    den = la * lb * lc + (ax * bx + ay * by + az * bz) * lc
    den += (bx * cx + by * cy + bz * cz) * la
    den += (cx * ax + cy * ay + cz * az) * lb
    return 2.0 * np.arctan2(num, den)


_PAIRS = 1 << 17


def winding_number(tri, points, exclude=None, exact_below=2048):
    """Generalized winding number of the mesh at points (k, 3).

    ``exclude`` (k,) names a triangle to leave out per point (a point on a triangle's
    interior would otherwise see +-2 pi from it; its principal value is 0), or -1.
    Exact sum of solid angles for small meshes; for larger ones, triangle clusters far
    from a point (distance > 2 cluster radii) contribute their dipole term
    (Barill et al., "Fast winding numbers for soups and clouds", SIGGRAPH 2018), over a
    tree of clusters (``WindingTree``, built once per ``Triangles``).
    """
    x = np.asarray(points, dtype=np.float64)
    m = len(tri)
    out = np.zeros(x.shape[0])
    ex = np.full(x.shape[0], -1) if exclude is None else np.asarray(exclude)
    if m <= exact_below:
        # Chunks of about 128k point-triangle pairs: the sum's dozen temporaries then stay
        # in cache, where larger chunks spill out of it and run several times slower.
        step = max(1, _PAIRS // m)
        ids = np.arange(m)

        def exact(i):
            om = solid_angle(tri, ids[None, :], x[i:i + step, None, :])
            om[ids[None, :] == ex[i:i + step, None]] = 0.0
            out[i:i + step] = om.sum(axis=1)

        map_chunks(exact, range(0, x.shape[0], step))
        return out / (4 * np.pi)
    tree = tri.tree()
    step = 4096

    def clustered(i):
        out[i:i + step] = tree.solid_angle_sum(tri, x[i:i + step], ex[i:i + step])

    map_chunks(clustered, range(0, x.shape[0], step))
    return out / (4 * np.pi)


def winding_on_lines(tri, points):
    """Exact generalized winding numbers, as ``winding_number``'s sum, at points that come
    in runs sharing y and z (lattice voxels in (z, y, x) order, as a band lists them).

    Per run and triangle the corners' y and z offsets, their products and the normal's
    share of the numerator (det(a, b, c) = n . a, n the triangle's (B - A) x (C - A)) are
    formed once; per point only x varies, so the sum takes about half the arithmetic.
    Points in no run (runs of one) are still right, only slower.
    """
    x = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    m, k = len(tri), x.shape[0]
    out = np.zeros(k)
    if k == 0:
        return out
    new_run = np.r_[True, (x[1:, 1] != x[:-1, 1]) | (x[1:, 2] != x[:-1, 2])]
    starts = np.r_[np.flatnonzero(new_run), k]
    runs = np.diff(starts)
    A, B, C, N = ([np.ascontiguousarray(V[:, i])[:, None] for i in range(3)] for V in (tri.a, tri.b, tri.c, tri.n))
    cuts = [0]  # whole runs, about _PAIRS pairs a chunk
    while cuts[-1] < runs.size:
        j = cuts[-1]
        cuts.append(max(j + 1, int(np.searchsorted(starts, starts[j] + max(1, _PAIRS // m), "right")) - 1))

    def chunk(jj):
        j0, j1 = jj
        y, z = x[starts[j0:j1], 1], x[starts[j0:j1], 2]
        ay, az, by, bz, cy, cz = A[1] - y, A[2] - z, B[1] - y, B[2] - z, C[1] - y, C[2] - z  # (m, runs)
        per_run = [ay * ay + az * az, by * by + bz * bz, cy * cy + cz * cz, ay * by + az * bz,
                   by * cy + bz * cz, cy * ay + cz * az, N[1] * ay + N[2] * az]
        idx = np.repeat(np.arange(j1 - j0), runs[j0:j1])
        Ka, Kb, Kc, Kab, Kbc, Kca, Kn = (np.take(t, idx, axis=1) for t in per_run)  # (m, points)
        xs = x[starts[j0]:starts[j1], 0]
        ax, bx, cx = A[0] - xs, B[0] - xs, C[0] - xs
        la = np.sqrt(ax * ax + Ka)
        lb = np.sqrt(bx * bx + Kb)
        lc = np.sqrt(cx * cx + Kc)
        num = N[0] * ax + Kn
        den = la * lb * lc + (ax * bx + Kab) * lc + (bx * cx + Kbc) * la + (cx * ax + Kca) * lb
        out[starts[j0]:starts[j1]] = np.arctan2(num, den).sum(axis=0)

    map_chunks(chunk, list(zip(cuts[:-1], cuts[1:])))
    return out / (2 * np.pi)


class WindingTree:
    """Triangle clusters for fast winding numbers: a balanced kd-tree over the centroids
    (each node split at its median along its longest side, down to ``leaf`` triangles),
    kept every ``step`` levels, so a node has 2**step children. Each cluster keeps its
    area-weighted centre, its summed area vector (the dipole moment) and the distance
    from the centre to its farthest vertex."""

    def __init__(self, tri, leaf=4, step=2):
        m = len(tri)
        cen = tri.centroid
        perm = np.arange(m)
        depth = int(np.ceil(np.log2(max(m / leaf, 1))))
        for level in range(depth):  # a level of the tree per pass, all nodes at once
            bounds = self._bounds(level, m)
            node = np.repeat(np.arange(bounds.size - 1), np.diff(bounds))
            c = cen[perm]
            side = np.maximum.reduceat(c, bounds[:-1]) - np.minimum.reduceat(c, bounds[:-1])
            perm = perm[np.lexsort((c[np.arange(m), np.argmax(side, axis=1)[node]], node))]
        self.perm, self.m = perm, m
        area = 0.5 * tri.n[perm]
        w = np.sqrt(np.einsum("ij,ij->i", area, area)) + 1e-300
        self.levels = []
        for level in range(depth % step, depth + 1, step):
            bounds = self._bounds(level, m)
            node = np.repeat(np.arange(bounds.size - 1), np.diff(bounds))
            C = np.add.reduceat(w[:, None] * cen[perm], bounds[:-1]) / np.add.reduceat(w, bounds[:-1])[:, None]
            reach = np.linalg.norm(tri.verts[perm] - C[node][:, None], axis=2).max(axis=1)
            self.levels.append((level, bounds, C, np.add.reduceat(area, bounds[:-1]),
                                np.maximum.reduceat(reach, bounds[:-1])))

    @staticmethod
    def _bounds(level, m):
        """Node ranges in the permutation at a level: 2**level near-equal runs."""
        n = min(1 << level, m)
        return (np.arange(n + 1) * m) // n

    def solid_angle_sum(self, tri, x, exclude):
        """Sum of the solid angles of all triangles seen from each point (k, 3)."""
        k = x.shape[0]
        acc = np.zeros(k)
        n0 = self.levels[0][1].size - 1
        pt, node = np.repeat(np.arange(k), n0), np.tile(np.arange(n0), k)
        for i, (level, bounds, C, area, reach) in enumerate(self.levels):
            r = C[node] - x[pt]
            dist = np.sqrt(np.einsum("ij,ij->i", r, r))
            far = dist > 2.0 * reach[node]
            dip = np.einsum("ij,ij->i", r[far], area[node[far]]) / dist[far] ** 3
            acc += np.bincount(pt[far], weights=dip, minlength=k)
            pt, node = pt[~far], node[~far]
            if i + 1 < len(self.levels):
                fan = 1 << (self.levels[i + 1][0] - level)
                node = (node[:, None] * fan + np.arange(fan)).ravel()
                pt = np.repeat(pt, fan)
        size = np.diff(bounds)
        width = int(size.max())
        t = bounds[node][:, None] + np.arange(width)
        keep = (np.arange(width) < size[node][:, None]).ravel()
        t, pt = self.perm[t.ravel()[keep]], np.repeat(pt, width)[keep]
        om = solid_angle(tri, t, x[pt])
        om[t == exclude[pt]] = 0.0
        return acc + np.bincount(pt, weights=om, minlength=k)


_CANDIDATES = 1 << 21  # triangle-line pairs per chunk of the crossing scan


def crossings(points, faces, shape):
    """Where the lattice's x-lines cross triangles: (line, x, orientation) per crossing.

    ``points`` (n, 3): vertices in index units (x, y, z) of a grid of ``shape`` (nz, ny, nx);
    ``faces`` (m, 3) index them (a vertex shared, not a corner each: a million faces' corners
    would be 72 MB, and most faces of a fine mesh lie between lines, so only their y and z
    are read). ``line`` is z * ny + y. The point-in-triangle test works on
    the lines' (y, z) with edge functions evaluated from each edge's lexicographically
    first end, so the two triangles of an edge see exactly opposite values, and a value of
    exactly 0 counts as the edge's positive side: the line moved an infinitesimal step in a
    direction off every edge (mostly +z, a little -y). So a line through an edge or a
    vertex crosses a closed surface as often as a line beside it, and a triangle whose
    projection is a segment is crossed by none. ``orientation`` (+-1) is the winding
    number's step across the crossing, going +x."""
    points = np.asarray(points, dtype=np.float64)
    faces = np.asarray(faces)
    nz, ny = int(shape[0]), int(shape[1])

    def bounds(column, top):
        c = np.ascontiguousarray(points[:, column])
        at = [np.take(c, faces[:, i]) for i in range(3)]
        lo = np.maximum(np.ceil(np.minimum(np.minimum(at[0], at[1]), at[2])), 0).astype(np.int64)
        hi = np.minimum(np.floor(np.maximum(np.maximum(at[0], at[1]), at[2])), top - 1).astype(np.int64)
        return lo, hi
    y0, y1 = bounds(1, ny)
    z0, z1 = bounds(2, nz)
    wy, wz = np.maximum(y1 - y0 + 1, 0), np.maximum(z1 - z0 + 1, 0)
    count = wy * wz
    hit = np.flatnonzero(count)  # most triangles of a fine mesh lie between lines
    count, y0, z0, wy = count[hit], y0[hit], z0[hit], wy[hit]
    lines, xs, signs = [], [], []
    ends = np.cumsum(count)
    start = 0
    while start < hit.size:  # chunks of whole triangles, about _CANDIDATES pairs each
        stop = max(int(np.searchsorted(ends, (ends[start - 1] if start else 0) + _CANDIDATES, "right")), start + 1)
        k = np.repeat(np.arange(start, stop), count[start:stop])
        local = np.arange(k.size) - np.repeat(np.cumsum(count[start:stop]) - count[start:stop], count[start:stop])
        y = (y0[k] + local % wy[k]).astype(np.float64)
        z = (z0[k] + local // wy[k]).astype(np.float64)
        c = np.take(points, faces[hit[k]], axis=0)
        side, weight = [], []
        for i in range(3):
            P, Q = c[:, i, 1:], c[:, (i + 1) % 3, 1:]
            swap = (P[:, 0] > Q[:, 0]) | ((P[:, 0] == Q[:, 0]) & (P[:, 1] > Q[:, 1]))
            A, B = np.where(swap[:, None], Q, P), np.where(swap[:, None], P, Q)
            E = (B[:, 0] - A[:, 0]) * (z - A[:, 1]) - (B[:, 1] - A[:, 1]) * (y - A[:, 0])
            flip = np.where(swap, -1.0, 1.0)
            side.append(np.where(E == 0, flip, np.sign(E) * flip))
            weight.append(flip * E)  # the oriented edge function: the opposite corner's barycentric weight
        inside = (side[0] == side[1]) & (side[1] == side[2])
        total = weight[0] + weight[1] + weight[2]
        inside &= total != 0
        X = c[:, :, 0]
        xs.append((X[:, 2] * weight[0] + X[:, 0] * weight[1] + X[:, 1] * weight[2])[inside] / total[inside])
        lines.append((z[inside] * ny + y[inside]).astype(np.int64))
        signs.append(-side[0][inside])
        start = stop
    if not xs:
        return np.zeros(0, np.int64), np.zeros(0), np.zeros(0)
    return np.concatenate(lines), np.concatenate(xs), np.concatenate(signs)


def lattice_winding_grid(points, faces, shape):
    """Winding numbers of a closed surface (each directed edge matched by its reverse) at
    every lattice point of ``shape`` (nz, ny, nx), exactly, as an int32 array, by counting
    crossings. ``points`` (n, 3): vertices in index units (x, y, z); ``faces`` (m, 3) index them.

    Off a closed surface the winding number is whole, and along an x-line it steps by the
    orientation of each triangle crossed (``crossings``), so at a point it is the sum of the
    orientations left of it (a line's crossings sum to 0): each crossing is entered at the
    first point right of it and summed along x. A point exactly on the surface may go
    either way."""
    nz, ny, nx = (int(s) for s in shape)
    line, xc, sign = crossings(points, faces, shape)
    acc = np.zeros(nz * ny * (nx + 1), dtype=np.int32)
    first = np.clip(np.floor(xc).astype(np.int64) + 1, 0, nx)  # x > xc strictly, as the points' rule
    np.add.at(acc, line * (nx + 1) + first, sign.astype(np.int32))
    acc = acc.reshape(nz, ny, nx + 1)
    return np.cumsum(acc[..., :nx], axis=2, dtype=np.int32)
