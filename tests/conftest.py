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


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
