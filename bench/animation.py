"""Hypertexture in time: a fire that rises and flickers, rendered and baked frame by frame.

    python bench/animation.py [--frames 48] [--size W H] [--sheet docs/fire_frames.png]

Suzanne with the fire preset at its defaults (flowing up and evolving), no keyframes, 24
frames a second: every frame rendered, then every frame baked (the voxels a VDB sequence
holds, velocity included). Prints the time per frame of each, the field's one build, how
much consecutive frames differ, and writes a contact sheet of every sixth frame.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from core.output.bake import prepare, slabs  # noqa: E402
from core.output.png import write_png  # noqa: E402
from core.scene import FieldCache, render  # noqa: E402

SUZANNE = ROOT.parent / "shared" / "datasets" / "meshes" / "suzanne.obj"


def scene(frames, size):
    return {"source": {"type": "mesh", "path": str(SUZANNE)}, "texture": {"preset": "fire"},
            "camera": {"position": [0.0, -6.5, 1.5], "target": [0.0, 0.0, 0.9], "fov": 40},
            "image": {"width": size[0], "height": size[1]}, "fps": 24,
            "animation": {"frames": [1, frames], "tracks": []}}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=48)
    ap.add_argument("--size", type=int, nargs=2, default=(192, 256), metavar=("W", "H"))
    ap.add_argument("--sheet", default=str(ROOT / "docs" / "fire_frames.png"))
    a = ap.parse_args(argv)
    sc = scene(a.frames, a.size)
    cache = FieldCache()
    images, times, fields = [], [], 0.0
    for fr in range(1, a.frames + 1):
        t = time.perf_counter()
        img, info = render(sc, frame=fr, cache=cache)
        times.append(time.perf_counter() - t)
        fields += info["field_seconds"]
        images.append(img)
    diffs = [float(np.abs(images[i + 1][..., :3] - images[i][..., :3]).mean()) for i in range(len(images) - 1)]
    baked, voxels = [], []
    for fr in range(1, a.frames + 1):
        t = time.perf_counter()
        bk = prepare(sc, frame=fr, cache=cache)
        active = sum(int(np.count_nonzero(part["density"])) for _, part in slabs(bk))
        baked.append(time.perf_counter() - t)
        voxels.append(active)
    print(f"{a.frames} frames of fire on Suzanne, {a.size[0]}x{a.size[1]}, 24 fps, no keyframes")
    print("| run | first frame (s) | per frame after (s) | total (s) |")
    print("|---|---|---|---|")
    print(f"| render | {times[0]:.2f} | {np.mean(times[1:]):.2f} | {sum(times):.1f} |")
    print(f"| bake (density, colour, emission, temperature, velocity) | {baked[0]:.2f} | {np.mean(baked[1:]):.2f} | "
          f"{sum(baked):.1f} |")
    print(f"\nthe field: built once ({fields:.2f} s, in the first frame), {cache.misses} builds or loads, "
          f"{cache.hits} reuses; consecutive frames differ by a mean |RGB| of {np.mean(diffs):.3f} "
          f"({min(diffs):.3f} to {max(diffs):.3f}); active bake voxels per frame {min(voxels):,} to {max(voxels):,}")
    picks = images[::6][:8]
    write_png(a.sheet, np.concatenate(picks, axis=1))
    print(f"wrote {a.sheet}: frames {', '.join(str(1 + 6 * i) for i in range(len(picks)))}")


if __name__ == "__main__":
    main()
