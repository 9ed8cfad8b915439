"""Blender layer of Hypertexture: gathers bpy data into arrays, calls core, makes datablocks.

Each UI module lists its classes in ``CLASSES``; ``register`` walks them in order.
"""
MODULES = ()


def register():
    import bpy
    for mod in MODULES:
        for cls in mod.CLASSES:
            bpy.utils.register_class(cls)


def unregister():
    import bpy
    for mod in reversed(MODULES):
        for cls in reversed(mod.CLASSES):
            bpy.utils.unregister_class(cls)
