"""Results into Blender: image datablocks, image files, OpenVDB files and Volume objects.

Files are written to a temporary name in the target folder and renamed into place, so a
failed or cancelled run never leaves a half-written file or replaces a good one (VDB files
are staged by the operators, which rename them only when a whole run has succeeded).
"""
import os
import tempfile
import uuid

import bpy
import numpy as np

from ..core.field.io import check_writable, new_file_mode
from ..core.output.formats import format_of
from ..core.output.vdb import write as vdb_write


# Unsaved files' outputs of this Blender session stay apart from other sessions' (whose
# scenes may have the same name), so one never overwrites another's bake.
_SESSION = uuid.uuid4().hex[:8]


def unsaved_folder():
    """Where relative outputs of an unsaved file go: a folder of this session and scene in
    the Temporary Files folder of Blender's preferences, else the system's. Not
    ``bpy.app.tempdir``: Blender deletes that session folder when it quits, and a bake there
    would be lost with it."""
    pref = bpy.context.preferences.filepaths.temporary_directory
    base = bpy.path.abspath(pref) if pref else tempfile.gettempdir()
    scene = bpy.path.clean_name(bpy.context.scene.name) if bpy.context.scene else "scene"
    return os.path.join(base, f"hypertexture-{_SESSION}-{scene}")


def output_path(path, what):
    """The absolute path of an output, as Blender resolves its own: "//" and other relative
    paths are relative to the .blend file's folder, or to ``unsaved_folder`` while the file
    is unsaved; never to the process's working directory."""
    if not path:
        raise ValueError(f"{what}: no path set")
    if path.startswith("//") or not os.path.isabs(path):
        base = os.path.dirname(bpy.data.filepath) if bpy.data.filepath else unsaved_folder()
        path = os.path.join(base, path[2:] if path.startswith("//") else path)
    return os.path.normpath(path)


def object_file(base, name):
    """An object's own file beside ``base``: hypertexture.vdb -> hypertexture_Suzanne.vdb."""
    stem, ext = os.path.splitext(base)
    return f"{stem}_{bpy.path.clean_name(name)}{ext}"


def volume_name(name):
    """The Volume object (and its data) that holds object ``name``'s bake."""
    return f"{name} Hypertexture"


def make_folder(path, what, made):
    """Create ``path``'s folder if it is missing, as Blender's renders do; the folders made
    are appended to ``made`` (deepest first) so a failed run can take them back
    (``remove_folders``). A clear ValueError where it cannot be written."""
    folder = os.path.dirname(path)
    missing = []
    while folder and not os.path.isdir(folder):
        missing.append(folder)
        folder = os.path.dirname(folder)
    if not os.access(folder or ".", os.W_OK):
        raise ValueError(f"{what}: folder '{folder}' is not writable")
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
    except OSError as e:
        raise ValueError(f"{what}: cannot create folder '{os.path.dirname(path)}': {e.strerror}") from None
    made.extend(missing)
    try:
        check_writable(path, what)
    except ValueError:
        remove_folders(made)
        raise
    return path


def remove_folders(made):
    """Remove the folders ``make_folder`` made that are still empty (deepest first)."""
    for folder in made:
        try:
            os.rmdir(folder)
        except OSError:
            pass
    made.clear()


def temp_path(final):
    """A fresh temporary file beside ``final`` (same folder, so the rename is atomic), with
    the mode any new file gets (mkstemp's are private, and the rename would keep that)."""
    folder, name = os.path.split(final)
    fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=os.path.splitext(name)[1] or ".tmp", dir=folder)
    os.close(fd)
    os.chmod(tmp, new_file_mode())
    return tmp


LINEAR = "Linear Rec.709"  # Blender's scene-linear space (4.0 and later), what core renders


def premultiplied(rgba):
    """Straight-alpha RGBA (core's images) -> premultiplied float32, rows bottom-up: what
    Blender's float image buffers hold."""
    a = np.asarray(rgba, dtype=np.float32)
    out = np.concatenate([a[..., :3] * a[..., 3:4], a[..., 3:4]], axis=2)
    return np.ascontiguousarray(out[::-1]).ravel()


def image_datablock(name, rgba):
    """Make or update the float image ``name`` with ``rgba`` (H, W, 4 straight alpha; row 0
    at the top), in scene-linear space: the Image Editor shows it through the scene's view
    transform, as it shows a Cycles render."""
    h, w = rgba.shape[:2]
    img = bpy.data.images.get(name)
    if img is not None and (img.size[0] != w or img.size[1] != h or not img.is_float):
        bpy.data.images.remove(img)
        img = None
    if img is None:
        img = bpy.data.images.new(name, w, h, alpha=True, float_buffer=True)
    img.colorspace_settings.name = LINEAR
    img.pixels.foreach_set(premultiplied(rgba))
    img.update()
    return img


# What of a scene's colour management "Save as Render" applies: its view settings and display.
_VIEW = ("view_transform", "look", "exposure", "gamma")


def write_image(path, rgba, scene):
    """``rgba`` written as Blender's Save as Render writes an image: a PNG through ``scene``'s
    view transform (AgX, Standard, ..., its look, exposure and gamma), an EXR as scene-linear
    premultiplied values. Written to a temporary file and renamed."""
    fmt = format_of(path, "image", "An image file")
    tmp = temp_path(path)
    img = bpy.data.images.new(".hypertexture_out", rgba.shape[1], rgba.shape[0], alpha=True, float_buffer=True)
    holder = bpy.data.scenes.new(".hypertexture_out")
    try:
        img.colorspace_settings.name = LINEAR
        img.pixels.foreach_set(premultiplied(rgba))
        holder.display_settings.display_device = scene.display_settings.display_device
        for key in _VIEW:
            setattr(holder.view_settings, key, getattr(scene.view_settings, key))
        st = holder.render.image_settings
        if fmt == "exr":
            st.file_format, st.color_depth, st.exr_codec, st.color_mode = "OPEN_EXR", "32", "ZIP", "RGBA"
        else:
            st.file_format, st.color_depth, st.color_mode = "PNG", "8", "RGBA"
        img.save_render(tmp, scene=holder)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
        bpy.data.images.remove(img)
        bpy.data.scenes.remove(holder)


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


def write_vdb(path, bg, parts):
    """Core's bake slabs as sparse grids in ``path`` (``core.output.vdb.write``), written as is:
    callers write to a ``temp_path`` and rename once all is done."""
    return vdb_write(openvdb(), path, bg, parts)


def stage_vdb(final, bg, parts):
    """Write the VDB to a temporary file beside ``final``: (its path, active voxels per grid);
    it is removed again if writing fails or is cancelled, and the caller renames it once
    the whole run has succeeded."""
    tmp = temp_path(final)
    try:
        active = write_vdb(tmp, bg, parts)
    except BaseException:
        os.remove(tmp)
        raise
    return tmp, active


MATERIAL_VERSION = 2  # 2: emission from the "emission" grid (1 emitted the colour grid)


def volume_material(glows):
    """A Principled Volume reading the baked grids: extinction from "density" (per world
    unit), and either the light itself from "emission" (``glows``: fire, or baked
    lighting; strength 1, no scattering) or the albedo from "color" for Cycles' lamps to
    light. "temperature" (fire) is the node's default Temperature Attribute, for an
    artist who raises Blackbody Intensity."""
    name = "Hypertexture Volume (emissive)" if glows else "Hypertexture Volume"
    mat = bpy.data.materials.get(name)
    if mat is not None and mat.get("hypertexture_grids") == MATERIAL_VERSION:
        return mat
    mat = mat or bpy.data.materials.new(name)  # one made by an earlier version is rewired
    mat["hypertexture_grids"] = MATERIAL_VERSION
    if bpy.app.version < (5, 0):
        mat.use_nodes = True
    nt = mat.node_tree
    for n in list(nt.nodes):
        nt.nodes.remove(n)
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    pv = nt.nodes.new("ShaderNodeVolumePrincipled")
    attr = nt.nodes.new("ShaderNodeAttribute")
    pv.inputs["Density"].default_value = 1.0  # the grid holds extinction per world unit
    pv.inputs["Density Attribute"].default_value = "density"
    if glows:
        # Cycles emits Emission Strength x Emission Color wherever the volume is, without a
        # density factor: the grid holds colour x extinction, the marcher's emission.
        attr.attribute_name = "emission"
        nt.links.new(attr.outputs["Color"], pv.inputs["Emission Color"])
        pv.inputs["Emission Strength"].default_value = 1.0
        pv.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)  # absorbs, scatters nothing
    else:
        attr.attribute_name = "color"
        nt.links.new(attr.outputs["Color"], pv.inputs["Color"])
    nt.links.new(pv.outputs["Volume"], out.inputs["Volume"])
    return mat


def volume_object(context, name, path, glows, sequence=None):
    """Make or update the Volume object ``name`` reading ``path`` (or a numbered sequence)."""
    vol = bpy.data.volumes.get(name) or bpy.data.volumes.new(name)
    vol.filepath = path
    vol.render.space = "WORLD"  # density per world unit, whatever the object's scale
    if sequence is not None:
        start, count = sequence
        vol.is_sequence = True
        vol.frame_start = start
        vol.frame_duration = count
        vol.frame_offset = start - 1  # file numbers are frame numbers
        vol.sequence_mode = "EXTEND"  # hold the first and last frames outside the range
    else:
        vol.is_sequence = False
    mat = volume_material(glows)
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
    # Motion blur: Cycles moves the volume along its velocity grid (world units per second).
    moving = any(g.name == "velocity" for g in vol.grids)
    vol.velocity_grid = "velocity" if moving else ""
    if moving:
        vol.velocity_unit = "SECOND"
    return obj
