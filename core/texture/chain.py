"""Hypertexture as data: a chain of texture operations (paper eq. 2) plus a colour model.

A texture is a plain dict::

    {"chain": [{"op": "warp", "kind": "turbulence", ...}, {"op": "bias", "b": 0.35}],
     "colour": {"model": "ramp", "stops": [[D, r, g, b], ...]}, "opacity": 8.0}

The operations and their parameters are declared in ``core.operations.OPS``; the colour
models in ``COLOURS`` here; the texture's own keys in ``TEXTURE_PARAMS``. Lengths are in
texture units (``core.fields.texture_unit``: by default the object's thickness) until
``to_world`` scales them. ``opacity`` is the optical depth across the soft region at D = 1,
so the look does not change with the object's size.
"""
from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from .noise import bozo
from .operations import OPS
from ..plugin import Param, check, to_world as _params_to_world
from .soft import soft_object

TEXTURE_PARAMS = {
    "opacity": Param(8.0, 0, 1e9, doc="optical depth across the soft region at D = 1"),
    "r_outer": Param(0.12, 1e-6, 10, doc="the soft region's outer radius, texture units"),
    "step": Param(1.0, 1e-3, 100, doc="the march step it asks for, in voxels"),
}
TEXTURE_KEYS = set(TEXTURE_PARAMS) | {"chain", "colour", "description"}


@dataclass(frozen=True)
class ColourModel:
    """``base(col, p, D, seed) -> rgb``; a lit model is then Lambert-shaded, an emissive one
    is the light itself (it emits, so a volume renderer must treat it as emission)."""
    params: dict
    base: object
    emissive: bool = False
    finest: object = lambda col: np.inf  # the voxel size that resolves its pattern


def _ramp(col, p, D, seed):
    s = np.asarray(col["stops"], dtype=np.float64)
    return np.stack([np.interp(D, s[:, 0], s[:, 1 + i]) for i in range(3)], axis=1) * col["emission"]


def _solid(col, p, D, seed):
    return np.broadcast_to(np.asarray(col["rgb"], dtype=np.float64), p.shape)


def _bozo(col, p, D, seed):
    idx = bozo(p * col["frequency"], seed, col["bands"])
    rgbs = col["rgbs"]
    return np.asarray(rgbs, dtype=np.float64)[np.minimum(idx, len(rgbs) - 1)]


COLOURS = {
    "ramp": ColourModel({"stops": Param(kind="data", doc="[[D, r, g, b], ...] by density"),
                         "emission": Param(1.0, 0, 1e6)}, _ramp, emissive=True),
    "solid": ColourModel({"rgb": Param((0.8, 0.8, 0.8), kind="vec3")}, _solid),
    "bozo": ColourModel({"rgbs": Param(kind="data", doc="one colour per band"),
                         "bands": Param((-0.15, 0.15), kind="data", doc="noise values between bands"),
                         "frequency": Param(1.0, 0, 1e6, world="inverse")}, _bozo,
                 finest=lambda col: 0.25 / col["frequency"] if col["frequency"] > 0 else np.inf),
}
DEFAULT_COLOUR = {"model": "solid"}
LIGHT_PARAMS = {
    "direction": Param((-0.4, -0.6, 0.7), kind="vec3", doc="towards the light"),
    "ambient": Param(0.25, 0, 1),
    "rgb": Param((1.0, 1.0, 1.0), kind="vec3"),
    "normals": Param("density", kind="choice", choices=("density", "field")),
}


def validate_texture(tex):
    """A checked copy of a texture dict, every default filled; ValueError names the step and key."""
    if not isinstance(tex, dict):
        raise ValueError(f"texture must be a dict, got {type(tex).__name__}")
    unknown = set(tex) - TEXTURE_KEYS
    if unknown:
        raise ValueError(f"texture: unknown key(s) {sorted(unknown)}; a chain texture takes {sorted(TEXTURE_KEYS)} "
                         f"(parameters such as frequency belong to its steps, or to a preset)")
    out = check(TEXTURE_PARAMS, tex, "texture")
    chain = tex.get("chain", [])
    if not isinstance(chain, list):
        raise ValueError("texture chain must be a list of steps")
    steps = []
    for i, st in enumerate(chain):
        where = f"texture chain step {i}"
        if not isinstance(st, dict) or "op" not in st:
            raise ValueError(f"{where}: each step must be a dict with an 'op'")
        if st["op"] not in OPS:
            raise ValueError(f"{where}: unknown op {st['op']!r}; known: {', '.join(OPS)}")
        steps.append(check(OPS[st["op"]].params, st, f"{where} ({st['op']})"))
    out["chain"] = steps
    col = tex.get("colour", DEFAULT_COLOUR)
    if not isinstance(col, dict) or col.get("model") not in COLOURS:
        got = col.get("model") if isinstance(col, dict) else col
        raise ValueError(f"texture colour model must be one of {', '.join(map(repr, COLOURS))}, got {got!r}")
    out["colour"] = check(COLOURS[col["model"]].params, col, f"texture colour ({col['model']})")
    return out


def to_world(tex, unit):
    """A checked texture with its lengths in world units (texture units times ``unit``)."""
    out = dict(tex)
    out["chain"] = [_params_to_world(OPS[st["op"]].params, st, unit) for st in tex["chain"]]
    out["colour"] = _params_to_world(COLOURS[tex["colour"]["model"]].params, tex["colour"], unit)
    return out


def is_emissive(tex):
    """Whether a checked texture's colour is emitted light (fire) rather than a lit albedo."""
    return COLOURS[tex["colour"]["model"]].emissive


def displacement_bound(tex):
    """Largest distance the steps can move a point or reach beyond the surface (sum over steps)."""
    return sum(OPS[st["op"]].bound(st) for st in tex["chain"])


def exact_reach(tex):
    """Distance from the surface up to which the steps read the distance field itself."""
    return max([OPS[st["op"]].exact(st) for st in tex["chain"]], default=0.0)


def finest_length(tex):
    """The voxel size that resolves a (world-scaled) texture: the smallest of its steps' and
    its colour model's ``finest`` (infinite when nothing in it has a length)."""
    own = [OPS[st["op"]].finest(st) for st in tex["chain"]]
    return float(min(own + [COLOURS[tex["colour"]["model"]].finest(tex["colour"])]))


def move_bound(tex):
    """Largest distance the position steps can move a lookup (the density steps move none)."""
    return sum(OPS[st["op"]].bound(st) for st in tex["chain"] if OPS[st["op"]].stage == "position")


def surface_reach(tex):
    """How far beyond the surface the density steps make D non-zero by reading the distance
    at the point itself (fur): an isotropic reach, added to the displacement box's."""
    return sum(OPS[st["op"]].bound(st) for st in tex["chain"] if OPS[st["op"]].stage == "density")


def keeps_solid(tex):
    """Whether every step keeps D = 1 at 1 (so the soft object's core stays full density)."""
    return all(OPS[st["op"]].solid(st) for st in tex["chain"])


def displacement_box(tex):
    """Per-axis range [lo, hi] (x, y, z) of the offset q - p that the steps can make.

    Tighter than ``displacement_bound`` where a warp moves one axis only, or one way only
    (turbulence is never negative, so fire's lookups all move down): empty-space skipping
    uses it (``core.grid.swept_minimum``). Offsets of successive steps add (a Minkowski sum).
    """
    lo, hi = np.zeros(3), np.zeros(3)
    for st in tex["chain"]:
        a, b = OPS[st["op"]].box(st)
        lo, hi = lo + a, hi + b
    return lo, hi


class _Lookups:
    """The field's distance and gradient at one array of points, each looked up once: the
    soft object, fur and shading all read them there. Other points are looked up afresh."""

    def __init__(self, p, distance, gradient):
        self.p, self._fns, self._got = p, {"distance": distance, "gradient": gradient}, {}

    def _at_p(self, key):
        if key not in self._got:
            self._got[key] = self._fns[key](self.p)
        return self._got[key]

    def distance(self, x):
        return self._at_p("distance") if x is self.p else self._fns["distance"](x)

    def gradient(self, x):
        return self._at_p("gradient") if x is self.p else self._fns["gradient"](x)

    def subset(self, key, mask, within=slice(None)):
        """``key`` at p[mask][within]: from what is known at p, else looked up there."""
        if key in self._got:
            return self._got[key][mask][within]
        return self._fns[key](self.p[mask][within])


SPLIT_OCTAVES = 2  # a last warp's octaves evaluated before points it cannot reach are dropped


def _finish_reachable(parts, look, lip, r_outer):
    """A split warp's (``Op.split``) q, finished only where its remaining octaves could bring
    it within r_outer: returns (q, d), d = inf at the points left unfinished (D = 0 there,
    exactly: see ``make_sampler``)."""
    q, lo, hi, finish = parts
    reach = look.distance(q + (lo + hi) / 2) - float(lip @ (hi - lo)) / 2  # the least d the rest can give
    rest = np.flatnonzero(~(reach >= r_outer + 1e-9 * (1 + abs(r_outer))))  # NaN: finish there
    d = np.full(len(q), np.inf)
    if rest.size:
        q[rest] = finish(rest)
        d[rest] = look.distance(q[rest])
    return q, d


def splits(tex):
    """Whether ``make_sampler`` can split the texture's last move (see there): its last
    position step offers ``split`` and every density step keeps D = 0."""
    chain = tex["chain"]
    moves = [st for st in chain if OPS[st["op"]].stage == "position"]
    return bool(moves) and OPS[moves[-1]["op"]].split is not None and all(
        OPS[st["op"]].keeps_zero for st in chain if OPS[st["op"]].stage == "density")


def make_sampler(tex, distance, gradient, r_inner, r_outer, light=None, seed=0, normal_step=None, lipschitz=None):
    """The sample function for ``march``: p -> (density, shaded rgb), for a checked texture.

    ``distance(points)`` gives the object's signed distance (NaN outside its grid);
    ``gradient(points)`` its gradient. ``lipschitz``, if given, bounds how fast
    ``distance`` changes along each world axis (x, y, z): |d(q + t e_i) - d(q)| <= L_i |t|.
    Then a chain whose last position step can be split (a turbulence or fractal warp,
    ``SPLIT_OCTAVES`` octaves first) and whose density steps keep D = 0 drops every point
    whose warp, whatever its remaining octaves add, stays beyond r_outer: the rest lies in
    a box [lo, hi], so d(q) >= d(q_mid) - sum_i L_i (hi_i - lo_i) / 2 over all of it, and
    where that is >= r_outer, D = 0 exactly. Most samples in a fire's envelope end there.

    Lit colour models shade with the normal -grad D of the density itself (forward
    differences of step ``normal_step``, three more density evaluations per sample), so
    displaced, banded or furred surfaces light as they look; with ``normal_step=None``,
    or where D is flat (a plateau), the distance field's gradient at the displaced point
    stands in, and where that vanishes too the sample gets ambient light only (never NaN).
    """
    chain = tex["chain"]
    col = tex["colour"]
    model = COLOURS[col["model"]]
    light = check(LIGHT_PARAMS, light or {}, "light")
    ldir = np.asarray(light["direction"], dtype=np.float64)
    ldir = ldir / np.linalg.norm(ldir)
    ambient, lrgb = light["ambient"], np.asarray(light["rgb"], dtype=np.float64)
    fur_length = max([st["length"] for st in chain if st["op"] == "fur"], default=0.0)
    moves = [(i, st) for i, st in enumerate(chain) if OPS[st["op"]].stage == "position"]
    shapes = [st for st in chain if OPS[st["op"]].stage == "density"]
    last = len(moves) - 1 if lipschitz is not None and splits(tex) else None  # the move split, if any
    lip = None if lipschitz is None else np.asarray(lipschitz, dtype=np.float64)

    def density(p):
        look = _Lookups(p, distance, gradient)
        q, d = p, None
        for n_move, (i, st) in enumerate(moves):
            ctx = SimpleNamespace(seed=seed, index=i)
            parts = OPS[st["op"]].split(st, q, ctx, SPLIT_OCTAVES) if n_move == last else None
            if parts is None:
                q = OPS[st["op"]].evaluate(st, q, ctx)
            else:
                q, d = _finish_reachable(parts, look, lip, r_outer)
        if d is None:
            d = look.distance(q)
        D = soft_object(d, r_inner, r_outer)
        ctx = SimpleNamespace(p=p, seed=seed, distance=look.distance, gradient=look.gradient)
        for st in shapes:
            D = OPS[st["op"]].evaluate(st, D, ctx)
        return D, q, look

    def normals(p, q, D, field_gradient):
        g = np.zeros_like(p)
        if normal_step is not None:
            e = float(normal_step)
            shifted = np.concatenate([p + e * np.eye(3)[i] for i in range(3)])
            Ds = density(shifted)[0].reshape(3, len(p))
            g = -((Ds - D) / e).T  # the outward normal points down the density
        flat = np.linalg.norm(g, axis=1) <= 1e-12
        if flat.any():
            g[flat] = field_gradient(flat)
        nrm = np.linalg.norm(g, axis=1, keepdims=True)
        return np.where(nrm > 1e-12, g / np.where(nrm > 1e-12, nrm, 1.0), 0.0)  # plateaus: no NaN

    def sample(p):
        D, q, look = density(p)
        # Only samples with density show: colour (and normals, three evaluations more) there.
        rgb = np.zeros((len(p), 3))
        seen = D > 0
        if not seen.any():
            return D, rgb
        m = slice(None) if seen.all() else seen
        ps, qs, Ds = p[m], q[m], D[m]
        base = model.base(col, ps, Ds, seed)
        if model.emissive:
            rgb[m] = base
            return D, rgb

        def field_gradient(flat):  # at the displaced points; at p itself it may be known
            return gradient(qs[flat]) if q is not p else look.subset("gradient", m, flat)

        lam = np.clip(normals(ps, qs, Ds, field_gradient) @ ldir, 0.0, 1.0)
        shaded = base * (ambient + (1 - ambient) * lam[:, None]) * lrgb
        if fur_length:  # filaments darken towards their roots (self-shadowing), so they read
            d = look.subset("distance", m)
            shaded = shaded * (0.45 + 0.55 * np.clip(np.nan_to_num(d) / fur_length, 0, 1))[:, None]
        rgb[m] = shaded
        return D, rgb

    return sample
