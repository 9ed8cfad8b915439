"""Solid noise: Perlin's improved noise (SIGGRAPH 2002), turbulence (paper eq. 3), fractal sums.

Vectorised over arrays of points (..., 3). Lattice arithmetic is float64 and wraps mod 256
before anything narrower is used, so coordinates of 1e6 and beyond, negative ones and ones
past 2**31 stay exact; ``dtype=np.float32`` then evaluates the smooth part in float32.

Range: improved noise is not bounded by 1 (about 1.03 at most in 3-D); DMFs clamp, and
bounds on displacement use ``NOISE_PEAK``.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

# A bound on |noise|: sampling and gradient ascent find peaks of about 1.027 in 3-D.
NOISE_PEAK = 1.04

# A bound on |d^2 noise / dx^2| along any axis, in noise units. Along x (y, z fixed) within
# a cell, noise = A + u (B - A): A and B blend the two faces' corners (weights >= 0, sum 1),
# each a gradient of two unit entries dotted with an offset in [-1, 1]^3, so |A|, |B| <= 2,
# both linear in x with slopes |A'|, |B'| <= 1; so |noise''| = |u''(B - A) + 2 u'(B' - A')|
# <= 4 |u''| + 4 u', at most 26.7559 over t in [0, 1] (u = 6t^5 - 15t^4 + 10t^3, whose u' and
# u'' vanish at the lattice, so noise is C2 across it). Sampled, the largest is about 11.5.
NOISE_CURVATURE = 26.76

# Ken Perlin's reference permutation (improved noise, 2002).
_PERLIN = np.array([
    151, 160, 137, 91, 90, 15, 131, 13, 201, 95, 96, 53, 194, 233, 7, 225, 140, 36, 103, 30, 69, 142,
    8, 99, 37, 240, 21, 10, 23, 190, 6, 148, 247, 120, 234, 75, 0, 26, 197, 62, 94, 252, 219, 203, 117,
    35, 11, 32, 57, 177, 33, 88, 237, 149, 56, 87, 174, 20, 125, 136, 171, 168, 68, 175, 74, 165, 71,
    134, 139, 48, 27, 166, 77, 146, 158, 231, 83, 111, 229, 122, 60, 211, 133, 230, 220, 105, 92, 41,
    55, 46, 245, 40, 244, 102, 143, 54, 65, 25, 63, 161, 1, 216, 80, 73, 209, 76, 132, 187, 208, 89,
    18, 169, 200, 196, 135, 130, 116, 188, 159, 86, 164, 100, 109, 198, 173, 186, 3, 64, 52, 217, 226,
    250, 124, 123, 5, 202, 38, 147, 118, 126, 255, 82, 85, 212, 207, 206, 59, 227, 47, 16, 58, 17, 182,
    189, 28, 42, 223, 183, 170, 213, 119, 248, 152, 2, 44, 154, 163, 70, 221, 153, 101, 155, 167, 43,
    172, 9, 129, 22, 39, 253, 19, 98, 108, 110, 79, 113, 224, 232, 178, 185, 112, 104, 218, 246, 97,
    228, 251, 34, 242, 193, 238, 210, 144, 12, 191, 179, 162, 241, 81, 51, 145, 235, 249, 14, 239, 107,
    49, 192, 214, 31, 181, 199, 106, 157, 184, 84, 204, 176, 115, 121, 50, 45, 127, 4, 150, 254, 138, 236, 205, 93, 222,
    114, 67, 29, 24, 72, 243, 141, 128, 195, 78, 66, 215, 61, 156, 180], dtype=np.int32)

# The 16 gradient directions of improved noise (12 cube edges, 4 repeated), by hash & 15.
_GRAD = np.array([[1, 1, 0], [-1, 1, 0], [1, -1, 0], [-1, -1, 0], [1, 0, 1], [-1, 0, 1], [1, 0, -1],
                  [-1, 0, -1], [0, 1, 1], [0, -1, 1], [0, 1, -1], [0, -1, -1], [1, 1, 0], [0, -1, 1],
                  [-1, 1, 0], [0, -1, -1]], dtype=np.float64)


@lru_cache(maxsize=64)
def permutation(seed=0):
    """The doubled 512-entry permutation for ``seed`` (0 = Perlin's reference table)."""
    if seed is None or int(seed) == 0:
        p = _PERLIN
    else:
        p = np.random.default_rng(int(seed)).permutation(256).astype(np.int32)
    out = np.concatenate([p, p]).astype(np.intp)  # indices: gathers take them as they are
    out.setflags(write=False)
    return out


def _lattice(c, dtype):
    """Lattice cells (mod 256, as array indices) and fractions (in ``dtype``) of float64
    coordinates ``c`` (3, n), axis-major so each axis is one contiguous row."""
    cell = np.floor(c)
    frac = (c - cell).astype(dtype, copy=False)
    if np.abs(cell).max(initial=0.0) < 2.0 ** 52:  # exact as integers: wrap with a mask
        idx = cell.astype(np.intp)
        idx &= 255
        return idx, frac
    return np.mod(cell, 256.0).astype(np.intp), frac


@lru_cache(maxsize=64)
def _gradient_table(seed, dtype):
    """For each permutation entry, its gradient's (x, y, z, 0): one gather of rows per corner
    (12% faster noise than a gather per corner and axis; the padding keeps rows 16 bytes)."""
    out = np.zeros((512, 4), dtype)
    out[:, :3] = _GRAD[permutation(seed) & 15]
    out.setflags(write=False)
    return out


def _check_points(points):
    p = np.asarray(points, dtype=np.float64)
    if p.shape[-1] != 3:
        raise ValueError(f"points must have shape (..., 3), got {p.shape}")
    return p


def _rows(p):
    """Points (..., 3) as axis-major rows (3, n): the lattice work reads each axis contiguously."""
    return np.ascontiguousarray(p.reshape(-1, 3).T)


def noise(points, seed=0, dtype=np.float64):
    """Improved Perlin noise at points (..., 3); zero on the integer lattice; period 256."""
    p = _check_points(points)
    return _noise_rows(_rows(p), seed, dtype).reshape(p.shape[:-1])


def _noise_rows(c, seed, dtype):
    """``noise`` at axis-major coordinates ``c`` (3, n), float64: returns (n,)."""
    dtype = np.dtype(dtype).type
    perm = permutation(seed)
    G = _gradient_table(int(seed or 0), dtype)
    (X, Y, Z), f = _lattice(c, dtype)
    x, y, z = f
    u, v, w = f * f * f * (f * (f * 6 - 15) + 10)
    take = perm.take  # a gather by ready indices, the fastest NumPy has
    A = take(X) + Y
    B = take(X + 1) + Y
    AA, AB, BA, BB = take(A) + Z, take(A + 1) + Z, take(B) + Z, take(B + 1) + Z

    def grad(i, dx, dy, dz):  # the corner hashed to perm[i]: its gradient dotted with the offset
        g = G.take(i, axis=0)
        out = g[:, 0] * dx
        tmp = g[:, 1] * dy
        out += tmp
        np.multiply(g[:, 2], dz, out=tmp)
        out += tmp
        return out

    def lerp(t, a, b):  # b is a fresh temporary: work in place
        b -= a
        b *= t
        b += a
        return b

    x1, y1, z1 = f - dtype(1)
    return lerp(w,
                lerp(v, lerp(u, grad(AA, x, y, z), grad(BA, x1, y, z)),
                     lerp(u, grad(AB, x, y1, z), grad(BB, x1, y1, z))),
                lerp(v, lerp(u, grad(AA + 1, x, y, z1), grad(BA + 1, x1, y, z1)),
                     lerp(u, grad(AB + 1, x, y1, z1), grad(BB + 1, x1, y1, z1))))


@lru_cache(maxsize=256)
def _octave_offset(seed, i):
    """A fixed offset per octave, so octaves (period 256 / 2**i) do not line up."""
    if i == 0:
        out = np.zeros(3)
    else:
        out = np.random.default_rng([int(seed or 0), i]).uniform(0, 256, 3)
    out.setflags(write=False)
    return out


@lru_cache(maxsize=256)
def _octave_drift(seed, i):
    """The direction octave i drifts in as its pattern evolves (a unit vector of its own,
    so the octaves' drifts do not add up to a net flow), times 2**(2i/3): finer eddies
    turn over faster, as in turbulence (Kolmogorov: an eddy of size l turns over in a time
    that goes as l**(2/3), and octave i's cells are 2**-i the size of the first's)."""
    v = np.random.default_rng([int(seed or 0), i, 7]).normal(size=3)
    out = v / np.linalg.norm(v) * 2.0 ** (2 * i / 3)
    out.setflags(write=False)
    return out


def _check_octaves(octaves):
    o = float(octaves)
    if not np.isfinite(o) or o < 1 or o > 24:
        raise ValueError(f"octaves must be between 1 and 24, got {octaves}")
    return o


def octave_sum(points, octaves, seed, dtype, absolute, start=0, stop=None, total=None, drift=0.0):
    """Sum over octaves of noise(2**i p)/2**i (|.| if ``absolute``: ``turbulence``, else
    ``fractal``); a fractional last octave is weighted by its fraction.

    Only octaves ``start`` to ``stop`` (None: the last), added to ``total`` (a sum of the
    octaves before ``start``, updated in place), so a sum taken in parts is the whole one,
    bit for bit. ``drift`` (noise cells): each octave's lattice moves that far along its
    own direction (``_octave_drift``), so the pattern changes without moving as a whole."""
    o = _check_octaves(octaves)
    p = _check_points(points)
    rows = _rows(p)
    n_full = int(np.floor(o))
    frac = o - n_full
    count = n_full + (1 if frac > 0 else 0)
    total = np.zeros(rows.shape[1], dtype=dtype) if total is None else total.reshape(-1)
    for i in range(start, count if stop is None else min(stop, count)):
        s = 2.0 ** i
        n = _octave_rows(rows, i, seed, dtype, drift)
        if absolute:
            n = np.abs(n)
        weight = 1.0 if i < n_full else frac  # a fractional octave fades in: no popping
        total += (weight / s) * n
    return total.reshape(p.shape[:-1])


def _octave_rows(rows, i, seed, dtype, drift):
    """Octave i's noise (unweighted, signed) at axis-major coordinates ``rows`` (3, n)."""
    shift = _octave_offset(seed, i) if not drift else _octave_offset(seed, i) + drift * _octave_drift(seed, i)
    return _noise_rows(rows * 2.0 ** i + shift[:, None], seed, dtype)


def octave_noise(points, i, seed, dtype=np.float64, drift=0.0):
    """The noise of octave ``i`` of ``octave_sum`` at points (..., 3), before its |.| and its
    weight: ``octave_sum``'s term i is weight / 2**i times this (its |.| for turbulence)."""
    p = _check_points(points)
    return _octave_rows(_rows(p), int(i), seed, dtype, drift).reshape(p.shape[:-1])


def octave_weights(octaves):
    """Each octave's weight in ``octave_sum`` (1/2**i, a fractional last octave's scaled by its fraction)."""
    o = _check_octaves(octaves)
    n_full = int(np.floor(o))
    weights = [1.0] * n_full + ([o - n_full] if o > n_full else [])
    return [w / 2.0 ** i for i, w in enumerate(weights)]


def octave_peak(octaves, start=0):
    """A bound on |sum of octaves ``start`` onwards| of turbulence or fractal noise:
    NOISE_PEAK times the sum of their weights 1/2**i (a fractional last octave's scaled)."""
    return NOISE_PEAK * sum(octave_weights(octaves)[start:])


def turbulence(points, octaves=4, seed=0, dtype=np.float64):
    """Perlin's turbulence (paper eq. 3): sum_i |noise(2^i p)| / 2^i, i < octaves.

    A fractional ``octaves`` blends the last octave in, so animating it does not pop.
    """
    return octave_sum(points, octaves, seed, dtype, absolute=True)


def fractal(points, octaves=4, seed=0, dtype=np.float64):
    """Fractal noise: sum_i noise(2^i p) / 2^i (signed), as turbulence without abs."""
    return octave_sum(points, octaves, seed, dtype, absolute=False)


def bozo(points, seed=0, bands=(-0.15, 0.15)):
    """Perlin's (1985) bozo texture: the noise value cut into colour-band indices 0..len(bands)."""
    return np.searchsorted(np.asarray(bands, dtype=np.float64), noise(points, seed))


def hash01(cells, seed=0, k=3):
    """k pseudo-random numbers in [0, 1) per integer lattice cell (..., 3): a splitmix hash."""
    c = np.asarray(cells, dtype=np.int64).astype(np.uint64)
    with np.errstate(over="ignore"):
        x = (c[..., 0] * np.uint64(0x9E3779B97F4A7C15) ^ c[..., 1] * np.uint64(0xC2B2AE3D27D4EB4F)
             ^ c[..., 2] * np.uint64(0x165667B19E3779F9) ^ np.uint64(int(seed) & 0xFFFFFFFF))
        out = []
        for _ in range(k):
            x = x + np.uint64(0x9E3779B97F4A7C15)
            z = x
            z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
            z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
            z = z ^ (z >> np.uint64(31))
            out.append((z >> np.uint64(11)).astype(np.float64) / float(1 << 53))
    return np.stack(out, axis=-1)


def pixel_jitter(pixels, seed):
    """Deterministic per-pixel offsets in [0, 1): an integer hash of (pixel index, seed), for
    ``pixels`` (flat indices), or for pixels 0 .. n - 1 given a count n."""
    idx = np.arange(pixels, dtype=np.uint64) if np.ndim(pixels) == 0 else np.asarray(pixels).astype(np.uint64)
    with np.errstate(over="ignore"):  # wrapping multiplication is the point of the hash
        x = idx + np.uint64(seed % (1 << 32)) * np.uint64(0x9E3779B97F4A7C15)
        x ^= x >> np.uint64(33)
        x *= np.uint64(0xFF51AFD7ED558CCD)
        x ^= x >> np.uint64(33)
        x *= np.uint64(0xC4CEB9FE1A85EC53)
        x ^= x >> np.uint64(33)
    return (x >> np.uint64(11)).astype(np.float64) / float(1 << 53)
