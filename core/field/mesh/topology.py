"""A mesh's topology and what the sign of its field needs from it: vertices welded by
position, connected parts, closed parts, snapping, pseudonormals, and the sign carried
from band voxels to the rest of the grid."""
from __future__ import annotations

import numpy as np

from ..parallel import map_chunks
from .triangles import unit


def weld(v, f):
    """Faces re-indexed so that vertices at one position share one index.

    CAD exports (STL) give every triangle its own three vertices; pseudonormals keyed by
    index would then see every edge as a boundary and every vertex as one triangle's, and
    the sign near sharp edges would go wrong.
    """
    _, inv = np.unique(v, axis=0, return_inverse=True)
    return inv.reshape(-1)[f]


def connected_parts(f):
    """The connected part of each face of ``f`` (indexed by position, ``weld``), labelled
    0, 1, ...: labels hooked to the smallest label across every edge, with pointer
    jumping, until stable."""
    a, b = f.ravel(), np.roll(f, -1, axis=1).ravel()
    label = np.arange(int(f.max()) + 1 if f.size else 0)
    while True:
        low = np.minimum(label[a], label[b])
        new = label.copy()
        np.minimum.at(new, label[a], low)
        np.minimum.at(new, label[b], low)
        while True:  # every label to its root
            nxt = new[new]
            if np.array_equal(nxt, new):
                break
            new = nxt
        if np.array_equal(new, label):
            return np.unique(label[f[:, 0]], return_inverse=True)[1].reshape(-1)
        label = new


def closed_faces(f, part=None):
    """Per face of ``f`` (vertices indexed by position, ``weld``): whether every directed
    edge (a, b) of its connected part (``part``, from ``connected_parts``) is matched by as
    many (b, a) in it. Such a part has no boundary, so its winding number is a whole number
    everywhere off its surface."""
    part = connected_parts(f) if part is None else part
    a, b = f.ravel(), np.roll(f, -1, axis=1).ravel()
    n = int(f.max()) + 1
    key = np.concatenate([a * n + b, b * n + a])
    balance = np.concatenate([np.ones(a.size, np.int64), -np.ones(a.size, np.int64)])
    keys, inv = np.unique(key, return_inverse=True)
    owed = np.zeros(keys.size, np.int64)
    np.add.at(owed, inv.reshape(-1), balance)
    rim_faces = np.flatnonzero(owed[inv.reshape(-1)[:a.size]] != 0) // 3  # faces with an unmatched edge
    open_part = np.zeros(int(part.max()) + 1, dtype=bool)
    open_part[part[rim_faces]] = True
    return ~open_part[part]


def snap(v, tolerance):
    """Vertices that round to the same cell of size ``tolerance`` moved to their mean, so
    that nearly coincident corners (a soup written with rounding) become one point; the
    faces keep their indices. Distances change by about ``tolerance`` at most."""
    _, inv, counts = np.unique(np.round(v / tolerance), axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    mean = np.zeros((len(counts), 3))
    np.add.at(mean, inv, v)
    return (mean / counts[:, None])[inv]


def pseudonormals(v, f, tri):
    """Angle-weighted vertex normals, edge normals (sum of adjacent faces), face normals.
    ``f`` indexes vertices by position (``weld``), so how a file shares vertices does not matter."""
    fn = unit(tri.n)[0]
    vn = np.zeros_like(v)
    for i in range(3):
        e1 = tri.verts[:, (i + 1) % 3] - tri.verts[:, i]
        e2 = tri.verts[:, (i + 2) % 3] - tri.verts[:, i]
        cosang = np.einsum("ij,ij->i", unit(e1)[0], unit(e2)[0])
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


def propagate_sign(inside_seed, seeded):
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
