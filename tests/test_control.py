"""Clipping, blending and animation (paper Sect. 4): core.description.control and its use in scenes."""
import json

import numpy as np
import pytest
from conftest import raw_ball

from core.description import animation, control
from core.__main__ import main
from core.field.grid import Grid
from core.field.io import write_nrrd
from core.output.png import read_png, to_uint8
from core.output.view import to_display
from core.scene import FieldCache, render, render_frames, validate
from core.field.shapes import box_mesh

TINY = {"image": {"width": 40, "height": 40}, "field": {"resolution": 28}, "march": {"jitter": False}}
PLANE = {"type": "plane", "normal": [0, 0, 2], "offset": 0.1}


def test_analytic_clip_distances_and_sides():
    p = np.array([[0, 0, 1.0], [0, 0, -1.0], [0.3, 0.4, 0.0]])
    # Plane: n.p + D >= 0 is the texture's side; the normal need not be unit.
    assert control.analytic_distance(PLANE, p) == pytest.approx([1.05, -0.95, 0.05])
    sphere = {"type": "sphere", "center": [0, 0, 0], "radius": 0.5}
    assert control.analytic_distance(sphere, p) == pytest.approx([-0.5, -0.5, 0.0])
    box = {"type": "box", "min": [-1, -1, -1], "max": [1, 1, 1]}
    q = np.array([[0, 0, 0.0], [0.9, 0, 0], [2, 2, 1], [3, 0, 0]])
    assert control.analytic_distance(box, q) == pytest.approx([1.0, 0.1, -np.sqrt(2), -2.0])


def test_blend_weight_is_zero_and_one_beyond_half_width_and_continuous():
    width = 0.4
    s = np.linspace(-1, 1, 20001)
    w = control.blend_weight(s, width)
    assert np.all(w[s <= -width / 2] == 0) and np.all(w[s >= width / 2] == 1)
    assert np.all(np.diff(w) >= -1e-15) and w.max() == 1  # monotone up to rounding
    assert np.abs(np.diff(w)).max() < 2 * 1.875 * (s[1] - s[0]) / width  # slope of smootherstep <= 15/8
    assert control.blend_weight(0.0, width) == pytest.approx(0.5)
    # Symmetric: the inverted side (1 - w) is the mirror image, so the sides sum to one.
    assert control.blend_weight(-s, width) == pytest.approx(1 - w, abs=1e-12)
    # Width 0 is the hard clip, s >= 0.
    assert np.array_equal(control.blend_weight(s, 0.0), (s >= 0).astype(float))
    with pytest.raises(ValueError, match="blend width"):
        control.blend_weight(s, -0.1)


def _samplers():
    base = lambda p: (np.full(len(p), 0.25), np.tile([1.0, 0, 0], (len(p), 1)))
    top = lambda p: (np.clip(p[:, 0], 0, 1), np.tile([0, 0, 1.0], (len(p), 1)))
    return base, top


def test_clipped_side_keeps_exactly_the_other_layers_value():
    base, top = _samplers()
    weight = lambda p: control.blend_weight(control.analytic_distance(PLANE, p), 0.2)
    sample = control.layered_sampler(base, 3.0, [(weight, top, 5.0)])
    rng = np.random.default_rng(0)
    p = rng.uniform(-1, 1, (500, 3))
    D, rgb, ext = sample(p)
    b_d, b_c = base(p)
    t_d, t_c = top(p)
    s = control.analytic_distance(PLANE, p)
    below, above = s <= -0.1, s >= 0.1
    assert below.any() and above.any()
    assert np.array_equal(D[below], b_d[below]) and np.array_equal(rgb[below], b_c[below])
    assert np.array_equal(ext[below], 3.0 * b_d[below])
    assert np.array_equal(D[above], t_d[above]) and np.array_equal(rgb[above], t_c[above])
    mid = ~below & ~above
    w = weight(p[mid])
    assert D[mid] == pytest.approx((1 - w) * b_d[mid] + w * t_d[mid])  # density, not colour alone
    assert ext[mid] == pytest.approx((1 - w) * 3.0 * b_d[mid] + w * 5.0 * t_d[mid])


def test_layer_samplers_run_only_where_their_weight_reaches():
    seen = {"base": 0, "top": 0}
    base, top = _samplers()

    def counting(name, fn):
        def f(p):
            seen[name] += len(p)
            return fn(p)
        return f
    weight = lambda p: control.blend_weight(control.analytic_distance(PLANE, p), 0.0)
    sample = control.layered_sampler(counting("base", base), 1.0, [(weight, counting("top", top), 1.0)])
    p = np.random.default_rng(1).uniform(-1, 1, (1000, 3))
    sample(p)
    up = int((control.analytic_distance(PLANE, p) >= 0).sum())
    assert seen == {"base": 1000 - up, "top": up}


def test_width_zero_equals_hard_clipping_in_a_render():
    layer = {"texture": {"preset": "melt"}, "clip": {"type": "plane", "normal": [0, 0, 1], "offset": 0.0}}
    hard, _ = render({**TINY, "layers": [{**layer, "blend": 0.0}]})
    tiny, _ = render({**TINY, "layers": [{**layer, "blend": 1e-9}]})
    assert np.abs(hard - tiny).max() < 1e-3
    soft, _ = render({**TINY, "layers": [{**layer, "blend": 0.8}]})
    assert np.abs(hard - soft).max() > 1e-2  # the blend does something
    fire, _ = render(TINY)
    assert np.abs(hard - fire).max() > 1e-2


def test_inverting_the_clip_swaps_the_sides():
    clip = {"type": "plane", "normal": [0, 0, 1], "offset": 0.0}
    scene = {**TINY, "r_outer": 0.3, "march": {"jitter": False, "step": 0.04}}
    a, _ = render({**scene, "texture": {"chain": []},
                   "layers": [{"texture": {"preset": "fire"}, "clip": clip}]})
    b, _ = render({**scene, "texture": {"preset": "fire"},
                   "layers": [{"texture": {"chain": []}, "clip": {**clip, "invert": True}}]})
    # Same medium at every point except on the plane itself (measure zero), and the same reach.
    assert np.abs(a - b).max() < 1e-6


def test_mesh_clip_matches_the_same_box_given_analytically(tmp_path):
    v, f = box_mesh()
    lo, hi = v.min(axis=0), v.max(axis=0)
    c, half = (lo + hi) / 2, (hi - lo) / 2
    small_v = c + (v - c) * 0.5
    box = {"type": "box", "min": (c - half * 0.5).tolist(), "max": (c + half * 0.5).tolist()}
    mesh = {"type": "mesh", "vertices": small_v, "faces": f}
    scene = {**TINY, "source": {"type": "shape", "name": "box"}, "texture": {"chain": []}}
    a, _ = render({**scene, "layers": [{"texture": {"preset": "noise"}, "clip": box, "blend": 0.3}]})
    b, _ = render({**scene, "layers": [{"texture": {"preset": "noise"}, "clip": mesh, "blend": 0.3}]})
    assert np.abs(a - b).max() < 0.05  # the mesh field is exact at voxels, trilinear between


def test_a_mesh_clip_covers_an_anisotropic_scan_as_the_same_box_does(tmp_path):
    """On a 2:1:1 scan the clip mesh's field covers the whole world box (it once took the
    scan's shape at the finest spacing and stopped half-way up, weight 0 beyond)."""
    src = raw_ball(tmp_path / "b.raw", (2.0, 1.0, 1.0), 40, 12)
    lo, hi = np.array([4.0, 4.0, 14.0]), np.array([36.0, 36.0, 36.0])  # the ball's upper part
    v, f = box_mesh(hi - lo, (lo + hi) / 2)
    box = {"type": "box", "min": lo.tolist(), "max": hi.tolist()}
    mesh = {"type": "mesh", "vertices": v, "faces": f}
    scene = {"image": {"width": 40, "height": 40, "background": None}, "march": {"jitter": False}, "source": src,
             "texture": {"chain": []}, "unit": 10.0}
    a, _ = render({**scene, "layers": [{"texture": {"preset": "noise"}, "clip": box, "blend": 2.0}]})
    b, _ = render({**scene, "layers": [{"texture": {"preset": "noise"}, "clip": mesh, "blend": 2.0}]})
    bare, _ = render(scene)
    assert np.abs(a - bare).mean() > 0.02  # the layer shows
    assert np.abs(a - b).mean() < 0.005


def test_clip_field_on_another_grid_is_resampled_or_refused(tmp_path):
    s = validate(TINY)
    assert s["layers_resolved"] == []
    # A plane's signed distance on a coarse grid of its own, covering the scene: resampled.
    xs = np.linspace(-5, 5, 21)
    zz = np.meshgrid(xs, xs, xs, indexing="ij")[0]
    big = tmp_path / "big.nrrd"
    write_nrrd(big, Grid(zz.astype(np.float32), (0.5, 0.5, 0.5), (-5, -5, -5)))  # d = z: inside below
    field_clip = {"type": "field", "path": str(big)}
    plane_clip = {"type": "plane", "normal": [0, 0, -1], "offset": 0.0}  # texture where z <= 0
    a, _ = render({**TINY, "layers": [{"texture": {"preset": "melt"}, "clip": field_clip, "blend": 0.2}]})
    b, _ = render({**TINY, "layers": [{"texture": {"preset": "melt"}, "clip": plane_clip, "blend": 0.2}]})
    assert np.abs(a - b).max() < 1e-4
    small = tmp_path / "small.nrrd"
    write_nrrd(small, Grid(zz[:4, :4, :4].astype(np.float32), (0.5, 0.5, 0.5), (-5, -5, -5)))
    with pytest.raises(ValueError, match="covers .* but the object's soft region spans"):
        render({**TINY, "layers": [{"clip": {"type": "field", "path": str(small)}}]})


@pytest.mark.parametrize("layer, match", [
    ({"clip": PLANE, "blend": -0.1}, "blend must be a width >= 0"),
    ({"clip": {"type": "cone"}}, "clip type must be one of"),
    ({"clip": {"type": "plane", "normal": [0, 0, 0]}}, "must not be zero"),
    ({"clip": {"type": "sphere", "center": [0, 0], "radius": 1}}, "3 finite numbers"),
    ({"clip": {"type": "box", "min": [1, 0, 0], "max": [0, 1, 1]}}, "must not exceed"),
    ({"texture": {"preset": "fire"}}, "must be an object with a 'clip'"),
    ({"clip": PLANE, "colour": 1}, "unknown key"),
])
def test_bad_layers_are_refused_clearly(layer, match):
    with pytest.raises(ValueError, match=match):
        validate({"layers": [layer]})


# ---- animation ---------------------------------------------------------------------------

@pytest.mark.parametrize("interp", ["linear", "smooth", "constant"])
def test_a_track_at_a_keyframe_equals_the_key(interp):
    keys = [[1, 2.0], [4, -1.0], [6, 5.0], [10, 5.5]]
    for f, v in keys:
        assert animation.evaluate_track(keys, f, interp) == v
    assert animation.evaluate_track(keys, 0, interp) == 2.0 and animation.evaluate_track(keys, 99, interp) == 5.5


def test_smooth_tracks_never_overshoot_and_are_continuous():
    keys = [[1, 0.0], [3, 1.0], [4, 1.0], [8, 4.0], [9, 0.0]]
    f = np.linspace(1, 9, 4001)
    v = np.array([animation.evaluate_track(keys, x, "smooth") for x in f])
    for (x0, y0), (x1, y1) in zip(keys, keys[1:]):
        seg = v[(f >= x0) & (f <= x1)]
        assert seg.min() >= min(y0, y1) - 1e-12 and seg.max() <= max(y0, y1) + 1e-12
    assert np.abs(np.diff(v)).max() < 0.02
    lin = [animation.evaluate_track([[0, 0.0], [10, 1.0]], x, "linear") for x in (2.5, 5)]
    assert lin == [0.25, 0.5]


def test_scene_at_sets_any_number_by_path():
    scene = {"texture": {"preset": "melt"}, "camera": {"position": [3, -3, 2], "target": [0, 0, 0]},
             "layers": [{"clip": dict(PLANE), "blend": 0.0}],
             "animation": {"frames": [1, 3], "tracks": [
                 {"path": "texture.frequency", "keys": [[1, 1.0], [3, 4.0]]},
                 {"path": "camera.position.2", "keys": [[1, 2.0], [3, 6.0]]},
                 {"path": "layers.0.clip.offset", "keys": [[1, 0.0], [3, 1.0]], "interpolation": "constant"}]}}
    s2 = animation.scene_at(scene, 2)
    assert s2["texture"]["frequency"] == 2.5 and s2["camera"]["position"] == [3, -3, 4.0]
    assert s2["layers"][0]["clip"]["offset"] == 0.0 and "animation" not in s2
    assert scene["camera"]["position"] == [3, -3, 2]  # the scene itself is untouched
    assert animation.frames(scene) == [1, 2, 3]


@pytest.mark.parametrize("anim, match", [
    ({"frames": [1, 2], "tracks": [{"path": "texture.frequency", "keys": [[2, 1], [1, 3]]}]}, "strictly increasing"),
    ({"frames": [1, 2], "tracks": [{"path": "texture.frequency", "keys": [[1, 1], [1, 3]]}]}, "strictly increasing"),
    ({"frames": [1, 2], "tracks": [{"path": "camera.position.0", "keys": [[1, 1]]}]}, "'camera' is not in the scene"),
    ({"frames": [3, 2], "tracks": []}, "start <= end"),
    ({"frames": [1, 2], "tracks": [{"path": "texture.preset", "keys": [[1, 1]]}]}, "not a number"),
    ({"frames": [1, 2], "tracks": [{"path": "seed", "keys": [[1, 1]], "interpolation": "cubic"}]}, "interpolation"),
    ({"frames": [1, 2], "tracks": [{"path": "seed", "keys": [[1, "x"]]}]}, "pairs of finite numbers"),
])
def test_bad_animation_is_refused_clearly(anim, match):
    with pytest.raises(ValueError, match=match):
        validate({"animation": anim})


def test_a_track_on_a_chain_texture_must_name_a_step_parameter():
    anim = {"frames": [1, 2], "tracks": [{"path": "texture.frequency", "keys": [[1, 1.0], [2, 3.0]]}]}
    chain = {"chain": [{"op": "warp", "frequency": 2.0}]}
    with pytest.raises(ValueError, match="unknown key.*frequency"):
        validate({"texture": chain, "animation": anim}, 2)
    ok = {"frames": [1, 2], "tracks": [{"path": "texture.chain.0.frequency", "keys": [[1, 1.0], [2, 3.0]]}]}
    assert validate({"texture": chain, "animation": ok}, 2)["texture_resolved"]["chain"][0]["frequency"] == 3.0


MELT = {**TINY, "texture": {"preset": "melt"},
        "animation": {"frames": [1, 3], "tracks": [
            {"path": "texture.frequency", "keys": [[1, 1.0], [3, 4.0]]},
            {"path": "texture.amplitude", "keys": [[1, 0.05], [3, 0.15]]}]}}


def test_frame_rendered_alone_equals_that_frame_of_the_sequence():
    cache = FieldCache()
    seq = {f: img for f, img, _ in render_frames(MELT, cache=cache)}
    assert sorted(seq) == [1, 2, 3]
    assert cache.misses == 2 and cache.hits >= 4  # one source load, one field, for all frames
    alone, _ = render(MELT, frame=2)
    assert np.array_equal(alone, seq[2])
    assert np.abs(seq[1] - seq[3]).max() > 0.05  # the frequency change shows


def test_moving_camera_shows_no_swimming():
    # Orthographic camera moved by exactly one pixel: the image moves by one pixel, so the
    # texture is fixed in object space (no dependence on the view or the ray).
    cam = {"type": "orthographic", "position": [0.0, -5.0, 0.0], "target": [0.0, 0.0, 0.0], "size": 2.4}
    scene = {**TINY, "image": {"width": 41, "height": 40}, "texture": {"preset": "noise"},
             "march": {"jitter": False, "skip": False}}
    px = 2.4 / 40
    a, _ = render({**scene, "camera": cam})
    b, _ = render({**scene, "camera": {**cam, "position": [px, -5.0, 0.0], "target": [px, 0.0, 0.0]}})
    assert np.abs(a[:, 1:] - b[:, :-1]).max() < 1e-3
    assert np.abs(a - b).max() > 1e-2


def test_cli_clip_blend_and_frames(tmp_path):
    out = tmp_path / "f.png"
    args = ["render", "--size", "24", "24", "--clip", "plane:0,0,1,0", "--other-preset", "melt",
            "--blend", "0.2", "--frames", "1", "2", "--animate", "frequency=1:4", "--out", str(out)]
    assert main(args) == 0
    a, b = read_png(tmp_path / "f_0001.png"), read_png(tmp_path / "f_0002.png")
    assert a.shape == (24, 24, 4) and not np.array_equal(a, b)
    assert not out.exists()


@pytest.mark.parametrize("args, match", [
    (["--clip", "plane:0,0,1"], "needs 4 comma-separated"),
    (["--clip", "cone:1,2"], "--clip must be one of plane:NORMAL"),
    (["--blend", "0.1"], "need a --clip"),
    (["--frames", "1", "2", "--animate", "frequency"], "PARAM=FROM:TO"),
    (["--animate", "frequency=1:2"], "needs --frames"),
    (["--clip", "plane:0,0,1,0", "--blend", "-1"], "blend must be a width >= 0"),
    (["--frames", "1", "2", "--animate", "camera.fov=30:40"], "'camera' is not in the scene"),
])
def test_cli_control_errors_are_one_line(args, match, tmp_path, capsys):
    assert main(["render", "--size", "8", "8", *args, "--out", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error:")
    import re
    assert re.search(match, err)


def test_built_in_melting_example_is_a_valid_animation():
    from pathlib import Path
    path = Path(__file__).resolve().parents[1] / "examples" / "melting.json"
    scene = json.loads(path.read_text())
    assert animation.frames(scene) == [1, 2, 3, 4]
    f = [validate(scene, n)["texture_resolved"]["chain"][0]["frequency"] for n in (1, 4)]
    assert f[1] > f[0]


def test_cli_clip_mesh_applies_the_texture_inside_it(tmp_path):
    v, f = box_mesh()
    c = (v.min(axis=0) + v.max(axis=0)) / 2
    small = c + (v - c) * 0.5 + [0, 0, 0.3]
    obj = tmp_path / "clip.obj"
    obj.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in small)
                   + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in f))
    out = tmp_path / "m.png"
    assert main(["render", "--size", "32", "32", "--clip-mesh", str(obj), "--out", str(out)]) == 0
    clipped = read_png(out).astype(int)
    # The same box given analytically, fire inside it and the bare soft object outside.
    box = {"type": "box", "min": small.min(axis=0).tolist(), "max": small.max(axis=0).tolist()}
    size = {"image": {"width": 32, "height": 32}}
    inside, _ = render({**size, "layers": control.two_sided(box)})
    assert np.abs(clipped - to_uint8(to_display(inside)).astype(int)).max() <= 13  # trilinear mesh field vs exact
    fire, _ = render(size)
    bare, _ = render({**size, "texture": {"chain": []}})
    for other in (fire, bare):  # neither side alone
        assert np.abs(clipped - to_uint8(to_display(other)).astype(int)).max() > 40


@pytest.mark.parametrize("args, match", [
    (["--param", "warp.frequncy=3"], "warp shares frequency, amplitude, octaves, flow, evolve, not 'frequncy'"),
    (["--param", "speed=3"], "OP.NAME=VALUE"),
    (["--param", "warp.frequency=fast"], "is not a number"),
    (["--clip", "field:"], "needs a file after the colon"),
    (["--clip", "field:" + "/no/such/clip.nrrd"], "does not exist"),
])
def test_cli_params_and_file_clips_are_checked(args, match, tmp_path, capsys):
    assert main(["render", "--size", "8", "8", *args, "--out", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and match in err, err


def test_cli_param_is_the_preset_override_by_operation(tmp_path):
    """--param warp.frequency=V renders as the scene {"preset": P, "warp": {"frequency": V}},
    and as the shorthand {"preset": P, "frequency": V} (warp is the only operation sharing it)."""
    from core.output.png import read_png
    out = tmp_path / "p.png"
    assert main(["render", "--size", "24", "24", "--preset", "noise", "--param", "warp.frequency=5",
                 "--param", "opacity=3", "--out", str(out)]) == 0
    scene = {"image": {"width": 24, "height": 24}}
    a = render({**scene, "texture": {"preset": "noise", "warp": {"frequency": 5.0}, "opacity": 3.0}})[0]
    b = render({**scene, "texture": {"preset": "noise", "frequency": 5.0, "opacity": 3.0}})[0]
    c = render({**scene, "texture": {"preset": "noise"}})[0]
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.abs(read_png(out)[..., :3] / 255.0 - to_display(a)[..., :3]).max() <= 0.5 / 255 + 1e-6


def test_cli_field_clip_is_the_scene_field_clip(tmp_path):
    """The field clip, reachable from the command line as --clip field:FILE."""
    xs = np.linspace(-5, 5, 21)
    zz = np.meshgrid(xs, xs, xs, indexing="ij")[0]
    path = tmp_path / "z.nrrd"
    write_nrrd(path, Grid(zz.astype(np.float32), (0.5, 0.5, 0.5), (-5, -5, -5)))
    out = tmp_path / "c.png"
    assert main(["render", "--size", "24", "24", "--preset", "melt", "--clip", f"field:{path}", "--blend", "0.2",
                 "--out", str(out)]) == 0
    want = render({"image": {"width": 24, "height": 24}, "texture": {"preset": "melt"},
                   "layers": [{"texture": {"chain": []}, "clip": {"type": "field", "path": str(path), "invert": True},
                               "blend": 0.2}]})[0]
    assert np.array_equal(read_png(out), to_uint8(to_display(want)))
