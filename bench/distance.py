"""Distance transforms: speed against error, the paper's Table 1/2 columns (and more).

    python bench/distance.py [--volume cthead|cthead-aniso|cthead-scan|headsq|headsq-scan|shell|ball|all] [--quick]

For each method: execution time (best of a few runs in this process), time relative to
our exact transform and to scipy.ndimage.distance_transform_edt (run here, same input),
Mvox/s, peak memory in bytes per voxel (tracemalloc, separate run), and the error of the
signed field against the exact one: range min => max, % incorrect voxels (|error| above
1e-3 of a voxel), mean |error| per voxel. SciPy is a benchmark-only dependency.
"""
from __future__ import annotations

import argparse
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from core.field.distance import classify, distance_field, segment, surface_voxels, unsigned_distance  # noqa: E402
from core.field.io import read_nrrd  # noqa: E402
from core.field.shapes import ball  # noqa: E402

DATA = ROOT.parent / "shared" / "datasets" / "volumes"

PAPER = {  # Satherley & Jones 2002, Tables 1 and 2 (UNC CThead, skull)
    "cityblock": "1.320 s, -2.000 => 76.060, 91.579 %, 12.269071",
    "chamfer": "4.842 s, -0.415 => 11.769, 88.774 %, 2.196785",
    "evdt": "7.540 s, -0.518 => 2.533, 3.449 %, 0.004761",
    "vcvdt": "3.420 s, -0.334 => 0.446, 1.300 %, 0.000644",
    "vcvdt8": "5.470 s, -0.334 => 0.334, 0.343 %, 0.000223",
    "exact": "7560 s (brute force), 0, 0 %, 0",
}


def shell(seed=0):
    """The synthetic shell of shared/reference/vcvdt-reconstruction.md section 6, (113, 256, 256)."""
    from scipy.ndimage import gaussian_filter
    rng = np.random.default_rng(seed)
    shape = (113, 256, 256)
    z, y, x = np.meshgrid(*(np.linspace(-1, 1, n) for n in shape), indexing="ij")
    n1 = gaussian_filter(rng.standard_normal(shape), 6)
    n1 /= n1.std()
    r = np.sqrt((x / .75) ** 2 + (y / .85) ** 2 + (z / .95) ** 2) + .04 * n1
    n2 = gaussian_filter(rng.standard_normal(shape), 3)
    n2 /= n2.std()
    return ((.78 < r) & (r < .86)) | ((n2 > 1.6) & (r < .78) & (z < 0))


def volumes(which):
    out = []
    if which in ("cthead", "cthead-aniso", "cthead-scan", "all"):
        p = DATA / "unc_cthead_8bit.nhdr"
        if p.exists():
            g = read_nrrd(p)
            mask = segment(g.values, 150.5)
            if which in ("cthead", "all"):
                out.append(("UNC CThead 256x256x99, f >= 150.5, unit voxels", mask, (1.0, 1.0, 1.0), True))
            if which in ("cthead-aniso", "all"):
                out.append(("UNC CThead, file spacing 2:1:1 (z:y:x)", mask, tuple(g.spacing), False))
            if which in ("cthead-scan", "all"):  # squared spacings that share no unit, as most scanners write
                out.append(("UNC CThead at a scanner's spacing 1.5:0.957:0.957 (z:y:x)", mask, (1.5, 0.957, 0.957),
                            False))
        else:
            print(f"(skipping CThead: {p} not found)")
    if which in ("headsq", "headsq-scan", "all"):
        p = DATA / "vtk_headsq.nhdr"
        if p.exists():
            g = read_nrrd(p)
            if which in ("headsq", "all"):
                out.append(("VTK headsq 64x64x93 (16-bit), f >= 1000, file spacing 1.5:3.2:3.2",
                            segment(g.values, 1000.0), tuple(g.spacing), False))
            if which in ("headsq-scan", "all"):
                out.append(("VTK headsq at a scanner's spacing 1.5:0.957:0.957", segment(g.values, 1000.0),
                            (1.5, 0.957, 0.957), False))
        else:
            print(f"(skipping headsq: {p} not found)")
    if which in ("shell", "all"):
        out.append(("synthetic shell 113x256x256 (seed 0)", shell(), (1.0, 1.0, 1.0), False))
    if which in ("ball", "all"):
        out.append(("ball r=30 in 96^3", ball(96, 30), (1.0, 1.0, 1.0), False))
    return out


def timed(fn, repeat):
    best, res = np.inf, None
    for _ in range(repeat):
        t = time.perf_counter()
        res = fn()
        best = min(best, time.perf_counter() - t)
    return best, res


def peak_bytes(fn):
    tracemalloc.start()
    tracemalloc.reset_peak()
    fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak


def run(name, mask, spacing, paper, quick, bands):
    import scipy.ndimage as ndi
    s0 = surface_voxels(mask)
    sign = classify(mask, s0)
    n = mask.size
    print(f"\n### {name}\n")
    print(f"shape {mask.shape}, spacing {spacing}, {int(s0.sum())} surface voxels\n")
    rep = 1 if quick else 3
    t_scipy, ref = timed(lambda: ndi.distance_transform_edt(~s0, sampling=spacing), rep)
    ref = ref * sign
    mem_scipy = peak_bytes(lambda: ndi.distance_transform_edt(~s0, sampling=spacing)) / n
    t_exact, _ = timed(lambda: unsigned_distance(s0, spacing), rep)
    tol = 1e-3 * min(spacing)
    rows = [("scipy edt", t_scipy, mem_scipy, None)]
    methods = ["exact"] + [f"band {b:g}" for b in bands] + ["vcvdt", "vcvdt8", "evdt", "chamfer", "cityblock"]
    if quick:
        methods = [m for m in methods if m != "evdt"]
    for m in methods:
        if m.startswith("band"):
            w = float(m.split()[1]) * min(spacing)
            fn = lambda w=w: unsigned_distance(s0, spacing, "exact", band=w)
        else:
            fn = lambda m=m: unsigned_distance(s0, spacing, m)
        r = 1 if (m in ("evdt", "vcvdt8") or quick) else rep
        t, d = (t_exact, None) if m == "exact" else timed(fn, r)
        if d is None:
            d = fn()
        mem = peak_bytes(fn) / n
        rows.append((m, t, mem, d.astype(np.float64) * sign))
    print("| method | time (s) | × exact | × scipy | Mvox/s | peak B/voxel | error range min ⇒ max | % incorrect | mean abs error | paper (time, range, %, mean) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for m, t, mem, d in rows:
        if d is None:
            err = "", "", ""
        else:
            e = d - ref
            if m.startswith("band"):
                w = float(m.split()[1]) * min(spacing)
                inside = np.abs(ref) <= w
                e = np.where(inside, e, 0.0)
                bad = np.abs(d[~inside]) > np.abs(ref[~inside]) + 1e-4
                err = (f"{e.min():+.3f} ⇒ {e.max():+.3f} (in band)", f"{100 * np.mean(np.abs(e) > tol):.3f}",
                       f"bound violated: {int(bad.sum())}")
            else:
                err = (f"{e.min():+.3f} ⇒ {e.max():+.3f}", f"{100 * np.mean(np.abs(e) > tol):.3f}",
                       f"{np.abs(e).mean():.6f}")
        key = m if m in PAPER else ""
        print(f"| {m} | {t:.3f} | {t / t_exact:.2f} | {t / t_scipy:.2f} | {n / t / 1e6:.1f} | {mem:.1f} | "
              f"{err[0]} | {err[1]} | {err[2]} | {PAPER.get(key, '') if paper else ''} |")


def pipelines(mask, spacing, rep):
    """The whole signed call against SciPy doing the same work in one run: surface voxels
    (SciPy: a 3x3x3 binary erosion), the transform, the sign. The three calls take turns,
    ``rep`` rounds or more (small volumes: rounds for about 3 s), and each keeps its best,
    so a slow spell on this shared machine falls on all three alike."""
    import scipy.ndimage as ndi

    def scipy_pipe():
        s = mask & ~ndi.binary_erosion(mask, np.ones((3, 3, 3), bool), border_value=1)
        d = ndi.distance_transform_edt(~s, sampling=spacing).astype(np.float32)
        d[mask & ~s] *= -1
        return d
    calls = (scipy_pipe, lambda: distance_field(mask, spacing=spacing),
             lambda: distance_field(mask, spacing=spacing, band=8 * min(spacing)))
    best = [np.inf] * 3
    t_start, rounds = time.perf_counter(), 0
    while rounds < rep or (rounds < 100 and time.perf_counter() - t_start < 3.0):
        for i, fn in enumerate(calls):
            best[i] = min(best[i], timed(fn, 1)[0])
        rounds += 1
    t_s, t_o, t_b = best
    print(f"\nwhole signed call from the mask (surface voxels, transform, sign; best of {rounds} taking turns): "
          f"SciPy's pipeline {t_s:.3f} s, ours {t_o:.3f} s ({t_o / t_s:.2f}x), "
          f"ours with a band of 8 voxels {t_b:.3f} s ({t_b / t_s:.2f}x)")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--volume", default="all", choices=["cthead", "cthead-aniso", "cthead-scan", "headsq",
                                                      "headsq-scan", "shell", "ball", "all"])
    ap.add_argument("--quick", action="store_true", help="one run per method, no EVDT")
    ap.add_argument("--bands", default="2,4,8", help="band widths in voxels for the banded exact rows")
    args = ap.parse_args()
    bands = [float(b) for b in args.bands.split(",") if b]
    import numpy
    print(f"numpy {numpy.__version__}; times are best of {1 if args.quick else 3} runs (EVDT, 8VCVDT: one)")
    for name, mask, spacing, paper in volumes(args.volume):
        run(name, mask, spacing, paper, args.quick, bands)
        pipelines(mask, spacing, 1 if args.quick else 5)


if __name__ == "__main__":
    main()
