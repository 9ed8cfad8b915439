"""The public face of core: the scene description in, an image or a bake out.

A scene is one JSON-serialisable dict (``docs/scene-format.md`` describes every key and its
default; ``core.description.schema`` checks it) of one object or several (``objects(scene)``:
each object's own scene, ``core.description.objects``). The work reads through as a pipeline:
``validate`` (defaults, checks, textures resolved), the field it needs (``build_field``,
``core.field``), the medium of one frame (``medium``: world-scaled textures, layers and clips,
skipping; ``core.render.frame``), then the march (``render``, ``render_frames``) or a bake
(``bake``, ``slabs``; ``core.output.bake``). The command line and the Blender add-on import
from here.
"""
from .description.animation import frame_path, frames, scene_at
from .description.control import BARE, two_sided
from .description.objects import split as objects
from .description.schema import DEFAULT, default_scene, resolve_texture, validate
from .field.build import Field, build_field
from .field.cache import FieldCache, fingerprint
from .output.bake import BakeGrid, bake, slabs
from .render.frame import Cancelled, Medium, medium, render, render_frames
from .texture.chain import is_emissive

__all__ = ["BARE", "DEFAULT", "BakeGrid", "Cancelled", "Field", "FieldCache", "Medium", "bake", "build_field",
           "default_scene", "fingerprint", "frame_path", "frames", "is_emissive", "medium", "objects", "render",
           "render_frames", "resolve_texture", "scene_at", "slabs", "two_sided", "validate"]
