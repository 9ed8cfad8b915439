"""Distance fields from triangle meshes: exact in a band, robustly signed, open meshes too.

The paper voxelises meshes and runs a distance transform (Sect. 3.1); we measure the
distance to the triangles themselves, only where the hypertexture can reach:

* **Band.** Every voxel within ``band`` of the surface gets its exact Euclidean distance
  to the nearest triangle, to the float32 rounding of its square (a unit in the last
  place of the float32 field). The candidates for a voxel are the features (face, edge,
  vertex) whose Voronoi region holds it (``core.field.mesh.voronoi``: prisms, wedges and cones
  scan-converted along lattice lines), each with its distance to the feature's plane,
  line or point, which is the triangle's there; a zero-area triangle falls back to its
  edges, a repeated vertex to a point. A voxel is visited about once per feature near it
  and the work grows with the band's volume, not with that volume times the triangles
  around each voxel. The nearest candidate's feature also gives the side for the sign.
* **Sign.** Inside is where the generalized winding number w (Jacobson et al., "Robust
  inside-outside segmentation using generalized winding numbers", SIGGRAPH 2013) has
  |w| > 1/2. Next to the surface w jumps by one across it, so for a band voxel p with
  nearest point q on triangle t we take w(p) = w_t - side/2, where w_t is the winding
  number at t's centroid from all other triangles and side = sign((p - q) . N), N the
  angle-weighted pseudonormal of q's face, edge or vertex (Baerentzen & Aanaes 2005),
  the feature the band's nearest candidate came from.
  For a closed mesh w_t = 1/2 and this is the pseudonormal sign; for open meshes it is
  the winding number's answer. Where the nearest triangle is met by another triangle (self-
  intersections, overlapping objects: ``crossed_faces``, exact triangle-triangle tests),
  or near an open rim, w is evaluated at the voxel itself: the closed parts' share
  exactly, by counting crossings along the lattice line through it, and only the open
  faces by their solid angles (summed along the voxel's lattice line). Since |w| is used,
  a mesh whose faces all point inwards gives the same field.
* **Beyond the band** a voxel takes the sign of its nearest band voxel (city-block
  propagation, exact in integers) and the magnitude ``band``, which is a lower bound of
  its true distance (safe for sphere tracing).
"""
from __future__ import annotations

import threading

import numpy as np

from . import voronoi
from ..distance.exact import edt
from ..grid import Grid
from ..parallel import map_chunks
from .topology import closed_faces, connected_parts, propagate_sign, pseudonormals, snap, weld
from .triangles import Triangles, _closest, _pair_d2, check_mesh, crossed_faces
from .winding import _CLUSTER_ABOVE, _centroid_winding, lattice_winding, winding_number, winding_on_lines

_FAR = np.float32(np.inf)
# Open faces: up to this many, asking voxels sum them exactly along lattice lines, which
# bench/mesh.py measures as fast as the dipole tree there.
_LINES_BELOW = 1024


# ------------------------------------------------------------------- banded distance


class _Scatter:
    """Keeps, per voxel, the nearest candidate: (float32 d2 bits << 32) | (triangle << 3 | feature),
    the feature as ``Regions.code`` (7: not known, a region's margin)."""

    UNKNOWN = 7

    def __init__(self, size):
        self.key = np.full(size, np.iinfo(np.uint64).max, dtype=np.uint64)
        self.lock = threading.Lock()  # np.minimum.at is not safe against concurrent writers

    def add(self, flat, d2, tri_ids, codes):
        bits = d2.astype(np.float32).view(np.uint32).astype(np.uint64)
        keys = (bits << np.uint64(32)) | (tri_ids.astype(np.uint64) << np.uint64(3)) | codes.astype(np.uint64)
        with self.lock:
            np.minimum.at(self.key, flat, keys)

    def nearest(self):
        """Per voxel: whether any candidate came, the nearest one's triangle, its feature
        and its float32 d2."""
        hit = self.key != np.iinfo(np.uint64).max
        low = (self.key & np.uint64(0xFFFFFFFF)).astype(np.int64)
        d2 = (self.key >> np.uint64(32)).astype(np.uint32).view(np.float32)
        return hit, low >> 3, (low & 7).astype(np.int8), d2


def _voxel_points(grid, flat):
    """World (x, y, z) centres of the voxels at flat indices ``flat``."""
    return grid.index_to_world(np.stack(np.unravel_index(flat, grid.shape), axis=1).astype(np.float64))


def _visit(tri, f, grid, band, scatter, tick=None):
    """Every voxel within ``band`` of the mesh, with candidate triangles, into ``scatter``.

    The candidates are the triangles whose face, edge or vertex region holds the voxel
    (``core.field.mesh.voronoi``): one of them is the nearest. A candidate's distance is its
    feature's (exact there), or the triangle's own in a region's margin.
    """
    h = grid.spacing[0]
    origin = grid.origin[::-1]
    P = (tri.verts - origin) / h  # index units, (x, y, z)
    R = band / h
    groups = [voronoi.face_regions(tri, P, R), voronoi.edge_regions(tri, f, P, R),
              *voronoi.vertex_regions(tri, f, P, R)]

    def run(job, reg):
        rows, flat, d2, margin = job()
        t, code = reg.tri[rows], reg.code[rows]
        d2 *= h * h
        if margin.any():
            i = np.flatnonzero(margin)
            w = _voxel_points(grid, flat[i])
            d2[i] = _pair_d2(tri, t[i], w[:, 0], w[:, 1], w[:, 2])
            code[i] = _Scatter.UNKNOWN
        ok = d2 <= band * band
        scatter.add(flat[ok], d2[ok], t[ok], code[ok])

    jobs = [(job, reg) for reg in groups for job in voronoi.scan(reg, grid.shape[::-1])]
    map_chunks(lambda jr: run(*jr), jobs, tick=tick)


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
    weld_tolerance : vertices at one position count as one for the sign's pseudonormals
        (``weld``), whatever their indices; with a tolerance > 0, vertices within about that
        distance are first moved together (``snap``). The faces are kept as given.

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
    tri = Triangles(v, f)
    scatter = _Scatter(nvox)
    tick = (lambda x: progress(0.7 * x)) if progress is not None else None
    _visit(tri, f, grid, band, scatter, tick)
    hit, near_tri, near_code, near_d2 = scatter.nearest()
    flat = np.flatnonzero(hit)
    t, code = near_tri[flat], near_code[flat]
    # The distance is the scatter's: the float32 rounding of the exact squared distance, so
    # within a unit in the last place of the float32 field.
    dist = np.sqrt(near_d2[flat].astype(np.float64))
    ask = np.zeros(flat.size, dtype=bool)
    if signed:
        fw = weld(v, f)
        parts = connected_parts(fw)
        wc = _centroid_winding(tri)
        # Faces met by another face (self-intersections, overlapping objects) have no one
        # winding number on each side. One part with every centroid on a clean closed
        # surface (w = +-1/2) has none; several such parts can meet only across parts.
        clean = bool((np.abs(np.abs(wc) - 0.5) < 0.1).all())
        if clean and parts.max() == 0:
            cut = np.zeros(len(tri), dtype=bool)
        else:
            cut = crossed_faces(tri, fw, parts, across=clean)
        # Nearest triangle met by another triangle: ask the voxel itself, in a thin layer
        # (two voxels); the rest of such voxels take the sign propagated from neighbours.
        # Near an open rim (w_t off every k + 1/2; nested closed parts give 3/2 and are
        # fine) the triangle's own solid angle seen from a voxel a few cells out is well
        # short of 1/2 and nothing closes the surface to make up for it, so there every band
        # voxel asks, except those on the surface itself (within 1e-3 cells), where w is
        # undefined. A face near another part's rim sees w_t off k + 1/2 too, if less (1.47
        # in a soup of boxes and strays): the exact sums (small meshes) are told apart from a
        # clean surface at 1e-3; the tree's far field errs by up to a few hundredths, so its
        # values are held to 0.1.
        odd = cut[t]
        rim = np.abs(wc % 1.0 - 0.5) > (0.1 if len(tri) > _CLUSTER_ABOVE else 1e-3)
        ask = (odd & (dist <= 2.0 * grid.spacing[0])) | (rim[t] & (dist > 1e-3 * grid.spacing[0]))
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
        if progress is not None:
            progress(0.9)
        own = np.flatnonzero(~ask)
        w = np.empty(flat.size)
        w[own] = wc[t[own]] - 0.5 * _side(tri, v, fw, grid, flat[own], t[own], code[own])
        if ask.any():
            mine = flat[ask]
            w[ask] = _voxel_winding(tri, v, f, closed_faces(fw, parts), grid, mine, _voxel_points(grid, mine))
        inside_band = np.abs(w) > 0.5
        seed_in = np.zeros(nvox, dtype=bool)
        seed_in[flat] = inside_band
        seeded = np.zeros(nvox, dtype=bool)
        seeded[flat[~odd | ask]] = True
        inside = propagate_sign(seed_in.reshape(shp), seeded.reshape(shp)).ravel()
        np.negative(out, out=out, where=inside)
    grid.values = out.reshape(shp)
    return grid


def _side(tri, v, fw, grid, flat, t, code):
    """Which side of the surface voxels ``flat`` lie on, +-1 (0 on it): the sign of
    (p - q) . N, q the nearest point on the voxel's nearest feature (``code`` of triangle
    ``t``, as the scatter kept it) and N that feature's angle-weighted pseudonormal
    (Baerentzen & Aanaes). N is normal to its feature (a face's normal, a sum of the face
    normals at an edge), so any point of the feature serves as q: its first corner. Where
    the feature is not known (a region's margin) one exact query finds it."""
    fn, en, vn = pseudonormals(v, fw, tri)
    p = _voxel_points(grid, flat)
    unknown = np.flatnonzero(code == _Scatter.UNKNOWN)
    code = code.astype(np.int64)
    if unknown.size:
        code[unknown] = _closest(tri, t[unknown], p[unknown])[2]
    corner = np.where(code == 0, 0, (code - 1) % 3)  # an edge i starts at corner i; corner 4 + i is i
    N = fn[t]
    edge = (code >= 1) & (code <= 3)
    N[edge] = en[t[edge], code[edge] - 1]
    vert = code >= 4
    N[vert] = vn[t[vert], code[vert] - 4]
    q = tri.verts[t, corner]
    return np.sign(np.einsum("ij,ij->i", p - q, N))


def _voxel_winding(tri, v, f, closed, grid, flat, p):
    """The generalized winding number at band voxels (``flat`` indices, in order; world
    points ``p``) that ask for their own.

    The closed parts' share (``closed_faces``) is whole off their surfaces and is counted
    exactly along lattice lines (``lattice_winding``); only the open faces' solid angles
    are summed at each voxel, along the voxels' lattice lines (``winding_on_lines``). So a
    soup of boxes and stray sheets sums its few sheets, and a mesh of closed parts that
    cut each other sums nothing."""
    w = np.zeros(len(flat))
    if closed.any():
        corners = (tri.verts[closed] - grid.origin[::-1]) / grid.spacing[::-1]  # index units, (x, y, z)
        w += lattice_winding(corners, grid.shape, np.stack(np.unravel_index(flat, grid.shape), axis=1))
    if not closed.all():
        sheets = tri if not closed.any() else Triangles(v, f[~closed])
        if len(sheets) <= _LINES_BELOW:
            w += winding_on_lines(sheets, p)
        else:
            w += winding_number(sheets, p, exact_below=_CLUSTER_ABOVE)
    return w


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
