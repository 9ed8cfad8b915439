"""Controlling hypertexture (paper Sect. 4.1-4.2): clip surfaces, blending, layers.

Clip surfaces are data. Each shape is declared once in ``CLIP_SHAPES`` (its parameters,
and either an analytic signed distance or how to build a distance grid), and gives a
signed distance s(p) in world units, positive on the side where its texture applies::

    {"type": "plane", "normal": [nx, ny, nz], "offset": D}   s = (n.p + D) / |n|
    {"type": "sphere", "center": [x, y, z], "radius": r}     s = r - |p - c|       (inside)
    {"type": "box", "min": [x, y, z], "max": [x, y, z]}      s = -sdf_box(p)       (inside)
    {"type": "mesh", "path": "barrel.obj"} or {"type": "mesh", "vertices": V, "faces": F}
                                                             s = -sdf_mesh(p)      (inside)
    {"type": "field", "path": "clip.nrrd"}                   s = -value(p)  (a signed distance
                                                             volume, negative inside, as
                                                             ``python -m core field`` writes)

``"invert": true`` swaps the sides. A mesh clip may be open (a hairline drawn as a sheet):
its side comes from the generalized winding number (see ``core.field.mesh``). Each shape
also says how a scene editor's object becomes it (``from_object``, the Blender add-on's
adapter, on plain data); the command line's ``--clip TYPE:N,N,...``
takes an analytic shape's numbers in their declared order, ``--clip TYPE:FILE`` a file.

Blending (4.2): a layer's weight is w = S((s + width/2) / width), S the quintic
smootherstep 6t^5 - 15t^4 + 10t^3 clamped to [0, 1]: exactly 0 and 1 beyond -+width/2,
C2 between, and width 0 gives the hard clip w = [s >= 0]. Inverting gives 1 - w, so the two
sides of one surface always sum to one. What is blended is the medium, not only its colour:
density D = (1 - w) D_a + w D_b (the inner-surface test uses it), extinction
(1 - w) sigma_a D_a + w sigma_b D_b, and colour weighted by each texture's extinction share,
so a texture that is empty at a point does not dilute the other's colour.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..field import io
from ..field.cache import fingerprint
from ..field.mesh.distance import mesh_distance_field
from ..plugin import Param, Registry, check

BARE = {"chain": []}  # the soft object itself, untextured


@dataclass(frozen=True)
class ClipShape:
    """A clip shape. ``params``: its declared parameters; ``distance(surface, points)`` for
    an analytic shape, or ``grid(surface, grid, band, need, cache, what)`` -> a signed
    distance Grid (negative inside) over ``grid``, exact within ``band`` of the surface,
    refused if it does not cover the box ``need``; ``check(surface)``: further conditions
    on checked values.

    ``from_object(obj, own)`` is how a scene editor's object becomes this shape (the
    Blender add-on's adapter, in plain data): ``obj`` a ``ClipObject`` (None when
    ``needs_object`` is False), ``own`` the values of the parameters named in ``user``,
    which the user sets beside the object (the add-on shows them as properties); it
    returns the surface's parameters. ``label`` and ``doc`` name it in menus and help.
    """
    params: dict
    from_object: object = None
    distance: object = None
    grid: object = None
    check: object = None
    user: tuple = ()
    needs_object: bool = True
    label: str = ""
    doc: str = ""


@dataclass(frozen=True)
class ClipObject:
    """What a scene editor tells a clip shape about an object, as plain data: its ``name``
    and ``type`` (Blender's: "MESH", "EMPTY", ...), world ``matrix`` (4 x 4), world-space
    ``dimensions`` of its bounding box, ``bound_box`` (8 local corners), an empty's display
    size ``empty_size``, and ``mesh()`` -> its world-space (vertices, triangles)."""
    name: str
    type: str
    matrix: np.ndarray
    dimensions: tuple = (0.0, 0.0, 0.0)
    bound_box: np.ndarray = None
    empty_size: float = 1.0
    mesh: object = None


def _complete(name, shape):
    if (shape.distance is None) == (shape.grid is None):
        raise ValueError(f"clip shape {name!r} needs exactly one of distance (analytic) and grid")
    if not callable(shape.from_object):
        raise ValueError(f"clip shape {name!r} has no from_object adapter: say how a scene object "
                         f"(or, with needs_object=False, its own parameters alone) becomes this shape")
    for key in shape.user:
        if key not in shape.params:
            raise ValueError(f"clip shape {name!r}: user parameter {key!r} is not declared")


def _plane(surface, p):
    n = np.asarray(surface["normal"])
    return (p @ n + surface["offset"]) / np.linalg.norm(n)


def _sphere(surface, p):
    return surface["radius"] - np.linalg.norm(p - np.asarray(surface["center"]), axis=-1)


def _box(surface, p):
    lo, hi = np.asarray(surface["min"]), np.asarray(surface["max"])
    c, half = (lo + hi) / 2, (hi - lo) / 2
    q = np.abs(p - c) - half
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
    inside = np.minimum(q.max(axis=-1), 0.0)
    return -(outside + inside)


def _refuse(cond, message):
    if cond:
        raise ValueError(message)


def _mesh_grid(surface, grid, band, need, cache, what):
    """The clip mesh's field over the object grid's whole world box, on cubic voxels of its
    smallest spacing (an anisotropic scan's grid has fewer voxels along its coarse axis, so
    its shape would cut the box short)."""
    h = float(grid.spacing.min())
    bounds = grid.bounds()
    key = ("clip", fingerprint({k: v for k, v in surface.items() if k != "invert"}),
           tuple(np.round(grid.origin, 9)), tuple(np.round(bounds[1], 9)), h, band)
    return cache.get(key, lambda: mesh_distance_field(*io.mesh_arrays(surface, what), h, band, bounds=bounds))


def _field_grid(surface, grid, band, need, cache, what):
    clip = cache.get(("clip", fingerprint(surface)), lambda: io.read_volume(surface["path"]))
    check_covers(clip, *need, what)
    return clip


# ---- how a scene object becomes each shape (the add-on's adapters) ------------------------

def _object_plane(obj, own):
    """The object's local XY plane; its +Z side is the texture's. Normals map by the
    inverse transpose, so scaled planes keep their orientation."""
    m = np.asarray(obj.matrix, dtype=np.float64)
    try:
        n = np.linalg.inv(m[:3, :3]).T @ np.array([0.0, 0.0, 1.0])
    except np.linalg.LinAlgError:
        n = np.zeros(3)
    if not np.linalg.norm(n) > 0:
        raise ValueError(f"Clip object '{obj.name}' is scaled flat: its plane has no normal")
    n /= np.linalg.norm(n)
    return {"normal": n.tolist(), "offset": float(-n @ m[:3, 3])}


def _object_sphere(obj, own):
    m = np.asarray(obj.matrix, dtype=np.float64)
    if obj.type == "EMPTY":
        r = obj.empty_size * float(np.linalg.norm(m[:3, :3], axis=0).max())
    else:
        r = max(obj.dimensions) / 2
    if not r > 0:
        raise ValueError(f"Clip object '{obj.name}' has no size for a sphere")
    return {"center": m[:3, 3].tolist(), "radius": float(r)}


def _object_box(obj, own):
    m = np.asarray(obj.matrix, dtype=np.float64)
    if obj.type == "EMPTY":
        s = obj.empty_size
        corners = np.array([(x, y, z) for x in (-s, s) for y in (-s, s) for z in (-s, s)], dtype=np.float64)
    else:
        corners = np.asarray(obj.bound_box, dtype=np.float64)
    w = corners @ m[:3, :3].T + m[:3, 3]
    return {"min": w.min(axis=0).tolist(), "max": w.max(axis=0).tolist()}


def _object_mesh(obj, own):
    if obj.type != "MESH":
        raise ValueError(f"Clip object '{obj.name}' is a {obj.type.lower()}: a Mesh clip needs a mesh object")
    v, f = obj.mesh()
    if len(f) == 0:
        raise ValueError(f"Clip object '{obj.name}' has no faces")
    return {"vertices": v, "faces": f}


def _own_path(obj, own):
    if not own.get("path"):
        raise ValueError("Field clip: set the distance volume's file (.nrrd/.nhdr, as python -m core field writes)")
    return {"path": own["path"]}


CLIP_SHAPES = Registry("clip shape", complete=_complete)
CLIP_SHAPES.register("plane", ClipShape(
    {"normal": Param(kind="vec3"), "offset": Param(0.0)}, _object_plane, _plane,
    check=lambda s: _refuse(not np.linalg.norm(s["normal"]) > 0, "clip plane: 'normal' must not be zero"),
    label="Plane", doc="the object's local XY plane; the texture applies on its +Z side (n.p + offset >= 0)"))
CLIP_SHAPES.register("sphere", ClipShape(
    {"center": Param(kind="vec3"), "radius": Param()}, _object_sphere, _sphere,
    check=lambda s: _refuse(not s["radius"] > 0, f"clip sphere: 'radius' must be > 0, got {s['radius']}"),
    label="Sphere", doc="a sphere at the object (radius: half its largest dimension, or an empty's size); inside"))
CLIP_SHAPES.register("box", ClipShape(
    {"min": Param(kind="vec3"), "max": Param(kind="vec3")}, _object_box, _box,
    check=lambda s: _refuse(np.any(np.asarray(s["max"]) < np.asarray(s["min"])),
                            f"clip box: 'min' must not exceed 'max' on any axis, got {s['min']}, {s['max']}"),
    label="Box", doc="the object's world-space bounding box; inside"))
CLIP_SHAPES.register("mesh", ClipShape(
    {"path": Param(None, kind="path", doc="a mesh file (OBJ, OFF, STL, PLY)")}, _object_mesh, grid=_mesh_grid,
    check=lambda s: _refuse(not s.get("path") and s.get("vertices") is None,
                            "clip mesh needs a 'path' (OBJ, OFF, STL, PLY) or 'vertices' and 'faces'"),
    label="Mesh", doc="the mesh itself (may be open: sided by its winding number); inside"))
CLIP_SHAPES.register("field", ClipShape(
    {"path": Param(kind="path", label="Distance Volume", doc="a signed distance volume (.nrrd/.nhdr), negative "
                                                             "inside, as python -m core field writes")},
    _own_path, grid=_field_grid, user=("path",), needs_object=False,
    label="Distance Volume", doc="a signed distance volume file; inside (negative values)"))


def validate_clip(surface):
    """A checked copy of a clip-surface dict; raises ValueError naming the bad key."""
    if not isinstance(surface, dict):
        raise ValueError(f"a clip surface must be a dict with a 'type', got {type(surface).__name__}")
    kind = surface.get("type")
    if kind not in CLIP_SHAPES:
        raise ValueError(f"clip type must be one of {', '.join(CLIP_SHAPES)}, got {kind!r}")
    shape = CLIP_SHAPES[kind]
    out = check(shape.params, surface, f"clip {kind}")
    if shape.check is not None:
        shape.check(out)
    return out


def _numbers(shape):
    """The sizes of an analytic shape's numbers on the command line, in declared order."""
    return [3 if p.kind == "vec3" else 1 for p in shape.params.values()]


def _path_param(shape):
    paths = [k for k, p in shape.params.items() if p.kind == "path"]
    return paths[0] if len(paths) == 1 else None


def clip_syntax():
    """The command line's --clip forms, one per registered shape: ``TYPE:N,N,...`` for
    analytic shapes (their numbers in declared order), ``TYPE:FILE`` for one read from a file."""
    forms = []
    for name, shape in CLIP_SHAPES.items():
        if shape.distance is not None:
            names = (k.upper() + ("(3)" if p.kind == "vec3" else "") for k, p in shape.params.items())
            forms.append(f"{name}:{','.join(names)}")
        elif _path_param(shape):
            forms.append(f"{name}:FILE")
    return forms


def parse_clip(text):
    """``TYPE:N,N,...`` or ``TYPE:FILE`` (the command line's --clip) -> a clip dict."""
    kind, _, rest = text.partition(":")
    if kind not in CLIP_SHAPES or not (CLIP_SHAPES[kind].distance is not None or _path_param(CLIP_SHAPES[kind])):
        raise ValueError(f"--clip must be one of {', '.join(clip_syntax())}; got {text!r}")
    shape = CLIP_SHAPES[kind]
    if shape.distance is None:
        if not rest:
            raise ValueError(f"--clip {kind}: needs a file after the colon, got {text!r}")
        return {"type": kind, _path_param(shape): rest}
    params, sizes = shape.params, _numbers(shape)
    try:
        v = [float(x) for x in rest.split(",")]
    except ValueError:
        v = []
    if len(v) != sum(sizes):
        raise ValueError(f"--clip {kind}: needs {sum(sizes)} comma-separated numbers "
                         f"({', '.join(params)}), got {rest!r}")
    out, i = {"type": kind}, 0
    for key, n in zip(params, sizes):
        out[key] = v[i:i + n] if n == 3 else v[i]
        i += n
    return out


def two_sided(clip, other=None, blend=0.0, invert=False):
    """Layers for "the texture on one side of ``clip``, ``other`` (default: the bare soft
    object) on the other": the scene's own texture stays the main one (so animation tracks
    such as ``texture.frequency`` address it), and the other side is a layer over it on the
    inverted side of the surface."""
    return [{"texture": other if other is not None else dict(BARE),
             "clip": {**clip, "invert": not invert}, "blend": float(blend)}]


def analytic_distance(surface, points):
    """Signed distance s(p), positive where the texture applies, for an analytic shape."""
    surface = validate_clip(surface)
    shape = CLIP_SHAPES[surface["type"]]
    if shape.distance is None:
        raise ValueError(f"clip type {surface['type']!r} is not analytic: it needs a distance grid")
    return shape.distance(surface, np.asarray(points, dtype=np.float64))


def grid_distance(grid, points):
    """s(p) from a signed distance grid (negative inside): -value, trilinear."""
    return -grid.sample(points)


def check_covers(clip_grid, lo, hi, what="clip field"):
    """Refuse a clip grid that does not cover the box [lo, hi] the texture lives in."""
    clo, chi = clip_grid.bounds()
    tol = 1e-6 * float(np.max(chi - clo))
    if np.any(clo > lo + tol) or np.any(chi < hi - tol):
        raise ValueError(
            f"{what} covers {np.round(clo, 4).tolist()}..{np.round(chi, 4).tolist()} (x, y, z) but the "
            f"object's soft region spans {np.round(lo, 4).tolist()}..{np.round(hi, 4).tolist()}: compute it "
            f"over at least that box (it is resampled trilinearly, so its voxels may differ)")


def clip_weight(layer, grid, need, cache, what):
    """p -> layer weight in [0, 1] for one layer's clip surface and blend width. Grid-based
    clips are built on the object's field ``grid``, or checked to cover ``need`` = (lo, hi),
    the box the texture lives in."""
    surf = validate_clip(layer["clip"])
    width = float(layer.get("blend", 0.0))
    shape = CLIP_SHAPES[surf["type"]]
    if shape.distance is not None:
        def dist(p):
            return shape.distance(surf, p)
    else:
        band = width / 2 + 3 * float(grid.spacing.min())  # exact where the blend needs it; beyond, the sign
        clip = shape.grid(surf, grid, band, need, cache, what)

        def dist(p):
            return grid_distance(clip, p)
    invert = bool(surf.get("invert", False))

    def weight(p):
        w = blend_weight(np.nan_to_num(dist(p), nan=-np.inf), width)
        return 1.0 - w if invert else w
    return weight


def blend_weight(s, width):
    """Layer weight from the signed clip distance ``s``: smootherstep over [-width/2, width/2]."""
    width = float(width)
    if not (np.isfinite(width) and width >= 0):
        raise ValueError(f"blend width must be a finite length >= 0 (world units), got {width}")
    s = np.asarray(s, dtype=np.float64)
    if width == 0:
        return (s >= 0).astype(np.float64)
    t = np.clip(s / width + 0.5, 0.0, 1.0)
    return np.minimum(t * t * t * (t * (6.0 * t - 15.0) + 10.0), 1.0)  # rounding may pass 1 near t = 1


def layered_sampler(base, sigma_base, layers):
    """Compose texture samplers over a base: p -> (density, rgb, extinction).

    ``base(p, known) -> (D, rgb)``; ``layers`` = [(weight(p) -> w in [0, 1], sample, sigma), ...],
    applied in order, each over the result so far. A sampler runs only on the points its
    weight reaches (w > 0 for a layer, w < 1 for what lies under it), and points of weight
    exactly 0 or 1 take the underlying or the layer's values unchanged. ``known``: the
    field's lookups at p (``core.texture.sampler.make_sampler``), handed on at those points.
    """
    def at(fn, p, known, m):  # samplers that take no lookups are called without
        return fn(p[m]) if not known else fn(p[m], {k: v[m] for k, v in known.items()})

    def sample(p, known=None):
        n = len(p)
        ws = [weight(p) for weight, _, _ in layers]
        # What is under layer i is hidden where some later layer has weight 1.
        need = np.ones(n, dtype=bool)
        needs = []
        for w in reversed(ws):
            needs.append(need & (w > 0))
            need = need & (w < 1)
        needs.reverse()
        D = np.zeros(n)
        rgb = np.zeros((n, 3))
        ext = np.zeros(n)
        if need.any():
            D[need], rgb[need] = at(base, p, known, need)
            ext[need] = sigma_base * D[need]
        for (_, fn, sig), w, m in zip(layers, ws, needs):
            if not m.any():
                continue
            d_l, c_l = at(fn, p, known, m)
            e_l = sig * d_l
            wm = w[m]
            full = wm >= 1
            mix_d = (1 - wm) * D[m] + wm * d_l
            mix_e = (1 - wm) * ext[m] + wm * e_l
            share = np.where(mix_e > 0, wm * e_l / np.where(mix_e > 0, mix_e, 1.0), wm)
            mix_c = (1 - share)[:, None] * rgb[m] + share[:, None] * c_l
            D[m] = np.where(full, d_l, mix_d)
            ext[m] = np.where(full, e_l, mix_e)
            rgb[m] = np.where(full[:, None], c_l, mix_c)
        return D, rgb, ext

    return sample
