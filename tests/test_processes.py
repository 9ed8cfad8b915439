"""Forked workers (core.field.processes): results, errors, progress and cancel, shared memory."""
import os
import subprocess
import sys
import threading

import numpy as np
import pytest

from core.field import processes

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forked workers are Linux's")


def test_items_run_in_the_caller_and_in_children_and_come_back_in_order():
    out = processes.fork_map(lambda i, report: (i, os.getpid(), np.arange(i * 100_000)), range(3))
    assert [o[0] for o in out] == [0, 1, 2]
    assert out[0][1] == os.getpid() and len({o[1] for o in out}) == 3
    assert all(np.array_equal(o[2], np.arange(o[0] * 100_000)) for o in out)  # 1.6 MB back in one piece


def test_a_child_s_error_is_raised_here_as_it_was_raised_there():
    def work(i, report):
        if i == 1:
            raise FloatingPointError("child failed")
        return i
    with pytest.raises(FloatingPointError, match="child failed"):
        processes.fork_map(work, range(2))

    class Unpicklable(Exception):
        def __reduce__(self):
            raise TypeError("no")

    def bad(i, report):
        if i:
            raise Unpicklable("strange")
        return i
    with pytest.raises(RuntimeError, match="Unpicklable: strange"):
        processes.fork_map(bad, range(2))


def test_a_child_that_dies_without_a_result_is_an_error():
    def work(i, report):
        if i:
            os._exit(9)
        return i
    with pytest.raises(RuntimeError, match="without a result"):
        processes.fork_map(work, range(2))


def test_progress_is_told_in_the_caller_and_a_cancel_kills_the_children(tmp_path):
    flag = tmp_path / "alive"
    seen = []

    def work(i, report):
        for k in range(200):
            report(k / 200)
            if i:
                flag.write_text(str(k))
            threading.Event().wait(0.01)
        return i

    def progress(f):
        seen.append((threading.get_ident(), f))
        if len(seen) == 20:
            raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        processes.fork_map(work, range(2), progress)
    assert all(t == threading.get_ident() for t, _ in seen) and all(0 <= f <= 1 for _, f in seen)
    last = flag.read_text()
    threading.Event().wait(0.1)
    assert flag.read_text() == last  # the child no longer runs


def test_what_children_write_in_a_shared_array_the_caller_reads():
    out = processes.shared_array((4, 3))
    assert out.shape == (4, 3) and not out.any()

    def work(i, report):
        out[i] = i + 1
        return None
    processes.fork_map(work, range(4))
    assert np.array_equal(out[:, 0], [1, 2, 3, 4])


def test_the_environment_can_forbid_forking_and_a_bad_value_is_named(monkeypatch):
    code = "import core.field.processes as p; print(p.enabled())"
    env = {**os.environ, "HYPERTEXTURE_PROCESSES": "0"}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert r.stdout.strip() == "False"
    env["HYPERTEXTURE_PROCESSES"] = "maybe"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert "HYPERTEXTURE_PROCESSES must be 0" in r.stderr
    monkeypatch.setattr(processes, "_ALLOWED", [True])
    processes.use(False)
    assert not processes.enabled()
    processes.use(True)
    assert processes.enabled()
