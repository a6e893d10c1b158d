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
_S61 = np.uint64(61)     # the top 3 bits of a lattice hash pick its gradient
_TABLE = 4096            # lattice points worth hashing once per call rather than per corner
_POINTS = 10000          # points x octaves worth evaluating in one pass (measured)
# Least points per span of many: 52,000 points of an endless block ran 1.7
# times faster in 3 spans than whole, their temporaries in the caches (measured).
_SPAN = 16384


def _fade(t):
    """t**3 (t (6 t - 15) + 10), as ((t t) t) ((t (t 6 - 15)) + 10), in place on two buffers."""
    a = t * t
    a *= t
    b = t * np.float32(6)
    b -= np.float32(15)
    b *= t
    b += np.float32(10)
    a *= b
    return a


def _dfade(t):
    return np.float32(30) * t * t * (t * (t - np.float32(2)) + np.float32(1))


def _corner_gradients(key: int, ix: np.ndarray, iz: np.ndarray, ax: int, az: int, w: int, hgt: int) -> np.ndarray:
    """(8, N) gradients (x, z) of the corners 00, 10, 01, 11 of lattice cells
    (ix, iz), which lie in the w - 1 by hgt - 1 cells from (ax, az).

    The hash of a lattice point is hash_ints(key, i, k) on either path below
    and in :func:`_octave_corners`, so values never depend on which other
    points are evaluated with them.
    """
    n = ix.shape[0]
    if w * hgt <= max(_TABLE, n):
        # Points of a tile share few lattice points: hash those once and gather.
        lx = np.arange(ax, ax + w, dtype=np.int64)
        lz = np.arange(az, az + hgt, dtype=np.int64)
        g = (hash_ints(key, lx[None, :], lz[:, None]) >> _S61).astype(np.intp)
        gx, gz = _GX[g], _GZ[g]
        table = np.stack([gx[:-1, :-1], gz[:-1, :-1], gx[:-1, 1:], gz[:-1, 1:],
                          gx[1:, :-1], gz[1:, :-1], gx[1:, 1:], gz[1:, 1:]]).reshape(8, -1)
        return np.take(table, (iz - az) * (w - 1) + (ix - ax), axis=1)
    out = np.empty((8, n), np.float32)
    hx0 = hash_ints(key, ix)
    hx1 = hash_ints(key, ix + 1)
    for k, (hx, dz) in enumerate(((hx0, 0), (hx1, 0), (hx0, 1), (hx1, 1))):
        g = (mix64(hx ^ (iz + dz).astype(np.uint64) * GOLDEN) >> _S61).astype(np.intp)
        out[2 * k] = _GX[g]
        out[2 * k + 1] = _GZ[g]
    return out


def _octave_corners(keys: tuple[int, ...], ix: np.ndarray, iz: np.ndarray,
                    lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(8, O, N) corner gradients, as :func:`_corner_gradients` of each octave
    row of ix, iz ((O, N) lattice cells, octave o hashed under keys[o]);
    lo, hi: (2, O) int64, the least and greatest cell (x, z) of each row.

    Where every octave's points share few lattice points (a tile's), the
    lattice points of all octaves are hashed in one call and gathered in one:
    the same values with a handful of numpy calls instead of a dozen per octave.
    """
    o, n = ix.shape
    ax, az = lo
    w, hgt = hi[0] - ax + 2, hi[1] - az + 2
    if o == 1:
        return _corner_gradients(keys[0], ix[0], iz[0], int(ax[0]), int(az[0]), int(w[0]), int(hgt[0]))[:, None, :]
    sizes = w * hgt
    if int(sizes.max()) > max(_TABLE, n):
        return np.stack([_corner_gradients(k, ix[r], iz[r], int(ax[r]), int(az[r]), int(w[r]), int(hgt[r]))
                         for r, k in enumerate(keys)], axis=1)
    # Lattice points of every octave's box, flat, rows of z, one box after another.
    base = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    total = int(sizes.sum())
    r = np.repeat(np.arange(o), sizes)
    local = np.arange(total) - base[r]
    lx = ax[r] + local % w[r]
    lz = az[r] + local // w[r]
    g = (hash_ints(np.repeat(np.array(keys, np.uint64), sizes), lx, lz) >> _S61).astype(np.intp)
    # Per lattice point, the gradients of the cell it is corner 00 of (rows
    # 00x, 00z, 10x, 10z, 01x, 01z, 11x, 11z); a box's last row and column are
    # never a cell's corner 00, so their clipped entries are never read.
    step = np.stack([np.zeros(o, np.int64), np.ones(o, np.int64), w, w + 1])[:, r]
    c = np.minimum(np.arange(total) + step, total - 1)
    gx, gz = _GX[g[c]], _GZ[g[c]]                                        # (4, L)
    table = np.stack([gx, gz], axis=1).reshape(8, total)
    f = (iz - az[:, None]) * w[:, None] + (ix - ax[:, None]) + base[:, None]
    return np.take(table, f.reshape(-1), axis=1).reshape(8, o, n)


def _perlin(keys: tuple[int, ...], x: np.ndarray, z: np.ndarray, grad: bool, lo: np.ndarray, hi: np.ndarray):
    """2D gradient noise of each octave row: x, z (O, N) float64 lattice
    coordinates, row o hashed under keys[o]; lo, hi: (2, O), the least and
    greatest x and z of each row.

    Returns n (O, N) float32, or (n, dn/dx, dn/dz) when ``grad``; |n| <= sqrt(2)/2.
    """
    fx0 = np.floor(x)
    fz0 = np.floor(z)
    fx = (x - fx0).astype(np.float32)
    fz = (z - fz0).astype(np.float32)
    corners = _octave_corners(keys, fx0.astype(np.int64), fz0.astype(np.int64),
                              np.floor(lo).astype(np.int64), np.floor(hi).astype(np.int64))
    g00x, g00z, g10x, g10z, g01x, g01z, g11x, g11z = corners
    fx1 = fx - np.float32(1)
    fz1 = fz - np.float32(1)
    u = _fade(fx)
    v = _fade(fz)
    if not grad:
        # The operations of the gradient path below, in place on the freshly
        # gathered corners: no temporaries, the same float32 results.
        for cx, cz, px, pz in ((g00x, g00z, fx, fz), (g10x, g10z, fx1, fz), (g01x, g01z, fx, fz1), (g11x, g11z, fx1, fz1)):
            cx *= px
            cz *= pz
            cx += cz
        n00, n10, n01, n11 = g00x, g10x, g01x, g11x
        n10 -= n00        # d10
        n10 *= u
        n10 += n00        # a
        n11 -= n01        # d11
        n11 *= u
        n11 += n01        # b
        n11 -= n10        # b - a
        n11 *= v
        n11 += n10        # n
        return n11
    n00 = g00x * fx + g00z * fz
    n10 = g10x * fx1 + g10z * fz
    n01 = g01x * fx + g01z * fz1
    n11 = g11x * fx1 + g11z * fz1
    d10 = n10 - n00
    d11 = n11 - n01
    a = n00 + u * d10
    b = n01 + u * d11
    ba = b - a
    n = a + v * ba
    du = _dfade(fx)
    dv = _dfade(fz)
    # d/dx of the bilinear blend of the four corner planes.
    ax = g00x + u * (g10x - g00x) + du * d10
    bx = g01x + u * (g11x - g01x) + du * d11
    az = g00z + u * (g10z - g00z)
    bz = g01z + u * (g11z - g01z)
    dnx = ax + v * (bx - ax)
    dnz = az + v * (bz - az) + dv * ba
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
    keys = _octave_keys(key, int(octaves))
    amps, freqs = [], []
    amp, freq = 1.0, 1.0 / wavelength
    for _ in keys:
        amps.append(amp)
        freqs.append(freq)
        amp *= gain
        freq *= lacunarity
    total = np.zeros(x.shape)
    gx = np.zeros(x.shape) if grad else None
    gz = np.zeros(x.shape) if grad else None
    # Few points (a tree rule's in a tile): all octaves in one pass, which
    # saves the per-call overhead of a dozen numpy calls per octave; many
    # points: one octave at a time, over spans of points, so that the
    # temporaries stay small enough for the caches. Each point's value comes
    # from the same float operations.
    n = x.shape[0]
    if len(keys) * n <= _POINTS:
        groups, spans = [range(len(keys))], [slice(0, n)]
    else:
        groups = [range(o, o + 1) for o in range(len(keys))]
        k = max(1, n // _SPAN)  # equal spans of at least _SPAN: a short one costs its calls for little work
        spans = [slice(n * j // k, n * (j + 1) // k) for j in range(k)]
    for span in spans:
        xs, zs = x[span], z[span]
        # The lattice bounds of every octave from the points' bounds, read
        # once: x * f and floor are monotonic, so floor(min(x) * f) is the least cell.
        lo, hi = np.array([[xs.min()], [zs.min()]]), np.array([[xs.max()], [zs.max()]])
        for group in groups:
            f = freqs[group[0]] if len(group) == 1 else np.array([freqs[o] for o in group])[:, None]
            fr = np.array([freqs[o] for o in group])
            res = _perlin(tuple(keys[o] for o in group), xs[None, :] * f, zs[None, :] * f, grad, lo * fr, hi * fr)
            for row, o in enumerate(group):
                total[span] += amps[o] * (res[0][row] if grad else res[row])
                if grad:
                    gx[span] += (amps[o] * freqs[o]) * res[1][row]
                    gz[span] += (amps[o] * freqs[o]) * res[2][row]
    s = np.sqrt(2.0) / sum(amps)  # |perlin| <= sqrt(2)/2, so the sum stays in [-1, 1]
    if not grad:
        return (total * s).reshape(shape)
    return (total * s).reshape(shape), (gx * s).reshape(shape), (gz * s).reshape(shape)
