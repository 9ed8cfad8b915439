"""Adaptive pixels (core.render.pixels) and the marcher's tiles on both cores: against full marches."""
import os
import sys
import threading

import numpy as np
import pytest

import core.render.march as march_module
from core.field import processes
from core.render.march import march
from core.render.pixels import auto_levels, refine
from core.render.frame import Cancelled
from core.scene import render, validate


def pixels_of(fn, width, height, log=None):
    """A ``march_pixels`` that 'marches' pixel (row, col) as fn(row, col) -> rgba (k, 4)."""
    def march_pixels(idx, share):
        assert 0 <= share[0] < share[1] <= 1
        if log is not None:
            log.append(np.asarray(idx))
        r, c = np.divmod(np.asarray(idx), width)
        return fn(r.astype(float), c.astype(float))
    return march_pixels


def truth(fn, width, height):
    r, c = np.mgrid[0:height, 0:width].astype(float)
    return fn(r.ravel(), c.ravel()).reshape(height, width, 4)


def ramp(r, c):  # a linear image: the mean of two or four neighbours is exact
    return np.stack([r / 100, c / 200, (r + c) / 300, np.full_like(r, 0.5)], axis=1)


def disk(r, c):  # a convex shape: its inside is the convex hull of any neighbours inside it
    inside = (r - 41.3) ** 2 + (c - 57.7) ** 2 < 30.2 ** 2
    return np.where(inside[:, None], [0.9, 0.5, 0.1, 1.0], 0.0)


@pytest.mark.parametrize("levels", [1, 2, 3])
def test_a_linear_image_is_exact_from_a_coarse_lattice(levels):
    W, H = 101, 64
    img, n = refine(pixels_of(ramp, W, H), W, H, tolerance=0.5, levels=levels)
    assert np.allclose(img, truth(ramp, W, H), atol=1e-12)
    assert n < W * H * (1.5 / 4 ** levels + 0.05)  # the lattice, and the far edges' strips


def test_a_convex_silhouette_is_exact_and_only_its_edge_is_refined():
    W, H, log = 120, 90, []
    img, n = refine(pixels_of(disk, W, H, log), W, H, tolerance=0.01, levels=3)
    assert np.array_equal(img, truth(disk, W, H))
    idx = np.concatenate(log)
    assert idx.size == n == np.unique(idx).size  # no pixel marched twice
    assert n < 0.35 * W * H


def test_disagreeing_neighbours_are_marched_and_tolerance_zero_marches_every_difference():
    W, H = 64, 48
    rng = np.random.default_rng(1)
    noise = rng.random((H * W, 4))
    img, n = refine(pixels_of(lambda r, c: noise[(r * W + c).astype(int)], W, H), W, H, tolerance=0.0)
    assert np.array_equal(img, noise.reshape(H, W, 4)) and n == W * H


@pytest.mark.parametrize("W, H", [(1, 1), (1, 9), (7, 1), (5, 7), (17, 16)])
def test_every_pixel_is_filled_at_odd_sizes(W, H):
    img, n = refine(pixels_of(disk, W, H), W, H, tolerance=0.01, levels=2)
    assert img.shape == (H, W, 4) and np.all(np.isfinite(img)) and n <= W * H


SCENE = {"image": {"width": 96, "height": 80}, "field": {"resolution": 48}}


def test_adaptive_render_is_close_to_the_full_one_and_marches_fewer_pixels():
    full, fi = render(SCENE)
    part, pi = render({**SCENE, "march": {"adaptive": {"tolerance": 0.02, "levels": 2}}})
    assert pi["pixels_marched"] < 0.6 * fi["pixels_marched"] and pi["samples"] < fi["samples"]
    err = np.abs(part.astype(float) - full)
    assert np.sqrt(np.mean(err ** 2)) < 0.01
    off, _ = render({**SCENE, "march": {"adaptive": {"tolerance": 0}}})
    assert np.array_equal(off, full)


def test_auto_levels_keep_the_lattice_within_the_finest_detail():
    assert [auto_levels(x) for x in (np.nan, 0.5, 1.99, 2.0, 3.9, 5.2, 1e6)] == [0, 0, 0, 1, 1, 2, 6]
    # At 256 x 256 a voxel of the default scene spans about a pixel: every pixel is marched.
    small, info = render({**SCENE, "image": {"width": 256, "height": 256},
                          "march": {"adaptive": {"tolerance": 0.02}}})
    assert info["adaptive_levels"] == 0 and info["pixels_marched"] == 256 * 256
    assert np.array_equal(small, render({**SCENE, "image": {"width": 256, "height": 256}})[0])
    _, big = render({**SCENE, "image": {"width": 1024, "height": 1024}, "march": {"adaptive": {"tolerance": 0.02}}})
    assert big["adaptive_levels"] >= 1 and big["pixels_marched"] < 0.5 * 1024 ** 2


@pytest.mark.parametrize("spec, words", [({"tolerance": 2}, "march.adaptive: 'tolerance' must lie in"),
                                         ({"levels": 9}, "march.adaptive: 'levels' must lie in"),
                                         ({"levels": 1.5}, "march.adaptive: 'levels' must be a whole"),
                                         ({"levels": -1}, "march.adaptive: 'levels' must lie in"),
                                         ({"tol": 0.1}, "march.adaptive must be an object"),
                                         (0.1, "march.adaptive must be an object")])
def test_bad_adaptive_settings_are_refused_by_name(spec, words):
    with pytest.raises(ValueError, match=words):
        validate({"march": {"adaptive": spec}})


def _rays(n, seed=0):
    rng = np.random.default_rng(seed)
    o = np.column_stack([rng.uniform(-1, 1, (n, 2)), np.full(n, -3.0)])
    d = np.tile([0.0, 0.0, 1.0], (n, 1))
    return o, d, np.full(n, 1.0), np.full(n, 5.0)


def _ball(p):
    D = np.clip(1.0 - np.linalg.norm(p - [0, 0, 0], axis=1), 0, 1)
    return D, np.repeat(D[:, None], 3, axis=1)


def _split_from(monkeypatch, rays):
    monkeypatch.setattr(march_module, "PARALLEL_FROM", rays)
    monkeypatch.setattr(march_module, "THREADED_FROM", rays)


@pytest.fixture(params=["threads", "processes"])
def tiles(request, monkeypatch):
    """The march's tiles on threads, or (Linux) on forked processes."""
    if request.param == "processes" and not sys.platform.startswith("linux"):
        pytest.skip("forked tiles are Linux's")
    monkeypatch.setattr(processes, "_ALLOWED", [request.param == "processes"])
    return request.param


def test_tiles_give_the_same_image_as_one(monkeypatch, tiles):
    _split_from(monkeypatch, 16)
    o, d, tn, tf = _rays(999)
    a, sa = march(o, d, tn, tf, _ball, 0.05, threads=1)
    b, sb = march(o, d, tn, tf, _ball, 0.05, threads=2)
    c, _ = march(o, d, tn, tf, _ball, 0.05, threads=3)
    assert np.array_equal(a, b) and np.array_equal(a, c) and sa["samples"] == sb["samples"]


def test_only_rays_that_meet_the_box_count_towards_threading(monkeypatch):
    _split_from(monkeypatch, 100)
    monkeypatch.setattr(processes, "_ALLOWED", [False])
    o, d, tn, tf = _rays(400)
    tf[60:] = tn[60:]  # only 60 rays meet the box: one thread, the caller's
    seen = set()

    def where(p):
        seen.add(threading.get_ident())
        if len(seen) < 2 and threading.get_ident() != threading.main_thread().ident:
            threading.Event().wait(0.01)  # a tile waits for the other to start: one thread took both, now and then
        return _ball(p)
    a, _ = march(o, d, tn, tf, where, 0.05, threads=2)
    assert seen == {threading.get_ident()}
    tf[:] = 5.0  # all 400 do: two tiles, in the pool's threads
    seen.clear()
    march(o, d, tn, tf, where, 0.05, threads=2)
    assert threading.get_ident() not in seen and len(seen) == 2
    assert np.array_equal(a[:60], march(o[:60], d[:60], tn[:60], tf[:60], _ball, 0.05, threads=1)[0])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forked tiles are Linux's")
def test_forked_tiles_run_in_the_caller_and_a_child_and_leave_none(monkeypatch, tmp_path):
    """Past PARALLEL_FROM rays meeting the box, one tile runs in the caller, the other in a
    forked child (each writes its process id as it samples); below it, the caller alone. No
    child is left afterwards."""
    _split_from(monkeypatch, 100)
    monkeypatch.setattr(processes, "_ALLOWED", [True])
    log = tmp_path / "pids"

    def where(p):
        with open(log, "a") as f:
            f.write(f"{os.getpid()}\n")
        return _ball(p)
    o, d, tn, tf = _rays(400)
    tf[60:] = tn[60:]
    march(o, d, tn, tf, where, 0.05, threads=2)
    assert set(log.read_text().split()) == {str(os.getpid())}
    log.unlink()
    tf[:] = 5.0
    march(o, d, tn, tf, where, 0.05, threads=2)
    pids = set(log.read_text().split())
    assert str(os.getpid()) in pids and len(pids) == 2
    child = int((pids - {str(os.getpid())}).pop())
    with pytest.raises(ProcessLookupError):  # reaped: no such process now
        os.kill(child, 0)


def test_tiles_report_progress_in_the_callers_thread_and_stop_on_cancel(monkeypatch, tiles, tmp_path):
    _split_from(monkeypatch, 16)
    o, d, tn, tf = _rays(4000)
    caller, seen = threading.get_ident(), []
    log = tmp_path / "calls"

    def slow(p):  # long enough for the caller to be asked about progress
        with open(log, "a") as f:
            f.write(f"{os.getpid()}\n")
        threading.Event().wait(0.02)
        return _ball(p)

    def progress(f):
        seen.append((threading.get_ident(), f))
        if len(seen) == 3:
            raise Cancelled()
    with pytest.raises(Cancelled):
        march(o, d, tn, tf, slow, 0.05, progress=progress, threads=2)
    assert len(seen) == 3 and all(t == caller for t, _ in seen)
    assert all(0 <= f <= 1 for _, f in seen)
    # The tiles stopped at their next step (a forked one is killed): a whole march samples
    # 80 steps in each tile, and none samples after the call returns.
    calls = len(log.read_text().split())
    assert calls < 60
    threading.Event().wait(0.1)
    assert len(log.read_text().split()) == calls


def test_an_error_in_one_tile_reaches_the_caller(monkeypatch, tiles):
    _split_from(monkeypatch, 16)
    o, d, tn, tf = _rays(500)

    def bad(p):
        if (p[:, 0] > 0.9).any():
            raise FloatingPointError("sampler failed")
        return _ball(p)
    with pytest.raises(FloatingPointError, match="sampler failed"):
        march(o, d, tn, tf, bad, 0.05, threads=2)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forked tiles are Linux's")
@pytest.mark.parametrize("adaptive", [None, {"tolerance": 0.02, "levels": 2}])
def test_a_frame_s_pixels_in_forked_tiles_are_the_same_image(monkeypatch, adaptive):
    """Past FORK_PIXELS a frame's pixels are split into tiles marched in forked processes
    (rays, boxes and march each): the same bits and counts as one process."""
    import core.render.frame as frame_module
    scene = {"image": {"width": 64, "height": 48}, "field": {"resolution": 32}, "march": {"adaptive": adaptive}}
    monkeypatch.setattr(processes, "_ALLOWED", [False])
    a, ia = render(scene)
    monkeypatch.setattr(processes, "_ALLOWED", [True])
    monkeypatch.setattr(frame_module, "FORK_PIXELS", 100)
    calls = []
    real = processes.fork_map
    monkeypatch.setattr(processes, "fork_map", lambda *x, **k: calls.append(1) or real(*x, **k))
    b, ib = render(scene)
    assert calls and np.array_equal(a, b)
    assert (ia["samples"], ia["pixels_marched"]) == (ib["samples"], ib["pixels_marched"])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forked tiles are Linux's")
def test_a_cancel_stops_a_frame_s_forked_tiles(monkeypatch):
    import core.render.frame as frame_module
    monkeypatch.setattr(processes, "_ALLOWED", [True])
    monkeypatch.setattr(frame_module, "FORK_PIXELS", 100)
    seen = []

    def progress(f):
        seen.append(f)
        if len(seen) == 4:
            raise Cancelled()
    pids = []
    spawn = processes._spawn
    monkeypatch.setattr(processes, "_spawn", lambda *a: (lambda got: pids.append(got[0]) or got)(spawn(*a)))
    from core.field.cache import FieldCache
    scene, cache = {"image": {"width": 96, "height": 96}, "field": {"resolution": 32}}, FieldCache()
    render({**scene, "image": {"width": 8, "height": 8}}, cache=cache)  # the field first: the reports are the march's
    with pytest.raises(Cancelled):
        render(scene, cache=cache, progress=progress)
    assert pids
    for pid in pids:  # every child killed and reaped
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
