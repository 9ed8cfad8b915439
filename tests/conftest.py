import os
from pathlib import Path

import numpy as np
import pytest

DATASETS = Path(__file__).resolve().parents[1].parent / "shared" / "datasets"
if "HYPERTEXTURE_DATASETS" in os.environ:
    DATASETS = Path(os.environ["HYPERTEXTURE_DATASETS"])


def dataset(*parts):
    """Path to a file of ../shared/datasets, or skip the test when it is absent."""
    p = DATASETS.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"dataset not available: {p}")
    return p


def raw_ball(path, spacing, side, radius):
    """A volume source: a uint8 ball of ``radius`` world units at the centre of a cube of
    ``side``, sampled at the given (z, y, x) spacing and written raw to ``path``."""
    h = np.asarray(spacing, dtype=np.float64)
    n = np.ceil(side / h).astype(int)
    z, y, x = np.indices(n) * h[:, None, None, None]
    c = side / 2
    ball = np.sqrt((x - c) ** 2 + (y - c) ** 2 + (z - c) ** 2) <= radius
    ball.astype(np.uint8).tofile(path)
    return {"type": "volume", "path": str(path), "threshold": 0.5,
            "raw": {"shape": n.tolist(), "dtype": "uint8", "spacing": h.tolist()}}


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
