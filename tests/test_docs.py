"""The scene format's page states the defaults the code declares (they had drifted once)."""
from pathlib import Path

from core.description.schema import BAKE_PARAMS, DEFAULT, FIELD_PARAMS, IMAGE_PARAMS
from core.render.march import FOV, ORTHO_SIZE
from core.render.pixels import ADAPTIVE_PARAMS
from core.texture.colour import LIGHT_PARAMS

PAGE = Path(__file__).resolve().parents[1] / "docs" / "scene-format.md"


def g(x):
    return f"{x:g}" if isinstance(x, float) else repr(x).replace("'", '"')


def test_the_documented_defaults_are_the_declared_ones():
    text = PAGE.read_text(encoding="utf-8")
    img = DEFAULT["image"]
    want = [
        f'"image": {{"width": {IMAGE_PARAMS["width"].default}, "height": {IMAGE_PARAMS["height"].default}, '
        f'"background": {img["background"]}}}',
        f'"resolution": {FIELD_PARAMS["resolution"].default}',
        f'"fov": {g(FOV)}', f'"size": {g(ORTHO_SIZE)}',
        f'"direction": {list(LIGHT_PARAMS["direction"].default)}, "ambient": {g(LIGHT_PARAMS["ambient"].default)}',
        f'"normals": "{LIGHT_PARAMS["normals"].default}"',
        f'"skip": {g(DEFAULT["march"]["skip"]).lower()}, "jitter": {g(DEFAULT["march"]["jitter"]).lower()}, '
        f'"epsilon": {DEFAULT["march"]["epsilon"]}',
        f'"adaptive": {{"tolerance": {g(ADAPTIVE_PARAMS["tolerance"].default)}, '
        f'"levels": {ADAPTIVE_PARAMS["levels"].default}}}',
        '"bake": {' + ", ".join(f'"{k}": {g(p.default)}' for k, p in BAKE_PARAMS.items()) + "}",
        f'"source": {{"type": "{DEFAULT["source"]["type"]}", "name": "{DEFAULT["source"]["name"]}"}}',
        f'"seed": {DEFAULT["seed"]}',
    ]
    missing = [w for w in want if w not in text]
    assert not missing, f"docs/scene-format.md does not state: {missing}"


def test_the_version_is_the_manifests():
    import tomllib
    import core
    manifest = tomllib.loads((PAGE.parents[1] / "blender_manifest.toml").read_text())
    assert core.__version__ == manifest["version"]
