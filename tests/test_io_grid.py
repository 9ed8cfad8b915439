"""Volume files (raw, NRRD) and the grid's index/world conventions."""
import gzip

import numpy as np
import pytest
from conftest import dataset

from core.field.grid import Grid
from core.field.io import read_nrrd, read_raw, read_volume, write_nrrd


def test_raw_round_trip_with_byte_order_and_gzip(tmp_path, rng):
    v = rng.integers(-3000, 3000, (5, 6, 7)).astype(np.int16)
    (tmp_path / "be.raw").write_bytes(v.astype(">i2").tobytes())
    g = read_raw(tmp_path / "be.raw", (5, 6, 7), "int16", "big", spacing=(2, 1, 0.5))
    assert np.array_equal(g.values, v) and g.values.dtype == np.int16
    assert tuple(g.spacing) == (2, 1, 0.5)
    (tmp_path / "le.raw.gz").write_bytes(gzip.compress(v.tobytes()))
    assert np.array_equal(read_raw(tmp_path / "le.raw.gz", (5, 6, 7), "int16").values, v)


def test_truncated_raw_names_expected_and_actual_sizes(tmp_path):
    (tmp_path / "t.raw").write_bytes(b"\0" * 100)
    with pytest.raises(ValueError, match=r"expected 210 bytes .* found 100 \(file is truncated\)"):
        read_raw(tmp_path / "t.raw", (5, 6, 7), "uint8")
    with pytest.raises(ValueError, match="found 300"):
        (tmp_path / "l.raw").write_bytes(b"\0" * 300)
        read_raw(tmp_path / "l.raw", (5, 6, 7), "uint8")


@pytest.mark.parametrize("encoding", ["raw", "gzip"])
def test_nrrd_round_trip_attached(tmp_path, rng, encoding):
    g = Grid(rng.random((4, 5, 6)).astype(np.float32), (2.0, 1.0, 0.25), (10.0, -1.0, 3.0))
    write_nrrd(tmp_path / "a.nrrd", g, encoding)
    h = read_nrrd(tmp_path / "a.nrrd")
    assert np.array_equal(h.values, g.values)
    assert np.allclose(h.spacing, g.spacing) and np.allclose(h.origin, g.origin)
    assert not list(tmp_path.glob(".*.tmp-*"))


@pytest.mark.parametrize("encoding, data", [("raw", lambda b: b), ("gzip", gzip.compress)])
def test_nrrd_detached_header(tmp_path, encoding, data):
    v = np.arange(2 * 3 * 4, dtype="<u2").reshape(2, 3, 4)
    (tmp_path / "v.bin").write_bytes(data(v.tobytes()))
    (tmp_path / "v.nhdr").write_text(
        "NRRD0004\n# comment\ntype: unsigned short\ndimension: 3\nsizes: 4 3 2\n"
        f"spacings: 0.5 0.5 3\nendian: little\nencoding: {encoding}\ndata file: v.bin\n")
    g = read_volume(tmp_path / "v.nhdr")
    assert np.array_equal(g.values, v) and tuple(g.spacing) == (3, 0.5, 0.5)


def test_nrrd_errors_are_clear(tmp_path):
    (tmp_path / "bad.nrrd").write_bytes(b"hello")
    with pytest.raises(ValueError, match="not an NRRD"):
        read_nrrd(tmp_path / "bad.nrrd")
    (tmp_path / "short.nhdr").write_text(
        "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4 3 2\nencoding: raw\ndata file: short.raw\n")
    (tmp_path / "short.raw").write_bytes(b"\0" * 10)
    with pytest.raises(ValueError, match="expected 24 bytes for 4 x 3 x 2 voxels"):
        read_nrrd(tmp_path / "short.nhdr")
    (tmp_path / "gone.nhdr").write_text(
        "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4 3 2\nencoding: raw\ndata file: gone.raw\n")
    with pytest.raises(ValueError, match="not found"):
        read_nrrd(tmp_path / "gone.nhdr")
    (tmp_path / "nosize.nhdr").write_text("NRRD0004\ntype: uint8\ndimension: 3\nencoding: raw\n\n")
    with pytest.raises(ValueError, match="sizes"):
        read_nrrd(tmp_path / "nosize.nhdr")


def test_shared_datasets_load_with_their_spacing():
    g = read_nrrd(dataset("volumes", "unc_cthead_8bit.nhdr"))
    assert g.shape == (99, 256, 256) and g.values.dtype == np.uint8 and tuple(g.spacing) == (2, 1, 1)
    h = read_nrrd(dataset("volumes", "vtk_headsq.nhdr"))
    assert h.shape == (93, 64, 64) and h.values.dtype == np.int16 and tuple(h.spacing) == (1.5, 3.2, 3.2)
    assert h.values.max() > 1000


def test_grid_index_world_swap_and_round_trip(rng):
    g = Grid(np.zeros((4, 5, 6)), spacing=(2.0, 1.0, 0.5), origin=(10.0, 20.0, 30.0))
    # Index (z, y, x) = (1, 2, 3) -> world x = 30 + 3*0.5, y = 20 + 2, z = 10 + 2.
    assert np.allclose(g.index_to_world([1, 2, 3]), [31.5, 22.0, 12.0])
    p = rng.random((10, 3)) * 5
    assert np.allclose(g.index_to_world(g.world_to_index(p)), p)
    lo, hi = g.bounds()
    assert np.allclose(lo, [30, 20, 10]) and np.allclose(hi, [32.5, 24, 16])


def test_trilinear_sampling_is_exact_on_linear_functions(rng):
    idx = np.indices((5, 6, 7)).astype(float)
    vals = 1.5 * idx[0] - 2.0 * idx[1] + 0.25 * idx[2] + 3
    g = Grid(vals, spacing=(2.0, 1.0, 0.5), origin=(1.0, 2.0, 3.0))
    q = rng.random((50, 3)) * [4, 5, 6]  # continuous (z, y, x) indices inside
    expect = 1.5 * q[:, 0] - 2.0 * q[:, 1] + 0.25 * q[:, 2] + 3
    assert np.allclose(g.sample(g.index_to_world(q)), expect)
    corner = g.index_to_world([4, 5, 6])
    assert np.isclose(g.sample(corner[None])[0], vals[4, 5, 6])
    assert np.isnan(g.sample(g.index_to_world([[-0.1, 0, 0]]))[0])


def test_grid_rejects_bad_geometry():
    with pytest.raises(ValueError, match="3-D"):
        Grid(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="spacing"):
        Grid(np.zeros((3, 3, 3)), spacing=(1, 0, 1))
    with pytest.raises(ValueError, match="origin"):
        Grid(np.zeros((3, 3, 3)), origin=(0, 0))


def test_png_round_trip_and_atomic_write(tmp_path, rng):
    from core.output.png import read_png, write_png
    img = rng.random((7, 9, 4))
    img[0, 0] = [2.0, -1.0, np.nan, 0.5]  # clamped, NaN -> 0
    write_png(tmp_path / "a.png", img, view="raw")
    back = read_png(tmp_path / "a.png")
    assert back.shape == (7, 9, 4) and back.dtype == np.uint8
    assert back[0, 0].tolist() == [255, 0, 0, 128]
    np.testing.assert_array_equal(back[1:], np.round(img[1:] * 255).astype(np.uint8))
    assert not list(tmp_path.glob(".*.tmp-*"))
    with pytest.raises(ValueError, match="shape"):
        write_png(tmp_path / "b.png", np.zeros((4, 4)))
    assert not (tmp_path / "b.png").exists()


@pytest.mark.parametrize("lo, hi", [((0, 0, 0), (0, 0, 0)), ((-2, 0, 1), (5, 0, 4)), ((4, 4, 4), (6, 6, 6)),
                                    ((-9, -9, -9), (-5, -5, -5))])
def test_swept_minimum_against_a_plain_loop(lo, hi):
    from core.field.grid import swept_minimum
    v = np.random.default_rng(1).random((7, 9, 11)).astype(np.float32)
    out = swept_minimum(Grid(v, (1, 1, 1), (0, 0, 0)), lo, hi).values
    # Window: offsets in the (x, y, z) box widened by 3 voxels; outside the grid, the edge
    # value minus the city-block distance to it.
    a0 = np.floor(np.array(lo)[::-1]).astype(int) - 3
    a1 = np.ceil(np.array(hi)[::-1]).astype(int) + 3
    shape = np.array(v.shape)
    ref = np.empty_like(v)
    for z, y, x in np.ndindex(v.shape):
        best = np.inf
        for off in np.ndindex(*(a1 - a0 + 1)):
            j = np.array([z, y, x]) + a0 + np.array(off)
            c = np.clip(j, 0, shape - 1)
            best = min(best, v[tuple(c)] - np.abs(j - c).sum())
        ref[z, y, x] = best
    np.testing.assert_allclose(out, ref, atol=1e-6)


def test_sampling_off_the_grid_nan_and_infinite_points_and_thin_axes(rng):
    vals = rng.random((4, 1, 6)).astype(np.float32)  # one voxel thick in y
    g = Grid(vals, spacing=(2.0, 1.0, 0.5), origin=(1.0, 2.0, 3.0))
    lo, hi = g.bounds()
    p = np.array([lo, hi, [np.nan, 2.0, 2.0], [np.inf, 2.0, 2.0], [-np.inf, 2.0, 2.0], lo - 1e-9, (lo + hi) / 2])
    s, c = g.sample(p), g.corner(p, outside=-7.0)
    assert s[0] == vals[0, 0, 0] and s[1] == vals[-1, 0, -1]  # the far corner interpolates in the last cell
    assert np.isnan(s[2:6]).all() and np.all(c[2:6] == -7.0)
    z, _, x = g.world_to_index(p[6])
    assert c[6] == vals[int(z), 0, int(x)]
    assert np.isclose(s[6], vals[1:3, 0, 2:4].mean())  # the centre of a cell in x and z


@pytest.mark.parametrize("shape, spacing", [((9, 11, 13), (1.0, 1.0, 1.0)), ((7, 8, 9), (1.5, 0.957, 0.957)),
                                            ((4, 1, 6), (2.0, 1.0, 0.5)), ((2, 5, 3), (0.3, 0.7, 0.2))])
def test_sample_gradient_is_the_seven_separate_lookups(rng, shape, spacing):
    from core.field.grid import sample_gradient
    g = Grid(rng.normal(size=shape).astype(np.float32), spacing=spacing, origin=(1.0, -2.0, 0.5))
    lo, hi = g.bounds()
    p = lo + (hi - lo) * rng.uniform(-0.1, 1.1, (4000, 3))
    p[:50] = np.round(p[:50] * 4) / 4  # on cell faces, where a lookup changes cell
    p[50:60] = lo + (hi - lo) * rng.integers(0, 2, (10, 3))  # the box's corners
    p[60] = np.nan
    e = 0.5 * min(spacing)
    ref = np.stack([np.nan_to_num(g.sample(p + e * np.eye(3)[i]) - g.sample(p - e * np.eye(3)[i])) / (2 * e)
                    for i in range(3)], axis=1)
    values, grad = sample_gradient(g, p)
    plain = g.sample(p)
    assert np.array_equal(np.isnan(values), np.isnan(plain))
    np.testing.assert_allclose(values[~np.isnan(plain)], plain[~np.isnan(plain)], rtol=0, atol=1e-12)
    np.testing.assert_allclose(grad, ref, rtol=0, atol=1e-11 / e)


@pytest.mark.parametrize("shape, spacing", [((9, 11, 13), (1.0, 1.0, 1.0)), ((7, 8, 9), (1.5, 0.957, 0.957)),
                                            ((4, 1, 6), (2.0, 1.0, 0.5))])
def test_lattice_lookups_are_the_pointwise_ones(rng, shape, spacing):
    from core.field.grid import lattice_corner, lattice_sample_gradient, sample_gradient
    g = Grid(rng.normal(size=shape).astype(np.float32), spacing=spacing, origin=(1.0, -2.0, 0.5))
    lo, hi = g.bounds()
    axes = [np.sort(np.concatenate([rng.uniform(lo[i] - 1, hi[i] + 1, 17), [lo[i], hi[i]]])) for i in range(3)]
    z, y, x = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
    pts = np.stack([x, y, z], axis=-1).reshape(-1, 3)
    values, grad = lattice_sample_gradient(g, axes)
    ref_v, ref_g = sample_gradient(g, pts)
    assert values.shape == x.shape and grad.shape == x.shape + (3,)
    assert np.array_equal(np.isnan(values).ravel(), np.isnan(ref_v))
    np.testing.assert_array_equal(values.ravel()[~np.isnan(ref_v)], g.sample(pts)[~np.isnan(ref_v)])
    np.testing.assert_allclose(grad.reshape(-1, 3), ref_g, rtol=0, atol=1e-11)
    assert lattice_sample_gradient(g, axes, gradient=False)[1] is None
    np.testing.assert_array_equal(lattice_corner(g, axes, outside=-7.0).ravel(), g.corner(pts, outside=-7.0))


def test_axis_lipschitz_bounds_the_trilinear_slope(rng):
    from core.field.grid import axis_lipschitz
    idx = np.indices((20, 21, 22)).astype(float)
    spacing = np.array([0.5, 1.0, 2.0])  # (z, y, x)
    world = idx * spacing[:, None, None, None]
    dist = np.linalg.norm(world - world.mean(axis=(1, 2, 3), keepdims=True), axis=0) - 5.0
    g = Grid(dist.astype(np.float32), spacing=spacing)
    L = axis_lipschitz(g, planes=3)  # slabs smaller than the grid: their seams are counted too
    assert np.all(L <= 1 + 1e-5) and np.all(L > 0.9)
    step = np.zeros((7, 2, 2), np.float32)
    step[3:] = 10.0  # the only jump falls between two slabs of 3 planes
    assert np.allclose(axis_lipschitz(Grid(step, spacing=spacing), planes=3), [0, 0, 20], rtol=1e-5)
    g3 = Grid((3 * dist).astype(np.float32), spacing=spacing)
    assert np.allclose(axis_lipschitz(g3), 3 * L, rtol=1e-5)
    # Along each axis the sampled field changes no faster than the bound says.
    p = rng.uniform(*g.bounds(), (5000, 3))
    for ax in range(3):
        e = np.zeros(3)
        e[ax] = 0.37
        a, b = g.sample(p), g.sample(p + e)
        ok = ~np.isnan(a + b)
        assert np.all(np.abs(a - b)[ok] <= L[ax] * 0.37 + 1e-9)


def test_a_missing_volume_file_is_named(tmp_path):
    from core.scene import render
    missing = tmp_path / "head.nhdr"
    with pytest.raises(ValueError, match=f"volume file {missing} does not exist"):
        render({"source": {"type": "volume", "path": str(missing), "threshold": 1.0}})
