"""Ray marching hypertexture (paper Sect. 2.3), vectorised over all live rays.

Rays start at their box entry mu_0 and sample at r(k) = mu_0 + (k + j) * step (eq. 6; j a
per-pixel jitter in [0, 1) or 0). Each sample's density D gives an opacity corrected for
the step, alpha = 1 - exp(-sigma D step), composited front to back. A ray stops at exit
(mu_1), at the inner surface (D = 1: the remaining transmittance takes that surface's
colour), or when its accumulated opacity reaches 1 - epsilon. Finished rays are dropped
from the working set after every step.

Empty-space skipping (Hart 1996, sphere tracing): the caller may give ``skip(p)``, a lower
bound on the distance from p to anywhere D can be non-zero. A ray then jumps a whole number
of steps that fit in that distance, so it lands on the same sample lattice as plain
marching and the image is identical, with far fewer density evaluations.
"""
from __future__ import annotations

import numpy as np

from .parallel import THREADS, map_chunks


def camera_rays(camera, width, height):
    """Ray origins and unit directions (H*W, 3), row 0 at the top of the image."""
    pos = np.asarray(camera["position"], dtype=np.float64)
    target = np.asarray(camera["target"], dtype=np.float64)
    up = np.asarray(camera.get("up", (0.0, 0.0, 1.0)), dtype=np.float64)
    fwd = target - pos
    if not np.linalg.norm(fwd) > 0:
        raise ValueError("camera position and target must differ")
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, up)
    if not np.linalg.norm(right) > 1e-12:
        raise ValueError("camera up must not be parallel to its viewing direction")
    right /= np.linalg.norm(right)
    true_up = np.cross(right, fwd)
    aspect = width / height
    ys = (1 - (np.arange(height) + 0.5) / height * 2)[:, None]
    xs = ((np.arange(width) + 0.5) / width * 2 - 1)[None, :]
    if camera.get("type", "perspective") == "orthographic":
        half = float(camera.get("size", 2.0)) / 2
        org = pos + (xs[..., None] * half * aspect) * right + (ys[..., None] * half) * true_up
        dirs = np.broadcast_to(fwd, org.shape)
    else:
        t = np.tan(np.radians(float(camera.get("fov", 40.0))) / 2)
        dirs = fwd + (xs[..., None] * t * aspect) * right + (ys[..., None] * t) * true_up
        dirs = dirs / np.linalg.norm(dirs, axis=-1, keepdims=True)
        org = np.broadcast_to(pos, dirs.shape)
    return np.ascontiguousarray(org.reshape(-1, 3)), np.ascontiguousarray(dirs.reshape(-1, 3))


def auto_camera(lo, hi):
    """A perspective camera framing the box [lo, hi] from the front, right and above."""
    c = (lo + hi) / 2
    radius = float(np.linalg.norm(hi - lo)) / 2
    d = np.array([0.55, -1.0, 0.45])
    d /= np.linalg.norm(d)
    fov = 35.0
    dist = radius / np.sin(np.radians(fov) / 2) * 1.02
    return {"type": "perspective", "position": (c + d * dist).tolist(), "target": c.tolist(),
            "up": [0.0, 0.0, 1.0], "fov": fov}


def ray_box(origins, dirs, lo, hi):
    """Entry and exit parameters (t_near >= 0, t_far) of rays with the box [lo, hi].

    Axis-parallel rays and rays starting on a face are handled without NaN (fmin/fmax
    ignore the 0 * inf cases); a miss has t_near >= t_far.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / dirs
        t0 = (lo - origins) * inv
        t1 = (hi - origins) * inv
    # A zero direction component: inside the slab -> (-inf, inf), outside -> never entered.
    par = dirs == 0
    inside = (origins >= lo) & (origins <= hi)
    t0 = np.where(par, np.where(inside, -np.inf, np.inf), t0)
    t1 = np.where(par, np.inf, t1)
    tmin = np.fmin(t0, t1).max(axis=1)
    tmax = np.fmax(t0, t1).min(axis=1)
    return np.maximum(tmin, 0.0), tmax


PARALLEL_FROM = 1 << 17  # points: below, one thread (smaller runs gain less than the threads cost)


def in_parallel(fn, p):
    """``fn(p)`` evaluated in ``THREADS`` runs of points at once (NumPy releases the GIL
    inside its loops): the same arrays as one call, since samplers and skip bounds treat
    each point alone. ``fn`` returns an array or a tuple of arrays."""
    n = len(p)
    if n < PARALLEL_FROM or THREADS < 2:
        return fn(p)
    cuts = np.linspace(0, n, THREADS + 1).astype(int)
    parts = map_chunks(lambda ab: fn(p[ab[0]:ab[1]]), list(zip(cuts[:-1], cuts[1:])))
    if isinstance(parts[0], tuple):
        return tuple(np.concatenate([q[i] for q in parts]) for i in range(len(parts[0])))
    return np.concatenate(parts)


def march(origins, dirs, t_near, t_far, sample, step, skip=None, jitter=None, epsilon=1e-3,
          sigma=1.0, max_steps=100_000, progress=None):
    """Front-to-back ray marching of ``sample`` along each ray.

    ``sample(points) -> (density (k,), rgb (k, 3))``: density in [0, 1], rgb the emitted
    (already shaded) colour of that sample. ``sigma`` is the opacity per unit length at
    D = 1; a sampler may instead return a third array, the extinction per unit length of
    each sample (blended textures of different opacity, ``core.control``).
    ``progress(fraction of rays finished)`` is called every step (it may raise to stop).
    Returns (rgba (n, 4) float64, stats dict with "samples" evaluated and "steps").
    """
    n = origins.shape[0]
    rgb = np.zeros((n, 3))
    alpha = np.zeros(n)
    hit = t_near < t_far
    live = np.flatnonzero(hit)
    j = np.zeros(n) if jitter is None else np.asarray(jitter, dtype=np.float64)
    k = np.zeros(n)  # sample index along each ray
    stats = {"samples": 0, "skipped": 0, "steps": 0}
    lim = 1.0 - epsilon
    total = max(live.size, 1)
    while live.size and stats["steps"] < max_steps:
        stats["steps"] += 1
        if progress is not None:
            progress(1.0 - live.size / total)
        t = t_near[live] + (k[live] + j[live]) * step
        inside = t < t_far[live]
        live = live[inside]
        t = t[inside]
        if not live.size:
            break
        p = origins[live] + t[:, None] * dirs[live]
        now = live
        if skip is not None:
            jump = np.floor(in_parallel(skip, p) / step)
            far = jump >= 1
            if far.any():  # these rays move on whole steps and are sampled next round
                k[live[far]] += jump[far]
                stats["skipped"] += int(jump[far].sum())
                now, p = live[~far], p[~far]
        if not now.size:
            continue
        stats["samples"] += now.size
        out = in_parallel(sample, p)
        D, c = out[0], out[1]
        ext = out[2] if len(out) > 2 else sigma * D  # layered textures bring their own opacity
        a = 1.0 - np.exp(-ext * step)
        solid = D >= 1.0  # the inner surface: opaque
        a = np.where(solid, 1.0, a)
        w = (1.0 - alpha[now]) * a
        rgb[now] += w[:, None] * c
        alpha[now] += w
        k[now] += 1
        done = np.zeros(n, dtype=bool)
        done[now] = solid | (alpha[now] >= lim)
        live = live[~done[live]]
    return np.concatenate([rgb, alpha[:, None]], axis=1), stats
