"""Chunk maps on the kept threads: in order, nested without a deadlock, and nothing left running."""
import threading
import time

import pytest

from core.field import parallel
from core.field.parallel import map_chunks


def _with_timeout(fn, seconds=20):
    box = {}
    t = threading.Thread(target=lambda: box.setdefault("out", fn()), daemon=True)
    t.start()
    t.join(seconds)
    assert not t.is_alive(), "map_chunks did not return (a deadlock?)"
    return box["out"]


def test_results_come_in_order_from_threads_kept_between_calls():
    first = map_chunks(lambda i: (i * i, threading.get_ident()), range(40), threads=2)
    second = map_chunks(lambda i: (i, threading.get_ident()), range(40), threads=2)
    assert [r for r, _ in first] == [i * i for i in range(40)] and [r for r, _ in second] == list(range(40))
    ids = {t for _, t in first} | {t for _, t in second}
    assert threading.get_ident() not in ids and len(ids) <= 2


def test_a_chunk_that_maps_chunks_of_its_own_does_not_wait_for_itself():
    # Every kept thread busy with an outer item that maps inner ones: had the inner items gone
    # to the same two threads, each outer item would wait on work queued behind it.
    def outer(i):
        time.sleep(0.01)
        return sum(map_chunks(lambda k: i * 100 + k, range(8), threads=2))
    out = _with_timeout(lambda: map_chunks(outer, range(6), threads=2))
    assert out == [sum(i * 100 + k for k in range(8)) for i in range(6)]


def test_an_error_ends_the_call_only_once_nothing_runs_and_the_rest_never_start():
    lock, running, started = threading.Lock(), [0], []

    def fn(i):
        with lock:
            running[0] += 1
            started.append(i)
        try:
            time.sleep(0.02)
            if i == 3:
                raise RuntimeError("item 3")
            return i
        finally:
            with lock:
                running[0] -= 1

    with pytest.raises(RuntimeError, match="item 3"):
        map_chunks(fn, range(200), threads=2)
    assert running[0] == 0
    assert len(started) < 50, len(started)  # the queued items were cancelled, not run
    time.sleep(0.1)
    assert running[0] == 0 and len(started) < 50


def test_a_cancel_from_tick_stops_within_the_few_in_flight():
    started = []

    class Cancel(Exception):
        pass

    def tick(fraction):
        if fraction >= 0.1:
            raise Cancel

    def fn(i):
        started.append(i)
        time.sleep(0.005)
    with pytest.raises(Cancel):
        map_chunks(fn, range(100), threads=2, tick=tick)
    time.sleep(0.05)
    assert 10 <= len(started) <= 10 + 2 * 2, len(started)


def test_a_forked_process_makes_its_own_threads(monkeypatch):
    map_chunks(lambda i: i, range(4), threads=2)
    monkeypatch.setattr(parallel.os, "getpid", lambda: -1)
    assert map_chunks(lambda i: i + 1, range(4), threads=2) == [1, 2, 3, 4]
    assert (-1, 2) in parallel._pools
    parallel._pools.pop((-1, 2)).shutdown()
