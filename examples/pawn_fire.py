"""Headless example: a chess pawn on fire, rendered to PNG and baked to a VDB volume.

    blender --background --factory-startup --python examples/pawn_fire.py -- --mesh PAWN.obj --out pawn.png --vdb pawn.vdb
    python examples/pawn_fire.py --mesh PAWN.obj --out pawn.png --vdb pawn.vdb      (with pip's bpy module)

Uses the installed Hypertexture extension if it is enabled, else loads it from this
repository as a local extension repository (no installation needed).
"""
import argparse
import os
import sys
import tempfile

import bpy
import addon_utils

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT_PAWN = os.path.join(HERE, "..", "..", "shared", "datasets", "meshes", "chess_pawn.obj")


def args():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mesh", default=DEFAULT_PAWN, help="mesh file (OBJ)")
    ap.add_argument("--out", default="pawn_fire.png")
    ap.add_argument("--vdb", default="pawn_fire.vdb",
                    help="VDB file, one per object with its name added: pawn_fire_chess_pawn.vdb ('' to skip)")
    ap.add_argument("--size", type=int, default=320)
    ap.add_argument("--resolution", type=int, default=96)
    return ap.parse_args(argv)


def enable_hypertexture():
    for mod in bpy.context.preferences.addons.keys():
        if mod.split(".")[-1] == "hypertexture":
            return mod
    folder = tempfile.mkdtemp(prefix="ht-repo-")
    os.symlink(os.path.abspath(os.path.join(HERE, "..")), os.path.join(folder, "hypertexture"))
    bpy.context.preferences.extensions.repos.new(name="ht_local", module="ht_local",
                                                 custom_directory=folder, source="USER")
    name = "bl_ext.ht_local.hypertexture"
    addon_utils.enable(name, default_set=True, handle_error=None)
    return name


def main():
    a = args()
    enable_hypertexture()
    bpy.ops.wm.read_homefile(app_template="")
    for ob in list(bpy.data.objects):
        if ob.type == "MESH":
            bpy.data.objects.remove(ob)
    bpy.ops.wm.obj_import(filepath=os.path.abspath(a.mesh))
    for ob in bpy.context.selected_objects:  # what the importer made: each gets its own settings
        ob.hypertexture.enabled = True
        ob.hypertexture.preset = "fire"
        ob.hypertexture.resolution = a.resolution
    ht = bpy.context.scene.hypertexture
    ht.camera = "AUTO"
    ht.width = ht.height = a.size
    ht.output_path = os.path.abspath(a.out)
    if bpy.ops.hypertexture.render_image() != {"FINISHED"}:
        sys.exit(1)
    if a.vdb:
        ht.vdb_path = os.path.abspath(a.vdb)
        try:
            bpy.ops.hypertexture.bake_volume()
        except RuntimeError as e:  # e.g. a Blender build without OpenVDB's Python module
            print(f"bake skipped: {e}")


if __name__ == "__main__":
    main()
    if not bpy.app.binary_path and bpy.app.version < (4, 3):
        # The bpy 4.2 module crashes in Python's shutdown once an add-on with property
        # callbacks was registered; the work is done and written, so leave before that.
        sys.stdout.flush()
        os._exit(0)
