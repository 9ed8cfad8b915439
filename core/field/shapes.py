"""Built-in analytic test objects, sampled on grids (no files needed)."""
from __future__ import annotations

import numpy as np

from .grid import Grid


def metaballs(n=96):
    """A soft union of five balls on an n^3 grid over [-1, 1]^3: a small, lumpy CT stand-in.

    Values are a density in [0, 1]; threshold 0.5 gives a closed, non-convex object.
    """
    h = 2.0 / n
    c = -1 + h / 2 + h * np.arange(n)
    z, y, x = np.meshgrid(c, c, c, indexing="ij", sparse=True)
    centres = [(0.0, 0.0, 0.0, 0.6), (0.4, 0.35, -0.1, 0.42), (-0.45, 0.3, 0.2, 0.4),
               (0.1, -0.5, 0.3, 0.36), (-0.25, -0.3, -0.5, 0.33)]
    field = np.zeros((n, n, n))
    for cx, cy, cz, r in centres:
        field += np.exp(-((x - cx) ** 2 + (y - cy) ** 2 + (z - cz) ** 2) / (r * r))
    values = (field / (1 + field)).astype(np.float32)
    return Grid(values, spacing=(h, h, h), origin=(c[0], c[0], c[0]))


def ball(n, radius, centre=None):
    """Boolean ball of ``radius`` voxels in an n^3 array (centre defaults to the middle)."""
    ctr = (n - 1) / 2 if centre is None else centre
    z, y, x = np.ogrid[:n, :n, :n]
    cz, cy, cx = np.broadcast_to(ctr, 3)
    return (x - cx) ** 2 + (y - cy) ** 2 + (z - cz) ** 2 <= radius * radius


def icosphere(subdivisions=2, radius=1.0):
    """Geodesic sphere: an icosahedron split ``subdivisions`` times (20 * 4**s faces), CCW outward."""
    t = (1 + 5 ** 0.5) / 2
    v = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t),
         (0, -1, -t), (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
         (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
         (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    verts = np.array(v, dtype=np.float64)
    verts /= np.linalg.norm(verts, axis=1, keepdims=True)
    faces = np.array(f, dtype=np.int64)
    for _ in range(subdivisions):  # each edge's midpoint once, pushed onto the sphere
        e = np.sort(np.stack([faces, np.roll(faces, -1, axis=1)], axis=2).reshape(-1, 2), axis=1)
        pairs, mid = np.unique(e, axis=0, return_inverse=True)
        m = verts[pairs[:, 0]] + verts[pairs[:, 1]]
        verts = np.concatenate([verts, m / np.linalg.norm(m, axis=1, keepdims=True)])
        ab, bc, ca = (mid.reshape(-1, 3) + len(verts) - len(pairs)).T
        a, b, c = faces.T
        faces = np.stack([np.stack([a, ab, ca], 1), np.stack([b, bc, ab], 1), np.stack([c, ca, bc], 1),
                          np.stack([ab, bc, ca], 1)], axis=1).reshape(-1, 3)
    return verts * radius, faces


def box_mesh(size=(1.0, 1.0, 1.0), centre=(0.0, 0.0, 0.0)):
    """Axis-aligned box as 12 outward CCW triangles."""
    s = np.asarray(size, dtype=np.float64) / 2
    c = np.asarray(centre, dtype=np.float64)
    v = np.array([[x, y, z] for z in (-1, 1) for y in (-1, 1) for x in (-1, 1)], dtype=np.float64) * s + c
    f = np.array([[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4],
                  [2, 6, 3], [3, 6, 7], [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5]], dtype=np.int64)
    return v, f


def dodecahedron(radius=1.0):
    """Regular dodecahedron (circumradius ``radius``): 12 pentagons fan-split into 36
    outward CCW triangles."""
    phi = (1 + 5 ** 0.5) / 2
    v = [(x, y, z) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]
    for a in (-1, 1):
        for b in (-1, 1):
            v += [(0, a / phi, b * phi), (a / phi, b * phi, 0), (a * phi, 0, b / phi)]
    v = np.array(v, dtype=np.float64)
    v *= radius / np.linalg.norm(v[0])
    # Face directions: the icosahedron dual to this vertex set.
    normals = [(0, a * phi, b) for a in (-1, 1) for b in (-1, 1)]
    normals += [(a, 0, b * phi) for a in (-1, 1) for b in (-1, 1)]
    normals += [(a * phi, b, 0) for a in (-1, 1) for b in (-1, 1)]
    normals = np.array(normals, dtype=np.float64)
    faces = []
    for n in normals:
        d = v @ n
        ring = np.flatnonzero(d > d.max() - 1e-9 * radius)
        c = v[ring].mean(axis=0)
        e1 = v[ring[0]] - c
        e2 = np.cross(n, e1)
        ang = np.arctan2((v[ring] - c) @ e2, (v[ring] - c) @ e1)
        ring = ring[np.argsort(ang)]
        faces += [(ring[0], ring[i], ring[i + 1]) for i in range(1, 4)]
    return v, np.array(faces, dtype=np.int64)
