"""Distance fields from triangle meshes: exact in a band, robustly signed, open meshes too.

The paper voxelises meshes and runs a distance transform (Sect. 3.1); we measure the
distance to the triangles themselves, only where the hypertexture can reach:

* **Band.** Every voxel within ``band`` of the surface gets its exact Euclidean distance
  to the nearest triangle (point-triangle distance over all Voronoi regions: face, edges,
  vertices; a zero-area triangle falls back to its edges, a repeated vertex to a point).
  Each triangle visits only the voxels of its own neighbourhood (a ball of radius
  band + circumradius for small triangles, a slab along the plane for large ones), and a
  voxel keeps the nearest candidate; work grows with the band's volume, not grid x faces.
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
        verts = np.stack([a, b, c], axis=1)
        self.verts = verts
        self.radius = np.sqrt(np.einsum("ijk,ijk->ij", verts - self.centroid[:, None], verts - self.centroid[:, None]).max(axis=1))

    def __len__(self):
        return self.a.shape[0]


def _closest(tri, idx, p):
    """Exact squared distance, closest point and region from points p (k, 3) to triangles idx.

    Region codes: 0 face, 1..3 edge i-1 (vertex i-1 to i), 4..6 vertex i-4.
    """
    verts = tri.verts[idx]
    best_d = np.full(len(idx), np.inf)
    best_q = np.zeros_like(p)
    region = np.zeros(len(idx), dtype=np.int8)
    for i in range(3):
        s = verts[:, i]
        e = tri.e[idx, i]
        t = np.clip(np.einsum("ij,ij->i", p - s, e) * tri.inv_ee[idx, i], 0.0, 1.0)
        q = s + t[:, None] * e
        d = np.einsum("ij,ij->i", p - q, p - q)
        take = d < best_d
        best_d = np.where(take, d, best_d)
        best_q[take] = q[take]
        reg = np.where(t <= 0, 4 + i, np.where(t >= 1, 4 + (i + 1) % 3, 1 + i))
        region = np.where(take, reg, region)
    ap = p - tri.a[idx]
    inside = ~tri.flat[idx]
    for i in range(3):
        inside &= np.einsum("ij,ij->i", p - verts[:, i], tri.m[idx, i]) >= 0
    h = np.einsum("ij,ij->i", ap, tri.n[idx])
    face_d = h * h * tri.inv_nn[idx]
    use = inside & (face_d <= best_d)
    best_d = np.where(use, face_d, best_d)
    best_q[use] = p[use] - (h * tri.inv_nn[idx])[use, None] * tri.n[idx][use]
    region = np.where(use, 0, region)
    return best_d, best_q, region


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


def _ball_d2(tri, t, centre, off):
    """Squared distances from points centre[i] + off[k] to triangle t[i]: (T, K).

    Every quantity the point-triangle distance needs is a linear form in the offset
    (plus |off|^2), so ten of them come out of one matrix product.
    """
    s = tri.verts[t]  # (T, 3, 3): edge start vertices
    cs = centre[:, None, :] - s  # (T, 3, 3)
    m, e = tri.m[t], tri.e[t]
    U = np.concatenate([m, e, 2.0 * cs, tri.n[t][:, None, :]], axis=1)  # (T, 10, 3)
    C = np.concatenate([np.einsum("tij,tij->ti", m, cs), np.einsum("tij,tij->ti", e, cs),
                        np.einsum("tij,tij->ti", cs, cs), np.einsum("tj,tj->t", tri.n[t], cs[:, 0])[:, None]],
                       axis=1)  # (T, 10)
    L = (U.reshape(-1, 3) @ off.T).reshape(U.shape[0], 10, -1)  # one GEMM: (T, 10, K)
    L += C[:, :, None]
    L[:, 6:9] += np.einsum("kj,kj->k", off, off)[None, None, :]
    inside = (L[:, 0] >= 0) & (L[:, 1] >= 0) & (L[:, 2] >= 0)
    inside &= ~tri.flat[t][:, None]
    best = None
    for i in range(3):
        dot = L[:, 3 + i]
        u = np.clip(dot * tri.inv_ee[t, i][:, None], 0.0, 1.0)
        d = L[:, 6 + i] - u * (2.0 * dot - u * tri.ee[t, i][:, None])
        best = d if best is None else np.minimum(best, d)
    h = L[:, 9]
    face = h * h * tri.inv_nn[t][:, None]
    np.minimum(best, face, out=face)
    return np.maximum(np.where(inside, face, best), 0.0)


class _Scatter:
    """Keeps, per voxel, the nearest candidate triangle: (float32 d2 bits << 32) | triangle."""

    def __init__(self, size):
        self.key = np.full(size, np.iinfo(np.uint64).max, dtype=np.uint64)

    def add(self, flat, d2, tri_ids):
        bits = d2.astype(np.float32).view(np.uint32).astype(np.uint64)
        np.minimum.at(self.key, flat, (bits << np.uint64(32)) | tri_ids.astype(np.uint64))

    def nearest(self):
        hit = self.key != np.iinfo(np.uint64).max
        return hit, (self.key & np.uint64(0xFFFFFFFF)).astype(np.int64)


def _ball_offsets(r):
    """Integer offsets (K, 3) within radius r (voxels), as (z, y, x)."""
    k = int(np.ceil(r))
    g = np.arange(-k, k + 1)
    z, y, x = np.meshgrid(g, g, g, indexing="ij")
    keep = z * z + y * y + x * x <= r * r
    return np.stack([z[keep], y[keep], x[keep]], axis=1)


def _visit_small(tri, ids, grid, band, scatter, chunk_pairs=100_000):
    """Triangles whose circumradius is at most ``band``: a ball of voxels around each.

    The ball (radius band + circumradius + half a voxel diagonal, around the voxel
    nearest the centroid) holds every voxel within band of the triangle.
    """
    h = grid.spacing[0]
    shape = np.array(grid.shape)
    strides = np.array([shape[1] * shape[2], shape[2], 1])
    lock = threading.Lock()
    radius_bins = np.ceil(tri.radius[ids] / h * 2) / 2  # half-voxel buckets
    for rb in np.unique(radius_bins):
        sel = ids[radius_bins == rb]
        off = _ball_offsets((band / h) + rb + np.sqrt(3) / 2)
        k = int(np.abs(off).max())
        off_flat = off @ strides
        off_xyz = (off[:, ::-1] * h)[None]  # (1, K, 3) world offsets
        step = max(1, chunk_pairs // off.shape[0])

        def one(i0):  # runs to completion inside this loop iteration
            t = sel[i0:i0 + step]
            centre = np.rint(grid.world_to_index(tri.centroid[t])).astype(np.int64)  # (T, 3) zyx
            d2 = _ball_d2(tri, t, grid.index_to_world(centre), off_xyz[0])
            ok = d2 <= band * band
            edge = np.any((centre - k < 0) | (centre + k >= shape), axis=1)
            if edge.any():  # balls that cross the grid's border
                vox = centre[edge][:, None, :] + off[None]
                ok[edge] &= np.all((vox >= 0) & (vox < shape), axis=2)
            flat = (centre @ strides)[:, None] + off_flat[None, :]
            with lock:  # np.minimum.at is not safe against concurrent writers
                scatter.add(flat[ok], d2[ok], np.broadcast_to(t[:, None], ok.shape)[ok])

        map_chunks(one, range(0, sel.size, step))


def _visit_large(tri, ids, grid, band, scatter):
    """Large triangles: the slab of voxels within band of the plane, over their bbox."""
    h = grid.spacing[0]
    shape = np.array(grid.shape)
    lock = threading.Lock()

    def one(t):
        lo = np.floor(grid.world_to_index(tri.verts[t].min(axis=0) - band)).astype(np.int64)
        hi = np.ceil(grid.world_to_index(tri.verts[t].max(axis=0) + band)).astype(np.int64)
        lo, hi = np.maximum(lo, 0), np.minimum(hi, shape - 1)
        nz = tri.n[t][::-1] / np.sqrt(max(np.dot(tri.n[t], tri.n[t]), 1e-300))  # zyx unit normal
        ax = int(np.argmax(np.abs(nz)))  # the axis the plane is most across
        others = [i for i in range(3) if i != ax]
        u = np.arange(lo[others[0]], hi[others[0]] + 1)
        v = np.arange(lo[others[1]], hi[others[1]] + 1)
        half = band / (h * abs(nz[ax])) + 1.0
        L = int(np.ceil(2 * half)) + 1
        U, V = np.meshgrid(u, v, indexing="ij")
        # Plane height along ax at each column, in index units.
        c_idx = grid.world_to_index(tri.a[t])
        wc = c_idx[ax] - (nz[others[0]] * (U - c_idx[others[0]]) + nz[others[1]] * (V - c_idx[others[1]])) / nz[ax]
        start = np.floor(wc - half).astype(np.int64)
        W = start[..., None] + np.arange(L)
        vox = np.empty(W.shape + (3,), dtype=np.int64)
        vox[..., ax] = W
        vox[..., others[0]] = U[..., None]
        vox[..., others[1]] = V[..., None]
        vox = vox.reshape(1, -1, 3)
        ok = np.all((vox >= lo) & (vox <= hi), axis=2)
        w = grid.index_to_world(vox)
        d2 = _pair_d2(tri, np.array([[t]]), w[..., 0], w[..., 1], w[..., 2])
        ok &= d2 <= band * band
        flat = np.ravel_multi_index(tuple(vox[ok].T), grid.shape)
        with lock:
            scatter.add(flat, d2[ok], np.full(int(ok.sum()), t))

    map_chunks(one, ids)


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
    (Barill et al., "Fast winding numbers for soups and clouds", SIGGRAPH 2018).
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
    # Clusters: cells of a coarse grid over the centroids, about 16 triangles each.
    cen = tri.centroid
    lo, hi = cen.min(axis=0), cen.max(axis=0)
    nb = max(1, int(np.ceil((m / 16) ** (1 / 3))))
    cell = np.minimum(((cen - lo) / np.maximum(hi - lo, 1e-300) * nb).astype(np.int64), nb - 1)
    cid = np.ravel_multi_index(tuple(cell.T), (nb, nb, nb))
    order = np.argsort(cid, kind="stable")
    cid_sorted = cid[order]
    starts = np.flatnonzero(np.r_[True, cid_sorted[1:] != cid_sorted[:-1]])
    groups = np.split(order, starts[1:])
    area_n = 0.5 * tri.n
    centres, moments, radii = [], [], []
    for g in groups:
        w = np.sqrt(np.einsum("ij,ij->i", area_n[g], area_n[g])) + 1e-300
        c = (cen[g] * w[:, None]).sum(axis=0) / w.sum()
        centres.append(c)
        moments.append(area_n[g].sum(axis=0))
        radii.append(np.max(np.linalg.norm(cen[g] - c, axis=1) + tri.radius[g]))
    centres, moments, radii = np.array(centres), np.array(moments), np.array(radii)
    step = max(1, 1_000_000 // len(groups))

    def clustered(i):
        xs = x[i:i + step]
        r = centres[None, :, :] - xs[:, None, :]
        dist = np.sqrt(np.einsum("ijk,ijk->ij", r, r))
        far = dist > 2 * radii[None, :]
        dip = np.einsum("ijk,jk->ij", r, moments) / np.where(far, dist ** 3, 1.0)
        acc = np.where(far, dip, 0.0).sum(axis=1)
        exs = ex[i:i + step]
        for j, g in enumerate(groups):
            near = np.flatnonzero(~far[:, j])
            if near.size:
                om = solid_angle(tri, g[None, :], xs[near, None, :])
                om[g[None, :] == exs[near, None]] = 0.0
                acc[near] += om.sum(axis=1)
        out[i:i + step] = acc

    map_chunks(clustered, range(0, x.shape[0], step))
    return out / (4 * np.pi)


_CLUSTER_ABOVE = 256  # faces; see _centroid_winding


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
    # field stays within a few hundredths of the exact sum (Suzanne: 0.012, the pawn: 0.024,
    # the same cut triangles), at a third of the cost.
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
    """Sign of the city-block-nearest seed voxel for every voxel (ties: outside)."""
    big = np.int64(1) << 40
    key = np.where(seeded, inside_seed.astype(np.int64), big)
    for axis in range(3):
        for reverse in (False, True):
            a = np.moveaxis(key, axis, 0)
            n = a.shape[0]
            ramp = (2 * np.arange(n, dtype=np.int64)).reshape((n,) + (1,) * (a.ndim - 1))
            if reverse:
                ramp = ramp[::-1]
            b = a - ramp
            b = np.flip(b, 0) if reverse else b
            np.minimum.accumulate(b, axis=0, out=b)
            b = np.flip(b, 0) if reverse else b
            np.copyto(a, np.minimum(a, b + ramp))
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
    ids = np.arange(len(tri))
    small = tri.radius <= band
    _visit_small(tri, ids[small], grid, band, scatter)
    _visit_large(tri, ids[~small], grid, band, scatter)
    hit, near_tri = scatter.nearest()
    flat = np.flatnonzero(hit)
    t = near_tri[flat]
    p = grid.index_to_world(np.stack(np.unravel_index(flat, shp), axis=1).astype(np.float64))
    d2, q, region = _closest(tri, t, p)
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
        side = np.sign(np.einsum("ij,ij->i", p - q, N))
        wc, cut = _centroid_winding(tri)
        w = wc[t] - 0.5 * side
        # Nearest triangle crossed by another part: ask the voxel itself, in a thin layer
        # (two voxels); the rest of such voxels take the sign propagated from neighbours.
        odd = cut[t]
        ask = odd & (dist <= 2.0 * grid.spacing[0])
        if ask.any():
            w[ask] = winding_number(tri, p[ask])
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
