"""Several objects' media along one ray: in depth order where they are apart, summed where they overlap.

Each object's medium lives in its field's box, and it can be non-zero only in its room
(``core.field.build.Field.room``). Along a ray, the objects whose rooms the ray passes
through form clusters: objects whose room intervals overlap belong to one. A cluster of one
object is marched exactly as that object alone would be (its own box entry, step, jitter,
skip bound and opacity), so its pixels are the same bit for bit whatever else the scene
holds. A cluster of several is marched once through the union of their room intervals at
the finest of their steps, with the media summed: extinction adds, and so does emission
(each object's colour times its extinction), so the colour is their extinction-weighted
mean, the physics of two media mixed in one place (Max 1995, "Optical models for direct
volume rendering"). Clusters are then composited front to back, C = C_front +
(1 - a_front) C_back, and a ray that is opaque after one cluster marches no further.
A ray pays for the objects whose boxes it crosses, not for every object in the scene.
"""
from __future__ import annotations

import numpy as np

from .march import march, ray_box
from .skip import bound_for


def _intervals(org, dirs, boxes):
    """(t_near, t_far), each (n, objects): a miss is (inf, -inf)."""
    near, far = [], []
    for lo, hi in boxes:
        a, b = ray_box(org, dirs, np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64))
        miss = ~(a < b)
        a[miss], b[miss] = np.inf, -np.inf
        near.append(a)
        far.append(b)
    if len(boxes) == 1:  # one object: its columns as they are
        return near[0][:, None], far[0][:, None]
    return (np.stack(near, axis=1), np.stack(far, axis=1)) if boxes else (np.empty((len(dirs), 0)),) * 2


def clusters(tn, tf):
    """Group each ray's object intervals into clusters of overlapping ones, front to back.

    Returns (rank (n, objects): the cluster's place along the ray of each object, -1 where the
    ray misses it; the number of ranks). Intervals that only touch are apart."""
    n, k = tn.shape
    if k == 1:  # one object: its own cluster wherever the ray meets it
        rank = np.where(tn < tf, 0, -1)
        return rank, int(rank.max()) + 1 if rank.size else 0
    order = np.argsort(tn, axis=1, kind="stable")
    a, b = np.take_along_axis(tn, order, axis=1), np.take_along_axis(tf, order, axis=1)
    hit = a < b
    rank_sorted = np.full((n, k), -1)
    current = np.full(n, -1)
    end = np.full(n, -np.inf)
    for j in range(k):  # a loop over objects, vectorised over rays
        new = hit[:, j] & ~(a[:, j] < end)
        current = current + new
        end = np.where(new, b[:, j], np.where(hit[:, j], np.maximum(end, b[:, j]), end))
        rank_sorted[:, j] = np.where(hit[:, j], current, -1)
    rank = np.empty_like(rank_sorted)
    np.put_along_axis(rank, order, rank_sorted, axis=1)
    return rank, int(rank.max()) + 1 if rank.size else 0


def mixed(media, boxes):
    """One sampler for media that overlap: p -> (D, rgb, extinction), each medium evaluated
    only inside its own box. D is the largest (one object's inner surface stops the ray,
    with that object's colour)."""
    def sample(p):
        n = len(p)
        ext, emit, D = np.zeros(n), np.zeros((n, 3)), np.zeros(n)
        solid, solid_rgb = np.zeros(n, dtype=bool), np.zeros((n, 3))
        for md, (lo, hi) in zip(media, boxes):
            inside = np.flatnonzero(np.all((p >= lo) & (p <= hi), axis=1))
            if not inside.size:
                continue
            res = md.sample(p[inside])
            d, c = res[0], res[1]
            e = res[2] if len(res) > 2 else md.sigma * d
            ext[inside] += e
            emit[inside] += e[:, None] * c
            D[inside] = np.maximum(D[inside], d)
            first = (d >= 1.0) & ~solid[inside]
            solid_rgb[inside[first]] = c[first]
            solid[inside[first]] = True
        rgb = np.where(ext[:, None] > 0, emit / np.where(ext > 0, ext, 1.0)[:, None], 0.0)
        rgb[solid] = solid_rgb[solid]
        return D, rgb, ext
    return sample


def mixed_skip(bounds, boxes):
    """The skip bound of media together, from each one's bound and box: the least of each
    one's (its own bound inside its box; outside, the distance to the box, where it cannot
    be non-zero). The least of bounds that grow no faster than distance plus their
    ``slack`` grows no faster than distance plus the largest."""
    def skip(p):
        out = np.full(len(p), np.inf)
        for bound, (lo, hi) in zip(bounds, boxes):
            gap = np.linalg.norm(np.maximum(np.maximum(lo - p, p - hi), 0.0), axis=1)
            inside = np.flatnonzero(gap == 0)
            if inside.size:
                gap[inside] = bound(p[inside])
            out = np.minimum(out, gap)
        return out
    slacks = [getattr(bound, "slack", None) for bound in bounds]
    skip.clear = 0.0  # a distance: the media's marks are not comparable
    if None not in slacks:
        skip.slack = max(slacks)
    return skip


def _rows(org, rays):
    """Origins of ``rays``; a broadcast origin (one eye) stays one row broadcast."""
    if org.strides[0] == 0:
        return np.broadcast_to(org[:1], (len(rays), 3))
    return org[rays]


def march_media(org, dirs, media, jitter=None, skip=True, epsilon=1e-3, progress=None, threads=None, bounds=None):
    """March rays through several objects' media (``core.render.frame.Medium``): rgba (n, 4)
    premultiplied, and stats. ``skip``: use the media's empty-space skipping bounds (each
    medium's ``bound_for`` these rays, or ``bounds``); ``threads``: each march's
    (``core.render.march.march``)."""
    n = len(dirs)
    jit = np.zeros(n) if jitter is None else np.asarray(jitter, dtype=np.float64)
    grids = [md.field.grid.bounds() for md in media]
    rooms = [(np.maximum(np.asarray(md.field.room[0], dtype=np.float64), g[0]),
              np.minimum(np.asarray(md.field.room[1], dtype=np.float64), g[1])) for md, g in zip(media, grids)]
    gn, gf = _intervals(org, dirs, grids)
    rn, rf = _intervals(org, dirs, rooms)
    if bounds is None:
        bounds = [bound_for(md, np.count_nonzero(gn[:, i] < gf[:, i])) for i, md in enumerate(media)]
    if skip:  # built here, once, before a march threads or forks its tiles
        for bound in bounds:
            bound.grid()
    rank, ranks = clusters(rn, rf)
    out = np.zeros((n, 4))
    stats = {"samples": 0, "skipped": 0, "steps": 0}
    lim = 1.0 - epsilon
    for r in range(ranks):
        at = (rank == r) & (out[:, 3:4] < lim)
        live = np.flatnonzero(at.any(axis=1))
        if not live.size:
            continue
        if at.shape[1] == 1:  # one object: one group
            keys, groups = [0], np.zeros(live.size, dtype=np.intp)
        else:
            keys, groups = np.unique(np.packbits(at[live], axis=1), axis=0, return_inverse=True)
            groups = np.asarray(groups).reshape(-1)
        done = 0
        for g in range(len(keys)):
            rays = live[groups == g]
            members = np.flatnonzero(at[rays[0]])

            def tick(f, base=r + done / len(live), share=len(rays) / len(live)):
                if progress is not None:
                    progress((base + share * f) / ranks)
            done += len(rays)
            if len(members) == 1:  # alone: exactly as the object's own render marches it
                md = media[members[0]]
                i = members[0]
                rgba, st = march(_rows(org, rays), dirs[rays], gn[rays, i], gf[rays, i], md.sample, md.step,
                                 bounds[i] if skip else None, jit[rays], epsilon, md.sigma, progress=tick,
                                 stride=md.stride, dense=md.dense, threads=threads, within=(rn[rays, i], rf[rays, i]))
            else:
                ms = [media[i] for i in members]
                boxes = [grids[i] for i in members]
                t0, t1 = rn[rays][:, members].min(axis=1), rf[rays][:, members].max(axis=1)
                rgba, st = march(_rows(org, rays), dirs[rays], t0, t1, mixed(ms, boxes), min(md.step for md in ms),
                                 mixed_skip([bounds[i] for i in members], boxes) if skip else None, jit[rays],
                                 epsilon, progress=tick, stride=min(md.stride for md in ms), threads=threads)
            front = 1.0 - out[rays, 3:4]
            out[rays] += front * rgba
            stats = {"samples": stats["samples"] + st["samples"], "skipped": stats["skipped"] + st["skipped"],
                     "steps": max(stats["steps"], st["steps"])}
    return out, stats
