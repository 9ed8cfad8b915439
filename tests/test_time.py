"""Hypertexture in time: warps flow (p - v t) and evolve; scene seconds come from frames and fps."""
from types import SimpleNamespace

import numpy as np
import pytest

from core.__main__ import main
from core.output.png import read_png
from core.scene import FieldCache, bake, render, render_frames, validate
from core.texture.operations import OPS

FRONT = {"type": "orthographic", "position": [0, -6, 0.9], "target": [0, 0, 0.9], "up": [0, 0, 1], "size": 3.6}


def warp(**over):
    return {"op": "warp", "kind": "turbulence", "amplitude": 0.3, "frequency": 2.0, "octaves": 3, "axes": "z",
            "sign": -1.0, "flow": [0.0, 0.0, 0.0], "evolve": 0.0, **over}


def test_a_flowing_warp_at_time_t_is_the_still_warp_of_the_point_moved_back():
    """d(p, t) = d(p - v t, 0): the displacement pattern moves with the flow, exactly."""
    v, t = np.array([0.1, -0.2, 0.8]), 0.75
    rng = np.random.default_rng(1)
    p = rng.uniform(-1, 1, (500, 3))
    st = warp(flow=v.tolist())
    moving = OPS["warp"].evaluate(st, p, SimpleNamespace(seed=3, index=0, time=t)) - p
    back = p - v * t
    still = OPS["warp"].evaluate(st, back, SimpleNamespace(seed=3, index=0, time=0.0)) - back
    np.testing.assert_allclose(moving, still, atol=1e-6)
    # Evolving changes the pattern, and with time 0 nothing moves at all.
    ev = warp(evolve=2.0)
    a = OPS["warp"].evaluate(ev, p, SimpleNamespace(seed=3, index=0, time=0.0))
    assert np.array_equal(a, OPS["warp"].evaluate(warp(), p, SimpleNamespace(seed=3, index=0, time=0.0)))
    b = OPS["warp"].evaluate(ev, p, SimpleNamespace(seed=3, index=0, time=0.5))
    assert np.abs(a - b).mean() > 0.02


def _detail(img):
    """The light of an image less its 11-pixel box blur: the flames' tongues, not their envelope."""
    light = np.nan_to_num(img[..., :3].sum(axis=2) * img[..., 3])
    k, n = 5, 11
    c = np.pad(np.cumsum(np.cumsum(np.pad(light, k, mode="edge"), 0), 1), ((1, 0), (1, 0)))
    blur = (c[n:, n:] - c[:-n, n:] - c[n:, :-n] + c[:-n, :-n]) / n ** 2
    return light - blur


def _rise(a, b, reach=20):
    """The upward shift (whole pixels) that best maps frame ``a``'s flame detail onto frame
    ``b``'s: the peak of their normalised cross-correlation."""
    da, db = _detail(a), _detail(b)
    score = [float((np.roll(da, -s, axis=0) * db).sum()) for s in range(-reach, reach + 1)]
    return int(np.argmax(score)) - reach


def test_fire_rises_with_its_flow_and_evolving_alone_does_not_drift():
    """Cross-correlating the flames' detail between consecutive frames: with flow v it rises
    by a good part of v dt (the displacement pattern moves by exactly that; the flames it
    makes fade as they rise from the object, which stays put: measured 0.6-0.7 of it);
    evolving alone changes the flames with no net drift."""
    from core.scene import build_field
    fps, size = 24.0, 96
    base = {"camera": FRONT, "image": {"width": size, "height": size, "background": None}, "fps": fps,
            "march": {"jitter": False}}
    expect = 3.0 * build_field(validate({"texture": {"preset": "fire"}})).unit / fps / (FRONT["size"] / size)
    got = {}
    for name, over in (("flow", {"flow": [0, 0, 3.0], "evolve": 0.0}), ("evolve", {"flow": [0, 0, 0], "evolve": 1.5})):
        scene = {**base, "texture": {"preset": "fire", "warp": over}, "animation": {"frames": [1, 2], "tracks": []}}
        (_, a, _), (_, b, _) = render_frames(scene, cache=FieldCache())
        assert not np.array_equal(a, b)
        got[name] = _rise(a, b)
    assert 0.45 * expect <= got["flow"] <= 1.1 * expect, (got, expect)
    assert abs(got["evolve"]) <= 0.25 * expect, (got, expect)


def test_the_same_seconds_at_another_frame_rate_are_the_same_picture():
    scene = {"texture": {"preset": "fire"}, "image": {"width": 32, "height": 32}}
    a, _ = render({**scene, "fps": 24, "frame": 3})
    b, _ = render({**scene, "fps": 48, "frame": 5})  # both 2/24 s after frame 1
    c, _ = render({**scene, "fps": 24, "frame": 4})
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert validate({"fps": 25, "frame": 26})["time"] == 1.0
    with pytest.raises(ValueError, match="fps"):
        validate({"fps": 0})


def test_skipping_stays_exact_at_every_frame_and_the_field_is_built_once(monkeypatch):
    """The flow moves the noise's domain, not how far a warp moves a point: the reach and
    the skip bounds hold at every time, so skipping changes no pixel, and one field serves.
    (The fine bound, which finds the frame's empty cells, is asked for even at this size.)"""
    import core.render.skip as skip_module
    monkeypatch.setattr(skip_module, "FINE_FROM", 0.0)
    scene = {"texture": {"preset": "fire"}, "image": {"width": 40, "height": 40}, "field": {"resolution": 40},
             "animation": {"frames": [1, 30], "tracks": []}}
    cache = FieldCache()
    for fr in (1, 30):
        a, info = render(scene, frame=fr, cache=cache)
        b, _ = render({**scene, "march": {"skip": False}}, frame=fr, cache=cache)
        assert np.array_equal(a, b) and info["skipped"] > 0
    assert sum(1 for k in cache._items if k[0] == "field") == 1


def test_the_command_line_writes_moving_frames_without_tracks(tmp_path):
    out = tmp_path / "f.png"
    assert main(["render", "--size", "32", "32", "--frames", "1", "3", "--out", str(out)]) == 0
    frames = [read_png(tmp_path / f"f_000{i}.png") for i in (1, 2, 3)]
    assert not np.array_equal(frames[0], frames[1]) and not np.array_equal(frames[1], frames[2])


def test_static_presets_stay_still_and_melt_drips_slowly():
    for preset in ("noise", "fractal", "fur", "camouflage"):
        a, _ = render({"texture": {"preset": preset}, "image": {"width": 24, "height": 24}, "frame": 1})
        b, _ = render({"texture": {"preset": preset}, "image": {"width": 24, "height": 24}, "frame": 48})
        assert np.array_equal(a, b), preset
    melt = validate({"texture": {"preset": "melt"}})["texture_resolved"]["chain"][0]
    fire = validate({"texture": {"preset": "fire"}})["texture_resolved"]["chain"][0]
    assert melt["flow"][2] < 0 and abs(melt["flow"][2]) < 0.1 * fire["flow"][2]


def test_a_flowing_bake_has_a_velocity_grid_where_there_is_density():
    bg, grids, info = bake({"field": {"resolution": 24}, "bake": {"voxel_size": 0.1}})
    vel, dens = grids["velocity"], grids["density"]
    assert vel.shape == dens.shape + (3,) and info["velocity"][2] > 0 and info["velocity"][:2] == (0.0, 0.0)
    assert np.all(vel[dens > 0] == np.float32(info["velocity"])) and not vel[dens == 0].any()
    _, still, _ = bake({"texture": {"preset": "noise"}, "field": {"resolution": 24}, "bake": {"voxel_size": 0.1}})
    assert "velocity" not in still
