"""The scene description: one JSON-serialisable dict from source to image, and ``render``.

    {
      "source": {"type": "shape", "name": "dodecahedron"}          # or
                {"type": "mesh", "path": "pawn.obj", "up": "y"}     # OBJ, OFF, STL (PLY via trimesh);
                                              # up: the file's up axis (OBJ: y, turned Z-up as in Blender)
                {"type": "mesh", "vertices": [[x, y, z], ...], "faces": [[i, j, k], ...]}
                {"type": "volume", "path": "head.nhdr", "threshold": 150.5, "isotropic": false,
                 "up": "z"},                  # up "-z": the scan's head lies at -z (turned about x)
                {"type": "volume", "path": "head.raw", "threshold": 0.5,
                 "raw": {"shape": [z, y, x], "dtype": "uint8", "spacing": [dz, dy, dx]}},
      "field": {"resolution": 96} | {"voxel_size": 0.02},        # voxels along the longest side
                 # (a mesh's default: 96); a volume keeps its own voxels unless one is given,
                 # then it is resampled to cubic voxels of that size
      "unit": "feature" | "size" | 0.5,   # the world length of one texture unit: the object's feature
                 # size (default: between its thickness and extent, core.fields.feature_size), its
                 # largest side, or a length (1.0: texture lengths are world units)
      "r_inner": 0.0, "r_outer": 0.15,                            # world units (default: the texture's)
      "texture": {"preset": "fire", "frequency": 3.0, ...} | {"chain": [...], "colour": {...}},
                 # texture lengths (amplitude, 1/frequency, r_outer, fur sizes) are in texture units
      "layers": [{"texture": {...}, "clip": {"type": "plane", "normal": [0, 0, 1], "offset": 0,
                  "invert": false}, "blend": 0.1}],            # over "texture", in order (core.control)
      "camera": {"type": "perspective", "position": [...], "target": [...], "up": [0, 0, 1], "fov": 40},
      "light": {"direction": [-0.4, -0.6, 0.7], "ambient": 0.25, "normals": "density"},
                 # normals: "density" (-grad D, 3 more evaluations per lit sample) or "field"
      "image": {"width": 256, "height": 256, "background": [0.02, 0.02, 0.03]},   # null: transparent
      "march": {"step": null, "skip": true, "jitter": true, "epsilon": 0.001,     # step: world units
                 # (or "step_voxels"; default: the texture's own, about one voxel)
                "adaptive": {"tolerance": 0.02, "levels": 0}},   # adaptive pixels (core.pixels):
                 # interpolate where marched neighbours agree to tolerance; absent or 0: every pixel
      "bake": {"voxel_size": 0, "detail": 1, "memory": 0},   # a baked volume's voxels (core.bake):
                 # 0: the texture's finest length over detail; memory: GiB allowed (0: 3/4 of free)
      "seed": 0,
      "animation": {"frames": [1, 24], "tracks": [{"path": "texture.frequency",
                    "keys": [[1, 1.0], [24, 4.0]], "interpolation": "linear"}]}
    }

Everything is optional; missing parts take the defaults above (the built-in default scene
is a fire hypertexture on a dodecahedron). A layer's texture of ``{"chain": []}`` is the
bare soft object; ``blend`` is a width in world units (0: a hard clip). The distance field
is computed only within the band the textures can reach: r_outer plus the largest
displacement of any texture in any frame, so every frame of an animation shares one field
(and one automatic camera). Inline mesh arrays may be NumPy arrays when the scene is built
in memory (the Blender add-on does so); files hold lists.

This module is the public face of the scene; the work lives by concept: ``core.schema``
(defaults, validation), ``core.fields`` (source types, fields), ``core.cache``,
``core.render`` (the medium, render, frames), ``core.bake`` (voxel grids for a volume
renderer), ``core.control`` (clips, blending),
``core.animation`` (tracks), ``core.texture`` and ``core.operations`` (textures).
"""
from .description.animation import frame_path, frames, scene_at
from .field.cache import FieldCache, fingerprint
from .description.control import BARE, two_sided
from .field.build import Field, build_field
from .output.bake import BakeGrid, bake, slabs
from .render.frame import Cancelled, Medium, medium, render, render_frames
from .description.schema import DEFAULT, default_scene, resolve_texture, validate
from .texture.chain import is_emissive

__all__ = ["BARE", "DEFAULT", "BakeGrid", "Cancelled", "Field", "FieldCache", "Medium", "bake", "build_field",
           "default_scene", "fingerprint", "frame_path", "frames", "is_emissive", "medium", "render",
           "render_frames", "resolve_texture", "scene_at", "slabs", "two_sided", "validate"]
