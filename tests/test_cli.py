"""The command line: the built-in default runs, errors are one line on stderr."""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from core.field.io import read_nrrd

ROOT = Path(__file__).resolve().parents[1]


def run(*args, env=None):
    return subprocess.run([sys.executable, "-m", "core", *args], cwd=ROOT, capture_output=True, text=True,
                          env=env)


def test_default_field_summary_and_output(tmp_path):
    out = tmp_path / "f.nrrd"
    r = run("field", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "built-in metaballs" in r.stdout and "surface voxels" in r.stdout
    g = read_nrrd(out)
    assert g.shape == (96, 96, 96) and (g.values < 0).any() and (g.values > 0).any()


def test_errors_are_one_line_without_traceback(tmp_path):
    for args in (["field", "--volume", str(tmp_path / "missing.nhdr"), "--threshold", "1"],
                 ["field", "--method", "nope"],
                 ["field", "--band", "-1"]):
        r = run(*args)
        assert r.returncode == 2
        assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_a_bad_thread_count_in_the_environment_is_one_line_too():
    r = run("render", "--size", "8", "8", env={**os.environ, "HYPERTEXTURE_THREADS": "two"})
    assert r.returncode == 2
    assert r.stderr.strip() == "error: HYPERTEXTURE_THREADS must be a whole number >= 1, got 'two'", r.stderr
    r = run("render", "--size", "8", "8", env={**os.environ, "HYPERTEXTURE_PROCESSES": "yes"})
    assert r.returncode == 2
    assert r.stderr.strip() == ("error: HYPERTEXTURE_PROCESSES must be 0 (threads only) or 1 (fork where safe), "
                                "got 'yes'"), r.stderr


def test_default_render_writes_a_png(tmp_path):
    from core.output.png import read_png
    out = tmp_path / "r.png"
    r = run("render", "--size", "48", "40", "--out", str(out))
    assert r.returncode == 0, r.stderr
    img = read_png(out)
    assert img.shape == (40, 48, 4)
    assert img[..., :3].max() > 100  # something bright: the fire
    r = run("render", "--preset", "nope", "--out", str(tmp_path / "x.png"))
    assert r.returncode == 2 and "unknown preset" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "x.png").exists()
    r = run("render", "--adaptive", "2", "--out", str(tmp_path / "x.png"))
    assert r.returncode == 2 and "march.adaptive: 'tolerance' must lie in [0, 1]" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "x.png").exists()
    r = run("render", "--size", "48", "40", "--adaptive", "0.02", "--out", str(out))
    assert r.returncode == 0, r.stderr


def test_outputs_that_cannot_be_written_or_held_are_refused_before_any_work(tmp_path):
    """The user's own path named (not a temporary file), and an image too large for memory
    refused with the memory it needs, both before the field is built."""
    from core.render.frame import check_image_memory
    r = run("render", "--out", "/proc/x.png")
    assert r.returncode == 2 and "--out /proc/x.png: cannot write in /proc" in r.stderr
    r = run("render", "--out", str(tmp_path / "no" / "x.png"))
    assert r.returncode == 2 and "does not exist" in r.stderr and ".tmp" not in r.stderr
    r = run("render", "--size", "20000", "20000", "--out", str(tmp_path / "x.png"))
    assert r.returncode == 2 and "from 1 to 16384, got 20000" in r.stderr
    r = run("field", "--out", "/proc/f.nrrd")
    assert r.returncode == 2 and "cannot write in /proc" in r.stderr
    with pytest.raises(ValueError, match=r"a 16384 x 16384 image needs about 80\.0 GiB to render, but 6\.0 GiB"):
        check_image_memory(16384, 16384, available=8 << 30)
    check_image_memory(1920, 1080, available=8 << 30)
