"""Frames on one process against frames on a local Dask cluster (``core.farm``).

    python bench/farm.py [--frames 8] [--workers 2] [--size N]

Fire on the default scene, moving with no keyframes: the frames rendered and written in one
process (``python -m core render --frames``'s way), then as tasks on a local cluster of
single-threaded worker processes (``--dask local:N``), which is started first and timed
apart. Prints the wall times, the speed-up, the overhead per frame (what the workers spent
beyond the one process's work: each worker's own field build, scheduling, moving the scene),
and checks the frames are the same bytes.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from core import farm  # noqa: E402
from core.description.animation import frame_path  # noqa: E402
from core.output.png import write_png  # noqa: E402
from core.scene import FieldCache, render_frames  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--size", type=int, default=256)
    a = ap.parse_args(argv)
    scene = {"texture": {"preset": "fire"}, "image": {"width": a.size, "height": a.size},
             "animation": {"frames": [1, a.frames], "tracks": []}}
    frames = list(range(1, a.frames + 1))
    with tempfile.TemporaryDirectory() as tmp:
        one, many = Path(tmp, "one", "f.png"), Path(tmp, "dask", "f.png")
        one.parent.mkdir()
        many.parent.mkdir()
        t = time.perf_counter()
        for fr, img, _ in render_frames(scene, cache=FieldCache(), frames=frames):
            write_png(frame_path(str(one), fr), img)
        t_one = time.perf_counter() - t
        t = time.perf_counter()
        client, cluster = farm.connect(f"local:{a.workers}")
        t_start = time.perf_counter() - t
        try:
            t = time.perf_counter()
            done = farm.render_frames(scene, frames, str(many), client, progress=None)
            t_dask = time.perf_counter() - t
        finally:
            client.close()
            cluster.close()
        same = all(Path(frame_path(str(one), f)).read_bytes() == Path(frame_path(str(many), f)).read_bytes()
                   for f in frames)
    builds = sum(r["built"] for r in done)
    print(f"{a.frames} frames of fire, {a.size}x{a.size}, one process against a local cluster of {a.workers}")
    print("| run | wall (s) | per frame (s) | speed-up |")
    print("|---|---|---|---|")
    print(f"| one process | {t_one:.2f} | {t_one / a.frames:.2f} | 1.00 |")
    print(f"| --dask local:{a.workers} (cluster running) | {t_dask:.2f} | {t_dask / a.frames:.2f} | "
          f"{t_one / t_dask:.2f} |")
    print(f"| --dask local:{a.workers}, with its start ({t_start:.2f} s) | {t_dask + t_start:.2f} | "
          f"{(t_dask + t_start) / a.frames:.2f} | {t_one / (t_dask + t_start):.2f} |")
    print(f"\noverhead per frame (workers' time beyond the one process's): "
          f"{(t_dask * a.workers - t_one) / a.frames:.2f} s; fields built: {builds} (one per worker); "
          f"frames the same bytes: {same}")


if __name__ == "__main__":
    main()
