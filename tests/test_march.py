"""Ray marching: the numerically delicate cases (rays, opacity correction, skipping)."""
import numpy as np
import pytest

from core.render.march import camera_rays, march, ray_box
from core.scene import render, validate
from core.texture.soft import soft_sphere


def test_ray_box_axis_parallel_face_and_miss():
    lo, hi = np.zeros(3), np.ones(3)
    o = np.array([[0.5, 0.5, -1], [0.0, 0.5, -1], [2.0, 0.5, -1], [0.5, 0.5, 0.5], [1.0, 1.0, -1]])
    d = np.array([[0, 0, 1], [0, 0, 1], [0, 0, 1], [1, 0, 0], [0, 0, 1]], dtype=float)
    tn, tf = ray_box(o, d, lo, hi)
    assert not np.isnan(tn).any() and not np.isnan(tf).any()
    assert tn[0] == 1 and tf[0] == 2            # straight through
    assert tn[1] == 1 and tf[1] == 2            # along a face
    assert tn[2] >= tf[2]                       # parallel, outside: a miss
    assert tn[3] == 0 and tf[3] == 0.5          # starting inside
    assert tn[4] == 1 and tf[4] == 2            # along an edge



@pytest.mark.parametrize("shared", [True, False])
def test_ray_box_in_chunks_is_the_whole_call(shared):
    """Past RAY_CHUNK rays ray_box works a chunk at a time: the same bits as one pass, with
    the delicate rays (axis-parallel, along a face, misses) in every chunk."""
    import core.render.march as mm
    n = 3 * mm.RAY_CHUNK + 123
    rng = np.random.default_rng(4)
    d = rng.normal(size=(n, 3))
    d[::7, 0] = 0.0  # axis-parallel in x
    d[::11, :2] = 0.0
    lo, hi = np.array([-1.0, -0.5, 0.0]), np.array([1.0, 0.5, 2.0])
    if shared:
        o = np.broadcast_to(np.array([0.3, -0.5, -3.0]), (n, 3))
    else:
        o = rng.uniform(-2, 2, size=(n, 3))
        o[::5, 1] = 0.5  # on a face
    whole = mm._ray_box(o, d, lo, hi)
    got = ray_box(o, d, lo, hi)
    for a, b in zip(got, whole):
        np.testing.assert_array_equal(a, b)
    assert (got[0] < got[1]).any() and (got[0] >= got[1]).any()

def slab_sampler(p):
    return np.ones(len(p)), np.ones((len(p), 3))


@pytest.mark.parametrize("step", [1 / 7, 0.5, 1.0, 1.65])
def test_homogeneous_slab_opacity_is_step_independent(step):
    o = np.array([[0.5, 0.5, -1.0]])
    d = np.array([[0.0, 0.0, 1.0]])
    # Density 0.5 everywhere in a unit-thick slab: A = 1 - exp(-sigma * 0.5 * length).
    sample = lambda p: (np.full(len(p), 0.5), np.ones((len(p), 3)))
    L = 3.3
    rgba, _ = march(o, d, np.array([1.0]), np.array([1.0 + L]), sample, step, sigma=0.4, epsilon=1e-12)
    n = np.ceil(L / step)  # samples taken: each covers one step
    assert rgba[0, 3] == pytest.approx(1 - np.exp(-0.4 * 0.5 * step * n), rel=1e-12)
    ref = 1 - np.exp(-0.4 * 0.5 * L)
    assert abs(rgba[0, 3] - ref) <= 0.4 * 0.5 * step  # within one step of the exact integral


def test_termination_and_inner_surface():
    o, d = np.array([[0.0, 0, -2]]), np.array([[0.0, 0, 1]])
    rgba, st = march(o, d, np.array([0.0]), np.array([4.0]), slab_sampler, 0.01, sigma=1.0)
    assert rgba[0, 3] == 1 and st["samples"] == 1  # D = 1: the inner surface, at once
    dense = lambda p: (np.full(len(p), 0.99), np.ones((len(p), 3)))
    rgba, st = march(o, d, np.array([0.0]), np.array([4.0]), dense, 0.01, sigma=50.0, epsilon=1e-3)
    assert 1 - 1e-3 <= rgba[0, 3] < 1 and st["samples"] < 400
    assert st["steps"] <= np.ceil(4.0 / 0.01) + 1


def test_soft_sphere_line_integral():
    # Eq. 1 sphere, emissive colour 1: opacity along a chord = 1 - exp(-sigma * int D dt).
    ri, ro, sigma = 0.3, 1.0, 2.0
    sample = lambda p: (soft_sphere(p, ri, ro), np.ones((len(p), 3)))
    ys = np.array([0.0, 0.2, 0.5, 0.8])
    o = np.stack([np.full(4, -2.0), ys, np.zeros(4)], axis=1)
    d = np.tile([1.0, 0, 0], (4, 1))
    tn, tf = ray_box(o, d, -np.ones(3) * 1.1, np.ones(3) * 1.1)
    rgba, _ = march(o, d, tn, tf, sample, 1e-3, sigma=sigma, epsilon=1e-12)
    for i, y in enumerate(ys):
        t = np.linspace(-1, 1, 200001)
        D = np.clip((ro ** 2 - t * t - y * y) / (ro ** 2 - ri ** 2), 0, 1)
        if (D >= 1).any():
            assert rgba[i, 3] == 1  # reaches the inner surface
            continue
        integral = float(((D[1:] + D[:-1]) / 2 * np.diff(t)).sum())  # trapezoid rule
        assert rgba[i, 3] == pytest.approx(1 - np.exp(-sigma * integral), abs=2e-3)


SMALL = {"image": {"width": 40, "height": 40}, "field": {"resolution": 32}}


def test_same_seed_same_image_and_no_nan():
    a, _ = render(SMALL)
    b, _ = render(SMALL)
    assert np.array_equal(a, b) and np.all(np.isfinite(a))
    c, _ = render({**SMALL, "seed": 3})
    assert not np.array_equal(a, c)


def test_skipping_gives_the_same_image_with_fewer_samples():
    scene = {"image": {"width": 48, "height": 48}, "field": {"resolution": 32},
             "texture": {"preset": "noise"}, "r_outer": 0.1}
    a, ia = render({**scene, "march": {"skip": False}})
    b, ib = render({**scene, "march": {"skip": True}})
    assert np.abs(a - b).max() <= 1e-6
    assert ib["samples"] < ia["samples"]


def test_understated_displacement_bound_changes_the_image(monkeypatch):
    import core.render.frame as sc
    scene = {"image": {"width": 48, "height": 48}, "field": {"resolution": 64},
             "texture": {"preset": "noise", "amplitude": 0.6}, "r_outer": 0.05}
    a, _ = render({**scene, "march": {"skip": True}})
    # A false box for skipping only: the field and everything else stay the same.
    monkeypatch.setattr(sc, "displacement_box", lambda tex: (np.zeros(3), np.zeros(3)))
    b, _ = render({**scene, "march": {"skip": True}})
    assert np.abs(a - b).max() > 1e-3
    c, _ = render({**scene, "march": {"skip": False}})
    assert np.abs(a - c).max() <= 1e-6  # the true box changes nothing


def test_camera_rays_are_unit_and_centred():
    o, d = camera_rays({"position": [0, -5, 0], "target": [0, 0, 0], "up": [0, 0, 1], "fov": 30}, 5, 3)
    assert np.allclose(np.linalg.norm(d, axis=1), 1)
    assert np.allclose(d[7], [0, 1, 0])  # the middle pixel looks at the target
    with pytest.raises(ValueError, match="up"):
        camera_rays({"position": [0, 0, -5], "target": [0, 0, 0], "up": [0, 0, 1]}, 4, 4)


@pytest.mark.parametrize("scene, words", [
    ({"source": {"type": "blob"}}, "source.type"),
    ({"source": {"type": "volume", "path": "x.nhdr"}}, "threshold"),
    ({"image": {"width": 0}}, "image.width"),
    ({"texture": {"preset": "nope"}}, "unknown preset"),
    ({"texture": {"chain": [{"op": "bias", "b": 2}]}}, "must lie in"),
    ({"texture": {"chain": [{"op": "twirl"}]}}, "unknown texture operation"),
    ({"march": {"step": -1}}, "march.step"),
    ({"march": {"stride": 0}}, "march.stride"),
    ({"march": {"stride_voxels": 500}}, "march.stride_voxels"),
    ({"colour": 1}, "unknown scene key"),
    ({"r_inner": 0.5, "r_outer": 0.1}, "r_inner must be smaller"),
    ({"camera": {"target": [0, 0, 0]}}, "camera.position"),
    ({"camera": {"position": [0, 0, 5], "target": [0, 0, 0], "fov": 200}}, "camera.fov"),
])
def test_bad_scenes_are_refused_clearly(scene, words):
    with pytest.raises(ValueError, match=words):
        render(scene) if "r_inner" in scene else validate(scene)


def test_a_missed_pixel_is_exactly_the_background():
    bg = [0.1, 0.2, 0.3]
    img, _ = render({**SMALL, "image": {"width": 30, "height": 30, "background": bg}})
    assert np.array_equal(img[0, 0], np.array(bg + [1.0], dtype=np.float32))  # corner ray misses
    clear, _ = render({**SMALL, "image": {"width": 30, "height": 30, "background": None}})
    assert clear[0, 0, 3] == 0 and np.all(clear[0, 0, :3] == 0)



def test_a_clear_background_gives_straight_colour_of_the_composite():
    """Without a background the image is straight RGBA: colour times alpha is what a black
    background composites (float32 rounding apart), and no colour is left at alpha 0."""
    scene = {**SMALL, "march": {"jitter": False}}
    black, _ = render({**scene, "image": {"width": 40, "height": 40, "background": [0.0, 0.0, 0.0]}})
    clear, _ = render({**scene, "image": {"width": 40, "height": 40, "background": None}})
    a = clear[..., 3:].astype(np.float64)
    assert clear.dtype == np.float32 and 0 < a.mean() < 1 and ((a > 0) & (a < 1)).any()
    np.testing.assert_allclose(clear[..., :3] * a, black[..., :3], rtol=1e-6, atol=1e-7)
    assert np.all(clear[..., :3][a[..., 0] == 0] == 0)

def test_plateau_normals_are_finite():
    from core.texture.chain import validate_texture
    from core.texture.sampler import make_sampler
    flat = lambda p: np.full(len(p), -1.0)  # deep inside: D = 1, gradient 0
    sample = make_sampler(validate_texture({"chain": [], "colour": {"model": "solid", "rgb": [1, 1, 1]}}),
                          flat, lambda p: np.zeros_like(p), 0.0, 0.5)
    D, rgb = sample(np.zeros((5, 3)))
    assert np.all(D == 1) and np.all(np.isfinite(rgb))


def test_every_preset_renders_and_they_differ():
    from core.texture.presets import names
    imgs = {}
    for name in names():
        img, info = render({"image": {"width": 32, "height": 32}, "field": {"resolution": 24},
                            "texture": {"preset": name}})
        assert np.all(np.isfinite(img)) and info["samples"] > 0
        imgs[name] = img[8:24, 8:24]  # the object, not the background around it
    assert {"noise", "melt", "fractal", "fire", "fur", "melting_fire", "camouflage"} <= set(imgs)
    keys = sorted(imgs)
    for i, a in enumerate(keys):
        for b in keys[i + 1:]:
            assert np.abs(imgs[a] - imgs[b]).mean() > 0.01, (a, b)


def test_shared_parameter_overrides_reach_every_warp():
    from core.texture.presets import load
    tex = load("melting_fire", frequency=7.0, amplitude=0.3)
    warps = [s for s in tex["chain"] if s["op"] == "warp"]
    assert len(warps) == 2 and all(s["frequency"] == 7.0 and s["amplitude"] == 0.3 for s in warps)
    with pytest.raises(ValueError, match="not one of"):
        load("fire", colour="red")


def test_displacement_box_is_one_sided_for_turbulence_and_per_axis():
    from types import SimpleNamespace
    from core.texture.operations import OPS
    from core.texture.chain import displacement_bound, displacement_box, validate_texture
    from core.texture.presets import load
    fire = validate_texture(load("fire"))  # turbulence along z, sign -1: lookups only move down
    lo, hi = displacement_box(fire)
    assert np.all(lo[:2] == 0) and np.all(hi == 0) and lo[2] < 0
    # The box must hold every offset the warp really makes, and not be much looser: sampled.
    warp = fire["chain"][0]
    p = np.random.default_rng(7).uniform(-40, 40, (400_000, 3))
    off = OPS["warp"].evaluate(warp, p, SimpleNamespace(seed=0, index=0)) - p
    assert np.all(off[:, :2] == 0) and off[:, 2].max() <= 0
    assert lo[2] <= off[:, 2].min() <= 0.5 * lo[2]
    noise = load("noise")  # plain noise on all three axes: symmetric
    lo, hi = displacement_box(validate_texture(noise))
    assert np.allclose(lo, -hi) and np.all(hi > 0)
    # Warp boxes lie within the ball the band is built for (fur's box is looser: safe for skipping).
    for tex in (fire, validate_texture(noise), validate_texture(load("melting_fire")), validate_texture(load("fractal"))):
        lo, hi = displacement_box(tex)
        assert np.linalg.norm(np.maximum(np.abs(lo), np.abs(hi))) <= displacement_bound(tex) * (1 + 1e-12)



def _one_ray(o, d, tn, tf, j, sample, step, sigma, epsilon):
    """The march of one ray, a sample at a time: the oracle for the packed march."""
    rgb, alpha, k = np.zeros(3), 0.0, 0
    while True:
        t = tn + (k + j) * step
        if not t < tf:
            return np.append(rgb, alpha)
        D, c = (x[0] for x in sample((o + t * d)[None]))
        a = 1.0 if D >= 1 else 1.0 - np.exp(-sigma * D * step)
        w = (1.0 - alpha) * a
        rgb, alpha, k = rgb + w * c, alpha + w, k + 1
        if D >= 1 or alpha >= 1 - epsilon:
            return np.append(rgb, alpha)


def _one_ray_refined(o, d, tn, tf, j, sample, step, stride, sigma, epsilon):
    """The march of one ray on a lattice of ``stride``, a segment either of whose ends has
    density taken at ``step``: the oracle for the packed march's refinement."""
    r = int(np.ceil(stride / step * (1 - 1e-12)))
    sub = stride / r
    rgb, alpha, k, before = np.zeros(3), 0.0, 0, False
    while True:
        t = tn + (k + j) * stride
        if not t < tf:
            return np.append(rgb, alpha)
        D = sample((o + t * d)[None])[0][0]
        ts = [t - stride + i * sub for i in range(1, r)] + [t] if D > 0 or before else []
        for ti in ts:
            Di, ci = (x[0] for x in sample((o + ti * d)[None]))
            a = 1.0 if Di >= 1 else 1.0 - np.exp(-sigma * Di * sub)
            w = (1.0 - alpha) * a
            rgb, alpha = rgb + w * ci, alpha + w
            if Di >= 1 or alpha >= 1 - epsilon:
                return np.append(rgb, alpha)
        before, k = D > 0, k + 1


def test_packed_march_matches_each_ray_marched_alone(rng):
    """Rays that exit, turn opaque, reach the inner surface or miss, leaving in every order,
    with and without empty-space skipping: each ray's result is its own march's."""
    n = 300
    o = np.column_stack([rng.uniform(-1.2, 1.2, (n, 2)), np.full(n, -3.0)])
    d = np.tile([0.0, 0.0, 1.0], (n, 1)) + rng.normal(0, 0.05, (n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    tn, tf = rng.uniform(0.5, 2.0, n), rng.uniform(2.5, 6.0, n)
    tn[:10] = tf[:10] + 1  # misses
    j = rng.random(n)

    def sample(p):
        D = np.clip((1.0 - np.linalg.norm(p, axis=1)) / 0.4, 0, 1)  # D = 1 inside r = 0.6
        return D, np.column_stack([D, 1 - D, 0.5 + 0 * D])

    def skip(p):
        return np.linalg.norm(p, axis=1) - 1.0  # the distance to the ball where D > 0

    want = np.array([_one_ray(o[i], d[i], tn[i], tf[i], j[i], sample, 0.07, 3.0, 1e-3) for i in range(n)])
    assert 0 < (want[:, 3] >= 1 - 1e-3).sum() < n - 10  # some rays end opaque, others exit
    for sk in (None, skip):
        got, _ = march(o, d, tn, tf, sample, 0.07, skip=sk, jitter=j, sigma=3.0, epsilon=1e-3, threads=1)
        assert np.allclose(got, want, rtol=0, atol=1e-12)
    shared, _ = march(np.broadcast_to(o[0], o.shape), d, tn, tf, sample, 0.07, skip=skip, jitter=j, sigma=3.0)
    alone = [_one_ray(o[0], d[i], tn[i], tf[i], j[i], sample, 0.07, 3.0, 1e-3) for i in range(n)]
    assert np.allclose(shared, alone, rtol=0, atol=1e-12)  # one origin for all, kept once


def test_samplers_see_bounded_chunks_and_the_image_does_not_change(monkeypatch, rng):
    import core.render.march as march_module
    n = 2000
    o = np.column_stack([rng.uniform(-1, 1, (n, 2)), np.full(n, -3.0)])
    d = np.tile([0.0, 0.0, 1.0], (n, 1))
    tn, tf = np.full(n, 1.0), np.full(n, 5.0)
    sizes = []

    def sample(p):
        sizes.append(len(p))
        D = np.clip(1.0 - np.linalg.norm(p, axis=1), 0, 1)
        return D, np.repeat(D[:, None], 3, axis=1)

    whole, _ = march(o, d, tn, tf, sample, 0.05, threads=1)
    assert max(sizes) == n
    monkeypatch.setattr(march_module, "SAMPLE_CHUNK", 300)
    sizes.clear()
    chunked, _ = march(o, d, tn, tf, sample, 0.05, threads=1)
    assert max(sizes) == 300 and np.array_equal(whole, chunked)


def _ball_rays(rng, n):
    o = np.column_stack([rng.uniform(-1.2, 1.2, (n, 2)), np.full(n, -3.0)])
    d = np.tile([0.0, 0.0, 1.0], (n, 1)) + rng.normal(0, 0.05, (n, 3))
    return o, d / np.linalg.norm(d, axis=1, keepdims=True)


def _ball(p):
    D = np.clip((1.0 - np.linalg.norm(p, axis=1)) / 0.4, 0, 1)  # D = 1 inside r = 0.6
    return D, np.column_stack([D, 1 - D, 0.5 + 0 * D])


def test_refined_lattice_matches_each_ray_marched_alone(rng):
    """A lattice of 0.3 refined to 0.07 where it meets density (5 samples a segment): each
    ray of the packed march, with and without skipping, is its own march's."""
    n = 300
    o, d = _ball_rays(rng, n)
    tn, tf = rng.uniform(0.5, 2.0, n), rng.uniform(2.5, 6.0, n)
    tn[:10] = tf[:10] + 1
    j = rng.random(n)
    want = np.array([_one_ray_refined(o[i], d[i], tn[i], tf[i], j[i], _ball, 0.07, 0.3, 3.0, 1e-3)
                     for i in range(n)])
    assert 0 < (want[:, 3] >= 1 - 1e-3).sum() < n - 10
    for sk in (None, lambda p: np.linalg.norm(p, axis=1) - 1.0):
        got, st = march(o, d, tn, tf, _ball, 0.07, skip=sk, jitter=j, sigma=3.0, epsilon=1e-3, threads=1,
                        stride=0.3)
        assert np.allclose(got, want, rtol=0, atol=1e-12)


def test_refined_lattice_is_the_fine_march_where_it_meets_density(rng):
    """Where every stretch of density along a ray is longer than the stride, the lattice sees
    it, and refining its segments gives the fine march's image (the same points, to rounding)
    with fewer samples."""
    n = 400
    o = np.column_stack([rng.uniform(-0.5, 0.5, (n, 2)), np.full(n, -3.0)])
    d = np.tile([0.0, 0.0, 1.0], (n, 1)) + rng.normal(0, 0.02, (n, 3))  # each passes within 0.8 of the centre:
    d /= np.linalg.norm(d, axis=1, keepdims=True)  # density along 1.2 of it at least
    tn, tf = np.full(n, 1.0), np.full(n, 5.0)
    fine, st_fine = march(o, d, tn, tf, _ball, 0.05, sigma=3.0, threads=1)
    lattice, st = march(o, d, tn, tf, _ball, 0.05, sigma=3.0, threads=1, stride=0.25)
    assert np.allclose(lattice, fine, rtol=0, atol=1e-9)
    assert st["samples"] < 0.6 * st_fine["samples"]


def test_a_thin_inner_surface_is_found_where_a_plain_stride_misses_it(rng):
    """An inner surface (D = 1) only 0.02 thick inside a soft layer 0.6 wide: a plain march
    at the stride hits or misses it as its samples fall (the banding and wrong pixels of a
    fixed step); the refined lattice finds it exactly as the fine march does."""
    n = 200
    o = np.column_stack([np.zeros((n, 2)), np.full(n, -2.0)])
    d = np.tile([0.0, 0.0, 1.0], (n, 1))
    tn, tf = np.full(n, 0.0), np.full(n, 4.0)
    j = rng.random(n)

    def sheet(p):  # the ramp 0.3 each side of z = 0, D = 1 within 0.01 of it
        D = np.clip((0.31 - np.abs(p[:, 2])) / 0.3, 0, 1)
        return D, np.column_stack([D, D, D])

    fine, _ = march(o, d, tn, tf, sheet, 0.005, jitter=j, sigma=2.0, threads=1)
    plain, _ = march(o, d, tn, tf, sheet, 0.25, jitter=j, sigma=2.0, threads=1)
    refined, _ = march(o, d, tn, tf, sheet, 0.005, jitter=j, sigma=2.0, threads=1, stride=0.25)
    assert np.all(fine[:, 3] == 1)  # the fine march always meets the surface
    assert (plain[:, 3] < 0.99).mean() > 0.5  # the plain stride mostly goes through it
    assert np.abs(refined - fine).max() < 0.01


def test_a_march_within_the_room_is_the_whole_march_s_image(rng):
    """Given where D can be non-zero along each ray (``within``: here exactly the ball where
    it is, so a march starting or ending a lattice point too late or too early loses
    density), the march starts and ends near it on the same lattice: the same bits, with and
    without skipping and jitter, for fewer bound lookups and samples."""
    n = 400
    o, d = _ball_rays(rng, n)
    tn, tf = np.full(n, 0.5), np.full(n, 9.0)
    b = np.einsum("ij,ij->i", o, d)  # |o + t d| = 1: t = -b -+ sqrt(b^2 - |o|^2 + 1)
    disc = b * b - np.einsum("ij,ij->i", o, o) + 1.0
    root = np.sqrt(np.maximum(disc, 0.0))
    t_in, t_out = np.where(disc > 0, -b - root, np.inf), np.where(disc > 0, -b + root, -np.inf)
    asked = []

    def skip(p):
        asked.append(len(p))
        return np.linalg.norm(p, axis=1) - 1.0
    for sk in (None, skip):
        for j in (None, rng.random(n)):
            a, sa = march(o, d, tn, tf, _ball, 0.07, skip=sk, jitter=j, sigma=3.0, threads=1, stride=0.3)
            whole = sum(asked)
            b, sb = march(o, d, tn, tf, _ball, 0.07, skip=sk, jitter=j, sigma=3.0, threads=1, stride=0.3,
                          within=(t_in, t_out))
            assert np.array_equal(a, b) and sb["samples"] <= sa["samples"]
            if sk is None:
                assert sb["samples"] < sa["samples"]
            else:
                assert sum(asked) - whole < whole / 2
                asked.clear()
