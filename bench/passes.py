"""The exact transform's two ways of taking a pass on a small volume, and the cost model
that picks between them.

    python bench/passes.py [--quick]

On a volume that fits one chunk, each envelope pass of ``core.field.distance`` is taken
either by the lower envelopes (one step per voxel of line, a dozen NumPy calls or more a
step) or by the window (steps until few voxels are open, then the open ones alone). For
each pass of each volume below this times both ways (taking turns, medians), prints what
the pilot predicts and what ``line_pass`` picks, and fits the cost model's constants by
least squares (nanoseconds; the constants in window.py come from such a run). Both ways
give the same bits; the table checks that too.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from core.field.distance import envelope, exact, segment, surface_voxels, window  # noqa: E402
from core.field.io import read_nrrd  # noqa: E402
from core.field.shapes import ball  # noqa: E402

DATA = ROOT.parent / "shared" / "datasets" / "volumes"


def volumes():
    """(name, sites, spacing): surface voxels of small volumes, real and synthetic."""
    from scipy.ndimage import gaussian_filter
    rng = np.random.default_rng(0)
    out = []
    p = DATA / "vtk_headsq.nhdr"
    if p.exists():
        g = read_nrrd(p)
        s = surface_voxels(segment(g.values, 1000.0))
        out += [("VTK head 1.5:3.2:3.2", s, tuple(g.spacing)), ("VTK head, unit voxels", s, (1.0, 1.0, 1.0))]
    p = DATA / "unc_cthead_8bit.nhdr"
    if p.exists():
        m = segment(read_nrrd(p).values, 150.5)
        out += [("CThead / 2", surface_voxels(m[::2, ::2, ::2].copy()), (2.0, 2.0, 2.0)),
                ("CThead / 4", surface_voxels(m[::4, ::4, ::4].copy()), (4.0, 4.0, 4.0)),
                ("CThead crop 60x128x128", surface_voxels(m[20:80, 60:188, 60:188].copy()), (1.0, 1.0, 1.0))]
    out += [("ball r=20 in 64^3", surface_voxels(ball(64, 20)), (1.0, 1.0, 1.0)),
            ("ball r=30 in 96^3", surface_voxels(ball(96, 30)), (1.0, 1.0, 1.0)),
            ("ball r=50 in 128^3", surface_voxels(ball(128, 50)), (1.0, 1.0, 1.0)),
            ("random sites 5 % in 64^3", rng.random((64, 64, 64)) < 0.05, (1.0, 1.0, 1.0)),
            ("random sites 0.5 % in 96^3", rng.random((96, 96, 96)) < 0.005, (1.0, 1.0, 1.0)),
            ("noise blobs 80^3", surface_voxels(gaussian_filter(rng.random((80, 80, 80)), 3) > 0.5),
             (1.0, 1.0, 1.0)),
            ("noise blobs 40x120x120, 2:1:1", surface_voxels(gaussian_filter(rng.random((40, 120, 120)), 4) > 0.5),
             (2.0, 1.0, 1.0))]
    return out


def median_times(fns, rounds):
    """Median time of each function, the functions taking turns ``rounds`` times."""
    times = [[] for _ in fns]
    for _ in range(rounds):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            fn()
            times[i].append(time.perf_counter() - t0)
    return [float(np.median(t)) for t in times]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="3 rounds instead of 9")
    args = ap.parse_args()
    rounds = 3 if args.quick else 9
    print(f"numpy {np.__version__}; medians of {rounds} rounds taking turns\n")
    print("| volume | pass | n × lines | envelope (ms) | window (ms) | window / envelope | predicted | picked | same bits |")
    print("|---|---|---|---|---|---|---|---|---|")
    rows_w, rows_e, t_w, t_e = [], [], [], []
    total = {"envelope": 0.0, "window": 0.0, "picked": 0.0}
    for name, sites, spacing in volumes():
        ints = exact.integer_weights(spacing, sites.shape)
        if ints is None or sites.size > envelope.CHUNK_VOXELS:
            print(f"| {name} | (not a small volume in whole units: envelopes only) |||||||")
            continue
        k, _ = ints
        a, b, c = axes = exact._pass_axes(sites.shape)
        f = exact._row_squared(sites, k[c], np.float32, axes)
        for axis, along in ((1, b), (0, a)):
            w2 = float(k[along])
            n, lines = f.shape[axis], f.size // f.shape[axis]

            def env(f=f, axis=axis, w2=w2):
                x = f.copy()
                envelope.envelope_pass(x, axis, np.sqrt(w2), np.float32)
                return x

            def win(f=f, axis=axis, w2=w2):
                x = f.copy()
                window.window_pass(x, axis, w2)
                return x

            def copy(f=f):
                return f.copy()

            e_out, w_out = env(), win()
            te, tw, tc = median_times((env, win, copy), rounds)
            te, tw = te - tc, tw - tc
            work = window.window_work(f, axis, w2)
            ratio = window.window_cost(f, axis, w2)
            picked = "window" if ratio < window._WINDOW_BELOW else "envelope"
            total["envelope"] += te
            total["window"] += tw
            total["picked"] += tw if picked == "window" else te
            rows_w.append(work)
            t_w.append(tw * 1e9)
            rows_e.append((n, n * lines))
            t_e.append(te * 1e9)
            print(f"| {name} | {'zyx'[along]} | {n} × {lines} | {te * 1e3:.2f} | {tw * 1e3:.2f} | {tw / te:.2f} | "
                  f"{ratio:.2f} | {picked} | {np.array_equal(e_out, w_out)} |")
            f = e_out
    print(f"\nall passes: envelopes {total['envelope'] * 1e3:.1f} ms, windows {total['window'] * 1e3:.1f} ms, "
          f"as picked {total['picked'] * 1e3:.1f} ms ({total['picked'] / total['envelope']:.2f}x the envelopes)")
    # Least squares on relative error: every pass weighs alike, whatever its size.
    A, y = np.array(rows_w, dtype=float), np.array(t_w)
    cw = np.linalg.lstsq(A / y[:, None], np.ones_like(y), rcond=None)[0]
    B, z = np.array(rows_e, dtype=float), np.array(t_e)
    ce = np.linalg.lstsq(B / z[:, None], np.ones_like(z), rcond=None)[0]
    print(f"fitted (ns): dense {cw[0]:.2f} per voxel step, sparse {cw[1]:.2f} per open voxel step, "
          f"{cw[2]:.0f} per window step; envelope {ce[0]:.0f} per step + {ce[1]:.1f} per voxel "
          f"(in window.py: {window._DENSE_NS}, {window._SPARSE_NS}, {window._WINDOW_STEP_NS:.0f}; "
          f"{window._ENVELOPE_STEP_NS:.0f} + {window._ENVELOPE_LINE_NS})")


if __name__ == "__main__":
    main()
