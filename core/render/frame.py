"""Rendering a scene: the medium of one frame, then an image (``render``); ``core.output.bake`` bakes it.

The medium is what both share: the validated scene, its distance field, the sampler
(textures, layers, clips) and the empty-space skipping bound.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

from ..description import animation, control, objects
from ..description.schema import validate
from ..field.build import Field, build_field, combine_needs, radii, reach, world_textures
from ..field.cache import FieldCache, fingerprint
from ..field.grid import axis_lipschitz, gradient as field_gradient, sample_gradient
from ..field import processes
from ..field.parallel import THREADS, available_memory
from ..field.sources import cached_source, texture_unit
from ..texture.chain import displacement_bound, displacement_box, finest_length, surface_reach
from ..texture.noise import pixel_jitter
from ..texture.sampler import make_sampler, splits
from .compose import march_media
from .march import PARALLEL_FROM, auto_camera, camera_rays, merged_stats, pixel_size
from .pixels import auto_levels, check_adaptive, refine
from .skip import bound_for, coarse, fine, refinable


class Cancelled(Exception):
    """Raised by a progress callback to stop a render or bake; nothing is returned or written."""


@dataclass
class Medium:
    """What render and bake share for one frame: the field, the sampler, the skip bound."""
    s: dict
    field: Field
    sample: object
    dense: object  # the same sampler, faster where most points have density (``march``'s refined segments)
    skip: object
    sigma: float
    step: float
    stride: float
    r_inner: float
    r_outer: float
    amax: float
    t_field: float
    done: float = 0.0  # the share of the run's progress the field build took (0: cached)
    fine_skip: object = None  # a tighter skip bound, built on first use (``core.render.skip.fine``), or None


def animation_reach(scene, s, unit):
    """What a scene needs of its field (``core.field.build.reach``), over all its frames when animated."""
    if not scene.get("animation"):
        return reach(s, unit)
    return combine_needs([reach(validate(scene, fr), unit) for fr in animation.frames(scene)])


def _steps(s, texs, h):
    """The march's step and stride (``core.render.march``): the scene's (world units or
    voxels), else the textures' own in voxels (the finest of each); a stride of 0, or one
    below the step, is the step."""
    m = s["march"]

    def pick(key, own):
        if m.get(key) is not None:
            return float(m[key])
        if m.get(key + "_voxels") is not None:
            return float(m[key + "_voxels"]) * h
        return own * h
    step = pick("step", min(t["step"] for t in texs))
    return step, max(step, pick("stride", min(t["stride"] or t["step"] for t in texs)))


FIELD_SHARE = 0.3  # of a run's progress bar, when it builds its distance field
_MEMO_LOCK = threading.Lock()


def later(progress, start):
    """``progress`` for the rest of a run whose first ``start`` is done (None stays None)."""
    if progress is None or start == 0:
        return progress
    return lambda f: progress(start + (1.0 - start) * f)


def medium(scene, frame=None, field=None, cache=None, light=None, progress=None, checked=None):
    """The ``Medium`` of ``scene`` at ``frame`` (building or reusing its field).

    ``progress(fraction)``, if given, follows the field's build over the first
    ``FIELD_SHARE`` (``Medium.done`` says whether one was built) and may raise to cancel.
    ``checked``: ``validate(scene, frame)`` where the caller has it already.
    """
    if objects.is_multi(scene):
        scene, checked = objects.single(scene, "a medium"), None
    cache = cache if cache is not None else FieldCache(capacity=4)
    s = checked if checked is not None else validate(scene, frame)
    t0 = time.perf_counter()
    built = []

    def building(f):
        built.append(f)
        progress(FIELD_SHARE * f)
    if field is None:
        unit = texture_unit(s, cached_source(s["source"], cache))
        # Every frame of an animation needs the same reach (all frames'): find it once.
        needs = cache.memo(("reach", fingerprint(scene), unit), lambda: animation_reach(scene, s, unit))
        field = build_field(s, cache, needs, building if progress is not None else None)
    t_field = time.perf_counter() - t0
    grid = field.grid
    r_inner, r_outer = radii(s, field.unit)
    texs = world_textures(s, field.unit)
    amax = max(displacement_bound(t) for t in texs)
    if r_outer + amax > field.reach * (1 + 1e-9):
        raise ValueError(f"the field given was built for a reach of {field.reach:.4g} but this scene needs "
                         f"{r_outer + amax:.4g} (r_outer + displacement): build it for this scene")
    h = float(grid.spacing.min())

    def gradient(p):
        return field_gradient(grid, p)

    def distance_gradient(p):
        return sample_gradient(grid, p)

    seed = int(s.get("seed", 0))
    light = light if light is not None else s.get("light")
    normal_step = 0.5 * h if (light or {}).get("normals", "density") == "density" else None

    lip = None
    if any(splits(t) for t in texs):  # a pass over the field, once per field, only if it is used
        with _MEMO_LOCK:
            if "lipschitz" not in field.memo:
                field.memo["lipschitz"] = axis_lipschitz(grid)
        lip = field.memo["lipschitz"]

    def sampler(t, lip=lip):
        return make_sampler(t, grid.sample, gradient, r_inner, r_outer, light, seed, normal_step, lip, s["time"],
                            distance_gradient)

    def sigma(t):
        return t["opacity"] / (r_outer - r_inner)

    sample = sampler(texs[0])
    dense = sampler(texs[0], None) if lip is not None else sample  # no warp split: for points in the medium
    if s.get("layers"):
        layers = [(control.clip_weight(layer, grid, field.room, cache, f"layers[{i}].clip"), sampler(t), sigma(t))
                  for i, (layer, t) in enumerate(zip(s["layers"], texs[1:]))]
        sample = dense = control.layered_sampler(sample, sigma(texs[0]), layers)
    skip = coarse(field, [displacement_box(t) for t in texs], r_outer, max(surface_reach(t) for t in texs))
    fine_skip = None
    if refinable(texs):
        fine_skip = fine(field, texs, r_outer, seed, s["time"], skip)
    return Medium(s, field, sample, dense, skip, sigma(texs[0]), *_steps(s, texs, h), r_inner, r_outer, amax,
                  t_field, FIELD_SHARE if built else 0.0, fine_skip)


def finest_detail(md):
    """The shortest length a medium's image or bake must resolve: the textures' finest
    lengths (``core.texture.finest_length``), half the soft region's width and the field's voxel."""
    texs = world_textures(md.s, md.field.unit)
    return min([finest_length(t) for t in texs]
               + [0.5 * (md.r_outer - md.r_inner), float(md.field.grid.spacing.min())])


# What a render holds per pixel at its peak (rays, their march state, the image in float64
# and float32), measured with tracemalloc between 512**2 and 1024**2 pixels: about 300 bytes.
BYTES_PER_PIXEL = 320


def check_image_memory(width, height, available=None):
    """Refuse, before any work, an image whose render would not fit in three quarters of the
    memory available now, naming its size and the memory it needs."""
    need = width * height * BYTES_PER_PIXEL
    limit = 0.75 * (available_memory() if available is None else available)
    if need > limit:
        raise ValueError(f"a {width} x {height} image needs about {need / (1 << 30):.1f} GiB to render, "
                         f"but {limit / (1 << 30):.1f} GiB is free to use: render it smaller")


def media(scene, frame=None, field=None, cache=None, progress=None, checked=None):
    """The ``Medium`` of every object of ``scene`` (``core.description.objects``): a list,
    and whether building their fields took a share of ``progress`` (``Medium.done``).

    Each object's field is its own (its box, voxel size, band and cache entry); the fields
    built share the first ``FIELD_SHARE`` of the progress, an object after another."""
    checked = checked if checked is not None else validate(scene, frame)
    if not objects.is_multi(scene):
        md = medium(scene, frame, field, cache, progress=progress, checked=checked)
        return [md], md.done
    if field is not None:
        raise ValueError("a field given to render belongs to one object: a scene of several objects builds "
                         "(or takes from the cache) each object's own")
    parts = objects.split(scene)
    cache = cache if cache is not None else FieldCache(capacity=4 * len(parts))
    cache.reserve(4 * len(parts))
    out = []
    for k, ((_, own), s) in enumerate(zip(parts, checked["objects"])):
        def share(x, k=k):  # medium reports FIELD_SHARE * its build's fraction
            progress(FIELD_SHARE * (k + x / FIELD_SHARE) / len(parts))
        out.append(medium(own, frame, None, cache, progress=share if progress is not None else None, checked=s))
    return out, max(md.done for md in out)


def _union(boxes):
    return (np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0))


def render(scene, field=None, frame=None, cache=None, progress=None):
    """Render a scene dict (at ``frame``, if animated). Returns (rgba float32 (H, W, 4), info dict).

    ``field``: an optional ``build_field`` result to reuse (a scene of one object; the same
    source and field settings, built for at least this scene's reach); ``cache``: a
    ``FieldCache`` shared between calls, so fields are built once per source, voxel size
    and band; ``progress(fraction)`` is called as rays finish and may raise ``Cancelled``.
    A scene of several objects marches them all at once (``core.render.compose``). ``info``
    describes the first object at its top level, and every object in ``info["objects"]``.
    """
    checked = validate(scene, frame)
    check_image_memory(checked["image"]["width"], checked["image"]["height"])
    mds, done = media(scene, frame, field, cache, progress=progress, checked=checked)
    m = checked["march"]
    boxes = [md.field.grid.bounds() for md in mds]
    cam = checked.get("camera") or auto_camera(*_union([md.field.view for md in mds]))
    W, H = checked["image"]["width"], checked["image"]["height"]
    seed = int(checked.get("seed", 0))
    jitter = m.get("jitter", True)  # per pixel marched (adaptive pixels march some)
    eps = float(m.get("epsilon", 1e-3))
    rest = later(progress, done)
    stats = {"samples": 0, "skipped": 0, "steps": 0}

    def march_tile(pix, tick, threads=None, bounds=None):  # pix: flat pixel indices, or None for all
        org, dirs = camera_rays(cam, W, H, pix)
        jit = pixel_jitter(W * H if pix is None else pix, seed) if jitter else None
        return march_media(org, dirs, mds, jit, m.get("skip", True), eps, progress=tick, threads=threads,
                           bounds=bounds)

    bg = checked["image"].get("background")

    def finish(rgba):  # premultiplied (n, 4) -> the image's pixels, float32
        if bg is not None:
            out = rgba.astype(np.float32)
            out[:, :3] = rgba[:, :3] + (1.0 - rgba[:, 3:4]) * np.asarray(bg, dtype=np.float64)
            out[:, 3] = 1.0
            return out
        a = rgba[:, 3:4]  # straight alpha for files, divided in float64 and stored as float32 in one pass
        out = np.zeros(rgba.shape, dtype=np.float32)
        np.divide(rgba[:, :3], a, out=out[:, :3], where=a > 0)
        out[:, 3:] = a
        return out

    def march_pixels(idx, share=(0.0, 1.0), then=None):  # idx: flat pixel indices, or None for all
        a, b = share
        tick = None if rest is None else (lambda f: rest(a + (b - a) * f))
        count = W * H if idx is None else len(idx)
        if processes.enabled() and THREADS > 1 and count >= FORK_PIXELS:
            # the skip bounds chosen for the whole call, its pixels standing for its rays
            bounds = [bound_for(md, count) for md in mds] if m.get("skip", True) else None
            rgba, st = _forked_pixels(march_tile, bounds, W * H, idx, tick, then)
        else:
            rgba, st = march_tile(idx, tick)
            rgba = rgba if then is None else then(rgba)
        for key in stats:
            stats[key] += st[key]
        return rgba

    t1 = time.perf_counter()
    adaptive = check_adaptive(m.get("adaptive"))
    levels = 0
    if adaptive["tolerance"] > 0:
        levels = adaptive["levels"] or max(auto_levels(finest_detail(md) / pixel_size(cam, H, *box))
                                           for md, box in zip(mds, boxes))
    if levels:
        img, marched = refine(march_pixels, W, H, adaptive["tolerance"], levels)
        img = finish(img.reshape(-1, 4)).reshape(H, W, 4)
    else:  # every pixel: each tile finishes its own
        img, marched = march_pixels(None, then=finish).reshape(H, W, 4), W * H
    t_march = time.perf_counter() - t1
    names = checked.get("names") or [objects.default_name(scene, 0)]
    each = [{"name": name, "field_seconds": md.t_field, "grid": md.field.grid.shape,
             "voxel_size": float(md.field.grid.spacing.min()), "step": md.step, "stride": md.stride,
             "r_inner": md.r_inner, "r_outer": md.r_outer, "max_displacement": md.amax} for name, md in zip(names, mds)]
    info = {**each[0], "field_seconds": sum(md.t_field for md in mds), "march_seconds": t_march,
            "samples": stats["samples"], "skipped": stats["skipped"], "steps": stats["steps"],
            "pixels_marched": marched, "adaptive_levels": levels, "camera": cam, "objects": each}
    del info["name"]
    return img.astype(np.float32, copy=False), info


FORK_PIXELS = 2 * PARALLEL_FROM  # pixels a call marches from which tiles of them fork (about half meet the box)


def _forked_pixels(march_tile, bounds, total, idx, tick, then=None):
    """``march_tile`` over the pixels (flat indices ``idx``, None: all ``total``) in ``THREADS``
    interleaved tiles of them, each in its own process but the first (``core.field.processes``):
    the rays' setup (their directions and boxes) and every object's march split with them,
    and ``then(rgba) -> pixels (float32)`` if given. The skip ``bounds`` (None: no skipping)
    are built first, here, once (their sub-cells a part a tile). Returns (rgba, stats)."""
    pix = np.arange(total) if idx is None else np.asarray(idx)
    for bound in bounds or []:
        bound.grid()
    rgba = processes.shared_array((len(pix), 4), np.float64 if then is None else np.float32)
    tiles = [slice(i, None, THREADS) for i in range(THREADS)]

    def tile(i, report):
        for bound in bounds or []:  # a new frame's sub-cells: a part each, found side by side
            bound.fill(i, THREADS)
        part, st = march_tile(pix[tiles[i]], report, threads=1, bounds=bounds)
        rgba[tiles[i]] = part if then is None else then(part)
        return st
    ok = False
    try:
        stats = processes.fork_map(tile, range(THREADS), tick)
        ok = True
    finally:
        for bound in bounds or []:
            bound.settle(ok)
    return rgba, merged_stats(stats)


def render_frames(scene, cache=None, frames=None, progress=None):
    """Render an animated scene frame by frame: yields (frame, rgba, info).

    Every frame renders exactly as ``render(scene, frame=N)`` alone would; the distance
    field is built once (for the largest reach of any frame) and shared.
    """
    cache = cache if cache is not None else FieldCache(capacity=4)
    for fr in (frames if frames is not None else animation.frames(scene)):
        img, info = render(scene, frame=fr, cache=cache, progress=progress)
        yield fr, img, info
