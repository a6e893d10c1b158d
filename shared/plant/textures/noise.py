"""Hash-based value noise and cellular noise, periodic on a whole-cell lattice.

The lattice is indexed modulo its period, so texel column ``size - 1``
continues into column 0 and every texture built from this noise tiles.
"""
from __future__ import annotations

import numpy as np

from shared.plant.textures.texels import _F

_MASK32 = 0xFFFFFFFF


def _check_seed(seed) -> int:
    """Fold any Python int (negative or huge) into 32 bits for the hash."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"seed must be an int, got {seed!r}")
    s = int(seed) % (1 << 64)
    # Mixing the high word in (rather than dropping it) keeps seeds that differ
    # only above bit 31 apart.
    return (s + (s >> 32) * 0x9E3779B1) & _MASK32


def _mix32(h: int) -> int:
    """Murmur3's 32-bit finaliser on a Python int (for the per-layer key)."""
    h &= _MASK32
    h ^= h >> 16
    h = (h * 0x85EBCA6B) & _MASK32
    h ^= h >> 13
    h = (h * 0xC2B2AE35) & _MASK32
    return h ^ (h >> 16)


def _hash_u32(a, b, seed: int, salt: int) -> np.ndarray:
    """Well-mixed uint32 hash of integer arrays ``a`` and ``b`` (broadcast).

    A murmur3-style finaliser: a change in any input flips about half the
    output bits, so neighbouring lattice points are uncorrelated. The key is
    mixed from seed and salt first, so no two (seed, salt) layers are shifted
    copies of each other.
    """
    a = np.atleast_1d(np.asarray(a, dtype=np.int64)).astype(np.uint32)
    b = np.atleast_1d(np.asarray(b, dtype=np.int64)).astype(np.uint32)
    key = np.uint32(_mix32(_mix32(seed + 0x3C6EF372) ^ (salt * 0x165667B1)))
    h = (a * np.uint32(0x8DA6B343) + b * np.uint32(0xD8163841)) ^ key
    h ^= h >> np.uint32(16)
    h *= np.uint32(0x85EBCA6B)
    h ^= h >> np.uint32(13)
    h *= np.uint32(0xC2B2AE35)
    h ^= h >> np.uint32(16)
    return h


def _hash01(a, b, seed: int, salt: int) -> np.ndarray:
    """Uniform floats in [0, 1) from ``_hash_u32``; same broadcast shape."""
    return (_hash_u32(a, b, seed, salt) >> np.uint32(8)).astype(_F) * _F(1.0 / (1 << 24))


def _rand(seed: int, salt: int, n: int) -> np.ndarray:
    """``n`` reproducible uniform floats in [0, 1), shape (n,), for shape parameters."""
    return _hash01(np.arange(n), 0, seed, salt)


def _lattice(period_x: int, period_y: int, seed: int, salt: int,
             before: int = 0, after: int = 0) -> np.ndarray:
    """Random lattice values in [0, 1) for cells ``-before .. period + after - 1``.

    Shape (period_y + before + after, period_x + before + after). The padding
    repeats cells from the other side (wrap-around), so looking up a
    neighbour cell needs no modulo.
    """
    iy, ix = np.mgrid[-before:period_y + after, -before:period_x + after]
    return _hash01(ix % period_x, iy % period_y, seed, salt)


def _wrap(x: np.ndarray, period: int) -> tuple[np.ndarray, np.ndarray]:
    """Integer cell (int32, in [0, period)) and fraction of ``x`` modulo ``period``."""
    x = x - _F(period) * np.floor(x * _F(1.0 / period))
    cell = np.floor(x)
    i = np.minimum(cell.astype(np.int32), period - 1)  # float rounding can give == period
    return i, x - cell  # float32 minus float32: an int32 cell would promote to float64


def _fade(f: np.ndarray) -> np.ndarray:
    """Smoothstep weight: blends lattice values without visible creases."""
    return f * f * (3 - 2 * f)


def value_noise(x: np.ndarray, y: np.ndarray, period_x: int, period_y: int,
                seed: int = 0, salt: int = 0) -> np.ndarray:
    """Smooth value noise in [0, 1], periodic with ``period_x`` / ``period_y``.

    ``x`` and ``y`` are float32 arrays (broadcastable) in lattice-cell units,
    e.g. ``u * period_x``; the result has their broadcast shape. Use this for
    warped coordinates; ``fractal_noise`` is faster on the plain texel grid.
    """
    table = _lattice(period_x, period_y, seed, salt, after=1).ravel()
    ix, fx = _wrap(x, period_x)
    iy, fy = _wrap(y, period_y)
    stride = period_x + 1
    i00 = iy * stride + ix
    a = np.take(table, i00)
    b = np.take(table, i00 + 1)
    c = np.take(table, i00 + stride)
    d = np.take(table, i00 + stride + 1)
    sx = _fade(fx)
    top = a + (b - a) * sx
    bot = c + (d - c) * sx
    return top + (bot - top) * _fade(fy)


def _axis(size: int, period: int, shift: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-texel lattice cell, next cell and blend weight along one axis, each (size,).

    ``shift`` (cells) moves the lattice: value noise is flat at lattice
    points, so octaves that all shared u = 0 would leave a smooth line there.
    """
    t = (np.arange(size, dtype=np.float64) + 0.5) * (period / size) + shift
    i0 = np.floor(t).astype(np.int64)
    w = _fade((t - i0).astype(_F))
    return i0 % period, (i0 + 1) % period, w


def _grid_noise(size: int, cells_x: int, cells_y: int, seed: int, salt: int) -> np.ndarray:
    """One octave of value noise sampled at texel centres, (size, size) in [0, 1].

    Bilinear blending is separable: blend lattice rows once per texel row
    (a small (size, cells_x) array), then gather and blend columns.
    """
    lat = _lattice(cells_x, cells_y, seed, salt)
    shift_x, shift_y = (float(s) for s in _hash01([1, 2], 3, seed, salt))
    y0, y1, wy = _axis(size, cells_y, shift_y)
    rows = lat[y0] + (lat[y1] - lat[y0]) * wy[:, None]
    x0, x1, wx = _axis(size, cells_x, shift_x)
    a = rows[:, x0]
    return a + (rows[:, x1] - a) * wx


def fractal_noise(size: int, cells_x: int, cells_y: int, seed: int = 0, salt: int = 0,
                  octaves: int = 4, gain: float = 0.5) -> np.ndarray:
    """Fractal value noise on the texel grid, (size, size) float32 in [0, 1].

    The base octave has ``cells_x`` x ``cells_y`` cells across the texture and
    each further octave doubles both (a whole number of cells keeps every
    octave, and so the sum, periodic in u and v). Octaves finer than a texel
    are skipped: they would only add aliasing.
    """
    total = np.zeros((size, size), _F)
    amp, norm = 1.0, 0.0
    for o in range(octaves):
        if o and min(cells_x, cells_y) << o > size:
            break
        cx, cy = min(cells_x << o, size), min(cells_y << o, size)
        total += _F(amp) * _grid_noise(size, cx, cy, seed, salt * 31 + o)
        norm += amp
        amp *= gain
    return total * _F(1.0 / norm)


def _voronoi(x: np.ndarray, y: np.ndarray, period_x: int, period_y: int,
             seed: int, salt: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Periodic cellular noise: (F1, F2, cell value), each of x's shape.

    ``x``, ``y`` float32 in cell units; one jittered feature point per cell.
    F1/F2 are the distances (cell units) to the nearest and second nearest
    points, so ``F2 - F1`` is ~0 on the borders between cells. The cell value
    is a random number in [0, 1) per cell, for colouring whole cells.
    """
    stride = period_x + 2
    # Tables padded by one cell each side (wrapped) so neighbours need no
    # modulo; jitter kept to [0.1, 0.9] of the cell so a 3x3 search is exact enough.
    jx = _lattice(period_x, period_y, seed, salt, before=1, after=1).ravel() * _F(0.8) + _F(0.1)
    jy = _lattice(period_x, period_y, seed, salt + 1, before=1, after=1).ravel() * _F(0.8) + _F(0.1)
    ix, fx = _wrap(x, period_x)
    iy, fy = _wrap(y, period_y)
    base = (iy + 1) * stride + (ix + 1)
    shape = fx.shape
    f1 = np.full(shape, 9.0, _F)   # squared distances until the end
    f2 = np.full(shape, 9.0, _F)
    nearest = base.copy()
    # This is the hottest loop in the module: in-place operations on reused
    # buffers save about a quarter of its time over fresh temporaries.
    cell, step = np.empty_like(base), np.empty_like(base)
    dx, dy, tmp = np.empty(shape, _F), np.empty(shape, _F), np.empty(shape, _F)
    closer = np.empty(shape, bool)
    for oy in (-1, 0, 1):
        ty = jy + _F(oy)
        for ox in (-1, 0, 1):
            tx = jx + _F(ox)
            np.add(base, oy * stride + ox, out=cell)
            np.take(tx, cell, out=dx)
            dx -= fx
            dx *= dx
            np.take(ty, cell, out=dy)
            dy -= fy
            dy *= dy
            dx += dy
            np.less(dx, f1, out=closer)
            np.subtract(cell, nearest, out=step)
            step *= closer
            nearest += step
            np.maximum(f1, dx, out=tmp)
            np.minimum(f2, tmp, out=f2)
            np.minimum(f1, dx, out=f1)
    value = np.take(_lattice(period_x, period_y, seed, salt + 2, before=1, after=1).ravel(), nearest)
    return np.sqrt(f1), np.sqrt(f2), value
