"""Built-in analytic test objects, sampled on grids (no files needed)."""
from __future__ import annotations

import numpy as np

from .grid import Grid


def metaballs(n=96):
    """A soft union of five balls on an n^3 grid over [-1, 1]^3: a small, lumpy CT stand-in.

    Values are a density in [0, 1]; threshold 0.5 gives a closed, non-convex object.
    """
    h = 2.0 / n
    c = -1 + h / 2 + h * np.arange(n)
    z, y, x = np.meshgrid(c, c, c, indexing="ij", sparse=True)
    centres = [(0.0, 0.0, 0.0, 0.6), (0.4, 0.35, -0.1, 0.42), (-0.45, 0.3, 0.2, 0.4),
               (0.1, -0.5, 0.3, 0.36), (-0.25, -0.3, -0.5, 0.33)]
    field = np.zeros((n, n, n))
    for cx, cy, cz, r in centres:
        field += np.exp(-((x - cx) ** 2 + (y - cy) ** 2 + (z - cz) ** 2) / (r * r))
    values = (field / (1 + field)).astype(np.float32)
    return Grid(values, spacing=(h, h, h), origin=(c[0], c[0], c[0]))


def ball(n, radius, centre=None):
    """Boolean ball of ``radius`` voxels in an n^3 array (centre defaults to the middle)."""
    ctr = (n - 1) / 2 if centre is None else centre
    z, y, x = np.ogrid[:n, :n, :n]
    cz, cy, cx = np.broadcast_to(ctr, 3)
    return (x - cx) ** 2 + (y - cy) ** 2 + (z - cz) ** 2 <= radius * radius
