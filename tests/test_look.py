"""The look floors (core.look) on a small object, so a change cannot silently swallow it."""
import numpy as np
import pytest

from core.fields import feature_size, load_source
from core.look import measure, object_camera
from core.scene import FieldCache, render
from core.shapes import box_mesh, icosphere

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
    drip = bare.copy()
    drip[15:18, 8:10] = 1
    assert measure(drip, bare, "melt")["below"] > measure(drip, bare, "melt")["above"]


def test_feature_size_follows_thickness_not_length():
    v, f = icosphere(3, 1.0)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    area = np.linalg.norm(np.cross(b - a, c - a), axis=1).sum() / 2
    vol = np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6
    assert feature_size(vol, area) == pytest.approx(2.0, rel=0.02)  # a ball: its diameter
    long = {"type": "mesh", "vertices": box_mesh((0.2, 0.2, 4.0))[0], "faces": box_mesh()[1]}
    cube = {"type": "mesh", "vertices": box_mesh((0.2, 0.2, 0.2))[0], "faces": box_mesh()[1]}
    u_long, u_cube = load_source(long)[4], load_source(cube)[4]
    assert u_cube == pytest.approx(0.2) and u_long < 1.6 * u_cube  # a rod 20 times longer: barely more
