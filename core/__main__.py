"""Command line: ``python -m core field|render ...`` (see ``--help``).

Errors are printed as one line on stderr with exit status 2, never a traceback.
"""
from __future__ import annotations

import argparse
import copy
import json
import sys
import time

import numpy as np

try:  # HYPERTEXTURE_THREADS and _PROCESSES are read on import: a bad value is reported as every error here
    from .field import parallel, processes  # noqa: F401
except ValueError as _bad:
    print(f"error: {_bad}", file=sys.stderr)
    raise SystemExit(2) from None

from .description.animation import frame_path, frames
from .description.control import clip_syntax, parse_clip, two_sided
from .description.objects import SCENE_ONLY
from .description.schema import DEFAULT, validate
from .field import io, shapes
from .field.distance import METHODS, distance_field, segment, surface_voxels
from .field.grid import Grid
from .field.sources import VOLUME_UP
from .output.formats import FORMATS, extensions, format_of
from .output.view import check_view
from .render.frame import check_image_memory, render, render_frames
from .texture import presets
from .texture.operations import OPS


class _Source(argparse.Action):
    """--mesh / --volume: starts an object; the object options after it are its own."""

    def __call__(self, parser, ns, value, option=None):
        ns.objects = [*(getattr(ns, "objects", None) or []), {"kind": self.dest, "path": value}]


class _Own(argparse.Action):
    """An object option: the latest object's own, or every object's before the first."""

    def __init__(self, *args, append=False, **kwargs):
        self.append = append
        super().__init__(*args, **kwargs)

    def __call__(self, parser, ns, value, option=None):
        objs = getattr(ns, "objects", None)
        if not objs:
            ns.shared = dict(getattr(ns, "shared", None) or {})
        into = objs[-1] if objs else ns.shared
        value = self.const if self.nargs == 0 else value
        if self.append:
            into[self.dest] = [*into.get(self.dest, []), value]
        else:
            into[self.dest] = value


def _parser():
    p = argparse.ArgumentParser(prog="python -m core", description="Hypertexture core tools.")
    sub = p.add_subparsers(dest="command", required=True)
    f = sub.add_parser("field", help="compute and summarise the distance field of a volume")
    f.add_argument("--volume", help=f"{io.NRRD} file; default: the built-in metaballs scene")
    f.add_argument("--threshold", type=float, help="object = voxels >= threshold (default 0.5 for the built-in scene)")
    f.add_argument("--method", default="exact",
                   help="the distance transform: " + ", ".join(METHODS) + " (default: exact)")
    f.add_argument("--band", type=float, help="exact only up to this world distance (faster)")
    f.add_argument("--isotropic", action="store_true", help="ignore the file's spacing; use unit voxels")
    f.add_argument("--unsigned", action="store_true", help="no negative distances inside")
    f.add_argument("--out", help="write the field as NRRD (written to a temporary name, then renamed)")
    r = sub.add_parser("render", help="ray-march hypertextured objects to a PNG",
                       epilog="Several objects: repeat --mesh or --volume; the object options after one (marked "
                              "[object]) are that object's own, those before the first are every object's. "
                              "For example: --mesh a.obj --preset fire --mesh b.obj --preset fur --at 3 0 0")
    r.add_argument("scene", nargs="?", help="scene description (JSON); default: the built-in scene")
    obj = {"action": _Own, "default": None}
    r.add_argument("--mesh", action=_Source, help=f"[object] a mesh file ({io.MESH_FORMATS}; PLY needs trimesh); "
                                                   "repeat for several objects")
    r.add_argument("--volume", action=_Source, help=f"[object] a volume file, {io.NRRD}, with --threshold")
    r.add_argument("--name", **obj, help="[object] the object's name (default: its file's)")
    r.add_argument("--at", **obj, type=float, nargs=3, metavar=("X", "Y", "Z"),
                   help="[object] move the object by X Y Z (after --scale)")
    r.add_argument("--scale", **obj, type=float, help="[object] scale the object about the origin")
    r.add_argument("--up", **obj, choices=sorted(set(io.UP_AXES) | set(VOLUME_UP)),
                   help="the file's up axis. Meshes: y or z (OBJ files are Y-up and turned Z-up as Blender's "
                        "importer does: default y; other formats z). Volumes: z, or -z for a scan whose head "
                        "lies at -z (turned 180 degrees about x)")
    r.add_argument("--threshold", **obj, type=float, help="[object] object = voxels >= threshold (with --volume)")
    r.add_argument("--preset", **obj, help="[object] texture preset: " + ", ".join(presets.names()))
    r.add_argument("--param", action=_Own, append=True, metavar="OP.NAME=VALUE",
                   help="[object] override a preset parameter, repeatable: " + ", ".join(presets.shared()))
    r.add_argument("--size", type=int, nargs=2, metavar=("W", "H"), help="image size in pixels")
    r.add_argument("--step", type=float, help="ray-marching step where the medium is (world units; default: "
                                               "the texture's own, in voxels)")
    r.add_argument("--stride", type=float, help="the lattice rays walk, refined to the step where a sample has "
                                                 "density (world units; default: the texture's own)")
    r.add_argument("--no-skip", action="store_true", help="march every step (no empty-space skipping)")
    r.add_argument("--adaptive", type=float, metavar="TOLERANCE",
                   help="adaptive pixels: interpolate pixels whose marched neighbours differ by at most this "
                        "(RGBA, 0-1; 0.02 suits 1080p frames), march the rest")
    r.add_argument("--clip", **obj, metavar="SURFACE",
                   help="[object] the texture applies on one side only: " + ", ".join(clip_syntax())
                   + " (plane: where n.p + offset >= 0; the others: inside)")
    r.add_argument("--clip-mesh", **obj, metavar="FILE", help="[object] the same as --clip mesh:FILE")
    r.add_argument("--invert-clip", action=_Own, nargs=0, const=True,
                   help="[object] apply the texture on the other side instead")
    r.add_argument("--other-preset", **obj, metavar="NAME",
                   help="[object] texture on the other side of the clip surface (default: the bare soft object)")
    r.add_argument("--blend", **obj, type=float, metavar="WIDTH",
                   help="[object] blend the two sides over this width (world units; 0: a hard clip)")
    r.add_argument("--frames", type=int, nargs=2, metavar=("START", "END"),
                   help="render frames START..END to OUT_0001.png, ... (numbered by frame)")
    r.add_argument("--animate", action=_Own, append=True, metavar="PARAM=FROM:TO",
                   help="[object] animate a number linearly over --frames, e.g. warp.frequency=1:4 (a preset parameter, "
                        "as --param names it), r_outer=0.1:0.3, blend=0:0.5, or a dotted scene path such as "
                        "camera.position.0=4:6; repeatable")
    r.add_argument("--chunk", type=int, metavar="N",
                   help="with --frames: render at most N frames from START (a render farm task's chunk of "
                        "the range)")
    r.add_argument("--dask", metavar="ADDRESS",
                   help="render the frames as tasks on a Dask cluster: a scheduler's address (tcp://host:8786) "
                        "or local:N (N worker processes here); needs pip install -r requirements-farm.txt")
    r.add_argument("--view", default="standard",
                   help="the view transform of the PNG: standard (the sRGB transfer function, Blender's Standard; "
                        "the default), raw (the scene-linear values), or a view of the OpenColorIO config the OCIO "
                        "variable names, e.g. AgX with Blender's config (needs pip install opencolorio)")
    r.set_defaults(objects=None, shared=None)
    r.add_argument("--out", required=True, help="output image: " + ", ".join(extensions("image", core_only=True))
                   + " (written to a temporary name, then renamed)")
    return p


_TOP_LEVEL = ("r_inner", "r_outer", "seed")


def _op_param(name, where):
    """(op, key, Param) for "op.key", a parameter presets share; None for other names."""
    op, dot, key = name.partition(".")
    if not dot or op not in OPS:
        return None
    if key not in OPS[op].shared:
        raise ValueError(f"{where}: {op} shares {', '.join(OPS[op].shared) or 'no parameter'}, not {key!r}")
    return op, key, OPS[op].params[key]


def _texture_group(scene, op, where):
    """The preset texture's override object for ``op`` (made if missing)."""
    tex = scene.setdefault("texture", copy.deepcopy(DEFAULT["texture"]))
    if "preset" not in tex:
        raise ValueError(f"{where} overrides a preset's parameters; this scene's texture is a chain")
    group = tex.setdefault(op, {})
    if not isinstance(group, dict):
        raise ValueError(f"{where}: texture.{op} must be an object of parameters, got {group!r}")
    return group


def _set_param(scene, text):
    """--param OP.NAME=VALUE (or opacity=VALUE) into the scene's preset texture."""
    name, eq, value = text.partition("=")
    found = _op_param(name, "--param")
    if not eq or (found is None and name != "opacity"):
        raise ValueError(f"--param must look like OP.NAME=VALUE with one of {', '.join(presets.shared())}, "
                         f"got {text!r}")
    if found is None:
        scene.setdefault("texture", copy.deepcopy(DEFAULT["texture"]))["opacity"] = float(value)
        return
    op, key, p = found
    try:
        if p.kind == "vec3":
            v = [float(x) for x in value.split(",")]
            if len(v) != 3:
                raise ValueError
        else:
            v = value if p.kind == "choice" else {"true": True, "false": False}.get(value.lower(), value) \
                if p.kind == "bool" else float(value)
    except ValueError:
        what = "three numbers X,Y,Z" if p.kind == "vec3" else "a number"
        raise ValueError(f"--param {name}: {value!r} is not {what}") from None
    _texture_group(scene, op, "--param")[key] = v


def _track(text, start, end, scene):
    """--animate PARAM=FROM:TO -> a linear animation track over [start, end]."""
    name, eq, rng = text.partition("=")
    lo, colon, hi = rng.partition(":")
    try:
        a, b = float(lo), float(hi)
    except ValueError:
        a = b = None
    if not (name and eq and colon) or a is None:
        raise ValueError(f"--animate must look like PARAM=FROM:TO (e.g. frequency=1:4), got {text!r}")
    if _op_param(name, "--animate") is not None:
        op, key, _ = _op_param(name, "--animate")
        _texture_group(scene, op, "--animate")
        path = f"texture.{op}.{key}"
    elif "." in name:
        path = name
    elif name in _TOP_LEVEL:
        path = name
    elif name == "blend":
        path = "layers.0.blend"
    else:
        path = f"texture.{name}"
    return {"path": path, "keys": [[start, a], [end, b]] if end > start else [[start, b]],
            "interpolation": "linear"}


def _options(shared, own):
    """An object's options: every object's (before the first source), then its own."""
    out = {**shared, **own}
    for key in ("param", "animate"):
        out[key] = [*shared.get(key, []), *own.get(key, [])]
    return out


def _apply(target, o, start=None, end=None):
    """One object's options ``o`` onto ``target`` (a one-object scene, or an entry of
    ``objects``); returns its animation tracks, their paths relative to ``target``."""
    if o.get("kind"):
        src = {"type": o["kind"], "path": o["path"]}
        if o["kind"] == "volume":
            if o.get("threshold") is None:
                raise ValueError(f"--threshold is required with --volume ({o['path']})")
            src["threshold"] = o["threshold"]
        target["source"] = src
    if any(o.get(k) is not None for k in ("up", "scale", "at")):
        src = target.get("source")
        if not isinstance(src, dict):
            raise ValueError("--up, --scale and --at place a --mesh or --volume given before them")
        for key, name in (("up", "up"), ("scale", "scale"), ("at", "translate")):
            if o.get(key) is not None:
                src[name] = o[key]
    if o.get("name"):
        target["name"] = o["name"]
    if o.get("preset"):
        target["texture"] = {"preset": o["preset"]}
    for text in o["param"]:
        _set_param(target, text)
    if o.get("clip") and o.get("clip_mesh"):
        raise ValueError("give one of --clip and --clip-mesh, not both")
    clip = parse_clip(o["clip"]) if o.get("clip") else {"type": "mesh", "path": o["clip_mesh"]} \
        if o.get("clip_mesh") else None
    if clip is None and (o.get("other_preset") or o.get("blend") is not None or o.get("invert_clip")):
        raise ValueError("--other-preset, --blend and --invert-clip need a --clip or --clip-mesh surface")
    if clip is not None:
        target["layers"] = two_sided(clip, {"preset": o["other_preset"]} if o.get("other_preset") else None,
                                     o.get("blend") or 0.0, bool(o.get("invert_clip")))
    if o["animate"] and start is None:
        raise ValueError("--animate needs --frames START END")
    return [_track(a, start, end, target) for a in o["animate"]]


def _scene(args):
    """The scene the command line describes: the scene file, then the options."""
    scene = {}
    if args.scene:
        try:
            with open(args.scene, "r", encoding="utf-8") as fh:
                scene = json.load(fh)
        except json.JSONDecodeError as e:
            raise ValueError(f"{args.scene}: not valid JSON ({e})") from None
    shared, given = args.shared or {}, args.objects or []
    start, end = args.frames if args.frames else (None, None)
    tracks = []
    if len(given) > 1 or (not given and "objects" in scene):
        if given:
            scene.pop("source", None)
            scene["objects"] = [{} for _ in given]
        for i, entry in enumerate(scene["objects"]):
            if "texture" not in entry and "texture" in scene:
                entry["texture"] = copy.deepcopy(scene["texture"])
            own = _options(shared, given[i] if given else {})
            tracks += [t if t["path"].split(".")[0] in SCENE_ONLY else {**t, "path": f"objects.{i}.{t['path']}"}
                       for t in _apply(entry, own, start, end)]
    else:
        scene.pop("objects", None) if given else None
        tracks = _apply(scene, _options(shared, given[0] if given else {}), start, end)
    if args.size:
        scene.setdefault("image", {}).update(width=args.size[0], height=args.size[1])
    for key in ("step", "stride"):
        if getattr(args, key) is not None:
            scene.setdefault("march", {})[key] = getattr(args, key)
    if args.no_skip:
        scene.setdefault("march", {})["skip"] = False
    if args.adaptive is not None:
        march = scene.setdefault("march", {})
        march["adaptive"] = {**(march.get("adaptive") or {}), "tolerance": args.adaptive}
    if args.frames:
        anim = scene.setdefault("animation", {})
        anim["frames"] = [start, end]
        anim["tracks"] = list(anim.get("tracks", [])) + tracks
    return scene


def _render(args):
    scene = _scene(args)
    fmt = FORMATS[format_of(args.out, "image", "--out", core_only=True)]
    view = check_view(args.view)
    io.check_writable(args.out, "--out")

    def write(path, img):
        fmt.write(path, img, view=view)
    todo = frames(scene) if scene.get("animation") else None
    if args.chunk is not None:
        if todo is None or args.chunk < 1:
            raise ValueError("--chunk N needs --frames START END (or an animated scene) and N >= 1")
        todo = todo[:args.chunk]
    if args.dask:
        _render_dask(scene, todo, args, view)
        return
    t = time.perf_counter()
    if todo is None:
        img, info = render(scene)
        write(args.out, img)
        _report(args.out, img, info, t)
        return
    for frame, img, info in render_frames(scene, frames=todo):
        path = frame_path(args.out, frame)
        write(path, img)
        _report(path, img, info, t)
        t = time.perf_counter()


def _render_dask(scene, todo, args, view):
    """The frames as tasks on a Dask cluster (``core.farm``), the scene checked here first."""
    from . import farm
    if todo is None:
        raise ValueError("--dask renders frames: give --frames START END (or an animated scene)")
    checked = validate(scene, todo[0])
    check_image_memory(checked["image"]["width"], checked["image"]["height"])
    client, cluster = farm.connect(args.dask)
    try:
        t = time.perf_counter()
        done = farm.render_frames(scene, todo, args.out, client, view=view, progress=lambda line: print(line, flush=True))
        print(f"{len(done)} frames in {time.perf_counter() - t:.1f} s on {len({r['worker'] for r in done})} workers")
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _report(path, img, info, t):
    print(f"wrote {path}  {img.shape[1]}x{img.shape[0]}  in {time.perf_counter() - t:.2f} s "
          f"(field {info['field_seconds']:.2f} s, march {info['march_seconds']:.2f} s, "
          f"{info['samples']} samples, {info['skipped']} skipped"
          + (f", {info['pixels_marched']} pixels marched" if info["adaptive_levels"] else "") + ")", flush=True)


def _field(args):
    if args.out:
        io.check_writable(args.out, "--out")
    if args.volume:
        grid = io.read_volume(args.volume)
        if args.threshold is None:
            raise ValueError("--threshold is required with --volume")
        name = args.volume
    else:
        grid, name = shapes.metaballs(), "built-in metaballs (96^3)"
    threshold = 0.5 if args.threshold is None else args.threshold
    if args.isotropic:
        grid = Grid(grid.values, (1, 1, 1), grid.origin)
    t0 = time.perf_counter()
    d = distance_field(grid.values, threshold, method=args.method, spacing=grid.spacing,
                       signed=not args.unsigned, band=args.band)
    dt = time.perf_counter() - t0
    mask = segment(grid.values, threshold)
    surf = surface_voxels(mask)
    fin = d[np.isfinite(d)]
    n = d.size
    print(f"source      {name}")
    print(f"shape (zyx) {grid.shape}  spacing (zyx) {tuple(float(s) for s in grid.spacing)}")
    print(f"threshold   {threshold}  object voxels {int(mask.sum())} ({100 * mask.mean():.2f}%)  "
          f"surface voxels {int(surf.sum())}")
    print(f"method      {args.method}" + (f"  band {args.band}" if args.band else ""))
    print(f"time        {dt:.3f} s  ({n / dt / 1e6:.1f} Mvox/s)")
    if fin.size:
        print(f"distance    min {fin.min():.4f}  max {fin.max():.4f}  mean |d| {np.abs(fin).mean():.4f} (world units)")
    if fin.size < n:
        print(f"no surface  {n - fin.size} voxels are +-inf (no surface voxel anywhere)")
    if args.out:
        io.write_nrrd(args.out, Grid(d, grid.spacing, grid.origin))
        print(f"wrote       {args.out}")


def main(argv=None):
    args = _parser().parse_args(argv)
    try:
        if args.command == "field":
            _field(args)
        elif args.command == "render":
            _render(args)
    except (ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except (KeyError, TypeError) as e:  # a malformed scene file: still one line, no traceback
        print(f"error: malformed input ({type(e).__name__}: {e})", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
