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


def test_a_bound_read_at_points_is_its_grid_s_at_their_cell(rng):
    """``SkipBound`` reads its padded table: the grid's value at each point's cell wherever
    ``Grid.corner`` says, never more on the far faces and a cell beyond them; NaN reads as
    off the grid; ``along`` is the same read at
    o + t d without forming the points."""
    from core.field.grid import Grid
    g = Grid(rng.uniform(-2, 2, (9, 7, 8)).astype(np.float32), (0.5, 0.7, 0.6), (1.0, -2.0, 0.5))
    lo, hi = g.bounds()
    p = rng.uniform(lo - 1.0, hi + 1.0, (50_000, 3))
    p[:8] = [lo, hi, [hi[0], lo[1], lo[2]], [lo[0], hi[1], hi[2]], [np.nan, 0, 0], lo - 5, hi + 5, (lo + hi) / 2]
    for outside in (0.0, -3.25):
        bound = skip_module.SkipBound(lambda: (g, None), 1.0, outside=outside)
        got, want = bound(p), g.corner(p, outside=outside)
        idx = g.world_to_index(p)
        face = np.any((idx >= np.array(g.shape) - 1) & (idx < np.array(g.shape)), axis=1)
        assert np.array_equal(got[~face], want[~face])
        assert np.all(got[face] <= want[face])
        assert got[4] == outside and face.sum() > 100
        o, d = np.array([[0.3, -0.2, 0.1]]), rng.normal(size=(len(p), 3))
        t = rng.uniform(0, 6, len(p))
        np.testing.assert_array_equal(bound.along(o, d, t), bound(o + t[:, None] * d))


def test_refined_nodes_are_the_trilinear_blend_rounded_down(rng):
    from core.field.grid import Grid
    V = rng.uniform(-3, 3, (5, 6, 4)).astype(np.float32)
    for K in (2, 3):
        R = skip_module._refined(V, K)
        assert R.shape == tuple(K * (np.array(V.shape) - 1) + 1)
        idx = np.argwhere(np.ones(R.shape, dtype=bool)) / K
        g = Grid(V)
        exact = g.sample(g.index_to_world(idx)).reshape(R.shape)
        assert np.all(R <= exact + 1e-12 * (1 + np.abs(exact)))  # float64 rounding apart: below
        assert np.abs(R - exact).max() < 1e-5
        np.testing.assert_array_equal(R[::K, ::K, ::K], V)


@pytest.mark.parametrize("texture, frame", [({"preset": "fire"}, 7), ({"preset": "melting_fire"}, 3),
                                            ({"preset": "fire", "warp": {"amplitude": 1.5, "frequency": 6.0}}, 1)])
def test_sub_cells_pass_points_only_where_there_is_no_density(rng, texture, frame):
    """Cells that may hold density are looked at again in SUBCELLS**3 parts: dense points in
    those cells that the bound reads as passed (0, above ``clear``) all have D = 0, a good
    share of them are passed, and points with density remain."""
    md, _ = _medium({**SCENE, "texture": texture, "frame": frame})
    bound = md.fine_skip
    bound.grid()
    sub = bound._subcells
    assert sub is not None and sub.K == skip_module.SUBCELLS
    g = md.field.grid
    cells = sub.cells[rng.choice(len(sub.cells), min(len(sub.cells), 3000), replace=False)]
    idx = (cells[:, None, :] + rng.uniform(0, 1, (len(cells), 60, 3))).reshape(-1, 3)
    p = g.index_to_world(idx)
    assert np.all(bound.grid().corner(p, outside=0.0) <= bound.clear)  # the cells themselves are marked
    read = bound(p)
    passed = read > bound.clear
    D = md.sample(p)[0]
    assert not np.any(D[passed] > 0)
    assert passed.mean() > 0.2 and np.any(D > 0)


def test_what_renders_derive_from_a_field_lives_with_its_cache_entry(monkeypatch):
    """A field's memo is kept with its grid's cache entry: the same frame rendered again
    builds no bound, a new frame builds only the fine bound (what moves), texture edits
    keep at most COARSE_KEPT coarse grids, and an evicted field takes its memo with it."""
    calls = {"fine": 0, "swept": 0}
    real_fine, real_swept = skip_module.fine_grid, skip_module.swept_minimum

    def fine(*a, **k):
        calls["fine"] += 1
        return real_fine(*a, **k)

    def swept(*a, **k):
        calls["swept"] += 1
        return real_swept(*a, **k)
    monkeypatch.setattr(skip_module, "fine_grid", fine)
    monkeypatch.setattr(skip_module, "swept_minimum", swept)
    monkeypatch.setattr(skip_module, "FINE_FROM", 0.0)
    cache = FieldCache(capacity=2)  # the source and its field
    scene = {**SCENE, "texture": {"preset": "fire"}}
    render(scene, frame=2, cache=cache)
    render(scene, frame=2, cache=cache)
    assert calls == {"fine": 1, "swept": 1}
    render(scene, frame=3, cache=cache)
    assert calls == {"fine": 2, "swept": 1}
    for amp in (0.2, 0.3, 0.4, 0.5, 0.6, 0.7):
        render({**scene, "texture": {"preset": "fire", "warp": {"amplitude": amp}}}, frame=2, cache=cache)
    memo = medium(scene, frame=2, cache=cache).field.memo
    assert len(memo["coarse kept"]) <= skip_module.COARSE_KEPT and len(memo["fine kept"]) <= skip_module.FINE_KEPT
    assert sum(isinstance(k, tuple) and k[0] == "fine" for k in memo) <= skip_module.FINE_KEPT
    render({**scene, "field": {"resolution": 36}}, frame=2, cache=cache)  # another field evicts this one
    assert not any(extra is memo for extra in cache._extras.values()) and len(cache._extras) == 1
    with pytest.raises(KeyError):
        cache.extras(("field", "nothing"))
