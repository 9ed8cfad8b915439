"""The extension in real Blender (bpy module): install, operators, output, panel, errors."""
import os
import subprocess
import sys
import threading
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

try:
    import bpy
except ImportError:
    bpy = None

ROOT = Path(__file__).resolve().parents[2]
PAWN = ROOT.parent / "shared" / "datasets" / "meshes" / "chess_pawn.obj"


def has_openvdb(pkg):
    try:
        pkg.hypertexture_addon.output.openvdb()
        return True
    except ValueError:
        return False


def need_openvdb(pkg):
    if not has_openvdb(pkg):
        pytest.skip("this bpy build has no OpenVDB Python module (the bpy 4.2 wheel ships none)")


def image_array(img):
    """An image's pixels, row 0 at the top (float images hold premultiplied values)."""
    w, h = img.size
    a = np.empty(w * h * 4, np.float32)
    img.pixels.foreach_get(a)
    return a.reshape(h, w, 4)[::-1]


def premultiplied(rgba):
    return np.concatenate([rgba[..., :3] * rgba[..., 3:4], rgba[..., 3:4]], axis=2)


def png_as_saved(path):
    """A PNG Blender wrote, as the display values (straight alpha, 0-1) it holds."""
    img = bpy.data.images.load(str(path))
    img.colorspace_settings.name = "Non-Color"
    a = image_array(img).astype(np.float64)
    bpy.data.images.remove(img)
    return a


def blender_config():
    """Blender's own OpenColorIO config (what its AgX is), for core's views."""
    return os.path.join(bpy.utils.system_resource("DATAFILES"), "colormanagement", "config.ocio")


# ---- packaging ------------------------------------------------------------------------------

def test_manifest_validates_and_the_zip_holds_only_the_extension(built_zip, ext):
    ext_tool, run_ext = ext
    r = run_ext("validate", "--valid-tags", str(ext_tool("tags")), str(ROOT))
    assert r.returncode == 0, r.stdout + r.stderr
    names = zipfile.ZipFile(built_zip).namelist()
    assert "blender_manifest.toml" in names and "__init__.py" in names
    assert "core/scene.py" in names and "hypertexture_addon/ops.py" in names
    assert "core/texture/presets/fire.json" in names
    for junk in ("tests/", "bench/", ".ci/", "docs/", "requirements.txt", ".venv"):
        assert not any(n.startswith(junk) for n in names), junk
    assert not any("numpy" in n for n in names)  # never bundle numpy


def test_the_installed_core_reads_its_version_from_the_manifest(fresh):
    import tomllib
    assert fresh.core.__version__ == tomllib.loads((ROOT / "blender_manifest.toml").read_text())["version"]


def test_register_unregister_register(fresh, installed):
    import addon_utils
    assert hasattr(bpy.types.Scene, "hypertexture") and hasattr(bpy.ops.hypertexture, "render_image")
    addon_utils.disable(installed, default_set=True)
    assert not hasattr(bpy.types.Scene, "hypertexture")
    assert "HYPERTEXTURE_PT_main" not in dir(bpy.types)
    addon_utils.enable(installed, default_set=True, handle_error=None)
    assert hasattr(bpy.types.Scene, "hypertexture") and "HYPERTEXTURE_PT_main" in dir(bpy.types)


def test_no_sys_path_edits_and_relative_imports_only():
    for path in list((ROOT / "hypertexture_addon").glob("*.py")) + [ROOT / "__init__.py"]:
        text = path.read_text()
        assert "sys.path" not in text, path
        for line in text.splitlines():
            s = line.strip()
            if s.startswith(("from core", "import core", "from hypertexture_addon", "import hypertexture")):
                pytest.fail(f"{path.name}: absolute import of our own package: {s}")


# ---- operators ------------------------------------------------------------------------------

@pytest.mark.parametrize("view", ["Standard", "AgX"])
def test_render_image_matches_core_for_the_same_settings(suzanne, fresh, tmp_path, view, monkeypatch):
    """The image datablock holds core's scene-linear light (premultiplied, as Blender's float
    images do, in Linear Rec.709, so the Image Editor shows it through the view transform);
    its PNG goes through the scene's view as Save as Render does, and equals core's own PNG
    under the same view (AgX by Blender's OCIO config) to an 8-bit step."""
    sc = bpy.context.scene
    sc.view_settings.view_transform = view
    ht = sc.hypertexture
    ht.output_path = str(tmp_path / "suzanne.png")
    assert bpy.ops.hypertexture.render_image() == {"FINISHED"}
    img = bpy.data.images["Hypertexture"]
    assert img.colorspace_settings.name == "Linear Rec.709"
    px = image_array(img)
    assert px.shape == (48, 48, 4)
    assert px[..., 3].max() > 0.5 and px[..., 3].min() == 0 and px[..., :3].std() > 0.02  # non-trivial
    scene = fresh.hypertexture_addon.bridge.scene_dict(bpy.context)
    ref, _ = fresh.core.scene.render(scene)
    np.testing.assert_allclose(px, premultiplied(ref), atol=1e-6)
    saved = png_as_saved(tmp_path / "suzanne.png")
    monkeypatch.setenv("OCIO", blender_config())
    mine = fresh.core.output.view.to_display(ref, view)
    on = ref[..., 3] > 0.01  # colour is only defined where there is alpha
    assert np.abs(saved[on] - mine[on]).max() <= 1.01 / 255


def test_render_image_on_the_chess_pawn(fresh, tmp_path):
    if not PAWN.exists():
        pytest.skip(f"{PAWN} not found")
    bpy.ops.object.select_all(action="DESELECT")
    bpy.ops.wm.obj_import(filepath=str(PAWN))
    pawn = bpy.context.selected_objects[0]
    pawn.hypertexture.enabled = True
    ht = bpy.context.scene.hypertexture
    ht.width = ht.height = 40
    pawn.hypertexture.resolution = 40
    ht.camera = "AUTO"
    assert pawn.type == "MESH"
    assert bpy.ops.hypertexture.render_image() == {"FINISHED"}
    px = image_array(bpy.data.images["Hypertexture"])
    assert px[..., 3].max() > 0.5 and px[..., :3].max() > 0.3


@pytest.mark.parametrize("preset", ["fire", "fur"])
def test_the_add_on_at_default_settings_renders_the_file_as_the_command_line_does(fresh, preset, tmp_path):
    """Same defaults on both sides: Blender's OBJ import and core's reader agree on which way is
    up, and untouched settings send nothing core would not assume. One picture: the command
    line's PNG and the add-on's under Standard (what the command line writes) agree to a mean
    |RGB| of 0.03 (as saved, premultiplied)."""
    if not PAWN.exists():
        pytest.skip(f"{PAWN} not found")
    bpy.ops.object.select_all(action="DESELECT")
    bpy.ops.wm.obj_import(filepath=str(PAWN))
    pawn = bpy.context.selected_objects[0]
    pawn.hypertexture.enabled = True
    pawn.hypertexture.preset = preset
    sc = bpy.context.scene
    sc.view_settings.view_transform = "Standard"
    ht = sc.hypertexture
    ht.width = ht.height = 64
    ht.camera = "AUTO"
    scene = fresh.hypertexture_addon.bridge.scene_dict(bpy.context)
    (obj,) = scene["objects"]
    assert obj["texture"] == {"preset": preset} and "unit" not in obj and "r_outer" not in obj
    assert not {"step_voxels", "stride_voxels", "adaptive"} & set(scene["march"])
    assert bpy.ops.hypertexture.render_image() == {"FINISHED"}
    mine = image_array(bpy.data.images["Hypertexture"])
    cli, _ = fresh.core.scene.render({"source": {"type": "mesh", "path": str(PAWN)}, "texture": {"preset": preset},
                                      "image": {"width": 64, "height": 64, "background": None}})
    cli = premultiplied(cli)
    a, b = mine[..., 3] > 0.5, cli[..., 3] > 0.5
    assert (a & b).sum() / (a | b).sum() > 0.95  # the same object, the same way up, framed alike
    assert np.abs(mine - cli).mean() < 0.02
    ht.output_path = str(tmp_path / "addon.png")
    ht.transparent = False  # the command line's default: its dark background
    assert bpy.ops.hypertexture.render_image() == {"FINISHED"}
    r = subprocess.run([sys.executable, "-m", "core", "render", "--mesh", str(PAWN), "--preset", preset,
                        "--size", "64", "64", "--out", str(tmp_path / "cli.png")],
                       cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    addon_png, cli_png = (png_as_saved(tmp_path / f) for f in ("addon.png", "cli.png"))
    assert np.abs(addon_png - cli_png).mean() <= 0.03


def test_exr_output_keeps_scene_linear_premultiplied_values(suzanne, fresh, tmp_path):
    ht = bpy.context.scene.hypertexture
    ht.output_path = str(tmp_path / "s.exr")
    assert bpy.ops.hypertexture.render_image() == {"FINISHED"}
    back = bpy.data.images.load(str(tmp_path / "s.exr"))
    assert back.colorspace_settings.name == "Linear Rec.709"
    np.testing.assert_allclose(image_array(back), image_array(bpy.data.images["Hypertexture"]), atol=1e-6)
    ref, _ = fresh.core.scene.render(fresh.hypertexture_addon.bridge.scene_dict(bpy.context))
    np.testing.assert_allclose(image_array(back), premultiplied(ref), atol=1e-6)  # the light itself, not display values
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".")]  # no temporary left


def test_fields_are_cached_until_the_mesh_or_its_matrix_changes(suzanne, fresh):
    cache = fresh.hypertexture_addon.bridge.CACHE
    bpy.ops.hypertexture.render_image()
    misses = cache.misses
    suzanne.hypertexture.ops.warp.frequency = 6.0  # texture only: no new field
    bpy.ops.hypertexture.render_image()
    assert cache.misses == misses
    suzanne.location.x += 0.5
    bpy.context.view_layer.update()
    bpy.ops.hypertexture.render_image()
    assert cache.misses > misses


def test_bake_volume_writes_a_vdb_that_blender_loads_and_cycles_renders(suzanne, fresh, tmp_path):
    need_openvdb(fresh)
    ht = bpy.context.scene.hypertexture
    suzanne.hypertexture.resolution = 32
    ht.vdb_path = str(tmp_path / "suzanne.vdb")
    assert not suzanne.hide_render
    assert bpy.ops.hypertexture.bake_volume() == {"FINISHED"}
    # The Volume object takes the source's place in renders (a surface inside it would poke
    # through); the viewport still shows it.
    assert suzanne.hide_render and not suzanne.hide_get()
    ob = bpy.data.objects["Suzanne Hypertexture"]
    vol = ob.data
    assert vol.grids.load()
    grids = {g.name: (g.data_type, g.channels) for g in vol.grids}
    assert grids == {"density": ("FLOAT", 1), "color": ("VECTOR_FLOAT", 3), "emission": ("VECTOR_FLOAT", 3),
                     "temperature": ("FLOAT", 1), "velocity": ("VECTOR_FLOAT", 3)}  # the default preset is fire, rising
    scene = fresh.hypertexture_addon.bridge.scene_dict(bpy.context)
    bg, baked, info = fresh.core.scene.bake(scene)
    assert 0 < info["active"] < info["voxels"]  # sparse
    vdb = fresh.hypertexture_addon.output.openvdb()
    for name in grids:
        back = vdb.read(str(tmp_path / "suzanne_Suzanne.vdb"), name)
        assert back.activeVoxelCount() == np.count_nonzero(baked[name].reshape(baked[name].shape[:3] + (-1,)).any(axis=3))
        arr = np.zeros(baked[name].shape[2::-1] + baked[name].shape[3:], np.float32)
        back.copyToArray(arr)
        axes = (2, 1, 0, 3) if arr.ndim == 4 else (2, 1, 0)
        np.testing.assert_allclose(arr, baked[name].transpose(axes), rtol=1e-6)
        np.testing.assert_allclose(back.transform.indexToWorld((1, 2, 3)), np.asarray(bg.origin) + bg.voxel * np.array([1, 2, 3]))
    assert ob.data.materials[0].name.startswith("Hypertexture Volume")
    # A tiny Cycles render of the baked volume is not empty.
    sc = bpy.context.scene
    for o in list(sc.objects):
        if o.type == "MESH":
            o.hide_render = True
    sc.render.engine = "CYCLES"
    sc.cycles.device = "CPU"
    sc.cycles.samples = 4
    sc.cycles.use_denoising = False
    sc.render.resolution_x = sc.render.resolution_y = 32
    sc.render.resolution_percentage = 100
    sc.render.filepath = str(tmp_path / "cycles.png")
    sc.render.image_settings.file_format = "PNG"
    bpy.ops.render.render(write_still=True)
    img = bpy.data.images.load(str(tmp_path / "cycles.png"))
    px = image_array(img)
    assert np.abs(px[..., :3] - px[0, 0, :3]).max() > 0.05  # something besides the background


def test_render_animation_writes_numbered_frames_that_differ(suzanne, fresh, tmp_path):
    sc = bpy.context.scene
    ht = sc.hypertexture
    sc.frame_start, sc.frame_end = 1, 2
    sc.render.filepath = str(tmp_path / "frame_####")
    sc.render.image_settings.file_format = "PNG"
    sc.view_settings.view_transform = "Standard"  # what core's PNG holds
    warp = suzanne.hypertexture.ops.warp
    warp.frequency = 2.0
    warp.keyframe_insert("frequency", frame=1)
    warp.frequency = 8.0
    warp.keyframe_insert("frequency", frame=2)
    sc.frame_set(1)
    assert bpy.ops.hypertexture.render_animation() == {"FINISHED"}
    files = sorted(p.name for p in tmp_path.iterdir())
    assert files == ["frame_0001.png", "frame_0002.png"]
    a, b = (png_as_saved(tmp_path / f) for f in files)
    assert np.abs(a - b).max() > 20 / 255
    assert sc.frame_current == 1  # the scene is left as it was
    # Frame 2 alone, from the properties at frame 2, equals the sequence's frame 2.
    sc.frame_set(2)
    ref, _ = fresh.core.scene.render(fresh.hypertexture_addon.bridge.scene_dict(bpy.context))
    on = ref[..., 3] > 0.01
    assert np.abs(b[on] - fresh.core.output.view.to_display(ref)[on]).max() <= 1.01 / 255


def test_render_animation_as_a_vdb_sequence(suzanne, fresh, tmp_path):
    need_openvdb(fresh)
    sc = bpy.context.scene
    ht = sc.hypertexture
    suzanne.hypertexture.resolution = 24
    sc.frame_start, sc.frame_end = 3, 4
    ht.animation_output = "VOLUMES"
    ht.vdb_path = str(tmp_path / "seq.vdb")
    assert bpy.ops.hypertexture.render_animation() == {"FINISHED"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["seq_Suzanne_0003.vdb", "seq_Suzanne_0004.vdb"]
    vol = bpy.data.objects["Suzanne Hypertexture"].data
    assert vol.is_sequence and vol.frame_start == 3 and vol.frame_duration == 2
    # Fire flows: each frame carries a velocity grid (world units a second) for motion blur.
    assert "velocity" in {g.name for g in vol.grids}
    assert vol.velocity_grid == "velocity" and vol.velocity_unit == "SECOND"
    vdb = fresh.hypertexture_addon.output.openvdb()
    a, b = (vdb.read(str(tmp_path / f"seq_Suzanne_000{f}.vdb"), "density") for f in (3, 4))
    arr = [np.zeros(g.evalActiveVoxelBoundingBox()[1], np.float32) for g in (a, b)]
    for g, x in zip((a, b), arr):
        g.copyToArray(x)
    assert arr[0].shape != arr[1].shape or not np.array_equal(*arr)  # the fire moved between frames


def test_fire_moves_with_no_keyframes_and_time_follows_the_scene_frame_rate(suzanne, fresh, tmp_path):
    sc = bpy.context.scene
    sc.frame_start, sc.frame_end = 1, 2
    sc.render.filepath = str(tmp_path / "f_####")
    sc.render.image_settings.file_format = "PNG"
    assert bpy.ops.hypertexture.render_animation() == {"FINISHED"}
    a, b = (png_as_saved(tmp_path / f"f_000{i}.png") for i in (1, 2))
    assert np.abs(a - b).max() > 10 / 255  # flames rise and flicker: no frame is frozen
    bridge, core = fresh.hypertexture_addon.bridge, fresh.core
    sc.render.fps, sc.render.fps_base = 30, 1.001  # NTSC: 29.97 frames a second
    sc.frame_set(4)
    scene = bridge.scene_dict(bpy.context)
    assert scene["fps"] == pytest.approx(30 / 1.001) and scene["frame"] == 4.0
    assert core.scene.validate(scene)["time"] == pytest.approx(3 * 1.001 / 30)
    sc.render.fps, sc.render.fps_base = 60, 1.0
    sc.frame_set(7)  # the same second at twice the rate ...
    twice = bridge.scene_dict(bpy.context)
    sc.render.fps = 30
    sc.frame_set(4)
    once = bridge.scene_dict(bpy.context)
    assert np.array_equal(core.scene.render(twice)[0], core.scene.render(once)[0])  # ... the same picture


def test_scene_dict_is_the_mapping_written_out(fresh):
    """Settings -> core's scene dict, against the dict expected, written out here."""
    import math
    bpy.ops.object.select_all(action="DESELECT")
    bpy.ops.mesh.primitive_cube_add(size=2.0, location=(1.0, 2.0, 3.0))
    cube = bpy.context.active_object
    bpy.ops.object.empty_add(type="SPHERE", location=(0.0, 0.0, 1.0))
    empty = bpy.context.active_object
    empty.empty_display_size = 0.5
    bpy.ops.object.select_all(action="DESELECT")
    cube.select_set(True)
    cam = bpy.context.scene.camera
    cam.location, cam.rotation_euler = (0.0, -10.0, 0.0), (math.pi / 2, 0.0, 0.0)  # looks along +y
    cam.data.lens, cam.data.sensor_width, cam.data.sensor_fit = 50.0, 36.0, "AUTO"
    bpy.context.view_layer.update()
    look = cube.hypertexture
    look.enabled = True
    look.preset = "noise"
    look.ops.warp.frequency = 6.0        # differs from the preset's 8: sent
    look.ops.warp.amplitude = 0.05       # the preset's own: not sent
    look.seed = 3
    look.resolution = 40
    look.auto_radii = False
    look.r_inner, look.r_outer = -0.1, 0.2
    look.clip_object, look.clip_shape, look.clip_invert = empty, "sphere", True
    look.other_preset, look.blend = "melt", 0.25
    look.texture_unit = "WORLD"
    look.bake_voxel_size = 0.125
    ht = bpy.context.scene.hypertexture
    ht.width, ht.height = 60, 30
    ht.step, ht.stride, ht.skip, ht.jitter, ht.transparent = 0.5, 2.0, False, False, False
    ht.adaptive_tolerance, ht.adaptive_levels = 0.03, 3
    ht.bake_lighting = "SCENE"
    got = fresh.hypertexture_addon.bridge.scene_dict(bpy.context)
    (obj,) = got.pop("objects")
    src = obj.pop("source")
    assert src["type"] == "mesh" and len(src["faces"]) == 12
    corners = np.array([[x, y, z] for x in (0, 2) for y in (1, 3) for z in (2, 4)], dtype=float)
    np.testing.assert_allclose(np.unique(np.round(src["vertices"], 9), axis=0), corners, atol=1e-6)
    cam_d = got.pop("camera")
    half_w = math.atan(18 / 50)
    assert cam_d["type"] == "perspective"
    assert cam_d["fov"] == pytest.approx(math.degrees(2 * math.atan(math.tan(half_w) / 2)))
    np.testing.assert_allclose(cam_d["position"], [0, -10, 0], atol=1e-6)
    np.testing.assert_allclose(np.subtract(cam_d["target"], cam_d["position"]), [0, 1, 0], atol=1e-6)
    np.testing.assert_allclose(cam_d["up"], [0, 0, 1], atol=1e-6)
    (layer,) = obj.pop("layers")
    assert layer["texture"] == {"preset": "melt"} and layer["blend"] == pytest.approx(0.25)
    clip = layer["clip"]
    # Invert on: the main texture outside the sphere, so the layer (melt) takes the inside.
    assert clip["type"] == "sphere" and clip["invert"] is False
    np.testing.assert_allclose(clip["center"], [0, 0, 1])
    assert clip["radius"] == pytest.approx(0.5)
    assert obj == {"name": cube.name, "texture": {"preset": "noise", "warp": {"frequency": 6.0}}, "seed": 3,
                   "field": {"resolution": 40}, "r_inner": pytest.approx(-0.1), "r_outer": pytest.approx(0.2),
                   "unit": 1.0, "bake": {"voxel_size": 0.125}}
    assert got == {"fps": 24.0, "frame": 1.0, "image": {"width": 60, "height": 30, "background": [0.0015, 0.0015, 0.0023]},
                   "march": {"skip": False, "jitter": False, "step_voxels": 0.5, "stride_voxels": 2.0,
                             "adaptive": {"tolerance": pytest.approx(0.03), "levels": 3}},
                   "bake": {"lighting": "scene"}}


@pytest.mark.parametrize("shape", ["plane", "sphere", "box", "mesh"])
@pytest.mark.parametrize("invert", [False, True])
def test_clip_objects_texture_the_side_they_should(suzanne, fresh, shape, invert):
    """Geometry, not just the type: the main texture applies inside the clip object (above
    its XY plane for PLANE), the other side's layer outside; Invert swaps them."""
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=(0.6, 0.0, 0.0))
    clip_obj = bpy.context.active_object
    clip_obj.rotation_euler = (0.0, 0.0, 0.3)
    ht = suzanne.hypertexture
    ht.clip_object, ht.clip_shape, ht.clip_invert = clip_obj, shape, invert
    ht.other_preset, ht.blend = "melt", 0.0
    bpy.context.view_layer.update()
    (obj,) = fresh.hypertexture_addon.bridge.scene_dict(bpy.context)["objects"]
    suzanne.data.calc_loop_triangles()
    assert len(obj["source"]["faces"]) == len(suzanne.data.loop_triangles)  # the clip object is not a source
    (layer,) = obj["layers"]
    assert layer["clip"]["type"] == shape
    core = fresh.core
    grid = core.field.grid.Grid(np.zeros((24, 24, 24), np.float32), (0.1, 0.1, 0.1), (-1.2, -1.2, -0.6))
    weight = core.description.control.clip_weight(layer, grid, grid.bounds(), core.field.cache.FieldCache(), "clip")
    if shape == "plane":
        main_side, other_side = [0.6, 0.0, 0.3], [0.6, 0.0, -0.3]
    else:  # inside the cube (and its sphere, its box), and well outside all of them
        main_side, other_side = [0.6, 0.1, 0.05], [-0.6, 0.3, 0.0]
    w = weight(np.array([main_side, other_side]))  # the layer's weight: 1 where "other" applies
    assert w.tolist() == ([1.0, 0.0] if invert else [0.0, 1.0])


def test_blender_camera_maps_onto_core(fresh):
    cam = bpy.context.scene.camera
    b = fresh.hypertexture_addon.bridge
    d = b.camera_dict(cam, 400, 200)
    # Blender's default camera: 50 mm lens on a 36 mm sensor fitted to the width.
    import math
    assert d["fov"] == pytest.approx(math.degrees(2 * math.atan(18 / 50 / 2)))
    fwd = np.subtract(d["target"], d["position"])
    assert np.dot(fwd, -np.array(d["position"])) > 0.9 * np.linalg.norm(d["position"])  # looks at the origin
    cam.data.type = "ORTHO"
    cam.data.ortho_scale = 6.0
    assert b.camera_dict(cam, 400, 200)["size"] == pytest.approx(3.0)


# ---- errors ---------------------------------------------------------------------------------

def _error(op):
    with pytest.raises(RuntimeError) as e:
        op()
    return str(e.value)


def test_no_object_with_hypertexture_says_what_to_do(fresh):
    bpy.ops.object.select_all(action="DESELECT")
    bpy.data.objects["Cube"].select_set(True)  # selected, but not enabled: the selection decides nothing
    assert "No object has Hypertexture: pick an object and tick Hypertexture" in _error(
        bpy.ops.hypertexture.render_image)


def test_a_non_mesh_object_is_named(fresh):
    bpy.context.scene.camera.hypertexture.enabled = True
    assert "'Camera' is a camera, not a mesh" in _error(bpy.ops.hypertexture.render_image)


def test_an_empty_is_named_with_its_article_and_an_object_cannot_clip_itself(fresh):
    bpy.ops.object.empty_add()
    bpy.context.active_object.hypertexture.enabled = True
    assert "'Empty' is an empty, not a mesh" in _error(bpy.ops.hypertexture.render_image)
    bpy.context.active_object.hypertexture.enabled = False
    bpy.ops.mesh.primitive_plane_add()
    plane = bpy.context.active_object
    plane.hypertexture.enabled = True
    plane.hypertexture.clip_object = plane
    assert "'Plane' is its own clip object" in _error(bpy.ops.hypertexture.render_image)


def test_curves_and_text_with_faces_render_as_blender_evaluates_them(fresh, tmp_path):
    bpy.ops.object.select_all(action="DESELECT")
    bpy.ops.curve.primitive_bezier_circle_add(radius=1.0)
    curve = bpy.context.active_object
    curve.hypertexture.enabled = True
    assert "has no faces" in _error(bpy.ops.hypertexture.render_image) and "bevel" in _error(
        bpy.ops.hypertexture.render_image)
    curve.data.bevel_depth = 0.2
    ht = bpy.context.scene.hypertexture
    ht.width = ht.height = 24
    curve.hypertexture.resolution = 24
    assert bpy.ops.hypertexture.render_image() == {"FINISHED"}
    curve.hypertexture.enabled = False
    bpy.ops.object.text_add()
    bpy.context.active_object.data.extrude = 0.1
    bpy.context.active_object.hypertexture.enabled = True
    (obj,) = fresh.hypertexture_addon.bridge.scene_dict(bpy.context)["objects"]
    assert len(obj["source"]["faces"]) > 100


def test_outputs_get_the_mode_new_files_get_and_unwritable_folders_are_refused_first(suzanne, fresh, tmp_path):
    need_openvdb(fresh)
    ht = bpy.context.scene.hypertexture
    ht.vdb_path = str(tmp_path / "v.vdb")
    suzanne.hypertexture.resolution = 16
    assert bpy.ops.hypertexture.bake_volume() == {"FINISHED"}
    assert (tmp_path / "v_Suzanne.vdb").stat().st_mode & 0o777 == fresh.core.field.io.new_file_mode()
    ht.output_path = "/proc/x.png"
    assert "cannot write in /proc" in _error(bpy.ops.hypertexture.render_image)


def test_a_tiny_object_bakes_or_says_why_before_the_bake(suzanne, fresh, tmp_path):
    need_openvdb(fresh)
    suzanne.scale = (1e-4, 1e-4, 1e-4)
    bpy.context.view_layer.update()
    ht = bpy.context.scene.hypertexture
    ht.vdb_path, suzanne.hypertexture.resolution = str(tmp_path / "tiny.vdb"), 16
    assert "smaller than OpenVDB stores" in _error(bpy.ops.hypertexture.bake_volume)
    assert list(tmp_path.iterdir()) == []
    suzanne.hypertexture.bake_voxel_size = 2e-5
    assert bpy.ops.hypertexture.bake_volume() == {"FINISHED"}


def test_an_image_too_large_is_refused_not_clamped(suzanne):
    ht = bpy.context.scene.hypertexture
    ht.width = ht.height = 20000
    assert ht.width == 20000
    assert "image.width must be a whole number from 1 to 16384, got 20000" in _error(bpy.ops.hypertexture.render_image)


def test_an_empty_mesh_is_refused(fresh):
    bpy.ops.object.select_all(action="DESELECT")
    me = bpy.data.meshes.new("empty")
    ob = bpy.data.objects.new("Empty Mesh", me)
    bpy.context.scene.collection.objects.link(ob)
    ob.hypertexture.enabled = True
    assert "'Empty Mesh' has no faces" in _error(bpy.ops.hypertexture.render_image)


def test_too_fine_a_grid_says_how_much_memory(suzanne):
    ht = suzanne.hypertexture
    ht.use_voxel_size = True
    ht.voxel_size = 0.001
    msg = _error(bpy.ops.hypertexture.render_image)
    assert "GiB" in msg and "voxel_size" in msg


def test_radii_out_of_order(suzanne):
    ht = suzanne.hypertexture
    ht.auto_radii = False
    ht.r_inner, ht.r_outer = 0.3, 0.1
    assert "r_inner must be smaller than r_outer, got r_inner=0.3" in _error(bpy.ops.hypertexture.render_image)


def test_unwritable_output_path_writes_nothing(suzanne, tmp_path):
    ht = bpy.context.scene.hypertexture
    (tmp_path / "a_file").write_text("")
    ht.output_path = str(tmp_path / "a_file" / "x.png")  # a folder that cannot be made
    assert "cannot create folder" in _error(bpy.ops.hypertexture.render_image)
    assert "Hypertexture" not in bpy.data.images


def test_missing_output_folders_are_made_as_blender_does_and_taken_back_on_cancel(suzanne, fresh, tmp_path,
                                                                                  monkeypatch):
    sc = bpy.context.scene
    sc.frame_start, sc.frame_end = 1, 1
    sc.render.image_settings.file_format = "PNG"
    sc.render.filepath = str(tmp_path / "shots" / "take1" / "f_####")
    assert bpy.ops.hypertexture.render_animation() == {"FINISHED"}
    assert (tmp_path / "shots" / "take1" / "f_0001.png").exists()
    sc.render.filepath = str(tmp_path / "other" / "take2" / "f_####")
    ops = fresh.hypertexture_addon.ops
    original = ops._Job.progress

    def press_esc(self, fraction, label=None):
        self.cancel = True
        return original(self, fraction, label)
    monkeypatch.setattr(ops._Job, "progress", press_esc)
    assert bpy.ops.hypertexture.render_animation() == {"CANCELLED"}
    assert not (tmp_path / "other").exists()  # the folders it made are gone again


def test_default_vdb_path_of_an_unsaved_file_is_in_the_temporary_folder(suzanne, fresh, tmp_path, monkeypatch):
    """Not the working directory, and not Blender's session folder (gone when it quits)."""
    need_openvdb(fresh)
    assert bpy.data.filepath == ""
    monkeypatch.chdir(tmp_path)
    ht = bpy.context.scene.hypertexture
    suzanne.hypertexture.resolution = 24
    assert ht.vdb_path == "//hypertexture.vdb"
    assert bpy.ops.hypertexture.bake_volume() == {"FINISHED"}
    expect = os.path.join(fresh.hypertexture_addon.output.unsaved_folder(), "hypertexture_Suzanne.vdb")
    assert not os.path.normpath(expect).startswith(os.path.normpath(bpy.app.tempdir))  # deleted at quit
    assert os.path.exists(expect) and not os.path.exists(tmp_path / "hypertexture_Suzanne.vdb")
    assert os.path.normpath(bpy.data.objects["Suzanne Hypertexture"].data.filepath) == os.path.normpath(expect)
    os.remove(expect)
    os.rmdir(os.path.dirname(expect))
    # Another scene's default bake (or another session's, whose folder has its own token) goes elsewhere.
    bpy.context.scene.name = "Other Shot"
    assert fresh.hypertexture_addon.output.unsaved_folder() != os.path.dirname(expect)


def test_esc_during_the_field_build_stops_it(suzanne, fresh, monkeypatch):
    ops = fresh.hypertexture_addon.ops
    original = ops._Job.progress
    seen = []

    def esc_in_build(self, fraction, label=None):
        seen.append(fraction)
        if 0 < fraction < fresh.core.render.frame.FIELD_SHARE:
            self.cancel = True
        return original(self, fraction, label)
    monkeypatch.setattr(ops._Job, "progress", esc_in_build)
    assert bpy.ops.hypertexture.render_image() == {"CANCELLED"}
    assert max(seen) < fresh.core.render.frame.FIELD_SHARE  # it stopped within the build
    assert not any(k[0] == "field" for k in fresh.hypertexture_addon.bridge.CACHE._items)


def test_a_million_face_object_reports_progress_stops_on_esc_and_renders(fresh, monkeypatch):
    """A sculpt-sized object (an icosphere of 1.3M faces): while its field builds, progress
    comes at least every few seconds, and Esc pressed 0.3 s in stops the render within a few
    seconds (bounds far above the 0.9 s and 0.5 s core measures, for a shared machine; the
    whole render now takes under two seconds, so Esc comes early enough to land in the
    field's build); then, without Esc, it renders."""
    bpy.ops.object.select_all(action="DESELECT")
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=9, radius=1.0)
    ob = bpy.context.active_object
    assert len(ob.data.polygons) > 1_000_000
    ob.hypertexture.enabled = True
    ht = bpy.context.scene.hypertexture
    ht.width = ht.height = 32
    ops = fresh.hypertexture_addon.ops
    original = ops._Job.progress
    calls, pressed = [], []

    def esc_early(self, fraction, label=None):
        calls.append(time.perf_counter())
        if len(calls) == 1:  # Esc, from another thread as the modal handler's is, while the work runs
            press = threading.Timer(0.3, lambda: (pressed.append(time.perf_counter()), setattr(self, "cancel", True)))
            press.daemon = True
            press.start()
        return original(self, fraction, label)
    monkeypatch.setattr(ops._Job, "progress", esc_early)
    assert bpy.ops.hypertexture.render_image() == {"CANCELLED"}
    stopped = time.perf_counter()
    assert pressed and stopped - pressed[0] < 3.0
    assert np.diff(calls).max() < 3.0
    assert "Hypertexture" not in bpy.data.images
    monkeypatch.setattr(ops._Job, "progress", original)
    assert bpy.ops.hypertexture.render_image() == {"FINISHED"}
    img = image_array(bpy.data.images["Hypertexture"])
    assert img[..., 3].max() > 0.5  # the sphere is there


def test_cancel_leaves_scene_and_files_as_they_were(suzanne, fresh, tmp_path, monkeypatch):
    ops = fresh.hypertexture_addon.ops
    ht = bpy.context.scene.hypertexture
    ht.output_path = str(tmp_path / "x.png")
    original = ops._Job.progress

    def press_esc(self, fraction, label=None):
        self.cancel = True  # what Esc does in the modal handler
        return original(self, fraction, label)
    monkeypatch.setattr(ops._Job, "progress", press_esc)
    assert bpy.ops.hypertexture.render_image() == {"CANCELLED"}
    assert "Hypertexture" not in bpy.data.images and list(tmp_path.iterdir()) == []


def test_undo_removes_the_created_image(suzanne):
    # Background mode records no operator steps of its own, so mark the state before.
    bpy.ops.ed.undo_push(message="scene set up")
    bpy.ops.ed.undo_push(message="before")
    assert bpy.ops.hypertexture.render_image() == {"FINISHED"}
    assert "Hypertexture" in bpy.data.images
    bpy.ops.ed.undo()
    assert "Hypertexture" not in bpy.data.images


# ---- panel ----------------------------------------------------------------------------------

class Recorder:
    """A stand-in layout: records every property the panel shows."""

    def __init__(self, shown):
        self.shown = shown

    def prop(self, data, name, **kw):
        self.shown.append((data, name))

    def operator(self, idname, **kw):
        self.shown.append(("op", idname))
        return type("Props", (), {})()

    def __getattr__(self, name):  # box, row, column, label, menu, separator ...
        return lambda *a, **kw: self


def test_panel_draws_every_preset_and_every_property_exists(fresh):
    panel = fresh.hypertexture_addon.panel
    cube = bpy.data.objects["Cube"]
    ht = cube.hypertexture
    ht.enabled = True
    bpy.ops.mesh.primitive_plane_add()
    for clip in (None, bpy.context.active_object):
        ht.clip_object = clip
        for source in ("OBJECT", "VOLUME"):
            ht.source = source
            ht.volume_path = "/data/head.raw"
            for name in fresh.core.texture.presets.names():
                ht.preset = name
                shown = []
                panel.draw_settings(Recorder(shown), bpy.context.scene, cube)
                props = [(d, n) for d, n in shown if d != "op"]
                ops = [n for d, n in shown if d == "op"]
                for d, n in props:
                    assert n in d.bl_rna.properties, n
                for key in fresh.core.texture.presets.parameters(name):
                    op, dot, param = key.partition(".")
                    assert ((getattr(ht.ops, op), param) if dot else (ht, key)) in props, key
                for op in ops:
                    mod, fn = op.split(".")
                    assert hasattr(getattr(bpy.ops, mod), fn), op
                assert (bpy.context.scene.hypertexture, "width") in props
    # An object without Hypertexture shows its switch and the scene's settings, not a look.
    shown = []
    panel.draw_settings(Recorder(shown), bpy.context.scene, bpy.context.active_object)
    assert (bpy.context.active_object.hypertexture, "enabled") in shown
    assert not any(n == "preset" for _, n in shown)
    # And the registered panel's own draw(), with a real context.
    from types import SimpleNamespace
    cls = bpy.types.HYPERTEXTURE_PT_main
    assert cls.bl_category == "Hypertexture" and cls.bl_space_type == "VIEW_3D" and cls.bl_region_type == "UI"
    shown = []
    cls.draw(SimpleNamespace(layout=Recorder(shown)), bpy.context)
    assert ("op", "hypertexture.render_image") in shown and len(shown) > 10


def test_choosing_a_preset_loads_its_parameters_and_user_presets_round_trip(fresh, tmp_path):
    ht = bpy.context.active_object.hypertexture  # the factory cube
    ht.preset = "fur"
    assert ht.ops.fur.curl == fresh.core.texture.presets.parameters("fur")["fur.curl"]
    ht.ops.fur.curl = 3.5
    assert bpy.ops.hypertexture.preset_add(name="Loose Curls") == {"FINISHED"}
    found = [p for d in bpy.utils.preset_paths("hypertexture") for p in Path(d).glob("*.py")]
    assert [p.name for p in found] == ["Loose_Curls.py"]
    ht.preset = "fire"
    assert ht.ops.warp.frequency == fresh.core.texture.presets.parameters("fire")["warp.frequency"]
    bpy.ops.script.execute_preset(filepath=str(found[0]), menu_idname="HYPERTEXTURE_MT_presets")
    assert ht.preset == "fur" and ht.ops.fur.curl == pytest.approx(3.5)


@pytest.fixture()
def throwaway(fresh):
    """The throwaway operation, preset and clip shape of tests/plugins.py registered in the
    installed copy of core, the add-on registered again (its properties, panel rows and user
    presets are generated at registration); afterwards all removed and registered again."""
    import plugins
    plugins.register(fresh.core)
    fresh.unregister()
    fresh.register()
    yield fresh
    plugins.unregister(fresh.core)
    fresh.unregister()
    fresh.register()


def test_a_plugin_registered_in_core_appears_in_the_add_on(throwaway, tmp_path):
    """One declaration, no add-on file touched: the operation's parameter is a property with
    its declared label and ranges, a panel row for the preset that uses it, sent to core as
    an override and saved with user presets; the clip shape is in the menu, its own parameter
    a property and a panel row, its adapter places it at the clip object."""
    bpy.ops.mesh.primitive_monkey_add(size=2.0)
    monkey = bpy.context.active_object
    ht = monkey.hypertexture
    ht.enabled = True
    rna = ht.ops.ripple.bl_rna.properties["depth"]
    assert (rna.name, rna.hard_min, rna.hard_max, rna.soft_max) == ("Ripple Depth", 0.0, 1.0, pytest.approx(0.8))
    assert ht.ops.ripple.depth == pytest.approx(0.4)  # the value of the preset that sets it
    assert "rippled" in [i.identifier for i in ht.bl_rna.properties["preset"].enum_items]
    ht.preset = "rippled"
    ht.ops.ripple.depth = 0.75
    bpy.ops.object.empty_add(location=(0.0, 0.0, 0.25))
    empty = bpy.context.active_object
    ht.clip_shape, ht.clip_object = "slab", empty
    ht.clips.slab.width = 0.375
    shown = []
    throwaway.hypertexture_addon.panel.draw_settings(Recorder(shown), bpy.context.scene, monkey)
    assert (ht.ops.ripple, "depth") in shown and (ht.clips.slab, "width") in shown
    bpy.context.view_layer.objects.active = monkey
    bpy.context.view_layer.update()
    (obj,) = throwaway.hypertexture_addon.bridge.scene_dict(bpy.context)["objects"]
    assert obj["texture"] == {"preset": "rippled", "ripple": {"depth": 0.75}}
    clip = obj["layers"][0]["clip"]
    assert clip["type"] == "slab" and clip["height"] == pytest.approx(0.25) and clip["width"] == 0.375
    bpy.context.scene.hypertexture.width = bpy.context.scene.hypertexture.height = 24
    ht.resolution = 24
    assert bpy.ops.hypertexture.render_image() == {"FINISHED"}
    assert bpy.ops.hypertexture.preset_add(name="Ripples") == {"FINISHED"}
    (saved,) = [p for d in bpy.utils.preset_paths("hypertexture") for p in Path(d).glob("Ripples.py")]
    text = saved.read_text()
    assert "ht.ops.ripple.depth = 0.75\n" in text and "ht.clips.slab.width = 0.375\n" in text, text
    ht.preset, ht.clip_shape = "fire", "plane"
    bpy.ops.script.execute_preset(filepath=str(saved), menu_idname="HYPERTEXTURE_MT_presets")
    assert (ht.preset, ht.clip_shape) == ("rippled", "slab")
    assert ht.ops.ripple.depth == 0.75 and ht.clips.slab.width == 0.375


def _saved_on_the_scene(ht):
    """What a file saved by the scene-level versions holds: ID properties on the scene's group."""
    items = bpy.data.objects["Cube"].hypertexture.bl_rna.properties["preset"].enum_items
    ht["preset"] = [i.identifier for i in items].index("noise")
    ht["ops"] = {"warp": {"frequency": 5.5}}
    ht["curl"] = 2.0  # from before the operations' groups
    ht["resolution"] = 33


def test_settings_saved_on_the_scene_open_on_the_objects_selected_when_saved(fresh, tmp_path):
    """Files from when the settings lived on the scene and the selection was the source: on
    load the look moves onto the objects that were selected (the factory cube here), which
    are then enabled, and renders as before."""
    ht = bpy.context.scene.hypertexture
    _saved_on_the_scene(ht)
    path = str(tmp_path / "old.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    cube = bpy.data.objects["Cube"]
    look = cube.hypertexture
    assert look.enabled and look.preset == "noise" and look.resolution == 33
    assert look.ops.warp.frequency == pytest.approx(5.5) and look.ops.fur.curl == pytest.approx(2.0)
    assert not any(k in bpy.context.scene.hypertexture.keys() for k in ("preset", "ops", "curl", "resolution"))
    assert [o.name for o in fresh.hypertexture_addon.bridge.hypertextured(bpy.context.scene)] == ["Cube"]


def test_saved_settings_without_a_saved_selection_wait_and_the_panel_says_what_to_do(fresh):
    ht = bpy.context.scene.hypertexture
    bpy.ops.object.select_all(action="DESELECT")
    _saved_on_the_scene(ht)
    fresh.hypertexture_addon.props.migrate()
    assert "preset" in ht.keys() and not bpy.data.objects["Cube"].hypertexture.enabled
    shown = []
    fresh.hypertexture_addon.panel.draw_settings(Recorder(shown), bpy.context.scene, None)
    assert ("op", "hypertexture.apply_saved") in shown
    assert "Select the objects" in _error(bpy.ops.hypertexture.apply_saved)
    bpy.data.objects["Cube"].select_set(True)
    assert bpy.ops.hypertexture.apply_saved() == {"FINISHED"}
    look = bpy.data.objects["Cube"].hypertexture
    assert look.enabled and look.preset == "noise" and look.ops.warp.frequency == pytest.approx(5.5)
    assert "preset" not in ht.keys()


def test_two_objects_each_with_its_own_look_render_together_and_bake_apart(fresh, tmp_path):
    """The issue's case: fire on Suzanne, fur on a cube, one image; each object bakes to a
    Volume object named after it, and baking one again leaves the other's alone."""
    need_openvdb(fresh)
    cube = bpy.data.objects["Cube"]
    cube.location = (3.0, 0.0, 0.0)
    bpy.ops.mesh.primitive_monkey_add(size=2.0, location=(-1.5, 0.0, 0.0))
    monkey = bpy.context.active_object
    for obj, preset in ((monkey, "fire"), (cube, "fur")):
        obj.hypertexture.enabled = True
        obj.hypertexture.preset = preset
        obj.hypertexture.resolution = 24
    bpy.ops.object.select_all(action="DESELECT")  # the selection decides nothing
    ht = bpy.context.scene.hypertexture
    ht.width, ht.height, ht.camera = 64, 32, "AUTO"
    ht.vdb_path = str(tmp_path / "shot.vdb")
    bpy.context.view_layer.update()
    assert bpy.ops.hypertexture.render_image() == {"FINISHED"}
    both = image_array(bpy.data.images["Hypertexture"])
    scene = fresh.hypertexture_addon.bridge.scene_dict(bpy.context)
    assert [o["name"] for o in scene["objects"]] == ["Cube", "Suzanne"]
    assert [o["texture"] for o in scene["objects"]] == [{"preset": "fur"}, {"preset": "fire"}]
    ref, _ = fresh.core.scene.render(scene)
    np.testing.assert_allclose(both, premultiplied(ref), atol=1e-6)
    assert bpy.ops.hypertexture.bake_volume() == {"FINISHED"}
    files = {p.name: p.stat().st_mtime_ns for p in tmp_path.iterdir()}
    assert set(files) == {"shot_Cube.vdb", "shot_Suzanne.vdb"}
    vols = {o.name: o.data.filepath for o in bpy.data.objects if o.type == "VOLUME"}
    assert vols == {"Cube Hypertexture": str(tmp_path / "shot_Cube.vdb"),
                    "Suzanne Hypertexture": str(tmp_path / "shot_Suzanne.vdb")}
    grids = {o.name: {g.name for g in o.data.grids} for o in bpy.data.objects if o.type == "VOLUME"}
    assert "temperature" in grids["Suzanne Hypertexture"] and "temperature" not in grids["Cube Hypertexture"]
    bpy.context.view_layer.objects.active = monkey
    monkey.hypertexture.ops.warp.frequency = 9.0
    assert bpy.ops.hypertexture.bake_volume(only_active=True) == {"FINISHED"}
    after = {p.name: p.stat().st_mtime_ns for p in tmp_path.iterdir()}
    assert after["shot_Cube.vdb"] == files["shot_Cube.vdb"] and after["shot_Suzanne.vdb"] != files["shot_Suzanne.vdb"]
    assert len([o for o in bpy.data.objects if o.type == "VOLUME"]) == 2


# ---- headless script ------------------------------------------------------------------------

def test_example_script_renders_a_pawn_on_fire_and_bakes_a_vdb(tmp_path, fresh):
    if not PAWN.exists():
        pytest.skip(f"{PAWN} not found")
    png, vdb = tmp_path / "pawn.png", tmp_path / "pawn.vdb"
    env = {**os.environ, "BLENDER_USER_RESOURCES": str(tmp_path / "user")}
    cmd = [sys.executable, str(ROOT / "examples" / "pawn_fire.py"), "--mesh", str(PAWN), "--out", str(png),
           "--vdb", str(vdb), "--size", "48", "--resolution", "40"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert png.exists()
    assert bool(list(tmp_path.glob("pawn_*.vdb"))) == has_openvdb(fresh)  # one per object, named after it


def test_volume_file_source_nrrd_and_raw(fresh, tmp_path):
    core = fresh.core
    z, y, x = np.mgrid[:24, :24, :24]
    ball = ((x - 11.5) ** 2 + (y - 11.5) ** 2 + (z - 11.5) ** 2 < 64).astype(np.uint8) * 200
    core.field.io.write_nrrd(tmp_path / "ball.nrrd", core.field.grid.Grid(ball, (0.1, 0.1, 0.1), (0, 0, 0)))
    (tmp_path / "ball.raw").write_bytes(ball.tobytes())
    bpy.ops.object.empty_add()
    holder = bpy.context.active_object
    ht = holder.hypertexture
    ht.enabled = True
    ht.source = "VOLUME"
    ht.threshold = 100
    settings = bpy.context.scene.hypertexture
    settings.width = settings.height = 32
    settings.camera = "AUTO"
    ht.volume_path = str(tmp_path / "ball.nrrd")
    assert bpy.ops.hypertexture.render_image() == {"FINISHED"}
    a = image_array(bpy.data.images["Hypertexture"])
    assert a[..., 3].max() > 0.5
    ht.volume_path = str(tmp_path / "ball.raw")
    assert "needs its shape" in _error(bpy.ops.hypertexture.render_image)
    ht.raw_shape = (24, 24, 24)
    ht.raw_spacing = (0.1, 0.1, 0.1)
    assert bpy.ops.hypertexture.render_image() == {"FINISHED"}
    np.testing.assert_allclose(image_array(bpy.data.images["Hypertexture"]), a, atol=1e-6)
    # The scan's own voxels unless asked: then the resolution resamples it, as in core.
    (obj,) = fresh.hypertexture_addon.bridge.scene_dict(bpy.context)["objects"]
    assert obj["field"] == {} and "translate" not in obj["source"]
    ht.volume_own_voxels = False
    ht.resolution = 12
    (obj,) = fresh.hypertexture_addon.bridge.scene_dict(bpy.context)["objects"]
    assert obj["field"] == {"resolution": 12}
    field = core.scene.build_field(core.scene.validate(obj))
    assert np.allclose(field.grid.spacing, 2.3 / 12)
    # The holder moves and scales the scan evenly; it cannot turn it.
    holder.location, holder.scale = (1.0, 2.0, 3.0), (2.0, 2.0, 2.0)
    bpy.context.view_layer.update()
    (obj,) = fresh.hypertexture_addon.bridge.scene_dict(bpy.context)["objects"]
    assert obj["source"]["translate"] == pytest.approx([1, 2, 3]) and obj["source"]["scale"] == pytest.approx(2)
    holder.rotation_euler.z = 0.5
    bpy.context.view_layer.update()
    assert "can move and scale evenly but not turn" in _error(bpy.ops.hypertexture.render_image)
    holder.location, holder.scale, holder.rotation_euler.z = (0, 0, 0), (1, 1, 1), 0.0
    bpy.context.view_layer.update()
    if has_openvdb(fresh):  # an anisotropic scan bakes (on cubic voxels), no "resample" refusal
        ht.volume_own_voxels = True
        ht.raw_spacing = (0.2, 0.1, 0.1)
        settings.vdb_path = str(tmp_path / "ball.vdb")
        assert bpy.ops.hypertexture.bake_volume() == {"FINISHED"}
        vdb = fresh.hypertexture_addon.output.openvdb()
        g = vdb.read(str(tmp_path / "ball_Empty.vdb"), "density")
        a, b = g.transform.indexToWorld((0, 0, 0)), g.transform.indexToWorld((1, 1, 1))
        assert np.allclose(np.subtract(b, a), b[0] - a[0]) and g.activeVoxelCount() > 0


def test_cancelled_vdb_sequence_leaves_no_files(suzanne, fresh, tmp_path, monkeypatch):
    need_openvdb(fresh)
    ops = fresh.hypertexture_addon.ops
    sc = bpy.context.scene
    ht = sc.hypertexture
    suzanne.hypertexture.resolution = 24
    sc.frame_start, sc.frame_end = 1, 3
    ht.animation_output = "VOLUMES"
    ht.vdb_path = str(tmp_path / "seq.vdb")
    original = ops._Job.progress

    def esc_in_frame_3(self, fraction, label=None):
        if label == "frame 3":
            self.cancel = True
        return original(self, fraction, label)
    monkeypatch.setattr(ops._Job, "progress", esc_in_frame_3)
    assert bpy.ops.hypertexture.render_animation() == {"CANCELLED"}
    assert list(tmp_path.iterdir()) == []  # frames 1 and 2 were staged, then removed
    assert "Suzanne Hypertexture" not in bpy.data.objects


def test_from_the_ui_a_coarse_preview_comes_first_and_the_image_is_unchanged(suzanne, fresh):
    """The worker's part of the preview (the modal handler that shows it needs a window):
    a threaded job publishes a sixteenth-size first look, then the same image as always."""
    ops = fresh.hypertexture_addon.ops
    ht = bpy.context.scene.hypertexture
    ht.width, ht.height = 48, 30
    scene = fresh.hypertexture_addon.bridge.scene_dict(bpy.context)
    small = ops.preview_scene(scene)
    assert (small["image"]["width"], small["image"]["height"]) == (12, 8)
    op = type("Op", (), {})()
    work, _ = ops.HYPERTEXTURE_OT_render_image.plan(op, bpy.context)
    job = ops._Job(work)
    job.threaded = True
    fractions = []
    original = job.progress
    job.progress = lambda f, label=None: (fractions.append(f), original(f, label))
    job.run()
    assert job.error is None and job.preview is not None and job.preview.shape == (8, 12, 4)
    ref, _ = fresh.core.scene.render(scene)
    np.testing.assert_array_equal(job.result[0], ref)
    assert fractions == sorted(fractions) and max(fractions) <= 1.0 + 1e-9
    coarse, _ = fresh.core.scene.render(small)
    np.testing.assert_array_equal(job.preview, coarse)
