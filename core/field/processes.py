"""Work split over forked processes: a march's tiles without the GIL between them.

A march is thousands of NumPy calls on arrays of tens of thousands of rays; two threads
running them take turns on the GIL at every call, and on a frame's later, smaller passes
gain little (1.0-1.5x on two cores, against 1.8-1.9x for the same halves in two
processes). A forked child inherits the medium as it is (field, sampler, bounds: nothing
is pickled but the result), works one item and sends back what it returns.

Forking is used only where it is safe and asked for (``enabled``): on Linux, unless
``HYPERTEXTURE_PROCESSES=0`` or ``use(False)`` (the add-on's interactive sessions: a
child of a running Blender, its GPU contexts and its own threads copied mid-flight, is
not a risk worth taking). Elsewhere the caller uses threads.
"""
from __future__ import annotations

import mmap
import os
import pickle
import select
import signal
import sys
import warnings

import numpy as np


def _from_environment():
    text = os.environ.get("HYPERTEXTURE_PROCESSES", "1")
    if text not in ("0", "1"):
        raise ValueError(f"HYPERTEXTURE_PROCESSES must be 0 (threads only) or 1 (fork where safe), got {text!r}")
    return text == "1"


_ALLOWED = [_from_environment()]


def use(allowed):
    """Allow (True, unless ``HYPERTEXTURE_PROCESSES=0``) or forbid (False) forked workers here."""
    _ALLOWED[0] = bool(allowed) and _from_environment()


def enabled():
    """Whether ``fork_map`` may fork here: Linux (fork is unsafe after macOS's frameworks
    start, and Windows has none), and allowed."""
    return _ALLOWED[0] and sys.platform.startswith("linux") and hasattr(os, "fork")


def shared_array(shape, dtype=np.float64):
    """A zeroed array in memory shared with children forked after it is made: what a child
    writes there, the caller reads without a copy (results too large to send back)."""
    dtype = np.dtype(dtype)
    size = int(np.prod(shape)) * dtype.itemsize
    return np.frombuffer(mmap.mmap(-1, max(size, 1)), dtype=dtype, count=int(np.prod(shape))).reshape(shape)


class _Report:
    """A child's (or the caller's) progress fraction, in memory shared by all of them."""

    def __init__(self, shared, i):
        self._shared, self._i = shared, i

    def __call__(self, fraction):
        self._shared[self._i] = fraction


def fork_map(fn, items, progress=None):
    """``[fn(item, report) for item in items]``: every item but the first in a forked child,
    the first in the caller, at once.

    ``report(fraction)`` is each item's progress; ``progress(mean fraction)``, if given, is
    called in the caller (from its own item's reports, and while it waits) and may raise:
    the children are then killed and the error goes on. An error in a child is raised
    here as it was raised there (or, if it cannot be pickled, as a RuntimeError naming it).
    A child's result comes back pickled (protocol 5) in an in-memory file (``memfd``); a
    pipe only tells that it has ended. Large arrays are better written by the children
    into a ``shared_array`` (here about 3 ms a megabyte is saved: pickling, the file, the
    read and unpickling are four copies).
    """
    items = list(items)
    fractions = shared_array(len(items))

    def tell():
        if progress is not None:
            progress(float(fractions.mean()))

    children = []  # (pid, read end of its pipe, its result file)
    try:
        for i in range(1, len(items)):
            children.append(_spawn(fn, items[i], _Report(fractions, i)))
        own = _Report(fractions, 0)

        def report(f):
            own(f)
            tell()
        first = fn(items[0], report)
        _wait(children, tell)
        got = [_result(pid, fd, data) for pid, fd, data in children]
        children = []
        for ok, value in got:
            if not ok:
                raise value
        return [first] + [value for _, value in got]
    finally:
        for pid, fd, data in children:  # after an error or a cancel here: nothing left running
            _kill(pid)
            os.close(fd)
            os.close(data)


def _spawn(fn, item, report):
    r, w = os.pipe()
    data = os.memfd_create("hypertexture-result", os.MFD_CLOEXEC)
    with warnings.catch_warnings():  # 3.12+ warns of forking with threads: the child touches none of theirs
        warnings.simplefilter("ignore", DeprecationWarning)
        pid = os.fork()
    if pid == 0:  # the child: work, write, leave without running the parent's exit handlers
        code = 0
        try:
            os.close(r)
            try:
                blob = pickle.dumps((True, fn(item, report)), protocol=5)
            except BaseException as e:  # noqa: BLE001 - every error goes back to the parent
                code = 1
                try:
                    blob = pickle.dumps((False, e), protocol=5)
                except Exception:  # noqa: BLE001
                    blob = pickle.dumps((False, RuntimeError(f"{type(e).__name__}: {e}")), protocol=5)
            view = memoryview(blob)
            while view:
                view = view[os.write(data, view):]
        except BaseException:  # noqa: BLE001
            code = 2
        finally:
            os._exit(code)  # closes w: the parent sees the pipe end
    os.close(w)
    return pid, r, data


def _wait(children, tell):
    """Until every child's pipe has ended (it has exited), telling progress meanwhile."""
    open_ = {fd for _, fd, _ in children}
    while open_:
        ready, _, _ = select.select(list(open_), [], [], 0.05)
        for fd in ready:
            if not os.read(fd, 4096):
                open_.discard(fd)
        tell()


def _result(pid, fd, data):
    """A finished child's (ok, result or error); it is reaped and its files closed."""
    os.close(fd)
    _reap(pid)
    try:
        size = os.fstat(data).st_size
        blob = os.pread(data, size, 0) if size else b""
    finally:
        os.close(data)
    if not blob:
        return False, RuntimeError("a forked worker ended without a result (killed, or out of memory)")
    return pickle.loads(blob)


def _reap(pid):
    try:
        os.waitpid(pid, 0)
    except ChildProcessError:  # already reaped (SIGCHLD ignored by the host)
        pass


def _kill(pid):
    try:
        os.kill(pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    _reap(pid)
