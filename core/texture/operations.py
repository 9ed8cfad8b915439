"""Texture operations (the paper's DMFs, eq. 2), each declared once in ``OPS``.

An operation states its parameters (``core.plugin.Param``: default, range, how lengths
scale to world units), its stage, its evaluation and what it means for the renderer:

* ``stage`` "position": it moves the point at which the object is looked up (the paper's
  "noise added to p"); ``evaluate(st, q, ctx) -> q``. Position steps run first, in order.
* ``stage`` "density": it reshapes the density after eq. 14; ``evaluate(st, D, ctx) -> D``.
* ``box(st) -> (lo, hi)``: the per-axis range of the offset q - p it can make (empty-space
  skipping); offsets of successive steps add. ``bound(st)``: the largest distance it can
  move a point or, for a density step, reach beyond the surface without moving lookups
  (fur's filaments; ``core.texture.surface_reach``): the field's band. ``exact(st)``: the distance
  from the surface up to which it reads the distance field directly (fur's filaments).
  ``finest(st)``: the voxel size that resolves what it makes (a baked volume's voxels).
  ``solid(st)``: whether D = 1 stays 1 (a bake leaves the hidden depths unevaluated).
* ``split(st, q, ctx, first)``, for a position step: the step in two parts (see
  ``_warp_split``), so a sampler can drop points the rest cannot bring into the object.
  ``keeps_zero``, for a density step: D = 0 stays 0 (then such a drop is exact).
  ``gradient``: it reads ``ctx.gradient`` at p (the sampler then looks the distance and
  the gradient up together, and a bake finds them on its lattice).
* ``cells(st, nodes, corners, widths, ctx)``, for a position step: bounds on the offset it
  gives every point of each cell of a lattice (``_warp_cells``), from its values at the
  cells' corners: the empty-space skipping of ``core.render.skip.fine``.

``ctx`` carries ``p`` (the sample points), ``seed``, ``index`` (the step's position in the
chain), ``distance(points)`` and ``gradient(points)`` of the object's field. To add an
operation, ``register(Op(...))`` (here or in your own module); validation, world scaling,
bounds, preset overrides, the command line's ``--param`` and the add-on's panel rows,
properties and user presets follow from its declaration. Parameters listed in ``shared``
are the ones a preset override (and a panel row) sets, keyed by the operation: ``warp``'s
``frequency`` is ``{"warp": {"frequency": 3}}`` in a texture, ``warp.frequency`` on the
command line and ``ops.warp.frequency`` in the add-on.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import dmf
from ..plugin import Param, Registry
from .noise import NOISE_CURVATURE, NOISE_PEAK, hash01, noise, octave_noise, octave_peak, octave_sum, octave_weights

AXES = {"x": 0, "y": 1, "z": 2}
WARP_KINDS = ("noise", "turbulence", "fractal")


def _zero(_st):
    return np.zeros(3), np.zeros(3)


@dataclass(frozen=True)
class Op:
    name: str
    params: dict
    stage: str
    evaluate: object
    box: object = _zero
    bound: object = lambda st: 0.0
    exact: object = lambda st: 0.0
    finest: object = lambda st: np.inf
    solid: object = lambda st: True
    split: object = None
    cells: object = None
    keeps_zero: bool = False
    gradient: bool = False  # it reads the field's gradient at p (``ctx.gradient``: fur's normals)
    doc: str = ""
    shared: tuple = field(default=())  # parameters a preset override sets on every such step


STAGES = ("position", "density")
UI_KINDS = ("number", "int", "bool", "choice", "vec3")  # what a panel row can show


def _complete(name, op):
    if name != op.name:
        raise ValueError(f"texture operation {op.name!r} registered as {name!r}")
    if op.stage not in STAGES:
        raise ValueError(f"texture operation {name!r}: stage must be one of {STAGES}, got {op.stage!r}")
    if not callable(op.evaluate):
        raise ValueError(f"texture operation {name!r} needs an evaluate function")
    for key in op.shared:
        if key not in op.params:
            raise ValueError(f"texture operation {name!r} shares {key!r}, which it does not declare")
        if op.params[key].kind not in UI_KINDS:
            raise ValueError(f"texture operation {name!r}: shared parameter {key!r} is a {op.params[key].kind}; "
                             f"presets and panels take {', '.join(UI_KINDS)}")


OPS = Registry("texture operation", complete=_complete)


def register(op):
    """Register an ``Op`` under its name: validation, world scaling, bounds, preset
    overrides (``{"preset": ..., "<op>": {"<param>": value}}``), the command line's
    ``--param`` and the add-on's panel then know it."""
    return OPS.register(op.name, op)


def unregister(name):
    OPS.unregister(name)


# ---- warp: noise, turbulence or fractal noise added to p (Fig. 4a-d) ----------------------

def _warp_peak(st):
    """Largest offset one warp step gives one component: amplitude times the noise's peak."""
    sum_peak = 1.0 if st["kind"] == "noise" else 2.0 - 2.0 ** (1.0 - np.ceil(st["octaves"]))  # 1, 1/2, ...
    return st["amplitude"] * NOISE_PEAK * sum_peak


def _warp_axes(st):
    return [0, 1, 2] if st["axes"] == "xyz" else [AXES[st["axes"]]]


def _warp_box(st):
    lo, hi = np.zeros(3), np.zeros(3)
    peak = _warp_peak(st)
    for c in _warp_axes(st):
        if st["kind"] == "turbulence":  # a sum of |noise|: one-sided
            lo[c] += min(0.0, st["sign"] * peak)
            hi[c] += max(0.0, st["sign"] * peak)
        else:
            lo[c] -= abs(st["sign"]) * peak
            hi[c] += abs(st["sign"]) * peak
    return lo, hi


def _warp_finest(st):
    """Half the top octave's wavelength (Nyquist's two voxels a cycle) for smooth noise and
    fractal sums; a quarter for turbulence, whose |noise| creases need more to keep."""
    top = st["frequency"] * (1.0 if st["kind"] == "noise" else 2.0 ** (np.ceil(st["octaves"]) - 1))
    per = 0.25 if st["kind"] == "turbulence" else 0.5
    return per / top if top > 0 and st["amplitude"] > 0 else np.inf


def _warp_lookups(st, p, ctx):
    """Per warped axis, the points its noise is looked up at (decorrelated axes and steps):
    at time t the noise domain has moved by the flow, p - v t."""
    t = getattr(ctx, "time", 0.0)
    moved = p - np.asarray(st["flow"]) * t if t and any(st["flow"]) else p
    return {c: moved * st["frequency"] + np.array([17.1, 43.7, 91.3]) * (c + 1 + 3 * ctx.index)
            for c in _warp_axes(st)}


_NOISE_DRIFT = np.array([0.6, -0.48, 0.64])  # plain noise's one octave drifts this way (unit length)


def _drift(st, ctx):
    """How far (noise cells) the warp's pattern has evolved at the context's time."""
    return st["evolve"] * getattr(ctx, "time", 0.0)


def _warp(st, p, ctx):
    a = st["amplitude"] * st["sign"]
    out = p.copy()
    drift = _drift(st, ctx)
    for c, q in _warp_lookups(st, p, ctx).items():
        if st["kind"] == "noise":
            n = noise(q + drift * _NOISE_DRIFT if drift else q, ctx.seed, np.float32)
        else:
            n = octave_sum(q, st["octaves"], ctx.seed, np.float32, st["kind"] == "turbulence", drift=drift)
        out[:, c] += a * n
    return out


SUM_MARGIN = 1e-5  # float32 rounding of an octave sum, far above its worst case (about 1e-6)


def _warp_split(st, p, ctx, first):
    """A turbulence or fractal warp in two parts: its first ``first`` octaves now, the rest
    where asked. Returns (q so far, lo, hi, finish): the whole warp's q lies in q so far +
    [lo, hi] (per-axis world offsets, bounding the rest's octaves), and ``finish(rows)``
    gives it at those rows, bit for bit what ``_warp`` gives. None if nothing would be left."""
    if st["kind"] == "noise" or np.ceil(st["octaves"]) <= first:
        return None
    a = st["amplitude"] * st["sign"]
    absolute = st["kind"] == "turbulence"
    lookups = _warp_lookups(st, p, ctx)
    drift = _drift(st, ctx)
    sums = {c: octave_sum(q, st["octaves"], ctx.seed, np.float32, absolute, stop=first, drift=drift)
            for c, q in lookups.items()}
    out = p.copy()
    lo, hi = np.zeros(3), np.zeros(3)
    rest = octave_peak(st["octaves"], first) + SUM_MARGIN
    for c, s in sums.items():
        out[:, c] += a * s
        ends = a * np.array([-SUM_MARGIN if absolute else -rest, rest])  # turbulence's rest is >= 0
        lo[c], hi[c] = ends.min(), ends.max()

    def finish(rows):
        q = np.take(p, rows, axis=0)  # (n, 3) rows: take is 2-4x NumPy 1.26's fancy indexing
        for c, look in lookups.items():
            q[:, c] += a * octave_sum(np.take(look, rows, axis=0), st["octaves"], ctx.seed, np.float32, absolute,
                                       start=first, total=sums[c][rows], drift=drift)
        return q
    return out, lo, hi, finish


def _warp_cells(st, nodes, corners, widths, ctx):
    """Per cell of a lattice: (lo, hi), each (cells, 3), bounding the offset this warp gives
    any point of the cell. ``nodes`` (n, 3) are the cells' corners (world points),
    ``corners(values at nodes) -> (min, max)`` over each cell's eight (``corners.count``
    cells), ``widths`` the cells' world size (x, y, z).

    Noise is C2 with |d2n/dx_i^2| <= ``NOISE_CURVATURE`` = M, so over a cell of widths w (in
    noise units) it lies within M/8 sum_i w_i^2 of the trilinear blend of its corners (the
    linear interpolation error bound h^2 M / 8, per axis of the tensor product; the blend
    lies between the corners' least and largest). An octave i of frequency f has w_i =
    widths f 2^i: each octave is bounded so while that margin stays below half the noise's
    peak, the finer ones by their peak (``octave_peak``), as ``_warp_split`` does. Values are
    found in float32 as ``_warp`` finds them, so ``SUM_MARGIN`` covers both roundings.
    """
    a = st["amplitude"] * st["sign"]
    lo, hi = np.zeros((corners.count, 3)), np.zeros((corners.count, 3))
    absolute = st["kind"] == "turbulence"
    weights = [1.0] if st["kind"] == "noise" else octave_weights(st["octaves"])
    drift = _drift(st, ctx)
    w2 = float(np.sum((np.asarray(widths, dtype=np.float64) * st["frequency"]) ** 2))
    for c, look in _warp_lookups(st, nodes, ctx).items():
        s_lo = s_hi = 0.0
        used = 0
        for i, weight in enumerate(weights):
            slack = NOISE_CURVATURE / 8 * w2 * 4.0 ** i + SUM_MARGIN
            if slack > NOISE_PEAK / 2:
                break
            if st["kind"] == "noise":
                v = noise(look + drift * _NOISE_DRIFT if drift else look, ctx.seed, np.float32)
            else:
                v = octave_noise(look, i, ctx.seed, np.float32, drift)
            n_lo, n_hi = corners(v)
            n_lo = np.maximum(n_lo - slack, -NOISE_PEAK)
            n_hi = np.minimum(n_hi + slack, NOISE_PEAK)
            if absolute:
                n_lo, n_hi = np.where(n_lo * n_hi <= 0, 0.0, np.minimum(abs(n_lo), abs(n_hi))), \
                    np.maximum(abs(n_lo), abs(n_hi))
            s_lo, s_hi = s_lo + weight * n_lo, s_hi + weight * n_hi
            used += 1
        rest = NOISE_PEAK * sum(weights[used:]) + SUM_MARGIN
        s_lo, s_hi = s_lo - (SUM_MARGIN if absolute else rest), s_hi + rest
        lo[:, c], hi[:, c] = np.minimum(a * s_lo, a * s_hi), np.maximum(a * s_lo, a * s_hi)
    box_lo, box_hi = _warp_box(st)  # the whole warp's range holds here too (turbulence's sum is >= 0)
    return np.maximum(lo, box_lo), np.minimum(hi, box_hi)


register(Op("warp", {
    "kind": Param("noise", kind="choice", choices=WARP_KINDS),
    "amplitude": Param(0.1, 0, 1e6, world="length", doc="largest offset, texture units", soft=(0, 2)),
    "frequency": Param(1.0, 0, 1e6, world="inverse", doc="noise cycles per texture unit", soft=(0, 64)),
    "octaves": Param(4, 1, 24, doc="turbulence or fractal octaves; fractional ones blend in", soft=(1, 12)),
    "axes": Param("xyz", kind="choice", choices=("xyz", "x", "y", "z")),
    "sign": Param(1.0, -1, 1),
    # Time (scene seconds): neither changes how far the warp can move a point, so the field's
    # reach and the skip bound hold at every frame.
    "flow": Param((0.0, 0.0, 0.0), kind="vec3", world="length", label="Flow",
                  doc="texture units per second (x, y, z) the noise pattern moves: flames rise with it"),
    "evolve": Param(0.0, 0, 1e3, label="Evolve", soft=(0, 8),
                    doc="noise cells per second the pattern changes by, with no net drift (flicker)"),
}, "position", _warp, box=_warp_box, split=_warp_split, cells=_warp_cells,
    bound=lambda st: _warp_peak(st) * np.sqrt(3 if st["axes"] == "xyz" else 1), finest=_warp_finest,
    shared=("frequency", "amplitude", "octaves", "flow", "evolve"),
    doc="noise (Fig. 4a), turbulence (fire, 4d) or fractal noise (4c) added to p; one axis: melting (4b)"))


# ---- density shaping: bias, gain (eqs. 4-5), Schlick's forms, a scale ---------------------

def _shaping(name, key, fn, doc):
    register(Op(name, {key: Param(lo=0, hi=1)}, "density", lambda st, D, ctx: fn(st[key], D), keeps_zero=True,
                doc=doc))


_shaping("bias", "b", dmf.bias, "D^(ln b / ln 1/2), eq. 4")
_shaping("gain", "g", dmf.gain, "two bias curves, eq. 5")
_shaping("schlick_bias", "a", dmf.schlick_bias, "Schlick's rational bias")
_shaping("schlick_gain", "a", dmf.schlick_gain, "Schlick's rational gain")
register(Op("scale", {"k": Param(lo=0, hi=1e6)}, "density",
            lambda st, D, ctx: np.clip(D * st["k"], 0.0, 1.0), solid=lambda st: st["k"] >= 1, keeps_zero=True,
            doc="D times k, clamped"))


# ---- sine bands ---------------------------------------------------------------------------

def _sine(st, D, ctx):
    s = np.sin(2 * np.pi * (st["frequency"] * ctx.p[:, AXES[st["axis"]]] + st["phase"]))
    return D * (1.0 - st["depth"] * (1.0 - s) / 2.0)


register(Op("sine", {
    "axis": Param("z", kind="choice", choices=tuple(AXES)),
    "frequency": Param(1.0, 0, 1e6, world="inverse"),
    "depth": Param(0.5, 0, 1),
    "phase": Param(0.0, -1e6, 1e6, doc="in turns: 0.25 makes it a cosine"),
}, "density", _sine, finest=lambda st: 0.25 / st["frequency"] if st["frequency"] > 0 else np.inf,
    solid=lambda st: st["depth"] == 0, keeps_zero=True, doc="bands: D *= 1 - depth (1 - sin) / 2"))


# ---- curled fur (Fig. 4e) -------------------------------------------------------------------

def fur_reach(st):
    """How far a fur step's filaments reach from the surface."""
    return st["length"] + st["radius"]


# Radii beyond which a filament's Gaussian (below e**-16, 1.1e-7 of its peak) is zero: the space
# between filaments then has no density, so it takes no colour or normals and the march's
# lattice passes it (``core.render.march``); the image changes by less than 1e-6.
FUR_CUT = 4.0


def _fur_roots(base, lam, seed):
    """The roots of the 2 x 2 x 2 cells from each ``base`` cell (three int64 columns x, y, z),
    relative to the least corner ``lo * lam`` of the cells: (a list of 8 (x, y, z) column
    triples, one per corner; ``lo``).

    Each cell's root is its corner plus ``hash01`` of the cell, in units of ``lam``.
    Points close together share their cells, so when the box of cells is no bigger than
    the points are many each cell is hashed once and the corners gather from that table.
    (Columns, not (n, 3) rows: NumPy reduces a column 4x faster than an axis of rows.)
    """
    lo = np.array([c.min() for c in base])
    dims = np.array([c.max() for c in base]) - lo + 2
    local = [c - k for c, k in zip(base, lo)]
    if np.prod(dims.astype(np.float64)) <= max(len(base[0]), 4096):
        cells = np.stack(np.meshgrid(*[np.arange(k) for k in dims], indexing="ij"), axis=-1).reshape(-1, 3)
        table = (cells + hash01(cells + lo, seed)) * lam
        cols = [np.ascontiguousarray(table[:, i]) for i in range(3)]
        flat = (local[0] * dims[1] + local[1]) * dims[2] + local[2]
        return [[c.take(flat + (a * dims[1] + b) * dims[2] + e) for c in cols] for a, b, e in np.ndindex(2, 2, 2)], lo
    local = np.stack(local, axis=1)
    roots = [(local + corner + hash01(local + corner + lo, seed)) * lam for corner in np.ndindex(2, 2, 2)]
    return [[r[:, i] for i in range(3)] for r in roots], lo


def _fur(st, D, ctx):
    """Filaments grown along the normal from random surface roots.

    Roots: one random point R per cell of a lattice of pitch ``spacing`` (the 8 cells
    around the point's foot p - h n on the surface are searched), projected onto the
    tangent plane there. A filament rises along the normal n; with ``curl`` it winds round
    its root (an offset w in the tangent plane, radius growing with height h, ``curl``
    turns per unit length). Density is a Gaussian of the distance to the filament axis
    (``radius``), cut at ``FUR_CUT`` radii and tapering to 0 at ``length``.

    The axis point at height h is R - ((R - p) . n) n + w, so the squared distance to it
    is |v|^2 - (v . n)^2 with v = p - w - R: the tangential distance, in one pass per root.
    """
    p, seed = ctx.p, ctx.seed
    if not len(p):
        return D
    lam, L, rho, curl = st["spacing"], st["length"], st["radius"], st["curl"]
    grad = ctx.gradient(p)
    scale = 1.0 / np.maximum(np.sqrt(np.einsum("ij,ij->i", grad, grad)), 1e-12)
    n = [grad[:, i] * scale for i in range(3)]
    h = np.clip(np.nan_to_num(ctx.distance(p), nan=L), 0.0, None)
    # t1 = n x (x, or y where n is near x), normalised; t2 = n x t1
    near_x = np.abs(n[0]) >= 0.9
    zero = np.zeros(len(p))
    t1 = [np.where(near_x, -n[2], zero), np.where(near_x, zero, n[2]), np.where(near_x, n[0], -n[1])]
    scale = 1.0 / np.maximum(np.sqrt(t1[0] * t1[0] + t1[1] * t1[1] + t1[2] * t1[2]), 1e-12)
    t1 = [c * scale for c in t1]
    t2 = [n[1] * t1[2] - n[2] * t1[1], n[2] * t1[0] - n[0] * t1[2], n[0] * t1[1] - n[1] * t1[0]]
    ang = 2 * np.pi * curl * h
    wind = 0.5 * lam * np.minimum(h / L, 1.0)
    wc, ws = wind * np.cos(ang), wind * np.sin(ang)
    base = [np.floor((p[:, i] - h * n[i]) / lam - 0.5).astype(np.int64) for i in range(3)]
    corners, lo = _fur_roots(base, lam, seed)
    lo = lo * lam  # roots are relative to it, so no large coordinates cancel
    v = [p[:, i] - lo[i] - (wc * t1[i] + ws * t2[i]) for i in range(3)]
    vn = v[0] * n[0] + v[1] * n[1] + v[2] * n[2]
    best = np.full(len(p), np.inf)
    for r in corners:
        a, b, c = v[0] - r[0], v[1] - r[1], v[2] - r[2]
        along = vn - (r[0] * n[0] + r[1] * n[1] + r[2] * n[2])
        np.minimum(best, a * a + b * b + c * c - along * along, out=best)
    taper = np.clip(1.0 - h / L, 0.0, 1.0)
    near = np.flatnonzero(best < (FUR_CUT * rho) ** 2)
    strand = np.zeros(len(p))
    strand[near] = np.exp(-np.maximum(best[near], 0.0) / (rho * rho)) * taper[near]
    return np.maximum(D, strand)


register(Op("fur", {
    "spacing": Param(0.03, 1e-6, 10, world="length", doc="fur root spacing, texture units", soft=(1e-6, 0.5)),
    "length": Param(0.1, 1e-6, 10, world="length", doc="fur filament length, texture units", soft=(1e-6, 1)),
    "radius": Param(0.006, 1e-7, 10, world="length", doc="fur filament radius, texture units", soft=(1e-7, 0.1)),
    "curl": Param(0.0, -1e3, 1e3, world="inverse", doc="fur turns per texture unit of length", soft=(-50, 50)),
}, "density", _fur, bound=fur_reach, exact=fur_reach, finest=lambda st: st["radius"], gradient=True,
    shared=("spacing", "length", "radius", "curl"), doc="curled fur, Fig. 4e"))
