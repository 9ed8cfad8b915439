"""Frames on a Dask cluster (core.farm, --dask) and the Open Job Description templates (farm/openjd)."""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from core.__main__ import main
from core.output.png import read_png

ROOT = Path(__file__).resolve().parents[1]
SCENE = {"texture": {"preset": "fire"}, "field": {"resolution": 32}, "image": {"width": 32, "height": 32}}
pytest.importorskip("distributed")


def one_process(tmp_path, frames=(1, 4)):
    out = tmp_path / "one" / "f.png"
    out.parent.mkdir()
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps(SCENE))
    assert main(["render", str(scene), "--frames", str(frames[0]), str(frames[1]), "--out", str(out)]) == 0
    return scene, {p.name: p.read_bytes() for p in sorted(out.parent.iterdir())}


def test_frames_on_a_local_cluster_are_the_frames_of_one_process(tmp_path, capsys):
    scene, ref = one_process(tmp_path)
    out = tmp_path / "dask" / "f.png"
    out.parent.mkdir()
    assert main(["render", str(scene), "--frames", "1", "4", "--dask", "local:2", "--out", str(out)]) == 0
    got = {p.name: p.read_bytes() for p in sorted(out.parent.iterdir())}
    assert got == ref and len(got) == 4  # bit for bit, and nothing else in the folder
    text = capsys.readouterr().out
    assert "(4 of 4 done" in text and "4 frames in" in text


def test_a_worker_that_dies_mid_frame_loses_nothing(tmp_path):
    """Its frame runs again on another worker, which clears the half-written temporary file."""
    import cloudpickle
    import farm_tasks
    from core import farm
    _, ref = one_process(tmp_path)
    out = tmp_path / "dask" / "f.png"
    out.parent.mkdir()
    cloudpickle.register_pickle_by_value(farm_tasks)
    client, cluster = farm.connect("local:2")
    try:
        done = farm.render_frames(SCENE, [1, 2, 3, 4], str(out), client, progress=None, task=farm_tasks.dies_once)
    finally:
        client.close()
        cluster.close()
        cloudpickle.unregister_pickle_by_value(farm_tasks)
    assert (out.parent / ".died").exists()  # the first attempt did die
    (out.parent / ".died").unlink()
    assert [r["frame"] for r in done] == [1, 2, 3, 4]
    assert {p.name: p.read_bytes() for p in sorted(out.parent.iterdir())} == ref  # no half file left
    # Each worker built the field once at most, and reused it for its other frames.
    builds = {}
    for r in done:
        builds[r["worker"]] = builds.get(r["worker"], 0) + r["built"]
    assert all(n <= 1 for n in builds.values())


def test_dask_errors_are_one_line_before_any_work(tmp_path, capsys):
    for args, match in ((["--dask", "local:2"], "--dask renders frames"),
                        (["--frames", "1", "2", "--dask", "local:0"], "local:N needs a number of workers"),
                        (["--chunk", "2"], "--chunk N needs --frames")):
        assert main(["render", "--size", "8", "8", *args, "--out", str(tmp_path / "x.png")]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and match in err, err
    assert not list(tmp_path.iterdir())


def test_chunks_render_the_frames_they_name(tmp_path):
    out = tmp_path / "f.png"
    assert main(["render", "--size", "16", "16", "--frames", "3", "9", "--chunk", "2", "--out", str(out)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f_0003.png", "f_0004.png"]


OPENJD = shutil.which("openjd", path=os.path.dirname(sys.executable)) or shutil.which("openjd")


@pytest.mark.skipif(OPENJD is None, reason="openjd-cli is not installed (pip install openjd-cli)")
@pytest.mark.parametrize("template", ["scene-frames.yaml", "blend-frames.yaml"])
def test_the_job_templates_pass_openjd_check(template):
    r = subprocess.run([OPENJD, "check", str(ROOT / "farm" / "openjd" / template)], capture_output=True, text=True)
    assert r.returncode == 0 and "passes validation checks" in r.stdout, r.stdout + r.stderr


@pytest.mark.skipif(OPENJD is None, reason="openjd-cli is not installed (pip install openjd-cli)")
def test_the_scene_job_runs_in_chunks_and_writes_the_frames_of_one_process(tmp_path):
    scene, ref = one_process(tmp_path, (1, 5))
    out = tmp_path / "job" / "f.png"
    out.parent.mkdir()
    r = subprocess.run([OPENJD, "run", str(ROOT / "farm" / "openjd" / "scene-frames.yaml"), "--step", "Render",
                        "-p", f"ProjectDir={ROOT}", "-p", f"SceneFile={scene}", "-p", f"OutputFile={out}",
                        "-p", "FrameStart=1", "-p", "FrameEnd=5", "-p", "ChunkSize=2", "-p", f"Python={sys.executable}"],
                       capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert r.returncode == 0 and "Chunks run: 3" in r.stdout, r.stdout[-3000:] + r.stderr[-2000:]
    assert {p.name: p.read_bytes() for p in sorted(out.parent.iterdir())} == ref
    # A missing input fails the task with one clear line from the command line.
    r = subprocess.run([OPENJD, "run", str(ROOT / "farm" / "openjd" / "scene-frames.yaml"), "--step", "Render",
                        "-p", f"ProjectDir={ROOT}", "-p", f"SceneFile={tmp_path / 'gone.json'}",
                        "-p", f"OutputFile={out}", "-p", "FrameEnd=1", "-p", f"Python={sys.executable}"],
                       capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert r.returncode != 0 and "error: [Errno 2] No such file or directory" in r.stdout + r.stderr


NODE = shutil.which("node")
# What the Flamenco Manager gives a job type (its documented author API), played here.
FLAMENCO = r"""
const fs = require("fs");
const made = [];
global.author = {
  Task: (name, type) => { const t = {name, type, commands: [], addCommand(c) { this.commands.push(c); }}; return t; },
  Command: (type, parameters) => ({type, parameters}),
};
global.frameChunker = (frames, size) => {  // Flamenco's: the frames in chunks of size, as ranges
  const all = [];
  for (const part of frames.split(",")) {
    const [a, b] = part.split("-").map(Number);
    for (let f = a; f <= (b === undefined ? a : b); f++) all.push(f);
  }
  const chunks = [];
  for (let i = 0; i < all.length; i += size) {
    const c = all.slice(i, i + size), runs = [];
    for (const f of c) {
      if (runs.length && f === runs[runs.length - 1][1] + 1) runs[runs.length - 1][1] = f; else runs.push([f, f]);
    }
    chunks.push(runs.map(([x, y]) => x === y ? `${x}` : `${x}-${y}`).join(","));
  }
  return chunks;
};
eval(fs.readFileSync(process.argv[2], "utf8") + "\nglobal.JOB_TYPE = JOB_TYPE; global.compileJob = compileJob;");
const job = {settings: {frames: "1-7,9-10", chunk_size: 4, output: "VOLUMES", blendfile: "/shots/it's.blend"},
             addTask(t) { made.push(t); }};
compileJob(job);
console.log(JSON.stringify({settings: JOB_TYPE.settings.map((s) => s.key), tasks: made}));
"""


@pytest.mark.skipif(NODE is None, reason="Node.js is not installed")
def test_the_flamenco_job_type_compiles_chunks_of_blender_tasks(tmp_path):
    harness = tmp_path / "harness.js"
    harness.write_text(FLAMENCO)
    r = subprocess.run([NODE, str(harness), str(ROOT / "farm" / "flamenco" / "hypertexture.js")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["settings"] == ["frames", "chunk_size", "output", "blendfile"]
    assert [t["name"] for t in out["tasks"]] == ["hypertexture-1-4", "hypertexture-5-7,9", "hypertexture-10"]
    second = out["tasks"][1]["commands"]
    assert [c["type"] for c in second] == ["blender-render"] * 2  # 5-7, then 9: unbroken ranges each
    p = second[0]["parameters"]
    assert p["blendfile"] == "/shots/it's.blend" and p["exe"] == "{blender}" and p["args"][:3] == [
        "--python-exit-code", "1", "--python-expr"]
    expr = p["args"][3]
    assert "render_chunk(\"/shots/it's.blend\", 5, 7, 'VOLUMES')" in expr
    compile(expr, "<python-expr>", "exec")  # valid Python, as Blender will run it
    assert "render_chunk(\"/shots/it's.blend\", 9, 9, 'VOLUMES')" in second[1]["parameters"]["args"][3]
