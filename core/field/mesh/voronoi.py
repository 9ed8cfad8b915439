"""Which voxels each face, edge and vertex of a mesh can be nearest to.

The nearest point q of a mesh to a point p lies in some feature F (a face's interior, an
edge, a vertex). Every triangle t containing F then has its own closest point to p on F
too (q is in t and nothing in t is closer), so p lies in

    region(F) = {p : |p - F| <= band, and each triangle containing F has its closest
                 point to p on F},

an intersection of the half-spaces bounding those triangles' Voronoi regions (Ericson,
"Real-Time Collision Detection", 5.1.5):

* face: the prism over the triangle, |h| <= band (its three side planes and two caps);
* edge AB: the slab between the planes through A and B normal to AB, outside each
  adjacent triangle ((p - A) . m <= 0, m its in-plane inward normal), within a cylinder;
* vertex V: (p - V) . (W - V) <= 0 for every neighbour W, within a ball.

Dropping a constraint only enlarges a region, so this stays a cover of the band on any
mesh: a zero-area triangle adds no constraints, and an edge with more than two triangles
keeps two of them. On a smooth surface the regions tile the band with little overlap
(Mauch's characteristic/scan conversion), so the voxels listed grow with the band's
volume, not with that volume times the number of triangles around each voxel.

Each region is scan-converted along lattice lines of its longest axis: every line across
its bounding box is clipped against its half-spaces and its cylinder or ball, and the
voxels of the interval are listed with a triangle containing the feature and their
distance to the feature itself (the face's plane, the edge's line, the vertex). Inside
the region that is the distance to the triangle, and along a lattice line it is a
quadratic in the line's coordinate, so each voxel costs a few operations on coefficients
kept per line. The distance to that triangle bounds the mesh's distance from above and
equals it in the region of the nearest feature. Boundaries are widened by ``TOL`` voxels
so rounding cannot drop a voxel lying on a region's face; in that margin a plane's or a
line's distance can be less than the triangle's (past a prism's side, past an edge's
end), so voxels there are flagged for the triangle's own distance.
"""
from __future__ import annotations

import numpy as np

from ..parallel import map_chunks
from .columns import across, sort_order, unique_first
from .triangles import cross, unit

TOL = 1e-5  # voxels
MAX_CONE = 64  # constraints per vertex up to which its cone's box is computed exactly


def cone_extent(G, tol=1e-6):
    """Bounding box (lo, hi), each (n, 3), of {x : G[i, k] . x <= 0 for all k, |x| <= 1}.

    ``G`` (n, k, 3) holds unit constraint normals (zero rows are no constraint). The
    maximum of e . x over a convex cone cut by the unit ball is 0 or lies at e, at e
    projected onto one constraint plane, or on the line where two planes meet (the KKT
    cases), so those candidates, kept where feasible, give it exactly; ``tol`` accepts
    the slightly infeasible ones rounding makes, which can only widen the box. Rows are
    independent: slices of them go to the worker threads.
    """
    lo, hi = np.empty((len(G), 3)), np.empty((len(G), 3))

    def rows(start):
        sl = slice(start, start + _CONE_ROWS)
        lo[sl], hi[sl] = _cone_extent(G[sl], tol)

    map_chunks(rows, range(0, len(G), _CONE_ROWS))
    return lo, hi


_CONE_ROWS = 2048  # cones a slice: their (rows, candidates, constraints) temporaries stay in cache


def _feasible(dots, tol):
    """Which candidates meet every constraint: ``dots`` (n, c, k) <= tol along k, a
    constraint at a time (NumPy reduces a short last axis slowly)."""
    ok = dots[..., 0] <= tol
    for i in range(1, dots.shape[2]):
        ok &= dots[..., i] <= tol
    return ok


def _cone_extent(G, tol):
    n, k, _ = G.shape
    GT = G.transpose(0, 2, 1)
    j, l = np.triu_indices(k, 1)
    lines, ok = unit(cross(G[:, j], G[:, l]), 1e-8)
    lines = np.concatenate([lines, -lines], axis=1)
    ok = np.concatenate([ok, ok], axis=1) & _feasible(lines @ GT, tol)
    kept = np.where(ok[..., None], lines, 0.0)
    hi, lo = np.zeros((n, 3)), np.zeros((n, 3))
    for m in range(kept.shape[1]):  # candidate by candidate: NumPy reduces a short middle axis slowly
        np.maximum(hi, kept[:, m], out=hi)
        np.minimum(lo, kept[:, m], out=lo)
    for a in range(3):
        ga = G[:, :, a]
        hi[(ga <= tol).all(axis=1), a] = 1.0  # the axis itself is in the cone
        lo[(-ga <= tol).all(axis=1), a] = -1.0
        e = np.zeros(3)
        e[a] = 1.0
        proj, pok = unit(e - ga[..., None] * G, 1e-8)  # +-e projected onto each plane
        dots = proj @ GT
        up = pok & _feasible(dots, tol)
        down = pok & _feasible(-dots, tol)
        hi[:, a] = np.maximum(hi[:, a], np.where(up, proj[..., a], 0.0).max(axis=1, initial=0.0))
        lo[:, a] = np.minimum(lo[:, a], np.where(down, -proj[..., a], 0.0).min(axis=1, initial=0.0))
    return lo - 1e-6, hi + 1e-6


class Regions:
    """Regions of one kind: triangle per region, box, half-spaces, a round bound, a feature.

    In index units (x, y, z: voxel centres at integers). ``planes`` (n, K, 4) are unit
    normals a and offsets b of a . p <= b; ``centre``/``axis`` give a ball (axis 0) or an
    infinite cylinder (unit axis) of radius ``radius`` (one, or one a region), or None for
    no round bound. The feature is the plane ``normal`` . p = ``offset`` (faces), else the
    line or point of ``centre``/``axis``. Within ``TOL`` outside the first ``strict`` planes
    the feature can be nearer than the triangle (everywhere else in the region the two
    distances agree).
    """

    def __init__(self, tri, lo, hi, planes, centre=None, axis=None, radius=0.0,
                 normal=None, offset=None, strict=0, feature=True):
        self.tri, self.lo, self.hi, self.planes = tri, lo, hi, planes
        self.centre, self.axis, self.radius = centre, axis, radius
        self.normal, self.offset, self.strict = normal, offset, strict
        self.feature = feature  # False: only the voxels are wanted, not their distances

    def __len__(self):
        return self.tri.size


def face_regions(tri, P, R, keep=None):
    """Prisms over the non-degenerate triangles (of ``keep``, if given). ``P`` (m, 3, 3)
    index-space vertices."""
    t = np.flatnonzero(~tri.flat & (True if keep is None else keep))
    n, _ = unit(np.take(tri.n, t, axis=0))
    m, _ = unit(np.take(tri.m, t, axis=0))  # (T, 3, 3) inward in-plane edge normals
    V = np.take(P, t, axis=0)
    side = np.concatenate([-m, -np.einsum("tij,tij->ti", m, V)[..., None]], axis=2)
    top = np.concatenate([n, (np.einsum("tj,tj->t", n, V[:, 0]) + R)[:, None]], axis=1)
    bottom = np.concatenate([-n, (R - np.einsum("tj,tj->t", n, V[:, 0]))[:, None]], axis=1)
    planes = np.concatenate([side, top[:, None], bottom[:, None]], axis=1)
    ends = np.concatenate([V + R * n[:, None], V - R * n[:, None]], axis=1)
    return Regions(t, across(np.minimum, ends), across(np.maximum, ends), planes,
                   normal=n, offset=np.einsum("tj,tj->t", n, V[:, 0]), strict=3)


def edge_regions(tri, f, P, R, keep=None):
    """Wedges around the edges (those whose first triangle is in ``keep``, if given): two
    adjacent non-degenerate triangles bound each."""
    m = len(tri)
    i0 = np.repeat(np.arange(3)[None], m, 0).ravel()
    t = np.repeat(np.arange(m), 3)
    a, b = f[t, i0], f[t, (i0 + 1) % 3]
    if keep is not None:  # only edges with both ends on kept faces can be a kept face's
        on = np.zeros(int(f.max()) + 1, dtype=bool)
        on[f[keep]] = True
        rows = np.flatnonzero(on[a] & on[b])
        i0, t, a, b = i0[rows], t[rows], a[rows], b[rows]
    nv = int(f.max()) + 1
    key = np.minimum(a, b) * nv + np.maximum(a, b)
    _, order = sort_order(2 * key + tri.flat[t], 2 * nv * nv)  # per edge, non-degenerate triangles first
    key, t, i0 = key[order], t[order], i0[order]
    first = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    second = np.minimum(first + 1, key.size - 1)
    second = np.where(key[second] == key[first], second, first)  # a boundary edge has one
    if keep is not None:
        mine = keep[t[first]]
        first, second = first[mine], second[mine]
    t1, e1 = t[first], i0[first]
    A, B = P[t1, e1], P[t1, (e1 + 1) % 3]
    d, long = unit(B - A, 1e-9)  # zero-length edges are their vertices'
    mm = np.zeros((first.size, 2, 3))
    for j, occ in enumerate((first, second)):
        ok = ~tri.flat[t[occ]] & ((j == 0) | (occ != first))
        mm[ok, j] = unit(tri.m[t[occ][ok], i0[occ][ok]])[0]
    mm, d, A, B, t1 = mm[long], d[long], A[long], B[long], t1[long]
    G = np.concatenate([d[:, None], -d[:, None], mm], axis=1)
    lo, hi = cone_extent(G)
    planes = np.concatenate([
        np.concatenate([-d, -np.einsum("ij,ij->i", d, A)[:, None]], axis=1)[:, None],
        np.concatenate([d, np.einsum("ij,ij->i", d, B)[:, None]], axis=1)[:, None],
        np.concatenate([mm, np.einsum("ikj,ij->ik", mm, A)[..., None]], axis=2)], axis=1)
    return Regions(t1, np.minimum(A, B) + R * lo, np.maximum(A, B) + R * hi, planes, A, d, R, strict=2)


def vertex_regions(tri, f, P, R, keep=None):
    """Cones at the vertices (those whose first triangle is in ``keep``, if given), bounded
    by the edges of their non-degenerate triangles."""
    m = len(tri)
    t = np.repeat(np.arange(m), 3)
    i0 = np.tile(np.arange(3), m)
    vid = f[t, i0]
    if keep is not None:  # only the kept faces' vertices, with every face around them
        on = np.zeros(int(f.max()) + 1, dtype=bool)
        on[f[keep]] = True
        rows = np.flatnonzero(on[vid])
        t, i0, vid = t[rows], i0[rows], vid[rows]
    if not vid.size:
        return []
    # One triangle per vertex, and the vertex's index-space position.
    vids, at = unique_first(vid, int(f.max()) + 1)
    owner, pos = t[at], P[t[at], i0[at]]
    # Constraints: (V, W) for each neighbour W through a non-degenerate triangle, once.
    good = ~tri.flat[t]
    src = np.concatenate([np.stack([vid, t, (i0 + j) % 3], axis=1)[good] for j in (1, 2)])
    nv = int(f.max()) + 1
    key = src[:, 0] * nv + f[src[:, 1], src[:, 2]]
    src = src[unique_first(key, nv * nv)[1]]  # sorted by vertex
    slot = np.searchsorted(vids, src[:, 0])
    g, ok = unit(P[src[:, 1], src[:, 2]] - pos[slot], 1e-9)
    slot, g = slot[ok], g[ok]
    deg = np.bincount(slot, minlength=vids.size)
    out = []
    width = np.maximum(deg, 1)
    start = np.r_[0, np.cumsum(deg)[:-1]]
    rank = np.arange(slot.size) - start[slot]
    for w in np.unique(width):
        sel = np.flatnonzero((width == w) & (True if keep is None else keep[owner]))
        if not sel.size:
            continue
        G = np.zeros((sel.size, int(w), 3))
        where = np.full(vids.size, -1)
        where[sel] = np.arange(sel.size)
        mine = where[slot] >= 0
        G[where[slot[mine]], rank[mine]] = g[mine]
        if w <= MAX_CONE:
            lo, hi = cone_extent(G)
        else:  # k^2 candidate lines would not fit: the ball's box, clipped line by line
            lo, hi = -np.ones((sel.size, 3)), np.ones((sel.size, 3))
        V = pos[sel]
        planes = np.concatenate([G, np.einsum("nkj,nj->nk", G, V)[..., None]], axis=2)
        out.append(Regions(owner[sel], V + R * lo, V + R * hi, planes, V, np.zeros_like(V), R))
    return out


def scan(reg, shape_xyz, max_voxels=1 << 19):
    """Split the regions into jobs whose boxes hold about ``max_voxels`` voxels at most (the
    default leaves two threads some thirty jobs to share on a scan, 2^21 left them three
    unequal patch jobs: 5-10% of the scan's field).

    Returns callables; each returns (region row, flat index, d2, margin) of the voxels
    inside its regions: the flat index into a (z, y, x) array of ``shape_xyz`` reversed,
    the squared distance to the region's feature in index units, and whether the voxel
    lies in the margin where that can be less than the distance to the region's triangle.
    A region is cut into lattice lines along the longest axis of its box, and each line
    is clipped against the half-spaces (a . p <= b) and the ball or cylinder. A region
    whose box alone is larger is cut into slabs, so memory stays bounded.
    """
    size = np.asarray(shape_xyz)
    strides = np.array([1, size[0], size[0] * size[1]], dtype=np.int64)
    ilo = np.maximum(np.ceil(reg.lo - TOL), 0).astype(np.int64)
    ihi = np.minimum(np.floor(reg.hi + TOL), size - 1).astype(np.int64)
    ext = ihi - ilo + 1
    live = np.flatnonzero((ext > 0).all(axis=1))
    longest = np.argmax(ext[live], axis=1)
    jobs = []
    for ax in range(3):
        rows = live[longest == ax]
        if rows.size == 0:
            continue
        u, v = [i for i in range(3) if i != ax]
        slab = ext[rows, v] * ext[rows, ax]  # box voxels per lattice plane across u
        width = np.clip(max_voxels // slab, 1, ext[rows, u])  # lattice planes per piece
        pieces = -(-ext[rows, u] // width)
        rep = np.repeat(np.arange(rows.size), pieces)
        k = np.arange(rep.size) - np.repeat(np.cumsum(pieces) - pieces, pieces)
        owner = rows[rep]
        lo, hi = ilo[owner], ihi[owner]
        lo[:, u] += k * width[rep]
        hi[:, u] = np.minimum(lo[:, u] + width[rep] - 1, hi[:, u])
        csum = np.cumsum((hi[:, u] - lo[:, u] + 1) * slab[rep])
        for part in np.split(np.arange(rep.size), np.searchsorted(csum, np.arange(max_voxels, csum[-1], max_voxels))):
            if part.size:
                jobs.append(lambda p=part, r=owner, lo=lo, hi=hi, ax=ax, u=u, v=v:
                            _scan_lines(reg, r[p], lo[p], hi[p], ax, u, v, strides))
    return jobs


def _scan_lines(reg, rows, ilo, ihi, ax, u, v, strides):
    """Voxels of regions ``rows`` within the boxes ilo..ihi (one row each), as ``scan``."""
    nu, nv = ihi[:, u] - ilo[:, u] + 1, ihi[:, v] - ilo[:, v] + 1
    count = nu * nv
    rep = np.repeat(np.arange(rows.size), count)
    k = np.arange(rep.size) - np.repeat(np.cumsum(count) - count, count)
    cu = ilo[rep, u] + k // nv[rep]
    cv = ilo[rep, v] + k % nv[rep]
    r = rows[rep]
    s0 = ilo[rep, ax].astype(np.float64)
    s1 = ihi[rep, ax].astype(np.float64)
    e0, e1 = np.full(r.size, -np.inf), np.full(r.size, np.inf)  # the same without TOL
    pl = reg.planes
    for j in range(pl.shape[1]):
        a = pl[r, j]
        alpha = a[:, ax]
        rhs = a[:, 3] - a[:, u] * cu - a[:, v] * cv
        pos, neg = alpha > 1e-12, alpha < -1e-12
        with np.errstate(divide="ignore", invalid="ignore"):
            bound = (rhs + TOL) / alpha
            if j < reg.strict:
                exact = rhs / alpha
                e1 = np.where(pos, np.minimum(e1, exact), e1)
                e0 = np.where(neg, np.maximum(e0, exact), e0)
                e1 = np.where(~pos & ~neg & (rhs < 0), -np.inf, e1)
        s1 = np.where(pos, np.minimum(s1, bound), s1)
        s0 = np.where(neg, np.maximum(s0, bound), s0)
        s1 = np.where(~pos & ~neg & (rhs + TOL < 0), -np.inf, s1)
    if reg.centre is not None:
        c, d = reg.centre[r], reg.axis[r]
        w = np.empty((r.size, 3))
        w[:, ax] = -c[:, ax]
        w[:, u] = cu - c[:, u]
        w[:, v] = cv - c[:, v]
        dw = np.einsum("ij,ij->i", d, w)
        A = 1.0 - d[:, ax] ** 2
        B = w[:, ax] - dw * d[:, ax]
        radius = reg.radius[r] if np.ndim(reg.radius) else reg.radius
        C = np.einsum("ij,ij->i", w, w) - dw * dw - (radius + TOL) ** 2
        line = A > 1e-12
        with np.errstate(divide="ignore", invalid="ignore"):
            root = np.sqrt(np.maximum(B * B - A * C, 0.0))
            s0 = np.where(line, np.maximum(s0, (-B - root) / A), s0)
            s1 = np.where(line, np.minimum(s1, (-B + root) / A), s1)
        s1 = np.where((line & (B * B - A * C < 0)) | (~line & (C > 0)), -np.inf, s1)
    i0 = np.ceil(s0 - 1e-9)
    n = np.floor(s1 + 1e-9) - i0 + 1
    n = np.where(np.isfinite(n), np.maximum(n, 0), 0).astype(np.int64)
    rep2 = np.repeat(np.arange(r.size), n)
    step = np.arange(rep2.size) - np.repeat(np.cumsum(n) - n, n)
    s = i0[rep2] + step  # the voxel's coordinate along ax
    flat = (cu * strides[u] + cv * strides[v])[rep2] + s.astype(np.int64) * strides[ax]
    if not reg.feature:
        return r[rep2], flat, None, None
    if reg.normal is not None:  # the plane: a linear distance along the line
        nrm = reg.normal[r]
        slope = nrm[:, ax]
        at0 = nrm[:, u] * cu + nrm[:, v] * cv - reg.offset[r]
        h = slope[rep2] * s + at0[rep2]
        d2 = h * h
    else:  # a line or a point: d2 = A (s - s*)^2 + (its least value), Pythagoras along the line
        # g = e_ax minus its part along the axis; its ax component as d_u^2 + d_v^2 (not
        # 1 - d_ax^2, which loses precision for lines nearly along the axis); a point: e_ax.
        g = -d[:, ax, None] * d
        g[:, ax] = d[:, u] ** 2 + d[:, v] ** 2 + (d == 0).all(axis=1)
        perp = w - dw[:, None] * d  # w's part across the axis, at s = 0
        A = np.einsum("ij,ij->i", g, g)
        with np.errstate(divide="ignore", invalid="ignore"):
            star = np.where(A > 0, -np.einsum("ij,ij->i", perp, g) / A, 0.0)
        least = perp + star[:, None] * g
        least = np.einsum("ij,ij->i", least, least)
        d2 = A[rep2] * (s - star[rep2]) ** 2 + least[rep2]
    if reg.strict:
        margin = ((s < e0[rep2]) | (s > e1[rep2]))
    else:
        margin = np.zeros(s.size, dtype=bool)
    return r[rep2], flat, d2, margin
