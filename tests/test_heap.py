"""The process heap: freed temporaries stay mapped, so the next pass does not fault them in again."""
import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# Rounds of arrays of mixed sizes, all dropped at the end of each, as a pass makes and drops its
# temporaries; the minor page faults of the rounds after the first.
_ROUNDS = """
import resource
import numpy as np
import core
sizes = [1 << 17, 1 << 18, 1 << 19, 1 << 20]  # doubles: 1-8 MB
a = [np.ones(n) for n in sizes]
del a
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(20):
    a = [np.ones(n) for n in sizes]
    del a
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def _faults(policy):
    env = {**os.environ, "HYPERTEXTURE_HEAP": policy}
    r = subprocess.run([sys.executable, "-c", _ROUNDS], cwd=ROOT, env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return int(r.stdout)


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="the settings are glibc's")
def test_importing_core_keeps_freed_memory_for_the_next_pass():
    system, kept = _faults("system"), _faults("keep")
    if system < 100:
        pytest.skip(f"this glibc keeps these blocks by itself ({system} faults)")
    assert kept <= system / 20, (kept, system)


def test_a_bad_heap_policy_warns_and_leaves_malloc_alone(monkeypatch):
    from core import heap
    monkeypatch.setenv("HYPERTEXTURE_HEAP", "big")
    with pytest.warns(UserWarning, match="HYPERTEXTURE_HEAP must be 'keep' or 'system', got 'big'"):
        assert heap.keep_freed_memory() is False
    monkeypatch.setenv("HYPERTEXTURE_HEAP", "system")
    assert heap.keep_freed_memory() is False
