"""Results into Blender: image datablocks, image files, OpenVDB files and Volume objects.

Files are written to a temporary name in the target folder and renamed into place, so a
failed or cancelled run never leaves a half-written file or replaces a good one (VDB files
are staged by the operators, which rename them only when a whole run has succeeded).
"""
import os
import tempfile

import bpy
import numpy as np

from ..core.image import write_png


def check_writable(path, what):
    """An absolute output path whose folder exists and is writable, or a clear ValueError."""
    full = bpy.path.abspath(path)
    if not path:
        raise ValueError(f"{what}: no path set")
    if full.startswith("//"):
        raise ValueError(f"{what} '{path}' is relative to the .blend file, which is not saved yet: "
                         f"save the file or give an absolute path")
    folder = os.path.dirname(os.path.abspath(full)) or "."
    if not os.path.isdir(folder):
        raise ValueError(f"{what}: folder '{folder}' does not exist")
    if not os.access(folder, os.W_OK):
        raise ValueError(f"{what}: folder '{folder}' is not writable")
    return os.path.abspath(full)


def temp_path(final):
    """A fresh temporary file beside ``final`` (same folder, so the rename is atomic)."""
    folder, name = os.path.split(final)
    fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=os.path.splitext(name)[1] or ".tmp", dir=folder)
    os.close(fd)
    return tmp


def image_datablock(name, rgba):
    """Make or update the float image ``name`` with ``rgba`` (H, W, 4; row 0 at the top)."""
    h, w = rgba.shape[:2]
    img = bpy.data.images.get(name)
    if img is not None and (img.size[0] != w or img.size[1] != h or not img.is_float):
        bpy.data.images.remove(img)
        img = None
    if img is None:
        img = bpy.data.images.new(name, w, h, alpha=True, float_buffer=True)
    # Core's values are display values (what its PNG holds): show them as they are.
    img.colorspace_settings.name = "Non-Color"
    img.pixels.foreach_set(np.ascontiguousarray(rgba[::-1], dtype=np.float32).ravel())
    img.update()
    return img


def write_image(path, rgba):
    """PNG through core (the same bytes as the command line), EXR through Blender."""
    if path.lower().endswith(".exr"):
        tmp = temp_path(path)
        img = bpy.data.images.new(".hypertexture_exr", rgba.shape[1], rgba.shape[0], alpha=True, float_buffer=True)
        holder = bpy.data.scenes.new(".hypertexture_exr")
        try:
            img.pixels.foreach_set(np.ascontiguousarray(rgba[::-1], dtype=np.float32).ravel())
            st = holder.render.image_settings
            st.file_format, st.color_depth, st.exr_codec, st.color_mode = "OPEN_EXR", "32", "ZIP", "RGBA"
            img.save_render(tmp, scene=holder)
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.remove(tmp)
            bpy.data.images.remove(img)
            bpy.data.scenes.remove(holder)
    else:
        write_png(path, rgba)


def openvdb():
    """Blender's bundled OpenVDB module (``openvdb`` in 4.4+, ``pyopenvdb`` before)."""
    if hasattr(bpy.utils, "expose_bundled_modules"):
        bpy.utils.expose_bundled_modules()
    try:
        import openvdb as vdb
    except ImportError:
        try:
            import pyopenvdb as vdb
        except ImportError:
            raise ValueError("This Blender has no OpenVDB Python module: VDB output is not available") from None
    return vdb


def write_vdb(path, density, colour):
    """Grids "density" (float) and "color" (vec3) in world space, written to ``path`` as is.

    Callers write to a ``temp_path`` and rename once everything is done (see ``ops``).
    """
    vdb = openvdb()
    h = [float(x) for x in density.spacing[::-1]]  # x, y, z
    if not (abs(h[0] - h[1]) < 1e-9 * h[0] and abs(h[0] - h[2]) < 1e-9 * h[0]):
        raise ValueError(f"VDB output needs cubic voxels, got spacing {h} (x, y, z): resample the volume")
    origin = [float(x) for x in density.origin[::-1]]

    def placed(grid, name):
        tr = vdb.createLinearTransform(voxelSize=h[0])
        tr.postTranslate(origin)  # voxel (0, 0, 0)'s centre
        grid.transform = tr
        grid.name = name
        return grid

    d = vdb.FloatGrid()
    d.copyFromArray(np.ascontiguousarray(density.values.transpose(2, 1, 0), dtype=np.float32))
    d = placed(d, "density")
    d.gridClass = vdb.GridClass.FOG_VOLUME
    c = vdb.Vec3SGrid()
    c.copyFromArray(np.ascontiguousarray(colour.transpose(2, 1, 0, 3), dtype=np.float32))
    c = placed(c, "color")
    vdb.write(path, grids=[d, c])


def stage_vdb(final, density, colour):
    """Write the VDB to a temporary file beside ``final`` and return its path (removed
    again if writing fails); the caller renames it once the whole run has succeeded."""
    tmp = temp_path(final)
    try:
        write_vdb(tmp, density, colour)
    except BaseException:
        os.remove(tmp)
        raise
    return tmp


def volume_material(emissive):
    """A Principled Volume reading the "density" and "color" grids."""
    name = "Hypertexture Volume (emissive)" if emissive else "Hypertexture Volume"
    mat = bpy.data.materials.get(name)
    if mat is not None:
        return mat
    mat = bpy.data.materials.new(name)
    if bpy.app.version < (5, 0):
        mat.use_nodes = True
    nt = mat.node_tree
    for n in list(nt.nodes):
        nt.nodes.remove(n)
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    pv = nt.nodes.new("ShaderNodeVolumePrincipled")
    attr = nt.nodes.new("ShaderNodeAttribute")
    attr.attribute_name = "color"
    pv.inputs["Density"].default_value = 1.0  # the grid holds extinction per world unit
    pv.inputs["Density Attribute"].default_value = "density"
    nt.links.new(attr.outputs["Color"], pv.inputs["Color"])
    if emissive:
        nt.links.new(attr.outputs["Color"], pv.inputs["Emission Color"])
        pv.inputs["Emission Strength"].default_value = 1.0
        pv.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    nt.links.new(pv.outputs["Volume"], out.inputs["Volume"])
    return mat


def volume_object(context, name, path, emissive, sequence=None):
    """Make or update the Volume object ``name`` reading ``path`` (or a numbered sequence)."""
    vol = bpy.data.volumes.get(name) or bpy.data.volumes.new(name)
    vol.filepath = path
    if sequence is not None:
        start, count = sequence
        vol.is_sequence = True
        vol.frame_start = start
        vol.frame_duration = count
        vol.frame_offset = start - 1  # file numbers are frame numbers
        vol.sequence_mode = "EXTEND"  # hold the first and last frames outside the range
    else:
        vol.is_sequence = False
    mat = volume_material(emissive)
    if len(vol.materials) == 0:
        vol.materials.append(mat)
    else:
        vol.materials[0] = mat
    obj = bpy.data.objects.get(name)
    if obj is None or obj.data != vol:
        obj = bpy.data.objects.new(name, vol)
        context.scene.collection.objects.link(obj)
    # Load once it is in the scene: a sequence picks its file from the scene's frame.
    context.view_layer.update()
    vol.grids.unload()
    if not vol.grids.load():
        raise ValueError(f"Blender could not load the VDB just written: {vol.grids.error_message}")
    return obj
