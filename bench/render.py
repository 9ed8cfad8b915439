"""Rendering: speed against error for the default scene and a CT head.

    python bench/render.py [--quick] [--size N] [--picture docs/cthead.png] [--hd]

For each scene: a reference render at a fine step (a quarter voxel, no skipping) and a
converged one (a sixteenth), then the texture's own settings (a lattice refined where it
meets the medium: ``core.render.march``) and plain marches at coarser steps, with and
without empty-space skipping. Columns: step / stride (voxels), skipping, jitter, time
(march only; the distance field is built once per scene and timed apart), the time over a
plain one-voxel march's, adaptive pixels (``march.adaptive``), pixels marched (share),
samples evaluated, samples skipped, RMSE and max error of RGBA against the reference and
against the converged one, and the images' max difference between skip and no-skip at the
same step (should be ~0). ``--hd`` adds fire and fur on the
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


def _label(step, stride):
    return "own" if step is None else (f"{step:g}" if stride == step else f"{step:g} / {stride:g}")


def run(name, scene, steps, skips=(False, True), adaptive=(), ref_step=0.25, truth_step=1 / 16, turns=3):
    """Rows per (step, stride) in voxels (None: the texture's own, the default); with
    ``skips`` = (True,) only skipping (the reference too: skipping leaves the image equal to
    the last bit, which the other rows check). Each ``march.adaptive`` setting in ``adaptive``
    adds a row per step (skipping on). Errors are against the plain march at ``ref_step``
    and, where ``truth_step`` is given, against one at that step (converged: the quarter
    voxel's own error shows there). The texture's own settings and a plain one-voxel step
    are timed taking turns, best of ``turns``, with jitter off and on (the default)."""
    s = validate(scene)
    t = time.perf_counter()
    field = build_field(s)
    t_field = time.perf_counter() - t
    h = float(field.grid.spacing.min())
    print(f"\n#### {name}\n\ngrid {field.grid.shape}, voxel {h:.4g}, field built in {t_field:.2f} s\n")

    def march(step, stride, **m):
        own = {} if step is None else {"step": step * h, "stride": stride * h}
        return {**scene, "march": {"skip": True, "jitter": False, **own, **m}}

    ref, info = render(march(ref_step, ref_step, skip=skips == (True,)), field=field)
    t_ref = info["march_seconds"]
    truth = None
    if truth_step:
        truth, tinfo = render(march(truth_step, truth_step, skip=skips == (True,)), field=field)
        e = ref - truth
        print(f"reference: a plain march at {ref_step:g} voxel, {t_ref:.2f} s ({info['samples']} samples); "
              f"against a {truth_step:g}-voxel march ({tinfo['march_seconds']:.1f} s) it has RMSE "
              f"{np.sqrt(np.mean(e ** 2)):.4f} and a largest error of {np.abs(e).max():.4f}\n")
    else:
        print(f"reference: a plain march at {ref_step:g} voxel, {t_ref:.2f} s ({info['samples']} samples)\n")
    print("| step / stride (voxels) | skipping | jitter | adaptive pixels | march (s) | × one voxel | "
          "pixels marched | samples | skipped | RMSE | max error | RMSE, max vs converged | "
          "skip vs no-skip max diff |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    n = ref.shape[0] * ref.shape[1]
    base = {}
    for _ in range(turns):  # the default against a plain voxel step, taking turns
        for key, m in (("voxel", march(1.0, 1.0)), ("own", march(None, None)),
                       ("own, jitter", march(None, None, jitter=True))):
            img, inf = render(m, field=field)
            if key not in base or inf["march_seconds"] < base[key][1]["march_seconds"]:
                base[key] = (img, inf)

    def row(step, stride, skip, ad, img, inf, jitter=False, diff=""):
        e = img.astype(np.float64) - ref
        label = "no" if not ad else f"{ad['tolerance']:g}, {inf['adaptive_levels']} levels" + (
            "" if ad.get("levels") else " (auto)")
        conv = ""
        if truth is not None:
            et = img.astype(np.float64) - truth
            conv = f"{np.sqrt(np.mean(et ** 2)):.4f}, {np.abs(et).max():.3f}"
        own = "own " + f"({inf['step'] / h:g} / {inf['stride'] / h:g})" if step is None else _label(step, stride)
        print(f"| {own} | {'yes' if skip else 'no'} | {'yes' if jitter else 'no'} | {label} | "
              f"{inf['march_seconds']:.2f} | {inf['march_seconds'] / base['voxel'][1]['march_seconds']:.2f} | "
              f"{inf['pixels_marched'] / n:.3f} | {inf['samples']} | {inf['skipped']} | "
              f"{np.sqrt(np.mean(e ** 2)):.4f} | {np.abs(e).max():.4f} | {conv} | {diff} |", flush=True)

    if (None, None) not in steps:
        row(None, None, True, None, *base["own"])
    row(None, None, True, None, *base["own, jitter"], jitter=True)
    for step, stride in steps:
        imgs = {}
        for skip, ad in [(sk, None) for sk in skips] + [(True, a) for a in adaptive]:
            known = {(1.0, 1.0): "voxel", (None, None): "own"}.get((step, stride))
            if known and skip and ad is None:
                img, inf = base[known]
            else:
                img, inf = render(march(step, stride, skip=skip, adaptive=ad), field=field)
            if ad is None:
                imgs[skip] = img
            diff = f"{np.abs(imgs[True] - imgs[False]).max():.2e}" if skip and ad is None and False in imgs else ""
            row(step, stride, skip, ad, img, inf, diff=diff)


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
    steps = [(0.5, 0.5), (1.0, 1.0), (2.0, 2.0), (0.25, 2.0)] if not args.quick else [(1.0, 1.0)]
    img = {"width": args.size, "height": args.size}
    adaptive = [{"tolerance": 0.02, "levels": 2}]
    # Marches of a few tenths of a second: more turns, or one slow turn of a side moves the ratio by 0.2.
    run("default scene: fire on a dodecahedron", {"image": img}, steps, adaptive=adaptive, turns=9)
    if CTHEAD.exists():
        run("UNC CThead (bone, f >= 150.5), noise", {
            "source": {"type": "volume", "path": str(CTHEAD), "threshold": 150.5},
            "texture": {"preset": "noise"}, "image": img,
            "camera": {"position": [128, -420, 280], "target": [128, 128, 99], "up": [0, 0, 1], "fov": 40}},
            steps, adaptive=adaptive, turns=9)
    else:
        print(f"(skipping the CThead: {CTHEAD} not found)")
    if args.hd and PAWN.exists():
        hd = {"source": {"type": "mesh", "path": str(PAWN)}, "image": {"width": 1920, "height": 1080}}
        adaptive = [{"tolerance": 0.02}] + adaptive + [{"tolerance": 0.05, "levels": 2},
                                                       {"tolerance": 0.02, "levels": 3}]
        run("chess pawn on fire, 1920 x 1080", hd, [(1.0, 1.0), (None, None)], skips=(True,), adaptive=adaptive)
        # Fur asks for a 0.3-voxel step (its strands are thin): its reference is a third of that.
        run("chess pawn with fur, 1920 x 1080", {**hd, "texture": {"preset": "fur"}}, [(None, None)], skips=(True,),
            adaptive=adaptive[:3], ref_step=0.1, truth_step=None, turns=1)
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2 ** 20  # KiB on Linux
        print(f"\npeak memory of this process so far: {peak:.2f} GiB")
    if args.picture and CTHEAD.exists():
        cthead_picture(args.picture, args.size)


if __name__ == "__main__":
    main()
