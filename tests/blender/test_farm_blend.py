"""The .blend job template (farm/openjd/blend-frames.yaml) run for real with ``openjd run``:
a saved file renders on a "farm" (another process, another folder) as it does here, from
its hypertextured objects, with its paths relative to it; a missing file fails in one line."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.blender.test_addon import blender_config, png_as_saved

try:
    import bpy
except ImportError:
    bpy = None

ROOT = Path(__file__).resolve().parents[2]
OPENJD = shutil.which("openjd", path=os.path.dirname(sys.executable)) or shutil.which("openjd")


def _job(tmp_path, blend, end, chunk):
    blender = tmp_path / "blender"  # Blender, as the bpy module plays it
    blender.write_text(f"#!/bin/sh\nexec '{sys.executable}' '{ROOT / 'tests' / 'blender' / 'blender_shim.py'}' \"$@\"\n")
    blender.chmod(0o755)
    farm = tmp_path / "farm"
    farm.mkdir(exist_ok=True)
    env = {k: v for k, v in os.environ.items() if k != "BLENDER_USER_RESOURCES"}
    env["BLENDER_USER_RESOURCES"] = str(tmp_path / "farm-user")
    return subprocess.run([OPENJD, "run", str(ROOT / "farm" / "openjd" / "blend-frames.yaml"), "--step", "Render",
                           "-p", f"BlendFile={blend}", "-p", "FrameStart=1", "-p", f"FrameEnd={end}",
                           "-p", f"ChunkSize={chunk}", "-p", f"Blender={blender}"],
                          capture_output=True, text=True, cwd=farm, env=env, timeout=900)


@pytest.mark.skipif(OPENJD is None, reason="openjd-cli is not installed (pip install openjd-cli)")
def test_a_saved_file_renders_its_frames_on_the_farm_in_chunks(suzanne, fresh, tmp_path, monkeypatch):
    sc = bpy.context.scene
    sc.render.filepath = "//frames/f_####"  # relative: beside the .blend wherever it lands
    sc.render.image_settings.file_format = "PNG"
    bpy.ops.object.select_all(action="DESELECT")  # the selection plays no part
    shot = tmp_path / "shot"
    shot.mkdir()
    blend = shot / "shot.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    r = _job(tmp_path, blend, end=3, chunk=2)
    assert r.returncode == 0 and "Chunks run: 2" in r.stdout, r.stdout[-3000:] + r.stderr[-2000:]
    frames = sorted(p.name for p in (shot / "frames").iterdir())
    assert frames == ["f_0001.png", "f_0002.png", "f_0003.png"]
    a, b = (png_as_saved(shot / "frames" / f) for f in frames[:2])
    assert a[..., 3].max() > 0.5 and np.abs(a - b).max() > 10 / 255  # the fire, moving
    # The same frame rendered here, from the same file, seen through its view (AgX): the same picture.
    sc.frame_set(2)
    ref, _ = fresh.core.scene.render(fresh.hypertexture_addon.bridge.scene_dict(bpy.context))
    monkeypatch.setenv("OCIO", blender_config())
    seen = fresh.core.output.view.to_display(ref, sc.view_settings.view_transform)
    on = ref[..., 3] > 0.01
    assert sc.view_settings.view_transform == "AgX" and np.abs(b[on] - seen[on]).max() <= 1.01 / 255


@pytest.mark.skipif(OPENJD is None, reason="openjd-cli is not installed (pip install openjd-cli)")
def test_a_missing_file_fails_the_task_in_one_line(fresh, tmp_path):
    r = _job(tmp_path, tmp_path / "nowhere.blend", end=1, chunk=1)
    assert r.returncode != 0
    errors = [line for line in (r.stdout + r.stderr).splitlines() if "error: " in line]
    assert errors and errors[0].endswith("nowhere.blend: Blender could not open it"), r.stdout[-2000:]


@pytest.mark.skipif(OPENJD is None, reason="openjd-cli is not installed (pip install openjd-cli)")
def test_a_missing_input_of_a_saved_file_fails_the_task_in_one_line(fresh, tmp_path):
    """A volume file the .blend names relatively (//) that is not beside it on the farm."""
    bpy.ops.object.empty_add()
    holder = bpy.context.active_object
    holder.hypertexture.enabled = True
    holder.hypertexture.source = "VOLUME"
    holder.hypertexture.volume_path = "//scans/head.nrrd"
    bpy.context.scene.render.filepath = "//frames/f_####"
    blend = tmp_path / "shot.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    r = _job(tmp_path, blend, end=1, chunk=1)
    assert r.returncode != 0
    errors = [line for line in (r.stdout + r.stderr).splitlines() if "error: " in line]
    assert errors and str(tmp_path / "scans" / "head.nrrd") in errors[0], r.stdout[-2000:]
    assert not (tmp_path / "frames").exists()
