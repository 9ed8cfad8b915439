"""Caching what a render builds: loaded sources, distance fields, clip fields.

Keys hold what a value depends on and nothing else (``fingerprint``: files by path, size and
modification time; arrays by a hash of their bytes), so texture edits and animation frames
reuse what was built, and a changed file or moved mesh is built anew.
"""
from __future__ import annotations

import hashlib
import json
import os
from collections import OrderedDict

import numpy as np


class FieldCache:
    """Loaded sources, distance fields and clip fields, keyed by what they depend on.

    A key holds the source (file path with its size and modification time, or a hash of
    inline arrays), the voxel size and the band; nothing else changes a field, so texture
    edits and animation frames reuse it. Keeps the ``capacity`` most recent entries.
    """

    def __init__(self, capacity=8):
        self.capacity = capacity
        self._items = OrderedDict()
        self._small = OrderedDict()
        self._extras = {}
        self.hits = self.misses = 0

    def memo(self, key, make):
        """Small derived values (an animation's reach): kept apart, so they never evict a field."""
        if key not in self._small:
            self._small[key] = make()
            while len(self._small) > 64:
                self._small.popitem(last=False)
        return self._small[key]

    def reserve(self, entries):
        """Hold at least ``entries`` (a scene of several objects keeps each one's field)."""
        self.capacity = max(self.capacity, int(entries))

    def get(self, key, make):
        if key in self._items:
            self._items.move_to_end(key)
            self.hits += 1
            return self._items[key]
        self.misses += 1
        value = make()
        self._items[key] = value
        while len(self._items) > self.capacity:
            self._extras.pop(self._items.popitem(last=False)[0], None)
        return value

    def extras(self, key):
        """A dict that lives as long as entry ``key`` does (what is derived from a field and
        worth keeping between renders: its skip bounds, ``core.field.build.Field.memo``)."""
        if key not in self._items:
            raise KeyError(f"no cache entry {key!r}")
        return self._extras.setdefault(key, {})


def fingerprint(obj):
    """A stable key for a source or clip dict: files by path, size and mtime; arrays by hash."""
    def enc(v):
        if isinstance(v, dict):
            return {k: enc(x) for k, x in sorted(v.items())}
        if isinstance(v, (list, tuple)) and len(v) > 16:
            v = np.asarray(v)
        if isinstance(v, np.ndarray):
            a = np.ascontiguousarray(v)
            return f"array{a.shape}{a.dtype}:{hashlib.sha1(a.view(np.uint8)).hexdigest()}"
        if isinstance(v, (list, tuple)):
            return [enc(x) for x in v]
        return v
    out = enc(obj)
    if isinstance(obj, dict) and obj.get("path"):
        try:
            st = os.stat(obj["path"])
            out["_file"] = [st.st_size, st.st_mtime_ns]
        except OSError:
            pass
    return json.dumps(out, sort_keys=True, default=str)
