"""Distance fields from triangle meshes: exact in a band, robustly signed, open meshes too.

The paper voxelises meshes and runs a distance transform (Sect. 3.1); we measure the
distance to the triangles themselves, only where the hypertexture can reach:

* **Band.** Every voxel within ``band`` of the surface gets its exact Euclidean distance
  to the nearest triangle (point-triangle distance over all Voronoi regions: face, edges,
  vertices; a zero-area triangle falls back to its edges, a repeated vertex to a point).
  The candidates for a voxel are the triangles whose face, edge or vertex Voronoi region
  holds it (``core.voronoi``: prisms, wedges and cones scan-converted along lattice
  lines), so a voxel is visited about once per feature near it and the work grows with
  the band's volume, not with that volume times the triangles around each voxel.
* **Sign.** Inside is where the generalized winding number w (Jacobson et al., "Robust
  inside-outside segmentation using generalized winding numbers", SIGGRAPH 2013) has
  |w| > 1/2. Next to the surface w jumps by one across it, so for a band voxel p with
  nearest point q on triangle t we take w(p) = w_t - side/2, where w_t is the winding
  number at t's centroid from all other triangles and side = sign((p - q) . N), N the
  angle-weighted pseudonormal of q's face, edge or vertex (Baerentzen & Aanaes 2005).
  For a closed mesh w_t = 1/2 and this is the pseudonormal sign; for open meshes it is
  the winding number's answer. Where the nearest triangle is cut by another part (self-
  intersections, overlapping objects: its vertices and centroid disagree), w is
  evaluated at the voxel itself. Since |w| is used, a mesh whose faces all point inwards
  gives the same field.
* **Beyond the band** a voxel takes the sign of its nearest band voxel (city-block
  propagation, exact in integers) and the magnitude ``band``, which is a lower bound of
  its true distance (safe for sphere tracing).
"""
from __future__ import annotations

import threading

import numpy as np

from . import voronoi
from .grid import Grid
from .parallel import map_chunks

_FAR = np.float32(np.inf)


# ----------------------------------------------------------------------------- input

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


# ----------------------------------------------------------------- triangle geometry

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


# ------------------------------------------------------------------- banded distance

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


class _Scatter:
    """Keeps, per voxel, the nearest candidate triangle: (float32 d2 bits << 32) | triangle."""

    def __init__(self, size):
        self.key = np.full(size, np.iinfo(np.uint64).max, dtype=np.uint64)
        self.lock = threading.Lock()  # np.minimum.at is not safe against concurrent writers

    def add(self, flat, d2, tri_ids):
        bits = d2.astype(np.float32).view(np.uint32).astype(np.uint64)
        keys = (bits << np.uint64(32)) | tri_ids.astype(np.uint64)
        with self.lock:
            np.minimum.at(self.key, flat, keys)

    def nearest(self):
        hit = self.key != np.iinfo(np.uint64).max
        return hit, (self.key & np.uint64(0xFFFFFFFF)).astype(np.int64)


def _visit(tri, f, grid, band, scatter):
    """Every voxel within ``band`` of the mesh, with candidate triangles, into ``scatter``.

    The candidates are the triangles whose face, edge or vertex region holds the voxel
    (``core.voronoi``): one of them is the nearest.
    """
    h = grid.spacing[0]
    origin = grid.origin[::-1]
    P = (tri.verts - origin) / h  # index units, (x, y, z)
    R = band / h
    groups = [voronoi.face_regions(tri, P, R), voronoi.edge_regions(tri, f, P, R),
              *voronoi.vertex_regions(tri, f, P, R)]
    nx = np.array([grid.shape[1] * grid.shape[2], grid.shape[2], 1])[::-1]  # x, y, z strides

    def run(job, reg):
        rows, xyz = job()
        t = reg.tri[rows]
        w = origin + h * xyz
        d2 = _pair_d2(tri, t, w[:, 0], w[:, 1], w[:, 2])
        ok = d2 <= band * band
        scatter.add(xyz[ok] @ nx, d2[ok], t[ok])

    jobs = [(job, reg) for reg in groups for job in voronoi.scan(reg, grid.shape[::-1])]
    map_chunks(lambda jr: run(*jr), jobs)


# ----------------------------------------------------------------------- sign

def _unit(v):
    n = np.sqrt(np.einsum("...j,...j->...", v, v))
    return v / np.where(n > 0, n, 1.0)[..., None]


def _pseudonormals(v, f, tri):
    """Angle-weighted vertex normals, edge normals (sum of adjacent faces), face normals."""
    fn = _unit(tri.n)
    vn = np.zeros_like(v)
    for i in range(3):
        e1 = tri.verts[:, (i + 1) % 3] - tri.verts[:, i]
        e2 = tri.verts[:, (i + 2) % 3] - tri.verts[:, i]
        cosang = np.einsum("ij,ij->i", _unit(e1), _unit(e2))
        ang = np.arccos(np.clip(cosang, -1.0, 1.0))
        np.add.at(vn, f[:, i], ang[:, None] * fn)
    edges = np.stack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=1)  # (m, 3, 2)
    key = np.sort(edges, axis=2).reshape(-1, 2)
    _, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    en = np.zeros((inv.max() + 1, 3))
    np.add.at(en, inv, np.repeat(fn, 3, axis=0))
    edge_n = en[inv].reshape(-1, 3, 3)
    return fn, edge_n, vn[f]  # (m, 3), (m, 3 edges, 3), (m, 3 vertices, 3)


def solid_angle(tri, idx, x):
    """Signed solid angle of triangles ``idx`` seen from points x (broadcast), van Oosterom-Strackee.

    Written out per component: about three times faster than cross/einsum on (k, m, 3).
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
        step = max(1, 2_000_000 // m)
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


_CLUSTER_ABOVE = 256  # faces: above, the sign's winding numbers use the tree (see _centroid_winding)


def _centroid_winding(tri):
    """Winding number at each triangle's centroid (from all the other triangles), and
    whether the triangle is cut by another part of the mesh: points inside it near its
    corners see a winding number other than its centroid's (self-intersections,
    overlapping objects). Interior points, not vertices: at a vertex even a closed mesh
    gives the corner's solid-angle fraction, not 1/2."""
    m = len(tri)
    own = np.arange(m)
    # Clustered (fast) winding numbers even for small meshes: these values only meet
    # thresholds (|w| > 1/2 for the side, a change of 1/4 for a cut), and the dipole far
    # field stays within 0.06 of the exact sum (teapot 0.052, Spot 0.053, Suzanne 0.028,
    # the pawn 0.058), flagging the same cut triangles on all of them (84 on the teapot).
    wc = winding_number(tri, tri.centroid, exclude=own, exact_below=_CLUSTER_ABOVE)
    if np.all(np.abs(np.abs(wc) - 0.5) < 0.1):
        # Every centroid sits on a clean, closed surface (w = +-1/2): no part overlaps
        # another by more than a triangle, so skip the per-corner test.
        return wc, np.zeros(m, dtype=bool)
    corners = 0.7 * tri.verts + 0.15 * (tri.verts.sum(axis=1, keepdims=True) - tri.verts)
    wk = winding_number(tri, corners.reshape(-1, 3), exclude=np.repeat(own, 3),
                        exact_below=_CLUSTER_ABOVE).reshape(m, 3)
    cut = np.abs(wk - wc[:, None]).max(axis=1) > 0.25
    return wc, cut


def _propagate_sign(inside_seed, seeded):
    """Sign of the city-block-nearest seed voxel for every voxel (ties: outside).

    Keys are 2 x distance + inside bit, swept forward and back along each axis; int32
    (half the memory traffic) unless the grid is long enough for its distances to need more.
    """
    kind = np.int32 if 2 * sum(inside_seed.shape) < 1 << 29 else np.int64
    big = kind(1 << 30) if kind is np.int32 else kind(1 << 62)
    key = np.where(seeded, inside_seed.astype(kind), big)

    def sweep(a, reverse):  # a: (n, ...) lines along axis 0
        n = a.shape[0]
        ramp = (2 * np.arange(n, dtype=kind)).reshape((n,) + (1,) * (a.ndim - 1))
        if reverse:
            ramp = ramp[::-1]
        b = a - ramp
        b = np.flip(b, 0) if reverse else b
        np.minimum.accumulate(b, axis=0, out=b)
        b = np.flip(b, 0) if reverse else b
        b += ramp
        np.minimum(a, b, out=a)

    for axis in range(3):
        a = np.moveaxis(key, axis, 0)
        halves = np.array_split(np.arange(a.shape[1]), 2)  # independent lines, two threads
        for reverse in (False, True):
            map_chunks(lambda h: sweep(a[:, h[0]:h[-1] + 1], reverse), [h for h in halves if h.size])
    return (key & 1).astype(bool) & (key < big)


# ------------------------------------------------------------------------ public

def mesh_grid(vertices, voxel_size, band, bounds=None, shape=None):
    """The grid a mesh field lives on: the mesh's bounds padded by ``band``, or as given.

    ``bounds`` = (lo_xyz, hi_xyz) world box; ``shape`` = (nz, ny, nx) to force a size.
    """
    h = float(voxel_size)
    if not np.isfinite(h) or h <= 0:
        raise ValueError(f"voxel_size must be a positive finite length, got {voxel_size}")
    if bounds is None:
        v = np.asarray(vertices, dtype=np.float64)
        lo, hi = v.min(axis=0) - band, v.max(axis=0) + band
    else:
        lo, hi = (np.asarray(b, dtype=np.float64) for b in bounds)
        if lo.shape != (3,) or hi.shape != (3,) or np.any(hi < lo):
            raise ValueError(f"bounds must be two (x, y, z) corners with lo <= hi, got {bounds}")
    if shape is None:
        n_xyz = np.floor((hi - lo) / h + 1e-9).astype(np.int64) + 1
        shape = tuple(int(s) for s in n_xyz[::-1])
    shape = tuple(int(s) for s in shape)
    return Grid(np.zeros((1, 1, 1), np.float32), (h, h, h), lo[::-1]), shape


def mesh_distance_field(vertices, faces, voxel_size, band, signed=True, bounds=None, shape=None,
                        max_bytes=4 << 30, far="band"):
    """Signed distance field of a triangle mesh (or several, concatenated), exact in a band.

    Parameters
    ----------
    vertices : (n, 3) float, world (x, y, z); faces : (m, 3) int, or polygons (see
        ``triangulate``). For several objects concatenate them (union): the winding
        numbers add up, so overlaps stay inside.
    voxel_size : float, the grid's spacing on every axis.
    band : float, world distance within which values are exact. The grid covers the mesh's
        bounds padded by ``band`` unless ``bounds``/``shape`` are given; pass r_outer plus
        the texture's largest displacement so nothing the effect can reach is cut off.
    signed : negative inside (winding-number sign, see the module notes); False gives the
        unsigned distance, for open sheets where inside has no meaning.
    max_bytes : refuse grids whose working memory (about 16 bytes per voxel) would exceed it.
    far : what voxels beyond the band hold: "band" (+-band) or "edt", the tighter lower
        bound band + e - |h|, e the Euclidean distance to the nearest voxel within the band
        and |h| the cell diagonal (one exact transform over the grid). Proof: the nearest
        point z of {d <= band} to x is at d(x) - band, and a band voxel lies within |h| of
        z (the voxel nearest the point |h|/2 further in), so e <= d(x) - band + |h|.
        A renderer needs exact values only where the soft region is and a lower bound
        elsewhere (for sphere tracing), so a narrow band with "edt" serves it at a fraction
        of the cost of a band as wide as the grid.

    Returns
    -------
    Grid of float32 world distances: exact where |d| <= band; elsewhere a lower bound of
    the magnitude (see ``far``) with the sign of the nearest band voxel.
    """
    if far not in ("band", "edt"):
        raise ValueError(f"far must be 'band' or 'edt', got {far!r}")
    v, f = check_mesh(vertices, faces)
    band = float(band)
    if not np.isfinite(band) or band <= 0:
        raise ValueError(f"band must be a positive finite distance, got {band}")
    grid0, shp = mesh_grid(v, voxel_size, band, bounds, shape)
    nvox = int(np.prod(shp, dtype=np.int64))
    need = nvox * 16
    if need > max_bytes:
        raise ValueError(
            f"a {shp[2]} x {shp[1]} x {shp[0]} grid ({nvox:,} voxels) needs about {need / 2**30:.1f} GiB, "
            f"over the limit of {max_bytes / 2**30:.1f} GiB: use a larger voxel_size (each doubling "
            f"needs 8x less) or a smaller band")
    grid = Grid(np.zeros(shp, np.float32), grid0.spacing, grid0.origin)
    tri = Triangles(v, f)
    scatter = _Scatter(nvox)
    _visit(tri, f, grid, band, scatter)
    hit, near_tri = scatter.nearest()
    flat = np.flatnonzero(hit)
    t = near_tri[flat]
    p = grid.index_to_world(np.stack(np.unravel_index(flat, shp), axis=1).astype(np.float64))
    d2, toward, region = _closest(tri, t, p)
    out = np.full(nvox, np.float32(band))
    dist = np.sqrt(d2)
    out[flat] = dist
    if far == "edt" and not hit.all():
        from .distance.exact import edt
        near = np.zeros(nvox, dtype=bool)
        near[flat[dist <= band]] = True
        e = edt(near.reshape(shp), grid.spacing).ravel()
        miss = ~hit
        out[miss] = np.maximum(np.float32(band), band + e[miss] - float(np.linalg.norm(grid.spacing)))
    if signed:
        fn, en, vn = _pseudonormals(v, f, tri)
        N = np.where((region == 0)[:, None], fn[t], 0.0)
        e = (region >= 1) & (region <= 3)
        N[e] = en[t[e], region[e] - 1]
        c = region >= 4
        N[c] = vn[t[c], region[c] - 4]
        side = np.sign(np.einsum("ij,ij->i", toward, N))
        wc, cut = _centroid_winding(tri)
        w = wc[t] - 0.5 * side
        # Nearest triangle crossed by another part: ask the voxel itself, in a thin layer
        # (two voxels); the rest of such voxels take the sign propagated from neighbours.
        # Near an open rim (w_t more than 0.1 from any k + 1/2; nested closed parts give
        # 3/2 and are fine) the triangle's own solid angle seen from a voxel a few cells
        # out is well short of 1/2 and nothing closes the surface to make up for it, so
        # there every band voxel asks (teapot: 10 % of them), except those on the surface
        # itself (within 1e-3 cells), where w is undefined.
        odd = cut[t]
        rim = np.abs(wc % 1.0 - 0.5) > 0.1
        ask = (odd & (dist <= 2.0 * grid.spacing[0])) | (rim[t] & (dist > 1e-3 * grid.spacing[0]))
        if ask.any():
            w[ask] = winding_number(tri, p[ask], exact_below=_CLUSTER_ABOVE)
        inside_band = np.abs(w) > 0.5
        seed_in = np.zeros(nvox, dtype=bool)
        seed_in[flat] = inside_band
        seeded = np.zeros(nvox, dtype=bool)
        seeded[flat[~odd | ask]] = True
        inside = _propagate_sign(seed_in.reshape(shp), seeded.reshape(shp)).ravel()
        np.negative(out, out=out, where=inside)
    grid.values = out.reshape(shp)
    return grid


def voxelize(vertices, faces, voxel_size, padding, bounds=None, shape=None):
    """The paper's route, step 1: a solid voxelisation (inside = winding-number sign).

    Returns a Grid of booleans over the mesh's bounds padded by ``padding``; pass it to
    ``core.distance.distance_field`` to finish the paper's pipeline with any transform.
    """
    h = float(voxel_size)
    g = mesh_distance_field(vertices, faces, h, max(2.0 * h, 1e-300), signed=True,
                            bounds=bounds if bounds is not None else _padded_bounds(vertices, padding),
                            shape=shape)
    return Grid(g.values < 0, g.spacing, g.origin)


def _padded_bounds(vertices, padding):
    v = np.asarray(vertices, dtype=np.float64)
    return v.min(axis=0) - padding, v.max(axis=0) + padding


def combine(meshes):
    """Concatenate several (vertices, faces) meshes, already in world space, into one.

    Their field is the union: distances take the nearest triangle of any part, and the
    winding numbers add, so a voxel inside any part (or inside two overlapping parts) is
    inside.
    """
    vs, fs, base = [], [], 0
    for v, f in meshes:
        v, f = check_mesh(v, f)
        vs.append(v)
        fs.append(f + base)
        base += v.shape[0]
    if not vs:
        raise ValueError("combine needs at least one mesh")
    return np.concatenate(vs), np.concatenate(fs)
