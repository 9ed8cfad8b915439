"""Noise and density modulation functions: reference values and numerically delicate ends."""
import numpy as np
import pytest

from core.texture.dmf import bias, gain, schlick_bias, schlick_gain
from core.texture.noise import NOISE_PEAK, bozo, fractal, noise, turbulence


def test_permutations_are_permutations():
    from core.texture.noise import permutation
    for seed in (0, 1, 12345):
        p = permutation(seed)
        assert p.shape == (512,) and sorted(p[:256].tolist()) == list(range(256))
        assert np.array_equal(p[:256], p[256:])


def test_reference_value_lattice_and_period(rng):
    assert noise(np.array([3.14, 42.0, 7.0])) == pytest.approx(0.13691995878400012, abs=1e-15)
    lattice = rng.integers(-1000, 1000, (500, 3)).astype(float)
    assert np.all(noise(lattice) == 0)
    p = rng.random((2000, 3)) * 50 - 25
    for axis in range(3):
        shift = np.zeros(3)
        shift[axis] = 256
        np.testing.assert_allclose(noise(p + shift), noise(p), atol=1e-12)


def test_continuity_across_zero_and_beyond_2_31():
    for x0 in (-0.5, 0.0, 2.0 ** 31 + 5.5, -(2.0 ** 31) - 0.25):
        xs = x0 + np.linspace(-1e-6, 1e-6, 101)
        pts = np.stack([xs, np.full_like(xs, 0.3), np.full_like(xs, 0.7)], axis=1)
        n = noise(pts)
        assert np.all(np.isfinite(n)) and np.abs(np.diff(n)).max() < 1e-4


def test_float32_path_is_close_at_large_offsets(rng):
    p = rng.random((20000, 3)) * 10 + 1e6
    assert np.abs(noise(p, dtype=np.float32) - noise(p)).max() < 1e-4


def test_range_slightly_exceeds_one_but_is_bounded(rng):
    n = noise(rng.random((1_000_000, 3)) * 256)
    # The declared peak (displacement bounds rest on it) holds, and is not loose.
    assert 0.95 < np.abs(n).max() <= NOISE_PEAK < 1.1


def test_seeds_are_deterministic_and_different(rng):
    p = rng.random((100, 3)) * 20
    assert np.array_equal(noise(p, seed=7), noise(p, seed=7))
    assert not np.allclose(noise(p, seed=7), noise(p, seed=8))


def test_turbulence_and_fractal(rng):
    p = rng.random((1000, 3)) * 8
    t1 = turbulence(p, 1)
    np.testing.assert_allclose(t1, np.abs(noise(p)))
    t4 = turbulence(p, 4)
    assert np.all(t4 >= t1 - 1e-12) and np.all(t4 <= NOISE_PEAK * (2 - 2 ** -3))
    # A fractional octave count blends the next octave in continuously.
    a, b, c = turbulence(p, 3), turbulence(p, 3.5), turbulence(p, 4)
    np.testing.assert_allclose(b, (a + c) / 2, atol=1e-12)
    assert np.abs(fractal(p, 4)).max() < 2.1
    with pytest.raises(ValueError, match="octaves"):
        turbulence(p, 0)


def test_bozo_bands(rng):
    p = rng.random((1000, 3)) * 8
    b = bozo(p, bands=(-0.2, 0.0, 0.2))
    assert set(np.unique(b)) <= {0, 1, 2, 3} and len(np.unique(b)) == 4


def test_bias_ends_and_midpoint():
    t = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    for b in (1e-300, 0.1, 0.5, 0.9, 1.0):
        out = bias(b, t)
        assert np.all(np.isfinite(out))
        assert out[0] == 0 and out[-1] == 1  # b = 1 included: no 0 ** 0 = 1
        assert out[2] == pytest.approx(b, rel=1e-12, abs=1e-300)
    np.testing.assert_allclose(bias(0.5, t), t)
    assert np.all(bias(0.0, t) == [0, 0, 0, 0, 1])
    assert np.all(np.isfinite(bias(0.3, [-1.0, 2.0, np.inf])))


def test_gain_is_monotone_symmetric_and_continuous():
    t = np.array([0.1, 0.25, 0.5, 0.75, 0.9])
    for g in (0.0, 0.2, 0.5, 0.8, 1.0):
        out = gain(g, t)
        assert np.all(np.isfinite(out)) and np.all(np.diff(out) >= 0)
        assert out[1] == pytest.approx((1 - g) / 2) and out[3] == pytest.approx((1 + g) / 2)
        assert out[2] == pytest.approx(0.5)
        np.testing.assert_allclose(gain(g, 1 - t), 1 - out, atol=1e-12)
        left, right = gain(g, 0.5 - 1e-9), gain(g, 0.5 + 1e-9)
        assert abs(right - left) < 1e-6 or g in (0.0, 1.0)
    # t = 0.1 tells apart gain from a version with bias's arguments swapped.
    assert gain(0.8, 0.1) == pytest.approx(bias(0.2, 0.2) / 2)


def test_schlick_forms_and_their_convention():
    for a in (0.0, 1e-12, 0.3, 0.5, 1.0):
        for f in (schlick_bias, schlick_gain):
            out = f(a, np.array([0.0, 0.25, 0.5, 1.0]))
            assert np.all(np.isfinite(out)) and out[0] == 0 and out[-1] == pytest.approx(1)
    assert schlick_bias(0.3, 0.5) == pytest.approx(0.3)
    assert schlick_gain(0.3, 0.25) == pytest.approx(0.15)  # a/2: the reverse of Perlin's (1-g)/2
    assert gain(0.7, 0.25) == pytest.approx(0.15)


@pytest.mark.parametrize("f", [bias, gain, schlick_bias, schlick_gain])
def test_out_of_range_parameters_are_refused(f):
    with pytest.raises(ValueError, match="must lie in"):
        f(1.5, 0.3)
    with pytest.raises(ValueError, match="must lie in"):
        f(float("nan"), 0.3)


def test_soft_object_and_sphere():
    from core.texture.soft import soft_object, soft_sphere
    d = np.array([-1.0, 0.0, 0.25, 0.5, 0.75, 1.0, 2.0, np.nan])
    np.testing.assert_allclose(soft_object(d, 0.0, 1.0), [1, 1, 0.75, 0.5, 0.25, 0, 0, 0])
    np.testing.assert_allclose(soft_object(d, -1.0, 1.0)[:3], [1, 0.5, 0.375])
    p = np.array([[0, 0, 0], [0.6, 0, 0], [0, 0.8, 0], [1, 0, 0], [0, 0, 2]], dtype=float)
    np.testing.assert_allclose(soft_sphere(p, 0.6, 1.0), [1, 1, (1 - 0.64) / (1 - 0.36), 0, 0])
    with pytest.raises(ValueError, match="r_inner must be smaller"):
        soft_object(d, 1.0, 1.0)
    with pytest.raises(ValueError, match="r_inner must be smaller"):
        soft_sphere(p, 2.0, 1.0)


def test_sine_control_and_phase():
    from core.texture.chain import validate_texture
    from core.texture.sampler import make_sampler
    tex = validate_texture({"chain": [{"op": "sine", "axis": "x", "frequency": 1.0, "depth": 1.0, "phase": 0.25}],
                            "colour": {"model": "ramp", "stops": [[0, 0, 0, 0], [1, 1, 1, 1]]}})
    sample = make_sampler(tex, lambda p: np.full(len(p), -1.0), lambda p: np.zeros_like(p), 0.0, 1.0)
    x = np.array([[0.0, 0, 0], [0.5, 0, 0], [0.25, 0, 0]])
    D, _ = sample(x)
    np.testing.assert_allclose(D, [1.0, 0.0, 0.5], atol=1e-12)  # a cosine band: 1 at 0, 0 at 1/2


@pytest.mark.parametrize("octaves", [3, 4.5, 6])
@pytest.mark.parametrize("absolute", [True, False])
def test_octave_sums_taken_in_parts_are_the_whole_bit_for_bit(rng, octaves, absolute):
    from core.texture.noise import octave_peak, octave_sum
    p = rng.uniform(-40, 40, (2000, 3))
    whole = octave_sum(p, octaves, 3, np.float32, absolute)
    first = octave_sum(p, octaves, 3, np.float32, absolute, stop=2)
    rest = octave_sum(p, octaves, 3, np.float32, absolute, start=2)
    assert np.array_equal(octave_sum(p, octaves, 3, np.float32, absolute, start=2, total=first.copy()), whole)
    assert np.abs(rest).max() <= octave_peak(octaves, 2)  # the bound a split warp uses
    assert octave_peak(octaves) == pytest.approx(NOISE_PEAK * sum(min(1.0, octaves - i) / 2 ** i
                                                                  for i in range(int(np.ceil(octaves)))))


@pytest.mark.parametrize("kind,axes", [("turbulence", "z"), ("fractal", "xyz"), ("turbulence", "xyz")])
def test_a_split_warp_finishes_as_the_whole_warp_inside_its_box(rng, kind, axes):
    from types import SimpleNamespace
    from core.texture.operations import OPS
    st = {"op": "warp", "kind": kind, "amplitude": 0.8, "frequency": 1.7, "octaves": 5, "axes": axes, "sign": -1.0,
          "flow": [0.1, 0.0, 0.5], "evolve": 1.0}
    ctx = SimpleNamespace(seed=2, index=1, time=0.7)  # flowing and evolving: the parts still make the whole
    p = rng.uniform(-5, 5, (3000, 3))
    whole = OPS["warp"].evaluate(st, p, ctx)
    q, lo, hi, finish = OPS["warp"].split(st, p, ctx, 2)
    rows = np.flatnonzero(rng.random(len(p)) < 0.4)
    assert np.array_equal(finish(rows), whole[rows])
    off = whole - q
    assert np.all(off >= lo - 1e-12) and np.all(off <= hi + 1e-12)
    assert np.all(hi - lo < np.array(OPS["warp"].box(st)[1]) - OPS["warp"].box(st)[0] + 1e-12)  # tighter than the whole
    assert OPS["warp"].split({**st, "octaves": 2}, p, ctx, 2) is None  # nothing left to split off


def _sphere_sampler(preset_chain, lipschitz, scale=1.0):
    """A texture on a sphere of radius 2 whose distance is ``scale`` times the true one."""
    from core.texture.chain import validate_texture
    from core.texture.sampler import make_sampler
    tex = validate_texture({"chain": preset_chain, "colour": {"model": "ramp", "emission": 1.0,
                                                              "stops": [[0, 0, 0, 0], [1, 1, 0.5, 0]]}})
    dist = lambda p: scale * (np.linalg.norm(p, axis=1) - 2.0)  # noqa: E731
    grad = lambda p: p / np.linalg.norm(p, axis=1, keepdims=True)  # noqa: E731
    return make_sampler(tex, dist, grad, 0.0, 0.3, lipschitz=lipschitz)


FIRE_CHAIN = [{"op": "warp", "kind": "turbulence", "amplitude": 1.5, "frequency": 1.3, "octaves": 4, "axes": "z",
               "sign": -1.0}, {"op": "bias", "b": 0.35}]


def test_dropping_points_the_rest_of_a_warp_cannot_reach_changes_no_density(rng, monkeypatch):
    from core.texture import sampler as texture
    p = rng.uniform(-3, 3, (40000, 3)) + [0, 0, 2]  # much of it above the sphere, in the fire's reach
    calls = []
    real = texture.soft_object
    monkeypatch.setattr(texture, "soft_object", lambda d, ri, ro: (calls.append(np.isinf(d).mean()), real(d, ri, ro))[1])
    for scale in (1.0, 3.0):  # a distance changing 3x as fast needs its own bound
        D0, c0 = _sphere_sampler(FIRE_CHAIN, None, scale)(p)
        assert calls.pop() == 0  # without a bound nothing is dropped
        D1, c1 = _sphere_sampler(FIRE_CHAIN, np.full(3, scale), scale)(p)
        assert np.array_equal(D0, D1) and np.array_equal(c0, c1)
        assert calls.pop() > 0.2  # and with one, many points are
    # A bound that understates the field's slope drops points that the warp does reach.
    D2, _ = _sphere_sampler(FIRE_CHAIN, np.full(3, 1.0), 3.0)(p)
    D3, _ = _sphere_sampler(FIRE_CHAIN, None, 3.0)(p)
    assert not np.array_equal(D2, D3)


def test_chains_whose_density_steps_can_fill_zero_are_not_split(rng, monkeypatch):
    """Fur fills D = 0 with filaments, whose samples would then see the unfinished warp."""
    from core.texture import sampler as texture
    seen = []
    real = texture.soft_object
    monkeypatch.setattr(texture, "soft_object", lambda d, ri, ro: (seen.append(np.isinf(d).any()), real(d, ri, ro))[1])
    p = rng.uniform(-3, 3, (5000, 3)) + [0, 0, 2]
    _sphere_sampler(FIRE_CHAIN, np.ones(3))(p)
    _sphere_sampler(FIRE_CHAIN[:1] + [{"op": "fur", "spacing": 0.3, "length": 0.5, "radius": 0.05}], np.ones(3))(p)
    assert seen == [True, False]


def test_fur_is_zero_between_its_filaments_and_the_cut_changes_nothing_visible(rng, monkeypatch):
    """The filaments' Gaussian is cut at FUR_CUT radii (below e**-16 of its peak): most of the
    fur's shell then has no density at all, and the density elsewhere is the uncut one's."""
    from core.texture import operations
    chain = [{"op": "fur", "spacing": 0.3, "length": 0.5, "radius": 0.01}]
    r = 2.0 + rng.uniform(0.32, 0.45, 20000)  # within the filaments' reach, above the soft shell (0.3)
    v = rng.normal(size=(20000, 3))
    p = v / np.linalg.norm(v, axis=1, keepdims=True) * r[:, None]
    cut, _ = _sphere_sampler(chain, None)(p)
    bound = np.exp(-operations.FUR_CUT ** 2)
    monkeypatch.setattr(operations, "FUR_CUT", np.inf)
    whole, _ = _sphere_sampler(chain, None)(p)
    assert (cut == 0).mean() > 0.8 and (whole > 0).mean() > 0.99
    assert np.abs(cut - whole).max() <= bound


def _fur_as_built(st, p, grad, dist, seed):
    """Fur's density by construction, corner by corner: each root projected onto the
    tangent plane at the point's foot, the filament's axis raised along the normal and
    wound round it, the Gaussian of the distance to that axis point."""
    from core.texture.noise import hash01
    from core.texture.operations import FUR_CUT
    lam, L, rho, curl = st["spacing"], st["length"], st["radius"], st["curl"]
    n = grad / np.maximum(np.linalg.norm(grad, axis=1, keepdims=True), 1e-12)
    h = np.clip(np.nan_to_num(dist, nan=L), 0.0, None)
    foot = p - h[:, None] * n
    t1 = np.cross(n, np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]]))
    t1 /= np.maximum(np.linalg.norm(t1, axis=1, keepdims=True), 1e-12)
    t2 = np.cross(n, t1)
    ang = 2 * np.pi * curl * h
    wind = (0.5 * lam * np.minimum(h / L, 1.0))[:, None] * (np.cos(ang)[:, None] * t1 + np.sin(ang)[:, None] * t2)
    base = np.floor(foot / lam - 0.5).astype(np.int64)
    best = np.full(len(p), np.inf)
    for corner in np.ndindex(2, 2, 2):
        cell = base + np.array(corner)
        root = (cell + hash01(cell, seed)) * lam
        root -= np.einsum("ij,ij->i", root - foot, n)[:, None] * n
        axis = root + h[:, None] * n + wind
        best = np.minimum(best, np.einsum("ij,ij->i", p - axis, p - axis))
    strand = np.where(best < (FUR_CUT * rho) ** 2, np.exp(-best / (rho * rho)), 0.0)
    return strand * np.clip(1.0 - h / L, 0.0, 1.0)


@pytest.mark.parametrize("centre, spacing, curl", [(0.0, 0.3, 0.0), (0.0, 0.3, 2.0), (1e3, 0.3, 1.0),
                                                   (0.0, 0.004, 1.0)])
def test_fur_is_the_distance_to_each_filament_axis_as_built(rng, centre, spacing, curl):
    """Fur's tangential-distance form, its hashed-cell table (and, with a spacing so small
    that the cells outnumber the points, its cell-by-cell path), far from the origin too."""
    from types import SimpleNamespace
    from core.texture.operations import OPS
    st = {"spacing": spacing, "length": 0.5, "radius": spacing / 20, "curl": curl}
    v = rng.normal(size=(20000, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    p = centre + v * (2.0 + rng.uniform(-0.1, 0.6, len(v)))[:, None]
    dist = np.linalg.norm(p - centre, axis=1) - 2.0
    grad = (p - centre) / np.linalg.norm(p - centre, axis=1, keepdims=True)
    grad[:10] = 0.0  # no normal: roots stay where they are
    ctx = SimpleNamespace(p=p, seed=5, distance=lambda q: dist, gradient=lambda q: grad)
    got = OPS["fur"].evaluate(st, np.zeros(len(p)), ctx)
    ref = _fur_as_built(st, p, grad, dist, 5)
    assert (ref > 1e-3).sum() > 100
    np.testing.assert_allclose(got, ref, rtol=1e-6, atol=1e-9)  # rounding: |v|^2 - (v . n)^2 against the projections
    empty = SimpleNamespace(p=p[:0], seed=5, distance=lambda q: dist[:0], gradient=lambda q: grad[:0])
    assert OPS["fur"].evaluate(st, np.zeros(0), empty).shape == (0,)
