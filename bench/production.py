"""Production frames: core's marcher against Cycles rendering the baked volume, one run.

    python bench/production.py [--width 1920 --height 1080] [--samples 16] [--preset fire] [--runs 3]

Needs the bpy module (``pip install bpy==5.0.1``). The chess pawn on fire, framed by the same
camera on both sides (core's automatic camera, given to Blender as a scene camera): core
renders the frame (the whole render call timed; the field is built first and timed apart),
marching every pixel, then with adaptive pixels (``march.adaptive``: its levels chosen by
core, and two levels), core bakes the
volume (timed), and Cycles CPU renders that VDB with the add-on's material at the given
samples (timed, no denoising, transparent film); each side timed best of ``--runs``, core's
three renders and Cycles' one taking turns (the machines are shared: a slow spell then
slows both sides alike). Each timed core render is a new frame of the moving fire (its fine
skip bound built, as in an animation; the field and what does not move reused). Prints a
table with the times, their ratio and the mean |RGB| between each core image of the baked
frame and Cycles'.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from core.output.bake import prepare, slabs  # noqa: E402
from core.field.cache import FieldCache  # noqa: E402
from core.scene import render  # noqa: E402
from core.output.vdb import write as vdb_write  # noqa: E402

PAWN = ROOT.parent / "shared" / "datasets" / "meshes" / "chess_pawn.obj"



def addon_output():
    """The add-on's output module (its Volume material), loaded with the extension's root
    as the package it is inside Blender, so its relative imports of core resolve."""
    import importlib
    import importlib.util
    if "hypertexture" not in sys.modules:
        spec = importlib.util.spec_from_file_location("hypertexture", ROOT / "__init__.py",
                                                      submodule_search_locations=[str(ROOT)])
        sys.modules["hypertexture"] = pkg = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(pkg)
    return importlib.import_module("hypertexture.hypertexture_addon.output")

def blender_camera(bpy, cam, width, height):
    """Core's perspective camera as a Blender camera object (vertical fov, sensor fit)."""
    pos, target = np.asarray(cam["position"]), np.asarray(cam["target"])
    data = bpy.data.cameras.new("bench")
    data.sensor_fit = "VERTICAL"
    data.sensor_height = 24.0
    data.lens = 12.0 / math.tan(math.radians(cam["fov"]) / 2)
    data.clip_end = 1e5
    ob = bpy.data.objects.new("bench", data)
    from mathutils import Vector
    ob.location = Vector(pos.tolist())
    ob.rotation_euler = (Vector((target - pos).tolist())).to_track_quat("-Z", "Y").to_euler()
    return ob


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--width", type=int, default=1920)
    ap.add_argument("--height", type=int, default=1080)
    ap.add_argument("--samples", type=int, default=16)
    ap.add_argument("--preset", default="fire")
    ap.add_argument("--tolerance", type=float, default=0.02, help="the adaptive row's march.adaptive.tolerance")
    ap.add_argument("--runs", type=int, default=3, help="each side's best of this many, taking turns (the first "
                    "Cycles render also loads its kernels and builds the volume's BVH; core's first fills its memory)")
    args = ap.parse_args()
    import bpy
    bpy.utils.expose_bundled_modules()
    import openvdb

    scene = {"source": {"type": "mesh", "path": str(PAWN)}, "texture": {"preset": args.preset},
             "image": {"width": args.width, "height": args.height, "background": None}}
    cache = FieldCache()
    t = time.perf_counter()
    cam_info = render({**scene, "image": {"width": 8, "height": 8}}, cache=cache)[1]["camera"]  # builds the field
    t_field = time.perf_counter() - t
    t = time.perf_counter()
    bk = prepare(scene, cache=cache)
    d = tempfile.mkdtemp()
    vdb_path = os.path.join(d, "bake.vdb")
    vdb_write(openvdb, vdb_path, bk.grid, slabs(bk))
    t_bake = time.perf_counter() - t

    import addon_utils
    if addon_utils.enable("cycles", default_set=True) is None:  # a user's preferences may have it off
        raise SystemExit("this Blender has no Cycles")
    sc = bpy.context.scene
    for o in list(sc.objects):  # the startup cube, lamp and camera
        bpy.data.objects.remove(o)
    vol = bpy.data.volumes.new("bake")
    vol.filepath = vdb_path
    vol.render.space = "WORLD"
    mat = addon_output().volume_material(glows=True)  # the material the add-on's bakes get
    vol.materials.append(mat)
    ob = bpy.data.objects.new("bake", vol)
    sc.collection.objects.link(ob)
    cam = blender_camera(bpy, cam_info, args.width, args.height)
    sc.collection.objects.link(cam)
    sc.camera = cam
    sc.render.engine = "CYCLES"
    sc.cycles.device = "CPU"
    sc.cycles.samples = args.samples
    sc.cycles.use_denoising = False
    sc.render.film_transparent = True
    sc.render.resolution_x, sc.render.resolution_y = args.width, args.height
    sc.render.resolution_percentage = 100
    sc.render.image_settings.file_format = "OPEN_EXR"
    sc.render.filepath = os.path.join(d, "cycles.exr")

    modes = [None, {"tolerance": args.tolerance}, {"tolerance": args.tolerance, "levels": 2}]
    cores = {}  # mode -> (image, best seconds: the whole render call, its field cached, share marched)
    t_cycles = np.inf
    frame = 1
    for _ in range(args.runs):  # core's modes and Cycles take turns, so a change in the machine's speed hits both
        for ad in modes:
            frame += 1  # a new frame each time: the bounds of the frames before are no use
            t = time.perf_counter()
            img, info = render({**scene, "march": {"adaptive": ad}}, frame=frame, cache=cache)
            took = time.perf_counter() - t
            mode = "every pixel" if ad is None else (f"adaptive {args.tolerance:g}, {info['adaptive_levels']} levels"
                                                     + ("" if "levels" in ad else " (auto)"))
            best = cores.get(mode, (None, np.inf))[1]
            cores[mode] = (ad, min(best, took), info["pixels_marched"] / (args.width * args.height))
        t = time.perf_counter()
        bpy.ops.render.render(write_still=True)
        t_cycles = min(t_cycles, time.perf_counter() - t)
    for mode, (ad, took, share) in cores.items():  # the images compared are of the baked frame
        cores[mode] = (render({**scene, "march": {"adaptive": ad}}, cache=cache)[0], took, share)
    im = bpy.data.images.load(sc.render.filepath)
    px = np.empty(args.width * args.height * 4, np.float32)
    im.pixels.foreach_get(px)
    cyc = px.reshape(args.height, args.width, 4)[::-1]
    print(f"{args.width}x{args.height}, {args.preset}: field {t_field:.1f} s, bake {t_bake:.1f} s, "
          f"Cycles {args.samples} spp {t_cycles:.1f} s\n")
    print("| core | pixels marched | core s | core / Cycles | mean abs RGB against Cycles |")
    print("|---|---|---|---|---|")
    for mode, (img, t_core, share) in cores.items():
        mine = img[..., :3] * img[..., 3:4]
        diff = float(np.abs(cyc[..., :3] - mine).mean())
        print(f"| {mode} | {share:.3f} | {t_core:.2f} | {t_core / t_cycles:.2f} | {diff:.3f} |")


if __name__ == "__main__":
    main()
