"""Blender layer of Hypertexture: gathers bpy data into arrays, calls core, makes datablocks.

Modules: ``props`` (the settings at ``Scene.hypertexture``, generated from core's
registries), ``bridge`` (bpy data and settings -> core's scene dict), ``ops`` (operators),
``output`` (images, VDB, Volume objects), ``panel`` (sidebar panel, user presets). Each UI
module lists its classes in ``CLASSES`` (``props`` fills its own from core's registries at
registration, ``props.build``); ``register`` walks them in order and ``unregister`` in reverse.
"""
from . import ops, panel, props

MODULES = (props, ops, panel)


def register():
    import bpy
    props.build()
    for mod in MODULES:
        for cls in mod.CLASSES:
            bpy.utils.register_class(cls)
    props.register()


def unregister():
    import bpy
    props.unregister()
    for mod in reversed(MODULES):
        for cls in reversed(mod.CLASSES):
            bpy.utils.unregister_class(cls)
