"""Does every preset read as its name on every object? Measures and a gallery.

    python bench/look.py [--size 192] [--gallery docs/gallery.png] [--quick]

Each object is rendered from one fixed camera (framing the object with room for flames)
with each preset at default settings, and as the bare soft object (no texture, a thin soft
region) for reference. Silhouettes are alpha > 0.5. Measures (``bench/look_measures``):

- IoU: silhouette of the preset against the bare object's;
- below/above: silhouette area below the object's bottom / above its top, over its area;
- rise: how far flames reach above the object's top, over its height;
- light up/down: light above the object's top / below its bottom, over its area;
- width ratio: the flames' width at mid-height over the object's widest part at or below it;
- outline: outer outline length (holes filled) against the bare object's.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from core.field.sources import load_source  # noqa: E402
from core.output.png import write_png  # noqa: E402
from bench.look_measures import GOALS, measure, object_camera  # noqa: E402
from core.texture.presets import names  # noqa: E402
from core.scene import FieldCache, render  # noqa: E402

DATA = ROOT.parent / "shared" / "datasets"
OBJECTS = {
    "pawn": {"type": "mesh", "path": str(DATA / "meshes" / "chess_pawn.obj")},
    "suzanne": {"type": "mesh", "path": str(DATA / "meshes" / "suzanne.obj")},
    "spot": {"type": "mesh", "path": str(DATA / "meshes" / "spot.obj")},
    "teapot": {"type": "mesh", "path": str(DATA / "meshes" / "utah_teapot.obj")},
    "dodecahedron": {"type": "mesh", "path": str(DATA / "meshes" / "dodecahedron.off")},
    "cthead": {"type": "volume", "path": str(DATA / "volumes" / "unc_cthead_8bit.nhdr"), "threshold": 150.5,
               "up": "-z"},  # its slices run from the crown down
}


def run(size, quick=False):
    cache = FieldCache(capacity=4)
    rows, tiles = [], {}
    objects = {k: v for k, v in OBJECTS.items() if Path(v["path"]).exists()}
    presets = names()
    for obj, src in objects.items():
        base = {"source": src, "image": {"width": size, "height": size, "background": None}}
        kind, data, lo, hi, _ = load_source(src)
        cam = object_camera(lo, hi)
        # The bare soft object: a thin soft region (half a voxel for a scan, whose field is
        # exact only at voxel centres: thinner aliases into holes and a ragged outline).
        thin = 1e-3 * float((hi - lo).max()) if kind == "mesh" else 0.5 * float(data.spacing.min())
        bare, _ = render({**base, "camera": cam, "texture": {"chain": []}, "r_inner": -thin, "r_outer": thin},
                         cache=cache)
        for p in presets:
            t = time.perf_counter()
            img, _ = render({**base, "camera": cam, "texture": {"preset": p}}, cache=cache)
            m = measure(img, bare, p)
            m.update(object=obj, preset=p, seconds=time.perf_counter() - t)
            rows.append(m)
            tiles[obj, p] = img
        tiles[obj, "bare"] = bare
        if quick:
            break
    return rows, tiles, list(objects)[:1] if quick else list(objects), presets


BACKDROP = 0.007  # scene-linear grey behind the tiles (0.08 as the sRGB-encoded PNG shows it)


def gallery(path, tiles, objects, presets, size):
    """Every tile over a dark grey, written as seen under Standard (the sRGB transfer function)."""
    cols = ["bare"] + presets
    out = np.zeros((len(objects) * size, len(cols) * size, 4), np.float32)
    for i, o in enumerate(objects):
        for j, p in enumerate(cols):
            t = tiles[o, p]
            a = t[..., 3:4]
            out[i * size:(i + 1) * size, j * size:(j + 1) * size, :3] = t[..., :3] * a + BACKDROP * (1 - a)
            out[i * size:(i + 1) * size, j * size:(j + 1) * size, 3] = 1
    write_png(path, out)


def table(rows):
    keys = ["iou", "below", "above", "rise", "light_up", "light_down", "width_ratio", "outline"]
    print("| object | preset | " + " | ".join(keys) + " | goal | met | s |")
    print("|" + "---|" * (len(keys) + 5))
    for r in rows:
        vals = " | ".join("" if r.get(k) is None else f"{r[k]:.2f}" for k in keys)
        print(f"| {r['object']} | {r['preset']} | {vals} | {GOALS.get(r['preset'], ('', None))[0]} | "
              f"{'yes' if r['met'] else 'NO'} | {r['seconds']:.1f} |")
    met = sum(r["met"] for r in rows)
    print(f"\n{met} of {len(rows)} met")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=192)
    ap.add_argument("--gallery")
    ap.add_argument("--quick", action="store_true", help="the first object only")
    args = ap.parse_args()
    rows, tiles, objects, presets = run(args.size, args.quick)
    table(rows)
    if args.gallery:
        gallery(args.gallery, tiles, objects, presets, args.size)
        print(f"wrote {args.gallery}")


if __name__ == "__main__":
    main()
