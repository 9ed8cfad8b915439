"""Feature regions: they must cover every voxel of the band, on any mesh."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from conftest import dataset

from core.field.mesh.distance import mesh_distance_field
from core.field.mesh.triangles import Triangles, _closest, _pair_d2, check_mesh
from core.field.shapes import box_mesh, icosphere
from core.field.mesh.voronoi import cone_extent, edge_regions, face_regions, scan, vertex_regions
from core.field.io import read_mesh
from core.field.parallel import map_chunks
from reference import mesh_distance, point_triangle_d2


def brute_all(v, f, g):
    """Distance of every voxel of g to the nearest triangle, over all triangles."""
    v, f = check_mesh(v, f)
    p = g.index_to_world(np.indices(g.shape).reshape(3, -1).T)
    return np.concatenate(map_chunks(lambda q: mesh_distance(v, f, q), np.array_split(p, 2)))


def grid_plane(n=10, z=None):
    xs = np.linspace(0, 1, n + 1)
    X, Y = np.meshgrid(xs, xs)
    v = np.c_[X.ravel(), Y.ravel(), np.zeros(X.size) if z is None else z(X.ravel(), Y.ravel())]
    a = (np.arange(n)[:, None] * (n + 1) + np.arange(n)[None]).ravel()
    f = np.r_[np.c_[a, a + 1, a + n + 2], np.c_[a, a + n + 2, a + n + 1]]
    return v, f


def rotation(seed):
    return np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))[0]


def hard_meshes():
    rng = np.random.default_rng(0)
    v_ico, f_ico = icosphere(2, 0.7)
    vb, fb = box_mesh((1.0, 0.6, 0.8))
    v_flat, f_flat = grid_plane()
    n = 40
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    big = 150  # past MAX_CONE: the vertex takes the ball's box
    ring = np.linspace(0, 2 * np.pi, big, endpoint=False)
    v_big = np.r_[[[0, 0, -0.2]], np.c_[np.cos(ring), np.sin(ring), np.zeros(big)]]
    f_big = np.c_[np.zeros(big, int), 1 + np.arange(big), 1 + (np.arange(big) + 1) % big]
    v_fan = np.r_[[[0, 0, 0.3]], np.c_[np.cos(ang), np.sin(ang), np.zeros(n)]]
    f_fan = np.c_[np.zeros(n, int), 1 + np.arange(n), 1 + (np.arange(n) + 1) % n]
    return {
        "triangle soup": (rng.uniform(-1, 1, (60, 3)), rng.integers(0, 60, (20, 3)), 0.06, 0.3),
        # Vertices on voxel centres, coplanar neighbours: vertex regions are lines, edge
        # regions planes, covered only by the closed boundaries of the face prisms.
        "flat grid on the lattice": (v_flat, f_flat, 0.05, 0.25),
        "nearly flat grid": (*grid_plane(z=lambda x, y: 1e-9 * np.sin(37 * x + 11 * y)), 0.05, 0.25),
        "rotated flat grid": (v_flat @ rotation(1).T, f_flat, 0.05, 0.25),
        "box on the lattice": (vb, fb, 0.05, 0.3),
        "rotated box": (vb @ rotation(2).T, fb, 0.04, 0.3),
        "three triangles on one edge": (np.array([[0, 0, 0], [0, 0, 1], [1, 0, 0.5], [-0.5, 0.8, 0.5],
                                                  [-0.5, -0.8, 0.5]], float),
                                        np.array([[0, 1, 2], [0, 1, 3], [1, 0, 4]]), 0.05, 0.4),
        "unwelded sphere": (v_ico[f_ico.ravel()], np.arange(f_ico.size).reshape(-1, 3), 0.05, 0.3),
        "degenerate triangles mixed in": (np.r_[v_ico, [[0, 0, 0], [0.5, 0.5, 0.5], [1, 1, 1]]],
                                          np.r_[f_ico, [[0, 0, 1], [2, 3, 3], [5, 5, 5]],
                                                [[len(v_ico), len(v_ico) + 1, len(v_ico) + 2]]], 0.05, 0.3),
        "fan around a degree-40 vertex": (v_fan, f_fan, 0.05, 0.3),
        "flat open fan": (v_fan * [1, 1, 0], f_fan, 0.05, 0.3),
        "fan around a degree-150 vertex": (v_big, f_big, 0.05, 0.3),
        "slivers": (np.array([[0, 0, 0], [1, 1, 1], [1, 1, 1.0001], [0, 1, 0], [1e-7, 1, 0], [0.5, 0.5, 0.5]]),
                    np.array([[0, 1, 2], [3, 4, 5], [0, 3, 1]]), 0.04, 0.2),
    }


@pytest.mark.parametrize("name", list(hard_meshes()))
def test_regions_cover_the_whole_band(name):
    v, f, h, band = hard_meshes()[name]
    g = mesh_distance_field(v, f, h, band, signed=False)
    d = g.values.ravel().astype(np.float64)
    truth = brute_all(v, f, g)
    inband = truth <= band
    assert inband.sum() > 1000
    np.testing.assert_allclose(d[inband], truth[inband], rtol=1e-6, atol=1e-6 * h)
    assert_beyond_band(d[~inband], truth[~inband], band, h)


def test_regions_cover_the_band_of_the_teapot():
    v, f = read_mesh(dataset("meshes", "utah_teapot.obj"))
    g = mesh_distance_field(v, f, 0.4, 1.2, signed=False)  # open, self-intersecting
    d = g.values.ravel().astype(np.float64)
    truth = brute_all(v, f, g)
    inband = truth <= 1.2
    np.testing.assert_allclose(d[inband], truth[inband], rtol=1e-6, atol=1e-7)


def sample_cone(G, n=20000, seed=0):
    """Unit vectors satisfying G . x <= 0, by rejection from the sphere."""
    x = np.random.default_rng(seed).normal(size=(n, 3))
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    return x[(x @ G.T <= 0).all(axis=1)]


@pytest.mark.parametrize("seed", range(12))
def test_cone_extent_bounds_the_cone_tightly(seed):
    rng = np.random.default_rng(seed)
    k = int(rng.integers(1, 6))
    axis = rng.normal(size=3)
    # Constraints leaning against a random axis, so the cone is neither empty nor all.
    G = rng.normal(size=(k, 3)) - (0.5 + rng.uniform()) * axis / np.linalg.norm(axis)
    G /= np.linalg.norm(G, axis=1, keepdims=True)
    lo, hi = cone_extent(G[None])
    x = sample_cone(G, seed=seed)
    if len(x) < 50:
        pytest.skip("cone too thin to sample")
    # The cone cut by the unit ball holds its apex, 0, and the sampled unit vectors.
    low, high = np.minimum(x.min(axis=0), 0), np.maximum(x.max(axis=0), 0)
    assert np.all(low >= lo[0] - 1e-9) and np.all(high <= hi[0] + 1e-9)
    # Tight: the sampled extremes come close to the box (dense sampling of a 2-sphere).
    np.testing.assert_allclose(np.r_[low, high], np.r_[lo[0], hi[0]], atol=0.08)


def test_cone_extent_of_degenerate_cones():
    z = np.array([0.0, 0.0, 1.0])
    lo, hi = cone_extent(np.zeros((1, 3, 3)))  # no constraint: the whole ball
    np.testing.assert_allclose(np.r_[lo[0], hi[0]], [-1, -1, -1, 1, 1, 1], atol=1e-5)
    ring = np.array([[np.cos(a), np.sin(a), 0.0] for a in np.linspace(0, 2 * np.pi, 6, endpoint=False)])
    lo, hi = cone_extent(ring[None])  # neighbours all around in a plane: the normal line
    np.testing.assert_allclose(np.r_[lo[0], hi[0]], [0, 0, -1, 0, 0, 1], atol=1e-5)
    lo, hi = cone_extent(np.array([[z, -z, [1.0, 0, 0]]]))  # a half-disc in the xy-plane
    np.testing.assert_allclose(np.r_[lo[0], hi[0]], [-1, -1, 0, 0, 1, 0], atol=1e-5)


def test_cutting_big_regions_into_slabs_lists_the_same_voxels():
    v, f = icosphere(1, 0.8)
    tri = Triangles(v, f)
    P = (tri.verts + 1.0) / 0.05
    shape = (41, 41, 41)
    for reg in [face_regions(tri, P, 4.0), edge_regions(tri, f, P, 4.0), *vertex_regions(tri, f, P, 4.0)]:
        def voxels(jobs):
            got = [job() for job in jobs]
            return np.unique(np.concatenate([reg.tri[r] * 10**6 + flat for r, flat, _, _ in got]))
        one = voxels(scan(reg, shape))
        many = scan(reg, shape, max_voxels=8)
        assert len(many) > len(reg)  # regions really were cut
        np.testing.assert_array_equal(voxels(many), one)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10**6), st.integers(2, 12), st.sampled_from(["free", "lattice", "near-duplicate"]))
def test_regions_cover_the_band_of_random_soups(seed, n, layout):
    rng = np.random.default_rng(seed)
    h = 0.1
    v = rng.uniform(-0.6, 0.6, (n + 2, 3))
    if layout == "lattice":  # vertices on voxel centres and planes through them: exact ties
        v = np.round(v / h) * h
    elif layout == "near-duplicate":
        v[1:n // 2 + 1] = v[:n // 2] + rng.normal(scale=1e-9, size=(n // 2, 3))
    f = np.array([rng.choice(n + 2, 3, replace=False) for _ in range(n)])
    band = float(rng.uniform(1.0, 4.0)) * h
    g = mesh_distance_field(v, f, h, band, signed=False)
    d = g.values.ravel().astype(np.float64)
    truth = brute_all(v, f, g)
    inband = truth <= band
    np.testing.assert_allclose(d[inband], truth[inband], rtol=1e-6, atol=1e-6 * h)
    assert_beyond_band(d[~inband], truth[~inband], band, h)


def assert_beyond_band(d, truth, band, h):
    """Beyond the band a voxel holds the band itself, or, past it by less than float32's
    rounding of the comparison (seed 653310 of the soups: 2e-9), its exact distance."""
    exact = np.isclose(d, truth, rtol=1e-6, atol=1e-6 * h) & (truth <= band * (1 + 1e-6))
    assert np.all((d == np.float32(band)) | exact)


def test_both_pair_distance_kernels_match_an_independent_reference():
    rng = np.random.default_rng(5)
    v = rng.normal(size=(40, 3))
    f = rng.integers(0, 40, (60, 3))
    f[:5, 1] = f[:5, 0]  # repeated vertices
    v[30:33] = np.linspace(0, 1, 3)[:, None] * [1.0, 2.0, 3.0]  # collinear
    f[5] = [30, 31, 32]
    tri = Triangles(*check_mesh(v, f))
    t = rng.integers(0, len(f), 5000)
    p = rng.normal(size=(5000, 3)) * 2
    v, f = check_mesh(v, f)
    truth = point_triangle_d2(p, v[f[t, 0]], v[f[t, 1]], v[f[t, 2]])
    np.testing.assert_allclose(_pair_d2(tri, t, p[:, 0], p[:, 1], p[:, 2]), truth, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(_closest(tri, t, p)[0], truth, rtol=1e-9, atol=1e-12)


def scanned(tri, f, P, R, shape):
    """Every (region kind, triangle, flat index, feature d2, margin) the scan lists."""
    out = []
    for kind, regs in (("face", [face_regions(tri, P, R)]), ("edge", [edge_regions(tri, f, P, R)]),
                       ("vertex", vertex_regions(tri, f, P, R))):
        for reg in regs:
            for job in scan(reg, shape[::-1]):
                r, flat, d2, margin = job()
                out.append((kind, reg.tri[r], flat, d2, margin))
    return out


@pytest.mark.parametrize("name", list(hard_meshes()))
def test_a_feature_distance_never_undercuts_its_triangle_unless_flagged(name):
    v, f, h, band = hard_meshes()[name]
    v, f = check_mesh(v, f)
    P = (v - v.min(axis=0)) / h + 1.0  # index units, a voxel of room
    shape = tuple(int(s) for s in (np.ceil(P.max(axis=0) + band / h) + 2)[::-1])
    tri = Triangles(P, f)
    equal = 0
    for kind, t, flat, d2, margin in scanned(tri, f, tri.verts, band / h, shape):
        zyx = np.stack(np.unravel_index(flat, shape), axis=1)
        truth = _pair_d2(tri, t, zyx[:, 2].astype(float), zyx[:, 1].astype(float), zyx[:, 0].astype(float))
        ok = ~margin
        assert np.all(d2[ok] >= truth[ok] - 1e-9 * (1 + truth[ok])), kind
        equal += np.sum(np.abs(d2[ok] - truth[ok]) <= 1e-9 * (1 + truth[ok]))
    assert equal > 1000


def test_voxels_just_past_a_prism_side_or_an_edge_end_are_flagged():
    # An edge along x ending 5e-6 voxels past the lattice point (0, 2, 2), and a face whose
    # side plane passes as close beside the lattice line y = 2: those voxels lie within TOL
    # outside the regions, where the plane's or the line's distance is less than the
    # triangle's (by 2.5e-11 squared voxels at (0, 2, 2), well above rounding).
    d = 5e-6
    P = np.array([[d, 2.0, 2.0], [8.0, 2.0 + d, 2.0], [4.0, 7.0, 2.5]])
    tri = Triangles(P, np.array([[0, 1, 2]]))
    flagged = {}
    for kind, t, flat, d2, margin in scanned(tri, np.array([[0, 1, 2]]), tri.verts, 3.0, (12, 12, 12)):
        zyx = np.stack(np.unravel_index(flat, (12, 12, 12)), axis=1)
        truth = _pair_d2(tri, t, zyx[:, 2].astype(float), zyx[:, 1].astype(float), zyx[:, 0].astype(float))
        under = d2 < truth - 1e-12
        assert np.all(margin[under])
        flagged[kind] = flagged.get(kind, 0) + int(under.sum())
    assert flagged["edge"] > 0 and flagged["face"] > 0


def test_a_vertex_region_lies_within_its_fans_normal_cone():
    """What patches rely on: at a manifold vertex, every direction d of its Voronoi region
    (d . (W - V) <= 0 for every neighbour W) lies within beta of +-a, a the fan's mean
    normal and beta the largest angle from a to a face normal; random fans, convex,
    saddle-shaped and folded."""
    rng = np.random.default_rng(1)
    D = rng.normal(size=(20000, 3))
    D /= np.linalg.norm(D, axis=1, keepdims=True)
    seen = 0
    for _ in range(800):
        k = int(rng.integers(3, 9))
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        if np.max(np.diff(np.r_[ang, ang[0] + 2 * np.pi])) >= 0.95 * np.pi:
            continue
        r = rng.uniform(0.5, 2, k)
        W = np.stack([r * np.cos(ang), r * np.sin(ang), rng.normal(scale=rng.choice([0.1, 0.5, 1.5]), size=k)], 1)
        n = np.cross(W, np.roll(W, -1, 0))
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        a = n.sum(0)
        if np.linalg.norm(a) < 1e-9:
            continue
        a /= np.linalg.norm(a)
        beta = np.arccos(np.clip(n @ a, -1, 1)).max()
        inside = D[(D @ W.T <= 0).all(1)]
        if beta >= 0.49 * np.pi or not inside.size:
            continue
        seen += 1
        assert np.arccos(np.clip(np.abs(inside @ a), 0, 1)).max() <= beta + 1e-9
    assert seen > 100
