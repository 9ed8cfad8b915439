"""Hypertexture as data: a DMF chain (paper eq. 2) plus a colour model, made into a sampler.

A texture is a plain dict::

    {"chain": [step, ...], "colour": {...}, "opacity": 8.0}

Steps run in order. Position steps change the point at which the object is looked up
(the paper's "noise added to p"); density steps reshape D afterwards (eqs. 4-5)::

    {"op": "warp", "kind": "noise"|"turbulence"|"fractal", "amplitude": a, "frequency": f,
     "octaves": n, "axes": "xyz" (each component its own noise) or "x"/"y"/"z", "sign": 1}
    {"op": "bias", "b": b}  {"op": "gain", "g": g}  {"op": "schlick_bias", "a": a}
    {"op": "schlick_gain", "a": a}  {"op": "scale", "k": k}
    {"op": "sine", "axis": "z", "frequency": f, "depth": m, "phase": 0}   (bands: D *= 1 - m (1 - sin)/2;
        phase in turns, 0.25 makes it a cosine)
    {"op": "fur", "spacing": s, "length": L, "radius": r, "curl": c}   (Fig. 4e, see ``_fur``)

Colour models: {"model": "ramp", "stops": [[D, r, g, b], ...], "emission": e} (emissive,
by density: fire); {"model": "solid", "rgb": [r, g, b]} and {"model": "bozo", "rgbs":
[[r, g, b], ...], "bands": [...], "frequency": f} (Lambert-lit; normals from the distance
field at the displaced point). ``opacity`` is the optical depth across the soft region at
D = 1, so the look does not change with the object's size.
"""
from __future__ import annotations

import numpy as np

from . import dmf as _dmf
from .noise import bozo, fractal, hash01, noise, turbulence

_AXES = {"x": 0, "y": 1, "z": 2}
_NOISE_MAX = 1.04  # improved noise peaks a little above 1 (measured 1.027)

WARP_KINDS = ("noise", "turbulence", "fractal")
TEXTURE_KEYS = {"chain", "colour", "opacity", "r_outer", "step", "description"}
DENSITY_OPS = {"bias": ("b", _dmf.bias), "gain": ("g", _dmf.gain),
               "schlick_bias": ("a", _dmf.schlick_bias), "schlick_gain": ("a", _dmf.schlick_gain)}


def _num(step, key, default=None, lo=-np.inf, hi=np.inf, where="texture"):
    v = step.get(key, default)
    if v is None:
        raise ValueError(f"{where}: step {step.get('op')!r} needs '{key}'")
    try:
        v = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: '{key}' of step {step.get('op')!r} must be a number, got {v!r}") from None
    if not (lo <= v <= hi):
        raise ValueError(f"{where}: '{key}' of step {step.get('op')!r} must lie in [{lo}, {hi}], got {v}")
    return v


def validate_texture(tex):
    """Check a texture dict; raises ValueError naming the step and parameter."""
    if not isinstance(tex, dict):
        raise ValueError(f"texture must be a dict, got {type(tex).__name__}")
    unknown = set(tex) - TEXTURE_KEYS
    if unknown:
        raise ValueError(f"texture: unknown key(s) {sorted(unknown)}; a chain texture takes {sorted(TEXTURE_KEYS)} "
                         f"(parameters such as frequency belong to its steps, or to a preset)")
    chain = tex.get("chain", [])
    if not isinstance(chain, list):
        raise ValueError("texture chain must be a list of steps")
    for i, st in enumerate(chain):
        where = f"texture chain step {i}"
        if not isinstance(st, dict) or "op" not in st:
            raise ValueError(f"{where}: each step must be a dict with an 'op'")
        op = st["op"]
        if op == "warp":
            if st.get("kind", "noise") not in WARP_KINDS:
                raise ValueError(f"{where}: warp kind must be one of {WARP_KINDS}, got {st.get('kind')!r}")
            _num(st, "amplitude", 0.1, 0, 1e6, where)
            _num(st, "frequency", 1.0, 0, 1e6, where)
            _num(st, "octaves", 4, 1, 24, where)
            _num(st, "sign", 1.0, -1, 1, where)
            if st.get("axes", "xyz") not in ("xyz", "x", "y", "z"):
                raise ValueError(f"{where}: axes must be 'xyz', 'x', 'y' or 'z', got {st.get('axes')!r}")
        elif op in DENSITY_OPS:
            _num(st, DENSITY_OPS[op][0], None, 0, 1, where)
        elif op == "scale":
            _num(st, "k", None, 0, 1e6, where)
        elif op == "fur":
            _num(st, "spacing", 0.03, 1e-6, 10, where)
            _num(st, "length", 0.1, 1e-6, 10, where)
            _num(st, "radius", 0.006, 1e-7, 10, where)
            _num(st, "curl", 0.0, -1e3, 1e3, where)
        elif op == "sine":
            _num(st, "frequency", 1.0, 0, 1e6, where)
            _num(st, "depth", 0.5, 0, 1, where)
            _num(st, "phase", 0.0, -1e6, 1e6, where)
            if st.get("axis", "z") not in _AXES:
                raise ValueError(f"{where}: axis must be 'x', 'y' or 'z'")
        else:
            raise ValueError(f"{where}: unknown op {op!r}; known: warp, scale, sine, fur, {', '.join(DENSITY_OPS)}")
    col = tex.get("colour", {"model": "solid", "rgb": [0.8, 0.8, 0.8]})
    if col.get("model") not in ("ramp", "solid", "bozo"):
        raise ValueError(f"texture colour model must be 'ramp', 'solid' or 'bozo', got {col.get('model')!r}")
    _num(tex, "opacity", 8.0, 0, 1e9, "texture")
    _num(tex, "r_outer", 0.12, 1e-6, 10, "texture")
    _num(tex, "step", 1.0, 1e-3, 100, "texture")
    return tex


def _warp_peak(st):
    """Largest offset one warp step gives one component: amplitude times the noise's peak."""
    kind = st.get("kind", "noise")
    o = float(st.get("octaves", 4))
    sum_peak = 1.0 if kind == "noise" else 2.0 - 2.0 ** (1.0 - np.ceil(o))  # octave amplitudes 1, 1/2, ...
    return float(st.get("amplitude", 0.1)) * _NOISE_MAX * sum_peak


def fur_reach(st):
    """How far a fur step's filaments reach from the surface."""
    return float(st.get("length", 0.1)) + float(st.get("radius", 0.006))


def displacement_bound(tex):
    """Largest distance any warp step can move a point (sum over steps)."""
    total = 0.0
    for st in tex.get("chain", []):
        if st["op"] == "fur":  # filaments reach their length beyond the surface
            total += fur_reach(st)
        elif st["op"] == "warp":
            total += _warp_peak(st) * np.sqrt(3 if st.get("axes", "xyz") == "xyz" else 1)
    return total


def displacement_box(tex):
    """Per-axis range [lo, hi] (x, y, z) of the offset q - p that the warp steps can make.

    Tighter than ``displacement_bound`` where a warp moves one axis only, or one way only
    (turbulence is never negative, so fire's lookups all move down): empty-space skipping
    uses it (``core.grid.swept_minimum``). Offsets of successive steps add (a Minkowski sum).
    Fur filaments may reach their length plus radius from the surface in any direction.
    """
    lo, hi = np.zeros(3), np.zeros(3)
    for st in tex.get("chain", []):
        if st["op"] == "fur":
            lo -= fur_reach(st)
            hi += fur_reach(st)
            continue
        if st["op"] != "warp":
            continue
        peak = _warp_peak(st)
        axes = [0, 1, 2] if st.get("axes", "xyz") == "xyz" else [_AXES[st["axes"]]]
        sign = float(st.get("sign", 1.0))
        for c in axes:
            if st.get("kind", "noise") == "turbulence":  # a sum of |noise|: one-sided
                lo[c] += min(0.0, sign * peak)
                hi[c] += max(0.0, sign * peak)
            else:
                lo[c] -= abs(sign) * peak
                hi[c] += abs(sign) * peak
    return lo, hi


def _warp(p, st, seed, index):
    kind = st.get("kind", "noise")
    f = float(st.get("frequency", 1.0))
    a = float(st.get("amplitude", 0.1)) * float(st.get("sign", 1.0))
    o = float(st.get("octaves", 4))
    axes = st.get("axes", "xyz")
    out = p.copy()
    for c in (range(3) if axes == "xyz" else [_AXES[axes]]):
        q = p * f + np.array([17.1, 43.7, 91.3]) * (c + 1 + 3 * index)  # decorrelate components
        if kind == "noise":
            n = noise(q, seed, np.float32)
        elif kind == "turbulence":
            n = turbulence(q, o, seed, np.float32)
        else:
            n = fractal(q, o, seed, np.float32)
        out[:, c] += a * n
    return out


def _fur(p, d, grad, st, seed):
    """Curled fur (Fig. 4e): filaments grown along the normal from random surface roots.

    Roots: one random point per cell of a lattice of pitch ``spacing`` (the 8 cells around
    the point's foot on the surface are searched), projected onto the tangent plane there.
    A filament rises along the normal n; with ``curl`` it winds round its root (radius
    growing with height h, ``curl`` turns per unit length). Density is a Gaussian of the
    distance to the filament axis (``radius``), tapering to 0 at ``length``.
    """
    lam, L = float(st.get("spacing", 0.03)), float(st.get("length", 0.1))
    rho, curl = float(st.get("radius", 0.006)), float(st.get("curl", 0.0))
    n = grad / np.maximum(np.linalg.norm(grad, axis=1, keepdims=True), 1e-12)
    h = np.clip(np.nan_to_num(d, nan=L), 0.0, None)
    foot = p - h[:, None] * n
    t1 = np.cross(n, np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]]))
    t1 /= np.maximum(np.linalg.norm(t1, axis=1, keepdims=True), 1e-12)
    t2 = np.cross(n, t1)
    ang = 2 * np.pi * curl * h
    wind = (0.5 * lam * np.minimum(h / L, 1.0))[:, None] * (np.cos(ang)[:, None] * t1 + np.sin(ang)[:, None] * t2)
    base = np.floor(foot / lam - 0.5).astype(np.int64)
    best = np.full(len(p), np.inf)
    for corner in np.ndindex(2, 2, 2):
        cell = base + np.array(corner)
        root = (cell + hash01(cell, seed)) * lam
        root -= np.einsum("ij,ij->i", root - foot, n)[:, None] * n  # onto the tangent plane
        axis = root + h[:, None] * n + wind
        best = np.minimum(best, np.einsum("ij,ij->i", p - axis, p - axis))
    taper = np.clip(1.0 - h / L, 0.0, 1.0)
    return np.exp(-best / (rho * rho)) * taper


def _ramp(stops, D):
    s = np.asarray(stops, dtype=np.float64)
    return np.stack([np.interp(D, s[:, 0], s[:, 1 + i]) for i in range(3)], axis=1)


def make_sampler(tex, distance, gradient, r_inner, r_outer, light=None, seed=0, normal_step=None):
    """The sample function for ``march``: p -> (density, shaded rgb).

    ``distance(points)`` gives the object's signed distance (NaN outside its grid);
    ``gradient(points)`` its gradient. Lit colour models shade with the normal -grad D of
    the density itself (forward differences of step ``normal_step``, three more density
    evaluations per sample), so displaced, banded or furred surfaces light as they look;
    with ``normal_step=None``, or where D is flat (a plateau), the distance field's gradient
    at the displaced point stands in, and where that vanishes too the sample gets ambient
    light only (never NaN).
    """
    from .soft import soft_object
    chain = tex.get("chain", [])
    col = tex.get("colour", {"model": "solid", "rgb": [0.8, 0.8, 0.8]})
    light = light or {}
    ldir = np.asarray(light.get("direction", (-0.4, -0.6, 0.7)), dtype=np.float64)
    ldir = ldir / np.linalg.norm(ldir)
    ambient = float(light.get("ambient", 0.25))
    fur_length = max([float(st.get("length", 0.1)) for st in chain if st["op"] == "fur"], default=0.0)
    lrgb = np.asarray(light.get("rgb", (1.0, 1.0, 1.0)), dtype=np.float64)

    def density(p):
        q = p
        for i, st in enumerate(chain):
            if st["op"] == "warp":
                q = _warp(q, st, seed, i)
        D = soft_object(distance(q), r_inner, r_outer)
        for st in chain:
            op = st["op"]
            if op in DENSITY_OPS:
                key, fn = DENSITY_OPS[op]
                D = fn(float(st[key]), D)
            elif op == "scale":
                D = np.clip(D * float(st["k"]), 0.0, 1.0)
            elif op == "fur":
                D = np.maximum(D, _fur(p, distance(p), gradient(p), st, seed))
            elif op == "sine":
                s = np.sin(2 * np.pi * (float(st.get("frequency", 1.0)) * p[:, _AXES[st.get("axis", "z")]]
                                        + float(st.get("phase", 0.0))))
                D = D * (1.0 - float(st.get("depth", 0.5)) * (1.0 - s) / 2.0)
        return D, q

    def normals(p, q, D):
        g = np.zeros_like(p)
        if normal_step is not None:
            e = float(normal_step)
            shifted = np.concatenate([p + e * np.eye(3)[i] for i in range(3)])
            Ds = density(shifted)[0].reshape(3, len(p))
            g = -((Ds - D) / e).T  # the outward normal points down the density
        flat = np.linalg.norm(g, axis=1) <= 1e-12
        if flat.any():
            g[flat] = gradient(q[flat])
        nrm = np.linalg.norm(g, axis=1, keepdims=True)
        return np.where(nrm > 1e-12, g / np.where(nrm > 1e-12, nrm, 1.0), 0.0)  # plateaus: no NaN

    def shade(p, q, D):
        if model == "ramp":
            return _ramp(col["stops"], D) * float(col.get("emission", 1.0))
        if model == "bozo":
            idx = bozo(p * float(col.get("frequency", 1.0)), seed, col.get("bands", (-0.15, 0.15)))
            base = np.asarray(col["rgbs"], dtype=np.float64)[np.minimum(idx, len(col["rgbs"]) - 1)]
        else:
            base = np.broadcast_to(np.asarray(col.get("rgb", (0.8, 0.8, 0.8)), dtype=np.float64), p.shape)
        lam = np.clip(normals(p, q, D) @ ldir, 0.0, 1.0)
        rgb = base * (ambient + (1 - ambient) * lam[:, None]) * lrgb
        if fur_length:  # filaments darken towards their roots (self-shadowing), so they read
            rgb = rgb * (0.25 + 0.75 * np.clip(np.nan_to_num(distance(p)) / fur_length, 0, 1))[:, None]
        return rgb

    model = col.get("model")

    def sample(p):
        D, q = density(p)
        # Only samples with density show: colour (and normals, three evaluations more) there.
        rgb = np.zeros((len(p), 3))
        seen = D > 0
        if seen.all():
            rgb = shade(p, q, D)
        elif seen.any():
            rgb[seen] = shade(p[seen], q[seen], D[seen])
        return D, rgb

    return sample
