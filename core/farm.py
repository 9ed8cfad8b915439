"""Frames as tasks on a Dask cluster: ``python -m core render SCENE --frames A B --dask ADDRESS``.

Each frame is one task, ``frame_task``: it renders ``render(scene, frame=N)`` with its
worker's own field cache (a module global, so every worker process builds a field once
and reuses it for its frames), and writes the frame atomically (a temporary file named
after it, renamed into place) into the output folder the workers share. A frame is bit
for bit the one a one-process run makes, as it depends on (scene, frame) alone. A worker
that dies in the middle of a frame loses nothing: Dask runs the task again on another
worker, which first removes what the dead attempt left (its named temporary files).

Dask (``pip install -r requirements-farm.txt``) is needed for this route only; core imports
it when asked to.
"""
from __future__ import annotations

import glob
import os
import time

from .description.animation import frame_path
from .field.cache import FieldCache
from .field.io import temp_prefix
from .output.formats import FORMATS, format_of
from .render.frame import render

_CACHE = FieldCache(capacity=8)  # per worker process: its fields, kept between its frames
RETRIES = 2  # a task that raises is run again this many times (a worker's death is counted apart)


def _distributed():
    try:
        import distributed
    except ImportError:
        raise ValueError("--dask needs Dask's distributed scheduler: pip install -r requirements-farm.txt "
                         "(dask[distributed])") from None
    return distributed


def connect(address):
    """(client, cluster) for ``address``: a scheduler's ("tcp://host:8786") or "local:N", a
    local cluster of N single-threaded worker processes (cluster None for an address). A
    cluster's own workers should run with ``HYPERTEXTURE_THREADS`` set to their cores each;
    Dask's ``MALLOC_TRIM_THRESHOLD_`` (``distributed.nanny.pre-spawn-environ``) is undone
    when a worker imports core (``core.heap``), unless ``HYPERTEXTURE_HEAP=system``."""
    distributed = _distributed()
    if address.startswith("local:"):
        try:
            n = int(address.split(":", 1)[1])
        except ValueError:
            n = 0
        if n < 1:
            raise ValueError(f"--dask local:N needs a number of workers N >= 1, got {address!r}")
        # One core a worker: each marches on one thread (core.field.parallel.THREADS), set in
        # the environment the worker processes start from. And glibc's own malloc trimming:
        # Dask's nanny sets MALLOC_TRIM_THRESHOLD_=65536, which makes the march's large NumPy
        # temporaries about four times slower (measured: 2.3 s a frame against 0.6 s).
        import dask
        before = os.environ.get("HYPERTEXTURE_THREADS")
        os.environ["HYPERTEXTURE_THREADS"] = "1"
        try:
            with dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}):
                cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                                   dashboard_address=None)
        finally:
            if before is None:
                del os.environ["HYPERTEXTURE_THREADS"]
            else:
                os.environ["HYPERTEXTURE_THREADS"] = before
        return distributed.Client(cluster), cluster
    try:
        return distributed.Client(address, timeout="20s"), None
    except (OSError, TimeoutError) as e:
        raise ValueError(f"--dask {address}: no Dask scheduler answers there ({e})") from None


def frame_task(scene, frame, out, view="standard"):
    """Render and write one frame (run on a worker): {frame, path, seconds, built (whether
    it built or loaded anything: a worker's first frame), field_seconds, worker}."""
    path = frame_path(out, frame)
    for stale in glob.glob(os.path.join(os.path.dirname(os.path.abspath(path)), temp_prefix(path) + "*")):
        os.remove(stale)  # what an attempt that died while writing this frame left
    t, misses = time.perf_counter(), _CACHE.misses
    img, info = render(scene, frame=frame, cache=_CACHE)
    FORMATS[format_of(out, "image", "--out", core_only=True)].write(path, img, view=view)
    return {"frame": frame, "path": path, "seconds": time.perf_counter() - t, "built": _CACHE.misses > misses,
            "field_seconds": info["field_seconds"], "worker": os.getpid()}


def render_frames(scene, frames, out, client, view="standard", progress=print, task=frame_task):
    """Run ``task`` (``frame_task``) for every frame on the Dask ``client``; returns their
    results by frame. ``progress(line)`` hears of each frame as it is done."""
    distributed = _distributed()
    futures = client.map(task, [scene] * len(frames), frames, [out] * len(frames), [view] * len(frames),
                         pure=False, retries=RETRIES)
    done = []
    t0 = time.perf_counter()
    for fut in distributed.as_completed(futures):
        r = fut.result()
        done.append(r)
        if progress is not None:
            progress(f"wrote {r['path']}  frame {r['frame']} ({len(done)} of {len(frames)} done, "
                     f"{r['seconds']:.2f} s on worker {r['worker']}, {time.perf_counter() - t0:.1f} s in all)")
    return sorted(done, key=lambda r: r["frame"])
