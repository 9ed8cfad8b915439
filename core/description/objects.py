"""A scene's objects: each a source with its own field, texture (or layers), texture unit and clip.

A scene holds either one object at its top level (``"source"``, ``"texture"``, ...: the
original form, still valid) or a list of them::

    {"objects": [{"name": "Suzanne", "source": {...}, "texture": {"preset": "fire"}},
                 {"name": "Cube", "source": {...}, "texture": {"preset": "fur"}, "field": {"resolution": 64}}],
     "camera": {...}, "image": {...}}

What the scene sets at its top level (a texture, a field) is every object's default; what
an object sets is its own. Camera, light, image, march and animation are the scene's.
``split`` turns a scene into the scenes of its objects, each of the original one-object
form, so everything that works on one object (fields, media, bakes) works on each
unchanged; animation tracks addressed ``objects.N.…`` move onto object N, and the others
apply to every object.
"""
from __future__ import annotations

import copy
import re

OBJECT_KEYS = ("name", "source", "field", "unit", "r_inner", "r_outer", "texture", "layers", "seed", "bake")
SCENE_ONLY = ("camera", "light", "image", "march", "animation")
_MERGED = ("field", "bake")  # an object's own keys over the scene's, key by key; the rest replace whole
_INDEXED = re.compile(r"^objects\.(\d+)\.(.+)$")


def is_multi(scene):
    return isinstance(scene, dict) and "objects" in scene


def default_name(entry, i):
    """An object's name: its own, else its file's name, else its place in the list."""
    if entry.get("name"):
        return str(entry["name"])
    src = entry.get("source") or {}
    if isinstance(src, dict) and src.get("path"):
        return re.split(r"[\\/]", str(src["path"]))[-1].rsplit(".", 1)[0] or f"object {i}"
    return f"object {i}"


def _check_entries(scene):
    objs = scene["objects"]
    if not isinstance(objs, list) or not objs:
        raise ValueError("objects must be a non-empty list of objects, each with a 'source'")
    if "source" in scene:
        raise ValueError("a scene with 'objects' gives each object its own 'source': remove the top-level 'source'")
    names = []
    for i, entry in enumerate(objs):
        if not isinstance(entry, dict):
            raise ValueError(f"objects[{i}] must be an object with a 'source', got {type(entry).__name__}")
        unknown = set(entry) - set(OBJECT_KEYS)
        if unknown:
            scene_wide = sorted(unknown & set(SCENE_ONLY))
            hint = f" ({', '.join(scene_wide)}: set for the whole scene)" if scene_wide else ""
            raise ValueError(f"objects[{i}]: unknown key(s) {sorted(unknown)}{hint}; an object takes "
                             f"{', '.join(OBJECT_KEYS)}")
        if "source" not in entry:
            raise ValueError(f"objects[{i}] needs a 'source' (a mesh, a volume, a shape)")
        names.append(default_name(entry, i))
    given = [str(e["name"]) for e in objs if e.get("name")]
    twice = sorted({n for n in given if given.count(n) > 1})
    if twice:
        raise ValueError(f"objects: the name(s) {twice} are given to more than one object; name each object "
                         f"apart ('name'), as its bake is named after it")
    return _apart(names, set(given))


def _apart(names, given):
    """Names made from files kept apart as Blender does (suzanne, suzanne.001, ...)."""
    out, seen = [], set(given)
    for n in names:
        if n in given or n not in seen:
            out.append(n)
            seen.add(n)
            continue
        k = 1
        while f"{n}.{k:03d}" in seen:
            k += 1
        out.append(f"{n}.{k:03d}")
        seen.add(out[-1])
    return out


def _tracks_for(anim, i, count):
    """Object ``i``'s animation: tracks ``objects.i.…`` as its own paths, scene-wide tracks as they are."""
    if not anim:
        return anim
    out = copy.deepcopy({k: v for k, v in anim.items() if k != "tracks"})
    tracks = []
    for t, tr in enumerate(anim.get("tracks", []) if isinstance(anim, dict) else []):
        m = _INDEXED.match(tr.get("path", "")) if isinstance(tr, dict) and isinstance(tr.get("path"), str) else None
        if m is None:
            tracks.append(copy.deepcopy(tr))
            continue
        j = int(m.group(1))
        if j >= count:
            raise ValueError(f"animation track {t} ({tr['path']!r}): there are {count} objects (0 to {count - 1})")
        if j == i:
            tracks.append({**copy.deepcopy(tr), "path": m.group(2)})
    out["tracks"] = tracks
    return out


def split(scene):
    """[(name, scene of that one object)], in the scene's order; a one-object scene is
    [(its name, itself)]. Raises ValueError naming what is wrong with ``objects``."""
    if not is_multi(scene):
        return [(default_name(scene if isinstance(scene, dict) else {}, 0), scene)]
    names = _check_entries(scene)
    shared = {k: v for k, v in scene.items() if k != "objects"}
    out = []
    count = len(scene["objects"])
    for i, (name, entry) in enumerate(zip(names, scene["objects"])):
        # Shallow: validation copies what it keeps, and an object's inline mesh is not copied here.
        own = dict(shared)
        for k, v in entry.items():
            if k == "name":
                continue
            merged = k in _MERGED and isinstance(v, dict) and isinstance(own.get(k), dict)
            own[k] = {**own[k], **v} if merged else v
        if shared.get("animation"):
            own["animation"] = _tracks_for(shared["animation"], i, count)
        out.append((name, own))
    return out


def single(scene, what):
    """The scene of a scene's one object (``what`` needs exactly one: a medium, a bake)."""
    if not is_multi(scene):
        return scene
    parts = split(scene)
    if len(parts) > 1:
        raise ValueError(f"{what} is made for one object, and this scene has {len(parts)} "
                         f"({', '.join(n for n, _ in parts)}): take each object's scene from "
                         f"core.scene.objects(scene)")
    return parts[0][1]
