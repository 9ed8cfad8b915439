"""Inside or outside at voxels: the generalized winding number, exactly, for any mesh.

The generalized winding number w(p) of a mesh S (Jacobson et al., SIGGRAPH 2013) is the
sum of its triangles' signed solid angles seen from p over 4 pi; inside is |w| > 1/2, so
open meshes, soups and self-intersections get an answer and flipped faces the same one.
Summing solid angles costs faces x voxels, and the fast (dipole) sums err by hundredths,
so we close the mesh instead:

* The boundary of S as a chain, dS, is the sum of its directed edges that no opposite
  edge cancels (vertices taken by position, so a soup's shared corners count as shared).
  It is a sum of cycles. Each connected piece of it gets a cap C_i: a fan of triangles
  (c_i, a, b), one per boundary edge a -> b, from an apex c_i beside the piece. Then
  dC = dS, so S - C is closed and its winding number k is a whole number off it.
* w_S = k + w_C exactly, for any choice of caps (solid angles are additive over chains).
* k is counted along the grid's x-lines (``core.field.mesh.winding.lattice_winding_grid``):
  exact, with a tie rule that lets a line through an edge or a vertex cross a closed
  surface as often as a line beside it, and costs little per face (a face smaller than
  a voxel is met by no line or one).
* w_C needs only the caps' few faces, and only where it can change the answer: a
  triangle's solid angle from p is at most its area over the squared distance r from p to
  it, times |h| / r (h: p's height over its plane, so a face seen edge-on subtends little),
  so where the caps' sum of these bounds over 4 pi is under 1/2 - ``MARGIN`` (per block of
  voxels: a cap's box first, its faces where that is not small), |w_C| < 1/2 and
  |w| > 1/2 exactly when k != 0.

A closed mesh (boundary empty, however its parts overlap or cut each other) needs no cap at
all: its sign is the crossing count alone.
"""
from __future__ import annotations

import numpy as np

from ..parallel import map_chunks
from .columns import across, unique_inverse
from .triangles import Triangles
from .winding import lattice_winding_grid, winding_number, winding_on_lines

MARGIN = 0.05  # of the 1/2 threshold, left to the caps' bound
NEAR = 0.05  # a cap piece whose bound at a voxel is under this is summed only if need be
# Up to this many pieces (a scan's holes) each is summed only where it can matter; more (a
# soup's strays, each its own) are summed at once: near one another, the bookkeeping costs more.
APART_UP_TO = 16
WEDGE = 32  # cap faces a wedge (``_wedges``), where there are pieces to spare
# Beyond this many pieces the bounds (blocks x pieces) would cost more than the sums they spare.
BOUNDED_UP_TO = 1024
# Cap faces up to this many are summed exactly along the voxels' lattice lines; beyond,
# by the dipole tree (Barill et al. 2018; a few hundredths off, far from the surface).
LINES_BELOW = 1024
# The apex's step off its boundary's mean, in the boundary's own size: generic, so no cap
# face holds a lattice point (there the solid angle's branch would be a coin toss).
_APEX_OFFSET = np.array([0.0123, 0.0321, 0.0217])


def edges(fw):
    """The mesh's undirected edges, from faces ``fw`` indexed by position (``weld``).

    Returns (ends, forward, backward, inverse): per edge its two vertices (lo < hi), how
    many faces run along it lo -> hi and hi -> lo, and each face corner's edge (corner i
    starts edge i of its face), shaped as ``fw``."""
    a, b = fw.ravel(), np.roll(fw, -1, axis=1).ravel()
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    n = int(fw.max()) + 1
    keys, inverse = unique_inverse(lo * n + hi, n * n)
    forward = np.bincount(inverse, weights=(a < b), minlength=keys.size).astype(np.int64)
    backward = np.bincount(inverse, minlength=keys.size) - forward
    return np.stack([keys // n, keys % n], axis=1), forward, backward, inverse.reshape(fw.shape)


def boundary(ends, forward, backward):
    """The boundary chain: directed edges (k, 2), each as often as it is left uncancelled."""
    net = forward - backward
    rows = np.repeat(np.arange(net.size), np.abs(net))
    e = ends[rows]
    return np.where((net[rows] > 0)[:, None], e, e[:, ::-1])


def caps(v, chain):
    """Cap triangles (k, 3, 3) closing a boundary chain (directed edges into ``v``), a fan
    per connected piece from an apex beside the piece's mean, and the piece of each."""
    if not chain.size:
        return np.zeros((0, 3, 3)), np.zeros(0, np.int64)
    ids, local = np.unique(chain, return_inverse=True)
    local = local.reshape(chain.shape)
    label = np.arange(ids.size)
    while True:  # hook each edge's ends to the smaller label, then jump to roots
        low = np.minimum(label[local[:, 0]], label[local[:, 1]])
        new = label.copy()
        np.minimum.at(new, label[local[:, 0]], low)
        np.minimum.at(new, label[local[:, 1]], low)
        while not np.array_equal(new[new], new):
            new = new[new]
        if np.array_equal(new, label):
            break
        label = new
    piece = np.unique(label[local[:, 0]], return_inverse=True)[1].reshape(-1)
    count = np.bincount(piece)
    mean = np.stack([np.bincount(piece, weights=v[chain[:, 0], k]) for k in range(3)], axis=1) / count[:, None]
    lo = np.full((count.size, 3), np.inf)
    hi = np.full((count.size, 3), -np.inf)
    np.minimum.at(lo, piece, v[chain[:, 0]])
    np.maximum.at(hi, piece, v[chain[:, 0]])
    size = np.maximum((hi - lo).max(axis=1), 1e-300)
    apex = mean + size[:, None] * _APEX_OFFSET
    return np.stack([apex[piece], v[chain[:, 0]], v[chain[:, 1]]], axis=1), piece


def inside(v, f, fw, grid, flat, edge_info=None, progress=None):
    """Whether the voxels at flat indices ``flat`` of ``grid`` lie inside the mesh (vertices
    ``v``, faces ``f``; ``fw`` the same faces indexed by position): |w| > 1/2, w the
    generalized winding number, computed as the module notes say; ``edge_info``:
    ``edges(fw)``, if already known. A voxel exactly on the surface may go either way.

    A face that shares no edge (a soup's stray triangle) is its own cap: it leaves the
    closed surface and adds its solid angle alone, not a fan of three."""
    ends, forward, backward, inverse = edge_info if edge_info is not None else edges(fw)
    lone = across(np.logical_and, (forward + backward)[inverse] == 1)
    if lone.any():
        forward, backward = forward.copy(), backward.copy()
        forward[inverse[lone]] = backward[inverse[lone]] = 0
    # The welded vertices' positions: each vertex's group written once, not each corner's.
    group = np.full(len(v), -1, np.int64)
    group[f] = fw
    used = group >= 0
    at = np.zeros((int(fw.max()) + 1, 3))
    at[group[used]] = v[used]
    fans, piece = caps(at, boundary(ends, forward, backward))
    origin, h = grid.origin[::-1], grid.spacing[::-1]  # (x, y, z)
    # The mesh less its lone faces, closed by the fans (reversed): vertices in index units.
    points = np.concatenate([v, fans.reshape(-1, 3)])
    points -= origin
    points /= h
    ring = len(v) + np.arange(points.shape[0] - len(v)).reshape(-1, 3)[:, ::-1]
    closed = np.concatenate([f[~lone] if lone.any() else f, ring])
    cap = fans
    if lone.any():
        cap = np.concatenate([fans, v[f[lone]]])
        piece = np.concatenate([piece, (int(piece.max()) + 1 if piece.size else 0) + np.arange(int(lone.sum()))])
    k = lattice_winding_grid(points, closed, grid.shape).ravel()[flat]
    del points, closed
    if progress is not None:
        progress(0.5)
    out = k != 0
    if not cap.size:
        return out
    if int(piece.max()) + 1 > BOUNDED_UP_TO:  # a soup of thousands of loose faces: the tree at every voxel
        q = grid.index_to_world(np.stack(np.unravel_index(flat, grid.shape), axis=1).astype(np.float64))
        return np.abs(k + _solid(cap, q)) > 0.5
    piece = _wedges(cap, piece, APART_UP_TO)
    bound, which = _cap_bound(cap, piece, grid, flat)
    need = np.flatnonzero(bound.sum(axis=1)[which] >= 0.5 - MARGIN)
    if not need.size:
        return out
    q = grid.index_to_world(np.stack(np.unravel_index(flat[need], grid.shape), axis=1).astype(np.float64))
    kn = k[need]
    if bound.shape[1] > APART_UP_TO:
        out[need] = np.abs(kn + _solid(cap, q)) > 0.5
        return out
    # Each piece summed where its own bound is over NEAR; the rest only bounded, and summed
    # too where that bound leaves the answer open. A piece a thread: a piece's sum alone is
    # a few chunks, too few to share out.
    b = bound[which[need]].astype(np.float64)
    far = b < NEAR
    caps_of = [cap[piece == j] for j in range(b.shape[1])]
    w = np.zeros(need.size)
    for j, wj in enumerate(map_chunks(lambda j: _solid(caps_of[j], q[~far[:, j]]), range(b.shape[1]))):
        w[~far[:, j]] += wj
    rest = np.where(far, b, 0.0).sum(axis=1)
    open_ = np.abs(np.abs(kn + w) - 0.5) <= rest
    sel = [open_ & far[:, j] for j in range(b.shape[1])]
    for j, wj in enumerate(map_chunks(lambda j: _solid(caps_of[j], q[sel[j]]), range(b.shape[1]))):
        w[sel[j]] += wj
    out[need] = np.abs(kn + w) > 0.5
    return out


def _wedges(cap, piece, most):
    """Pieces (``piece``: each cap face's) cut into wedges of about ``WEDGE`` faces, by the
    angle of their rim edges about the apex in the cap's own plane, while there are at most
    ``most`` pieces in all. w_C is the sum over any partition of the caps' faces, and a
    voxel beside one stretch of a large hole's rim is far from the wedges across it: their
    bounds stay small there, and only the near wedges are summed."""
    count = np.bincount(piece)
    cuts = np.maximum(1, count // WEDGE)
    while cuts.sum() > most and cuts.max() > 1:
        cuts[np.argmax(cuts)] -= 1
    if cuts.max() == 1:
        return piece
    out = np.empty_like(piece)
    base = 0
    for j, c in enumerate(cuts):
        faces = np.flatnonzero(piece == j)
        if c > 1:
            apex, rim = cap[faces, 0], (cap[faces, 1] + cap[faces, 2]) / 2 - cap[faces, 0]
            area = np.cross(cap[faces, 1] - apex, cap[faces, 2] - apex).sum(axis=0)  # the cap's vector area
            e1 = np.cross(area, np.eye(3)[np.argmin(np.abs(area))])
            e1 /= max(np.linalg.norm(e1), 1e-300)
            e2 = np.cross(area, e1)
            angle = np.arctan2(rim @ e2, rim @ e1)
            out[faces] = base + np.minimum((angle + np.pi) / (2 * np.pi) * c, c - 1).astype(np.int64)
        else:
            out[faces] = base
        base += c
    return np.unique(out, return_inverse=True)[1].reshape(-1)  # no empty wedge


def _solid(tris, q):
    """Winding number at points q (in lattice-line runs) of triangles (t, 3, 3): exact sums
    along the lines up to LINES_BELOW faces, the dipole tree beyond."""
    if not q.size:
        return np.zeros(0)
    t = Triangles(tris.reshape(-1, 3), np.arange(3 * len(tris)).reshape(-1, 3))
    return winding_on_lines(t, q) if len(t) <= LINES_BELOW else winding_number(t, q, exact_below=0)


def _cap_bound(cap, piece, grid, flat, block=4):
    """Upper bounds of each piece's |w| at the voxels ``flat`` of ``grid``, per block of
    ``block`` voxels a side (blocks, not voxels: the bound costs blocks x pieces, and stays
    a bound). Returns (blocks, pieces) bounds and each voxel's block.

    First the piece's area over 4 pi times the squared distance from the block to the
    piece's box. Where that is NEAR or more, the piece's faces one by one, which is tighter
    (``_face_bounds``): a thin cap seen edge-on, as the band beside a scan's hole sees its
    own, subtends far less than its area says."""
    area = 0.5 * np.linalg.norm(np.cross(cap[:, 1] - cap[:, 0], cap[:, 2] - cap[:, 0]), axis=1)
    n = int(piece.max()) + 1
    A = np.bincount(piece, weights=area, minlength=n)
    lo = np.full((n, 3), np.inf)
    hi = np.full((n, 3), -np.inf)
    np.minimum.at(lo, piece, cap.min(axis=1))
    np.maximum.at(hi, piece, cap.max(axis=1))
    nb = -(-np.asarray(grid.shape) // block)
    key = np.ravel_multi_index(tuple(np.stack(np.unravel_index(flat, grid.shape)) // block), nb)
    present = np.zeros(int(np.prod(nb)), dtype=bool)
    present[key] = True
    rank = np.cumsum(present) - 1  # block key -> row, without a sort
    which = rank[key]
    blocks = np.stack(np.unravel_index(np.flatnonzero(present), nb), axis=1)
    b_lo = grid.index_to_world(blocks * block)  # world (x, y, z) of the block's first voxel
    b_hi = grid.index_to_world(blocks * block + block - 1)
    out = np.zeros((len(blocks), n), dtype=np.float32)
    step = max(1, (1 << 16) // n)
    for i in range(0, len(blocks), step):
        gap = np.maximum(np.maximum(lo - b_hi[i:i + step, None], b_lo[i:i + step, None] - hi), 0.0)
        r2 = np.einsum("kij,kij->ki", gap, gap)
        with np.errstate(divide="ignore"):
            # float32, rounded up: still a bound
            out[i:i + step] = np.nextafter((A / (4 * np.pi * r2)).astype(np.float32), np.float32(np.inf))
    def tighten(j):
        rows = np.flatnonzero(out[:, j] >= NEAR)
        if rows.size:
            faces = np.flatnonzero(piece == j)
            out[rows, j] = np.minimum(out[rows, j], _face_bounds(cap[faces], area[faces], b_lo[rows], b_hi[rows]))

    map_chunks(tighten, np.flatnonzero(np.bincount(piece, minlength=n) > 1))  # a lone face's box bound is about as good
    return out, which


def _face_bounds(tris, area, b_lo, b_hi):
    """Upper bounds of the triangles' summed |w| over each box [b_lo, b_hi] (world, rows).

    A flat triangle of area A and unit normal n, seen from p at height h = n.(p - a) over its
    plane and distance r >= |h| from it, subtends |Omega| = |h| int dA / |x - p|^3 <=
    A |h| / r^3, and at most a half sphere: so |w| <= min(1/2, A / (4 pi r^2) min(1, |h| / r)).
    Over a box |h| is at most its value at the centre plus the half-widths times |n|, and r
    at least the distance between the box and the triangle's box and at least the least
    |h|. Float32, rounded up: still a bound."""
    a = tris[:, 0]
    nrm = np.cross(tris[:, 1] - a, tris[:, 2] - a)
    length = np.linalg.norm(nrm, axis=1)
    n = nrm / np.where(length > 0, length, 1.0)[:, None]
    t_lo, t_hi = tris.min(axis=1), tris.max(axis=1)
    out = np.zeros(len(b_lo))
    step = max(1, (1 << 16) // len(tris))
    for i in range(0, len(b_lo), step):
        lo, hi = b_lo[i:i + step, None], b_hi[i:i + step, None]  # (k, 1, 3)
        gap = np.maximum(np.maximum(t_lo - hi, lo - t_hi), 0.0)
        r = np.sqrt(np.einsum("kij,kij->ki", gap, gap))
        centre = np.einsum("kij,ij->ki", (lo + hi) / 2 - a, n)
        spread = np.abs(n) @ ((hi - lo)[:, 0] / 2).T  # (faces, k)
        h_max = np.abs(centre) + spread.T
        r = np.maximum(r, np.abs(centre) - spread.T)
        with np.errstate(divide="ignore", invalid="ignore"):
            w = area / (4 * np.pi * r * r) * np.minimum(1.0, h_max / r)
        out[i:i + step] = np.where(r > 0, np.minimum(w, 0.5), 0.5).sum(axis=1)
    return np.nextafter(out.astype(np.float32), np.float32(np.inf))
