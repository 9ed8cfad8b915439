"""Baking a scene's hypertexture into voxel grids for a volume renderer (OpenVDB, Cycles).

The grids follow Blender's names for Volume objects (all float32, world space):

* ``density``: extinction per world unit, sigma * D, so a volume shader of density 1 gives
  the optical depth ``core.render.render`` marches;
* ``color``: the colour the marcher composites: the ramp colour of an emissive texture;
  for a lit one its shaded colour (``bake.lighting`` "baked", the default) or its unlit
  albedo ("scene": the volume renderer's lamps light it);
* ``emission`` (emissive textures, and lit ones with baked lighting): emitted light per
  world unit, colour times extinction. Over a segment of length t a renderer integrates
  E (1 - e^(-sigma t)) / sigma, which is then exactly the marcher's colour times
  alpha = 1 - e^(-sigma t). (Cycles' Principled Volume does not multiply emission by
  density, so it must read this grid, not ``color``.) Baked lighting exists because core
  shades density like a surface (Lambert on -grad D) while a renderer's fog scatters
  isotropically, several times darker: the "scene" bake is physically lit, not a copy.
* ``temperature`` (emissive textures): the flame's density D in [0, 1] (the ramp's input),
  for a Blackbody shader: the Principled Volume's Temperature times it is the temperature.
* ``velocity`` (textures that flow: fire): world units per second where there is density,
  the velocity the pattern moves at (``core.texture.chain.flow_velocity``), for a renderer's
  motion blur (Blender: the Volume's velocity grid, in seconds).

The bake has its own cubic voxels over the box where the textures can make D non-zero
(``Field.room``), so anisotropic scans bake like any other source. Their size is the
finest of the field's voxel, half the soft region's width and the texture's own lengths
(``core.texture.finest_length``: half the top octave's wavelength, a quarter for
turbulence, a fur strand's radius), unless the scene's ``bake.voxel_size`` sets it. It is
evaluated in slabs of ``LEAF`` planes, and only where the empty-space skipping bound allows
density and light can reach: deeper inside than an optical depth of ``HIDDEN_DEPTH`` the
texture is not evaluated but filled with its full density and no colour (``hidden_below``).
The memory a sparse grid would take is checked before anything is allocated.
"""
from __future__ import annotations

import os
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace

import numpy as np

from ..description import objects
from ..description.schema import validate
from ..field.build import world_textures
from ..field.grid import gradient, lattice_sample_gradient
from ..field.parallel import available_memory
from ..plugin import check
from ..render.frame import finest_detail, later, medium
from ..render.skip import bound_for
from ..texture.chain import flow_velocity, is_emissive, keeps_solid, move_bound
from ..texture.colour import LIGHT_PARAMS
from ..texture.sampler import reads_at_p

LEAF = 8  # OpenVDB's leaf nodes are 8^3 voxels: a leaf is stored whole once one voxel is active
CHANNELS = {"density": 1, "color": 3, "emission": 3, "temperature": 1, "velocity": 3}
HIDDEN_DEPTH = 12.0  # optical depth beyond which nothing is seen or lit: e^-12 = 6e-6
FAINT = 1e-6  # a voxel of less optical depth across is left empty (fur's Gaussians never reach 0)


@dataclass(frozen=True)
class BakeGrid:
    """Where the baked voxels lie: ``shape`` (nz, ny, nx), cubic ``voxel`` size, and the
    world position (x, y, z) of voxel (0, 0, 0)'s centre."""
    shape: tuple
    voxel: float
    origin: tuple

    def points(self, k0, k1):
        """World (x, y, z) centres of the voxels in planes k0 <= z index < k1, z-major."""
        nz, ny, nx = self.shape
        return self.points_at(k0, np.arange((k1 - k0) * ny * nx))

    def points_at(self, k0, flat):
        """World (x, y, z) centres of the voxels at z-major ``flat`` indices from plane k0."""
        _, ny, nx = self.shape
        idx = (flat % nx, flat // nx % ny, flat // (nx * ny) + k0)
        return np.stack([i * self.voxel + o for i, o in zip(idx, self.origin)], axis=-1)

    def axes(self, k0, k1):
        """The world x, y and z of the voxel centres in planes k0 <= z index < k1."""
        nz, ny, nx = self.shape
        return [np.arange(a, b) * self.voxel + o for (a, b), o in zip([(0, nx), (0, ny), (k0, k1)], self.origin)]

    @property
    def voxels(self):
        return int(np.prod(self.shape))


def bake_voxel(md, settings):
    """The bake's voxel size: the scene's ``bake.voxel_size``, else the finest of the field's
    voxel (the object's shape as the scene resolves it), half the soft region's width and
    the textures' finest lengths, divided by ``bake.detail``."""
    if settings["voxel_size"] > 0:
        return float(settings["voxel_size"])
    return finest_detail(md) / settings["detail"]


def layout(md, settings):
    """The ``BakeGrid`` of a medium: cubic voxels over its room, within its field's grid."""
    h = bake_voxel(md, settings)
    glo, ghi = md.field.grid.bounds()
    lo = np.maximum(np.asarray(md.field.room[0], dtype=np.float64), glo)
    hi = np.minimum(np.asarray(md.field.room[1], dtype=np.float64), ghi)
    n = np.maximum(np.ceil((hi - lo) / h).astype(np.int64) + 1, 1)  # (x, y, z)
    if float(np.prod(n.astype(np.float64))) > 2.0 ** 40:
        raise ValueError(f"bake.voxel_size {h:.4g} gives {n[0]} x {n[1]} x {n[2]} voxels: set a larger "
                         f"bake.voxel_size (the box is {np.round(hi - lo, 4).tolist()} world units)")
    centre = 0.5 * (lo + hi)
    origin = centre - 0.5 * (n - 1) * h  # centred on the room, so the box is covered evenly
    return BakeGrid(tuple(int(x) for x in n[::-1]), float(h), tuple(float(x) for x in origin))


def channels(emissive, glows, moving=False):
    """The grids a bake writes: ``glows`` (fire, or a lit texture with baked lighting) adds
    emission; ``emissive`` (fire) adds temperature; ``moving`` (a flowing texture) velocity."""
    return (["density", "color"] + (["emission"] if glows else []) + (["temperature"] if emissive else [])
            + (["velocity"] if moving else []))


def hidden_below(md):
    """(d*, sigma): a voxel whose field value is at most d* lies deeper than ``HIDDEN_DEPTH``.

    Every step keeps D = 1 (``keeps_solid``) and the position steps move a lookup by at most
    m, so D = 1 wherever d(p) <= r_inner - m, and extinction is at least sigma = the smallest
    opacity / (r_outer - r_inner). A point with d(p) <= r_inner - m - HIDDEN_DEPTH / sigma then
    has full density all round it for an optical depth of HIDDEN_DEPTH: light reaching it has
    been dimmed by e^-12. The trilinear field is within a cell diagonal above the distance
    (a lower bound inside, where the field is only that), hence that margin. -inf: none.
    """
    texs = world_textures(md.s, md.field.unit)
    sigma = min(t["opacity"] for t in texs) / (md.r_outer - md.r_inner)
    if not (sigma > 0 and all(keeps_solid(t) for t in texs)):
        return -np.inf, 0.0
    move = max(move_bound(t) for t in texs)
    diag = float(np.linalg.norm(md.field.grid.spacing))
    return md.r_inner - move - HIDDEN_DEPTH / sigma - diag, md.sigma


def live_leaves(md, bg):
    """Leaves (LEAF^3 voxel blocks) that may hold density other than the hidden core's.

    A leaf is empty when the skip bound at its centre exceeds its half diagonal (the bound
    is a distance, so 1-Lipschitz), and hidden whole (stored as one tile) when the field
    there lies that far, times sqrt 3 (the trilinear field's slope bound), below ``hidden_below``.
    """
    nl = [-(-s // LEAF) for s in bg.shape]
    c = np.stack(np.meshgrid(*[np.arange(k) for k in nl], indexing="ij"), axis=-1).reshape(-1, 3)
    centres = (c[:, ::-1] * LEAF + 0.5 * (LEAF - 1)) * bg.voxel + np.asarray(bg.origin)
    half = 0.5 * np.sqrt(3.0) * LEAF * bg.voxel
    live = md.skip(centres) <= half
    deep, _ = hidden_below(md)
    live &= ~(md.field.grid.sample(centres) <= deep - np.sqrt(3.0) * half)
    return int(np.count_nonzero(live)), int(np.prod(nl))


def check_memory(md, bg, names, settings, dense=False):
    """Refuse, before allocating, a bake of grids ``names`` that would not fit: a sparse
    grid stores every leaf that holds density whole; a dense one (``dense``) every voxel."""
    per_voxel = 4 * sum(CHANNELS[c] for c in names)
    if dense:
        need = bg.voxels * per_voxel
    else:
        live, _ = live_leaves(md, bg)
        need = live * LEAF ** 3 * per_voxel
    limit = settings["memory"] * (1 << 30) if settings["memory"] > 0 else 0.75 * available_memory()
    if need > limit:
        raise ValueError(f"the bake needs about {need / (1 << 30):.2f} GiB for {bg.shape[2]} x {bg.shape[1]} x "
                         f"{bg.shape[0]} voxels of {bg.voxel:.4g} but {limit / (1 << 30):.2f} GiB is allowed: "
                         f"set a larger bake.voxel_size, a lower bake.detail, or bake.memory")
    return need


@dataclass(frozen=True)
class Bake:
    """What a scene's bake is: its medium, its voxels, and which grids it writes."""
    md: object
    grid: BakeGrid
    emissive: bool  # the texture emits (fire): emission and temperature grids
    glows: bool  # the grids' light is emitted (fire, or baked lighting): an emission grid
    shade: dict | None = None  # baked lighting shaded on the grid: the scene's light
    velocity: tuple | None = None  # world units per second the texture flows at (None: still)
    at_p: tuple = ()  # the field's lookups the textures make at the voxels themselves (``reads_at_p``)

    @property
    def channels(self):
        return channels(self.emissive, self.glows, self.velocity is not None)


def prepare(scene, frame=None, field=None, cache=None, dense=False, progress=None):
    """The ``Bake`` of a scene, its memory checked (``check_memory``).

    Its medium is unlit (ambient 1, the field's normals: the albedo) unless a texture
    emits. Baked lighting of lit textures then shades that albedo as ``render`` does, but
    with normals -grad D from the baked density on the bake's own (finer) voxels, one
    evaluation a voxel instead of four (``_shade``). A scene mixing emissive and lit
    textures (fire over melt) bakes the marcher's own shaded colours instead.
    """
    scene = objects.single(scene, "a bake")
    s = validate(scene, frame)
    texs = [s["texture_resolved"]] + s["layers_resolved"]
    emissive = is_emissive(texs[0])
    glows = emissive or s["bake"]["lighting"] == "baked"
    lit = [not is_emissive(t) for t in texs]
    mixed = any(lit) and not all(lit)
    # The albedo (ambient 1, cheap field normals) wherever the grid shades or Blender's lamps
    # do; the scene's own light (None) for fire alone, or for a mix whose glow is baked.
    light = {**(s.get("light") or {}), "ambient": 1.0, "normals": "field"} if any(lit) and not (glows and mixed) \
        else None
    md = medium(scene, frame, field, cache, light=light, progress=progress)
    settings = md.s["bake"]
    md = replace(md, skip=bound_for(md, layout(md, settings).voxels))
    shade = check(LIGHT_PARAMS, s.get("light") or {}, "light") if glows and all(lit) else None
    v = flow_velocity(world_textures(md.s, md.field.unit)[0])
    at_p = tuple(k for k in ("distance", "gradient") if any(k in reads_at_p(t) for t in texs))
    bk = Bake(md, layout(md, settings), emissive, glows, shade, tuple(v.tolist()) if v.any() else None, at_p)
    check_memory(md, bk.grid, bk.channels, settings, dense)
    return bk


def _evaluate(bk, k0, k1, deep, full, chunk, where=None):
    """Planes k0 <= k < k1 of the bake grid, flat (z-major): (extinction, rgb, D), at the
    flat indices ``where`` (all if None) that the skip bound leaves, 0 elsewhere; and the
    field's gradient on all of them (n, 3) where the textures read it, else None.

    The lookups of the field the textures make at the voxels themselves (``reads_at_p``),
    and the depth test, are found on the planes' lattice at once (``lattice_sample_gradient``).
    """
    md, bg = bk.md, bk.grid
    axes = bg.axes(k0, k1)
    n = (k1 - k0) * bg.shape[1] * bg.shape[2]
    ext, D, rgb = np.zeros(n), np.zeros(n), np.zeros((n, 3))
    open_ = md.skip.lattice(axes).reshape(-1) <= md.skip.clear
    live = np.flatnonzero(open_ if where is None else open_[where])
    if where is not None:
        live = where[live]
    known, g = {}, None
    if bk.at_p or deep > -np.inf:
        d, g = lattice_sample_gradient(md.field.grid, axes, "gradient" in bk.at_p)
        d = d.reshape(-1)[live]
        g = None if g is None else g.reshape(-1, 3)
        if deep > -np.inf:
            hidden = d <= deep
            ext[live[hidden]], D[live[hidden]] = full, 1.0
            live, d = live[~hidden], d[~hidden]
        if "distance" in bk.at_p:
            known["distance"] = d
        if g is not None:
            known["gradient"] = g[live]
    pts = bg.points_at(k0, live)
    for j in range(0, len(live), chunk):
        sel = slice(j, j + chunk)
        res = md.sample(pts[sel], {k: v[sel] for k, v in known.items()}) if known else md.sample(pts[sel])
        e = res[2] if len(res) > 2 else md.sigma * res[0]
        on = e * bg.voxel > FAINT
        rows = live[sel]
        ext[rows], D[rows], rgb[rows] = np.where(on, e, 0.0), np.where(on, res[0], 0.0), np.where(on[:, None], res[1], 0.0)
    return ext, rgb, D, g


def _gradient_at(block, flat, h):
    """``np.gradient(block, h)`` (d/dx, d/dy, d/dz) at the z-major ``flat`` indices only:
    central differences inside, one-sided at the block's faces, 0 along an axis of one."""
    idx = np.unravel_index(flat, block.shape)
    strides = (block.shape[1] * block.shape[2], block.shape[2], 1)
    v = block.reshape(-1)
    g = np.zeros((len(flat), 3))
    for ax in range(3):
        n = block.shape[ax]
        if n == 1:
            continue
        lo, hi = np.maximum(idx[ax] - 1, 0), np.minimum(idx[ax] + 1, n - 1)
        g[:, 2 - ax] = (v[flat + (hi - idx[ax]) * strides[ax]] - v[flat - (idx[ax] - lo) * strides[ax]]) / ((hi - lo) * h)
    return g


def _shade(bk, rgb, grad, field_gradient):
    """Lambert shading of the albedo ``rgb`` with the normal -``grad`` (the baked density's
    gradient); where D is flat (a plateau) the field's own gradient stands in
    (``field_gradient(flat)``, at those voxels), as in ``render``, and where that vanishes
    too only ambient light is left."""
    light = bk.shade
    ldir = np.asarray(light["direction"], dtype=np.float64)
    ldir = ldir / np.linalg.norm(ldir)
    g = -grad
    flat = np.linalg.norm(g, axis=1) <= 1e-12
    if flat.any():
        g[flat] = field_gradient(flat)
    nrm = np.linalg.norm(g, axis=1, keepdims=True)
    n = np.where(nrm > 1e-12, g / np.where(nrm > 1e-12, nrm, 1.0), 0.0)
    lam = np.clip(n @ ldir, 0.0, 1.0)
    return rgb * (light["ambient"] + (1 - light["ambient"]) * lam)[:, None]


def _slab(bk, k0, deep, full, chunk):
    """One slab of ``LEAF`` planes from k0: {channel: float32 array (k, ny, nx[, 3])}.

    Shaded on the grid (``Bake.shade``), the baked density's central differences at its
    faces read the planes beyond them: those are evaluated only next to the voxels that
    hold density, since only those are shaded.
    """
    bg = bk.grid
    nz, ny, nx = bg.shape
    k1 = min(k0 + LEAF, nz)
    plane = ny * nx
    ext, rgb, D, lattice = _evaluate(bk, k0, k1, deep, full, chunk)
    if bk.shade is not None:
        on = np.flatnonzero(ext > 0)

        def beyond(k, at):  # plane k's D where the shaded voxels next to it read it
            d = np.zeros(plane)
            d[at] = _evaluate(bk, k, k + 1, deep, full, chunk, at)[2][at]
            return d
        below = on[on < plane] if k0 > 0 else on[:0]
        above = on[on >= (k1 - k0 - 1) * plane] - (k1 - k0 - 1) * plane if k1 < nz else on[:0]
        parts = ([beyond(k0 - 1, below)] if len(below) else []) + [D] + ([beyond(k1, above)] if len(above) else [])
        grad = _gradient_at(np.concatenate(parts).reshape(-1, ny, nx), on + plane * (len(below) > 0), bg.voxel)

        def field_gradient(flat):
            return lattice[on[flat]] if lattice is not None else gradient(bk.md.field.grid, bg.points_at(k0, on[flat]))
        rgb[on] = _shade(bk, rgb[on], grad, field_gradient)
    out = {"density": ext, "color": rgb}
    if bk.glows:
        out["emission"] = rgb * ext[:, None]
    if bk.emissive:
        out["temperature"] = D
    if bk.velocity is not None:
        out["velocity"] = np.where(ext[:, None] > 0, np.asarray(bk.velocity), 0.0)
    shape = (k1 - k0, ny, nx)
    return {c: v.astype(np.float32).reshape(shape + ((3,) if CHANNELS[c] == 3 else ())) for c, v in out.items()}


def slabs(bk, progress=None, chunk=1 << 17, workers=None):
    """Evaluate the bake slab by slab: yields (k0, {channel: float32 array (k, ny, nx[, 3])})
    in order of k0.

    Voxels the skip bound proves empty stay 0 without evaluating the texture; so do all
    channels wherever density is 0 or below ``FAINT`` across a voxel (a sparse grid leaves
    them inactive). Slabs are independent: ``workers`` threads (default: one per core, at
    most 4) evaluate them at once, as NumPy releases the GIL inside its array operations;
    at most two slabs per worker are held. ``progress(fraction)`` is called between slabs,
    here in the caller's thread, and may raise to stop (no more slabs are started).
    """
    md, bg = bk.md, bk.grid
    deep, full = hidden_below(md)
    starts = list(range(0, bg.shape[0], LEAF))
    workers = max(1, min(workers or os.cpu_count() or 1, 4, len(starts)))
    if progress is not None:
        progress(0.0)
    todo = deque(starts)
    with ThreadPoolExecutor(workers) as pool:
        pending = deque()
        try:
            while todo or pending:
                while todo and len(pending) < 2 * workers:
                    k0 = todo.popleft()
                    pending.append((k0, pool.submit(_slab, bk, k0, deep, full, chunk)))
                k0, fut = pending.popleft()
                yield k0, fut.result()
                if progress is not None:
                    progress(min(k0 + LEAF, bg.shape[0]) / bg.shape[0])
        finally:
            for _, fut in pending:
                fut.cancel()


def bake(scene, field=None, frame=None, cache=None, progress=None):
    """The hypertexture as dense voxel grids: (BakeGrid, {channel: float32 array}, info).

    Arrays are (nz, ny, nx) for ``density`` and ``temperature``, (nz, ny, nx, 3) for
    ``color`` and ``emission`` (see the module's notes for their units). For large bakes
    iterate ``slabs`` instead (the add-on writes them into sparse OpenVDB grids).
    """
    t0 = time.perf_counter()
    bk = prepare(scene, frame, field, cache, dense=True, progress=progress)
    md, bg = bk.md, bk.grid
    grids = {c: np.zeros(bg.shape + ((3,) if CHANNELS[c] == 3 else ()), np.float32) for c in bk.channels}
    for k0, part in slabs(bk, later(progress, md.done)):
        for c, a in part.items():
            grids[c][k0:k0 + len(a)] = a
    info = {"field_seconds": md.t_field, "bake_seconds": time.perf_counter() - t0 - md.t_field,
            "voxels": bg.voxels, "active": int(np.count_nonzero(grids["density"])), "grid": bg.shape,
            "voxel_size": bg.voxel, "emissive": bk.emissive, "glows": bk.glows, "velocity": bk.velocity}
    return bg, grids, info
