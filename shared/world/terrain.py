"""Procedural terrain: fractal gradient noise from integer hashes of the seed.

Nothing here keeps state: every value is a pure function of the world seed
and the coordinates, so the server and any number of clients agree on the
ground without ever storing it.

Y is up; the ground plane is (x, z) in metres.

:func:`hash_ints`, :func:`to_unit` and :func:`fbm` are the hash and noise
primitives that :mod:`shared.world.placement` builds on as well.

Height model: ``h(x, z) = amplitude * sqrt(2) * sum_o gain**o * n(x * f_o, z * f_o)
/ sum_o gain**o`` with 2D Perlin gradient noise ``n`` (quintic fade, 8
gradient directions, |n| <= sqrt(2)/2) and ``f_o = lacunarity**o / wavelength``,
so ``|h| <= amplitude``. The gradient is evaluated analytically, so normals and
slopes are exact derivatives of the noise, not finite differences. Lattice
indices and cell fractions are float64 (exact at 1e9 m); the interpolation
runs in float32, which leaves micrometre-level noise on the heights.
"""
from __future__ import annotations

import hashlib
import struct
from functools import lru_cache

import numpy as np

from shared.world.spec import MAX_ABS_COORD

__all__ = [
    "hash_ints",
    "derive_key",
    "to_unit",
    "fbm",
    "height",
    "height_and_gradient",
    "normal",
    "slope_deg",
    "terrain_tile_mesh",
    "terrain_key",
]

_MASK64 = (1 << 64) - 1
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_S30, _S27, _S31 = np.uint64(30), np.uint64(27), np.uint64(31)
_S11 = np.uint64(11)

# Gradient directions of the Perlin lattice: 8 unit vectors (axes and diagonals)
# avoid trig per lattice point and keep the noise isotropic enough for terrain.
_D = np.sqrt(0.5)
_GRAD = np.array([[1, 0], [-1, 0], [0, 1], [0, -1], [_D, _D], [-_D, _D], [_D, -_D], [-_D, -_D]])
# float32 interpolation: twice the SIMD width, and its ~1e-7 relative error is
# micrometres of height; lattice indices and cell fractions stay float64.
_GX = np.ascontiguousarray(_GRAD[:, 0], dtype=np.float32)
_GZ = np.ascontiguousarray(_GRAD[:, 1], dtype=np.float32)


def _mix_py(h: int) -> int:
    """splitmix64 finaliser on a Python int (for scalar keys, no overflow warnings)."""
    h &= _MASK64
    h = ((h ^ (h >> 30)) * 0xBF58476D1CE4E5B9) & _MASK64
    h = ((h ^ (h >> 27)) * 0x94D049BB133111EB) & _MASK64
    return h ^ (h >> 31)


def derive_key(*parts: int | float | str) -> int:
    """A 64-bit key from a sequence of ints, floats (by their IEEE bits) or strings.

    Used to give every purpose (terrain octave, species, mask) its own
    independent hash stream from the one world seed.
    """
    h = 0x243F6A8885A308D3
    for p in parts:
        if isinstance(p, bool) or not isinstance(p, (int, float, str, np.integer, np.floating)):
            raise ValueError(f"derive_key: unsupported part {p!r}")
        if isinstance(p, str):
            v = int.from_bytes(hashlib.blake2b(p.encode("utf-8"), digest_size=8).digest(), "little")
        elif isinstance(p, (float, np.floating)):
            v = struct.unpack("<Q", struct.pack("<d", float(p) + 0.0))[0]  # +0.0: -0.0 == 0.0
        else:
            v = int(p) & _MASK64
        h = _mix_py(h ^ _mix_py(v + 0x9E3779B97F4A7C15))
    return h


def _mix(h: np.ndarray) -> np.ndarray:
    """splitmix64 finaliser, in place on a uint64 array (wraps silently)."""
    h ^= h >> _S30
    h *= _M1
    h ^= h >> _S27
    h *= _M2
    h ^= h >> _S31
    return h


def hash_ints(key: int, *ints: np.ndarray) -> np.ndarray:
    """64-bit hash of ``key`` and integer arrays (broadcast together).

    key: Python int in [0, 2**64). ints: integer arrays of any broadcastable
    shapes (negative values are fine: they wrap to uint64). Returns a uint64
    array of the broadcast shape (at least 1-d, so numpy never warns about
    scalar overflow). Each input goes through a full splitmix64 round, so
    neighbouring integers give unrelated hashes. Each round runs at the shape
    broadcast so far, so hashing a grid from its row and column indices costs
    one full-size round, not two.
    """
    if not ints:
        raise ValueError("hash_ints needs at least one integer array")
    arrs = [np.atleast_1d(np.asarray(v)) for v in ints]
    for a in arrs:
        if a.dtype.kind not in "iu":
            raise ValueError(f"hash_ints: integer arrays required, got dtype {a.dtype}")
    h = _mix(arrs[0].astype(np.uint64) * _GOLDEN ^ np.uint64(key & _MASK64))
    for a in arrs[1:]:
        h = _mix(h ^ a.astype(np.uint64) * _GOLDEN)
    return h


def to_unit(h: np.ndarray) -> np.ndarray:
    """uint64 hashes -> float64 uniforms in [0, 1) from the top 53 bits."""
    return (h >> _S11).astype(np.float64) * (1.0 / 9007199254740992.0)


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
        g = (_mix(hx ^ (iz + dz).astype(np.uint64) * _GOLDEN) >> np.uint64(61)).astype(np.intp)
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


def terrain_key(world) -> int:
    """Hash key of the terrain noise of ``world`` (a WorldSpec)."""
    return derive_key(world.seed, "terrain")


def height_and_gradient(world, x, z):
    """Heights and their gradients: (h, dh/dx, dh/dz), each of the broadcast shape of x, z."""
    t = world.terrain
    if t.amplitude == 0.0:
        x, z = np.broadcast_arrays(np.asarray(x, dtype=np.float64), np.asarray(z, dtype=np.float64))
        zero = np.zeros(x.shape)
        return zero, zero.copy(), zero.copy()
    n, gx, gz = fbm(terrain_key(world), x, z, t.wavelength, t.octaves, t.lacunarity, t.gain, grad=True)
    a = t.amplitude
    return n * a, gx * a, gz * a


def height(world, x, z) -> np.ndarray:
    """Terrain height (metres, float64) at x, z (arrays broadcast together; result has their shape)."""
    t = world.terrain
    if t.amplitude == 0.0:
        x, z = np.broadcast_arrays(np.asarray(x, dtype=np.float64), np.asarray(z, dtype=np.float64))
        return np.zeros(x.shape)
    return t.amplitude * fbm(terrain_key(world), x, z, t.wavelength, t.octaves, t.lacunarity, t.gain)


def _normal_from_gradient(gx, gz):
    n = np.stack([-gx, np.ones_like(gx), -gz], axis=-1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def normal(world, x, z) -> np.ndarray:
    """Unit terrain normals, shape (..., 3) for x, z of broadcast shape (...); +Y up."""
    _, gx, gz = height_and_gradient(world, x, z)
    return _normal_from_gradient(gx, gz)


def slope_deg(world, x, z) -> np.ndarray:
    """Terrain slope in degrees (0 = flat) at x, z (broadcast shape)."""
    _, gx, gz = height_and_gradient(world, x, z)
    return np.degrees(np.arctan(np.hypot(gx, gz)))


def terrain_tile_mesh(world, tx: int, tz: int, level: int = 0, resolution: int = 32):
    """Grid mesh of one terrain tile.

    The level-``level`` tile (tx, tz) covers 2**level base tiles per side:
    x in [tx * S, (tx + 1) * S), S = world.tile_size * 2**level, z likewise.
    Returns (positions (V, 3) float32, normals (V, 3) float32, triangles (T, 3)
    uint32) with V = (resolution + 1)**2 vertices in rows of constant z
    (index = iz * (resolution + 1) + ix) and T = 2 * resolution**2 triangles,
    counter-clockwise seen from above (+Y), so face normals point up.
    Edge vertices lie exactly on the tile border, so neighbouring tiles of the
    same resolution share them bit for bit.
    """
    for name, v in (("tx", tx), ("tz", tz), ("level", level), ("resolution", resolution)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
            raise ValueError(f"terrain_tile_mesh: {name} must be an integer, got {v!r}")
    if not 0 <= level <= 20:
        raise ValueError(f"terrain_tile_mesh: level must be in [0, 20], got {level}")
    if not 1 <= resolution <= 4096:
        raise ValueError(f"terrain_tile_mesh: resolution must be in [1, 4096], got {resolution}")
    size = world.tile_size * (2 ** level)
    if max(abs(tx), abs(tx + 1), abs(tz), abs(tz + 1)) * size > MAX_ABS_COORD:
        raise ValueError(f"terrain_tile_mesh: tile ({tx}, {tz}) at level {level} lies beyond "
                         f"+-{MAX_ABS_COORD:g} m")
    # Vertex coordinates from integer steps so shared edges are bit-identical.
    steps = np.arange(resolution + 1)
    xs = (tx * resolution + steps) * (size / resolution)
    zs = (tz * resolution + steps) * (size / resolution)
    gx_, gz_ = np.meshgrid(xs, zs)  # (R+1, R+1), rows of constant z
    h, dx, dz = height_and_gradient(world, gx_, gz_)
    positions = np.stack([gx_, h, gz_], axis=-1).reshape(-1, 3).astype(np.float32)
    normals = _normal_from_gradient(dx, dz).reshape(-1, 3).astype(np.float32)
    r1 = resolution + 1
    i = np.arange(resolution)
    ii, kk = np.meshgrid(i, i)  # ii: x step, kk: z step
    v00 = (kk * r1 + ii).ravel()
    v10 = v00 + 1          # +x
    v01 = v00 + r1         # +z
    v11 = v01 + 1
    # (p, p + z, p + x) is counter-clockwise seen from +Y: (z x x) points up.
    tri = np.stack([np.stack([v00, v01, v10], -1), np.stack([v10, v01, v11], -1)], axis=1)
    return positions, normals, tri.reshape(-1, 3).astype(np.uint32)
