"""The all-pairs oracle of the distance transforms (small volumes and tests)."""
from __future__ import annotations

import numpy as np

def brute_squared(sites, spacing, max_pairs=2e9):
    """All-pairs reference: squared distance from each voxel to every site, minimised.

    For small volumes and tests only; refuses work above ``max_pairs`` voxel-site pairs.
    """
    sp = np.asarray(spacing, dtype=np.float64)
    pts = np.argwhere(sites).astype(np.float64) * sp
    n_vox = sites.size
    if pts.shape[0] == 0:
        return np.full(sites.shape, np.inf)
    pairs = float(n_vox) * pts.shape[0]
    if pairs > max_pairs:
        raise ValueError(
            f"method='brute' would compare {n_vox} voxels with {pts.shape[0]} surface voxels "
            f"({pairs:.3g} pairs, limit {max_pairs:.3g}); use method='exact' for volumes this large")
    grid = np.indices(sites.shape).reshape(3, -1).T.astype(np.float64) * sp
    out = np.empty(n_vox)
    step = max(1, int(4_000_000 // pts.shape[0]))
    for i in range(0, n_vox, step):
        q = grid[i:i + step]
        d = q[:, None, :] - pts[None, :, :]
        out[i:i + step] = np.einsum("ijk,ijk->ij", d, d).min(axis=1)
    return out.reshape(sites.shape)
