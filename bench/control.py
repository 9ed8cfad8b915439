"""Controlling hypertexture: the paper's Fig. 10a, 11a, 11b and 12 counterparts.

    python bench/control.py [--quick] [--size N] [--out docs/control.png]

Renders each figure (a layered, clipped or blended scene, or an animation), prints a table
(grid, field and march time, samples evaluated), then the cost of layering: the same image
area rendered with one texture and with a blended pair, and the seam across a clip plane
(largest jump between neighbouring pixels along the image column crossing it) with a hard
clip and with a blend. Writes all images side by side to ``--out``.

- Fig. 10a (the melted tank barrel, camouflage elsewhere): the Utah teapot, its spout melted
  (a plane clip), bozo camouflage on the rest.
- Fig. 11a: fire fading down a sphere (a plane clip with a wide blend into the bare soft object).
- Fig. 11b: fire blended into melting across a plane.
- Fig. 12: four frames of a melting animation, the noise frequency rising per frame.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from core.output.png import write_png  # noqa: E402
from core.scene import FieldCache, render, render_frames  # noqa: E402

TEAPOT = ROOT.parent / "shared" / "datasets" / "meshes" / "utah_teapot.obj"
SPHERE = {"type": "shape", "name": "icosphere"}
SIDE = {"position": [0.0, -4.6, 0.9], "target": [0.0, 0.0, 0.15], "up": [0, 0, 1], "fov": 38}
TALL = {"position": [0.0, -7.0, 1.6], "target": [0.0, 0.0, 1.0], "up": [0, 0, 1], "fov": 38}  # room for flames
EQUATOR = {"type": "plane", "normal": [0, 0, 1], "offset": 0.0}


def melt_y(amplitude, frequency):
    """The melt preset's chain with its drips along -y (the teapot stands on y)."""
    return {"chain": [{"op": "warp", "kind": "turbulence", "amplitude": amplitude, "frequency": frequency,
                       "octaves": 3, "axes": "y", "sign": 1.0}, {"op": "gain", "g": 0.8}],
            "colour": {"model": "solid", "rgb": [0.1706, 0.214, 0.1]}, "opacity": 30.0}  # scene-linear


def figures(size):
    img = {"width": size, "height": size}
    out = []
    if TEAPOT.exists():
        out.append(("Fig. 10a: teapot, spout melted, camouflage elsewhere", {
            "source": {"type": "mesh", "path": str(TEAPOT)}, "field": {"resolution": 128},
            "r_outer": 0.08, "texture": {"preset": "camouflage"},
            "layers": [{"texture": melt_y(0.25, 4.0), "blend": 0.15,
                        "clip": {"type": "plane", "normal": [1, 0, 0], "offset": -2.3}}],
            "camera": {"position": [3.0, 5.5, -10.0], "target": [0.6, 1.4, 0.0], "up": [0, 1, 0], "fov": 34},
            "light": {"direction": [0.4, 0.8, -0.6], "ambient": 0.35}, "image": img}))
    else:
        print(f"(skipping Fig. 10a: {TEAPOT} not found)")
    out.append(("Fig. 11a: fire fading down a sphere", {
        "source": SPHERE, "texture": {"preset": "fire"}, "camera": TALL, "image": img,
        "layers": [{"texture": {"chain": []}, "blend": 0.9, "clip": {**EQUATOR, "invert": True}}]}))
    out.append(("Fig. 11b: fire blended into melting", {
        "source": SPHERE, "texture": {"preset": "fire"}, "camera": TALL, "image": img,
        "layers": [{"texture": {"preset": "melt"}, "blend": 0.5, "clip": {**EQUATOR, "invert": True}}]}))
    return out


MELTING = {"source": SPHERE, "texture": {"preset": "melt", "amplitude": 0.3, "flow": [0, 0, 0]}, "camera": SIDE,
           "animation": {"frames": [1, 4], "tracks": [
               {"path": "texture.frequency", "keys": [[1, 1.0], [4, 6.0]]}]}}


def seam(img, col_frac=0.5):
    """Largest jump between vertically neighbouring pixels in the middle column (RGB)."""
    c = img[:, int(img.shape[1] * col_frac), :3].astype(np.float64)
    return float(np.abs(np.diff(c, axis=0)).max())


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="small images")
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--out", default=str(ROOT / "docs" / "control.png"))
    args = ap.parse_args()
    size = 96 if args.quick else args.size
    cache = FieldCache()
    images = []
    print("| figure | grid | field (s) | march (s) | samples | skipped |")
    print("|---|---|---|---|---|---|")
    for name, scene in figures(size):
        im, info = render(scene, cache=cache)
        images.append(im)
        print(f"| {name} | {info['grid']} | {info['field_seconds']:.2f} | {info['march_seconds']:.2f} | "
              f"{info['samples']} | {info['skipped']} |", flush=True)
    melting = {**MELTING, "image": {"width": size, "height": size}}
    t = time.perf_counter()
    for frame, im, info in render_frames(melting, cache=cache):
        images.append(im)
        print(f"| Fig. 12: melting, frame {frame} (frequency rising) | {info['grid']} | "
              f"{info['field_seconds']:.2f} | {info['march_seconds']:.2f} | {info['samples']} | "
              f"{info['skipped']} |", flush=True)
    print(f"\nFig. 12: 4 frames in {time.perf_counter() - t:.2f} s; the field was built once "
          f"(cache: {cache.misses} builds or loads, {cache.hits} reuses in this run)")

    # Cost and seams: fire over melt across the equator, hard and blended, against fire alone.
    base = {"source": SPHERE, "camera": SIDE, "image": {"width": size, "height": size},
            "texture": {"preset": "fire"}, "march": {"jitter": False}}
    one, i1 = render(base, cache=cache)
    print("\n| fire above, melt below | march (s) | samples | time / fire alone | seam (max RGB jump) |")
    print("|---|---|---|---|---|")
    print(f"| fire alone | {i1['march_seconds']:.2f} | {i1['samples']} | 1.00 | {seam(one):.3f} |")
    for width in (0.0, 0.25, 0.5):
        scene = {**base, "layers": [{"texture": {"preset": "melt"}, "blend": width,
                                     "clip": {**EQUATOR, "invert": True}}]}
        im, info = render(scene, cache=cache)
        label = "hard clip (width 0)" if width == 0 else f"blend width {width}"
        print(f"| {label} | {info['march_seconds']:.2f} | {info['samples']} | "
              f"{info['march_seconds'] / i1['march_seconds']:.2f} | {seam(im):.3f} |", flush=True)
    strip = np.concatenate(images, axis=1)
    write_png(args.out, strip)
    print(f"\nwrote {args.out} ({strip.shape[1]}x{strip.shape[0]})")


if __name__ == "__main__":
    main()
