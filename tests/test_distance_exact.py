"""The exact transform against SciPy and brute force; the band; hard cases and bad input."""
import numpy as np
import pytest
import scipy.ndimage as ndi
from conftest import dataset

from core.field.distance import METHODS, distance_field, segment, surface_voxels, unsigned_distance
from core.field.distance.brute import brute_squared
from core.field.distance.exact import edt_squared
from core.field.distance.surface import classify
from core.field.io import read_nrrd


@pytest.fixture(params=["envelope", "window"])
def way(request, monkeypatch):
    """Both ways of taking the passes after the rows', forced: the lower envelopes and the
    window (which the cost model picks on small volumes only)."""
    from core.field.distance import window
    monkeypatch.setattr(window, "_PASS", request.param)
    return request.param


def scipy_signed(mask, spacing):
    s0 = surface_voxels(mask)
    return ndi.distance_transform_edt(~s0, sampling=spacing) * classify(mask, s0)


@pytest.mark.parametrize("spacing", [(1, 1, 1), (2.0, 1.0, 1.0), (0.7, 1.3, 2.9), (1, 1, 10), (10, 1, 1),
                                     (1.5, 0.957, 0.957)])
def test_exact_matches_scipy_on_random_volumes(way, rng, spacing):
    for _ in range(4):
        shape = tuple(rng.integers(5, 40, 3))
        mask = rng.random(shape) < rng.uniform(0.01, 0.4)
        d = distance_field(mask, method="exact", spacing=spacing)
        ref = scipy_signed(mask, spacing)
        assert d.dtype == np.float32
        np.testing.assert_allclose(d, ref, rtol=1e-5, atol=1e-5)


def test_brute_agrees_with_exact_and_scipy(rng):
    for spacing in [(1, 1, 1), (1.5, 0.5, 1.0)]:
        mask = rng.random((9, 11, 13)) < 0.15
        b = distance_field(mask, method="brute", spacing=spacing)
        e = distance_field(mask, method="exact", spacing=spacing)
        np.testing.assert_allclose(b, e, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(b, scipy_signed(mask, spacing), rtol=1e-5, atol=1e-5)


def test_exact_squared_is_bitwise_scipy_for_integer_geometry(rng):
    mask = rng.random((30, 40, 50)) < 0.02
    ours = edt_squared(mask, (1, 1, 1))
    theirs = ndi.distance_transform_edt(~mask) ** 2
    assert np.array_equal(ours, np.round(theirs))


@pytest.mark.parametrize("h", [1.0, 0.5])
def test_float32_isotropic_path_is_bitwise_exact(way, rng, h):
    from core.field.distance.exact import edt
    mask = rng.random((40, 50, 60)) < 0.01
    ours = edt(mask, (h, h, h))
    sq = np.round(ndi.distance_transform_edt(~mask) ** 2).astype(np.float32)  # exact integers
    assert np.array_equal(ours, np.sqrt(sq) * np.float32(h))


@pytest.mark.parametrize("spacing, shape", [((2.0, 1.0, 1.0), (30, 40, 50)), ((0.7, 1.3, 2.9), (30, 40, 50)),
                                            ((1.0, 3.0, 1.0), (30, 40, 50)), ((1.5, 3.2, 3.2), (30, 40, 50)),
                                            ((1.5, 3.2, 3.2), (6, 90, 24))])
def test_float32_integer_weight_path_is_bitwise_exact(way, rng, spacing, shape):
    """Squared spacings that are integer multiples of one unit (2:1:1, decimals, the VTK
    head's 225:1024:1024 in units of 0.1, the last case just inside the rounding bound
    along y): the float32 envelopes give the exact integer squared distances in that unit."""
    from core.field.distance.exact import edt, integer_weights
    mask = rng.random(shape) < 0.01
    k, unit = integer_weights(spacing, mask.shape)
    assert np.allclose(k * unit ** 2, np.square(spacing))
    ours = edt(mask, spacing)
    sq = np.round(ndi.distance_transform_edt(~mask, sampling=spacing) ** 2 / unit ** 2).astype(np.float32)
    assert np.array_equal(ours, np.sqrt(sq) * np.float32(unit))


@pytest.mark.parametrize("spacing", [(1.0, 1.0, 1.0), (2.0, 1.0, 1.0), (1.5, 3.2, 3.2), (1.0, 2 ** 0.5, np.pi)])
def test_sparse_rows_and_small_chunks_stay_exact(way, rng, spacing, monkeypatch):
    """Sites in a few separated clusters leave whole rows, runs of rows and whole chunks
    without a site (each chunk's envelope then starts at its first row with a site, and
    empty rows inside a run are "no site"); small chunks make many such crops."""
    from core.field.distance import envelope, exact
    monkeypatch.setattr(envelope, "CHUNK_VOXELS", 3000)
    mask = np.zeros((23, 41, 37), dtype=bool)
    mask[2:5, 3:6, 30:34] = rng.random((3, 3, 4)) < 0.5
    mask[15:21, 30:39, 2:9] = rng.random((6, 9, 7)) < 0.05
    mask[11, 20, 18] = mask[0, 40, 0] = True
    ours = exact.edt(mask, spacing).astype(np.float64) ** 2
    ref = ndi.distance_transform_edt(~mask, sampling=spacing) ** 2
    ints = exact.integer_weights(spacing, mask.shape)
    if ints is not None:  # whole units: bit for bit
        unit2 = float(ints[1]) ** 2
        assert np.array_equal(np.round(ours / unit2), np.round(ref / unit2))
    else:
        np.testing.assert_allclose(ours, ref, rtol=1e-6)
    np.testing.assert_array_equal(exact.edt_squared(mask, spacing) == 0, mask)
    np.testing.assert_allclose(exact.edt_squared(mask, spacing), ref, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("axes", [(0, 1, 2), (0, 2, 1), (1, 2, 0)])
@pytest.mark.parametrize("spacing", [(1.0, 1.0, 1.0), (1.5, 3.2, 3.2), (1.0, 2 ** 0.5, np.pi), (1.5, 0.957, 0.957)])
@pytest.mark.parametrize("chunk", [None, 3000])
def test_every_pass_order_gives_the_same_distances(way, rng, axes, spacing, chunk, monkeypatch):
    """The 1-D pass along each axis in turn (x, y, z), with the envelopes along the other
    two, in one chunk and in many: the same squared distances as SciPy's, bit for bit in
    whole units, and back in the sites' own axis order."""
    from core.field.distance import envelope, exact
    monkeypatch.setattr(exact, "_pass_axes", lambda shape: axes)
    if chunk:
        monkeypatch.setattr(envelope, "CHUNK_VOXELS", chunk)
    mask = np.zeros((29, 23, 17), dtype=bool)
    mask[3:9, 2:20, 4:8] = rng.random((6, 18, 4)) < 0.1
    mask[20:27, 15:22, 10:16] = rng.random((7, 7, 6)) < 0.05
    mask[14, 0, 16] = True
    ref = ndi.distance_transform_edt(~mask, sampling=spacing) ** 2
    ours = exact.edt(mask, spacing).astype(np.float64) ** 2
    ints = exact.integer_weights(spacing, mask.shape)
    if ints is not None:
        unit2 = float(ints[1]) ** 2
        assert np.array_equal(np.round(ours / unit2), np.round(ref / unit2))
    else:
        np.testing.assert_allclose(ours, ref, rtol=1e-6)
    np.testing.assert_allclose(exact.edt_squared(mask, spacing), ref, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("spacing, works", [((1.5, 0.957, 0.957), ["float32", "float64"]),
                                             ((1.0, 2 ** 0.25, np.pi), ["float64", "float64"])])
def test_a_scanners_spacing_takes_its_in_plane_passes_in_whole_units(rng, spacing, works, monkeypatch):
    """Slices 1.5 apart and pixels of 0.957 share no unit, but the pixels' two passes do:
    those run in float32 whole units (exact), and only the slices' pass in float64; the
    distances are SciPy's to float32 rounding, as on the all-float path."""
    from core.field.distance import exact
    seen = []
    real = exact.line_pass
    monkeypatch.setattr(exact, "line_pass", lambda f, axis, w, w2, work: (seen.append(np.dtype(work).name),
                                                                          real(f, axis, w, w2, work)))
    mask = rng.random((60, 90, 90)) < 0.003
    ours = exact.edt(mask, spacing).astype(np.float64)
    ref = ndi.distance_transform_edt(~mask, sampling=spacing)
    assert seen == works
    np.testing.assert_allclose(ours, ref, rtol=2e-7, atol=0)


def test_the_1d_pass_takes_the_longest_axis_of_a_small_volume():
    from core.field.distance.envelope import CHUNK_VOXELS
    from core.field.distance.exact import _pass_axes
    assert _pass_axes((93, 64, 64)) == (1, 2, 0)
    assert _pass_axes((40, 90, 24)) == (0, 2, 1)
    assert _pass_axes((40, 90, 90)) == (0, 1, 2)  # x ties with the longest: it stays
    assert _pass_axes((99, 256, 256)) == (0, 1, 2)
    assert _pass_axes((CHUNK_VOXELS // 4096 + 1, 64, 64)) == (0, 1, 2)  # beyond one chunk: x


def _brute_line_pass(f, axis, w2):
    """min over every q of the line of f[q] + w2 (p - q)**2, in float64 (the whole-number
    inputs below keep every sum exact)."""
    g = np.moveaxis(f.astype(np.float64), axis, 0)
    n = g.shape[0]
    d2 = w2 * (np.arange(n)[:, None] - np.arange(n)[None, :]) ** 2  # (p, q)
    out = (g[None, :, ...] + d2.reshape(n, n, *([1] * (g.ndim - 1)))).min(axis=1)
    return np.moveaxis(out, 0, axis).astype(np.float32)


@pytest.mark.parametrize("sparse_below, check", [(0.1, 3), (1.0, 1), (1.0, 2), (0.0, 3), (0.5, 2)])
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_window_pass_is_the_min_over_the_whole_line(rng, axis, sparse_below, check, monkeypatch):
    """Whole numbers with inf for "no site": single sites at a line's ends (the longest
    reach), lines without any site, whole planes without; switching to the open voxels
    alone at the first check, half-way, or never."""
    from core.field.distance import window as exact
    monkeypatch.setattr(exact, "_SPARSE_BELOW", sparse_below)
    monkeypatch.setattr(exact, "_CHECK", check)
    for shape, w2 in [((17, 9, 11), 1.0), ((31, 6, 5), 4.0), ((2, 7, 3), 225.0), ((1, 4, 4), 1.0), ((40, 3, 2), 1024.0)]:
        f = np.where(rng.random(shape) < 0.08, rng.integers(0, 3000, shape), np.inf).astype(np.float32)
        g = np.moveaxis(f, axis, 0)
        g[..., 0, 0] = np.inf
        g[0, 0, 0] = 7.0  # a lone site at one end
        g[:, 1 % g.shape[1], :] = np.inf  # lines without a site
        if g.shape[2] > 1:
            g[:, :, 1] = np.inf
            g[-1, 0, 1] = 0.0  # ... but one at the other end
        want = _brute_line_pass(f, axis, w2)
        got = f.copy()
        exact.window_pass(got, axis, w2)
        assert np.array_equal(got, want), (shape, w2)
        before = f.copy()
        assert exact.window_cost(f, axis, w2) >= 0
        assert np.array_equal(f, before)  # the pilot works on its own copy


@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("w2", [2.25, (1.5 / 0.957) ** 2, np.pi])
def test_a_float64_window_is_the_least_float64_candidate(rng, axis, w2):
    """A scan's slice pass (squared spacing sharing no unit with the float32 values) by a
    window in float64: each voxel is the least of f[q] + (p - q)**2 w2 summed in float64
    over the whole line, rounded once to float32, bit for bit; the float64 envelopes give
    the same there (their boundaries' rounding picks no other parabola on these data)."""
    from core.field.distance import envelope, window
    for shape in [(23, 9, 11), (2, 7, 3), (40, 3, 2)]:
        f = np.where(rng.random(shape) < 0.1, rng.random(shape) * 50, np.inf).astype(np.float32)
        np.moveaxis(f, axis, 0)[:, 0, :] = np.inf  # lines without a site
        g = np.moveaxis(f.astype(np.float64), axis, 0)
        n = g.shape[0]
        d2 = w2 * (np.arange(n)[:, None] - np.arange(n)[None, :]) ** 2
        want = np.moveaxis((g[None] + d2.reshape(n, n, 1, 1)).min(axis=1), 0, axis).astype(np.float32)
        got, env = f.copy(), f.copy()
        window.window_pass(got, axis, w2, np.float64)
        envelope.envelope_pass(env, axis, np.sqrt(w2), np.float64)
        assert np.array_equal(got, want), shape
        assert np.array_equal(env, want), shape


def test_a_scans_slice_pass_takes_the_window_where_it_is_cheaper(rng, monkeypatch):
    """On a small volume at a scanner's spacing the float64 pass is priced and, where the
    distances are short, taken by the window; the distances are the envelopes' bit for bit."""
    from core.field.distance import exact, window
    mask = rng.random((40, 48, 48)) < 0.05
    picked = []
    real = window.window_pass
    monkeypatch.setattr(window, "window_pass", lambda f, axis, w2, work=None: (
        picked.append(np.dtype(work).name), real(f, axis, w2, work)))
    auto = exact.edt(mask, (1.5, 0.957, 0.957))
    assert "float64" in picked
    monkeypatch.setattr(window, "_PASS", "envelope")
    assert np.array_equal(auto, exact.edt(mask, (1.5, 0.957, 0.957)))


def test_window_cost_picks_the_window_where_distances_are_short(rng):
    """The model's choice: a dense surface (random sites, the VTK head's noisy
    segmentation) leaves short distances and takes the window; one ball in a wide box
    leaves long ones and keeps the envelopes. The pilot writes nothing into the pass."""
    from core.field.distance import exact, window
    from core.field.shapes import ball
    dense = exact._row_squared(rng.random((64, 64, 64)) < 0.05, 1.0, np.float32)
    far = exact._row_squared(surface_voxels(ball(96, 30)), 1.0, np.float32)
    for f, want in ((dense, True), (far, False)):
        before = f.copy()
        for axis in (0, 1):
            assert (window.window_cost(f, axis, 1.0) < window._WINDOW_BELOW) == want
        assert np.array_equal(f, before)


def test_integer_weights_are_refused_where_float32_would_round():
    from core.field.distance.exact import integer_weights
    assert integer_weights((1.5, 3.2, 3.2), (4, 91, 8)) is None       # 2 k n**2 reaches 2**24
    assert integer_weights((1.5, 3.2, 3.2), (4, 90, 8)) is not None
    assert integer_weights((1.5, 3.2, 3.2), (93, 64, 64))[0].tolist() == [225, 1024, 1024]
    assert integer_weights((1, 1, 1), (2900, 8, 8)) is None           # too long an axis
    assert integer_weights((1.0, 1.0, np.pi), (8, 8, 8)) is None      # no small common unit
    assert integer_weights((1, 1, 1), (8, 8, 8))[0].tolist() == [1, 1, 1]


def test_exact_on_the_cthead_matches_scipy():
    g = read_nrrd(dataset("volumes", "unc_cthead_8bit.nhdr"))
    mask = segment(g.values, 150.5)
    for spacing in [(1, 1, 1), tuple(g.spacing)]:
        d = distance_field(g.values, 150.5, spacing=spacing)
        np.testing.assert_allclose(d, scipy_signed(mask, spacing), rtol=1e-5, atol=1e-4)


def test_exact_on_headsq_with_file_spacing(way):
    """The volume the window was made for, both ways: SciPy's squared distances bit for bit
    in whole units of 0.1 mm."""
    from core.field.distance.exact import integer_weights
    g = read_nrrd(dataset("volumes", "vtk_headsq.nhdr"))
    out = distance_field(g, 1000)
    assert tuple(out.spacing) == (1.5, 3.2, 3.2)
    ref = scipy_signed(g.values >= 1000, g.spacing)
    np.testing.assert_allclose(out.values, ref, rtol=1e-5, atol=1e-4)
    unit = integer_weights(g.spacing, g.shape)[1]
    assert np.array_equal(np.round(out.values.astype(np.float64) ** 2 / unit ** 2), np.round(ref ** 2 / unit ** 2))


@pytest.mark.parametrize("band", [0.5, 1.0, 2.5, 6.0])
@pytest.mark.parametrize("spacing", [(1, 1, 1), (2.0, 1.0, 0.5), (1.0, 0.5, 1.0), (0.5, 2.0, 1.0)])
def test_band_is_exact_inside_and_a_lower_bound_outside(rng, band, spacing):
    """Spacings that give the widest window (in voxels) along x, y and z: the rows' pass
    takes that axis."""
    mask = rng.random((24, 30, 36)) < 0.01
    mask[8:16, 10:20, 12:24] = True
    exact = distance_field(mask, spacing=spacing)
    d = distance_field(mask, spacing=spacing, band=band)
    near = np.abs(exact) <= band
    np.testing.assert_allclose(d[near], exact[near], rtol=1e-5, atol=1e-5)
    far = ~near
    assert np.array_equal(np.sign(d[far]), np.sign(exact[far]))
    assert np.all(np.abs(d[far]) >= band * (1 - 1e-6))
    assert np.all(np.abs(d[far]) <= np.abs(exact[far]) * (1 + 1e-6))


def test_empty_volume_is_plus_infinity():
    d = distance_field(np.zeros((4, 5, 6)), 0.5)
    assert np.all(d == np.inf)
    for m in METHODS:
        assert np.all(unsigned_distance(np.zeros((3, 4, 5), bool), method=m) == np.inf)


def test_threshold_above_maximum_is_no_surface():
    v = np.arange(60, dtype=np.uint8).reshape(3, 4, 5)
    assert np.all(distance_field(v, 200) == np.inf)


def test_full_volume_is_minus_infinity():
    # The border is no surface, so a volume that is all object has no surface at all.
    d = distance_field(np.ones((4, 5, 6), bool))
    assert np.all(d == -np.inf)


def test_single_voxel_is_its_own_surface():
    mask = np.zeros((7, 8, 9), bool)
    mask[3, 4, 5] = True
    sp = (2.0, 1.0, 0.5)
    idx = np.indices(mask.shape).astype(float)
    truth = np.sqrt(sum(((idx[i] - c) * sp[i]) ** 2 for i, c in enumerate((3, 4, 5))))
    for m in ("exact", "brute", "evdt", "vcvdt", "vcvdt8"):
        np.testing.assert_allclose(distance_field(mask, spacing=sp, method=m), truth, rtol=1e-6, atol=1e-6)


def test_object_touching_the_border_is_open_there():
    mask = np.zeros((6, 7, 8), bool)
    mask[:, :, :3] = True  # fills x < 3, touching five faces of the array
    d = distance_field(mask)
    x = np.arange(8)
    expected = np.where(x < 2, -(2 - x), x - 2).astype(np.float32)
    np.testing.assert_array_equal(d, np.broadcast_to(expected, mask.shape))


def test_thin_sheet_and_line():
    sheet = np.zeros((9, 10, 11), bool)
    sheet[:, 4, :] = True  # one voxel thick: all surface, no inside
    d = distance_field(sheet, spacing=(1, 3, 1))
    np.testing.assert_allclose(d[0, :, 0], 3.0 * np.abs(np.arange(10) - 4))
    line = np.zeros((9, 10, 11), bool)
    line[:, 4, 5] = True
    d = distance_field(line)
    yy, xx = np.mgrid[:10, :11]
    np.testing.assert_allclose(d[5], np.hypot(yy - 4, xx - 5), rtol=1e-6)


def test_non_contiguous_fortran_and_dtypes(rng):
    base = (rng.random((20, 22, 24)) * 255).astype(np.uint8)
    ref = distance_field(base, 200)
    np.testing.assert_array_equal(distance_field(np.asfortranarray(base), 200), ref)
    big = np.zeros((40, 22, 48), np.uint8)
    big[::2, :, ::2] = base
    np.testing.assert_array_equal(distance_field(big[::2, :, ::2], 200), ref)
    for dt in (np.int16, np.int32, np.uint16, np.float32, np.float64):
        np.testing.assert_array_equal(distance_field(base.astype(dt), 200), ref)


def test_threshold_is_inclusive():
    v = np.zeros((5, 5, 5))
    v[2, 2, 2] = 0.5
    assert distance_field(v, 0.5)[2, 2, 2] == 0
    assert np.all(distance_field(v, 0.5000001) == np.inf)


@pytest.mark.parametrize("call, words", [
    (lambda: distance_field(np.zeros((4, 4))), "3-D"),
    (lambda: distance_field(np.zeros((4, 4, 4, 4))), "3-D"),
    (lambda: distance_field(np.zeros((4, 4, 4)), 0.5, spacing=(1, 0, 1)), "spacing"),
    (lambda: distance_field(np.zeros((4, 4, 4)), 0.5, spacing=(1, -2, 1)), "spacing"),
    (lambda: distance_field(np.zeros((4, 4, 4)), 0.5, spacing=(1, 1)), "spacing"),
    (lambda: distance_field(np.zeros((4, 4, 4)), 0.5, method="euclid"), "method"),
    (lambda: distance_field(np.zeros((4, 4, 4)), 0.5, band=0), "band"),
    (lambda: distance_field(np.zeros((4, 4, 4)), 0.5, band=-1), "band"),
    (lambda: distance_field(np.zeros((4, 4, 4))), "threshold"),
    (lambda: distance_field(np.full((4, 4, 4), np.nan), 0.5), "NaN"),
    (lambda: distance_field(np.zeros((4, 4, 4)), float("nan")), "threshold"),
])
def test_bad_input_names_the_parameter(call, words):
    with pytest.raises(ValueError, match=words):
        call()


def test_brute_refuses_large_volumes():
    mask = np.zeros((200, 200, 200), bool)
    mask[::4, ::4, ::4] = True
    with pytest.raises(ValueError, match="method='exact'"):
        brute_squared(mask, (1, 1, 1))


@pytest.mark.parametrize("spacing", [(1, 1, 1), (2.0, 1.0, 0.5)])
def test_band_crops_to_the_sites_box_without_changing_a_voxel(rng, spacing, monkeypatch):
    """Sites in one corner of a large array: the band transform runs on their box widened by
    the band (each voxel outside it is farther than the band along one axis alone)."""
    from core.field.distance import band as banded, exact
    sites = np.zeros((40, 50, 60), bool)
    sites[3:9, 30:44, 2:12] = rng.random((6, 14, 10)) < 0.05
    sp, band = np.asarray(spacing, float), 4.0
    box = banded._band_box(sites, sp, band)
    assert box is not None and np.prod([s.stop - s.start for s in box]) < 0.2 * sites.size
    cropped = banded.edt_squared_band(sites, sp, band)
    monkeypatch.setattr(banded, "_band_box", lambda *a: None)
    assert np.array_equal(cropped, banded.edt_squared_band(sites, sp, band))
    d2 = exact.edt(sites, sp).astype(np.float64) ** 2
    near = d2 <= band ** 2
    np.testing.assert_allclose(cropped[near], d2[near], rtol=1e-5)
    assert np.all(cropped[~near] == np.float32(band ** 2))


@pytest.mark.parametrize("spacing,band,dtype", [((1, 1, 1), 8.0, np.uint8), ((2.0, 1.0, 1.0), 6.0, np.uint8),
                                                ((2.0, 1.0, 0.5), 8.0, np.uint16), ((0.7, 1.3, 2.9), 2.5, np.uint16),
                                                ((1.5, 3.2, 3.2), 6.0, np.uint16), ((1.0, 1.0, np.pi), 3.0, None)])
def test_band_passes_in_whole_units_agree_with_float32(rng, spacing, band, dtype, monkeypatch):
    """Squared spacings that are whole multiples of one unit run the band in uint8/uint16:
    the same voxels as the float32 passes (to float32's rounding where the unit is not 1)."""
    from core.field.distance import band as banded, exact
    sp = np.asarray(spacing, float)
    units = banded._band_units(sp, band)
    assert (units is None) if dtype is None else units[3] is dtype
    sites = rng.random((30, 34, 38)) < 0.01
    whole = banded.edt_squared_band(sites, sp, band)
    monkeypatch.setattr(banded, "_band_units", lambda *a: None)
    floats = banded.edt_squared_band(sites, sp, band)
    if dtype is not None and np.all(np.asarray(units[0]) * units[1] == sp ** 2):
        assert np.array_equal(whole, floats)  # unit 1 in the float passes too: every value exact
    np.testing.assert_allclose(whole, floats, rtol=2e-7 * 64, atol=0)
    d2 = exact.edt(sites, sp).astype(np.float64) ** 2
    near = d2 <= band ** 2
    np.testing.assert_allclose(whole[near], d2[near], rtol=1e-5)
    assert np.all(whole[~near] == np.float32(band ** 2))
