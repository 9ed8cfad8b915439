"""The look floors (bench/look_measures) on a small object, so a change cannot silently swallow it."""
import numpy as np
import pytest
from conftest import raw_ball

from core.field.sources import feature_size, load_source
from bench.look_measures import measure, object_camera
from core.scene import FieldCache, render
from core.field.shapes import box_mesh, icosphere

SRC = {"type": "shape", "name": "dodecahedron"}
CACHE = FieldCache(capacity=4)


def _pair(preset, size=64):
    _, _, lo, hi, _ = load_source(SRC)
    base = {"source": SRC, "camera": object_camera(lo, hi), "field": {"resolution": 48},
            "image": {"width": size, "height": size, "background": None}}
    thin = 1e-3 * float((hi - lo).max())
    bare, _ = render({**base, "texture": {"chain": []}, "r_inner": -thin, "r_outer": thin}, cache=CACHE)
    img, _ = render({**base, "texture": {"preset": preset}}, cache=CACHE)
    return img, bare


@pytest.mark.parametrize("preset", ["noise", "fractal", "camouflage", "melt", "fire", "melting_fire"])
def test_preset_meets_its_floor_on_a_small_object(preset):
    m = measure(*_pair(preset), preset)
    assert m["met"], m


def test_the_measures_on_known_silhouettes():
    bare = np.zeros((20, 20, 4))
    bare[5:15, 8:12] = 1  # a 4-wide, 10-tall bar
    flame = bare.copy()
    flame[2:5, 9:11] = 1  # rises 3 rows above the top, 2 wide
    m = measure(flame, bare, "fire")
    assert m["rise"] == pytest.approx(0.3) and m["above"] == pytest.approx(6 / 40) and m["below"] == 0
    assert m["iou"] == pytest.approx(40 / 46) and m["light_up"] > m["light_down"] == 0
    assert m["width_ratio"] == pytest.approx(1.0) and m["met"]
    holed = bare.copy()
    holed[8:10, 9:11] = 0  # a hole inside is not outline
    assert measure(holed, bare)["outline"] == 1.0
    drip = bare.copy()
    drip[15:18, 8:10] = 1
    assert measure(drip, bare, "melt")["below"] > measure(drip, bare, "melt")["above"]


def test_feature_size_follows_thickness_not_length():
    v, f = icosphere(3, 1.0)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    area = np.linalg.norm(np.cross(b - a, c - a), axis=1).sum() / 2
    vol = np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6
    assert feature_size(vol, area) == pytest.approx(2.0, rel=0.02)  # a ball: its diameter
    rod = {"type": "mesh", "vertices": box_mesh((0.2, 0.2, 4.0))[0], "faces": box_mesh()[1]}
    ball = {"type": "mesh", "vertices": icosphere(3, 2.0)[0], "faces": icosphere(3, 2.0)[1]}
    u_rod, u_ball = load_source(rod)[4], load_source(ball)[4]
    # A rod as long as the ball is wide, but 20 times thinner: much finer texture.
    assert u_ball == pytest.approx(4.0, rel=0.02) and u_rod < 0.25 * u_ball
    # t = 6V/A = 0.293 and e = sqrt(A/pi) = 1.022 for the rod, written out.
    assert u_rod == pytest.approx(np.sqrt(6 * 0.16 / 3.28 * np.sqrt(3.28 / np.pi)), rel=1e-9)
    assert feature_size(0.0, np.pi) == pytest.approx(0.2)  # a sheet of area pi: the floor


def test_obj_files_turn_z_up_as_blender_reads_them(tmp_path):
    from core.field.io import read_mesh
    obj = tmp_path / "t.obj"
    obj.write_text("v 1 2 3\nv 4 5 6\nv 7 8 10\nf 1 2 3\n")
    v, f = read_mesh(obj)  # Blender's importer: forward -Z, up Y, so (x, y, z) -> (x, -z, y)
    np.testing.assert_array_equal(v, [[1, -3, 2], [4, -6, 5], [7, -10, 8]])
    np.testing.assert_array_equal(read_mesh(obj, up="z")[0], [[1, 2, 3], [4, 5, 6], [7, 8, 10]])
    with pytest.raises(ValueError, match="up must be one of"):
        read_mesh(obj, up="x")
    # A right-handed turn, not a mirror: the face's normal turns with it.
    n = np.cross(v[1] - v[0], v[2] - v[0])
    raw = read_mesh(obj, up="z")[0]
    n0 = np.cross(raw[1] - raw[0], raw[2] - raw[0])
    np.testing.assert_allclose(n, [n0[0], -n0[2], n0[1]])


def test_a_scan_with_its_head_at_minus_z_is_turned_not_mirrored(tmp_path):
    from core.field.grid import Grid
    from core.field.io import write_nrrd
    vals = np.zeros((6, 5, 4), np.float32)
    vals[0, 0, 0] = vals[0, 0, 3] = 1  # two voxels at the lowest z and y, x = 0 and 3
    path = tmp_path / "v.nrrd"
    write_nrrd(path, Grid(vals, (2.0, 1.0, 1.0), (0.0, 0.0, 0.0)))
    kind, g, lo, hi, _ = load_source({"type": "volume", "path": str(path), "threshold": 0.5, "up": "-z"})
    assert g.values[5, 4, 0] == 1 and g.values[5, 4, 3] == 1 and g.values.sum() == 2  # x kept: no mirror
    np.testing.assert_allclose(lo, [0, 4, 10])
    np.testing.assert_allclose(hi, [3, 4, 10])


def test_the_field_grows_a_scan_only_where_the_texture_reaches():
    from core.field.build import reach, room_for
    from core.field.grid import Grid
    from core.description.schema import validate
    s = validate({"texture": {"preset": "fire"}, "r_outer": 0.1})
    needs = reach(s, 1.0)
    below, above = np.array(needs[3]), np.array(needs[4])
    assert np.allclose(below, 0.1) and np.allclose(above[:2], 0.1) and above[2] > 0.5  # flames go up
    vol = Grid(np.arange(27, dtype=np.float32).reshape(3, 3, 3) + 5, (1.0, 1.0, 1.0), (0.0, 0.0, 0.0))
    grown = room_for(vol, np.array([0.0, 0.0, 0.0]), np.array([2.0, 2.0, 4.5]))
    assert grown.shape == (6, 3, 3) and np.array_equal(grown.origin, vol.origin)  # only z, only above
    assert np.all(grown.values[3:] == 5) and np.array_equal(grown.values[:3], vol.values)  # background
    assert room_for(vol, np.zeros(3), np.full(3, 2.0)) is vol


def test_fur_strands_do_not_depend_on_the_fields_voxel_size():
    """Strands are evaluated from their roots, not stored in the field: a field whose voxels
    are ten times a strand's width still gives a furry outline."""
    outlines = []
    for res in (24, 48):
        _, _, lo, hi, _ = load_source(SRC)
        base = {"source": SRC, "camera": object_camera(lo, hi), "field": {"resolution": res},
                "image": {"width": 96, "height": 96, "background": None}}
        thin = 1e-3 * float((hi - lo).max())
        bare, _ = render({**base, "texture": {"chain": []}, "r_inner": -thin, "r_outer": thin}, cache=CACHE)
        img, info = render({**base, "texture": {"preset": "fur"}}, cache=CACHE)
        m = measure(img, bare, "fur")
        assert m["met"], (res, m)
        outlines.append(m["outline"])
    assert abs(outlines[0] - outlines[1]) < 0.25 * outlines[1]


def test_a_volume_keeps_its_voxels_unless_the_field_asks_for_others(tmp_path):
    """Field resolution and voxel size resample a scan to cubic voxels (an anisotropic one
    included); without them the scan's own voxels serve."""
    from core.field.build import build_field
    from core.description.schema import validate
    h = np.array([2.0, 1.0, 1.0])  # z, y, x
    src = raw_ball(tmp_path / "b.raw", h, 32, 9)
    own = build_field(validate({"source": src, "texture": {"preset": "noise"}}))
    assert np.allclose(own.grid.spacing, h)
    for field, voxel in (({"voxel_size": 0.5}, 0.5), ({"resolution": 40}, 31 / 40)):
        f = build_field(validate({"source": src, "texture": {"preset": "noise"}, "field": field}))
        assert np.allclose(f.grid.spacing, voxel)
        # The resampled ball's field: the distance to a sphere of radius 9, to about a voxel.
        p = f.grid.index_to_world(np.indices(f.grid.shape).reshape(3, -1).T)
        d = f.grid.values.ravel()
        r = np.linalg.norm(p - 16, axis=1) - 9
        near = (np.abs(r) < 2) & (np.abs(d) < np.abs(d).max())  # within the exact band
        assert near.sum() > 500
        # Surface voxels of a thresholded ball: a voxel, plus the scan's own 2-unit steps in z.
        assert np.abs(d[near] - r[near]).max() < voxel + 1.0
