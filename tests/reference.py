"""Plain voxel-by-voxel raster scans: the sequential definitions the vectorised code must match.

Slow on purpose (a Python loop per voxel and candidate); used on small volumes only.
The distance of a candidate is computed with the same float32 formula as core, so the
comparison is about propagation order and ties, bit for bit.
"""
import numpy as np

INF = np.float32(np.inf)


def dist(site, p, w2):
    t = [np.float32(site[i] - p[i]) for i in range(3)]
    t = [np.float32(np.float32(t[i] * t[i]) * w2[i]) for i in range(3)]
    return np.float32(np.float32(t[0] + t[1]) + t[2])


class Field:
    def __init__(self, surface, spacing):
        self.shape = surface.shape
        self.w2 = (np.asarray(spacing, dtype=np.float64) ** 2).astype(np.float32)
        self.site = {}
        self.d = np.full(surface.shape, INF, dtype=np.float32)
        for p in zip(*np.nonzero(surface)):
            self.site[p] = p
            self.d[p] = 0

    def copy(self):
        f = Field.__new__(Field)
        f.shape, f.w2 = self.shape, self.w2
        f.site, f.d = dict(self.site), self.d.copy()
        return f

    def relax(self, p, offsets, src=None):
        """Try each neighbour p + o of ``offsets`` in order; strict < keeps the earlier one."""
        src = src or self
        for o in offsets:
            q = (p[0] + o[0], p[1] + o[1], p[2] + o[2])
            if not all(0 <= q[i] < self.shape[i] for i in range(3)):
                continue
            if src.d[q] == INF:
                continue
            s = src.site[q]
            d = dist(s, p, self.w2)
            if d < self.d[p]:
                self.d[p] = d
                self.site[p] = s


AX = {"-x": (0, 0, -1), "+x": (0, 0, 1), "-y": (0, -1, 0), "+y": (0, 1, 0),
      "-z": (-1, 0, 0), "+z": (1, 0, 0)}


def _rng(n, up):
    return range(n) if up else range(n - 1, -1, -1)


def corner_sweep(f, z, yup, xup, names):
    nz, ny, nx = f.shape
    offs = [AX[n] for n in names]
    for y in _rng(ny, yup):
        for x in _rng(nx, xup):
            f.relax((z, y, x), offs)


def vcvdt(surface, spacing, eight=False):
    f = Field(surface, spacing)
    nz = surface.shape[0]
    if eight:
        fwd = [(True, True, ["-x", "-y", "-z"]), (True, False, ["+x", "-y"]),
               (False, False, ["+x", "+y"]), (False, True, ["-x", "+y"])]
        bwd = [(False, False, ["+x", "+y", "+z"]), (False, True, ["-x", "+y"]),
               (True, True, ["-x", "-y"]), (True, False, ["+x", "-y"])]
    else:
        fwd = [(True, True, ["-x", "-y", "-z"]), (False, False, ["+x", "+y"])]
        bwd = [(False, False, ["+x", "+y", "+z"]), (True, True, ["-x", "-y"])]
    for z in range(nz):
        for yup, xup, names in fwd:
            corner_sweep(f, z, yup, xup, names)
    for z in range(nz - 1, -1, -1):
        for yup, xup, names in bwd:
            corner_sweep(f, z, yup, xup, names)
    return f


def evdt(surface, spacing):
    start = Field(surface, spacing)
    nz, ny, nx = surface.shape

    def half(zup):
        f = start.copy()
        zs, ys = ("-z", "-y") if zup else ("+z", "+y")
        xa, xb = ("-x", "+x") if zup else ("+x", "-x")
        col = "+y" if zup else "-y"
        for z in _rng(nz, zup):
            for y in _rng(ny, zup):
                for x in _rng(nx, zup):
                    f.relax((z, y, x), [AX[zs], AX[ys], AX[xa]])
                for x in _rng(nx, not zup):
                    f.relax((z, y, x), [AX[xb]])
            for y in _rng(ny, not zup):
                for x in range(nx):
                    f.relax((z, y, x), [AX[col]])
        return f

    a, b = half(True), half(False)
    for p in zip(*np.nonzero(b.d < a.d)):
        a.d[p] = b.d[p]
        a.site[p] = b.site[p]
    return a


def as_arrays(f):
    sites = np.full(f.shape + (3,), -1, dtype=np.int16)
    for p, s in f.site.items():
        sites[p] = s
    return sites, f.d


def chamfer_scan(surface, spacing, complete=True):
    """The paper's two raster passes of eq. 11, one voxel at a time (float64)."""
    d = np.where(surface, 0.0, np.inf)
    nz, ny, nx = d.shape
    offs = []
    for o in np.ndindex(3, 3, 3):
        o = tuple(int(c) - 1 for c in o)
        if o == (0, 0, 0) or (not complete and sum(map(abs, o)) != 1):
            continue
        offs.append((o, float(np.sqrt(sum((s * c) ** 2 for s, c in zip(spacing, o))))))
    fwd = [(o, w) for o, w in offs if o < (0, 0, 0)]
    bwd = [(o, w) for o, w in offs if o > (0, 0, 0)]
    for offsets, order in ((fwd, np.ndindex(nz, ny, nx)), (bwd, reversed(list(np.ndindex(nz, ny, nx))))):
        for p in order:
            best = d[p]
            for o, w in offsets:
                q = (p[0] + o[0], p[1] + o[1], p[2] + o[2])
                if all(0 <= q[i] < d.shape[i] for i in range(3)):
                    best = min(best, d[q] + w)
            d[p] = best
    return d


def point_triangle_d2(p, a, b, c):
    """Squared distance from points p to triangles (a, b, c), row by row (all (k, 3)).

    Written independently of core: Ericson's closest-point test ("Real-Time Collision
    Detection", 5.1.5), deciding the Voronoi region from barycentric dot products. A
    degenerate triangle (zero area) is measured as the nearest of its three edges.
    """
    p, a, b, c = (np.asarray(x, dtype=np.float64) for x in (p, a, b, c))
    dot = lambda u, v: np.einsum("ij,ij->i", u, v)
    ab, ac, ap = b - a, c - a, p - a
    bp, cp = p - b, p - c
    d1, d2, d3, d4 = dot(ab, ap), dot(ac, ap), dot(ab, bp), dot(ac, bp)
    d5, d6 = dot(ab, cp), dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v_f, w_f = vb / denom, vc / denom
        face = a + v_f[:, None] * ab + w_f[:, None] * ac
    q = face
    conds = [  # (where, closest point), the first that holds wins, as in Ericson's order
        ((d1 <= 0) & (d2 <= 0), a),
        ((d3 >= 0) & (d4 <= d3), b),
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + (d1 / np.where(d1 - d3 != 0, d1 - d3, 1))[:, None] * ab),
        ((d6 >= 0) & (d5 <= d6), c),
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + (d2 / np.where(d2 - d6 != 0, d2 - d6, 1))[:, None] * ac),
        ((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0),
         b + ((d4 - d3) / np.where((d4 - d3) + (d5 - d6) != 0, (d4 - d3) + (d5 - d6), 1))[:, None] * (c - b)),
    ]
    taken = np.zeros(len(p), dtype=bool)
    out = np.empty_like(p)
    for cond, point in conds:
        use = cond & ~taken
        out[use] = np.broadcast_to(point, p.shape)[use]
        taken |= use
    out[~taken] = q[~taken]
    d = np.sum((p - out) ** 2, axis=1)
    flat = np.linalg.norm(np.cross(ab, ac), axis=1) <= 1e-12 * np.maximum(dot(ab, ab), dot(ac, ac))
    if flat.any():
        seg = lambda s, e: _segment_d2(p[flat], s[flat], e[flat])
        d[flat] = np.minimum(np.minimum(seg(a, b), seg(b, c)), seg(c, a))
    return d


def _segment_d2(p, s, e):
    d = e - s
    dd = np.einsum("ij,ij->i", d, d)
    t = np.clip(np.einsum("ij,ij->i", p - s, d) / np.where(dd > 0, dd, 1), 0, 1)
    return np.sum((p - s - t[:, None] * d) ** 2, axis=1)


def mesh_distance(v, f, points, chunk=20000):
    """Unsigned distance from each point to the nearest triangle, over every triangle."""
    v, f, points = np.asarray(v, np.float64), np.asarray(f), np.asarray(points, np.float64)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    out = np.empty(len(points))
    per = max(1, chunk // len(f))
    for i in range(0, len(points), per):
        p = points[i:i + per]
        k = len(p)
        d = point_triangle_d2(np.repeat(p, len(f), 0), np.tile(a, (k, 1)), np.tile(b, (k, 1)), np.tile(c, (k, 1)))
        out[i:i + k] = np.sqrt(d.reshape(k, len(f)).min(axis=1))
    return out
