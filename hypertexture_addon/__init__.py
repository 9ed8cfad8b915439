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
    from ..core.field import processes
    # A march's tiles fork where that is safe (core.field.processes); a running Blender's
    # UI, GPU contexts and threads are not copied into children: threads there.
    processes.use(bpy.app.background)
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
