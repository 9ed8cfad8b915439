"""Ray marching hypertexture (paper Sect. 2.3), vectorised over all live rays.

Rays start at their box entry mu_0 and walk a lattice r(k) = mu_0 + (k + j) * stride (eq. 6;
j a per-pixel jitter in [0, 1) or 0). Where the medium is, the lattice is not fine enough: a
fire's soft region is often thinner along a ray than a voxel, and its inner surface shows
slivers a fraction of a voxel thick, which a fixed step hits or misses depending on where
its samples fall (contour bands, and pixels that are simply wrong). So the lattice is
refined where it meets the medium: a segment between two lattice samples either of which
has density is sampled at ``step``, its r = ceil(stride / step) samples at
mu_0 + (k - 1 + j) * stride + i * stride / r, i = 1..r. Each sample's density D gives an
opacity over the length it stands for (stride / r), alpha = 1 - exp(-sigma D stride / r),
composited front to back. Along a refined segment the result is the fine march's own (the
same points, to rounding, in the same order); what the lattice can miss is a feature of
density narrower than the stride lying wholly between two empty lattice samples (the
texture's ``stride`` says how wide a feature it must not miss). A ray stops at
exit (mu_1), at the inner surface (D = 1: the remaining transmittance takes that surface's
colour), or when its accumulated opacity reaches 1 - epsilon. Finished rays are dropped
from the working set after every stride.

Empty-space skipping (Hart 1996, sphere tracing): the caller may give ``skip(p)``, a lower
bound on the distance from p to anywhere D can be non-zero. A ray then jumps a whole number
of strides that fit in that distance, so it lands on the same lattice as plain marching and
the image is identical, with far fewer density evaluations. A bound that says how fast it
can grow (``skip.slack``: it changes by at most |p - p'| + slack) is not asked again until
it could allow a jump: a ray deep in the region where the texture might show density
(within a warp's reach of the surface) asks once per several strides, not at every one.
"""
from __future__ import annotations

import threading
from concurrent.futures import FIRST_EXCEPTION, ThreadPoolExecutor, wait

import numpy as np

from ..field import processes
from ..field.parallel import THREADS


FOV = 40.0  # a perspective camera's vertical field of view (degrees) unless it says
ORTHO_SIZE = 2.0  # an orthographic camera's vertical extent (world units) unless it says

def _basis(camera):
    """A camera's position and unit forward, right and up vectors."""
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
    return pos, fwd, right, np.cross(right, fwd)


def camera_rays(camera, width, height, pixels=None):
    """Ray origins and unit directions (H*W, 3), row 0 at the top of the image; with
    ``pixels`` (row-major indices) only those pixels' rays, in that order. A perspective
    camera's origins are one point broadcast (read-only)."""
    pos, fwd, right, true_up = _basis(camera)
    aspect = width / height
    if pixels is None:
        rows, cols = np.arange(height)[:, None], np.arange(width)[None, :]
    else:
        rows, cols = np.divmod(np.asarray(pixels, dtype=np.intp), width)
    ys = 1 - (rows + 0.5) / height * 2
    xs = (cols + 0.5) / width * 2 - 1
    if camera.get("type", "perspective") == "orthographic":
        half = float(camera.get("size", ORTHO_SIZE)) / 2
        org = pos + (xs[..., None] * half * aspect) * right + (ys[..., None] * half) * true_up
        org = np.ascontiguousarray(org.reshape(-1, 3))
        return org, np.ascontiguousarray(np.broadcast_to(fwd, org.shape))
    t = np.tan(np.radians(float(camera.get("fov", FOV))) / 2)
    dirs = fwd + (xs[..., None] * t * aspect) * right + (ys[..., None] * t) * true_up
    dirs = dirs / np.linalg.norm(dirs, axis=-1, keepdims=True)
    dirs = np.ascontiguousarray(dirs.reshape(-1, 3))
    return np.broadcast_to(pos, dirs.shape), dirs  # one eye: ``march`` keeps it once


def pixel_size(camera, height, lo, hi):
    """The world length one pixel spans at the corner of the box [lo, hi] farthest from the
    camera: the smallest any length in the box shows on screen."""
    if camera.get("type", "perspective") == "orthographic":
        return float(camera.get("size", ORTHO_SIZE)) / height
    pos = np.asarray(camera["position"], dtype=np.float64)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    far = float(np.linalg.norm(corners - pos, axis=1).max())
    return 2.0 * np.tan(np.radians(float(camera.get("fov", FOV))) / 2) * far / height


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


RAY_CHUNK = 1 << 16  # rays per pass of ray_box: its temporaries stay in cache


def ray_box(origins, dirs, lo, hi):
    """Entry and exit parameters (t_near >= 0, t_far) of rays with the box [lo, hi].

    Axis-parallel rays and rays starting on a face are handled without NaN (fmin/fmax
    ignore the 0 * inf cases); a miss has t_near >= t_far. A frame's rays are taken
    ``RAY_CHUNK`` at a time: on all 2 M rays of a 1080p frame at once, its temporaries'
    first touch (fresh pages) cost several times the arithmetic.
    """
    n = len(dirs)
    if n <= RAY_CHUNK:
        return _ray_box(origins, dirs, lo, hi)
    shared = origins.strides[0] == 0
    t_near, t_far = np.empty(n), np.empty(n)
    for i in range(0, n, RAY_CHUNK):
        rows = slice(i, i + RAY_CHUNK)
        t_near[rows], t_far[rows] = _ray_box(origins[:1] if shared else origins[rows], dirs[rows], lo, hi)
    return t_near, t_far


def _ray_box(origins, dirs, lo, hi):
    shared = origins.strides[0] == 0  # one eye: its coordinates are numbers
    tmin = tmax = None
    for a in range(3):  # a slab an axis, on whole columns: 2-3x faster than on (n, 3) rows
        d = dirs[:, a]
        e = origins[0, a] if shared else origins[:, a]
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / d
            t0 = (lo[a] - e) * inv
            t1 = (hi[a] - e) * inv
        par = d == 0
        if par.any():  # a zero direction component: inside the slab -> (-inf, inf), outside -> never entered
            inside = (e >= lo[a]) & (e <= hi[a])
            t0 = np.where(par, np.where(inside, -np.inf, np.inf), t0)
            t1 = np.where(par, np.inf, t1)
            near, far = np.fmin(t0, t1), np.fmax(t0, t1)
        else:
            near, far = np.minimum(t0, t1), np.maximum(t0, t1)
        if tmin is None:
            tmin, tmax = near, far
        else:
            np.maximum(tmin, near, out=tmin)
            np.minimum(tmax, far, out=tmax)
    return np.maximum(tmin, 0.0, out=tmin), tmax


# Rays that meet the box from which a march splits into tiles (below, the caller marches
# them all): forked tiles pay from about 40k (1.2x one process at 40k, 1.3x at 80k, 1.5x at
# 160k: fork and copy-on-write cost milliseconds), threaded ones, whose small arrays mostly
# wait for the GIL, only from about 200k (0.5x at 40k, 0.7x at 80k, even at 160k; 1.6x at
# 1080p's 0.7M). Measured on the pawn's fire, docs/benchmarks.md.
PARALLEL_FROM = 40_000
THREADED_FROM = 200_000


SAMPLE_CHUNK = 1 << 16  # points per sampler call: its temporaries (fur's normals: 4x that) stay bounded


def _sampled(sample, p):
    """``sample(p)`` a chunk at a time (samplers work point by point, so the values are the same)."""
    if len(p) <= SAMPLE_CHUNK:
        return sample(p)
    parts = [sample(p[i:i + SAMPLE_CHUNK]) for i in range(0, len(p), SAMPLE_CHUNK)]
    return tuple(np.concatenate(a) for a in zip(*parts))


class _Stopped(Exception):
    """A tile's march told to stop because another tile's progress raised."""


def sub_steps(step, stride):
    """How many samples a refined segment of the lattice takes: the stride cut into pieces
    no longer than ``step``."""
    return max(1, int(np.ceil(stride / step * (1 - 1e-12))))


def march(origins, dirs, t_near, t_far, sample, step, skip=None, jitter=None, epsilon=1e-3,
          sigma=1.0, max_steps=100_000, progress=None, threads=None, stride=None, dense=None, within=None):
    """Front-to-back ray marching of ``sample`` along each ray.

    ``sample(points) -> (density (k,), rgb (k, 3))``: density in [0, 1], rgb the emitted
    (already shaded) colour of that sample. ``sigma`` is the opacity per unit length at
    D = 1; a sampler may instead return a third array, the extinction per unit length of
    each sample (blended textures of different opacity, ``core.description.control``).
    ``stride`` (default ``step``): the lattice's spacing; a segment of it whose ends show
    density is sampled at ``step`` (see the module's docstring).
    ``within`` = (t_in, t_out), if given: the part of each ray outside which D = 0 (the
    field's room). The lattice stays anchored at t_near, but the march starts at its last
    point before t_in and ends at its first a stride past t_out (that stride's segment
    reaches back into the room), so the image is the same with fewer steps and bounds asked.
    ``progress(fraction of rays finished)`` is called every step, always in the caller's
    thread (it may raise to stop).
    Returns (rgba (n, 4) float64, stats dict with "samples" evaluated and "steps").

    The rays are marched as ``threads`` (default ``THREADS``) interleaved tiles at once,
    every ``threads``-th pixel each, so the tiles' work is alike: in forked processes where
    ``core.field.processes`` allows (from ``PARALLEL_FROM`` rays meeting the box), else on
    threads (from ``THREADED_FROM``: their small NumPy calls take turns on the GIL). Each
    ray is marched alone, so the result is the same on any number of tiles.
    """
    n = origins.shape[0]
    threads = THREADS if threads is None else int(threads)
    stride = step if stride is None else max(float(stride), step)
    j = np.zeros(n) if jitter is None else np.asarray(jitter, dtype=np.float64)
    k0 = np.zeros(n)  # each ray's first lattice index
    if within is not None:
        k0, t_far = _within(t_near, t_far, j, stride, *within)
    args = (sample, dense or sample, step, stride, skip, epsilon, sigma, max_steps)
    forked = processes.enabled()
    if threads < 2 or np.count_nonzero(t_near < t_far) < (PARALLEL_FROM if forked else THREADED_FROM):
        return _march(origins, dirs, t_near, t_far, j, k0, *args, progress=progress)
    tiles = [slice(i, None, threads) for i in range(threads)]
    if forked:  # the tiles write their rays' rgba straight into the caller's memory
        rgba = processes.shared_array((n, 4))

        def tile(i, report):
            sl = tiles[i]
            rgba[sl], st = _march(origins[sl], dirs[sl], t_near[sl], t_far[sl], j[sl], k0[sl], *args, progress=report)
            return st
        return rgba, merged_stats(processes.fork_map(tile, range(threads), progress))
    done = [0.0] * threads
    stop = threading.Event()

    def run(i):
        def tick(f):
            done[i] = f
            if stop.is_set():
                raise _Stopped
        sl = tiles[i]
        return _march(origins[sl], dirs[sl], t_near[sl], t_far[sl], j[sl], k0[sl], *args, progress=tick)

    with ThreadPoolExecutor(threads) as ex:
        futures = [ex.submit(run, i) for i in range(threads)]
        try:
            while True:
                finished, pending = wait(futures, timeout=0.05, return_when=FIRST_EXCEPTION)
                for f in finished:
                    f.result()  # a tile's error stops the others
                if not pending:
                    break
                if progress is not None:  # in the caller's thread, as promised
                    progress(sum(done) / threads)
            parts = [f.result() for f in futures]
        except BaseException:
            stop.set()  # the tiles end at their next step; then the error goes on
            wait(futures)
            raise
    rgba = np.empty((n, 4))
    for sl, (part, _) in zip(tiles, parts):
        rgba[sl] = part
    return rgba, merged_stats([st for _, st in parts])


def _within(t_near, t_far, j, stride, t_in, t_out):
    """The first lattice index and the exit that march only the part of the rays ``within``
    allows (see ``march``): the last index k0 with t_near + (k0 + j) stride < t_in, or 0."""
    with np.errstate(invalid="ignore"):  # rays that miss: inf - inf, left as they are
        k0 = np.maximum(np.ceil((np.asarray(t_in) - t_near) / stride - j) - 1.0, 0.0)
    return np.where(np.isfinite(k0), k0, 0.0), np.minimum(t_far, np.asarray(t_out) + stride)


def merged_stats(stats):
    """Tiles' stats (samples, skipped, steps) as one march's."""
    return {"samples": sum(st["samples"] for st in stats), "skipped": sum(st["skipped"] for st in stats),
            "steps": max(st["steps"] for st in stats)}


def _evaluate(sample, p, sigma):
    """(density, rgb, extinction per unit length) at the points p."""
    res = _sampled(sample, p)
    return res[0], res[1], (res[2] if len(res) > 2 else sigma * res[0])


def _take(a, rows):
    """Rows ``rows`` (indices or a slice) of ``a``: NumPy 1.26 gathers (n, 3) rows 2-4x faster
    by ``take`` than by fancy indexing."""
    return a[rows] if isinstance(rows, slice) else np.take(a, rows, axis=0)


def _opacity(D, ext, length):
    """Each sample's opacity over the ``length`` it stands for; the inner surface (D >= 1) is opaque."""
    return np.where(D >= 1.0, 1.0, -np.expm1(-ext * length))


def _march(origins, dirs, t_near, t_far, j, k0, sample, dense, step, stride, skip, epsilon, sigma, max_steps, progress):
    """``march`` on one thread: all live rays advance one stride per round.

    The live rays' state is kept packed (one row per live ray): each round works on it
    without gathering, and rays that leave (past the box's exit, opaque, or at the inner
    surface) are written out and their rows refilled from the end. Rays that share one
    origin (a perspective camera's broadcast) keep it once. A ray whose last sample had
    density asks ``skip`` nothing: the medium is at most a stride away, so the bound could
    not jump it (it would be sampled all the same)."""
    n = origins.shape[0]
    out = np.zeros((n, 4))
    stats = {"samples": 0, "skipped": 0, "steps": 0}
    r = sub_steps(step, stride)
    sub = stride / r  # the length each sample stands for
    shared = n > 0 and origins.strides[0] == 0
    ids = np.flatnonzero(t_near < t_far)
    o = origins[:1] if shared else origins[ids]
    d, tn, tf, jj = dirs[ids], t_near[ids], t_far[ids], j[ids]
    kk = k0[ids]  # lattice sample index along each ray
    wake = np.zeros(ids.size)  # the index from which the skip bound could allow a jump
    slack, along = getattr(skip, "slack", None), getattr(skip, "along", None)
    clear = min(0.0, getattr(skip, "clear", 0.0))
    near = np.zeros(ids.size, dtype=bool)  # its last lattice sample had density
    rgb, alpha = np.zeros((ids.size, 3)), np.zeros(ids.size)
    lim = 1.0 - epsilon
    total = max(ids.size, 1)

    def leave(gone):  # rays at packed positions ``gone`` (ascending) are done: write them out
        nonlocal ids, o, d, tn, tf, jj, kk, wake, near, rgb, alpha, t
        out[ids[gone], :3] = rgb[gone]
        out[ids[gone], 3] = alpha[gone]
        # Rays are independent, so their order does not matter: the staying rays at the end
        # fill the holes, and the cost follows the rays that leave, not those that stay.
        m = ids.size - gone.size
        tail = np.ones(gone.size, dtype=bool)
        tail[gone[gone >= m] - m] = False
        holes, fill = gone[gone < m], m + np.flatnonzero(tail)
        packed = [ids, d, tn, tf, jj, kk, wake, near, rgb, alpha, t] + ([] if shared else [o])
        for a in packed:
            a[holes] = a[fill]
        ids, d, tn, tf, jj, kk, wake, near, rgb, alpha, t = (a[:m] for a in packed[:11])
        if not shared:
            o = o[:m]

    def composite(at, D, c, a):
        """Add the samples (columns, in order along each ray) to the rays ``at``; returns
        which rays are finished (opaque, or at the inner surface)."""
        done = np.zeros(at.size, dtype=bool)
        acc, al = np.take(rgb, at, axis=0), alpha[at]  # gathered once: the columns work on them in place
        for k in range(a.shape[1]):
            w = (1.0 - al) * np.where(done, 0.0, a[:, k])
            acc += w[:, None] * c[:, k]
            al += w
            done |= (D[:, k] >= 1.0) | (al >= lim)
        rgb[at], alpha[at] = acc, al
        return done

    def lattice(rows):
        """The lattice samples of rays ``rows``: (D, rgb, extinction, which show density)."""
        D, c, ext = _evaluate(sample, (o if shared else _take(o, rows)) + t[rows, None] * _take(d, rows), sigma)
        stats["samples"] += D.size
        shows = (D > 0) | (ext > 0)
        near[rows] = shows
        return D, c, ext, np.flatnonzero(shows)

    def segments(rows, end=None):
        """The segments ending at the lattice samples of rays ``rows``, at the step: their
        r - 1 inner samples, then the lattice sample's own (``end`` = its (D, rgb,
        extinction) where known, else sampled with them). Returns [(rays, D, rgb,
        opacity)], columns in order along the rays."""
        back = (np.arange(1, r + (end is None)) - r) * sub
        parts = []
        per = max(1, SAMPLE_CHUNK // r)  # rays per sampler call, so its arrays stay bounded
        for i in range(0, rows.size, per):
            at = rows[i:i + per]
            q = (o if shared else _take(o, at))[:, None, :] + (t[at][:, None] + back)[..., None] * _take(d, at)[:, None, :]
            Dk, ck, ek = _evaluate(dense, q.reshape(-1, 3), sigma)
            stats["samples"] += Dk.size
            Dk, ck, ek = Dk.reshape(at.size, -1), ck.reshape(at.size, -1, 3), ek.reshape(at.size, -1)
            if end is not None:
                De, ce, ee = (a[i:i + per] for a in end)
                Dk, ek = np.column_stack([Dk, De]), np.column_stack([ek, ee])
                ck = np.concatenate([ck, ce[:, None]], axis=1)
            parts.append((at, Dk, ck, _opacity(Dk, ek, sub)))
        return parts

    while ids.size and stats["steps"] < max_steps:
        stats["steps"] += 1
        if progress is not None:
            progress(1.0 - ids.size / total)
        t = tn + (kk + jj) * stride
        past = np.flatnonzero(~(t < tf))
        if past.size:
            leave(past)
            if not ids.size:
                break
        rows = slice(None)  # the rays sampled this round
        if skip is not None:
            ask = np.flatnonzero(~near & (kk >= wake))
            if ask.size:
                oa, da = (o if shared else _take(o, ask)), _take(d, ask)
                gap = along(oa, da, t[ask]) if along is not None else skip(oa + t[ask, None] * da)
                # D = 0 at every lattice point closer than the bound, this one included
                # when it is positive, or above the bound's ``clear``: passed, not sampled.
                jump = np.ceil(gap / stride)
                if clear < 0:
                    jump[(gap > clear) & (jump < 1)] = 1.0
                far = jump >= 1
                if slack is not None:  # m strides on, the bound is at most gap + m stride + slack
                    wake[ask] = kk[ask] + np.maximum(1.0, np.ceil((clear - gap - slack) / stride))
                if far.any():  # these rays move on whole strides and are sampled next round
                    kk[ask[far]] += jump[far]
                    stats["skipped"] += int(jump[far].sum())
                    keep = np.ones(ids.size, dtype=bool)
                    keep[ask[far]] = False
                    rows = np.flatnonzero(keep)
                    if not rows.size:
                        continue
        kk[rows] += 1
        if r == 1:  # the lattice is the step: each sample stands for one step
            D, c, ext, hit = lattice(rows)
            at = hit if isinstance(rows, slice) else rows[hit]
            parts = [(at, D[hit, None], _take(c, hit)[:, None], _opacity(D[hit], ext[hit], sub)[:, None])]
        else:  # a segment either of whose ends shows density is sampled at the step
            rows = np.arange(ids.size) if isinstance(rows, slice) else rows
            inside = near[rows]
            lone, rows = rows[~inside], rows[inside]  # rays in the medium: their whole segment at once
            D, c, ext, enter = lattice(lone)
            whole = segments(rows)
            for at, Dk, _, a in whole:
                near[at] = (Dk[:, -1] > 0) | (a[:, -1] > 0)
            parts = segments(lone[enter], (D[enter], _take(c, enter), ext[enter])) + whole
        finished = [at[composite(at, *cols)] for at, *cols in parts if at.size]
        finished = np.concatenate(finished) if finished else np.zeros(0, dtype=np.intp)
        if finished.size:
            leave(np.sort(finished))
    if ids.size:  # stopped by max_steps
        out[ids, :3] = rgb
        out[ids, 3] = alpha
    return out, stats
