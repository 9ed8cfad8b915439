"""Distance fields from triangle meshes: exact in a band, robustly signed, open meshes too.

The paper voxelises meshes and runs a distance transform (Sect. 3.1); we measure the
distance to the triangles themselves, only where the hypertexture can reach:

* **Band.** Every voxel within ``band`` of the surface gets its exact Euclidean distance
  to the nearest triangle, to the float32 rounding of its square (a unit in the last
  place of the float32 field). Two sources of candidates cover the band between them:
  small faces on manifold surface go into patches of a dozen faces
  (``core.field.mesh.patches``), and a voxel in a patch's cylinder takes the exact
  distance to each of its faces that can hold its nearest point; every other face, edge
  and vertex lists the voxels of its Voronoi region (``core.field.mesh.voronoi``: prisms,
  wedges and cones scan-converted along lattice lines), each with its distance to the
  feature's plane, line or point, which is the triangle's there. Work grows with the
  band's volume and the faces, not with that volume times the faces around each voxel.
* **Sign.** Inside is where the generalized winding number w (Jacobson et al., "Robust
  inside-outside segmentation using generalized winding numbers", SIGGRAPH 2013) has
  |w| > 1/2, computed exactly at every band voxel (``core.field.mesh.sign``): the mesh is
  closed with caps over its boundary, the closed surface's whole winding number counted
  along lattice lines, and the caps' solid angles added where they can change the answer.
  Open meshes, soups, self-intersections and overlapping objects all get w's answer, and
  a mesh whose faces all point inwards the same field (|w|).
* **Beyond the band** a voxel takes the sign of its nearest band voxel (city-block
  propagation, exact in integers) and the magnitude ``band``, which is a lower bound of
  its true distance (safe for sphere tracing).
"""
from __future__ import annotations

import threading

import numpy as np

from . import patches, sign, voronoi
from ..distance.exact import edt
from ..grid import Grid
from ..parallel import map_chunks
from .topology import propagate_sign, snap, weld
from .triangles import Triangles, _pair_d2, check_mesh



# ------------------------------------------------------------------- banded distance


class _Scatter:
    """Keeps, per voxel, the least squared distance of its candidates (float32)."""

    def __init__(self, size):
        self.d2 = np.full(size, np.inf, dtype=np.float32)
        self.lock = threading.Lock()  # np.minimum.at is not safe against concurrent writers

    def add(self, flat, d2):
        with self.lock:
            np.minimum.at(self.d2, flat, d2.astype(np.float32))


def _voxel_points(grid, flat):
    """World (x, y, z) centres of the voxels at flat indices ``flat``."""
    return grid.index_to_world(np.stack(np.unravel_index(flat, grid.shape), axis=1).astype(np.float64))


# Voxel-row pairs per step of a patch job: its (pairs, slots, 4) boxes (4 MiB) stay in cache.
# Against 4096, best of 4-6 taking turns: the open scan 3-5% faster, 1.3M faces no slower;
# 16384 was faster still on the scan but slower on 1.3M faces in two runs of three.
_ROWS = 1 << 13


def _visit(tri, grid, band, scatter, fw, topo, tick=None, step=lambda x: None):
    """Every voxel within ``band`` of the mesh, with its least candidate distance, into
    ``scatter``.

    Small faces on manifold surface go into patches (``core.field.mesh.patches``): a voxel
    in a patch's cylinder takes the exact distance to each of its faces whose box across the
    patch's axis it can see (``Patches.candidates``). The other faces' features keep their
    own regions (``core.field.mesh.voronoi``): a voxel takes the distance to the feature
    whose region holds it (exact there), or the triangle's own in a region's margin. The
    nearest feature of every band voxel is in one or the other.
    """
    h = grid.spacing[0]
    origin = grid.origin[::-1]
    P = (tri.verts - origin) / h  # index units, (x, y, z)
    R = band / h
    forward, backward, inverse = topo
    soft = patches.soft_faces(tri, fw, forward, backward, inverse, h)
    pat, rejected = patches.build(tri, fw, soft, P, R, h, lambda x: step(0.04 + 0.02 * x))
    step(0.06)
    hard = ~soft
    hard[rejected] = True
    groups = [voronoi.face_regions(tri, P, R, hard), voronoi.edge_regions(tri, fw, P, R, hard),
              *voronoi.vertex_regions(tri, fw, P, R, hard)] if hard.any() else []

    def features(job, reg):
        rows, flat, d2, margin = job()
        t = reg.tri[rows]
        d2 *= h * h
        if margin.any():
            i = np.flatnonzero(margin)
            w = _voxel_points(grid, flat[i])
            d2[i] = _pair_d2(tri, t[i], w[:, 0], w[:, 1], w[:, 2])
        ok = d2 <= band * band
        scatter.add(flat[ok], d2[ok])

    def patch(job):
        rows, flat, _, _ = job()
        for lo in range(0, rows.size, _ROWS):
            r, fl = rows[lo:lo + _ROWS], flat[lo:lo + _ROWS]
            x = np.stack(np.unravel_index(fl, grid.shape)[::-1], axis=1).astype(np.float64)  # index (x, y, z)
            i, t = pat.candidates(pat.regions.tri[r], x)
            w = grid.index_to_world(x[i][:, ::-1])
            d2 = _pair_d2(tri, t, w[:, 0], w[:, 1], w[:, 2])
            ok = d2 <= band * band
            scatter.add(fl[i][ok], d2[ok])

    shape = grid.shape[::-1]
    jobs = [(lambda j=job, r=reg: features(j, r)) for reg in groups for job in voronoi.scan(reg, shape)]
    if pat is not None:
        jobs += [(lambda j=job: patch(j)) for job in voronoi.scan(pat.regions, shape)]
    map_chunks(lambda run: run(), jobs, tick=tick)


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
                        max_bytes=4 << 30, far="band", progress=None, weld_tolerance=0.0):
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
    progress : optional ``progress(fraction)``, called as the work goes (between chunks of
        the triangle scan, then between stages); it may raise to cancel.
    weld_tolerance : vertices at one position count as one for the boundary the sign
        closes and for the patches' surface (``weld``), whatever their indices; with a
        tolerance > 0, vertices within about that distance are first moved together
        (``snap``). The faces are kept as given.

    Returns
    -------
    Grid of float32 world distances: exact where |d| <= band; elsewhere a lower bound of
    the magnitude (see ``far``) with the sign of the nearest band voxel.
    """
    if far not in ("band", "edt"):
        raise ValueError(f"far must be 'band' or 'edt', got {far!r}")
    v, f = check_mesh(vertices, faces)
    if weld_tolerance > 0:
        v = snap(v, weld_tolerance)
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
    step = progress if progress is not None else (lambda x: None)  # between stages too: Esc answers within them
    step(0.0)
    fw = weld(v, f)
    ends, forward, backward, inverse = sign.edges(fw)  # before the faces' constants: its sort's memory is gone by then
    step(0.02)
    tri = Triangles(v, f)
    step(0.04)
    scatter = _Scatter(nvox)
    tick = (lambda x: progress(0.06 + 0.64 * x)) if progress is not None else None
    _visit(tri, grid, band, scatter, fw, (forward, backward, inverse), tick, step)
    hit = np.isfinite(scatter.d2)
    flat = np.flatnonzero(hit)
    # The distance is the scatter's: the float32 rounding of the exact squared distance, so
    # within a unit in the last place of the float32 field.
    dist = np.sqrt(scatter.d2[flat].astype(np.float64))
    del scatter
    # A voxel within 1e-9 cells of the surface is on it (rounding makes its distance 1e-16
    # or so): its value is 0, and it has no side to take.
    dist[dist <= 1e-9 * grid.spacing[0]] = 0.0
    out = np.full(nvox, np.float32(band))
    out[flat] = dist
    if progress is not None:
        progress(0.8)
    if far == "edt" and not hit.all():
        near = np.zeros(nvox, dtype=bool)
        near[flat[dist <= band]] = True
        e = edt(near.reshape(shp), grid.spacing).ravel()
        miss = ~hit
        out[miss] = np.maximum(np.float32(band), band + e[miss] - float(np.linalg.norm(grid.spacing)))
    if signed:
        tick = (lambda x: progress(0.85 + 0.1 * x)) if progress is not None else None
        seed_in = np.zeros(nvox, dtype=bool)
        seed_in[flat] = sign.inside(v, f, fw, grid, flat, (ends, forward, backward, inverse), tick) & (dist > 0)
        inside = propagate_sign(seed_in.reshape(shp), hit.reshape(shp)).ravel()
        np.negative(out, out=out, where=inside)
    grid.values = out.reshape(shp)
    return grid


def voxelize(vertices, faces, voxel_size, padding, bounds=None, shape=None):
    """The paper's route, step 1: a solid voxelisation (inside = winding-number sign).

    Returns a Grid of booleans over the mesh's bounds padded by ``padding``; pass it to
    ``core.field.distance.distance_field`` to finish the paper's pipeline with any transform.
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
