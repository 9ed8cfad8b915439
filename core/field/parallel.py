"""The machine's resources: two-thread chunk maps (NumPy releases the GIL inside its loops,
and the machines we target have two cores or more) and the memory available now."""
from __future__ import annotations

import os
from collections import deque
from concurrent.futures import ThreadPoolExecutor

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
    threads) are done.
    """
    items = list(items)
    n = THREADS if threads is None else threads
    total = max(len(items), 1)
    if len(items) < 2 or n < 2:
        out = []
        for it in items:
            out.append(fn(it))
            if tick is not None:
                tick(len(out) / total)
        return out
    with ThreadPoolExecutor(n) as ex:
        if tick is None:
            return list(ex.map(fn, items))
        todo, pending, out = deque(items), deque(), []
        while todo or pending:
            while todo and len(pending) < 2 * n:
                pending.append(ex.submit(fn, todo.popleft()))
            out.append(pending.popleft().result())
            tick(len(out) / total)
        return out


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
