"""Several objects in one scene (core.description.objects, core.render.compose): each its own
field, texture and unit; one march, in depth order where apart and summed where they overlap."""
import numpy as np
import pytest

from core.__main__ import _parser, _scene
from core.description.objects import split
from core.render.compose import clusters, mixed
from core.scene import FieldCache, bake, medium, objects, render, render_frames, validate

SMALL = {"width": 48, "height": 36, "background": None}
FRONT = {"type": "orthographic", "position": [0, -10, 0], "target": [0, 0, 0], "up": [0, 0, 1], "size": 6}


def shape(kind, at, preset, **more):
    return {"source": {"type": "shape", "name": kind, "translate": list(at)}, "texture": {"preset": preset},
            "field": {"resolution": 32}, **more}


def premultiplied(img):
    return np.concatenate([img[..., :3] * img[..., 3:], img[..., 3:]], axis=2).astype(np.float64)


def test_a_one_object_scene_is_a_list_of_one_and_renders_the_same_bits():
    one = {"source": {"type": "shape", "name": "dodecahedron"}, "texture": {"preset": "noise"},
           "field": {"resolution": 32}, "image": SMALL}
    listed = {"objects": [{k: one[k] for k in ("source", "texture", "field")}], "image": SMALL}
    a, ia = render(one)
    b, ib = render(listed)
    assert np.array_equal(a, b) and ia["samples"] == ib["samples"]
    assert ib["objects"][0]["name"] == "object 0" and ib["grid"] == ia["grid"]


def test_each_object_has_its_own_field_and_unit_so_a_far_object_changes_nothing():
    """The issue's case: a cube far away and out of view once coarsened Suzanne's flames;
    now her image is the same bit for bit, and her field is hers alone."""
    cam = {"position": [0, -6, 1], "target": [0, 0, 0], "fov": 40}
    near = shape("dodecahedron", (0, 0, 0), "fire")
    far = shape("box", (30, 0, 0), "fur")
    alone, ia = render({"objects": [near], "camera": cam, "image": SMALL})
    both, ib = render({"objects": [near, far], "camera": cam, "image": SMALL})
    assert np.array_equal(alone, both)
    assert ib["objects"][0]["grid"] == ia["objects"][0]["grid"]
    assert ib["objects"][0]["voxel_size"] == ia["objects"][0]["voxel_size"]
    assert ib["samples"] == ia["samples"]  # rays that miss the far box never ask it anything


def test_objects_apart_composite_in_depth_order_and_keep_their_pixels():
    cam = {**FRONT, "position": [0, -10, 0.2]}
    a = shape("dodecahedron", (0, -2, 0), "noise", name="front")  # nearer the camera
    b = shape("icosphere", (0.9, 2, 0), "fire", name="back")
    ia, _ = render({"objects": [a], "camera": cam, "image": SMALL})
    ib, _ = render({"objects": [b], "camera": cam, "image": SMALL})
    iab, info = render({"objects": [b, a], "camera": cam, "image": SMALL})  # listed back first: order is depth
    pa, pb, pab = premultiplied(ia), premultiplied(ib), premultiplied(iab)
    assert (pa[..., 3] > 0.5).any() and (pb[..., 3] > 0.5).any() and ((pa[..., 3] > 0) & (pb[..., 3] > 0)).any()
    # Where the front object is opaque (alpha >= 1 - epsilon) its ray stops, as it would alone.
    stop = pa[..., 3] >= 1 - 1e-3
    assert stop.any() and np.array_equal(pab[stop], pa[stop])
    assert np.abs(pab - (pa + (1 - pa[..., 3:]) * pb))[~stop].max() < 2e-6
    only_a, only_b = pb[..., 3] == 0, pa[..., 3] == 0
    assert np.array_equal(iab[only_a], ia[only_a]) and np.array_equal(iab[only_b], ib[only_b])
    assert [o["name"] for o in info["objects"]] == ["back", "front"]


def test_overlapping_objects_sum_their_media():
    """Two copies of one object in one place are one medium of twice the extinction and the
    same colour: the render matches the object alone at twice the opacity (the lattices
    start apart, at the shared room and at the box, so to sampling error: a fine step)."""
    one = shape("icosphere", (0, 0, 0), "fire")
    view = {"camera": {"position": [0, -6, 1], "target": [0, 0, 0], "fov": 35}, "image": SMALL,
            "march": {"step_voxels": 0.25, "stride_voxels": 0.25}}
    twice, _ = render({"objects": [one, {**one, "name": "copy"}], **view})
    dense = {**one, "texture": {"preset": "fire", "opacity": 2 * validate(one)["texture_resolved"]["opacity"]}}
    ref, _ = render({"objects": [dense], **view})
    single, _ = render({"objects": [one], **view})
    err = np.abs(premultiplied(twice) - premultiplied(ref)).mean()
    assert err < 0.01 and np.abs(premultiplied(single) - premultiplied(ref)).mean() > 4 * err


def test_the_mixed_sampler_adds_extinction_and_weights_colour_by_it():
    class Md:
        def __init__(self, d, c, sigma):
            self.sigma = sigma
            self.sample = lambda p: (np.full(len(p), d), np.tile(c, (len(p), 1)))
    a, b = Md(0.5, [1.0, 0, 0], 2.0), Md(0.25, [0, 0, 1.0], 4.0)
    box = (np.array([-1.0] * 3), np.array([1.0] * 3))
    far = (np.array([5.0] * 3), np.array([6.0] * 3))
    D, rgb, ext = mixed([a, b], [box, box])(np.zeros((2, 3)))
    assert ext == pytest.approx([2.0, 2.0]) and D == pytest.approx([0.5, 0.5])
    assert rgb[0] == pytest.approx([0.5, 0, 0.5])
    D, rgb, ext = mixed([a, b], [box, far])(np.zeros((1, 3)))  # b's box is elsewhere: only a
    assert ext == pytest.approx([1.0]) and rgb[0] == pytest.approx([1, 0, 0])


def test_clusters_group_overlapping_intervals_front_to_back():
    inf = np.inf
    tn = np.array([[5.0, 0.0, 1.0], [0.0, 2.0, inf], [3.0, 1.0, 0.0]])
    tf = np.array([[6.0, 2.0, 3.0], [2.0, 4.0, -inf], [4.0, 2.0, 1.0]])
    rank, n = clusters(tn, tf)
    assert n == 3
    assert rank.tolist() == [[1, 0, 0], [0, 1, -1], [2, 1, 0]]  # touching intervals are apart


def test_object_errors_name_the_object_and_the_fix():
    good = shape("box", (0, 0, 0), "fire")
    with pytest.raises(ValueError, match=r"remove the top-level 'source'"):
        validate({"objects": [good], "source": good["source"]})
    with pytest.raises(ValueError, match=r"objects\[0\]: unknown key\(s\) \['camera'\] \(camera: set for the whole"):
        validate({"objects": [{**good, "camera": {}}]})
    with pytest.raises(ValueError, match=r"objects\[1\] needs a 'source'"):
        validate({"objects": [good, {"texture": {"preset": "fire"}}]})
    with pytest.raises(ValueError, match=r"objects\[1\] \(b\): unknown preset"):
        validate({"objects": [{**good, "name": "a"}, {**good, "name": "b", "texture": {"preset": "nope"}}]})
    with pytest.raises(ValueError, match=r"the name\(s\) \['a'\] are given to more than one"):
        validate({"objects": [{**good, "name": "a"}, {**good, "name": "a"}]})
    with pytest.raises(ValueError, match="non-empty list"):
        validate({"objects": []})
    two = {"objects": [{**good, "name": "a"}, {**good, "name": "b"}]}
    for what, call in (("a bake", lambda: bake(two)), ("a medium", lambda: medium(two))):
        with pytest.raises(ValueError, match=f"{what} is made for one object, and this scene has 2 .a, b."):
            call()
    # Files of one name are kept apart as Blender names objects.
    path = {"type": "mesh", "path": "/x/suzanne.obj"}
    names = [n for n, _ in split({"objects": [{"source": path}, {"source": path}, {"source": path}]})]
    assert names == ["suzanne", "suzanne.001", "suzanne.002"]


def test_scene_wide_settings_are_defaults_and_objects_override_them():
    scene = {"texture": {"preset": "fur"}, "field": {"resolution": 20}, "bake": {"detail": 2.0},
             "objects": [{"source": {"type": "shape"}}, {"source": {"type": "shape"}, "name": "own",
                                                           "texture": {"preset": "fire"}, "field": {"voxel_size": 0.1},
                                                           "bake": {"voxel_size": 0.05}}]}
    (n0, s0), (n1, s1) = objects(scene)
    assert s0["texture"] == {"preset": "fur"} and s1["texture"] == {"preset": "fire"}
    assert s1["field"] == {"resolution": 20, "voxel_size": 0.1} and s1["bake"] == {"detail": 2.0, "voxel_size": 0.05}
    v = validate(scene)
    assert v["names"] == ["object 0", "own"] and v["objects"][1]["bake"]["voxel_size"] == 0.05


def test_animation_tracks_move_onto_their_object():
    a = shape("dodecahedron", (-1.6, 0, 0), "noise", name="still")
    b = shape("icosphere", (1.6, 0, 0), "noise", name="moving")
    b["texture"]["warp"] = {"frequency": 2.0}
    cam = {"position": [0, -8, 1], "target": [0, 0, 0], "fov": 40}
    scene = {"objects": [a, b], "camera": cam, "image": SMALL, "animation": {"frames": [1, 2], "tracks": [
        {"path": "objects.1.texture.warp.frequency", "keys": [[1, 2.0], [2, 5.0]]}]}}
    (_, sa), (_, sb) = objects(scene)
    assert sa["animation"]["tracks"] == [] and sb["animation"]["tracks"][0]["path"] == "texture.warp.frequency"
    cache = FieldCache()
    (_, f1, _), (_, f2, _) = list(render_frames(scene, cache=cache))
    left, right = slice(0, 20), slice(28, 48)
    assert np.array_equal(f1[:, left], f2[:, left]) and not np.array_equal(f1[:, right], f2[:, right])
    bad = {**scene, "animation": {"frames": [1, 2], "tracks": [{"path": "objects.5.seed", "keys": [[1, 1.0]]}]}}
    with pytest.raises(ValueError, match=r"there are 2 objects \(0 to 1\)"):
        validate(bad)


def test_the_command_line_takes_repeated_object_options():
    args = _parser().parse_args(["render", "--preset", "noise", "--mesh", "a.obj", "--preset", "fire", "--at", "1",
                                 "2", "3", "--param", "warp.frequency=3", "--mesh", "b.obj", "--name", "bee",
                                 "--size", "10", "10", "--out", "x.png"])
    scene = _scene(args)
    assert "source" not in scene and len(scene["objects"]) == 2
    a, b = scene["objects"]
    assert a["source"] == {"type": "mesh", "path": "a.obj", "translate": [1.0, 2.0, 3.0]}
    assert a["texture"] == {"preset": "fire", "warp": {"frequency": 3.0}}
    assert b["texture"] == {"preset": "noise"} and b["name"] == "bee" and scene["image"]["width"] == 10
    one = _scene(_parser().parse_args(["render", "--mesh", "a.obj", "--preset", "fur", "--out", "x.png"]))
    assert one["source"]["path"] == "a.obj" and one["texture"] == {"preset": "fur"} and "objects" not in one
    anim = _scene(_parser().parse_args(["render", "--mesh", "a.obj", "--mesh", "b.obj", "--animate",
                                        "warp.frequency=1:2", "--animate", "camera.position.0=1:2",
                                        "--frames", "1", "2", "--out", "x.png"]))
    assert [t["path"] for t in anim["animation"]["tracks"]] == ["objects.1.texture.warp.frequency",
                                                                "camera.position.0"]
