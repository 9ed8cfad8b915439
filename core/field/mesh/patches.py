"""Where faces are smaller than voxels: patches of faces, and the voxels each can be nearest to.

A sculpt of a million faces on a grid of a hundred voxels has dozens of faces per voxel of
surface; listing the Voronoi region of every face, edge and vertex (``voronoi``) then costs
far more than the voxels it finds. Instead the faces are grouped into patches (the faces
whose centroids share a cell of about a voxel), and a voxel takes the exact distance to
the faces of each patch whose region holds it that can hold its nearest point:

* If the nearest point q of the mesh to p lies in a face, an edge or a vertex of a
  manifold part of the surface (every edge at q has two faces, oppositely oriented, and
  none of them is degenerate), then p - q lies in q's normal cone: +-cone(n_t) over the
  faces t meeting q (Ericson's regions: a face's normal, an edge's wedge between its two
  faces' normals, a vertex's cone, which a fan of faces bounds by theirs).
* So if every face meeting the patch's vertices has its normal within theta of +-n (the
  patch's mean normal), every voxel within ``band`` of the mesh whose nearest point lies
  in the patch lies in the cylinder of axis n through the patch's centre, radius rho +
  band sin(theta) (rho: the patch's extent across n) and half-height tau + band (tau: its
  extent along n). Such cylinders are scan-converted as ``voronoi`` does its regions.
* theta comes from each vertex's own cone (its faces' mean normal a_u and their largest
  angle beta_u from it): angle(n_t, n) <= angle(a_u, n) + beta_u.
* Across n, p then lies within (|height of p over the patch's centre| + tau) tan(theta) of
  its nearest point, so of that face's box in the patch's frame: a cheap test, per slot of a
  row of faces, leaves a handful of exact distances per voxel.

Faces that are large, degenerate, or touch a rim, a non-manifold edge or a flipped
neighbour, and patches that bend by more than ``MAX_BEND``, stay with ``voronoi``'s exact
regions per feature; the two sets of candidates together cover the band.
"""
from __future__ import annotations

import functools

import numpy as np

from ..parallel import map_chunks
from .columns import across, sort_order
from .triangles import unit
from .voronoi import Regions

MAX_EDGE = 1.0  # voxels: a face with a longer edge keeps its own regions
FACES_PER_PATCH = 12  # about, where the faces allow: the cell's side follows from their area
SLOTS = 16  # faces a row: a larger patch takes several rows
# voxels. Below about 0.6 (a sculpt's faces of a fiftieth of a voxel) cylinders per band voxel
# cost more than faces per patch: 1.3M faces went 1.9-2.0 -> 1.6-1.7 s at 0.6 (0.25 before).
MIN_CELL, MAX_CELL = 0.6, 2.0
MAX_BEND = np.radians(50.0)
_SLACK = np.float32(1e-3)  # voxels: the float32 candidate test's widening (its rounding: ~1e-5 a band of tens)
_SLICE = 1 << 15  # faces a step of the per-face passes: their temporaries stay in cache


def soft_faces(tri, fw, forward, backward, inverse, h):
    """Faces that can go into patches: small, not degenerate, every corner a manifold vertex
    (every edge at it with one face each way, none of its faces degenerate)."""
    nv = int(fw.max()) + 1
    bad_edge = (forward != 1) | (backward != 1)
    irregular = np.zeros(nv, dtype=bool)
    corner_edge_bad = bad_edge[inverse]  # (m, 3): edge i of each face
    irregular[fw[corner_edge_bad]] = True  # edge i starts at corner i ...
    irregular[np.roll(fw, -1, axis=1)[corner_edge_bad]] = True  # ... and ends at corner i + 1
    irregular[fw[tri.flat]] = True
    small = np.sqrt(across(np.maximum, tri.ee)) <= MAX_EDGE * h
    return small & ~tri.flat & ~across(np.logical_or, irregular[fw])


class Patches:
    """Patches as rows of at most ``SLOTS`` faces, each row with its patch's cylinder.

    ``regions``: the rows' cylinders (``Regions``, ``tri`` the row); per row its frame
    (``centre``, unit ``u``, ``v``, ``n``: n the patch's axis), ``tau`` (the patch's extent
    along n) and ``tan`` (tan theta); ``faces`` (rows, SLOTS), -1 in empty slots, and
    ``boxes`` (rows, 4, SLOTS) float32: each face's box across n in the frame (u0, then u1,
    v0, v1), empty slots (inf, -inf, inf, -inf). All in index units (voxels).

    Kept as one float32 row of ``frame`` per row (u, v, n, tau, tan and the box of its faces'
    boxes) and one of ``boxes``: a pair's gathers are two takes, not eight fancy indexings (5x
    faster), and half the bytes. The test's values are offsets from the centre of at most a
    patch and a band, widened by ``_SLACK``: its candidates hold float64's."""

    def __init__(self, regions, centre, u, v, n, tau, tan, faces, boxes):
        self.regions, self.centre, self.faces = regions, centre, faces
        row_box = np.stack([boxes[:, 0].min(axis=1), boxes[:, 1].max(axis=1),
                            boxes[:, 2].min(axis=1), boxes[:, 3].max(axis=1)], axis=1)
        self.frame = np.concatenate([u, v, n, tau[:, None], tan[:, None], row_box], axis=1).astype(np.float32)
        self.boxes = boxes.reshape(len(boxes), -1)

    def candidates(self, rows, x):
        """The faces that can hold the nearest point of the mesh to points ``x`` (k, 3),
        index units, each in the cylinder of row ``rows`` (k,): (which point, face).

        The nearest point q of a face of the patch satisfies p - q = l d with d within
        theta of +-n, so across n p lies within (|height of p| + tau) tan theta of q, and of
        the face's box."""
        d = (x - np.take(self.centre, rows, axis=0)).astype(np.float32)
        F = np.take(self.frame, rows, axis=0)
        dx, dy, dz = d[:, 0], d[:, 1], d[:, 2]
        pu = dx * F[:, 0] + dy * F[:, 1] + dz * F[:, 2]
        pv = dx * F[:, 3] + dy * F[:, 4] + dz * F[:, 5]
        reach = (np.abs(dx * F[:, 6] + dy * F[:, 7] + dz * F[:, 8]) + F[:, 9]) * F[:, 10] + _SLACK
        u0, u1, v0, v1 = pu - reach, pu + reach, pv - reach, pv + reach
        # the row's faces' boxes together: most pairs end here
        go = np.flatnonzero((F[:, 11] <= u1) & (F[:, 12] >= u0) & (F[:, 13] <= v1) & (F[:, 14] >= v0))
        rows, u0, u1, v0, v1 = rows[go], u0[go, None], u1[go, None], v0[go, None], v1[go, None]
        b, S = np.take(self.boxes, rows, axis=0), SLOTS
        ok = (b[:, :S] <= u1) & (b[:, S:2 * S] >= u0) & (b[:, 2 * S:3 * S] <= v1) & (b[:, 3 * S:] >= v0)
        i, k = np.divmod(np.flatnonzero(ok), S)  # 2.8x faster than np.nonzero's two axes
        return go[i], np.take(self.faces.reshape(-1), rows[i] * S + k)


def build(tri, fw, soft, P, R, h, step=lambda x: None):
    """Patches of the ``soft`` faces. ``P`` (m, 3, 3): the faces' corners in index units
    (x, y, z); ``R``: the band in voxels; ``h``: the voxel's side; ``step(fraction)`` is
    called between its stages (a million faces take seconds here; Esc must not wait).

    Returns (``Patches`` or None, rejected): the soft faces of patches that bend too much
    go back to ``voronoi``."""
    ids = np.flatnonzero(soft)
    if ids.size == 0:
        return None, ids
    n_ids = np.take(tri.n, ids, axis=0)
    mean_area = float(0.5 * np.sqrt(np.einsum("ij,ij->i", n_ids, n_ids)).mean()) / h ** 2  # voxels^2
    del n_ids
    cell = float(np.clip(np.sqrt(FACES_PER_PATCH * mean_area), MIN_CELL, MAX_CELL))
    corner = [P[:, i] if ids.size == len(P) else P[ids, i] for i in range(3)]  # all soft: no gathers
    cen = (corner[0] + corner[1] + corner[2]) / 3.0
    del corner
    key = np.floor(cen / cell).astype(np.int64)
    key -= key.min(axis=0)
    span = key.max(axis=0) + 1
    flat_key = (key[:, 2] * span[1] + key[:, 1]) * span[0] + key[:, 0]
    flat_key, order = sort_order(flat_key, int(np.prod(span)))
    faces = ids[order]
    starts = np.flatnonzero(np.r_[True, flat_key[1:] != flat_key[:-1]])
    count = np.diff(np.r_[starts, ids.size])
    patch = np.repeat(np.arange(starts.size), count)
    n_face = unit(tri.n)[0]
    # The patch's axis: its faces' summed (area-weighted) normals.
    # (faces are sorted by patch, so each patch's sums and extremes are reduceat's runs)
    axis, ok = unit(np.add.reduceat(np.take(tri.n, faces, axis=0), starts, axis=0), 1e-300)
    centre = np.add.reduceat(np.take(cen, order, axis=0), starts, axis=0) / count[:, None]
    del cen
    step(1 / 3)
    bend = _bend(tri, fw, n_face, faces, patch, starts, axis)
    keep = ok & (bend <= MAX_BEND)
    step(2 / 3)
    # A frame across the axis: u from the world axis least along it.
    least = np.eye(3)[np.argmin(np.abs(axis), axis=1)]
    u = unit(np.cross(axis, least))[0]
    v = np.cross(axis, u)
    # Extent along and across the axis, and each face's box across it: per face, in slices
    # of faces on the worker threads (small enough for the cache), then per patch.
    along_f, across_f = np.empty(faces.size), np.empty(faces.size)
    box = np.empty((faces.size, 4))

    def extents(lo):
        sl = slice(lo, lo + _SLICE)
        pa = patch[sl]
        c, ax, fu, fv = (np.take(x, pa, axis=0) for x in (centre, axis, u, v))
        b = box[sl]
        b[:, 0::2], b[:, 1::2] = np.inf, -np.inf
        al, ac = np.zeros(pa.size), np.zeros(pa.size)
        for i in range(3):
            pc = P[faces[sl], i] - c
            along = np.einsum("fj,fj->f", pc, ax)
            np.maximum(al, np.abs(along), out=al)
            np.maximum(ac, np.sqrt(np.maximum(np.einsum("fj,fj->f", pc, pc) - along ** 2, 0.0)), out=ac)
            cu, cv = np.einsum("fj,fj->f", pc, fu), np.einsum("fj,fj->f", pc, fv)
            np.minimum(b[:, 0], cu, out=b[:, 0])
            np.maximum(b[:, 1], cu, out=b[:, 1])
            np.minimum(b[:, 2], cv, out=b[:, 2])
            np.maximum(b[:, 3], cv, out=b[:, 3])
        along_f[sl], across_f[sl] = al, ac

    map_chunks(extents, range(0, faces.size, _SLICE))
    tau = np.maximum.reduceat(along_f, starts)
    rho = np.maximum.reduceat(across_f, starts)
    del along_f, across_f
    rejected = faces[~keep[patch]]
    # Rows of at most SLOTS faces of a kept patch.
    rank = np.arange(faces.size) - starts[patch]
    mine = keep[patch]
    if not mine.any():
        return None, rejected
    row_key = patch[mine] * (int(count.max()) // SLOTS + 1) + rank[mine] // SLOTS
    row_start = np.flatnonzero(np.r_[True, row_key[1:] != row_key[:-1]])
    row = np.repeat(np.arange(row_start.size), np.diff(np.r_[row_start, row_key.size]))
    slot = rank[mine] % SLOTS
    row_patch = patch[mine][row_start]
    # Written flat, in the layout ``Patches`` keeps: (rows, 4, SLOTS) float32, a face's place
    # row * SLOTS + slot (2-D fancy assignment of a million rows was 30-100 ms).
    n_rows, at = row_start.size, row * SLOTS + slot
    slots = np.full(n_rows * SLOTS, -1, np.int64)
    slots[at] = faces[mine]
    boxes = np.empty((n_rows, 4, SLOTS), np.float32)
    boxes[:, 0::2], boxes[:, 1::2] = np.inf, -np.inf
    flat = boxes.reshape(-1)
    kept = box if mine.all() else box[mine]
    for c in range(4):
        flat[(row * 4 + c) * SLOTS + slot] = kept[:, c]
    del box, kept
    radius = rho + R * np.sin(bend) + 1e-6
    half = tau + R + 1e-6
    reach = half[:, None] * np.abs(axis) + radius[:, None] * np.sqrt(np.maximum(1.0 - axis * axis, 0.0))
    ac = np.einsum("ij,ij->i", axis, centre)
    planes = np.stack([np.concatenate([axis, (ac + half)[:, None]], axis=1),
                       np.concatenate([-axis, (half - ac)[:, None]], axis=1)], axis=1)
    q = row_patch
    regions = Regions(np.arange(q.size), (centre - reach)[q], (centre + reach)[q], planes[q],
                      centre[q], axis[q], radius[q], feature=False)
    out = Patches(regions, centre[q], u[q], v[q], axis[q], tau[q], np.tan(bend[q]), slots.reshape(n_rows, SLOTS), boxes)
    return out, rejected


def _bend(tri, fw, n_face, faces, patch, starts, axis):
    """Per patch: an upper bound of the angle between its axis and +-the normal of any face
    meeting one of its vertices (``theta`` in the module notes)."""
    nv = int(fw.max()) + 1
    corner = [np.ascontiguousarray(fw[:, i]) for i in range(3)]
    a = np.empty((nv, 3))

    def normal_sum(k):  # a component a thread; a corner at a time ((3m, 3) gathers: 94 MB each)
        a[:, k] = np.bincount(corner[0], weights=n_face[:, k], minlength=nv)
        for i in (1, 2):
            a[:, k] += np.bincount(corner[i], weights=n_face[:, k], minlength=nv)

    map_chunks(normal_sum, range(3))
    a, _ = unit(a)

    def least_cos(rows):  # the least a_u . n_t over a half of the faces: the halves' least is exact
        out = np.ones(nv)
        for i in range(3):
            c = corner[i][rows]
            np.minimum.at(out, c, np.einsum("ij,ij->i", np.take(a, c, axis=0), n_face[rows]))
        return out

    half = -(-len(fw) // 2)
    cos_beta = np.clip(functools.reduce(np.minimum, map_chunks(least_cos, [slice(0, half), slice(half, None)])),
                       -1.0, 1.0)
    sin_beta = np.sqrt(1.0 - cos_beta ** 2)
    # angle(a_u, +-n) + beta_u, as its cosine (cos(x + y), no arccos a corner): the least per
    # face over its corners, in slices of faces on the worker threads, then per patch.
    least_f = np.empty(faces.size)

    def corners(lo):
        sl = slice(lo, lo + _SLICE)
        ax = np.take(axis, patch[sl], axis=0)
        worst = np.full(ax.shape[0], 2.0)
        for i in range(3):
            pv = fw[faces[sl], i]
            ca = np.minimum(np.abs(np.einsum("ij,ij->i", np.take(a, pv, axis=0), ax)), 1.0)
            cb = cos_beta[pv]
            # past a half turn (cb <= -ca) the sum's cosine would rise again: count it as -1
            np.minimum(worst, np.where(cb <= -ca, -1.0, ca * cb - np.sqrt(1.0 - ca * ca) * sin_beta[pv]), out=worst)
        least_f[sl] = worst

    map_chunks(corners, range(0, faces.size, _SLICE))
    least = np.minimum.reduceat(least_f, starts)
    return np.arccos(np.clip(least, -1.0, 1.0))
