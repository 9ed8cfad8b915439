"""Baking volumes: voxels, active voxels, memory, file size and time per preset.

    python bench/bake.py [--quick] [--objects dodecahedron,pawn,headsq]

For each object and preset at default settings (``core.output.bake``: the bake's voxel size from
the texture's finest length and the field's voxels): the voxel size and grid, the voxels
the grid spans, the leaves the memory check counts (an upper bound of what a sparse grid
holds, in MiB), the voxels that end up active (density > 0), the VDB file's size (with
Blender's OpenVDB module, ``pip install bpy``) and the bake's time, field excluded (it is
built before), writing included. ``headsq`` is an anisotropic CT (3.2 x 3.2 x 1.5 mm voxels),
baked on cubic voxels.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from core.output.bake import LEAF, live_leaves, prepare, slabs  # noqa: E402
from core.field.cache import FieldCache  # noqa: E402
from core.texture.presets import names  # noqa: E402
from core.output.vdb import write as vdb_write  # noqa: E402

DATA = ROOT.parent / "shared" / "datasets"
OBJECTS = {
    "dodecahedron": {"type": "shape", "name": "dodecahedron"},
    "pawn": {"type": "mesh", "path": str(DATA / "meshes" / "chess_pawn.obj")},
    "headsq": {"type": "volume", "path": str(DATA / "volumes" / "vtk_headsq.nhdr"), "threshold": 1000.0},
}


def openvdb():
    try:
        import bpy
        bpy.utils.expose_bundled_modules()
        import openvdb as vdb
        return vdb
    except Exception:  # no Blender here: no VDB columns
        return None


def run(objects, presets):
    vdb = openvdb()
    cache = FieldCache(capacity=4)
    print("| object | preset | voxel | grid | voxels | leaves (MiB bound) | active | VDB MiB | bake (+ write) s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for obj in objects:
        src = OBJECTS[obj]
        if "path" in src and not Path(src["path"]).exists():
            continue
        for p in presets:
            scene = {"source": src, "texture": {"preset": p}}
            try:
                bk = prepare(scene, cache=cache)
            except ValueError as e:  # refused before allocating: say so in the row
                print(f"| {obj} | {p} | refused: {e} |||||||", flush=True)
                continue
            bg = bk.grid
            live, total = live_leaves(bk.md, bg)
            bound = live * LEAF ** 3 * 4 * (4 + 3 * bk.glows + bk.emissive) / 2 ** 20
            t = time.perf_counter()
            size = ""
            if vdb is None:
                active = sum(int((part["density"] > 0).sum()) for _, part in slabs(bk))
            else:
                with tempfile.TemporaryDirectory() as d:
                    path = os.path.join(d, "b.vdb")
                    active = vdb_write(vdb, path, bg, slabs(bk))["density"]
                    size = f"{os.path.getsize(path) / 2 ** 20:.1f}"
            seconds = time.perf_counter() - t
            nz, ny, nx = bg.shape
            print(f"| {obj} | {p} | {bg.voxel:.4g} | {nx}x{ny}x{nz} | {bg.voxels / 1e6:.1f}M | {live}/{total} "
                  f"({bound:.0f}) | {active / 1e6:.2f}M | {size} | {seconds:.1f} |", flush=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fire and noise on the dodecahedron only")
    ap.add_argument("--objects", default=",".join(OBJECTS))
    ap.add_argument("--presets", default=",".join(names()))
    args = ap.parse_args()
    if args.quick:
        run(["dodecahedron"], ["fire", "noise"])
    else:
        run(args.objects.split(","), args.presets.split(","))


if __name__ == "__main__":
    main()
