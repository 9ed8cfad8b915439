"""bake(): the volume for OpenVDB equals the sampler at voxel centres; what it skips is empty."""
import numpy as np
import pytest

from core.scene import bake, medium, validate

SMALL = {"field": {"resolution": 28}}
CASES = {
    "fire": {**SMALL, "texture": {"preset": "fire"}},
    "noise": {**SMALL, "texture": {"preset": "noise", "amplitude": 0.15}},
    "layers": {**SMALL, "texture": {"preset": "fire"},
               "layers": [{"texture": {"preset": "melt"}, "blend": 0.3,
                           "clip": {"type": "plane", "normal": [0, 0, 1], "offset": 0.0}}]},
}


def _voxel_centres(grid):
    return grid.index_to_world(np.indices(grid.shape).reshape(3, -1).T.astype(np.float64))


@pytest.mark.parametrize("name", sorted(CASES))
def test_bake_is_the_sampler_at_every_voxel_centre(name):
    scene = CASES[name]
    density, colour, info = bake(scene)
    # The reference: the medium bake asks for (unlit colours: ambient 1), sampled everywhere.
    light = {**(validate(scene).get("light") or {}), "ambient": 1.0, "normals": "field"}
    md = medium(scene, light=light)
    pts = _voxel_centres(md.field.grid)
    out = md.sample(pts)
    ext = out[2] if len(out) > 2 else md.sigma * out[0]
    np.testing.assert_allclose(density.values.ravel(), ext.astype(np.float32), rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(colour.reshape(-1, 3), out[1].astype(np.float32), rtol=1e-6, atol=1e-7)
    assert density.values.shape == md.field.grid.shape and np.array_equal(density.origin, md.field.grid.origin)
    assert 0 < info["evaluated"] < info["voxels"] and density.values.max() > 0


@pytest.mark.parametrize("name", sorted(CASES))
def test_voxels_bake_skips_are_empty_within_their_cell(name):
    """The skip bound claims D = 0 within its distance: the skipped voxels' own centres, and
    points anywhere in their cells, sampled directly, must all be empty."""
    scene = CASES[name]
    md = medium(scene)
    grid = md.field.grid
    pts = _voxel_centres(grid)
    skipped = md.skip(pts) > 0
    assert skipped.mean() > 0.3  # the test is about something
    rng = np.random.default_rng(0)
    sel = pts[skipped][rng.choice(int(skipped.sum()), 20000, replace=False)]
    for jitter in (0.0, 0.5):
        q = sel + rng.uniform(-jitter, jitter, sel.shape) * grid.spacing[::-1]
        D = md.sample(q)[0]
        assert np.all(D[md.skip(q) > 0] == 0)
    assert np.all(md.sample(sel)[0] == 0)
