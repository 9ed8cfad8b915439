"""The sample function the marcher and the bake call: p -> (density, shaded colour).

``make_sampler`` runs a checked, world-scaled texture's position steps, the soft object
(eq. 14), its density steps and its colour model, looks the distance field up once per
point, drops points a split warp cannot bring into the object, and shades lit colours.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from ..plugin import check
from .colour import COLOURS, LIGHT_PARAMS
from .operations import OPS
from .soft import soft_object


class _Lookups:
    """The field's distance and gradient at one array of points, each looked up once: the
    soft object, fur and shading all read them there. Other points are looked up afresh.
    ``known``: values at p the caller has (a bake's, found on its lattice at once). With
    ``both`` (points -> (distance, gradient) in one lookup), the first lookup at p fetches
    both."""

    def __init__(self, p, distance, gradient, both=None, known=None):
        self.p, self._fns, self._both = p, {"distance": distance, "gradient": gradient}, both
        self._got = dict(known) if known else {}

    def _at_p(self, key):
        if key not in self._got:
            if self._both is not None and not self._got:
                self._got["distance"], self._got["gradient"] = self._both(self.p)
            else:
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


def _rows(a, m):
    """Rows ``m`` (indices or a slice) of ``a``."""
    return a[m] if isinstance(m, slice) else np.take(a, m, axis=0)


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
        done = finish(rest)
        q[rest] = done
        d[rest] = look.distance(done)
    return q, d


def reads_at_p(tex):
    """The lookups of the field at the sample points themselves that a texture's sampler
    makes: "distance" when no position step moves them (the soft object reads it there),
    "gradient" when a density step reads the normal (``Op.gradient``: fur)."""
    chain = tex["chain"]
    return tuple(key for key, needed in (
        ("distance", not any(OPS[st["op"]].stage == "position" for st in chain)),
        ("gradient", any(OPS[st["op"]].gradient for st in chain))) if needed)


def splits(tex):
    """Whether ``make_sampler`` can split the texture's last move (see there): its last
    position step offers ``split`` and every density step keeps D = 0."""
    chain = tex["chain"]
    moves = [st for st in chain if OPS[st["op"]].stage == "position"]
    return bool(moves) and OPS[moves[-1]["op"]].split is not None and all(
        OPS[st["op"]].keeps_zero for st in chain if OPS[st["op"]].stage == "density")


def make_sampler(tex, distance, gradient, r_inner, r_outer, light=None, seed=0, normal_step=None, lipschitz=None,
                 time=0.0, distance_gradient=None):
    """The sample function for ``march``: p -> (density, shaded rgb), for a checked texture
    at ``time`` (scene seconds: what flowing and evolving steps read).

    ``distance(points)`` gives the object's signed distance (NaN outside its grid);
    ``gradient(points)`` its gradient; ``distance_gradient(points)``, if given, both in one
    lookup, for textures that read both at every sample (fur). The sample function takes
    ``known``, a dict of the lookups at p (``reads_at_p``) where the caller has them.
    ``lipschitz``, if given, bounds how fast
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
    both = distance_gradient if "gradient" in reads_at_p(tex) else None

    def density(p, known=None):
        look = _Lookups(p, distance, gradient, both, known)
        q, d = p, None
        for n_move, (i, st) in enumerate(moves):
            ctx = SimpleNamespace(seed=seed, index=i, time=time)
            parts = OPS[st["op"]].split(st, q, ctx, SPLIT_OCTAVES) if n_move == last else None
            if parts is None:
                q = OPS[st["op"]].evaluate(st, q, ctx)
            else:
                q, d = _finish_reachable(parts, look, lip, r_outer)
        if d is None:
            d = look.distance(q)
        D = soft_object(d, r_inner, r_outer)
        ctx = SimpleNamespace(p=p, seed=seed, time=time, distance=look.distance, gradient=look.gradient)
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

    def sample(p, known=None):
        D, q, look = density(p, known)
        # Only samples with density show: colour (and normals, three evaluations more) there.
        rgb = np.zeros((len(p), 3))
        seen = D > 0
        if not seen.any():
            return D, rgb
        # indices, not the mask: (n, 3) rows by take are 4x NumPy 1.26's boolean indexing
        m = slice(None) if seen.all() else np.flatnonzero(seen)
        ps, Ds = _rows(p, m), D[m]
        base = model.base(col, ps, Ds, seed)
        if model.emissive:
            rgb[m] = base
            return D, rgb
        qs = _rows(q, m)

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
