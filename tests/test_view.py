"""The view transform (core.output.view): scene-linear light to display values, as Blender saves them."""
import glob
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from core.output.png import read_png, write_png
from core.output.view import check_view, srgb_decode, srgb_encode, to_display

ROOT = Path(__file__).resolve().parents[1]
# Blender's own OpenColorIO config, from the bpy wheel of the test setup (where it is installed).
CONFIGS = glob.glob(str(Path(sys.prefix) / "lib" / "python3*" / "site-packages" / "bpy" / "*" / "datafiles"
                        / "colormanagement" / "config.ocio"))


def test_standard_is_the_srgb_transfer_function():
    lin = np.array([0.0, 0.0031308, 0.05, 0.2159, 0.5, 1.0, 2.0])
    enc = srgb_encode(lin)
    assert enc[0] == 0 and enc[1] == pytest.approx(12.92 * 0.0031308) and enc[-1] == enc[-2] == pytest.approx(1.0)
    assert np.round(enc[2:5] * 255).tolist() == [63, 128, 188]  # Blender's Standard: 0.05 -> 63, 0.5 -> 188
    x = np.linspace(0, 1, 1001)
    assert np.allclose(srgb_decode(srgb_encode(x)), x, atol=1e-12)
    assert np.all(np.diff(srgb_encode(x)) > 0)  # continuous and monotone across the linear toe


def test_png_holds_display_values_of_straight_colour_alpha_untouched(tmp_path):
    img = np.array([[[0.5, 0.5, 0.5, 1.0], [0.5, 0.05, 0.0, 0.5], [np.nan, 3.0, -1.0, 0.25]]])
    write_png(tmp_path / "s.png", img)
    assert read_png(tmp_path / "s.png").tolist() == [[[188, 188, 188, 255], [188, 63, 0, 128], [0, 255, 0, 64]]]
    write_png(tmp_path / "r.png", img, view="raw")
    assert read_png(tmp_path / "r.png")[0, 0].tolist() == [128, 128, 128, 255]


def test_views_are_checked_by_name_before_any_work(monkeypatch):
    assert check_view("Standard") == "standard" and check_view("raw") == "raw"
    monkeypatch.delenv("OCIO", raising=False)
    with pytest.raises(ValueError, match="set the OCIO environment variable"):
        check_view("AgX")
    monkeypatch.setenv("OCIO", "/nowhere/config.ocio")
    pytest.importorskip("PyOpenColorIO")
    with pytest.raises(ValueError, match="not an OpenColorIO config"):
        check_view("AgX")


@pytest.mark.skipif(not CONFIGS, reason="Blender's OCIO config (the bpy wheel) is not installed")
def test_agx_with_blenders_config_is_blenders_agx(monkeypatch):
    """Values Blender 5.0.1 writes for these linear colours under AgX (Save as Render, PNG)."""
    pytest.importorskip("PyOpenColorIO")
    monkeypatch.setenv("OCIO", CONFIGS[0])
    img = np.array([[[0.5, 0.5, 0.5, 1.0], [2.0, 0.5, 0.1, 1.0], [0.05, 0.05, 0.05, 1.0]]])
    assert np.round(to_display(img, "AgX")[..., :3] * 255).tolist() == [[[170] * 3, [229, 167, 133], [58] * 3]]
    with pytest.raises(ValueError, match=r"the view 'Nope' is not in .*AgX"):
        check_view("Nope")
    out = Path(os.environ.get("TMPDIR", "/tmp")) / f"ht-view-{os.getpid()}.png"
    r = subprocess.run([sys.executable, "-m", "core", "render", "--size", "24", "24", "--view", "AgX", "--out", str(out)],
                       cwd=ROOT, capture_output=True, text=True, env={**os.environ, "OCIO": CONFIGS[0]})
    assert r.returncode == 0, r.stderr
    out.unlink()


def test_fire_reads_orange_under_standard_and_agx(monkeypatch):
    """Fire's colours are scene-linear and keep their hue through a filmic view: mean chroma
    (max - min of RGB) over the object's pixels, as the PNG holds them."""
    from core.scene import render
    img, _ = render({"texture": {"preset": "fire"}, "image": {"width": 64, "height": 64, "background": None}})
    views = ["standard"]
    if CONFIGS and pytest.importorskip("PyOpenColorIO"):
        monkeypatch.setenv("OCIO", CONFIGS[0])
        views.append("AgX")
    for view in views:
        d = to_display(img, view)
        on = d[..., 3] > 0.5
        rgb = d[..., :3][on]
        assert (rgb.max(axis=1) - rgb.min(axis=1)).mean() >= 0.3, view
        assert (rgb[:, 0] >= rgb[:, 1]).mean() > 0.95 and (rgb[:, 1] >= rgb[:, 2]).mean() > 0.95  # red > green > blue
