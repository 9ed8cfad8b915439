"""The machine's resources: two-thread chunk maps (NumPy releases the GIL inside its loops,
and the machines we target have two cores or more) and the memory available now."""
from __future__ import annotations

import os
import threading
from collections import deque
from concurrent.futures import ThreadPoolExecutor, wait

def _threads():
    """Threads a process works with: 2, or ``HYPERTEXTURE_THREADS`` (a farm's worker
    processes, one a core, take 1)."""
    text = os.environ.get("HYPERTEXTURE_THREADS", "2")
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise ValueError(f"HYPERTEXTURE_THREADS must be a whole number >= 1, got {text!r}")
    return n


THREADS = _threads()


def map_chunks(fn, items, threads=None, tick=None):
    """Call ``fn`` on every item, on ``threads`` threads (default ``THREADS``); results in order.

    ``tick(fraction done)``, if given, is called in the caller's thread as items finish
    (so it may touch what only that thread may); it may raise (a cancel) to stop: no
    item is begun after that, and the call ends once the few in flight (twice the
    threads) are done. An error in ``fn`` also ends the call only once no item runs.

    The threads are kept between calls (``_pool``); a call from one of them (a chunk that
    maps chunks of its own) runs its items in that thread.
    """
    items = list(items)
    n = THREADS if threads is None else threads
    total = max(len(items), 1)
    if len(items) < 2 or n < 2 or getattr(_worker, "is_one", False):
        out = []
        for it in items:
            out.append(fn(it))
            if tick is not None:
                tick(len(out) / total)
        return out
    pool = _pool(n)
    todo, pending, out = deque(items), deque(), []
    ahead = len(items) if tick is None else 2 * n
    try:
        while todo or pending:
            while todo and len(pending) < ahead:
                pending.append(pool.submit(fn, todo.popleft()))
            out.append(pending.popleft().result())
            if tick is not None:
                tick(len(out) / total)
        return out
    finally:
        for f in pending:  # after an error: the queued never start, the running finish
            f.cancel()
        wait(pending)


_pools, _pools_lock, _worker = {}, threading.Lock(), threading.local()


def _pool(n):
    """A pool of ``n`` threads, made on first use and kept: making one costs about 0.3 ms, and
    a mesh field maps chunks some fifty times (a scan's holes' caps, a few dozen faces each,
    paid more for the pool than for the work). A process forked from this one makes its own."""
    key = (os.getpid(), n)
    with _pools_lock:
        pool = _pools.get(key)
        if pool is None:
            pool = _pools[key] = ThreadPoolExecutor(n, thread_name_prefix="hypertexture", initializer=_mark_worker)
    return pool


def _mark_worker():
    _worker.is_one = True


def available_memory():
    """Bytes of memory available to this process now (Linux's MemAvailable, else free pages)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return 4 << 30  # unknown (Windows): assume a modest machine
