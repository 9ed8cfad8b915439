"""One declaration drives everything: a plugin registered in core is seen by validation,
the command line (its help, --param, --clip) and the scene format, with no other file
touched (the add-on's side: tests/blender/test_addon.py); and incomplete plugins are refused."""
import numpy as np
import pytest

import core
import plugins
from core.__main__ import main
from core.description.control import CLIP_SHAPES, ClipShape
from core.output.png import read_png, to_uint8
from core.output.view import to_display
from core.plugin import Param
from core.scene import render, validate
from core.texture import presets
from core.texture.operations import OPS, Op, register

SMALL = {"image": {"width": 24, "height": 24}, "field": {"resolution": 32}}


@pytest.fixture()
def throwaway():
    names = plugins.register(core)
    yield names
    plugins.unregister(core)
    assert "ripple" not in OPS and "rippled" not in presets.names() and "slab" not in CLIP_SHAPES


def test_a_registered_operation_and_clip_shape_are_validated(throwaway):
    s = validate({"texture": {"preset": "rippled", "ripple": {"depth": 0.9}},
                  "layers": [{"clip": {"type": "slab", "height": 0.1, "width": 0.4}}]})
    assert s["texture_resolved"]["chain"][0] == {"op": "ripple", "depth": 0.9}
    with pytest.raises(ValueError, match=r"'depth' must lie in \[0, 1\], got 2"):
        validate({"texture": {"preset": "rippled", "ripple": {"depth": 2}}})
    with pytest.raises(ValueError, match="'ripple' must be an object with some of depth"):
        validate({"texture": {"preset": "rippled", "ripple": {"height": 2}}})
    with pytest.raises(ValueError, match=r"clip slab: 'width' must lie in"):
        validate({"layers": [{"clip": {"type": "slab", "height": 0, "width": -1}}]})
    assert presets.parameters("rippled") == {"ripple.depth": 0.4, "opacity": 6.0}
    assert "ripple.depth" in presets.shared()


def test_the_command_line_knows_them(throwaway, tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["render", "--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    assert "ripple.depth" in help_text and "slab:HEIGHT,WIDTH" in help_text and "rippled" in help_text
    out = tmp_path / "r.png"
    assert main(["render", *"--size 24 24 --preset rippled --param ripple.depth=0.9 --clip slab:0.2,0.6".split(),
                 "--out", str(out)]) == 0
    scene = {**SMALL, "field": {}, "texture": {"preset": "rippled", "ripple": {"depth": 0.9}},
             "layers": [{"texture": {"chain": []}, "clip": {"type": "slab", "height": 0.2, "width": 0.6,
                                                           "invert": True}, "blend": 0.0}]}
    want = render(scene)[0]
    assert np.array_equal(read_png(out), to_uint8(to_display(want)))
    plain = render({**scene, "texture": {"preset": "rippled"}})[0]
    assert np.abs(want - plain).max() > 0.05  # the parameter reaches the image
    capsys.readouterr()
    bad = ["render", "--size", "8", "8", "--preset", "rippled", "--param", "ripple.depth=3"]
    assert main([*bad, "--out", str(tmp_path / "x.png")]) == 2
    assert "'depth' must lie in [0, 1]" in capsys.readouterr().err
    assert main(["render", "--param", "ripple.depth=0.5", "--out", str(tmp_path / "x.png")]) == 2
    assert "preset 'fire' has no ripple step" in capsys.readouterr().err


def test_an_animation_track_reaches_the_operation(throwaway):
    scene = {**SMALL, "texture": {"preset": "rippled", "ripple": {"depth": 0.0}},
             "animation": {"frames": [1, 2], "tracks": [{"path": "texture.ripple.depth", "keys": [[1, 0.0], [2, 1.0]]}]}}
    assert validate(scene, 2)["texture_resolved"]["chain"][0]["depth"] == 1.0


def test_incomplete_plugins_are_refused_at_registration():
    analytic = ClipShape({"r": Param(1.0)}, distance=lambda s, p: s["r"] - np.linalg.norm(p, axis=1))
    with pytest.raises(ValueError, match="clip shape 'ball' has no from_object adapter"):
        CLIP_SHAPES.register("ball", analytic)
    with pytest.raises(ValueError, match="needs exactly one of distance"):
        CLIP_SHAPES.register("ball", ClipShape({}, from_object=lambda o, own: {}))
    with pytest.raises(ValueError, match="shares 'size', which it does not declare"):
        register(Op("grow", {}, "density", lambda st, D, ctx: D, shared=("size",)))
    with pytest.raises(ValueError, match="stage must be one of"):
        register(Op("grow", {}, "colour", lambda st, D, ctx: D))
    with pytest.raises(ValueError, match="shared parameter 'stops' is a data"):
        register(Op("grow", {"stops": Param(kind="data")}, "density", lambda st, D, ctx: D, shared=("stops",)))
    with pytest.raises(ValueError, match="texture operation 'warp' is registered twice"):
        register(OPS["warp"])
    with pytest.raises(ValueError, match="unknown texture operation"):
        presets.register("broken", {"chain": [{"op": "nothing"}]})
    assert "ball" not in CLIP_SHAPES and "grow" not in OPS and "broken" not in presets.names()


def test_the_built_in_clip_shapes_adapt_scene_objects():
    """The add-on's adapters are core's, on plain data: a plane's normal maps by the inverse
    transpose (a squashed plane keeps its orientation), a sphere takes an empty's scale."""
    from core.description.control import ClipObject
    m = np.diag([1.0, 1.0, 0.25, 1.0])
    m[:3, 3] = [1.0, 2.0, 3.0]
    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    m[:3, :3] = rot @ m[:3, :3]
    tilt = np.eye(4)
    tilt[:3, :3] = [[1, 0, 0], [0, np.cos(0.5), -np.sin(0.5)], [0, np.sin(0.5), np.cos(0.5)]]
    obj = ClipObject("o", "EMPTY", tilt @ m, empty_size=2.0, bound_box=np.array([[-1, -1, -1], [1, 1, 1]] * 4))
    plane = CLIP_SHAPES["plane"].from_object(obj, {})
    n = tilt[:3, :3] @ [0, 0, 1]
    np.testing.assert_allclose(plane["normal"], n, atol=1e-12)
    np.testing.assert_allclose(plane["offset"], -n @ (tilt[:3, :3] @ [1.0, 2.0, 3.0]), atol=1e-12)
    assert CLIP_SHAPES["sphere"].from_object(obj, {})["radius"] == pytest.approx(2.0)
    flat = ClipObject("flat", "MESH", np.diag([1.0, 1.0, 0.0, 1.0]))
    with pytest.raises(ValueError, match="'flat' is scaled flat"):
        CLIP_SHAPES["plane"].from_object(flat, {})
    with pytest.raises(ValueError, match="a Mesh clip needs a mesh object"):
        CLIP_SHAPES["mesh"].from_object(obj, {})
