"""Mesh distance fields: exact distances in the band, robust signs, bad input."""
import numpy as np
import pytest
from conftest import dataset

from core.field.distance import distance_field
from core.field.io import read_mesh
from core.field.mesh.distance import combine, mesh_distance_field, voxelize
from core.field.mesh.triangles import Triangles, check_mesh, point_triangle_distance, triangulate
from core.field.mesh.winding import winding_number
from reference import mesh_distance, point_triangle_d2
from core.field.shapes import box_mesh, icosphere


def brute(v, f, points):
    return mesh_distance(*check_mesh(v, f), points)


def world_points(g):
    return g.index_to_world(np.indices(g.shape).reshape(3, -1).T)


def test_single_triangle_every_voronoi_region():
    a, b, c = np.array([0.0, 0, 0]), np.array([2.0, 0, 0]), np.array([0.0, 2, 0])
    cases = {  # point: exact distance
        (0.5, 0.5, 3.0): 3.0,                       # face interior
        (0.5, 0.5, -0.25): 0.25,                    # face interior, below
        (1.0, -1.0, 0.0): 1.0,                      # edge ab
        (-1.5, 1.0, 2.0): np.hypot(1.5, 2.0),       # edge ca
        (2.0, 2.0, 0.0): np.sqrt(2.0),              # edge bc
        (-1.0, -1.0, 1.0): np.sqrt(3.0),            # vertex a
        (3.0, -1.0, 0.0): np.sqrt(2.0),             # vertex b
        (-0.5, 3.0, 0.5): np.sqrt(0.5 ** 2 + 1 + 0.5 ** 2),  # vertex c
        (0.0, 0.0, 0.0): 0.0,                       # on a vertex
    }
    pts = np.array(list(cases.keys()))
    got = point_triangle_distance(pts, a[None], b[None], c[None])
    np.testing.assert_allclose(got, list(cases.values()), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("tri", [
    ((0, 0, 0), (1, 1, 1), (2, 2, 2)),   # collinear
    ((0, 0, 0), (0, 0, 0), (1, 0, 0)),   # repeated vertex: a segment
    ((1, 2, 3), (1, 2, 3), (1, 2, 3)),   # a point
])
def test_degenerate_triangles_fall_back_to_segments_and_points(rng, tri):
    a, b, c = (np.array(t, dtype=float) for t in tri)
    pts = rng.normal(size=(200, 3)) * 2
    got = point_triangle_distance(pts, a[None], b[None], c[None])

    def seg(p, s, e):
        d = e - s
        t = np.clip(((p - s) @ d) / max(d @ d, 1e-300), 0, 1) if d @ d > 0 else np.zeros(len(p))
        return np.linalg.norm(p - (s + t[:, None] * d), axis=1)

    want = np.minimum(np.minimum(seg(pts, a, b), seg(pts, b, c)), seg(pts, c, a))
    assert np.all(np.isfinite(got))
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-12)


def test_sphere_is_exact_in_the_band_and_signed_everywhere():
    v, f = icosphere(3, 0.8)
    h, band = 0.05, 0.2
    g = mesh_distance_field(v, f, h, band)
    p = world_points(g)
    d = g.values.ravel()
    inband = np.abs(d) < band * (1 - 1e-6)
    sample = np.random.default_rng(0).choice(np.flatnonzero(inband), 300, replace=False)
    np.testing.assert_allclose(np.abs(d[sample]), brute(v, f, p[sample]), rtol=1e-6, atol=1e-6 * h)
    r = np.linalg.norm(p, axis=1)
    far = np.abs(r - 0.8) > 0.02  # beyond the faceting of the icosphere
    assert np.all(np.sign(d[far]) == np.sign(r[far] - 0.8))
    assert np.all(np.abs(d[~inband]) == np.float32(band))
    assert np.all(np.abs(d[~inband]) <= np.abs(r[~inband] - 0.8) + 0.02)  # a lower bound


def test_far_field_from_the_band_is_a_tight_lower_bound():
    v, f = box_mesh((1.0, 0.6, 0.8), centre=(0.1, -0.2, 0.3))
    h, band = 0.04, 0.1
    lo, hi = v.min(axis=0) - 0.6, v.max(axis=0) + 0.6
    wide = mesh_distance_field(v, f, h, 1.0, bounds=(lo, hi))  # exact everywhere in this grid
    narrow = mesh_distance_field(v, f, h, band, bounds=(lo, hi), far="edt")
    plain = mesh_distance_field(v, f, h, band, bounds=(lo, hi))
    exact, d = wide.values, narrow.values
    inband = np.abs(exact) <= band
    np.testing.assert_allclose(d[inband], exact[inband], rtol=0, atol=1e-6)  # the same up to ties on the surface
    off = np.abs(exact) > 1e-6
    assert np.array_equal(np.sign(d[off]), np.sign(exact[off]))
    out = ~inband
    assert np.all(np.abs(d[out]) <= np.abs(exact[out]) + 1e-6)  # never above the true distance
    assert np.all(np.abs(d[out]) >= band)
    gap = np.abs(exact[out]) - np.abs(d[out])
    assert gap.max() <= np.sqrt(3) * h + 1e-6  # within a cell diagonal of the truth
    assert np.abs(plain.values[out]).max() == np.float32(band)  # the default keeps +-band
    with pytest.raises(ValueError, match="far must be"):
        mesh_distance_field(v, f, h, band, far="nearest")


def test_box_edges_and_corners_are_exact():
    v, f = box_mesh((1.0, 0.6, 0.8), centre=(0.1, -0.2, 0.3))
    g = mesh_distance_field(v, f, 0.04, 0.3)
    p = world_points(g) - np.array([0.1, -0.2, 0.3])
    q = np.abs(p) - np.array([0.5, 0.3, 0.4])
    sd = np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)
    d = g.values.ravel()
    inband = np.abs(sd) <= 0.3 - 1e-9
    np.testing.assert_allclose(d[inband], sd[inband], rtol=1e-6, atol=1e-7)
    assert np.all(np.sign(d[~inband]) == np.sign(sd[~inband]))


def test_flipped_orientation_gives_the_same_field():
    v, f = icosphere(2, 0.7)
    a = mesh_distance_field(v, f, 0.06, 0.25)
    b = mesh_distance_field(v, f[:, ::-1], 0.06, 0.25)
    np.testing.assert_array_equal(a.values, b.values)


def test_unsigned_field_for_an_open_sheet():
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    g = mesh_distance_field(v, [[0, 1, 2, 3]], 0.1, 0.3, signed=False)
    assert g.values.min() >= 0
    s = mesh_distance_field(v, [[0, 1, 2, 3]], 0.1, 0.3)
    assert s.values.min() >= 0  # a sheet has no inside: winding number 0 on both sides
    p = world_points(g)
    inside_xy = (p[:, 0] >= 0) & (p[:, 0] <= 1) & (p[:, 1] >= 0) & (p[:, 1] <= 1)
    d = g.values.ravel()
    near = inside_xy & (np.abs(p[:, 2]) < 0.3)
    np.testing.assert_allclose(d[near], np.abs(p[near, 2]), atol=1e-6)


def test_overlapping_parts_union_and_agree_with_the_winding_number():
    v1, f1 = icosphere(2, 0.5)
    v, f = combine([(v1, f1), (v1 + [0.4, 0, 0], f1)])
    g = mesh_distance_field(v, f, 0.05, 0.15)
    p = world_points(g)
    d = g.values.ravel()
    w = winding_number(Triangles(v, f), p, exact_below=10**9)
    # Away from the surface w is clearly 0, 1 or 2 (voxels exactly on it have d = 0).
    sure = (np.abs(np.abs(w) - 0.5) > 0.2) & (d != 0)
    assert np.all((d[sure] < 0) == (np.abs(w[sure]) > 0.5))
    assert (w > 1.5).any()  # the overlap really is counted twice


def test_teapot_sign_agrees_with_the_winding_number():
    v, f = read_mesh(dataset("meshes", "utah_teapot.obj"))
    g = mesh_distance_field(v, f, 0.12, 0.36)
    p = world_points(g)
    d = g.values.ravel()
    inband = np.abs(d) < 0.36 * (1 - 1e-6)
    s = np.flatnonzero(inband & (np.abs(d) > 0.06))  # every band voxel half a cell out
    w = winding_number(Triangles(v, f), p[s], exact_below=10**9)
    clear = np.abs(np.abs(w) - 0.5) > 0.1
    assert clear.mean() > 0.99
    # Near the open rim the shortcut w_t - side/2 is off; those voxels ask w themselves.
    agree = (d[s][clear] < 0) == (np.abs(w[clear]) > 0.5)
    assert agree.mean() > 0.9995


def test_several_meshes_from_datasets_are_exact_on_samples():
    for name, h in (("dodecahedron.off", 0.12), ("suzanne.obj", 0.06)):
        v, f = read_mesh(dataset("meshes", name))
        band = 3 * h
        g = mesh_distance_field(v, f, h, band)
        d = g.values.ravel()
        inband = np.flatnonzero(np.abs(d) < band * (1 - 1e-6))
        s = np.random.default_rng(2).choice(inband, min(200, inband.size), replace=False)
        np.testing.assert_allclose(np.abs(d[s]), brute(v, f, world_points(g)[s]), rtol=1e-6, atol=1e-7)


def test_the_papers_voxel_route_agrees_to_a_voxel():
    v, f = read_mesh(dataset("meshes", "dodecahedron.off"))
    h, band = 0.1, 0.4
    g = mesh_distance_field(v, f, h, band)
    solid = voxelize(v, f, h, band)
    assert solid.shape == g.shape and solid.values.any()
    d = distance_field(solid.values, spacing=solid.spacing)  # the voxel route: surface = voxel centres
    inband = np.abs(g.values) < band * (1 - 1e-6)
    err = np.abs(d[inband] - g.values[inband])
    assert err.max() <= np.sqrt(3) * h + 1e-6  # the voxel route is off by up to a voxel diagonal
    assert err.mean() > 0.01 * h  # ... and measurably so: the exact mesh field is better


def test_triangulate_polygons():
    t = triangulate([[0, 1, 2, 3, 4], [4, 5, 6]])
    assert t.tolist() == [[0, 1, 2], [0, 2, 3], [0, 3, 4], [4, 5, 6]]
    assert triangulate(np.array([[0, 1, 2, 3]])).tolist() == [[0, 1, 2], [0, 2, 3]]


@pytest.mark.parametrize("v, f, words", [
    (np.array([[0, 0, np.nan], [1, 0, 0], [0, 1, 0]]), [[0, 1, 2]], "finite"),
    (np.array([[0, 0, np.inf], [1, 0, 0], [0, 1, 0]]), [[0, 1, 2]], "finite"),
    (np.zeros((3, 3)), [[0, 1, 3]], r"\[0, 2\]"),
    (np.zeros((3, 3)), [[0, -1, 2]], r"\[0, 2\]"),
    (np.zeros((0, 3)), np.zeros((0, 3), int), "empty"),
    (np.zeros((3, 3)), np.zeros((0, 3), int), "empty"),
    (np.zeros((3, 2)), [[0, 1, 2]], r"\(n, 3\)"),
])
def test_bad_meshes_are_refused_clearly(v, f, words):
    with pytest.raises(ValueError, match=words):
        mesh_distance_field(v, f, 0.1, 0.3)


def test_bad_grid_settings_are_refused_clearly():
    v, f = box_mesh()
    with pytest.raises(ValueError, match="voxel_size"):
        mesh_distance_field(v, f, 0.0, 0.3)
    with pytest.raises(ValueError, match="band"):
        mesh_distance_field(v, f, 0.1, -1)
    with pytest.raises(ValueError, match=r"GiB.*larger voxel_size"):
        mesh_distance_field(v, f, 1e-4, 0.3)


def test_mesh_files_in_every_supported_format(tmp_path):
    trimesh = pytest.importorskip("trimesh")
    v, f = icosphere(1, 1.0)
    m = trimesh.Trimesh(v, f, process=False)
    for ext in ("obj", "off", "stl", "ply"):
        path = tmp_path / f"s.{ext}"
        m.export(path)
        rv, rf = read_mesh(path)
        tri = rv[rf]
        assert rf.shape == f.shape
        np.testing.assert_allclose(np.sort(tri.reshape(-1, 3), axis=0), np.sort(v[f].reshape(-1, 3), axis=0),
                                   atol=1e-5)  # same triangles (STL stores float32, unwelded)


def test_fast_winding_numbers_stay_near_the_exact_sum():
    v, f = icosphere(4, 0.8)  # 5120 faces: the tree of clusters
    tri = Triangles(v, f)
    rng = np.random.default_rng(3)
    p = rng.uniform(-1.2, 1.2, (3000, 3))
    r = np.linalg.norm(p, axis=1)
    p = p[np.abs(r - 0.8) > 0.02]
    w = winding_number(tri, p)
    np.testing.assert_allclose(w, np.linalg.norm(p, axis=1) < 0.8, atol=0.06)
    v, f = read_mesh(dataset("meshes", "utah_teapot.obj"))  # open: w takes any value
    tri = Triangles(v, f)
    q = np.r_[rng.uniform(v.min(axis=0), v.max(axis=0), (500, 3)), tri.centroid[::20]]
    ex = np.r_[np.full(500, -1), np.arange(len(f))[::20]]
    np.testing.assert_allclose(winding_number(tri, q, ex), winding_number(tri, q, ex, exact_below=10**9), atol=0.06)


def test_sign_propagation_takes_the_city_block_nearest_seed():
    from core.field.mesh.topology import propagate_sign as _propagate_sign
    rng = np.random.default_rng(4)
    seeded = rng.random((30, 20, 25)) < 0.05
    inside = rng.random(seeded.shape) < 0.5
    got = _propagate_sign(inside, seeded)
    seeds = np.argwhere(seeded)
    d = np.abs(np.indices(seeded.shape).reshape(3, -1).T[:, None, :] - seeds[None]).sum(axis=2)
    key = 2 * d + inside[tuple(seeds.T)][None]  # nearest first; ties go outside (bit 0)
    np.testing.assert_array_equal(got.ravel(), (key.min(axis=1) & 1).astype(bool))


def _l_prism():
    """An L-shaped prism (a sharp solid with a concave edge): 12 vertices, 20 triangles."""
    ring = np.array([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)], dtype=np.float64)
    v = np.concatenate([np.c_[ring, np.zeros(6)], np.c_[ring, np.ones(6)]])
    caps = [(0, 2, 1), (0, 3, 2), (0, 5, 3), (3, 5, 4)]  # the L as four triangles, facing down
    f = caps + [(a + 6, c + 6, b + 6) for a, b, c in caps]
    for i in range(6):
        j = (i + 1) % 6
        f += [(i, j, j + 6), (i, j + 6, i + 6)]
    return v, np.array(f)


def _unwelded(v, f):
    """Every triangle with its own three vertices, as CAD tools write STL."""
    return v[f].reshape(-1, 3), np.arange(3 * len(f)).reshape(-1, 3)


def _wrong_signs(v, f, h, band):
    g = mesh_distance_field(v, f, h, band)
    p = world_points(g)
    d = g.values.ravel()
    w = winding_number(Triangles(v, f), p, exact_below=10**9)
    sure = (np.abs(np.abs(w) - 0.5) > 0.1) & (np.abs(d) > 1e-9)
    return int(np.count_nonzero((d[sure] < 0) != (np.abs(w[sure]) > 0.5))), int(sure.sum())


def _soup(seed, boxes=8, strays=12):
    """Overlapping boxes, every triangle with its own vertices, and large stray triangles."""
    rng = np.random.default_rng(seed)
    parts = [box_mesh(rng.uniform(0.3, 2.0, 3), rng.uniform(-1, 1, 3)) for _ in range(boxes)]
    tris = np.concatenate([v[f] for v, f in parts] + [rng.uniform(-2, 2, (strays, 3, 3))])
    return tris.reshape(-1, 3), np.arange(3 * len(tris)).reshape(-1, 3)


def test_a_part_resting_slightly_inside_another_keeps_its_signs():
    """A sphere whose bottom pole sinks 0.01 into a box (the pawn's head in its neck): the
    pole's fan is cut near its corner while every centroid sees a clean 1/2, and voxels
    in the box just under the pole have the sphere as their nearest part."""
    sv, sf = icosphere(2, 1.0)
    bv, bf = box_mesh((4.0, 4.0, 2.01), (0.0, 0.0, -1.995))  # top at z = -0.99
    v, f = combine([(sv, sf), (bv, bf)])
    bad, total = _wrong_signs(v, f, 0.05, 0.3)
    assert total > 10_000 and bad == 0


@pytest.mark.parametrize("seed", [3, 4])
def test_soup_signs_follow_the_exact_winding_number(seed):
    """Stray triangles' open rims shift the winding number near faces that are not rims
    themselves (their centroids see 1.47 or 1.57, not 1.5): such faces must ask too."""
    v, f = _soup(seed)
    bad, total = _wrong_signs(v, f, 0.08, 0.4)
    assert total > 10_000 and bad == 0


@pytest.mark.parametrize("solid", ["box", "l_prism", "tetrahedron"])
def test_sign_does_not_depend_on_how_vertices_are_shared(solid):
    """Unwelded sharp solids (the L-prism gave 1.1 % wrong signs when edges were keyed by
    index) against the exact winding number, on every voxel of the grid."""
    if solid == "box":
        v, f = box_mesh((1.0, 0.7, 0.5))
    elif solid == "l_prism":
        v, f = _l_prism()
    else:
        v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=np.float64)
        f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    assert _wrong_signs(v, f, 0.05, 0.3)[0] == 0
    bad, total = _wrong_signs(*_unwelded(v, f), 0.05, 0.3)
    assert total > 1000 and bad == 0


def test_weld_tolerance_merges_vertices_that_nearly_coincide():
    from core.field.mesh.distance import snap, weld
    v, f = _unwelded(*_l_prism())
    jitter = v + np.random.default_rng(0).uniform(-1e-7, 1e-7, v.shape)
    assert len(np.unique(weld(jitter, f))) == len(v)  # exact: nothing merges
    snapped = snap(jitter, 1e-4)
    assert len(np.unique(weld(snapped, f))) == 12 and np.abs(snapped - v).max() < 2e-7
    g = mesh_distance_field(jitter, f, 0.05, 0.3, weld_tolerance=1e-4)
    w = winding_number(Triangles(jitter, f), world_points(g), exact_below=10**9)
    d = g.values.ravel()
    sure = (np.abs(np.abs(w) - 0.5) > 0.1) & (np.abs(d) > 1e-6)  # voxels on a face: either sign
    assert np.all((d[sure] < 0) == (np.abs(w[sure]) > 0.5))
    # Without the tolerance the soup stays a soup, but its exact winding number is the
    # prism's off the 1e-7 gaps, and so are its signs.
    bad, total = _wrong_signs(jitter, f, 0.05, 0.3)
    assert total > 1000 and bad == 0


def _write_binary_stl(path, v, f):
    tri = v[f].astype(np.float32)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]).astype(np.float32)
    rec = np.zeros(len(f), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    rec["n"], rec["v"] = n, tri
    with open(path, "wb") as fh:
        fh.write(b"\0" * 80 + np.uint32(len(f)).tobytes() + rec.tobytes())


@pytest.mark.parametrize("name", ["dodecahedron.off", "suzanne.obj", "spot.obj", "chess_pawn.obj",
                                  "utah_teapot.obj"])
def test_shared_meshes_round_tripped_through_stl_keep_their_fields(tmp_path, name):
    """Written as binary STL (float32, every triangle its own vertices) and read back, each
    shared mesh gives the field of the same float32 mesh with shared vertices, signs and
    all (before welding, the pawn and Suzanne lost signs near sharp edges)."""
    v, f = read_mesh(dataset("meshes", name))
    _write_binary_stl(tmp_path / "m.stl", v, f)
    sv, sf = read_mesh(tmp_path / "m.stl")
    assert len(sv) == 3 * len(sf)  # unwelded, as CAD tools write it
    h = float((sv.max(axis=0) - sv.min(axis=0)).max()) / 40
    shared = mesh_distance_field(v.astype(np.float32).astype(np.float64), f, h, 3 * h)
    soup = mesh_distance_field(sv, sf, h, 3 * h)
    assert np.array_equal(np.sign(shared.values), np.sign(soup.values))
    np.testing.assert_allclose(np.abs(soup.values), np.abs(shared.values), atol=1e-5 * h)


def _lattice_case(v, f, n=24):
    """A closed mesh in index units on an n^3 lattice: every point's crossing count, and
    the exact winding number's whole value where it is clear of the surface."""
    from core.field.mesh.winding import lattice_winding_grid
    zyx = np.indices((n, n, n)).reshape(3, -1).T
    p = zyx[:, ::-1].astype(np.float64)
    got = lattice_winding_grid(v, f, (n, n, n)).ravel()
    exact = winding_number(Triangles(v, f), p, exact_below=10**9)
    clear = np.abs(brute(v, f, p)) > 1e-6  # points on the surface may go either way
    return got, exact, clear


@pytest.mark.parametrize("case", ["aligned box", "rotated box", "lattice octahedron", "icosphere", "two boxes",
                                  "inward"])
def test_crossing_counts_are_the_whole_winding_number_of_closed_surfaces(case):
    """Lines through edges and vertices (a box and an octahedron with corners on the lattice,
    faces seen edge-on), curved and overlapping closed surfaces, inward faces."""
    if case == "aligned box":
        v, f = box_mesh((8.0, 6.0, 4.0), (12.0, 11.0, 10.0))
    elif case == "rotated box":
        v, f = box_mesh((9.0, 7.0, 5.0), (0.0, 0.0, 0.0))
        a, b = 0.61, 0.37
        R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]) @ \
            np.array([[1, 0, 0], [0, np.cos(b), -np.sin(b)], [0, np.sin(b), np.cos(b)]])
        v = v @ R.T + 11.5
    elif case == "lattice octahedron":
        v = np.array([[6, 12, 12], [18, 12, 12], [12, 6, 12], [12, 18, 12], [12, 12, 6], [12, 12, 18]], float)
        f = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    elif case == "icosphere":
        v, f = icosphere(2, 8.3)
        v = v + 11.7
    elif case == "two boxes":
        v, f = combine([box_mesh((10.0, 6.0, 6.0), (10.0, 11.0, 11.0)), box_mesh((6.0, 10.0, 6.0), (12.0, 12.0, 12.0))])
    else:
        v, f = box_mesh((8.0, 6.0, 4.0), (12.0, 11.0, 10.0))
        f = f[:, ::-1]
    got, exact, clear = _lattice_case(v, f)
    assert clear.sum() > 10_000 and np.array_equal(got[clear], np.round(exact[clear]))
    assert np.abs(exact[clear] - np.round(exact[clear])).max() < 1e-6  # whole numbers indeed
    if case == "two boxes":
        assert (got == 2).sum() > 100
    if case == "inward":
        assert (got == -1).sum() > 100


@pytest.mark.parametrize("pairs", [1 << 17, 100])  # one chunk; chunks shorter than a run
def test_winding_on_lines_is_the_exact_sum_on_runs_and_lone_points(pairs, monkeypatch):
    import core.field.mesh.winding
    from core.field.mesh.winding import winding_on_lines
    monkeypatch.setattr(core.field.mesh.winding, "_PAIRS", pairs)
    rng = np.random.default_rng(4)
    v = rng.uniform(-1, 1, (30, 3))
    f = rng.integers(0, 30, (25, 3))
    tri = Triangles(v, f)
    # lattice lines of several lengths along x, a lone point, and a line through a corner
    ys, zs = rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6)
    lines = [np.c_[np.linspace(-1.2, 1.2, n), np.full(n, y), np.full(n, z)] for n, y, z in zip([1, 2, 7, 40, 3, 90], ys, zs)]
    lines.append(np.c_[np.linspace(-1, 1, 11), np.full(11, v[0, 1]), np.full(11, v[0, 2])])
    p = np.concatenate(lines)
    np.testing.assert_allclose(winding_on_lines(tri, p), winding_number(tri, p, exact_below=10**9), atol=1e-11)


def test_a_small_box_poking_through_the_middle_of_a_large_face():
    # The small box crosses the large triangle away from its centroid, corners and edge
    # midpoints, where a winding-number probe would not see the cut; voxels inside the small
    # box just above the large face, nearest to it, are inside.
    vb, fb = box_mesh((4.0, 4.0, 4.0))
    vs, fs = box_mesh((0.5, 0.5, 0.6), (-1.0, -1.3, 2.0))
    v, f = combine([(vb, fb), (vs, fs)])
    bad, total = _wrong_signs(v, f, 0.05, 0.3)
    assert total > 10000 and bad == 0


def _bumpy_open_sphere(sub):
    """Faces smaller than the voxels below, bumps, and two holes: patches, rims and caps."""
    v, f = icosphere(sub, 1.0)
    x, y, z = v.T
    v = v * (1 + 0.08 * np.sin(5 * x + 1) * np.cos(4 * y))[:, None]
    c = v[f].mean(axis=1)
    keep = (c[:, 2] > -0.7) & (np.linalg.norm(c - [0.9, 0.3, 0.0], axis=1) > 0.25)
    return v, f[keep]


@pytest.mark.parametrize("closed", [True, False])
def test_faces_smaller_than_voxels_are_exact_and_signed_on_every_band_voxel(closed):
    """Patches of small faces (and, on the open sphere, rim faces with their own regions)
    against brute force over every face at every band voxel, and the sign against the
    exact winding number."""
    from core.field.mesh import patches
    from core.field.mesh.sign import edges
    from core.field.mesh.topology import weld
    v, f = icosphere(4, 1.0) if closed else _bumpy_open_sphere(4)
    h = 0.17  # edges are about 0.08
    g = mesh_distance_field(v, f, h, 3 * h)
    fw = weld(v, f)
    _, fwd, back, inv = edges(fw)
    soft = patches.soft_faces(Triangles(v, f), fw, fwd, back, inv, h)
    assert soft.mean() > (0.99 if closed else 0.8) and (closed or not soft.all())
    p = world_points(g)
    d = g.values.ravel().astype(np.float64)
    band = np.flatnonzero(np.abs(d) < 3 * h * (1 - 1e-6))
    assert band.size > 2000
    truth = brute(v, f, p[band])
    np.testing.assert_allclose(np.abs(d[band]), truth, rtol=2e-7, atol=1e-12)
    w = winding_number(Triangles(v, f), p[band], exact_below=10**9)
    clear = truth > 1e-6
    assert np.array_equal((d[band] < 0)[clear], (np.abs(w) > 0.5)[clear])
    if not closed:
        assert ((np.abs(w) > 0.5) & (np.abs(w) < 0.9)).any()  # the holes' caps mattered


def test_a_soup_of_thousands_of_loose_faces_is_signed_by_its_winding_number():
    """Every face its own vertices, jittered so that none weld: 1280 loose faces, each its
    own cap (more pieces than the bounds serve), against the exact winding number."""
    v, f = icosphere(3, 1.0)
    rng = np.random.default_rng(0)
    vs = (v[f] + rng.uniform(-1e-7, 1e-7, (len(f), 3, 3))).reshape(-1, 3)
    fs = np.arange(len(vs)).reshape(-1, 3)
    g = mesh_distance_field(vs, fs, 0.08, 0.24)
    p, d = world_points(g), g.values.ravel()
    s = rng.choice(np.flatnonzero(np.abs(d) > 0.04), 3000, replace=False)
    w = winding_number(Triangles(vs, fs), p[s], exact_below=10**9)
    assert np.array_equal(d[s] < 0, np.abs(w) > 0.5)


def test_cap_face_bounds_hold_over_their_boxes_and_see_an_edge_on_cap_as_thin():
    """``_face_bounds``: no point of a box has the triangles' summed |w| above its bound
    (boxes crossing the plane, touching the fan, beside and over it), and a box beside a flat
    fan, level with it, gets a small fraction of the area bound."""
    from core.field.mesh.sign import _face_bounds
    from core.field.mesh.winding import solid_angle
    rng = np.random.default_rng(4)
    ring = np.linspace(0, 2 * np.pi, 41)[:-1]
    rim = np.column_stack([np.cos(ring), np.sin(ring), 0.05 * np.sin(3 * ring)])
    fan = np.stack([np.full_like(rim, [0.01, 0.02, 0.0]), rim, np.roll(rim, -1, axis=0)], axis=1)  # (40, 3, 3)
    area = 0.5 * np.linalg.norm(np.cross(fan[:, 1] - fan[:, 0], fan[:, 2] - fan[:, 0]), axis=1)
    lo = rng.uniform(-2.5, 2.5, (300, 3))
    hi = lo + rng.uniform(0.01, 0.6, (300, 3))
    bound = _face_bounds(fan, area, lo, hi)
    tri = Triangles(fan.reshape(-1, 3), np.arange(120).reshape(-1, 3))
    ids = np.arange(len(fan))
    for k in range(len(lo)):
        p = lo[k] + rng.random((40, 3)) * (hi[k] - lo[k])
        w = np.abs(solid_angle(tri, ids, p[:, None, :])) / (4 * np.pi)  # (points, faces)
        assert w.sum(axis=1).max() <= bound[k]
    assert (bound < 0.5).mean() > 0.3  # not a trivial bound
    b_lo, b_hi = np.array([1.6, -0.2, -0.1]), np.array([1.9, 0.1, 0.1])
    beside = _face_bounds(fan, area, b_lo[None], b_hi[None])[0]
    gap = np.maximum(np.maximum(fan.min(axis=1) - b_hi, b_lo - fan.max(axis=1)), 0.0)
    by_area = np.minimum(area / (4 * np.pi * np.einsum("ij,ij->i", gap, gap)), 0.5).sum()  # face by face
    assert beside < 0.35 * by_area


def test_a_large_holes_cap_in_wedges_signs_as_the_exact_winding_number(monkeypatch):
    """A hole of some 160 rim edges: its cap is cut into wedges (each within the hole's own
    cap, no more pieces than allowed), the field is the one with the cap whole, and where
    the caps decide a sign (a field built as if they never mattered differs there) it is
    the exact winding number's, as on a sample of the band."""
    from core.field.mesh import sign
    v, f = icosphere(5, 1.0)
    x, y, z = v.T
    v = v * (1 + 0.06 * np.sin(5 * x + 1) * np.cos(4 * y))[:, None]
    c = v[f].mean(axis=1)
    f = f[(c[:, 2] > -0.6) & (np.linalg.norm(c - [0.8, 0.5, 0.3], axis=1) > 0.2)]
    cuts = []
    real = sign._wedges

    def watched(cap, piece, most):
        out = real(cap, piece, most)
        cuts.append((piece, out, most))
        return out
    monkeypatch.setattr(sign, "_wedges", watched)
    h = 0.06
    g = mesh_distance_field(v, f, h, 3 * h)
    piece, wedge, most = cuts[0]
    assert wedge.max() + 1 <= most and np.bincount(piece).max() > 4 * sign.WEDGE
    assert wedge.max() > piece.max() + 2  # the large hole's cap was cut
    for j in np.unique(wedge):  # a wedge never spans two holes
        assert np.unique(piece[wedge == j]).size == 1
    monkeypatch.setattr(sign, "_wedges", lambda cap, piece, most: piece)
    assert np.array_equal(g.values, mesh_distance_field(v, f, h, 3 * h).values)
    monkeypatch.setattr(sign, "_cap_bound", lambda cap, piece, grid, flat, block=4: (
        np.zeros((1, int(piece.max()) + 1), np.float32), np.zeros(len(flat), np.int64)))
    blind = mesh_distance_field(v, f, h, 3 * h).values.ravel()
    p, d = world_points(g), g.values.ravel()
    decided = np.flatnonzero((np.sign(blind) != np.sign(d)) & (np.abs(d) < 3 * h * (1 - 1e-6)))  # in the band
    assert decided.size > 5
    rng = np.random.default_rng(1)
    s = np.r_[decided, rng.choice(np.flatnonzero(np.abs(d) < 3 * h * (1 - 1e-6)), 2000, replace=False)]
    s = s[np.abs(d[s]) > 1e-3 * h]  # on the surface either sign is right
    w = winding_number(Triangles(v, f), p[s], exact_below=10**9)
    assert np.array_equal(d[s] < 0, np.abs(w) > 0.5)


@pytest.mark.parametrize("size,below", [(1, 3), (7, 5), (1000, 30), (100_000, 10 ** 6), (50, 1 << 60)])
def test_edge_keys_unique_as_numpy_gives_them_packed_or_not(size, below):
    """The edges' unique keys and inverse: packed with their positions into one sort where
    they fit in 63 bits, a stable argsort where not (the last case); either way as np.unique,
    and the order sorts the keys with ties in their first order."""
    from core.field.mesh.columns import unique_inverse
    keys = np.random.default_rng(size).integers(0, below, size)
    got, inv = unique_inverse(keys, below)
    want, want_inv = np.unique(keys, return_inverse=True)
    assert np.array_equal(got, want) and np.array_equal(inv, want_inv.reshape(-1))
    from core.field.mesh.columns import sort_order
    s, order = sort_order(keys, below)
    assert np.array_equal(s, keys[order]) and np.array_equal(order, np.argsort(keys, kind="stable"))


def test_weld_groups_vertices_by_position_exactly_on_both_paths():
    """Welded input (no two positions alike: its own indices kept) and input with repeats
    (a soup's corners, -0.0 beside 0.0, a repeat in one coordinate's last bit apart): the
    groups are the positions' partition either way."""
    from core.field.mesh.topology import _groups
    rng = np.random.default_rng(3)
    v = rng.normal(size=(5000, 3))
    assert np.array_equal(_groups(v), np.arange(len(v)))
    near = v[:10].copy()
    near[:, 1] = np.nextafter(near[:, 1], np.inf)  # one bit apart: distinct positions
    zeros = np.array([[0.0, 1.0, 2.0], [-0.0, 1.0, 2.0]])
    w = np.concatenate([v, v[rng.integers(0, len(v), 2000)], near, zeros])
    g = _groups(w)
    _, want = np.unique(w + 0.0, axis=0, return_inverse=True)
    want = want.reshape(-1)
    # the same partition: each group of one maps to one of the other and back
    assert len(np.unique(g)) == len(np.unique(want)) == len(np.unique(np.stack([g, want]), axis=1).T)
    assert g[-1] == g[-2] and len(np.unique(g[:len(v)])) == len(v)
