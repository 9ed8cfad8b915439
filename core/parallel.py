"""Two-thread chunk maps: NumPy releases the GIL inside its loops, and the machines we
target have two cores or more."""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

THREADS = 2


def map_chunks(fn, items, threads=None):
    """Call ``fn`` on every item, on ``threads`` threads (default ``THREADS``); results in order."""
    items = list(items)
    n = THREADS if threads is None else threads
    if len(items) < 2 or n < 2:
        return [fn(it) for it in items]
    with ThreadPoolExecutor(n) as ex:
        return list(ex.map(fn, items))
