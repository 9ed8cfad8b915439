"""The paper's transforms: bit-for-bit against plain raster scans, accuracy, invariants."""
import numpy as np
import pytest
import reference as ref
from conftest import dataset
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from core.field.distance import distance_field, segment, surface_voxels, unsigned_distance
from core.field.distance.exact import edt_squared
from core.field.distance.vector import vector_sites
from core.field.io import read_nrrd
from core.field.shapes import ball

SPACINGS = [(1, 1, 1), (2.0, 1.0, 1.0), (0.7, 1.3, 1.0), (1, 1, 10)]


def random_surfaces(rng, count, max_side=8):
    for _ in range(count):
        shape = tuple(rng.integers(1, max_side + 1, 3))
        mask = rng.random(shape) < rng.uniform(0.05, 0.6)
        yield surface_voxels(mask)


@pytest.mark.parametrize("method", ["vcvdt", "vcvdt8", "evdt"])
@pytest.mark.parametrize("spacing", SPACINGS)
def test_vector_transforms_equal_the_sequential_scan_bit_for_bit(rng, method, spacing):
    for s0 in random_surfaces(rng, 6):
        sites, d2 = vector_sites(s0, spacing, method)
        f = ref.evdt(s0, spacing) if method == "evdt" else ref.vcvdt(s0, spacing, eight=method == "vcvdt8")
        rs, rd = ref.as_arrays(f)
        assert np.array_equal(sites, rs)
        assert np.array_equal(d2, rd)


def test_sequential_scan_equality_on_a_larger_volume():
    rng = np.random.default_rng(7)
    s0 = surface_voxels(rng.random((6, 14, 15)) < 0.08)
    for method in ("vcvdt", "vcvdt8"):
        sites, d2 = vector_sites(s0, (1, 1, 1), method)
        rs, rd = ref.as_arrays(ref.vcvdt(s0, (1, 1, 1), eight=method == "vcvdt8"))
        assert np.array_equal(sites, rs) and np.array_equal(d2, rd)


@pytest.mark.parametrize("complete", [False, True])
@pytest.mark.parametrize("spacing", SPACINGS)
def test_chamfer_and_cityblock_equal_the_raster_scan(rng, complete, spacing):
    for s0 in random_surfaces(rng, 6):
        d = unsigned_distance(s0, spacing, "chamfer" if complete else "cityblock")
        r = ref.chamfer_scan(s0, spacing, complete)
        assert np.array_equal(np.isinf(d), np.isinf(r))
        fin = np.isfinite(r)
        np.testing.assert_allclose(d[fin], r[fin], rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("method", ["vcvdt", "vcvdt8", "evdt"])
def test_every_site_is_a_surface_voxel_and_distances_match_it(rng, method):
    s0 = surface_voxels(rng.random((12, 20, 24)) < 0.05)
    sp = np.array([1.5, 1.0, 0.5])
    sites, d2 = vector_sites(s0, sp, method)
    z, y, x = sites[..., 0], sites[..., 1], sites[..., 2]
    assert np.all(s0[z, y, x])
    idx = np.indices(s0.shape)
    own = sum(((sites[..., i] - idx[i]) * sp[i]) ** 2 for i in range(3))
    np.testing.assert_allclose(d2, own, rtol=1e-6)
    assert np.all(d2 >= edt_squared(s0, sp) * (1 - 1e-6))  # never below the exact distance


def accuracy(s0, method):
    truth = edt_squared(s0, (1, 1, 1))
    d2 = vector_sites(s0, (1, 1, 1), method)[1].astype(np.float64)
    err = np.sqrt(d2) - np.sqrt(truth)
    return 100 * np.mean(d2 != truth), err.max(), np.abs(err).mean()


def test_accuracy_on_a_ball_is_in_the_published_bands():
    # Reference figures (shared/reference/vcvdt-reconstruction.md, ball r = 30 in 96^3):
    # VCVDT 2.4 %, 8VCVDT 0.64 %, EVDT 2.4 % incorrect voxels.
    s0 = surface_voxels(ball(96, 30))
    v4, v4max, v4mean = accuracy(s0, "vcvdt")
    v8, v8max, v8mean = accuracy(s0, "vcvdt8")
    assert 0.5 < v4 < 3 and v4max < 1 and v4mean < 0.002
    assert v8 < 1 and v4 / v8 >= 2.5 and v8max < 0.7 and v8mean < v4mean


@pytest.mark.slow
def test_accuracy_on_the_cthead_is_close_to_the_paper():
    # Paper Table 2: VCVDT 1.300 %, 8VCVDT 0.343 % incorrect; EVDT (Table 1) 3.449 %.
    g = read_nrrd(dataset("volumes", "unc_cthead_8bit.nhdr"))
    s0 = surface_voxels(segment(g.values, 150.5))
    v4, v4max, _ = accuracy(s0, "vcvdt")
    v8, v8max, _ = accuracy(s0, "vcvdt8")
    assert 0.8 < v4 < 1.6 and v4max < 1
    assert 0.2 < v8 < 0.6 and v8max < 0.7 and v8 < v4 / 2


def test_approximations_never_beat_exact_on_a_ball():
    s0 = surface_voxels(ball(40, 13))
    exact = unsigned_distance(s0)
    for m in ("cityblock", "chamfer", "evdt", "vcvdt", "vcvdt8"):
        assert np.all(unsigned_distance(s0, method=m) >= exact * (1 - 1e-6)), m


masks = arrays(bool, st.tuples(st.integers(2, 9), st.integers(2, 9), st.integers(2, 9)),
               elements=st.booleans())


@settings(max_examples=40, deadline=None)
@given(masks, st.sampled_from(["cityblock", "chamfer", "evdt", "vcvdt", "vcvdt8"]))
def test_property_exact_is_a_lower_bound_of_every_method(mask, method):
    s0 = surface_voxels(mask)
    exact = unsigned_distance(s0, (1, 1.5, 1))
    approx = unsigned_distance(s0, (1, 1.5, 1), method)
    assert np.array_equal(np.isinf(exact), np.isinf(approx))
    fin = np.isfinite(exact)
    assert np.all(approx[fin] >= exact[fin] * (1 - 1e-6) - 1e-6)


@settings(max_examples=30, deadline=None)
@given(masks, st.tuples(st.integers(0, 3), st.integers(0, 3), st.integers(0, 3)),
       st.sampled_from(["exact", "brute"]))
def test_property_translating_the_object_translates_the_field(mask, shift, method):
    # Pad with background so that no surface touches the array border either way.
    a = np.zeros(tuple(s + 8 for s in mask.shape), bool)
    b = np.zeros_like(a)
    a[2:2 + mask.shape[0], 2:2 + mask.shape[1], 2:2 + mask.shape[2]] = mask
    dz, dy, dx = shift
    b[2 + dz:2 + dz + mask.shape[0], 2 + dy:2 + dy + mask.shape[1], 2 + dx:2 + dx + mask.shape[2]] = mask
    da, db = distance_field(a, method=method), distance_field(b, method=method)
    inner = (slice(0, a.shape[0] - 3), slice(0, a.shape[1] - 3), slice(0, a.shape[2] - 3))
    np.testing.assert_allclose(da[inner], db[dz:, dy:, dx:][inner], rtol=1e-6, atol=1e-6)


@settings(max_examples=30, deadline=None)
@given(masks, st.integers(0, 2))
def test_property_mirror_symmetric_input_gives_symmetric_exact_field(mask, axis):
    sym = np.concatenate([mask, np.flip(mask, axis)], axis=axis)
    d = distance_field(sym, spacing=(1.0, 0.5, 2.0))
    np.testing.assert_array_equal(d, np.flip(d, axis))
