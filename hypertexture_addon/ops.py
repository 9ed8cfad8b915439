"""Operators: render an image, bake a volume, render the frame range.

Each operator has three parts: ``plan`` gathers Blender data into core's scene dicts (main
thread); the work runs core (no bpy: in a worker thread when invoked from the UI, so the
progress bar moves and Esc cancels; inline in background mode and from scripts, where
timers never fire); ``finish`` writes files and makes datablocks (main thread). Nothing is
written or created before the work is complete, so a cancelled or failed run leaves the
scene and files as they were.
"""
import os
import threading

import bpy
import numpy as np

from . import bridge, output, props
from ..core.output.bake import prepare, slabs
from ..core.output.formats import FORMATS, format_of
from ..core.output.vdb import check_voxel
from ..core.render.frame import later
from ..core.scene import Cancelled, frame_path, objects, render


class _Job:
    """Core work with a progress fraction and a cancel flag, run inline or in a thread."""

    def __init__(self, work):
        self.work = work
        self.fraction = 0.0
        self.label = ""
        self.cancel = False
        self.result = self.error = None
        self.cancelled = False
        self.done = threading.Event()
        self.on_progress = None  # inline runs only: it may touch bpy
        self.threaded = False  # from the UI: the modal handler shows a preview while it works
        self.preview = None  # a quick, coarse result the work may publish (render_image)

    def progress(self, fraction, label=None):
        if self.cancel:
            raise Cancelled()
        self.fraction = float(fraction)
        if label is not None:
            self.label = label
        if self.on_progress is not None:
            self.on_progress(self.fraction)

    def run(self):
        try:
            self.result = self.work(self)
        except Cancelled:
            self.cancelled = True
        except (ValueError, OSError, MemoryError) as e:
            self.error = str(e) or type(e).__name__
        except Exception as e:  # a bug: still a report, not a traceback in a worker thread
            self.error = f"Hypertexture failed: {type(e).__name__}: {e}"
        finally:
            self.done.set()


class _Runner:
    """Mixin: execute (blocking) and invoke/modal (threaded, progress, Esc) around plan/finish."""
    _busy = False  # one job at a time: the field cache is shared

    def plan(self, context):  # -> (work(job) -> result, finish(context, result) -> message)
        raise NotImplementedError

    def _start(self, context):
        if _Runner._busy:
            self.report({"ERROR"}, "A Hypertexture job is already running: wait for it or press Esc")
            return None
        self._made = []  # output folders this run created: removed again if it fails
        try:
            work, self._finish = self.plan(context)
        except ValueError as e:
            output.remove_folders(self._made)
            self.report({"ERROR"}, str(e))
            return None
        self._job = _Job(work)
        return self._job

    def _end(self, context):
        job = self._job
        if job.cancelled:
            output.remove_folders(self._made)
            self.report({"WARNING"}, "Cancelled: nothing was changed")
            return {"CANCELLED"}
        if job.error is not None:
            output.remove_folders(self._made)
            self.report({"ERROR"}, job.error)
            return {"CANCELLED"}
        try:
            msg = self._finish(context, job.result)
        except (ValueError, OSError) as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        self.report({"INFO"}, msg)
        return {"FINISHED"}

    def execute(self, context):
        job = self._start(context)
        if job is None:
            return {"CANCELLED"}
        wm = context.window_manager
        wm.progress_begin(0.0, 1.0)
        _Runner._busy = True
        try:
            job.on_progress = wm.progress_update
            job.run()
        finally:
            _Runner._busy = False
            wm.progress_end()
        return self._end(context)

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        job = self._start(context)
        if job is None:
            return {"CANCELLED"}
        _Runner._busy = True
        job.threaded = True
        self._preview = None  # (image, [(space, image it showed)]) once a preview is up
        self._thread = threading.Thread(target=job.run, name="hypertexture", daemon=True)
        self._thread.start()
        wm = context.window_manager
        wm.progress_begin(0.0, 1.0)
        self._timer = wm.event_timer_add(0.2, window=context.window)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def _teardown(self, context):
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        if context.workspace is not None:
            context.workspace.status_text_set(None)
        _Runner._busy = False

    def modal(self, context, event):
        job = self._job
        if event.type == "ESC":
            job.cancel = True
            job.done.wait()
            self._teardown(context)
            return self._close_preview(self._end(context))
        if event.type == "TIMER":
            if job.preview is not None and self._preview is None:
                self._open_preview(context, job.preview)
            context.window_manager.progress_update(job.fraction)
            if context.workspace is not None:
                context.workspace.status_text_set(
                    f"Hypertexture: {job.label} {100 * job.fraction:.0f}%  (Esc to cancel)")
            if job.done.is_set():
                self._thread.join()
                self._teardown(context)
                return self._close_preview(self._end(context))
        return {"PASS_THROUGH"}

    def _open_preview(self, context, rgba):
        """Show the coarse first look, blown up to the full size, in open Image Editors."""
        ht = context.scene.hypertexture
        k = PREVIEW_SCALE
        big = np.repeat(np.repeat(rgba, k, axis=0), k, axis=1)[:ht.height, :ht.width]
        img = output.image_datablock(f"{ht.image_name or 'Hypertexture'} (preview)", big)
        shown = []
        for area in (context.screen.areas if context.screen else []):
            if area.type == "IMAGE_EDITOR":
                shown.append((area.spaces.active, area.spaces.active.image))
                area.spaces.active.image = img
        self._preview = (img, shown)

    def _close_preview(self, outcome):
        """Remove the preview; where the run did not finish, the editors show what they did."""
        if getattr(self, "_preview", None) is None:
            return outcome
        img, shown = self._preview
        self._preview = None
        for space, before in shown:
            if space.image == img:
                space.image = before
        bpy.data.images.remove(img)
        return outcome


PREVIEW_SCALE = 4  # the preview's pixels are this many times larger each way
PREVIEW_SHARE = 0.1  # of the progress bar; the preview's field build is the whole render's


def preview_scene(scene):
    """The scene at 1 / PREVIEW_SCALE of the resolution each way (the same framing)."""
    img = scene["image"]
    small = {**img, "width": max(1, -(-img["width"] // PREVIEW_SCALE)),
             "height": max(1, -(-img["height"] // PREVIEW_SCALE))}
    return {**scene, "image": small}


def _bake_to(path, scene, progress):
    """Bake ``scene`` into a temporary VDB beside ``path``: (temporary path, core.output.bake.Bake,
    active voxels per grid). The memory is checked before anything is allocated."""
    bk = prepare(scene, cache=bridge.CACHE, progress=progress)
    check_voxel(bk.grid)
    tmp, active = output.stage_vdb(path, bk.grid, slabs(bk, progress=later(progress, bk.md.done)))
    return tmp, bk, active


def _show(context, img):
    for area in (context.screen.areas if context.screen else []):
        if area.type == "IMAGE_EDITOR":
            area.spaces.active.image = img


class HYPERTEXTURE_OT_render_image(_Runner, bpy.types.Operator):
    """Render every hypertextured object of the scene into one image"""
    bl_idname = "hypertexture.render_image"
    bl_label = "Render Hypertexture Image"
    bl_options = {"REGISTER", "UNDO"}

    def plan(self, context):
        ht = context.scene.hypertexture
        scene = bridge.scene_dict(context)
        path = output.output_path(ht.output_path, "Output file") if ht.output_path else None
        if path:
            format_of(path, "image", f"Output file '{ht.output_path}'")
            output.make_folder(path, "Output file", self._made)
        name = ht.image_name or "Hypertexture"

        def work(job):
            start = 0.0
            if job.threaded:  # a first look at a sixteenth of the pixels, then the whole
                job.progress(0.0, "preview")
                job.preview = render(preview_scene(scene), cache=bridge.CACHE,
                                     progress=lambda f: job.progress(PREVIEW_SHARE * f))[0]
                start = PREVIEW_SHARE
            job.progress(start, "rendering")
            return render(scene, cache=bridge.CACHE, progress=later(job.progress, start))

        def finish(context, result):
            rgba, info = result
            if path:
                output.write_image(path, rgba, context.scene)
            img = output.image_datablock(name, rgba)
            _show(context, img)
            return (f"Hypertexture: {rgba.shape[1]}x{rgba.shape[0]} into image '{img.name}'"
                    + (f" and {path}" if path else "") + f" ({info['samples']} samples)")
        return work, finish


def _targets(context, only_active):
    """The hypertextured objects a bake or animation takes: all, or the active one."""
    objs = bridge.hypertextured(context.scene)
    if not only_active:
        return objs
    obj = context.active_object
    if obj is None or not obj.hypertexture.enabled:
        raise ValueError("The active object has no Hypertexture: tick Hypertexture on it, or bake them all")
    return [obj]


def _volumes(context, objs, paths, glows, sequence=None):
    """A Volume object per hypertextured object, named after it, reading its file(s)."""
    return [output.volume_object(context, output.volume_name(o.name), p, g, sequence=sequence)
            for o, p, g in zip(objs, paths, glows)]


class HYPERTEXTURE_OT_bake_volume(_Runner, bpy.types.Operator):
    """Bake each hypertextured object to its own OpenVDB file (density, color) and a Volume object named after it"""
    bl_idname = "hypertexture.bake_volume"
    bl_label = "Bake Hypertexture Volumes"
    bl_options = {"REGISTER", "UNDO"}

    only_active: bpy.props.BoolProperty(
        name="Active Object Only", default=False,
        description="Bake only the active object; the other objects' volumes stay as they are")

    def plan(self, context):
        ht = context.scene.hypertexture
        objs = _targets(context, self.only_active)
        scene = bridge.scene_dict(context, objs)
        base = output.output_path(ht.vdb_path, "VDB file")
        format_of(base, "volume", f"VDB file '{ht.vdb_path}'")
        paths = [output.object_file(base, o.name) for o in objs]
        output.make_folder(paths[0], "VDB file", self._made)
        output.openvdb()  # fail now, not after the work, if this Blender has none
        parts = [own for _, own in objects(scene)]

        def work(job):
            staged = []
            try:
                for i, (path, own) in enumerate(zip(paths, parts)):
                    def step(x, i=i):
                        job.progress((i + x) / len(parts), f"baking {objs[i].name}")
                    staged.append(_bake_to(path, own, step))
            except BaseException:
                for tmp, _, _ in staged:
                    os.remove(tmp)
                raise
            return staged

        def finish(context, staged):
            for path, (tmp, _, _) in zip(paths, staged):
                os.replace(tmp, path)
            made = _volumes(context, objs, paths, [bk.glows for _, bk, _ in staged])
            hidden = bridge.hide_sources(bridge.source_objects(objs), ht)
            lines = []
            for obj, path, (_, bk, active) in zip(made, paths, staged):
                nz, ny, nx = bk.grid.shape
                lines.append(f"'{obj.name}' {nx} x {ny} x {nz} voxels of {bk.grid.voxel:.4g} "
                             f"({active['density']:,} active) in {path}")
            return ("Hypertexture: baked " + "; ".join(lines)
                    + (f"; hidden from renders: {', '.join(hidden)}" if hidden else ""))
        return work, finish


class HYPERTEXTURE_OT_render_animation(_Runner, bpy.types.Operator):
    """Render the scene's frame range with hypertexture: numbered images (####) or a VDB sequence per object"""
    bl_idname = "hypertexture.render_animation"
    bl_label = "Render Hypertexture Animation"
    bl_options = {"REGISTER", "UNDO"}

    def plan(self, context):
        sc = context.scene
        ht = sc.hypertexture
        frames = list(range(sc.frame_start, sc.frame_end + 1, max(1, sc.frame_step)))
        volumes = ht.animation_output == "VOLUMES"
        objs = _targets(context, False)
        if volumes:
            base = output.output_path(ht.vdb_path, "VDB file")
            vdb = FORMATS["vdb"].extensions[0]
            base = base if base.lower().endswith(vdb) else base + vdb
            firsts = [output.object_file(base, o.name) for o in objs]
            paths = [[frame_path(p, f) for p in firsts] for f in frames]  # per frame, per object
            output.make_folder(firsts[0], "VDB file", self._made)
        else:
            fmt = sc.render.image_settings.file_format
            if fmt not in ("PNG", "OPEN_EXR"):
                raise ValueError(f"Animation images are written as PNG or OpenEXR: set the output format "
                                 f"(Output Properties) to one of them, not {fmt}")
            paths = [output.output_path(sc.render.frame_path(frame=f), "Animation output path") for f in frames]
            output.make_folder(paths[0], "Animation output path", self._made)
        # Blender evaluates keyframes on frame change, so read the properties frame by frame.
        current = sc.frame_current
        scenes = []
        try:
            for f in frames:
                sc.frame_set(f)
                scenes.append(bridge.scene_dict(context, objs))
        finally:
            sc.frame_set(current)

        def work(job):
            done, glows = [], [False] * len(objs)
            try:
                for i, (f, scene) in enumerate(zip(frames, scenes)):
                    def step(x, i=i, f=f):
                        job.progress((i + x) / len(frames), f"frame {f}")
                    if volumes:
                        parts = [own for _, own in objects(scene)]
                        for k, (path, own) in enumerate(zip(paths[i], parts)):
                            tmp, bk, _ = _bake_to(path, own, lambda x, k=k: step((k + x) / len(parts)))
                            done.append(tmp)
                            glows[k] = glows[k] or bk.glows
                    else:
                        done.append(render(scene, cache=bridge.CACHE, progress=step)[0])
            except BaseException:
                for t in done:
                    if isinstance(t, str) and os.path.exists(t):
                        os.remove(t)
                raise
            return done, glows

        def finish(context, result):
            result, glows = result
            flat = [p for row in paths for p in row] if volumes else paths
            for p, item in zip(flat, result):
                if volumes:
                    os.replace(item, p)
                else:
                    output.write_image(p, item, context.scene)
            hidden = []
            if volumes:
                _volumes(context, objs, paths[0], glows, sequence=(frames[0], len(frames)))
                hidden = bridge.hide_sources(bridge.source_objects(objs), ht)
            return (f"Hypertexture: {len(frames)} frames written ({flat[0]} ... {flat[-1]})"
                    + (f"; hidden from renders: {', '.join(hidden)}" if hidden else ""))
        return work, finish


class HYPERTEXTURE_OT_enable_selected(bpy.types.Operator):
    """Give every selected object with faces Hypertexture (each with its own settings)"""
    bl_idname = "hypertexture.enable_selected"
    bl_label = "Enable on Selected"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        objs = [o for o in context.selected_objects if o.type in bridge.GEOMETRY]
        if not objs:
            self.report({"ERROR"}, "No object with faces selected: select meshes, curves with a bevel or text")
            return {"CANCELLED"}
        for o in objs:
            o.hypertexture.enabled = True
        self.report({"INFO"}, f"Hypertexture on {', '.join(o.name for o in objs)}")
        return {"FINISHED"}


class HYPERTEXTURE_OT_activate(bpy.types.Operator):
    """Make this object the active one, to show and edit its Hypertexture settings"""
    bl_idname = "hypertexture.activate"
    bl_label = "Show Object's Settings"
    bl_options = {"REGISTER", "UNDO"}

    name: bpy.props.StringProperty()

    def execute(self, context):
        obj = context.scene.objects.get(self.name)
        if obj is None:
            self.report({"ERROR"}, f"No object '{self.name}' in this scene")
            return {"CANCELLED"}
        for o in context.selected_objects:
            o.select_set(False)
        obj.select_set(True)
        context.view_layer.objects.active = obj
        return {"FINISHED"}


class HYPERTEXTURE_OT_apply_saved(bpy.types.Operator):
    """Put the Hypertexture settings this file saved for its selection onto the selected objects"""
    bl_idname = "hypertexture.apply_saved"
    bl_label = "Apply Saved Settings"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        look = props.saved_look(context.scene.hypertexture)
        objs = [o for o in context.selected_objects if o.type in bridge.GEOMETRY]
        if not look or not objs:
            self.report({"ERROR"}, "Select the objects the saved settings were for" if look
                        else "This file has no saved settings to apply")
            return {"CANCELLED"}
        for o in objs:
            props.apply_look(o, look)
        props.forget_look(context.scene.hypertexture)
        self.report({"INFO"}, f"Saved Hypertexture settings on {', '.join(o.name for o in objs)}")
        return {"FINISHED"}


CLASSES = (HYPERTEXTURE_OT_render_image, HYPERTEXTURE_OT_bake_volume, HYPERTEXTURE_OT_render_animation,
           HYPERTEXTURE_OT_enable_selected, HYPERTEXTURE_OT_activate, HYPERTEXTURE_OT_apply_saved)
