"""Vector distance transforms: Mullikin's EVDT and Satherley & Jones' VCVDT and 8VCVDT.

All three propagate, voxel by voxel in raster order, the nearest surface voxel ("site")
found so far; a voxel takes a neighbour's site when it is strictly closer (paper eq. 13).
Storing the site s of every voxel is the paper's full vector volume (V = s - p) in another
coordinate frame; with it we store the minimal squared distance (Leymarie & Levine), so
the current distance is never recomputed.

Masks (the paper's Figs. 6-8 are missing; reconstructed from its text, see
``shared/reference/vcvdt-reconstruction.md``). Per slice, each pass is a 2-D corner sweep;
``-x`` means the neighbour at x - 1, and the candidates of a pass are tried in the order
listed, after the slice-to-slice candidate:

* ``vcvdt`` (4 passes, the city-block masks). z ascending: F1 sweeps y up, x up with
  {-x, -y, -z}; F2 sweeps y down, x down with {+x, +y}. z descending: B1 sweeps y down,
  x down with {+x, +y, +z}; B2 sweeps y up, x up with {-x, -y}. F2 has no z term because
  it runs right after F1 on the same slice, so its -z candidate would repeat F1's (the
  paper's dashed, redundant positions). 10 comparisons per voxel, as the paper counts.
* ``vcvdt8`` (8 passes): the four in-slice corners per z direction, each over the whole
  slice; z ascending (y up, x up){-x, -y, -z}, (y up, x down){+x, -y},
  (y down, x down){+x, +y}, (y down, x up){-x, +y}; z descending the mirror image,
  starting (y down, x down){+x, +y, +z}. 18 comparisons.
* ``evdt`` (Mullikin 1992, as in DIPlib's VDTFast3D): two independent halves from the
  surface, merged. A: z up; per row y up, x up {-z, -y, -x} then x down {+x}; then per
  slice y down {+y}. B mirrors A with z down. The result keeps B where it is strictly
  closer than A. 11 comparisons, 16 distance evaluations.

Ties: strict ``<`` everywhere with the fixed order above (the earlier candidate, and the
voxel's own site first of all, wins a tie). The paper makes "no preference"; a strict
rule is what reproduces its accuracy (``<=`` roughly doubles the incorrect voxels). We
keep the listing order, slice candidate last; the order matters only for ties.

Vectorisation. A sequential sweep is the unique solution of ``X(p) = F(base(p),
X(p - o1), X(p - o2), ...)`` over the slice, since every voxel depends only on voxels
before it in the sweep order. We solve that system by relaxation on dirty sets: evaluate
every voxel once, then re-evaluate only voxels one of whose inputs changed, until nothing
changes. The fixed point is the sweep's result bit for bit (the tests compare with a
plain voxel loop), and the work follows how far sites actually travel, not the number of
wavefronts. Multi-layer systems (EVDT's row-interleaved x-up/x-down passes) are solved
the same way with one unknown per layer.
"""
from __future__ import annotations

import numpy as np

_BIG = 32767  # sentinel coordinate: farther from every voxel than any real site


class _Slice:
    """Flattened, padded (ny + 2) x (nx + 2) geometry of one slice."""

    def __init__(self, ny, nx, spacing):
        self.ny, self.nx = ny, nx
        self.W = nx + 2
        self.M = (ny + 2) * (nx + 2)
        yy, xx = np.meshgrid(np.arange(-1, ny + 1), np.arange(-1, nx + 1), indexing="ij")
        self._yx = (yy.ravel(), xx.ravel())
        self.set_z(0)
        inner = np.zeros((ny + 2, nx + 2), dtype=bool)
        inner[1:-1, 1:-1] = True
        self.interior = inner.ravel()
        self.inner_idx = np.flatnonzero(self.interior)
        w2 = np.zeros(4, dtype=np.float32)
        w2[:3] = np.asarray(spacing, dtype=np.float64) ** 2
        self.w2 = w2
        self.off = {"-x": -1, "+x": 1, "-y": -self.W, "+y": self.W, "z": 0}
        self.dyx = {"-x": (0, -1), "+x": (0, 1), "-y": (-1, 0), "+y": (1, 0), "z": (0, 0)}
        self.slot = np.empty(self.M, dtype=np.intp)  # scratch for de-duplication

    def set_z(self, z):
        """Voxel coordinates of this slice, packed like sites."""
        self.P = pack(z, *self._yx)

    def dist(self, packed, Pi):
        """Weighted squared distance (float32) from sites to points, both packed int64.

        The int16 difference may wrap for the sentinel (32767 - (-1)); its square is the
        same either way. The sum runs in the fixed order (z + y) + x.
        """
        c4 = packed.view(np.int16).reshape(packed.shape + (4,))
        p4 = Pi.view(np.int16).reshape(Pi.shape + (4,))
        d = (c4 - p4).astype(np.float32)
        d *= d
        d *= self.w2
        out = d[..., 0] + d[..., 1]
        out += d[..., 2]
        return out

    def interior_view(self, a, dy=0, dx=0):
        """The (ny, nx) interior of a padded slice array, shifted by (dy, dx)."""
        return a.reshape(self.ny + 2, self.nx + 2)[1 + dy:self.ny + 1 + dy, 1 + dx:self.nx + 1 + dx]


def pack(z, y, x):
    """Pack site coordinates into one int64 per voxel (four int16 lanes: z, y, x, 0)."""
    a = np.zeros(np.broadcast(z, y, x).shape + (4,), dtype=np.int16)
    a[..., 0], a[..., 1], a[..., 2] = z, y, x
    return a.view(np.int64)[..., 0]


def unpack(packed):
    """Inverse of ``pack``: (..., 3) int16 (z, y, x)."""
    return np.ascontiguousarray(packed).view(np.int16).reshape(packed.shape + (4,))[..., :3]


SENTINEL = int(pack(_BIG, _BIG, _BIG))


def _apply_neighbour_slice(geo, S, D, S_nb):
    """Relax every interior voxel against the same (y, x) voxel of an adjacent slice."""
    idx = geo.inner_idx
    c = S_nb[idx]
    d = geo.dist(c, geo.P[idx])
    better = d < D[idx]
    bi = idx[better]
    S[bi] = c[better]
    D[bi] = d[better]


def _relax(geo, S0, D0, layers, S_nb=None):
    """Solve a system of sweep layers exactly by dirty-set relaxation.

    ``layers``: list of (base, [(source, offset_name), ...]); base/source are layer numbers,
    -1 for the input (S0, D0), or -2 for ``S_nb``, the finished adjacent slice (offset
    "z": the same (y, x)). Returns the (S, D) arrays of every layer.
    """
    n = len(layers)
    S = [S0.copy() for _ in range(n)]
    D = [D0.copy() for _ in range(n)]
    if S_nb is not None:
        # Any start converges to the same (unique) solution; starting from the adjacent
        # slice's sites, which most voxels end up with, leaves far fewer changes to chase.
        for l in range(n):
            _apply_neighbour_slice(geo, S[l], D[l], S_nb)
    srcS = lambda i: (S0 if i == -1 else S_nb) if i < 0 else S[i]
    srcD = lambda i: D0 if i < 0 else D[i]
    deps = [[] for _ in range(n)]  # layer -> [(dependent layer, offset)]
    for l, (base, cands) in enumerate(layers):
        if base >= 0:
            deps[base].append((l, 0))
        for src, name in cands:
            if src >= 0:
                deps[src].append((l, geo.off[name]))
    pending = [[geo.inner_idx] for _ in range(n)]
    while any(pending):
        for l, (base, cands) in enumerate(layers):
            if not pending[l]:
                continue
            full = any(part is geo.inner_idx for part in pending[l])
            idx = geo.inner_idx if full else _dedupe(pending[l], geo)
            pending[l] = []
            if idx.size == 0:
                continue
            if full:  # every voxel: shifted views instead of gathers
                at = geo.interior_view
                bS, bD, Pi, old = at(srcS(base)), at(srcD(base)), at(geo.P), at(S[l])
                cand = lambda src, name: at(srcS(src), *geo.dyx[name])
            else:
                bS, bD, Pi, old = srcS(base)[idx], srcD(base)[idx], geo.P[idx], S[l][idx]
                cand = lambda src, name: srcS(src)[idx + geo.off[name]]
            for src, name in cands:
                c = cand(src, name)
                d = geo.dist(c, Pi)
                better = d < bD
                bD = np.minimum(bD, d)
                bS = np.where(better, c, bS)
            ch = bS != old
            if not ch.any():
                continue
            ci = idx[np.flatnonzero(ch)] if full else idx[ch]
            S[l][ci] = bS[ch]
            D[l][ci] = bD[ch]
            for dep, o in deps[l]:
                pending[dep].append(ci - o)
    return S, D


def _dedupe(parts, geo):
    """Unique interior indices from a list of index arrays (order does not matter)."""
    if len(parts) == 1:
        idx = parts[0]  # one source: already unique
    else:
        idx = np.concatenate(parts)
        order = np.arange(idx.size)
        geo.slot[idx] = order  # the last writer of each index wins ...
        idx = idx[geo.slot[idx] == order]  # ... and is the one kept
    return idx[geo.interior[idx]]


# Corner sweeps: the in-slice candidates of each pass (the z candidate is applied first).
_VCVDT = {
    "forward": [["-x", "-y"], ["+x", "+y"]],
    "backward": [["+x", "+y"], ["-x", "-y"]],
}
_VCVDT8 = {
    "forward": [["-x", "-y"], ["+x", "-y"], ["+x", "+y"], ["-x", "+y"]],
    "backward": [["+x", "+y"], ["-x", "+y"], ["-x", "-y"], ["+x", "-y"]],
}


def _chain(passes):
    """Consecutive corner sweeps: each layer starts from the previous one's result."""
    return [(i - 1, [(i, name) for name in names]) for i, names in enumerate(passes)]


def _initial(surface, geo, z0=0):
    """Padded per-slice site and distance arrays: surface voxels are their own sites."""
    nz = surface.shape[0]
    S = np.full((nz, geo.M), SENTINEL, dtype=np.int64)
    D = np.full((nz, geo.M), np.inf, dtype=np.float32)
    zz, yy, xx = np.nonzero(surface)
    flat = (yy + 1) * geo.W + (xx + 1)
    S[zz, flat] = pack(zz + z0, yy, xx)
    D[zz, flat] = 0.0
    return S, D


def _sweep_volume(S, D, geo, masks):
    """The VCVDT family: forward (z up) then backward (z down) over a full vector volume."""
    nz = S.shape[0]
    fwd, bwd = _chain(masks["forward"]), _chain(masks["backward"])
    # The first pass of each direction also takes the adjacent slice's site, last.
    fwd_z = [(fwd[0][0], fwd[0][1] + [(-2, "z")])] + fwd[1:]
    bwd_z = [(bwd[0][0], bwd[0][1] + [(-2, "z")])] + bwd[1:]
    for z in range(nz):
        geo.set_z(z)
        Ss, Ds = _relax(geo, S[z], D[z], fwd_z if z > 0 else fwd, S[z - 1] if z > 0 else None)
        S[z], D[z] = Ss[-1], Ds[-1]
    for z in range(nz - 1, -1, -1):
        geo.set_z(z)
        last = z == nz - 1
        Ss, Ds = _relax(geo, S[z], D[z], bwd if last else bwd_z, None if last else S[z + 1])
        S[z], D[z] = Ss[-1], Ds[-1]


# EVDT halves as layer systems: a (x-up row pass), f (x-down), g (the column pass).
_EVDT_A = [(-1, [(1, "-y"), (0, "-x")]), (0, [(1, "+x")]), (1, [(2, "+y")])]
_EVDT_B = [(-1, [(1, "+y"), (0, "+x")]), (0, [(1, "-x")]), (1, [(2, "-y")])]


def _evdt_volume(S, D, geo, surface):
    """EVDT in place: half A into (S, D), then half B slice by slice, merged as it goes.

    Half B starts again from the bare surface, rebuilt per slice, so the two halves need
    one full volume between them rather than two.
    """
    nz = S.shape[0]
    for z in range(nz):
        geo.set_z(z)
        if z > 0:
            _apply_neighbour_slice(geo, S[z], D[z], S[z - 1])
        Ss, Ds = _relax(geo, S[z], D[z], _EVDT_A)
        S[z], D[z] = Ss[-1], Ds[-1]
    prev = None
    for z in range(nz - 1, -1, -1):
        geo.set_z(z)
        Sb, Db = _initial(surface[z:z + 1], geo, z)
        Sb, Db = Sb[0], Db[0]
        if prev is not None:
            _apply_neighbour_slice(geo, Sb, Db, prev)
        Ss, Ds = _relax(geo, Sb, Db, _EVDT_B)
        prev = Ss[-1]
        keep_b = Ds[-1] < D[z]
        S[z] = np.where(keep_b, Ss[-1], S[z])
        D[z] = np.where(keep_b, Ds[-1], D[z])


VECTOR_METHODS = ("evdt", "vcvdt", "vcvdt8")


def _run(surface, spacing, method):
    if method not in VECTOR_METHODS:
        raise ValueError(f"method must be one of {VECTOR_METHODS}, got {method!r}")
    if max(surface.shape) > _BIG // 2:
        raise ValueError(f"vector transforms support up to {_BIG // 2} voxels per axis, got shape {surface.shape}")
    nz, ny, nx = surface.shape
    geo = _Slice(ny, nx, spacing)
    S, D = _initial(surface, geo)
    if method == "evdt":
        _evdt_volume(S, D, geo, surface)
    else:
        _sweep_volume(S, D, geo, _VCVDT if method == "vcvdt" else _VCVDT8)
    S = S.reshape(nz, ny + 2, nx + 2)[:, 1:-1, 1:-1]
    D = D.reshape(nz, ny + 2, nx + 2)[:, 1:-1, 1:-1]
    return S, D


def vector_sites(surface, spacing, method):
    """Run a vector DT from boolean ``surface`` voxels.

    Returns (sites, d2): ``sites`` (nz, ny, nx, 3) int16 nearest-site coordinates found,
    (-1, -1, -1) where none was; ``d2`` float32 squared world distances, inf where none.
    """
    S, D = _run(surface, spacing, method)
    none = S == SENTINEL
    sites = unpack(S).copy()
    sites[none] = -1
    d2 = np.where(none, np.float32(np.inf), D)
    return sites, d2


def vector_distance(surface, spacing, method):
    """Distances (float32, world units) of a vector DT; inf where no surface was found."""
    S, D = _run(surface, spacing, method)
    out = np.sqrt(D)
    for z in range(out.shape[0]):  # slice by slice: no full-size boolean temporary
        out[z][S[z] == SENTINEL] = np.inf
    return out
