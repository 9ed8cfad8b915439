"""The exact transform's two ways of taking a pass on a small volume, and the cost model
that picks between them.

    python bench/passes.py [--quick]

On a volume that fits one chunk, each envelope pass of ``core.field.distance`` is taken
either by the lower envelopes (one step per voxel of line, a dozen NumPy calls or more a
step) or by the window (steps until few voxels are open, then the open ones alone), in the
pass's working precision (float32 in whole units, float64 where a squared spacing shares
no unit with the others). For each pass the transform takes on each volume below (recorded
by running it) this times both ways (taking turns, medians), prints what the pilot
predicts and what ``line_pass`` picks, and fits the cost model's constants per precision
by least squares (nanoseconds; the constants in window.py come from such a run). Both
ways give the same bits; the table checks that too.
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
SCAN = (1.5, 0.957, 0.957)  # a scanner's spacing: the slices' squared spacing shares no unit with the pixels


def volumes():
    """(name, sites, spacing): surface voxels of small volumes, real and synthetic."""
    from scipy.ndimage import gaussian_filter
    rng = np.random.default_rng(0)
    out = []
    p = DATA / "vtk_headsq.nhdr"
    if p.exists():
        g = read_nrrd(p)
        s = surface_voxels(segment(g.values, 1000.0))
        out += [("VTK head 1.5:3.2:3.2", s, tuple(g.spacing)), ("VTK head, unit voxels", s, (1.0, 1.0, 1.0)),
                ("VTK head 1.5:0.957:0.957", s, SCAN)]
    p = DATA / "unc_cthead_8bit.nhdr"
    if p.exists():
        m = segment(read_nrrd(p).values, 150.5)
        out += [("CThead / 2", surface_voxels(m[::2, ::2, ::2].copy()), (2.0, 2.0, 2.0)),
                ("CThead / 4", surface_voxels(m[::4, ::4, ::4].copy()), (4.0, 4.0, 4.0)),
                ("CThead crop 60x128x128", surface_voxels(m[20:80, 60:188, 60:188].copy()), (1.0, 1.0, 1.0)),
                ("CThead / 2, 3:1.914:1.914", surface_voxels(m[::2, ::2, ::2].copy()), tuple(2 * x for x in SCAN))]
    out += [("ball r=20 in 64^3", surface_voxels(ball(64, 20)), (1.0, 1.0, 1.0)),
            ("ball r=30 in 96^3", surface_voxels(ball(96, 30)), (1.0, 1.0, 1.0)),
            ("ball r=50 in 128^3", surface_voxels(ball(128, 50)), (1.0, 1.0, 1.0)),
            ("random sites 5 % in 64^3", rng.random((64, 64, 64)) < 0.05, (1.0, 1.0, 1.0)),
            ("random sites 0.5 % in 96^3", rng.random((96, 96, 96)) < 0.005, (1.0, 1.0, 1.0)),
            ("noise blobs 80^3", surface_voxels(gaussian_filter(rng.random((80, 80, 80)), 3) > 0.5),
             (1.0, 1.0, 1.0)),
            ("noise blobs 40x120x120, 2:1:1", surface_voxels(gaussian_filter(rng.random((40, 120, 120)), 4) > 0.5),
             (2.0, 1.0, 1.0)),
            ("ball r=30 in 96^3, 1.5:0.957:0.957", surface_voxels(ball(96, 30)), SCAN),
            ("random sites 5 % in 64^3, 1.5:0.957:0.957", rng.random((64, 64, 64)) < 0.05, SCAN),
            ("noise blobs 80^3, 1:2^0.25:pi", surface_voxels(gaussian_filter(rng.random((80, 80, 80)), 3) > 0.5),
             (1.0, 2 ** 0.25, np.pi))]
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


def recorded_passes(sites, spacing):
    """The line passes ``exact.edt`` takes on ``sites``: [(f before the pass, axis, w, w2,
    working dtype)], recorded by running it."""
    seen = []
    real = exact.line_pass

    def record(f, axis, w, w2, work):
        seen.append((f.copy(), axis, float(w), float(w2), np.dtype(work).type))
        real(f, axis, w, w2, work)
    exact.line_pass = record
    try:
        exact.edt(sites, spacing)
    finally:
        exact.line_pass = real
    return seen


def fit(rows_w, t_w, rows_e, t_e):
    """Least squares on relative error (every pass weighs alike, whatever its size):
    (dense, sparse, window step) and (envelope step, envelope line) in ns."""
    A, y = np.array(rows_w, dtype=float), np.array(t_w)
    cw = np.linalg.lstsq(A / y[:, None], np.ones_like(y), rcond=None)[0]
    B, z = np.array(rows_e, dtype=float), np.array(t_e)
    ce = np.linalg.lstsq(B / z[:, None], np.ones_like(z), rcond=None)[0]
    return cw, ce


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="3 rounds instead of 9")
    args = ap.parse_args()
    rounds = 3 if args.quick else 9
    print(f"numpy {np.__version__}; medians of {rounds} rounds taking turns\n")
    print("| volume | pass | work | n × lines | envelope (ms) | window (ms) | window / envelope | predicted | picked "
          "| same bits |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    data = {}  # work dtype -> (window counts, window ns, envelope (steps, voxels), envelope ns)
    total = {"envelope": 0.0, "window": 0.0, "picked": 0.0}
    for name, sites, spacing in volumes():
        if sites.size > envelope.CHUNK_VOXELS:
            print(f"| {name} | (more than one chunk: envelopes only) ||||||||")
            continue
        for i, (f, axis, w, w2, work) in enumerate(recorded_passes(sites, spacing)):
            n, lines = f.shape[axis], f.size // f.shape[axis]

            def env(f=f, axis=axis, w=w, work=work):
                x = f.copy()
                envelope.envelope_pass(x, axis, w, work)
                return x

            def win(f=f, axis=axis, w2=w2, work=work):
                x = f.copy()
                window.window_pass(x, axis, w2, work)
                return x

            def copy(f=f):
                return f.copy()

            e_out, w_out = env(), win()
            te, tw, tc = median_times((env, win, copy), rounds)
            te, tw = te - tc, tw - tc
            costs = window.COSTS_NS[np.dtype(work).name]
            counts = window.window_work(f, axis, w2, costs=costs)
            ratio = window.window_cost(f, axis, w2, work)
            picked = "window" if ratio < window._WINDOW_BELOW else "envelope"
            total["envelope"] += te
            total["window"] += tw
            total["picked"] += tw if picked == "window" else te
            d = data.setdefault(np.dtype(work).name, ([], [], [], []))
            d[0].append(counts)
            d[1].append(tw * 1e9)
            d[2].append((n, n * lines))
            d[3].append(te * 1e9)
            print(f"| {name} | {('second', 'third')[i]}, w {w:.4g} | {np.dtype(work).name} | {n} × {lines} | "
                  f"{te * 1e3:.2f} | {tw * 1e3:.2f} | {tw / te:.2f} | {ratio:.2f} | {picked} | "
                  f"{np.array_equal(e_out, w_out)} |")
    print(f"\nall passes: envelopes {total['envelope'] * 1e3:.1f} ms, windows {total['window'] * 1e3:.1f} ms, "
          f"as picked {total['picked'] * 1e3:.1f} ms ({total['picked'] / total['envelope']:.2f}x the envelopes)")
    for name, (rows_w, t_w, rows_e, t_e) in data.items():
        cw, ce = fit(rows_w, t_w, rows_e, t_e)
        c = window.COSTS_NS[name]
        print(f"fitted in {name} (ns): dense {cw[0]:.2f} per voxel step, sparse {cw[1]:.2f} per open voxel step, "
              f"{cw[2]:.0f} per window step; envelope {ce[0]:.0f} per step + {ce[1]:.1f} per voxel "
              f"(in window.py: {c['DENSE']}, {c['SPARSE']}, {c['WINDOW_STEP']:.0f}; "
              f"{c['ENVELOPE_STEP']:.0f} + {c['ENVELOPE_LINE']})")


if __name__ == "__main__":
    main()
