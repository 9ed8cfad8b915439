"""The baked volume in Cycles looks like the add-on's own image from the same camera.

Cycles CPU renders the VDB the add-on bakes (its material as made, film transparent, no
world light, so only the volume's own emission, or a sun lamp, lights it) to a linear EXR;
``render_image`` renders the same scene dict from the same scene camera. Both are compared
premultiplied: mean |RGB|, mean brightness and alpha > 0.5 silhouettes, in linear light and
as seen: each saved as PNG through the scene's view transform (Save as Render, as Blender
saves a render) under AgX and under Standard, with chroma (max - min of RGB) over the
object's pixels. Measured here
(bpy 5.0.1, 64 x 64): fire 0.021, 1.00, IoU 0.99; noise (baked lighting, a sun lamp) 0.033,
1.08, IoU 0.95.
"""
import os

import numpy as np
import pytest

from tests.blender.test_addon import image_array, need_openvdb, png_as_saved, premultiplied

try:
    import bpy
except ImportError:
    bpy = None

SIZE = 64


def _setup(preset, sun):
    bpy.ops.object.select_all(action="DESELECT")
    bpy.ops.mesh.primitive_monkey_add(size=2.0)
    ob = bpy.context.active_object
    ob.hypertexture.enabled = True
    sc = bpy.context.scene
    for o in list(sc.objects):  # the factory cube and point lamp are not part of it
        if o.type == "LIGHT" or (o.type == "MESH" and o != ob):
            bpy.data.objects.remove(o)
    if sun:
        lamp = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
        sc.collection.objects.link(lamp)
        lamp.rotation_euler = (0.6, 0.2, 0.9)
        lamp.data.energy = 3.0
    sc.camera.data.lens = 120  # the factory camera, closer: the object fills a good part of the frame
    ob.hypertexture.preset = preset
    ob.hypertexture.resolution = 48
    ht = sc.hypertexture
    ht.width = ht.height = SIZE
    ht.jitter = False
    return ob, ht


def _cycles(path, samples):
    sc = bpy.context.scene
    sc.render.engine = "CYCLES"
    sc.cycles.device = "CPU"
    sc.cycles.samples = samples
    sc.cycles.use_denoising = False
    sc.render.film_transparent = True
    sc.render.resolution_x = sc.render.resolution_y = SIZE
    sc.render.resolution_percentage = 100
    sc.world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.0
    sc.render.image_settings.file_format = "OPEN_EXR"
    sc.render.image_settings.color_depth = "32"
    sc.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    return image_array(bpy.data.images.load(str(path)))


def _png(sc):
    st = sc.render.image_settings
    st.file_format, st.color_mode, st.color_depth = "PNG", "RGBA", "8"
    return sc


def _chroma(img):
    on = img[..., 3] > 0.5
    straight = img[..., :3][on] / img[..., 3:4][on]
    return float((straight.max(axis=1) - straight.min(axis=1)).mean())


def _compare(cyc, mine):
    """Cycles' image against the add-on's, both premultiplied."""
    a, b = cyc[..., 3] > 0.5, mine[..., 3] > 0.5
    return {"rgb": float(np.abs(cyc[..., :3] - mine[..., :3]).mean()),
            "brightness": float(cyc[..., :3].mean() / max(mine[..., :3].mean(), 1e-9)),
            "chroma": _chroma(cyc) / max(_chroma(mine), 1e-9), "chroma_mine": _chroma(mine),
            "iou": float((a & b).sum() / max((a | b).sum(), 1))}


def seen_alike(m):
    """The issue's bar for the bake as seen: mean |RGB| <= 0.04, brightness and chroma within 15 %."""
    return m["rgb"] <= 0.04 and abs(m["brightness"] - 1) <= 0.15 and abs(m["chroma"] - 1) <= 0.15


def compare(fresh, tmp_path, preset, sun, samples, step=0.0):
    need_openvdb(fresh)
    ob, ht = _setup(preset, sun)
    ht.step = step
    ht.vdb_path = str(tmp_path / "bake.vdb")
    assert bpy.ops.hypertexture.render_image() == {"FINISHED"}
    mine = image_array(bpy.data.images["Hypertexture"])  # premultiplied scene-linear
    assert bpy.ops.hypertexture.bake_volume() == {"FINISHED"}
    ob.hide_render = True
    cyc = _cycles(tmp_path / "cycles.exr", samples)
    out = {**_compare(cyc, mine), "coverage": float((mine[..., 3] > 0.5).mean())}
    sc = bpy.context.scene
    rendered = bpy.data.images.load(str(tmp_path / "cycles.exr"))
    for view in ("AgX", "Standard"):
        sc.view_settings.view_transform = view
        rendered.save_render(str(tmp_path / f"cycles_{view}.png"), scene=_png(sc))
        bpy.data.images["Hypertexture"].save_render(str(tmp_path / f"mine_{view}.png"), scene=_png(sc))
        seen = [premultiplied(png_as_saved(tmp_path / f"{who}_{view}.png")) for who in ("cycles", "mine")]
        out[view] = _compare(*seen)
    print(preset, out)
    if os.environ.get("HT_DUMP"):  # both images side by side, for looking at
        np.save(os.path.join(os.environ["HT_DUMP"], f"cycles_{preset}.npy"), np.stack([mine, cyc]))
    return out


@pytest.mark.slow
def test_baked_fire_in_cycles_matches_the_add_on_image(fresh, tmp_path):
    # A quarter-voxel march: at the default step the add-on's own image of fire's thin
    # slivers differs more from a fine reference (mean |RGB| 0.046 here) than the bake does.
    m = compare(fresh, tmp_path, "fire", sun=False, samples=64, step=0.25)
    assert m["coverage"] > 0.05  # the fire is in view
    assert m["rgb"] <= 0.03 and abs(m["brightness"] - 1) <= 0.25 and m["iou"] >= 0.85
    assert seen_alike(m["AgX"]) and seen_alike(m["Standard"]), m
    assert m["AgX"]["chroma_mine"] >= 0.3 and m["Standard"]["chroma_mine"] >= 0.3  # orange, not pale pink


@pytest.mark.slow
def test_baked_noise_lit_by_the_scene_sun_matches_the_add_on_image(fresh, tmp_path):
    m = compare(fresh, tmp_path, "noise", sun=True, samples=32)
    assert m["coverage"] > 0.05
    assert m["rgb"] <= 0.06 and m["iou"] >= 0.85
    assert seen_alike(m["AgX"]) and seen_alike(m["Standard"]), m


def test_a_sun_lamp_lights_the_add_on_image_from_its_side(fresh):
    bpy.ops.mesh.primitive_monkey_add(size=2.0)
    bpy.context.active_object.hypertexture.enabled = True
    scene = fresh.hypertexture_addon.bridge.scene_dict(bpy.context)
    assert "light" not in scene  # the factory lamp is a point lamp: core's own light
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    bpy.context.scene.collection.objects.link(sun)
    sun.rotation_euler = (0.0, 0.5 * np.pi, 0.0)  # local -Z (where it shines) turned to world -X
    bpy.context.view_layer.update()
    scene = fresh.hypertexture_addon.bridge.scene_dict(bpy.context)
    np.testing.assert_allclose(scene["light"]["direction"], [1.0, 0.0, 0.0], atol=1e-6)  # towards the sun


def test_scene_lighting_bakes_the_albedo_for_cycles_lamps(fresh, tmp_path):
    need_openvdb(fresh)
    ob, ht = _setup("noise", sun=True)
    ht.bake_lighting = "SCENE"
    ht.vdb_path = str(tmp_path / "lit.vdb")
    assert bpy.ops.hypertexture.bake_volume() == {"FINISHED"}
    vol = bpy.data.objects["Suzanne Hypertexture"].data
    assert {g.name for g in vol.grids} == {"density", "color"}
    nodes = vol.materials[0].node_tree.nodes
    attr = next(n for n in nodes if n.type == "ATTRIBUTE")
    assert attr.attribute_name == "color" and vol.render.space == "WORLD"
