"""core.output.bake: the volume for OpenVDB is the sampler at its voxel centres, empty where it
skips, full where light cannot reach, and a volume renderer integrating it (emission and
extinction per unit length) sees what ``render`` draws."""
import dataclasses

import numpy as np
import pytest
from conftest import raw_ball

from core.output.bake import HIDDEN_DEPTH, bake, hidden_below, prepare, slabs
from core.field.grid import Grid
from core.render.march import camera_rays, march, ray_box
from core.render.frame import Cancelled, medium
from core.scene import render

SMALL = {"field": {"resolution": 28}}
CASES = {
    "fire": {**SMALL, "texture": {"preset": "fire"}},
    "noise": {**SMALL, "texture": {"preset": "noise", "amplitude": 0.15}},
    "fur": {**SMALL, "texture": {"preset": "fur"}, "bake": {"voxel_size": 0.03}},
    "layers": {**SMALL, "texture": {"preset": "fire"},
               "layers": [{"texture": {"preset": "melt"}, "blend": 0.3,
                           "clip": {"type": "plane", "normal": [0, 0, 1], "offset": 0.0}}]},
}


def test_scene_lighting_bakes_the_unlit_albedo():
    scene = {**CASES["noise"], "bake": {"lighting": "scene"}}
    bg, grids, info = bake(scene)
    assert set(grids) == {"density", "color"} and not info["glows"]
    on = grids["density"] > 0
    colours = np.unique(np.round(grids["color"][on], 5), axis=0)
    assert len(colours) <= 2  # the preset's solid albedo (and none in the hidden core)


@pytest.mark.parametrize("name", sorted(CASES))
def test_bake_is_the_sampler_at_every_voxel_centre(name):
    scene = CASES[name]
    bg, grids, info = bake(scene)
    bk = prepare(scene)
    md, emissive = bk.md, bk.emissive
    assert bk.grid == bg
    pts = bg.points(0, bg.shape[0])
    D, rgb, *rest = md.sample(pts)
    ext = rest[0] if rest else md.sigma * D
    got = grids["density"].ravel()
    deep, full = hidden_below(md)
    hidden = md.field.grid.sample(pts) <= deep
    # Hidden voxels are filled unevaluated with full density: the texture agrees there.
    np.testing.assert_allclose(ext[hidden], full, rtol=1e-6)
    np.testing.assert_allclose(got[hidden], full, rtol=1e-6)
    seen = ~hidden & (ext * bg.voxel > 1e-6)
    np.testing.assert_allclose(got[seen], ext[seen].astype(np.float32), rtol=1e-5, atol=1e-6)
    assert np.all(got[~hidden & ~seen] == 0)
    colour = grids["color"].reshape(-1, 3)
    if bk.shade is None:
        np.testing.assert_allclose(colour[seen], rgb[seen].astype(np.float32), rtol=1e-5, atol=1e-6)
    else:  # the albedo Lambert-shaded: between the ambient share of it and all of it
        amb = bk.shade["ambient"]
        assert np.all(colour[seen] >= amb * rgb[seen] - 1e-5) and np.all(colour[seen] <= rgb[seen] + 1e-5)
    np.testing.assert_allclose(grids["emission"].reshape(-1, 3)[seen], (colour * got[:, None])[seen],
                               rtol=1e-5, atol=1e-5)
    if emissive:
        np.testing.assert_allclose(grids["temperature"].ravel()[seen], D[seen], rtol=1e-5, atol=1e-6)
    else:
        assert set(grids) == {"density", "color", "emission"}
    assert 0 < info["active"] < info["voxels"]


@pytest.mark.parametrize("preset", ["noise", "melt", "fur"])
def test_baked_lighting_shades_as_render_does(preset):
    """Normals from the baked density on the bake's voxels, against render's own (-grad D
    by forward differences of the texture, three more evaluations a sample), where the
    density is soft: measured 0.023 (noise), 0.029 (melt), 0.025 (fur) on values ~0.3."""
    scene = {"field": {"resolution": 40}, "texture": {"preset": preset}}
    if preset == "fur":
        scene["bake"] = {"voxel_size": 0.02}
    bg, grids, _ = bake(scene)
    md = medium(scene)  # render's medium: the scene's light, density normals
    pts = bg.points(0, bg.shape[0])
    D, rgb = md.sample(pts)[:2]
    soft = (D > 0.05) & (D < 0.95) & (grids["density"].ravel() > 0)
    assert soft.sum() > 1000
    assert np.abs(grids["color"].reshape(-1, 3)[soft] - rgb[soft]).mean() < 0.04


@pytest.mark.parametrize("case", ["fur", "layers-lit"])
def test_baked_shading_is_the_whole_grids_central_differences(case):
    """A slab reads the planes beyond its faces only beside the voxels it shades, and the
    field's lookups at the voxels come from the planes' lattice: the colours are those of
    the sampler at every voxel, shaded with np.gradient of the whole baked density."""
    from core.output.bake import _evaluate, _shade
    from core.field.grid import gradient
    scene = CASES["fur"] if case == "fur" else {
        **SMALL, "texture": {"preset": "noise"},
        "layers": [{"texture": {"preset": "fur"}, "clip": {"type": "plane", "normal": [0, 0, 1], "offset": 0.0}}],
        "bake": {"voxel_size": 0.03}}
    bk = prepare(scene)
    assert bk.shade is not None and "gradient" in bk.at_p
    bg = bk.grid
    nz, ny, nx = bg.shape
    deep, full = hidden_below(bk.md)
    got = dict(slabs(bk))
    density = np.concatenate([got[k]["density"] for k in sorted(got)])
    color = np.concatenate([got[k]["color"] for k in sorted(got)])
    pts = bg.points(0, nz)
    pointwise = dataclasses.replace(bk, at_p=())  # the sampler's own lookups, not the lattice's
    ext, rgb, D, _ = _evaluate(pointwise, 0, nz, deep, full, 1 << 16)  # every plane at once: no halo
    D = D.reshape(nz, ny, nx)
    np.testing.assert_allclose(density.ravel(), ext, rtol=1e-6, atol=1e-6)
    on = np.flatnonzero(ext > 0)
    grad = np.stack([np.gradient(D, bg.voxel, axis=a) for a in (2, 1, 0)], axis=-1).reshape(-1, 3)[on]
    ref = _shade(bk, rgb[on], grad, lambda flat: gradient(bk.md.field.grid, pts[on[flat]]))
    assert len(on) > 1000
    np.testing.assert_allclose(color.reshape(-1, 3)[on], ref, rtol=1e-5, atol=1e-6)


def test_vdb_slabs_are_copied_as_their_non_zero_box_in_vdbs_axis_order(rng):
    from core.output.vdb import _nonzero_box, _vdb_order
    a = np.zeros((8, 9, 10, 3), np.float32)
    a[2:5, 3, 4:9] = rng.random((3, 5, 3))
    a[3, 3, 5] = 0.0  # a zero inside the box stays in it
    box = _nonzero_box(a)
    assert box == (slice(2, 5), slice(3, 4), slice(4, 9))
    assert _nonzero_box(np.zeros((4, 4, 4), np.float32)) is None
    for arr in (a, a[..., 0]):
        out = _vdb_order(arr[box])
        axes = (2, 1, 0, 3) if arr.ndim == 4 else (2, 1, 0)
        assert out.flags.c_contiguous and out.dtype == np.float32
        assert np.array_equal(out, arr[box].transpose(axes))


def test_hidden_voxels_lie_deeper_than_the_hidden_depth():
    """Every voxel the bake fills unevaluated has full density for HIDDEN_DEPTH / sigma all
    round it (checked by sampling the texture on a sphere of that radius)."""
    bk = prepare({"field": {"resolution": 40}, "texture": {"preset": "noise"}})
    md, bg = bk.md, bk.grid
    deep, full = hidden_below(md)
    pts = bg.points(0, bg.shape[0])
    hidden = pts[md.field.grid.sample(pts) <= deep]
    assert len(hidden) > 100
    rng = np.random.default_rng(1)
    dirs = rng.normal(size=(64, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    r = HIDDEN_DEPTH / md.sigma
    probe = (hidden[rng.choice(len(hidden), 200)][:, None, :] + r * dirs[None]).reshape(-1, 3)
    assert np.all(md.sample(probe)[0] == 1.0)


def test_bake_voxels_are_cubic_and_cover_the_room_even_on_an_anisotropic_scan(tmp_path):
    scene = {"source": raw_ball(tmp_path / "ball.raw", (2.0, 1.0, 1.0), 32, 10), "texture": {"preset": "noise"}}
    bg, grids, info = bake(scene)
    md = prepare(scene).md
    lo, hi = md.field.room
    glo, ghi = md.field.grid.bounds()
    blo = np.asarray(bg.origin)
    bhi = blo + (np.asarray(bg.shape[::-1]) - 1) * bg.voxel
    assert np.all(blo <= np.maximum(lo, glo) + 1e-9) and np.all(bhi >= np.minimum(hi, ghi) - 1e-9)
    assert bg.voxel <= 1.0 + 1e-12 and grids["density"].max() > 0


def test_voxel_size_and_detail_settings():
    base = {**SMALL, "texture": {"preset": "fire"}}
    bg = prepare(base).grid
    fine = prepare({**base, "bake": {"detail": 2}}).grid
    set_ = prepare({**base, "bake": {"voxel_size": 0.05}}).grid
    assert fine.voxel == pytest.approx(bg.voxel / 2)
    assert set_.voxel == 0.05
    with pytest.raises(ValueError, match="bake: 'voxel_size' must lie in"):
        prepare({**base, "bake": {"voxel_size": -1}})
    with pytest.raises(ValueError, match="bake must be an object"):
        prepare({**base, "bake": {"voxels": 3}})


def test_a_bake_that_would_not_fit_is_refused_before_it_starts():
    calls = []
    with pytest.raises(ValueError, match="GiB.*bake.voxel_size"):
        bake({**SMALL, "texture": {"preset": "fire"}, "bake": {"memory": 1e-5}}, progress=calls.append)
    assert not calls or max(calls) <= 0.3 + 1e-9  # the field may be built; no slab was baked


def test_slabs_are_the_same_on_one_thread_or_several_and_stop_on_cancel():
    bk = prepare(CASES["fire"])
    one = {k: a.copy() for k, a in slabs(bk, workers=1)}
    two = dict(slabs(bk, workers=2))
    assert one.keys() == two.keys() and len(one) > 2
    for k in one:
        for c in one[k]:
            assert np.array_equal(one[k][c], two[k][c])
    seen = []

    def stop(f):
        if f > 0:
            raise Cancelled()
    with pytest.raises(Cancelled):
        for k0, _ in slabs(bk, progress=stop, workers=2):
            seen.append(k0)
    assert len(seen) == 1


def test_field_build_reports_progress_and_can_be_cancelled():
    from core.field.cache import FieldCache
    scene = {"source": {"type": "shape", "name": "icosphere"}, "field": {"resolution": 48}, "texture": {"preset": "noise"},
             "image": {"width": 8, "height": 8}}
    calls = []

    def cancel_in_build(f):
        calls.append(f)
        if 0 < f < 0.3:
            raise Cancelled()
    cache = FieldCache()
    with pytest.raises(Cancelled):
        render(scene, cache=cache, progress=cancel_in_build)
    assert len(cache._items) == 0 or all(k[0] != "field" for k in cache._items)  # nothing half-built kept
    fractions = []
    render(scene, cache=cache, progress=fractions.append)
    built = [f for f in fractions if f <= 0.3]
    assert len(built) >= 3 and fractions == sorted(fractions) and fractions[-1] == pytest.approx(1.0, abs=0.05)


def _march_baked(bg, grids, camera, size, step):
    """What a volume renderer integrates from the baked grids: extinction from density and,
    per segment, emission E (1 - e^(-sigma t)) / sigma, i.e. colour E / sigma times alpha."""
    h = np.full(3, bg.voxel)
    origin = np.asarray(bg.origin)[::-1]
    dens = Grid(grids["density"], h, origin)
    emis = [Grid(grids["emission"][..., c], h, origin) for c in range(3)]

    def sample(p):
        ext = np.nan_to_num(dens.sample(p))
        e = np.stack([np.nan_to_num(g.sample(p)) for g in emis], axis=1)
        rgb = np.where(ext[:, None] > 0, e / np.where(ext > 0, ext, 1.0)[:, None], 0.0)
        return np.zeros_like(ext), rgb, ext  # D = 0: no "solid" shortcut, the extinction says it all
    org, dirs = camera_rays(camera, size, size)
    lo = np.asarray(bg.origin)
    hi = lo + (np.asarray(bg.shape[::-1]) - 1) * bg.voxel
    tn, tf = ray_box(org, dirs, lo, hi)
    rgba, _ = march(org, dirs, tn, tf, sample, step, epsilon=1e-4)
    return rgba.reshape(size, size, 4)


def test_a_renderer_integrating_the_baked_fire_sees_the_rendered_fire():
    """The emission grid's mapping: marched as Cycles integrates it, the bake gives the same
    light as ``render`` (a blown-out mapping, emission without the density factor or
    squared, is off by far more)."""
    scene = {"field": {"resolution": 48}, "texture": {"preset": "fire"},
             "image": {"width": 48, "height": 48, "background": None}, "march": {"jitter": False}}
    img, info = render(scene)
    bg, grids, _ = bake(scene)
    mine = _march_baked(bg, grids, info["camera"], 48, 0.5 * bg.voxel)
    ref = img[..., :3] * img[..., 3:4]  # premultiplied, as the marcher's own output
    assert ref.mean() > 0.05
    assert abs(mine[..., :3].mean() / ref.mean() - 1) < 0.1
    assert np.abs(mine[..., :3] - ref).mean() < 0.03
    a, b = mine[..., 3] > 0.5, img[..., 3] > 0.5
    assert (a & b).sum() / (a | b).sum() > 0.85
