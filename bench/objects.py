"""Several objects in one scene: each pays for its own field and the rays that pass near it.

    python bench/objects.py [--size W H] [--out docs/objects.png]

Two small objects far apart (Suzanne on fire, the chess pawn in fur, 12 units apart), each
rendered alone, then together as a scene of two objects, then the way one merged field
did it (both meshes as one source and one texture, a field over the box around both at the
default resolution: its voxels are the box's, far coarser than each object's alone, and its
texture unit the pair's). Prints field voxels and voxel size, field and march time and
samples evaluated per row (times: the fastest of three runs), and whether each object's pixels where the other does not reach are
the same bit for bit together as alone. Then renders a scene of four objects, each with
its own look, to ``--out`` (the gallery's several-looks picture).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from core.field.io import read_mesh  # noqa: E402
from core.field.mesh.distance import combine  # noqa: E402
from core.output.png import write_png  # noqa: E402
from core.scene import FieldCache, render  # noqa: E402

MESHES = ROOT.parent / "shared" / "datasets" / "meshes"


def mesh(name, at, up="y"):
    return {"type": "mesh", "path": str(MESHES / name), "up": up, "translate": list(at)}


def pawn(at):
    """The chess pawn (65 units tall, off its origin) at about 2 units tall, centred on ``at``."""
    return {**mesh("chess_pawn.obj", (at[0] + 0.43, at[1] - 0.26, at[2])), "scale": 0.03}


REPEAT = 3  # the machines are shared: each row is the fastest of this many runs


def timed(scene, repeat=1):
    best = None
    for _ in range(repeat):
        t = time.perf_counter()
        img, info = render(scene, cache=FieldCache())
        t = time.perf_counter() - t
        if best is None or t < best[2]:
            best = (img, info, t)
    return best


def voxels(info):
    return sum(int(np.prod(o["grid"])) for o in info["objects"])


def apart(size):
    a = {"name": "suzanne", "source": mesh("suzanne.obj", (-6, 0, 0)), "texture": {"preset": "fire"}}
    b = {"name": "pawn", "source": pawn((6, 0, -0.9)), "texture": {"preset": "fur"}}
    view = {"camera": {"position": [0, -17, 2.5], "target": [0, 0, 0.4], "fov": 48},
            "image": {"width": size[0], "height": size[1], "background": None}}
    rows, images = [], {}
    for label, objs in (("Suzanne alone", [a]), ("pawn alone", [b]), ("both, two objects", [a, b])):
        img, info, t = timed({"objects": objs, **view}, REPEAT)
        images[label] = img
        rows.append((label, voxels(info), min(o["voxel_size"] for o in info["objects"]), info["field_seconds"],
                     info["march_seconds"], t, info["samples"]))
    # The merged way: one source and one texture over the box around both.
    parts = [read_mesh(o["source"]["path"], up="y") for o in (a, b)]
    parts = [(v * o["source"].get("scale", 1.0) + np.asarray(o["source"]["translate"]), f)
             for (v, f), o in zip(parts, (a, b))]
    v, f = combine(parts)
    img, info_m, t = timed({"source": {"type": "mesh", "vertices": v, "faces": f}, "texture": {"preset": "fire"},
                            **view}, REPEAT)
    rows.append(("both, one merged field", voxels(info_m), info_m["voxel_size"], info_m["field_seconds"],
                 info_m["march_seconds"], t, info_m["samples"]))
    ia, ib, iab = images["Suzanne alone"], images["pawn alone"], images["both, two objects"]
    only_a, only_b = ib[..., 3] == 0, ia[..., 3] == 0
    same = np.array_equal(iab[only_a], ia[only_a]) and np.array_equal(iab[only_b], ib[only_b])
    return rows, same


def gallery(size, out):
    """Four objects, four looks, one march."""
    scene = {"objects": [
        {"name": "suzanne", "source": mesh("suzanne.obj", (-3.3, 0, 0.1)), "texture": {"preset": "fire"}},
        {"name": "spot", "source": mesh("spot.obj", (-1.1, 0, -0.25)), "texture": {"preset": "fur"}},
        {"name": "teapot", "source": {**mesh("utah_teapot.obj", (1.1, 0, -0.55)), "scale": 0.45},
         "texture": {"preset": "melt"}},
        {"name": "pawn", "source": pawn((3.3, 0, -0.95)),
         "texture": {"preset": "camouflage"}}],
        "camera": {"position": [0, -8.2, 1.2], "target": [0, 0, 0.15], "fov": 30},
        "light": {"direction": [0.4, -0.7, 0.8], "ambient": 0.3},
        "image": {"width": 2 * size[0], "height": 3 * size[0] // 4}}
    img, info, t = timed(scene)
    write_png(out, img)
    return info, t


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, nargs=2, default=(320, 160), metavar=("W", "H"))
    ap.add_argument("--out", default=str(ROOT / "docs" / "objects.png"))
    a = ap.parse_args(argv)
    rows, same = apart(a.size)
    print(f"{'scene':<24} {'field voxels':>13} {'voxel':>7} {'field s':>8} {'march s':>8} {'total s':>8} "
          f"{'samples':>10}")
    for label, vox, h, tf, tm, t, n in rows:
        print(f"{label:<24} {vox:>13,} {h:>7.4f} {tf:>8.2f} {tm:>8.2f} {t:>8.2f} {n:>10,}")
    alone = rows[0][5] + rows[1][5]
    print(f"\ntwo objects / the two alone: {rows[2][5] / alone:.2f} in time, "
          f"{rows[2][1] / (rows[0][1] + rows[1][1]):.2f} in voxels; one merged field: "
          f"{rows[3][2] / rows[2][2]:.1f}x the voxel size of the two objects' finer")
    print(f"each object's pixels where the other does not reach, together as alone: "
          f"{'the same bit for bit' if same else 'DIFFERENT'}")
    info, t = gallery(a.size, a.out)
    print(f"\nwrote {a.out}: {len(info['objects'])} objects, {voxels(info):,} field voxels, {t:.1f} s")


if __name__ == "__main__":
    main()
