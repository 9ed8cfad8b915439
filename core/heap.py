"""The process heap: freed temporaries kept mapped for the next pass, not given back and faulted in again.

glibc's malloc hands memory back to the system whenever the free top of a heap exceeds its trim
threshold, and serves blocks above its mmap threshold with fresh mappings; both start near 128 KiB
and move with what was last freed. Our passes make and drop NumPy temporaries of 0.1-30 MB at a
high rate (a mesh field's per-patch jobs, a frame's compositing), so with the defaults the next
array of a size faults its pages in again, each zeroed by the kernel, and on two threads the faults
also queue on the process's one memory map. Measured on the open scan's mesh field (77k faces, 128
voxels along the diagonal, two threads): 0.41-0.45 s with the defaults, 0.33-0.36 s kept; a 1080p
fire frame of the pawn from the command line 2.7-3.1 s against 2.4-2.5 s; the volume transforms
and the march alone unchanged. Peak resident memory rose by 15 MB at most on those runs.

Kept means: blocks up to ``MMAP_THRESHOLD`` come from the heap, a heap keeps up to ``TRIM_THRESHOLD``
free at its top, and grows ``TOP_PAD`` at a time. Memory so kept is reused by the process (the
next pass) but not returned to the system while the process runs.

Only glibc has these settings (Linux); elsewhere, and with ``HYPERTEXTURE_HEAP=system``, malloc is
left as it is. In a process whose malloc is another allocator (jemalloc, as a Blender build may
link) glibc's settings reach nothing, and this is a no-op.
"""
from __future__ import annotations

import ctypes
import os
import platform
import warnings

MMAP_THRESHOLD = 32 << 20  # glibc's own ceiling for its moving threshold
TRIM_THRESHOLD = 256 << 20
TOP_PAD = 64 << 20
_M_TRIM_THRESHOLD, _M_TOP_PAD, _M_MMAP_THRESHOLD = -1, -2, -3  # glibc's <malloc.h>


def keep_freed_memory():
    """Apply the module's settings to glibc's malloc, unless ``HYPERTEXTURE_HEAP`` is ``system``
    (``keep``, the default, applies them; any other value warns and leaves malloc alone: this
    runs on importing core, where an error would stop the add-on or the command line before
    either could report it). Returns whether they were applied (False off glibc)."""
    text = os.environ.get("HYPERTEXTURE_HEAP", "keep")
    if text not in ("keep", "system"):
        warnings.warn(f"HYPERTEXTURE_HEAP must be 'keep' or 'system', got {text!r}: malloc left as it is",
                      stacklevel=2)
        return False
    if text == "system" or platform.libc_ver()[0] != "glibc":
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    done = [mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD), mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD),
            mallopt(_M_TOP_PAD, TOP_PAD)]
    return all(d == 1 for d in done)
