"""Mesh distance fields: speed against error, and how time scales.

    python bench/mesh.py [--quick] [--no-igl] [--production | --main]

Rows: an icosphere (analytic field known) at several grid sizes and face counts, and the
real meshes of ../shared/datasets/meshes. For each: grid, faces, band (voxels), our time
(best of 3, fewer past 10 s, as libigl's),
max / mean error in voxels inside the band against brute force over all triangles on 2000
sampled band voxels (and, for the icosphere, against the analytic sphere: the faceting floor),
the share of wrong signs (against the analytic sign, or the winding number on samples at
least half a voxel from the surface), the
paper's route (solid voxelisation + exact transform: time and max error), and libigl's
exact ``point_mesh_squared_distance`` over the same whole grid in the same run (a
benchmark-only dependency; core never imports it).

Then sculpt-sized meshes (an open scan stand-in, icospheres of 328k and 1.3M faces) against
OpenVDB's mesh-to-level-set on the same lattice and band (the bpy wheel's bundled module),
with our peak memory, and how the cost grows with the faces and with the grid.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from core.field.distance import distance_field  # noqa: E402
from core.field.io import read_mesh  # noqa: E402
from core.field.mesh.distance import mesh_distance_field, voxelize  # noqa: E402
from core.field.mesh.triangles import Triangles, _closest  # noqa: E402
from core.field.mesh.winding import winding_number  # noqa: E402
from core.field.shapes import icosphere  # noqa: E402

MESHES = ROOT.parent / "shared" / "datasets" / "meshes"


def oracle(v, f, pts):
    tri = Triangles(v, f)
    ids = np.arange(len(tri))
    return np.array([np.sqrt(_closest(tri, ids, np.repeat(p[None], len(tri), 0))[0].min()) for p in pts])


def best_of(fn, runs=3, budget=10.0):
    """(fastest time, result) of up to ``runs`` calls, fewer once ``budget`` seconds are spent:
    the machine is shared, and both sides of a comparison get the same treatment."""
    best, spent, out = np.inf, 0.0, None
    for _ in range(runs):
        t = time.perf_counter()
        out = fn()
        dt = time.perf_counter() - t
        best, spent = min(best, dt), spent + dt
        if spent > budget:
            break
    return best, out


def run_case(name, v, f, n, band_vox, analytic, igl, rng):
    lo, hi = v.min(axis=0), v.max(axis=0)
    h = float((hi - lo).max()) / (n - 2 * band_vox - 1)  # the grid's longest side has n voxels
    band = band_vox * h
    t_ours, g = best_of(lambda: mesh_distance_field(v, f, h, band))
    p = g.index_to_world(np.indices(g.shape).reshape(3, -1).T)
    d = g.values.ravel().astype(np.float64)
    inband = np.abs(d) < band * (1 - 1e-6)
    s = rng.choice(np.flatnonzero(inband), min(2000, int(inband.sum())), replace=False)
    err = np.abs(np.abs(d[s]) - oracle(v, f, p[s])) / h
    if analytic is not None:
        truth = analytic(p)
        ana = f"{np.abs(d[inband] - truth[inband]).max() / h:.3f}"
        clear = np.abs(truth) > 0.5 * h
        sign_err = np.mean(np.sign(d[clear]) != np.sign(truth[clear]))
    else:
        ana = ""
        far = s[np.abs(d[s]) > 0.5 * h]
        w = winding_number(Triangles(v, f), p[far], exact_below=10**9)  # the exact sum
        sign_err = np.mean((d[far] < 0) != (np.abs(w) > 0.5))
    t = time.perf_counter()
    solid = voxelize(v, f, h, band)
    dv = distance_field(solid.values, spacing=solid.spacing).ravel()
    t_vox = time.perf_counter() - t
    vox_err = np.abs(dv[inband] - d[inband]).max() / h
    t_igl = ""
    if igl is not None:
        t_igl = f"{best_of(lambda: igl.point_mesh_squared_distance(p, v, f.astype(np.int64)))[0]:.2f}"
    shape = "x".join(str(s) for s in g.shape[::-1])
    print(f"| {name} | {shape} | {len(f)} | {band_vox} | {t_ours:.2f} | {err.max():.2e} | {err.mean():.2e} | "
          f"{ana} | {100 * sign_err:.3f} | {t_vox:.2f} / {vox_err:.2f} | {t_igl} |", flush=True)


def open_scan():
    """A stand-in for an open 3-D scan: a bumpy icosphere of 82k faces (bumps a tenth of its
    radius) with four holes cut in it, the largest its open base, 77k faces left."""
    v, f = icosphere(6, 1.0)
    x, y, z = v.T
    r = 1 + 0.08 * np.sin(5 * x + 1) * np.cos(4 * y) + 0.05 * np.sin(7 * z + 2 * x)
    v = v * r[:, None]
    c = v[f].mean(axis=1) / r[f].mean(axis=1)[:, None]
    keep = np.ones(len(f), bool)
    for d, rad in (((0, 0, -1), 0.45), ((1, 0, 0), 0.12), ((0, 1, 0.3), 0.08), ((-0.6, -0.6, 0.5), 0.1)):
        keep &= np.linalg.norm(c - np.asarray(d) / np.linalg.norm(d), axis=1) > rad
    return v, f[keep]


def soup(seed=3):
    """A game-asset-like soup of 274 triangles: 20 overlapping boxes of many sizes, every
    triangle with its own vertices, and 34 large stray triangles through them."""
    from core.field.shapes import box_mesh
    rng = np.random.default_rng(seed)
    parts = []
    for _ in range(20):
        v, f = box_mesh(rng.uniform(0.3, 3.0, 3), rng.uniform(-2, 2, 3))
        parts.append(v[f])
    tris = np.concatenate(parts + [rng.uniform(-3, 3, (34, 3, 3))])
    return tris.reshape(-1, 3), np.arange(3 * len(tris)).reshape(-1, 3)


def openvdb_module():
    """OpenVDB's Python module as the bpy wheel bundles it, or None."""
    try:
        import bpy
        bpy.utils.expose_bundled_modules()
        import openvdb
        return openvdb
    except ImportError:
        return None


def production_row(name, v, f, n_diag, vdb, igl, rng, band_vox=6, samples=200):
    """Ours against OpenVDB's mesh-to-level-set on the same lattice (``n_diag`` voxels along the
    bounding box's diagonal, a band of ``band_vox`` voxels) and libigl's exact unsigned
    distance at every voxel, in one run. Ours and OpenVDB alike: best of 3 (fewer past the
    budget), so both run warm; our peak memory by tracemalloc (NumPy's allocations) in one
    more call of ours, untimed (tracing slows allocation)."""
    import tracemalloc
    lo, hi = v.min(axis=0), v.max(axis=0)
    h = float(np.linalg.norm(hi - lo)) / n_diag
    band = band_vox * h
    ours, g = best_of(lambda: mesh_distance_field(v, f, h, band))
    tracemalloc.start()
    mesh_distance_field(v, f, h, band)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    d = g.values.ravel().astype(np.float64)
    inband = np.flatnonzero(np.abs(d) < band * (1 - 1e-6))
    p = g.index_to_world(np.indices(g.shape).reshape(3, -1).T)
    s = rng.choice(inband, min(samples, inband.size), replace=False)
    err = (np.abs(np.abs(d[s]) - oracle(v, f, p[s])) / h).max()
    t_vdb = ratio = ""
    if vdb is not None:
        xf = vdb.createLinearTransform(voxelSize=h)
        pts = (v - g.origin[::-1]).astype(np.float32)  # voxel (i, j, k) at i h: our lattice
        t_v, _ = best_of(lambda: vdb.FloatGrid.createLevelSetFromPolygons(
            pts, triangles=f.astype(np.uint32), transform=xf, halfWidth=band_vox))
        t_vdb, ratio = f"{t_v:.2f}", f"{ours / t_v:.2f}"
    t_igl = ""
    if igl is not None and len(f) < 400_000:  # beyond, libigl's whole grid takes minutes
        t_igl = f"{best_of(lambda: igl.point_mesh_squared_distance(p, v, f.astype(np.int64)), runs=1)[0]:.2f}"
    shape = "x".join(str(x) for x in g.shape[::-1])
    print(f"| {name} | {len(f):,} | {shape} | {inband.size:,} | {ours:.2f} | {t_vdb} | {ratio} | {t_igl} | "
          f"{peak / 2**30:.2f} | {peak / len(f):.0f} | {peak / inband.size:.0f} | {err:.1e} |", flush=True)


def production(vdb, igl, rng, quick):
    """Sculpt-sized meshes at 128 voxels along the diagonal, and how the cost grows."""
    head = ("| mesh | faces | grid | band voxels | ours (s) | OpenVDB (s) | ours / OpenVDB | libigl whole grid (s) | "
            "our peak (GiB) | peak / face (B) | peak / band voxel (B) | max err vs brute force (voxels) |")
    print("\nProduction meshes, 128 voxels along the diagonal, band 6 voxels:\n")
    print(head)
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    production_row("open scan (4 holes)", *open_scan(), 128, vdb, igl, rng)
    for sub in ((7,) if quick else (7, 8)):
        production_row(f"icosphere s{sub}", *icosphere(sub, 1.0), 128, vdb, igl, rng,
                       samples=200 if sub < 8 else 40)
    print("\nGrowth: faces at a fixed grid (icospheres, 128 along the diagonal), then the grid at a fixed "
          "mesh (the open scan):\n")
    print(head)
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for sub in ((4, 6) if quick else (4, 5, 6, 7, 8)):
        production_row(f"icosphere s{sub}", *icosphere(sub, 1.0), 128, vdb, igl, rng,
                       samples=100 if sub < 8 else 40)
    for n in ((64, 128) if quick else (64, 128, 256)):
        production_row(f"open scan, {n} along the diagonal", *open_scan(), n, vdb, igl if n < 256 else None, rng,
                       samples=100)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="skip the 256^3 and 80k-face rows, and the largest "
                                                         "production meshes")
    ap.add_argument("--no-igl", action="store_true")
    ap.add_argument("--production", action="store_true", help="only the production and growth tables")
    ap.add_argument("--main", action="store_true", help="only the first table")
    args = ap.parse_args()
    igl = None
    if not args.no_igl:
        try:
            import igl as _igl
            igl = _igl
        except ImportError:
            print("(libigl not installed: pip install libigl to fill its column)")
    rng = np.random.default_rng(0)
    if args.production:
        production(openvdb_module(), igl, rng, args.quick)
        return
    print("| mesh | grid | faces | band (voxels) | ours (s) | max err vs brute force (voxels) | mean err | "
          "max err vs analytic sphere (faceting) | wrong sign % | voxel route (s / max diff, voxels) | "
          "libigl whole grid (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    sphere = lambda p: np.linalg.norm(p, axis=1) - 0.8
    cases = [(4, 64), (4, 128), (4, 256), (3, 128), (5, 128), (6, 128)]
    if args.quick:
        cases = [(4, 64), (4, 128), (3, 128), (5, 128)]
    for sub, n in cases:
        v, f = icosphere(sub, 0.8)
        run_case(f"icosphere s{sub}", v, f, n, 8, sphere, igl, rng)
    for name in ("dodecahedron.off", "chess_pawn.obj", "suzanne.obj", "spot.obj", "utah_teapot.obj"):
        path = MESHES / name
        if not path.exists():
            print(f"(skipping {name}: not found)")
            continue
        v, f = read_mesh(path)
        run_case(name, v, f, 128, 8, None, igl, rng)
    run_case("soup (20 boxes, 34 strays)", *soup(), 128, 6, None, igl, rng)
    if not args.main:
        production(openvdb_module(), igl, rng, args.quick)


if __name__ == "__main__":
    main()
