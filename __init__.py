"""Hypertexture, as a Blender extension: the thin entry point Blender loads.

Everything Blender-specific lives in ``hypertexture_addon``; the maths is in ``core``,
which never imports bpy and runs the same outside Blender.
"""


def register():
    from .hypertexture_addon import register as _register
    _register()


def unregister():
    from .hypertexture_addon import unregister as _unregister
    _unregister()
