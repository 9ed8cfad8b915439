"""Empty-space skipping (Hart 1996, sphere tracing): how far from a point the density is surely 0.

Two bounds on the distance from p to anywhere D can be non-zero, each kept as a float32
grid on the field's cells and read at p's cell (``SkipBound``):

* ``coarse``: any offset a texture's steps can make, at every point (its displacement box).
* ``fine``: the offset a warp can make over each cell, from its noise at the cell's corners
  (``core.texture.operations.Op.cells``). A fire's turbulence reaches its peak in few
  places: where its first octaves are low, the lookups move less than the box says, and
  most of a flame's envelope is found empty; the cells it leaves marked are tested again
  as sub-cells (``Subcells``). It costs a pass over the cells near the surface per frame,
  so the march asks for it when the frame has rays to save (``bound_for``), and takes the
  larger of the two.
"""
from __future__ import annotations

import threading
from types import SimpleNamespace

import numpy as np

from ..field.cache import fingerprint
from ..field.distance.band import edt_squared_band
from ..field.grid import Grid, _window_min_axis, lattice_corner, swept_minimum
from ..field import processes
from ..field.parallel import THREADS, map_chunks
from ..texture.chain import displacement_box
from ..texture.operations import OPS

_MEMO_LOCK, _FINE_LOCK = threading.Lock(), threading.Lock()


class SkipBound:
    """``skip(points)``, or ``skip.lattice((x, y, z))`` on every point of an axis-aligned
    lattice at once (a bake's planes); ``outside`` off the field's grid. Read at its cell's
    lowest corner, it changes between two points by at most their distance plus ``slack``,
    a cell's diagonal (the march asks it no more often than that allows a jump). Where it
    exceeds ``clear`` (0 for a distance; less where the bound also marks which cells hold
    no density, ``fine``), D = 0 at the point itself. ``build() -> (Grid, Subcells or
    None)`` makes the bound's grid on first use (once, whatever the threads); with
    ``Subcells``, a point in a marked cell whose sub-cell holds no density reads 0 when
    asked at points (``__call__``, ``along``): D = 0 there too."""

    def __init__(self, build, slack, clear=0.0, outside=0.0):
        self._build, self.slack, self.clear, self.outside = build, slack, clear, outside
        self._grid = self._subcells = self._padded = None
        self._lock = threading.Lock()

    def grid(self):
        if self._grid is None:
            with self._lock:
                if self._grid is None:
                    self._grid, self._subcells = self._build()
        return self._grid

    def __call__(self, p):
        """The bound at world points p (n, 3): ``grid().corner(p, outside)``, except on the
        grid's far faces and within a cell beyond them, which read the smaller of their
        cell's value and ``outside`` (still a bound: either is one there)."""
        p = np.asarray(p, dtype=np.float64).reshape(-1, 3)

        def coordinate(a, scale, i):
            np.multiply(p[:, a], scale, out=i)
        return self._read(len(p), coordinate)

    def along(self, origins, dirs, t):
        """The bound at origins + t dirs (rays (n, 3) or one origin (1, 3), and n
        parameters), as ``__call__`` there, without forming the points."""
        def coordinate(a, scale, i):
            np.multiply(dirs[:, a], t, out=i)
            i *= scale
            i += origins[:, a] * scale
        return self._read(len(t), coordinate)

    def lattice(self, axes):
        return lattice_corner(self.grid(), axes, outside=self.outside)

    def fill(self, part, parts):
        """Find part ``part`` of ``parts`` of the sub-cells' marks here, the rest being found in
        other processes (``core.render.frame``'s forked tiles, each its part before marching)."""
        self.grid()
        if self._subcells is not None:
            self._subcells.fill(part, parts, threads=1)

    def settle(self, ok):
        """After the processes that ``fill``ed parts: their marks are all found (``ok``)."""
        if self._subcells is not None:
            self._subcells.settle(ok)

    def _read(self, n, coordinate):
        """The padded table (``_padded``) at the points whose world coordinate along axis a,
        times ``scale``, ``coordinate(a, scale, out)`` writes into out (n,)."""
        if self._padded is None:
            grid = self.grid()
            with self._lock:
                if self._padded is None:
                    self._padded = _padded(grid, self.outside, self._subcells)
        flat, scale, shift, top, strides, slots = self._padded
        at, axes = np.zeros(n), []
        for a in range(3):  # floor(index + 1) is the padded cell, clamped onto the pad
            i = np.empty(n)
            coordinate(a, scale[a], i)
            i -= shift[a]
            np.maximum(i, 0.0, out=i)  # NaN stays NaN here...
            np.minimum(i, top[a], out=i)
            axes.append(i)
            cell = np.floor(i)
            cell *= strides[a]
            at += cell
        np.fmax(at, 0.0, out=at)  # ...and reads the pad's first cell, as a point off the grid
        at = at.astype(np.intp)
        out = flat.take(at)
        if slots is not None:
            marked = np.flatnonzero(out <= self.clear)
            slot = slots.take(at.take(marked))
            inner = slot >= 0
            marked, slot = marked[inner], slot[inner]
            if marked.size:
                empty = ~self._subcells.holds(slot, [np.take(i, marked) for i in axes])
                out[marked[empty]] = 0.0
        return out


def _padded(grid, outside, subcells=None):
    """``SkipBound``'s lookup table: the grid's values with a layer of ``outside`` around them,
    its last layer of nodes (the far faces, lowest corners of no cell) lowered to the smaller
    of ``outside`` and the cell before, as a flat array; per world axis the map from a
    coordinate to its padded index (scale, shift), the last padded index and the strides; and
    with ``subcells``, each padded cell's slot among them (-1: none). A lookup is then a
    clamp and a floor per axis, with no test of which points are inside."""
    v = np.pad(grid.values, 1, constant_values=outside)
    for g in range(3):  # grid axis g: its far face reads as its last cell, or off the grid
        face, before = [slice(None)] * 3, [slice(None)] * 3
        face[g], before[g] = v.shape[g] - 2, v.shape[g] - 3
        v[tuple(face)] = np.minimum(v[tuple(before)], v.dtype.type(outside))
    scale = 1.0 / grid.spacing
    shift = grid.origin * scale - 1.0
    strides = np.array([v.shape[1] * v.shape[2], v.shape[2], 1], dtype=np.float64)
    top = np.array(v.shape, dtype=np.float64) - 1
    slots = None
    if subcells is not None:
        slots = np.full(v.size, -1, dtype=np.int32)
        slots[(subcells.cells + 1) @ strides.astype(np.intp)] = np.arange(len(subcells.cells), dtype=np.int32)
    return v.reshape(-1), scale[::-1].copy(), shift[::-1].copy(), top[::-1].copy(), strides[::-1].copy(), slots


class Subcells:
    """Which of the K**3 sub-cells of some grid cells (``cells`` (n, 3), z, y, x) may hold
    density (``marks`` (n * K**3,), sub-cell (jz, jy, jx) of cell i at i K**3 + (jz K + jy) K
    + jx), found by ``test(cells) -> (len(cells), K**3)`` on first need, all at once or a part
    a process (``fill``): until found a sub-cell reads as holding density, so a bound that
    reads marks another process is still writing (shared memory) is still a bound."""

    def __init__(self, cells, K, test, order):
        self.cells, self.K, self._test, self._order = cells, K, test, order
        n = len(cells) * K ** 3
        self.marks = processes.shared_array(n, dtype=bool) if processes.enabled() else np.empty(n, dtype=bool)
        self.marks[:] = True
        self._found = None  # None: not yet; "all"; or the part this process found (others find the rest)
        self._lock = threading.Lock()

    def fill(self, part=0, parts=1, threads=None):
        """Find the marks of part ``part`` of ``parts`` (cells split along the axis lookups move
        least along), unless found; with parts > 1 the others are found elsewhere."""
        with self._lock:
            if self._found is not None:
                return
            rows = np.array_split(self._order, parts)[part]
            self.marks.reshape(len(self.cells), -1)[rows] = self._test(self.cells[rows], threads)
            self._found = "all" if parts == 1 else part

    def settle(self, ok):
        """After the processes that shared ``fill``: all found (``ok``), or found again on next need."""
        with self._lock:
            if self._found != "all":
                self._found = "all" if ok else None

    def holds(self, slot, axes):
        """Whether the sub-cells of points in cells ``slot`` may hold density; ``axes`` are
        the points' (x, y, z) continuous indices (any whole-number shift: only their
        fractions are read)."""
        self.fill()
        K = self.K
        at = slot.astype(np.intp) * K ** 3
        for a, i in enumerate(axes):  # world axis a is grid axis 2 - a: weight K**a
            j = i - np.floor(i)
            j *= K
            np.floor(j, out=j)
            np.minimum(j, K - 1, out=j)  # a fraction just below 1 may round up to K
            at += j.astype(np.intp) * K ** a
        return self.marks.take(at)


def coarse(field, boxes, r_outer, reach_out=0.0):
    """The bound of any offset in the textures' displacement boxes, at every point.

    D(p) > 0 needs the trilinear field below r_outer at q = p + b for an offset b in the
    textures' displacement box B, so at a grid corner c of q's cell, which is exact there;
    d is 1-Lipschitz, so for |x - p| <= t some point of p + B (widened by a cell) lies within
    r_outer + t of the surface. ``swept_minimum`` G holds, at each voxel, the minimum of the
    field over that box widened by three cells in all (the cells of p, of p + b and of its
    nearest voxel), so every such point y has d(y) >= G - |h| (|h| the cell diagonal), at all
    corners of p's cell: G at one of them (the lowest, one lookup) bounds the jump, and
    t <= G(corner) - |h| - r_outer is safe. Density steps that read d at p itself and reach
    ``reach_out`` beyond the surface (fur) need d(p) < reach_out: subtracting it too keeps
    the jump safe. The grid of G minus all that is kept in float32, rounded down, so a
    query is one lookup; it is shared by every medium of the field (``field.memo``).
    """
    grid = field.grid
    key = (tuple(np.min([b[0] for b in boxes], axis=0)), tuple(np.max([b[1] for b in boxes], axis=0)))
    slack = float(np.linalg.norm(grid.spacing))
    below = r_outer + slack + reach_out

    def bound():  # G - below on the voxels, rounded down to float32 (so still a lower bound)
        if key not in field.memo:
            _keep(field.memo, "coarse kept", key, swept_minimum(grid, key[0], key[1]), COARSE_KEPT)
        G = field.memo[key]
        c = np.float32(below)
        if c < below:
            c = np.nextafter(c, np.float32(np.inf))
        return Grid(np.nextafter(G.values - c, np.float32(-np.inf)), G.spacing, G.origin)

    def build():
        with _MEMO_LOCK:  # threads (a bake's slabs, a march's halves) build it once
            if (key, below) not in field.memo:
                _keep(field.memo, "coarse kept", (key, below), bound(), COARSE_KEPT)
            return field.memo[(key, below)], None
    return SkipBound(build, slack)


COARSE_KEPT = 4  # coarse grids (swept minima, bounds) a field keeps: the last textures' few boxes
FINE_KEPT = 2  # fine grids a field keeps (each a float32 a voxel): a frame rendered again, and its bake


def _keep(memo, tag, key, value, count):
    """``memo[key] = value``, keeping only the last ``count`` keys stored under ``tag`` (the
    memo lives with the field's cache entry, across renders: texture edits and frames must
    not pile grids up)."""
    memo[key] = value
    kept = memo.setdefault(tag, [])
    kept.append(key)
    while len(kept) > count:
        memo.pop(kept.pop(0), None)


def refinable(texs):
    """Whether ``fine`` can bound these (world-scaled) textures: each one's density steps keep
    D = 0 (so D > 0 needs d(q) < r_outer), and some texture's first move offers ``cells``."""
    def first_move(t):
        return next((st for st in t["chain"] if OPS[st["op"]].stage == "position"), None)
    keeps = all(OPS[st["op"]].keeps_zero for t in texs for st in t["chain"] if OPS[st["op"]].stage == "density")
    return keeps and any((m := first_move(t)) is not None and OPS[m["op"]].cells is not None for t in texs)


FINE_FROM = 1 / 16  # queries per cell of a field's grid from which ``fine`` pays for its pass


def bound_for(md, queries):
    """The skip bound for ``queries`` rays meeting medium ``md``'s box (a march) or lattice
    points (a bake): the fine one where it pays for its pass (it saves samples along each;
    measured, a 256 x 256 frame of the default scene and a 480 x 270 one of the pawn break
    even, about a ray per 16 cells), else the coarse one."""
    if md.fine_skip is not None and queries >= FINE_FROM * md.field.grid.values.size:
        return md.fine_skip
    return md.skip


FINE_BAND = 8  # cell diagonals: how far the fine bound's distances are found (beyond: the band)


def fine(field, texs, r_outer, seed, time, coarse_bound):
    """A tighter ``SkipBound`` than ``coarse`` for textures whose first move bounds itself
    per cell (``refinable``), built on first use (``fine_grid``). Its cells that may hold
    density read minus a cell diagonal or less (-|h| (1 + 1e-6), rounded down); the others
    the larger of the coarse bound and their distance to those less a diagonal, so at least
    the smallest spacing less the diagonal: ``clear`` lies half a spacing below that, and
    off the grid it reads as a cell that may hold density (nothing is known there)."""
    h = field.grid.spacing
    diag = float(np.linalg.norm(h))
    key = ("fine", fingerprint([t["chain"] for t in texs]), float(r_outer), int(seed), float(time))

    def build():  # kept on the field for the last few frames asked: a frame rendered again, or baked, reuses it
        with _FINE_LOCK:  # not the coarse bound's lock, which its build takes
            if key not in field.memo:
                _keep(field.memo, "fine kept", key, fine_grid(field, texs, r_outer, seed, time, coarse_bound),
                      FINE_KEPT)
            return field.memo[key]
    return SkipBound(build, coarse_bound.slack, clear=float(h.min()) / 2 - diag, outside=_held(diag))



def _held(diag):
    """What ``fine_grid`` writes in cells that may hold density: below -diag despite rounding."""
    return float(np.nextafter(np.float32(-diag) * np.float32(1 + 1e-6), np.float32(-np.inf)))


def fine_grid(field, texs, r_outer, seed, time, coarse_bound, threads=None):
    """``fine``'s grid.

    For each texture, every cell's offsets lie in a box (the first move's ``Op.cells``,
    the later moves' displacement boxes added), so D > 0 in a cell needs the trilinear field
    below r_outer somewhere in the cell moved by that box, so at one of the grid's nodes
    there (the field is a blend of its cell's corners): a cell is empty where the least
    node value over that range is >= r_outer. The box is the cell's own along one axis, the
    one the texture moves lookups farthest along (a fire's z); along the other two the
    displacement box's. Cells beyond the grid are found too, as far as the box can bring a
    point in from (D = 0 where no lookup lands on the grid: ``soft_object``). Then from p
    in a cell, every point of a non-empty cell is at least the distance between the two
    cells' centres less one cell diagonal away: the exact distance transform of the
    non-empty cells (``edt_squared_band``, out to ``FINE_BAND`` diagonals) less the
    diagonal bounds the jump, and changes by at most a diagonal more than p moves, as the
    coarse bound does. Returns the bound's grid and its marked cells' ``Subcells`` (or None).
    """
    grid, old = field.grid, coarse_bound.grid()
    h = grid.spacing  # (z, y, x)
    plans = [_plan(t, grid, seed, time) for t in texs]
    glo = np.min([p.box[0] for p in plans], axis=0)  # index units, (z, y, x)
    ghi = np.max([p.box[1] for p in plans], axis=0)
    ext_lo = np.ceil(ghi - 1e-9).astype(int).clip(0)  # cells beyond the low faces a lookup can reach in from
    ext_hi = np.ceil(-glo - 1e-9).astype(int).clip(0)
    n = np.array(grid.shape)
    m = n - 1 + ext_lo + ext_hi  # cells of the extended lattice per axis
    V = np.asarray(grid.values, dtype=np.float32)
    limit = r_outer + 1e-6 * (1 + abs(r_outer))  # the trilinear blend rounds by far less
    # The cells the whole displacement box lets hold density: the same at every frame.
    key = ("fine cells", tuple(glo), tuple(ghi), limit)
    if key not in field.memo:
        _keep(field.memo, "fine cells kept", key, np.argwhere(_box_floor(V, ext_lo, m, _floor(glo), _ceil(ghi)) < limit),
              COARSE_KEPT)
    cells = field.memo[key]
    least = _least(grid, V, plans, cells, ext_lo, m, threads)
    hit = least < limit
    cells, least = cells[hit], least[hit]
    occupied = np.zeros(m, dtype=bool)
    occupied[tuple(cells.T)] = True
    diag = float(np.linalg.norm(h))
    dist = edt_squared_band(occupied, h, FINE_BAND * diag, root=True)
    inner = tuple(slice(int(a), int(a) + int(c) - 1) for a, c in zip(ext_lo, n))
    own = dist[inner] - np.float32(diag) * np.float32(1 + 1e-6)  # above the diagonal despite rounding
    out = np.array(old.values, dtype=np.float32, copy=True)
    body = out[:-1, :-1, :-1]  # a point's cell is read at its lowest corner: the last planes are never read
    np.maximum(body, np.nextafter(own, np.float32(-np.inf)), out=body)
    body[occupied[inner]] = _held(diag)  # not the coarse bound's, which may read higher: they are marked
    held = cells - ext_lo
    # Cells far inside the reach hold density in nearly every sub-cell (measured on the pawn's
    # fire: 99% of them beyond four cells): only the others are cut.
    shallow = np.all((held >= 0) & (held <= n - 2), axis=1) & (least >= limit - SUBCELL_DEPTH * float(h.min()))
    return Grid(out, old.spacing, old.origin), _subcells(grid, V, texs, seed, time, held[shallow], glo, ghi, limit,
                                                         threads)


def _least(grid, V, plans, cells, ext_lo, m, threads=None, slab=None):
    """For each of the extended lattice's ``cells`` (``fine_grid``), the least node value over
    the range its lookups can reach (the cell may hold density where that is below r_outer).
    The cells' corners' noise is found ``slab`` cells a task (default ``SLAB_CELLS``)."""
    n = np.array(grid.shape)
    k = cells - ext_lo  # grid cell indices (z, y, x), beyond the grid too
    slab = slab or SLAB_CELLS
    starts = list(range(0, len(k), slab))
    parts = map_chunks(lambda s: [_main_range(p, grid, k[s:s + slab]) for p in plans], starts, threads=threads)
    least = np.full(len(k), np.inf, dtype=np.float32)
    for i, p in enumerate(plans):
        n0 = np.concatenate([part[i][0] for part in parts]) if parts else np.zeros(0, int)
        n1 = np.concatenate([part[i][1] for part in parts]) if parts else np.zeros(0, int)
        lo, hi = _floor(p.box[0]), _ceil(p.box[1])
        lo[p.main], hi[p.main], mm, el = 0, -1, m.copy(), ext_lo.copy()
        mm[p.main], el[p.main] = n[p.main], 0  # along the main axis: the nodes themselves
        W = np.moveaxis(_box_floor(V, el, mm, lo, hi), p.main, 0)
        rest = np.delete(cells, p.main, axis=1)
        np.minimum(least, _run_floor(W, n0, n1, rest), out=least)
    return least


SUBCELLS = 2  # a cell that may hold density is looked at again as SUBCELLS**3 sub-cells
SUBCELL_DEPTH = 4  # cells: how far below r_outer a cell's least node value may lie and it still be cut


def _subcells(grid, V, texs, seed, time, held, glo, ghi, limit, threads=None):
    """``Subcells`` of the grid cells ``held`` (z, y, x; those ``fine_grid`` found may hold
    density): each cut into K**3 (K = ``SUBCELLS``) and the same test made on each, on the
    field's trilinear blend at the sub-cells' nodes (exact: on a sub-cell the blend is the
    trilinear blend of its corners) around them, where the warp's offsets over a smaller
    cell are bounded tighter, on first need (``Subcells.fill``). None if there are none."""
    if not len(held):
        return None

    def test(cells, threads=threads):
        return _subcell_marks(grid, V, texs, seed, time, cells, glo, ghi, limit, threads)
    axis = int(np.argmin(_ceil(ghi) - _floor(glo)))  # halves along it need the least margin
    return Subcells(held, SUBCELLS, test, np.argsort(held[:, axis], kind="stable"))


def _subcell_marks(grid, V, texs, seed, time, held, glo, ghi, limit, threads=None):
    """``_subcells``' test on the cells ``held``: (cells, K**3) booleans, True where a sub-cell
    may hold density."""
    K = SUBCELLS
    n = np.array(grid.shape)
    # The nodes any lookup from these cells can reach, a node more on each side (clamped: off
    # the grid, the blocks read as beyond it, as the whole grid's do).
    a0 = np.maximum(held.min(axis=0) + _floor(glo) - 1, 0)
    a1 = np.minimum(held.max(axis=0) + 1 + _ceil(ghi) + 1, n - 1)
    fine_v = _refined(V[a0[0]:a1[0] + 1, a0[1]:a1[1] + 1, a0[2]:a1[2] + 1], K)
    sub = Grid(fine_v, grid.spacing / K, grid.origin + a0 * grid.spacing)
    plans = [_plan(t, sub, seed, time) for t in texs]
    j = np.argwhere(np.ones((K, K, K), dtype=bool))  # (jz, jy, jx) in the order Subcells reads
    cells = (((held - a0) * K)[:, None, :] + j[None]).reshape(-1, 3)
    zero = np.zeros(3, dtype=int)
    # A task a thread, each a run of whole cells in order (z first): sub-cells share their
    # nodes with their neighbours' there, where small slabs would find each node three times.
    slab = -(-len(cells) // (threads or THREADS))
    least = _least(sub, fine_v, plans, cells, zero, np.array(fine_v.shape) - 1, threads, slab)
    return (least < limit).reshape(len(held), -1)


def _refined(V, K):
    """The trilinear blend of node values V at every 1/K of a node along each axis."""
    out = np.asarray(V, dtype=np.float64)
    t = np.arange(K) / K
    for axis in range(3):
        a = np.moveaxis(out, axis, 0)
        lo, hi = a[:-1], a[1:]
        mid = lo[:, None] * (1 - t)[None, :, None, None] + hi[:, None] * t[None, :, None, None]
        mid = mid.reshape((-1,) + a.shape[1:])
        out = np.moveaxis(np.concatenate([mid, a[-1:]]), 0, axis)
    low = out.astype(np.float32)
    # rounded up: one float32 step down, so the nodes stay a lower bound
    return np.nextafter(low, np.float32(-np.inf), out=low, where=low > out)


SLAB_CELLS = 1 << 15  # candidate cells a task: their corners' noise stays in cache


def _floor(x):
    return np.floor(np.asarray(x) - 1e-9).astype(int)


def _ceil(x):
    return np.ceil(np.asarray(x) + 1e-9).astype(int)


def _box_floor(V, ext_lo, m, lo, hi):
    """Per cell of the extended lattice (``m`` cells per axis, the grid's cell k at k +
    ``ext_lo``): the least of ``V`` over the nodes k + lo .. k + 1 + hi (per axis, whole
    numbers), +inf where none lies on the grid."""
    out = V
    for axis in range(3):
        before = int(ext_lo[axis] - lo[axis])
        after = int(m[axis] + 1 + hi[axis] - lo[axis] - before - out.shape[axis])
        pad = [(0, 0)] * 3
        pad[axis] = (max(before, 0), max(after, 0))
        a = np.pad(out, pad, constant_values=np.inf) if before > 0 or after > 0 else out
        sl = [slice(None)] * 3
        sl[axis] = slice(max(-before, 0), a.shape[axis] - max(-after, 0))
        out = _window_min_axis(a[tuple(sl)], axis, int(2 + hi[axis] - lo[axis]))
    return out


def _plan(tex, grid, seed, time):
    """How one texture's cells are bounded: its first move's ``cells`` and context (None if it
    has none), the box its later moves add, its whole displacement box (both in index units,
    z, y, x) and its main axis (the box's longest)."""
    moves = [(i, st) for i, st in enumerate(tex["chain"]) if OPS[st["op"]].stage == "position"]
    first = None
    lo, hi = np.zeros(3), np.zeros(3)
    for n_move, (i, st) in enumerate(moves):
        op = OPS[st["op"]]
        if n_move == 0 and op.cells is not None:
            first = (op, st, SimpleNamespace(seed=seed, index=i, time=time))
        else:
            a, b = op.box(st)
            lo, hi = lo + a, hi + b
    blo, bhi = displacement_box(tex)
    box = (blo[::-1] / grid.spacing, bhi[::-1] / grid.spacing)
    return SimpleNamespace(first=first, lo=lo[::-1] / grid.spacing, hi=hi[::-1] / grid.spacing, box=box,
                           main=int(np.argmax(box[1] - box[0] + 1e-12 * np.arange(3))))


_OFFSETS = np.array([(dz, dy, dx) for dz in (0, 1) for dy in (0, 1) for dx in (0, 1)])


class _Corners:
    """The min and max over each cell's eight corners of values given at the needed nodes
    (``ids`` (8, cells): a corner a row, so the reductions run along whole rows)."""

    def __init__(self, ids):
        self.ids, self.count = ids, ids.shape[1]

    def __call__(self, values):
        v = np.asarray(values, dtype=np.float64).take(self.ids)
        return v.min(axis=0), v.max(axis=0)


def _corner_nodes(k):
    """The nodes that are corners of cells ``k`` (z, y, x), each once, and each cell's eight
    as indices into them (8, k): marked on the cells' box of nodes."""
    base = k.min(axis=0)
    shape = tuple(k.max(axis=0) - base + 2)
    strides = np.array([shape[1] * shape[2], shape[2], 1])
    flat = (k - base) @ strides
    mark = np.zeros(int(np.prod(shape)), dtype=bool)
    corners = (_OFFSETS @ strides)[:, None] + flat
    mark[corners] = True
    index = np.cumsum(mark) - 1
    return np.argwhere(mark.reshape(shape)) + base, index[corners]


def _main_range(plan, grid, k):
    """The nodes (first, last) along the texture's main axis that lookups from grid cells
    ``k`` (z, y, x; beyond the grid too) can land between, clamped to the grid (first >
    last: none)."""
    a, lo, hi = plan.main, plan.lo[plan.main], plan.hi[plan.main]
    if plan.first is not None:
        op, st, ctx = plan.first
        nodes, ids = _corner_nodes(k)
        off_lo, off_hi = op.cells(st, grid.index_to_world(nodes), _Corners(ids), grid.spacing[::-1], ctx)
        lo = lo + off_lo[:, 2 - a] / grid.spacing[a]
        hi = hi + off_hi[:, 2 - a] / grid.spacing[a]
    n0 = np.maximum(k[:, a] + _floor(lo), 0)
    n1 = np.minimum(k[:, a] + 1 + _ceil(hi), grid.shape[a] - 1)
    return n0, n1


def _run_floor(W, n0, n1, rest):
    """min over W[n0 .. n1, rest] per row (W's axis 0 the run's): each run as two
    overlapping windows of a power of two, the window mins found by doubling, a level at a
    time (two copies of W alive); +inf where the run is empty."""
    out = np.full(len(n0), np.inf, dtype=np.float32)
    size = n1 - n0 + 1
    valid = size > 0
    level = np.zeros(len(n0), dtype=int)
    level[valid] = np.floor(np.log2(size[valid])).astype(int)
    top = int(level[valid].max()) if valid.any() else -1
    cur = W
    r1, r2 = rest[:, 0], rest[:, 1]
    for lv in range(top + 1):
        rows = np.flatnonzero(valid & (level == lv))
        if rows.size:
            a = cur[n0[rows], r1[rows], r2[rows]]
            b = cur[n1[rows] - (1 << lv) + 1, r1[rows], r2[rows]]
            out[rows] = np.minimum(a, b)
        if lv < top:
            w = 1 << lv
            cur = np.minimum(cur[:-w], cur[w:])
    return out
