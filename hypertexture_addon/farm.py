"""A render farm's task in a saved .blend: ``render_chunk`` renders frames START..END of its
hypertexture animation, as the job templates in ``farm/`` call it from
``blender --background FILE --python-expr ...``. Failures end Blender with one line on
stderr and a non-zero status, so the farm marks the task failed and says why."""
import os
import sys

import bpy


def fail(message):
    print(f"error: {message}", file=sys.stderr, flush=True)
    sys.exit(1)


def render_chunk(blend, start, end, output="IMAGES"):
    """Render frames ``start``..``end`` of the open file (``blend``, checked: Blender keeps its
    startup scene when a file cannot be read) as numbered images ("IMAGES") or VDB sequences
    ("VOLUMES"), with the file's own hypertextured objects and paths."""
    want = os.path.abspath(blend)
    if not bpy.data.filepath or os.path.abspath(bpy.data.filepath) != want:
        fail(f"{want}: Blender could not open it")
    if output not in ("IMAGES", "VOLUMES"):
        fail(f"the output must be IMAGES or VOLUMES, got {output!r}")
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = int(start), int(end)
    scene.hypertexture.animation_output = output
    try:
        bpy.ops.hypertexture.render_animation()
    except RuntimeError as e:  # the operator's report: its last line names what to change
        fail(str(e).strip().splitlines()[-1])
