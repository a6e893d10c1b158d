"""Fractal gradient noise from integer hashes of a key.

``fbm(x, z) = sqrt(2) * sum_o gain**o * n_o(x * f_o, z * f_o) / sum_o gain**o``
with ``f_o = lacunarity**o / wavelength`` and 2D Perlin gradient noise ``n_o``
(quintic fade, 8 gradient directions, |n| <= sqrt(2)/2), each octave hashed
with its own key, so ``|fbm| <= 1``. It is a pure function of the key and the
positions, and its gradient is evaluated analytically, so callers get exact
derivatives, not finite differences. Lattice indices and cell fractions are
float64 (exact at 1e9 m); the interpolation runs in float32 (relative error
about 1e-7). The octaves run as one compiled loop over the points
(:mod:`shared.world.jit`), with the float32 and float64 operations of the
formula in its order, so values are the same on every machine.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from shared.world.hashing import GOLDEN, derive_key, hash1, mix1
from shared.world.jit import kernel

__all__ = ["fbm"]

# Gradient directions of the Perlin lattice: 8 unit vectors (axes and diagonals)
# avoid trig per lattice point and keep the noise isotropic enough for terrain.
_D = np.sqrt(0.5)
_GRAD = np.array([[1, 0], [-1, 0], [0, 1], [0, -1], [_D, _D], [-_D, _D], [_D, -_D], [-_D, -_D]])
# float32 interpolation: twice the SIMD width, and its ~1e-7 relative error is
# micrometres of height; lattice indices and cell fractions stay float64.
_GX = np.ascontiguousarray(_GRAD[:, 0], dtype=np.float32)
_GZ = np.ascontiguousarray(_GRAD[:, 1], dtype=np.float32)
_S61 = np.uint64(61)     # the top 3 bits of a lattice hash pick its gradient
_TABLE = 4096            # lattice points worth hashing once per octave rather than per corner
# float32 constants: a Python float would promote the kernels' float32 maths to float64.
_F1, _F2, _F6, _F10, _F15, _F30 = (np.float32(v) for v in (1, 2, 6, 10, 15, 30))


@kernel
def _fade(t):
    """t**3 (t (6 t - 15) + 10), as ((t t) t) ((t (t 6 - 15)) + 10), float32."""
    return ((t * t) * t) * (((t * _F6 - _F15) * t) + _F10)


@kernel
def _dfade(t):
    return ((_F30 * t) * t) * (t * (t - _F2) + _F1)


@kernel
def _lattice(key, ax, az, w, hgt):
    """(hgt, w) uint8 gradient indices of the lattice points from (ax, az):
    hash_ints(key, i, k) >> 61, its first round once per column."""
    table = np.empty((hgt, w), np.uint8)
    for j in range(w):
        hx = hash1(key, ax + j)
        for i in range(hgt):
            table[i, j] = np.uint8(mix1(hx ^ np.uint64(az + i) * GOLDEN) >> _S61)
    return table


@kernel
def _octaves(keys, freqs, amps, damps, scale, x, z, grad, total, gx, gz):
    """fbm of the points x, z ((N,) float64) into total, gx, gz ((N,) float64, zeros).

    keys (O,) uint64, freqs (O,) float64 per octave; amps, damps (O,)
    float32: each octave's noise enters the sum as float32(amp * n), its
    gradient as float32(amp * freq * dn), then float64; the sum is scaled
    by ``scale`` last. A lattice point's gradient is hash_ints(key, i, k) >> 61
    whether it is read from a table of the octave's lattice box (points
    sharing few lattice points: a tile's) or hashed per corner (scattered
    points), so a value never depends on the other points.
    """
    n = x.shape[0]
    xmin, xmax, zmin, zmax = x.min(), x.max(), z.min(), z.max()
    for o in range(keys.shape[0]):
        key, f = keys[o], freqs[o]
        # x * f and floor are monotonic: floor(min(x) * f) is the least cell.
        ax, az = np.int64(np.floor(xmin * f)), np.int64(np.floor(zmin * f))
        w, hgt = np.int64(np.floor(xmax * f)) - ax + 2, np.int64(np.floor(zmax * f)) - az + 2
        tabled = float(w) * float(hgt) <= max(_TABLE, n)
        table = _lattice(key, ax, az, w, hgt) if tabled else np.empty((1, 1), np.uint8)
        amp, damp = amps[o], damps[o]
        for p in range(n):
            px, pz = x[p] * f, z[p] * f
            fx0, fz0 = np.floor(px), np.floor(pz)
            fx, fz = np.float32(px - fx0), np.float32(pz - fz0)
            ix, iz = np.int64(fx0), np.int64(fz0)
            if tabled:
                i, k = ix - ax, iz - az
                g00, g10, g01, g11 = table[k, i], table[k, i + 1], table[k + 1, i], table[k + 1, i + 1]
            else:
                hx0, hx1 = hash1(key, ix), hash1(key, ix + 1)
                k0, k1 = np.uint64(iz) * GOLDEN, np.uint64(iz + 1) * GOLDEN
                g00, g10 = mix1(hx0 ^ k0) >> _S61, mix1(hx1 ^ k0) >> _S61
                g01, g11 = mix1(hx0 ^ k1) >> _S61, mix1(hx1 ^ k1) >> _S61
            g00x, g00z, g10x, g10z = _GX[g00], _GZ[g00], _GX[g10], _GZ[g10]
            g01x, g01z, g11x, g11z = _GX[g01], _GZ[g01], _GX[g11], _GZ[g11]
            fx1, fz1 = fx - _F1, fz - _F1
            u, v = _fade(fx), _fade(fz)
            n00 = g00x * fx + g00z * fz
            n10 = g10x * fx1 + g10z * fz
            n01 = g01x * fx + g01z * fz1
            n11 = g11x * fx1 + g11z * fz1
            d10, d11 = n10 - n00, n11 - n01
            a = n00 + u * d10
            ba = (n01 + u * d11) - a
            total[p] += amp * (a + v * ba)
            if grad:
                du, dv = _dfade(fx), _dfade(fz)
                # d/dx of the bilinear blend of the four corner planes.
                ex = g00x + u * (g10x - g00x) + du * d10
                bx = g01x + u * (g11x - g01x) + du * d11
                ez = g00z + u * (g10z - g00z)
                bz = g01z + u * (g11z - g01z)
                gx[p] += damp * (ex + v * (bx - ex))
                gz[p] += damp * (ez + v * (bz - ez) + dv * ba)
    for p in range(n):
        total[p] *= scale
        if grad:
            gx[p] *= scale
            gz[p] *= scale


@lru_cache(maxsize=256)
def _octave_keys(key: int, octaves: int) -> tuple[int, ...]:
    return tuple(derive_key(key, o) for o in range(octaves))


def fbm(key: int, x, z, wavelength: float, octaves: int = 1, lacunarity: float = 2.0,
        gain: float = 0.5, grad: bool = False):
    """Fractal gradient noise in [-1, 1] at world positions x, z (metres).

    x, z: float arrays broadcast together, shape S. wavelength: metres of the
    first octave. Returns an array of shape S, or (n, dn/dx, dn/dz) with
    gradients per metre when ``grad``. Each octave hashes with its own key.
    """
    if not (np.isfinite(wavelength) and wavelength > 0):
        raise ValueError(f"fbm: wavelength must be a positive finite number, got {wavelength!r}")
    if int(octaves) != octaves or octaves < 1:
        raise ValueError(f"fbm: octaves must be a positive integer, got {octaves!r}")
    x, z = np.broadcast_arrays(np.asarray(x, dtype=np.float64), np.asarray(z, dtype=np.float64))
    shape = x.shape
    x = x.ravel()
    z = z.ravel()
    if x.size == 0:
        e = np.zeros(shape)
        return e if not grad else (e, e.copy(), e.copy())
    keys = _octave_keys(key, int(octaves))
    amps, freqs = [], []
    amp, freq = 1.0, 1.0 / wavelength
    for _ in keys:
        amps.append(amp)
        freqs.append(freq)
        amp *= gain
        freq *= lacunarity
    total, gx, gz = np.zeros(x.shape), np.zeros(x.shape if grad else 0), np.zeros(x.shape if grad else 0)
    s = np.sqrt(2.0) / sum(amps)  # |perlin| <= sqrt(2)/2, so the sum stays in [-1, 1]
    _octaves(np.array(keys, np.uint64), np.array(freqs), np.array(amps, np.float32),
             np.array([a * f for a, f in zip(amps, freqs)], np.float32), s, x, z, grad, total, gx, gz)
    if not grad:
        return total.reshape(shape)
    return total.reshape(shape), gx.reshape(shape), gz.reshape(shape)
