"""Rendering: speed against error for the default scene and a CT head.

    python bench/render.py [--quick] [--size N] [--picture docs/cthead.png] [--hd]

For each scene: a reference render at a fine step (a quarter voxel, no skipping), then
renders at coarser steps with and without empty-space skipping. Columns: step (voxels),
skipping, time (march only; the distance field is built once per scene and timed apart),
adaptive pixels (``march.adaptive``), pixels marched (share), samples evaluated, samples
skipped, RMSE and max error of RGBA against the reference, and the images' max difference
between skip and no-skip at the same step (should be ~0). ``--hd`` adds fire and fur on the
chess pawn at 1920 x 1080, with adaptive-pixel rows, and the process's peak memory.
Noise throughput (points per second per octave) is measured first. ``--picture`` also
renders docs/rendering.md's CThead picture (noise, fire, fractal on the bone surface, default settings).
"""
from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from core.output.png import write_png  # noqa: E402
from core.texture.noise import noise  # noqa: E402
from core.scene import FieldCache, build_field, render, validate  # noqa: E402

CTHEAD = ROOT.parent / "shared" / "datasets" / "volumes" / "unc_cthead_8bit.nhdr"
PAWN = ROOT.parent / "shared" / "datasets" / "meshes" / "chess_pawn.obj"


def noise_rate():
    p = np.random.default_rng(0).random((1_000_000, 3)) * 50
    out = []
    for dt in (np.float64, np.float32):
        best = np.inf
        for _ in range(3):
            t = time.perf_counter()
            noise(p, dtype=dt)
            best = min(best, time.perf_counter() - t)
        out.append((dt.__name__, p.shape[0] / best))
    return out


def run(name, scene, steps, skips=(False, True), adaptive=(), ref_step=0.25):
    """Rows per step; with ``skips`` = (True,) only skipping (the reference too: skipping
    leaves the image equal to the last bit, which the other rows check). Each
    ``march.adaptive`` setting in ``adaptive`` adds a row per step (skipping on)."""
    s = validate(scene)
    t = time.perf_counter()
    field = build_field(s)
    t_field = time.perf_counter() - t
    h = float(field.grid.spacing.min())
    print(f"\n#### {name}\n\ngrid {field.grid.shape}, voxel {h:.4g}, field built in {t_field:.2f} s\n")
    print("| step (voxels) | skipping | adaptive pixels | march (s) | pixels marched | samples | skipped | RMSE | "
          "max error | skip vs no-skip max diff |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    ref_skip = skips == (True,)
    ref, info = render({**scene, "march": {"step": ref_step * h, "skip": ref_skip, "jitter": False}}, field=field)
    print(f"| {ref_step:g} (reference) | {'yes' if ref_skip else 'no'} | no | {info['march_seconds']:.2f} | 1 | "
          f"{info['samples']} | {info['skipped']} | 0 | 0 | |", flush=True)
    n = ref.shape[0] * ref.shape[1]
    for st in steps:
        imgs = {}
        for skip, ad in [(sk, None) for sk in skips] + [(True, a) for a in adaptive]:
            img, info = render({**scene, "march": {"step": st * h, "skip": skip, "jitter": False, "adaptive": ad}},
                               field=field)
            if ad is None:
                imgs[skip] = img
            e = img.astype(np.float64) - ref
            diff = f"{np.abs(imgs[True] - imgs[False]).max():.2e}" if skip and ad is None and False in imgs else ""
            label = "no" if not ad else f"{ad['tolerance']:g}, {info['adaptive_levels']} levels" + (
                "" if ad.get("levels") else " (auto)")
            print(f"| {st:g} | {'yes' if skip else 'no'} | {label} | {info['march_seconds']:.2f} | "
                  f"{info['pixels_marched'] / n:.3f} | {info['samples']} | {info['skipped']} | "
                  f"{np.sqrt(np.mean(e ** 2)):.4f} | {np.abs(e).max():.4f} | {diff} |", flush=True)


def cthead_picture(path, size):
    cache = FieldCache()
    # The scan runs from the crown down ("up": "-z" stands it upright); the face looks to +y.
    base = {"source": {"type": "volume", "path": str(CTHEAD), "threshold": 150.5, "up": "-z"},
            "image": {"width": size, "height": size},
            "camera": {"position": [128, 600, 100], "target": [128, 128, 100], "up": [0, 0, 1], "fov": 34},
            "light": {"direction": [-0.3, 1.0, 0.4]}}
    imgs = [render({**base, "texture": {"preset": p}}, cache=cache)[0] for p in ("noise", "fire", "fractal")]
    write_png(path, np.concatenate(imgs, axis=1))
    print(f"\nwrote {path}")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--picture", help="also write the CThead picture (PNG) here")
    ap.add_argument("--hd", action="store_true", help="also fire and fur on the chess pawn at 1920 x 1080 (≈ 15 min)")
    args = ap.parse_args()
    for dt, rate in noise_rate():
        print(f"noise throughput ({dt}): {rate / 1e6:.2f} M points/s per octave")
    steps = [0.5, 1.0, 2.0] if not args.quick else [1.0]
    img = {"width": args.size, "height": args.size}
    adaptive = [{"tolerance": 0.02, "levels": 2}]
    run("default scene: fire on a dodecahedron", {"image": img}, steps, adaptive=adaptive)
    if CTHEAD.exists():
        run("UNC CThead (bone, f >= 150.5), noise", {
            "source": {"type": "volume", "path": str(CTHEAD), "threshold": 150.5},
            "texture": {"preset": "noise"}, "image": img,
            "camera": {"position": [128, -420, 280], "target": [128, 128, 99], "up": [0, 0, 1], "fov": 40}},
            steps, adaptive=adaptive)
    else:
        print(f"(skipping the CThead: {CTHEAD} not found)")
    if args.hd and PAWN.exists():
        hd = {"source": {"type": "mesh", "path": str(PAWN)}, "image": {"width": 1920, "height": 1080}}
        adaptive = [{"tolerance": 0.02}] + adaptive + [{"tolerance": 0.05, "levels": 2},
                                                       {"tolerance": 0.02, "levels": 3}]
        run("chess pawn on fire, 1920 x 1080", hd, [1.0, 2.0], skips=(True,), adaptive=adaptive)
        # Fur asks for a 0.3-voxel step (its strands are thin): its reference is a third of that.
        run("chess pawn with fur, 1920 x 1080", {**hd, "texture": {"preset": "fur"}}, [0.3], skips=(True,),
            adaptive=adaptive[:3], ref_step=0.1)
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2 ** 20  # KiB on Linux
        print(f"\npeak memory of this process so far: {peak:.2f} GiB")
    if args.picture and CTHEAD.exists():
        cthead_picture(args.picture, args.size)


if __name__ == "__main__":
    main()
