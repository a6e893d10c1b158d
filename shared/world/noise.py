"""Fractal gradient noise from integer hashes of a key.

``fbm(x, z) = sqrt(2) * sum_o gain**o * n_o(x * f_o, z * f_o) / sum_o gain**o``
with ``f_o = lacunarity**o / wavelength`` and 2D Perlin gradient noise ``n_o``
(quintic fade, 8 gradient directions, |n| <= sqrt(2)/2), each octave hashed
with its own key, so ``|fbm| <= 1``. It is a pure function of the key and the
positions, and its gradient is evaluated analytically, so callers get exact
derivatives, not finite differences. Lattice indices and cell fractions are
float64 (exact at 1e9 m); the interpolation runs in float32 (relative error
about 1e-7).
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from shared.world.hashing import GOLDEN, derive_key, hash_ints, mix64

__all__ = ["fbm"]

# Gradient directions of the Perlin lattice: 8 unit vectors (axes and diagonals)
# avoid trig per lattice point and keep the noise isotropic enough for terrain.
_D = np.sqrt(0.5)
_GRAD = np.array([[1, 0], [-1, 0], [0, 1], [0, -1], [_D, _D], [-_D, _D], [_D, -_D], [-_D, -_D]])
# float32 interpolation: twice the SIMD width, and its ~1e-7 relative error is
# micrometres of height; lattice indices and cell fractions stay float64.
_GX = np.ascontiguousarray(_GRAD[:, 0], dtype=np.float32)
_GZ = np.ascontiguousarray(_GRAD[:, 1], dtype=np.float32)


def _fade(t):
    return t * t * t * (t * (t * np.float32(6) - np.float32(15)) + np.float32(10))


def _dfade(t):
    return np.float32(30) * t * t * (t * (t - np.float32(2)) + np.float32(1))


def _corner_gradients(key: int, ix: np.ndarray, iz: np.ndarray) -> np.ndarray:
    """(8, N) gradients (x, z) of the corners 00, 10, 01, 11 of lattice cells (ix, iz).

    The hash of a lattice point is hash_ints(key, i, k) on either path below,
    so values never depend on which other points are evaluated with them.
    """
    n = ix.shape[0]
    ax, az = int(ix.min()), int(iz.min())
    w, hgt = int(ix.max()) - ax + 2, int(iz.max()) - az + 2
    if w * hgt <= max(4096, n):
        # Points of a tile share few lattice points: hash those once and gather.
        lx = np.arange(ax, ax + w, dtype=np.int64)
        lz = np.arange(az, az + hgt, dtype=np.int64)
        g = (hash_ints(key, lx[None, :], lz[:, None]) >> np.uint64(61)).astype(np.intp)
        gx, gz = _GX[g], _GZ[g]
        table = np.stack([gx[:-1, :-1], gz[:-1, :-1], gx[:-1, 1:], gz[:-1, 1:],
                          gx[1:, :-1], gz[1:, :-1], gx[1:, 1:], gz[1:, 1:]]).reshape(8, -1)
        return np.take(table, (iz - az) * (w - 1) + (ix - ax), axis=1)
    out = np.empty((8, n), np.float32)
    hx0 = hash_ints(key, ix)
    hx1 = hash_ints(key, ix + 1)
    for k, (hx, dz) in enumerate(((hx0, 0), (hx1, 0), (hx0, 1), (hx1, 1))):
        g = (mix64(hx ^ (iz + dz).astype(np.uint64) * GOLDEN) >> np.uint64(61)).astype(np.intp)
        out[2 * k] = _GX[g]
        out[2 * k + 1] = _GZ[g]
    return out


def _perlin(key: int, x: np.ndarray, z: np.ndarray, grad: bool):
    """2D gradient noise at lattice coordinates x, z (1-d float64 arrays, N >= 1).

    Returns n, or (n, dn/dx, dn/dz) when ``grad``; |n| <= sqrt(2)/2.
    """
    fx0 = np.floor(x)
    fz0 = np.floor(z)
    fx = (x - fx0).astype(np.float32)
    fz = (z - fz0).astype(np.float32)
    g00x, g00z, g10x, g10z, g01x, g01z, g11x, g11z = _corner_gradients(
        key, fx0.astype(np.int64), fz0.astype(np.int64))
    fx1 = fx - np.float32(1)
    fz1 = fz - np.float32(1)
    n00 = g00x * fx + g00z * fz
    n10 = g10x * fx1 + g10z * fz
    n01 = g01x * fx + g01z * fz1
    n11 = g11x * fx1 + g11z * fz1
    u = _fade(fx)
    v = _fade(fz)
    a = n00 + u * (n10 - n00)
    b = n01 + u * (n11 - n01)
    n = a + v * (b - a)
    if not grad:
        return n
    du = _dfade(fx)
    dv = _dfade(fz)
    # d/dx of the bilinear blend of the four corner planes.
    ax = g00x + u * (g10x - g00x) + du * (n10 - n00)
    bx = g01x + u * (g11x - g01x) + du * (n11 - n01)
    az = g00z + u * (g10z - g00z)
    bz = g01z + u * (g11z - g01z)
    dnx = ax + v * (bx - ax)
    dnz = az + v * (bz - az) + dv * (b - a)
    return n, dnx, dnz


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
    total = np.zeros(x.shape)
    gx = np.zeros(x.shape) if grad else None
    gz = np.zeros(x.shape) if grad else None
    norm = 0.0
    amp = 1.0
    freq = 1.0 / wavelength
    for o, k in enumerate(_octave_keys(key, int(octaves))):
        if grad:
            n, dx, dz = _perlin(k, x * freq, z * freq, True)
            gx += (amp * freq) * dx
            gz += (amp * freq) * dz
        else:
            n = _perlin(k, x * freq, z * freq, False)
        total += amp * n
        norm += amp
        amp *= gain
        freq *= lacunarity
    s = np.sqrt(2.0) / norm  # |perlin| <= sqrt(2)/2, so the sum stays in [-1, 1]
    if not grad:
        return (total * s).reshape(shape)
    return (total * s).reshape(shape), (gx * s).reshape(shape), (gz * s).reshape(shape)
