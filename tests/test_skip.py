"""Empty-space skipping's fine bound (core.render.skip.fine): a warp's offset bounded per cell,
cells that hold no density, and the same image with fewer samples."""
from types import SimpleNamespace

import numpy as np
import pytest

import core.render.skip as skip_module
from core.field.cache import FieldCache
from core.field.build import world_textures
from core.render.frame import medium
from core.scene import render
from core.texture import noise as noise_module
from core.texture.operations import OPS

SCENE = {"image": {"width": 64, "height": 64}, "field": {"resolution": 40}, "march": {"jitter": False}}


def test_the_noise_curvature_bound_is_the_derivation_s_and_holds(rng):
    """|d2n/dx_i^2| <= 4|u''| + 4u' <= NOISE_CURVATURE (noise.py), and sampled second
    differences of the shipped noise stay below it (they reach about 11.5)."""
    t = np.linspace(0, 1, 200_001)
    u1, u2 = 30 * t**2 * (1 - t)**2, 60 * t * (1 - t) * (1 - 2 * t)
    assert (4 * np.abs(u2) + 4 * u1).max() <= noise_module.NOISE_CURVATURE
    p = rng.uniform(-300, 300, (200_000, 3))
    e = 1e-3
    for axis in range(3):
        step = np.zeros(3)
        step[axis] = e
        d2 = (noise_module.noise(p + step) - 2 * noise_module.noise(p) + noise_module.noise(p - step)) / e**2
        assert np.abs(d2).max() <= noise_module.NOISE_CURVATURE
        assert np.abs(d2).max() > 5  # the bound is not vacuous: noise bends


class _Cells:
    """Cells of size ``widths`` (x, y, z) at random places, their corners as nodes."""

    def __init__(self, rng, widths, count=300):
        self.widths = np.asarray(widths, dtype=np.float64)
        self.lo = rng.uniform(-20, 20, (count, 3))
        corners = np.array([(a, b, c) for a in (0, 1) for b in (0, 1) for c in (0, 1)], dtype=np.float64)
        self.nodes = (self.lo[:, None, :] + corners * self.widths).reshape(-1, 3)
        ids = np.arange(len(self.nodes)).reshape(count, 8).T  # (8, cells)
        self.corners = skip_module._Corners(ids)

    def inside(self, rng, per=400):
        return self.lo[:, None, :] + rng.uniform(0, 1, (len(self.lo), per, 3)) * self.widths


@pytest.mark.parametrize("step", [
    {"kind": "turbulence", "axes": "z", "sign": -1.0, "octaves": 4, "flow": (0, 0, 1.3), "evolve": 1.5},
    {"kind": "turbulence", "axes": "x", "sign": 1.0, "octaves": 3.5},
    {"kind": "fractal", "axes": "xyz", "sign": 1.0, "octaves": 5, "evolve": 0.7},
    {"kind": "noise", "axes": "y", "sign": -0.6, "evolve": 2.0},
])
@pytest.mark.parametrize("width", [0.05, 0.3])
def test_a_warp_s_offset_over_a_cell_lies_within_its_cells_bounds(rng, step, width):
    """Every point of a cell is moved by an offset within the bounds found from the cell's
    corners: dense samples in each of 300 cells, cells of a tenth and of a third of a noise
    cycle (the coarse ones lean on the finer octaves' peaks)."""
    op = OPS["warp"]
    st = {**{k: p.default for k, p in op.params.items()}, "amplitude": 0.8, "frequency": 1.7, **step}
    ctx = SimpleNamespace(seed=3, index=0, time=0.4)
    cells = _Cells(rng, [width, 0.8 * width, 1.2 * width])
    lo, hi = op.cells(st, cells.nodes, cells.corners, cells.widths, ctx)
    p = cells.inside(rng)
    off = (op.evaluate(st, p.reshape(-1, 3), ctx) - p.reshape(-1, 3)).reshape(p.shape)
    assert np.all(off >= lo[:, None, :]) and np.all(off <= hi[:, None, :])
    box_lo, box_hi = op.box(st)
    assert np.all(lo >= box_lo - 1e-9) and np.all(hi <= box_hi + 1e-9)  # never wider than the box
    if width == 0.05:  # and much tighter where it can be
        assert np.mean(hi - lo) < 0.6 * np.mean(box_hi - box_lo)


def _medium(scene):
    md = medium(scene, cache=FieldCache())
    return md, world_textures(md.s, md.field.unit)


@pytest.mark.parametrize("texture", [
    {"preset": "fire"},
    {"preset": "melting_fire"},
    {"preset": "fractal"},
    {"preset": "fire", "warp": {"amplitude": 1.5, "frequency": 6.0}},
])
def test_the_fine_bound_never_exceeds_the_distance_to_density(rng, texture):
    """At random points the fine bound is at most the distance to the nearest of many
    sampled points with D > 0, and where it reads above ``clear`` the density is 0: the two
    claims the march relies on. It is also tighter than the coarse bound over most cells."""
    md, texs = _medium({**SCENE, "texture": texture, "frame": 7})
    assert skip_module.refinable(texs) and md.fine_skip is not None
    lo, hi = md.field.grid.bounds()
    p = rng.uniform(lo, hi, (400_000, 3))
    D = md.sample(p)[0]
    dense = p[D > 0]
    assert len(dense) > 100
    fine = md.fine_skip(p)
    assert not np.any(D[fine > md.fine_skip.clear] > 0)
    from scipy.spatial import cKDTree
    q = rng.uniform(lo, hi, (100_000, 3))
    near, _ = cKDTree(dense).query(q)
    assert np.all(md.fine_skip(q) <= near)
    assert np.mean(md.fine_skip(q) > md.skip(q)) > 0.3


@pytest.mark.parametrize("texture, frame", [({"preset": "fire"}, 1), ({"preset": "fire"}, 40),
                                            ({"preset": "melting_fire"}, 1), ({"preset": "fractal"}, 1),
                                            ({"preset": "noise"}, 1), ({"preset": "melt"}, 12)])
def test_the_fine_bound_gives_the_same_image_with_fewer_samples(monkeypatch, texture, frame):
    scene = {**SCENE, "texture": texture, "frame": frame}
    monkeypatch.setattr(skip_module, "FINE_FROM", 0.0)  # always the fine bound
    a, ia = render(scene)
    monkeypatch.setattr(skip_module, "FINE_FROM", np.inf)  # never
    b, ib = render(scene)
    c, _ = render({**scene, "march": {**scene["march"], "skip": False}})
    assert np.array_equal(a, b) and np.array_equal(a, c)
    assert ia["samples"] < ib["samples"]


def test_a_layered_scene_is_bounded_by_every_layer(monkeypatch):
    scene = {**SCENE, "texture": {"preset": "melt"},
             "layers": [{"texture": {"preset": "fire"}, "clip": {"type": "plane", "normal": [0, 0, 1], "offset": 0.0}}]}
    monkeypatch.setattr(skip_module, "FINE_FROM", 0.0)
    a, ia = render(scene)
    b, ib = render({**scene, "march": {**scene["march"], "skip": False}})
    assert np.array_equal(a, b) and ia["samples"] < ib["samples"]


def test_textures_whose_density_can_fill_zero_keep_the_coarse_bound():
    md, texs = _medium({**SCENE, "texture": {"preset": "fur"}})
    assert not skip_module.refinable(texs) and md.fine_skip is None
    md, texs = _medium({**SCENE, "texture": {"preset": "camouflage"}})  # no warp: nothing to gain
    assert md.fine_skip is None


def test_the_fine_bound_is_asked_for_only_where_it_pays():
    md, _ = _medium({**SCENE, "texture": {"preset": "fire"}})
    cells = md.field.grid.values.size
    assert skip_module.bound_for(md, cells // 20) is md.skip
    assert skip_module.bound_for(md, cells // 10) is md.fine_skip


def test_a_bake_evaluates_fewer_voxels_and_writes_the_same_grids(monkeypatch):
    from core.output.bake import bake
    scene = {"field": {"resolution": 32}, "texture": {"preset": "fire"}, "bake": {"voxel_size": 0.06}}
    calls = []
    import core.output.bake as bake_module
    real = bake_module._evaluate

    def counting(bk, k0, k1, *a, **k):
        out = real(bk, k0, k1, *a, **k)
        calls.append(int(np.count_nonzero(bk.md.skip.lattice(bk.grid.axes(k0, k1)) <= bk.md.skip.clear)))
        return out
    monkeypatch.setattr(bake_module, "_evaluate", counting)
    monkeypatch.setattr(skip_module, "FINE_FROM", 0.0)
    _, fine, _ = bake(scene)
    fine_calls, calls[:] = sum(calls), []
    monkeypatch.setattr(skip_module, "FINE_FROM", np.inf)
    _, coarse, _ = bake(scene)
    assert fine.keys() == coarse.keys() and all(np.array_equal(fine[k], coarse[k]) for k in fine)
    assert fine_calls < sum(calls)
