"""Procedural bark and leaf textures for the plant models (pure numpy, no files).

Every texture is an RGBA ``uint8`` array of shape ``(size, size, 4)``; ``size``
is a power of two, at least 8 (default 256). The same ``seed`` always gives the
same bytes; a different seed gives a different texture of the same kind.

Texture space
-------------
Array element ``[row, col]`` is the texel at ``u = (col + 0.5) / size`` and
``v = (row + 0.5) / size``: rows are stored in the order ``glTexImage2D`` reads
them, so row 0 is ``v = 0``. (Viewed as a PNG, row 0 is the *top* of the image,
so leaves appear upside down there; ``save_png`` writes the array as it is.)

* Bark: ``u`` (columns) runs around the branch circumference, ``v`` (rows)
  along the branch. Bark tiles in ``u`` (it wraps around a cylinder) and in
  ``v`` (so it can repeat along a long branch). Alpha is 255 everywhere.
* Leaves: alpha is the leaf shape (255 inside, exactly 0 outside, a one-texel
  anti-aliased edge). The leaf base / petiole is at ``LEAF_ATTACH_UV`` =
  ``(0.5, 0.0)``, the bottom edge centre (row 0, column size/2), and the tip
  points towards ``v = 1``: a quad with uv (0,0)-(1,1) hung from the midpoint
  of its bottom edge grows out of the twig. RGB outside the shape is the
  leaf's mean colour, so mipmapping does not bleed dark fringes.

Noise is hash-based value noise on an integer lattice with a whole number of
cells per texture, which is what makes it periodic: the lattice is indexed
modulo its period, so texel column ``size - 1`` continues into column 0.

Speed: everything is whole-array numpy at float32. Two things are avoided on
purpose: ``np.where`` and transcendental functions on full (size, size) arrays
(several times slower than arithmetic; masks are multiplied in instead and
profiles are evaluated per row), and BLAS matrix products (OpenBLAS threading
can make a small product take milliseconds on a 2-core machine).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

SHAPES = ("ovate", "lobed", "small", "needles", "frond", "blade", "shrub")
BARK_KINDS = ("oak", "conifer", "birch", "shrub", "green")
LEAF_ATTACH_UV = (0.5, 0.0)

_F = np.float32
_MASK32 = 0xFFFFFFFF

# --------------------------------------------------------------------------- #
# argument checks
# --------------------------------------------------------------------------- #


def _check_size(size) -> int:
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)):
        raise ValueError(f"size must be an int power of two >= 8, got {size!r}")
    size = int(size)
    if size < 8 or size & (size - 1):
        raise ValueError(f"size must be a power of two >= 8, got {size!r}")
    return size


def _check_seed(seed) -> int:
    """Fold any Python int (negative or huge) into 32 bits for the hash."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"seed must be an int, got {seed!r}")
    s = int(seed) % (1 << 64)
    # Mixing the high word in (rather than dropping it) keeps seeds that differ
    # only above bit 31 apart.
    return (s + (s >> 32) * 0x9E3779B1) & _MASK32


def _check_color(color) -> np.ndarray | None:
    if color is None:
        return None
    try:
        c = np.asarray(color, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"color must be three numbers in 0..255, got {color!r}") from None
    if c.shape != (3,) or not np.all(np.isfinite(c)) or c.min() < 0 or c.max() > 255:
        raise ValueError(f"color must be three numbers in 0..255, got {color!r}")
    return c.astype(_F)


# --------------------------------------------------------------------------- #
# hashing and noise
# --------------------------------------------------------------------------- #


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


# --------------------------------------------------------------------------- #
# small shared helpers; colours are planar float32 arrays (3, size, size)
# --------------------------------------------------------------------------- #


def _uv(size: int) -> tuple[np.ndarray, np.ndarray]:
    """Texel-centre coordinates: u (1, size) along columns, v (size, 1) along rows."""
    t = (np.arange(size, dtype=_F) + _F(0.5)) / _F(size)
    return t[None, :], t[:, None]


def _smoothstep(e0: float, e1: float, x: np.ndarray) -> np.ndarray:
    t = np.clip((x - _F(e0)) * _F(1.0 / (e1 - e0)), 0, 1)
    return t * t * (3 - 2 * t)


def _rgb(c) -> np.ndarray:
    """A colour (3,) as a planar (3, 1, 1) float32 array."""
    return np.asarray(c, _F).reshape(3, 1, 1)


def _mix(a, b, t: np.ndarray) -> np.ndarray:
    """Blend colours ``a`` -> ``b`` (each (3,) or (3, H, W)) by ``t`` (H, W)."""
    a = a if isinstance(a, np.ndarray) and a.ndim == 3 else _rgb(a)
    b = b if isinstance(b, np.ndarray) and b.ndim == 3 else _rgb(b)
    return a + (b - a) * t


def _emboss(height: np.ndarray, strength: float) -> np.ndarray:
    """Shade factor (~1), (size, size), for a height field lit from one side.

    ``np.roll`` wraps around, so the shading stays tileable; the gradient is
    scaled by size so a 512 texture looks as deep as a 256 one.
    """
    scale = _F(strength * height.shape[0] / 256.0)
    gx = height - np.roll(height, 1, axis=1)
    gy = height - np.roll(height, 1, axis=0)
    return np.clip(1 + scale * (gx + _F(0.5) * gy), 0.3, 1.7)


def _to_uint8(rgb: np.ndarray, alpha: np.ndarray | None) -> np.ndarray:
    """Pack planar RGB (3, size, size) in 0..255 and alpha (size, size) in 0..1.

    ``alpha=None`` means opaque. Returns (size, size, 4) uint8.
    """
    size = rgb.shape[1]
    out = np.empty((size, size, 4), np.uint8)
    out[..., :3] = np.clip(rgb + _F(0.5), 0, 255).astype(np.uint8).transpose(1, 2, 0)
    if alpha is None:
        out[..., 3] = 255
    else:
        out[..., 3] = np.clip(alpha * _F(255) + _F(0.5), 0, 255).astype(np.uint8)
    return out


# --------------------------------------------------------------------------- #
# bark
# --------------------------------------------------------------------------- #
# Each builder takes (size, u (1, size), v (size, 1), seed) and returns planar
# RGB (3, size, size) float32 in about 0..255. Everything it uses is periodic
# in u and v (whole cells per texture, wrapping rolls), so the result tiles.


def _bark_oak(size, u, v, seed):
    """Dark grey-brown: rough vertical ridges parted by deep, dark furrows."""
    # Ridges follow a phase that runs around the branch; warping it makes
    # them wander, pinch and widen, and the furrow width varies on its own.
    warp = fractal_noise(size, 3, 3, seed, 10, octaves=4) - _F(0.5)
    sway = fractal_noise(size, 8, 2, seed, 11, octaves=2) - _F(0.5)
    phase = u * _F(10) + warp * _F(2.2) + sway * _F(1.5)
    across = np.abs(phase - np.floor(phase) - _F(0.5)) * 2      # 0 on a ridge, 1 in a furrow
    width = _F(0.4) + _F(0.45) * fractal_noise(size, 6, 3, seed, 12, octaves=2)
    ridge = 1 - _smoothstep(0.0, 1.0, (across - width) * _F(1 / 0.35) + _F(0.6))
    # Shallower fissures break the ridges across into long blocks.
    c = _grid_noise(size, min(4, size), min(14, size), seed, 13)
    breaks = (1 - _smoothstep(0.02, 0.14, np.abs(c - _F(0.5))))
    breaks *= _smoothstep(0.55, 0.7, _grid_noise(size, 6, 6, seed, 14))
    fibre = fractal_noise(size, 48, 6, seed, 15, octaves=2)
    rough = fractal_noise(size, 24, 24, seed, 16, octaves=3)
    top = _F(0.45) + _F(0.3) * fibre + _F(0.4) * rough - _F(0.25) * across
    height = ridge * top * (1 - _F(0.4) * breaks) + _F(0.1) * rough
    rgb = _mix((28, 22, 18), (118, 106, 94), np.clip(height * _F(1.1), 0, 1))
    tint = _F(0.88) + _F(0.24) * fractal_noise(size, 3, 3, seed, 17, octaves=2)
    return rgb * (tint * _emboss(height, 3.0))


def _bark_conifer(size, u, v, seed):
    """Red-brown bark broken into irregular scaly plates by dark fissures."""
    wx = fractal_noise(size, 4, 4, seed, 20, octaves=2) - _F(0.5)
    wy = fractal_noise(size, 4, 4, seed, 21, octaves=2) - _F(0.5)
    cx, cy = 7, 3   # plates taller than wide, as on pine
    f1, f2, plate = _voronoi(u * _F(cx) + wx * _F(1.2), v * _F(cy) + wy * _F(0.8), cx, cy, seed, 22)
    width = _F(0.08) + _F(0.16) * fractal_noise(size, 5, 5, seed, 23, octaves=2)
    crack = _smoothstep(0.0, 1.0, (f2 - f1) / width)
    # Plates peel in layered scales: terracing a noise field into a few
    # levels gives their stepped edges.
    flake = fractal_noise(size, 6, 24, seed, 24, octaves=2) * _F(0.8) + _F(0.4) * plate
    steps = np.floor(flake * _F(3)) * _F(1 / 3)
    rough = fractal_noise(size, 32, 32, seed, 25, octaves=2)
    height = crack * (_F(0.5) + _F(0.35) * steps + _F(0.25) * rough)
    rgb = _mix((30, 18, 14), (128, 70, 48), crack)
    rgb = _mix(rgb, (176, 100, 66), crack * _smoothstep(0.4, 0.8, steps) * _F(0.8))  # fresh under-bark
    weathered = _smoothstep(0.6, 0.9, fractal_noise(size, 3, 3, seed, 26, octaves=2))
    rgb = _mix(rgb, (120, 100, 90), crack * weathered * _F(0.6))
    shade = (_F(0.85) + _F(0.25) * plate) * (_F(0.88) + _F(0.24) * rough)
    return rgb * (shade * _emboss(height, 2.2))


def _bark_birch(size, u, v, seed):
    """Near-white bark with dark horizontal lenticels and a few black patches."""
    tone = fractal_noise(size, 4, 6, seed, 30, octaves=4)
    rgb = _mix((196, 192, 184), (238, 236, 230), tone)
    # Faint warm bands where the papery outer layer has peeled.
    peel = _smoothstep(0.62, 0.75, fractal_noise(size, 3, 10, seed, 31, octaves=3))
    rgb = _mix(rgb, (216, 192, 172), peel * _F(0.6))
    # Lenticels: noise far finer along v than around u gives short horizontal dashes.
    dash = _smoothstep(0.74, 0.84, _grid_noise(size, 7, min(56, size), seed, 32))
    dash *= _smoothstep(0.3, 0.5, tone)
    rgb = _mix(rgb, (66, 58, 54), dash * _F(0.9))
    # Black patches, wider around than along, as where old branches fell off.
    patch = _smoothstep(0.70, 0.74, fractal_noise(size, 3, 5, seed, 33, octaves=4))
    rgb = _mix(rgb, (26, 24, 23), patch)
    grain = _grid_noise(size, min(64, size), min(64, size), seed, 34)
    return rgb * (_F(0.96) + _F(0.08) * grain)


def _bark_shrub(size, u, v, seed):
    """Mid brown, finer and smoother than tree bark: shallow striations, lenticels."""
    warp = fractal_noise(size, 3, 3, seed, 40, octaves=3) - _F(0.5)
    phase = u * _F(20) + warp * _F(2.0)
    across = np.abs(phase - np.floor(phase) - _F(0.5)) * 2
    width = _F(0.5) + _F(0.4) * fractal_noise(size, 8, 4, seed, 41, octaves=2)
    ridge = 1 - _smoothstep(0.0, 1.0, (across - width) * _F(1 / 0.4) + _F(0.5))
    fine = fractal_noise(size, 32, 8, seed, 42, octaves=2)
    height = _F(0.55) * ridge + _F(0.45) * fine
    rgb = _mix((78, 57, 41), (138, 104, 76), height)
    # Small pale lenticels: short horizontal dashes, as on young stems.
    dash = _grid_noise(size, min(16, size), min(64, size), seed, 43)
    rgb = _mix(rgb, (170, 148, 118), _smoothstep(0.85, 0.92, dash) * _F(0.8))
    tint = _F(0.9) + _F(0.2) * fractal_noise(size, 3, 3, seed, 44, octaves=2)
    return rgb * (tint * _emboss(height, 1.2))


def _bark_green(size, u, v, seed):
    """Green stem (fern stalks, grass): fine longitudinal ribs, little else."""
    rib = _grid_noise(size, min(40, size), 2, seed, 50)
    tone = fractal_noise(size, 3, 4, seed, 51, octaves=3)
    rgb = _mix((66, 104, 40), (112, 150, 66), _F(0.55) * tone + _F(0.45) * rib)
    speck = _grid_noise(size, min(64, size), min(64, size), seed, 52)
    return rgb * (_F(0.95) + _F(0.1) * speck)


_BARK = {
    "oak": _bark_oak,
    "conifer": _bark_conifer,
    "birch": _bark_birch,
    "shrub": _bark_shrub,
    "green": _bark_green,
}


def bark_texture(kind: str, seed: int = 0, size: int = 256) -> np.ndarray:
    """Bark of ``kind`` (one of ``BARK_KINDS``), RGBA uint8 (size, size, 4).

    Columns (u) run around the branch, rows (v) along it; the texture tiles in
    both directions and its alpha is 255 everywhere.
    """
    if kind not in _BARK:
        raise ValueError(f"unknown bark kind {kind!r}; expected one of {BARK_KINDS}")
    size = _check_size(size)
    seed = _check_seed(seed)
    u, v = _uv(size)
    return _to_uint8(_BARK[kind](size, u, v, seed), None)


# --------------------------------------------------------------------------- #
# leaves: signed-distance shapes
# --------------------------------------------------------------------------- #
# Leaf builders work in leaf space: x = u - 0.5 in [-0.5, 0.5] across, shape
# (1, size); y = v in [0, 1] from the base up, shape (size, 1). Anything that
# depends on y alone (profiles, centre lines) is computed once per row and
# broadcast, which keeps the builders cheap. Distances are in texture units
# (1 texel = px) and negative inside. Each ``_leaf_<shape>(x, y, px, seed,
# parts)`` unions its pieces (blades, petioles, twigs, needles) into ``parts``.

_OUTSIDE = 1.0  # distance used where a part does not exist; far beyond any edge


class _Parts:
    """Union of leaf parts, each a signed distance plus colouring fields.

    All fields are (size, size) float32. Where parts overlap, the one the
    texel is deepest inside wins, so its veins, shade and twig mask show.
    """

    def __init__(self, size: int):
        shape = (size, size)
        self.d = np.full(shape, _OUTSIDE, _F)
        self.vein = np.zeros(shape, _F)   # 0..1, towards the lighter vein colour
        self.shade = np.ones(shape, _F)   # brightness factor
        self.twig = np.zeros(shape, _F)   # 0..1, towards the woody twig colour

    def add(self, d, vein=0.0, shade=1.0, twig=0.0, rows=slice(None), cols=slice(None)) -> None:
        """Union in a part given on the window ``[rows, cols]`` (default: all)."""
        cur = self.d[rows, cols]
        win = d < cur
        self.d[rows, cols] = np.minimum(cur, d)
        for field, value in ((self.vein, vein), (self.shade, shade), (self.twig, twig)):
            f = field[rows, cols]
            field[rows, cols] = f + (value - f) * win


def _window(size: int, x0: float, x1: float, y0: float, y1: float) -> tuple[slice, slice]:
    """Row and column slices of the texels whose centres may lie in a leaf-space box."""
    pad = 2.0 / size

    def span(a, b, offset):
        lo = int(np.floor((min(a, b) + offset - pad) * size))
        hi = int(np.ceil((max(a, b) + offset + pad) * size))
        return slice(max(lo, 0), max(min(hi, size), 0))

    return span(y0, y1, 0.0), span(x0, x1, 0.5)


def _strip(x, y, centre, hw_left, hw_right, y0, y1):
    """Distance to ``centre - hw_left < x < centre + hw_right`` for y0 < y < y1.

    ``centre`` and the half widths are per-row (size, 1) arrays or scalars;
    the across-distance is corrected for slope later, in ``_coverage``.
    """
    dx = x - centre
    hw = hw_left if hw_right is hw_left else hw_left + (hw_right - hw_left) * (dx >= 0)
    ends = np.maximum(_F(y0) - y, y - _F(y1))
    return np.maximum(np.abs(dx) - hw, ends)


def _beta_profile(t, p: float, q: float):
    """``t**p * (1-t)**q`` scaled to peak 1 (at t = p/(p+q)); t in [0, 1].

    Small ``p`` gives a broad base, ``q`` < 1 a rounded tip, > 1 a pointed one.
    """
    m = p / (p + q)
    return (t ** _F(p)) * ((1 - t) ** _F(q)) * _F(1.0 / (m ** p * (1 - m) ** q))


def _smax(a, b, k: float):
    """Smooth maximum: like max(a, b) but rounds the crease (fills sinuses)."""
    h = np.clip(0.5 + 0.5 * (a - b) / _F(k), 0, 1)
    return b + (a - b) * h + _F(k) * h * (1 - h)


def _line(d_across, width, px):
    """0..1 intensity, at distance ``d_across``, of a line of half width ``width``."""
    return np.clip(1 - (np.abs(d_across) - width) * _F(1.0 / px), 0, 1)


def _pinnate_veins(X, y, px, y_first, y_last, n: int, angle: float,
                   bend: float, width: float, right_shift: float = 0.0):
    """Lateral veins leaving a midrib at ``X = 0`` towards the tip.

    A texel is projected back along the vein direction onto the midrib; the
    nearest of ``n`` evenly spaced attachment points says which vein it is
    near and how far, so all veins cost one vectorised pass.
    """
    ax = np.abs(X)
    spacing = (y_last - y_first) / max(n - 1, 1)
    ya = y - ax * _F(1 / np.tan(angle)) - _F(bend) * ax * ax - _F(y_first)
    if right_shift:
        ya = ya - _F(right_shift * spacing) * (X >= 0)
    k = np.rint(ya * _F(1 / spacing))
    valid = (k >= 0) & (k < n)
    across = (ya - k * _F(spacing)) * _F(np.sin(angle))
    taper = np.clip(1 - 2 * ax, 0.2, 1)
    return _line(across, _F(width), px) * taper * valid


def _midrib(X, y, px, y0, y1, w0, w1):
    """Midrib intensity along ``X = 0`` from y0 to y1, half width w0 -> w1."""
    t = np.clip((y - _F(y0)) / _F(y1 - y0), 0, 1)
    w = _F(w0) + (_F(w1) - _F(w0)) * t
    inside = (y >= _F(y0)) & (y <= _F(y1))
    return _line(X, w, px) * inside


def _petiole_width(px) -> float:
    """Half width of a petiole / thin stalk, never thinner than one texel."""
    return max(0.007, 0.75 * px)


def _single_leaf(parts, x, y, px, hw_left, hw_right, centre, base, tip, veins):
    """Union in a blade (per-row half widths) plus its petiole down to row 0."""
    d_blade = _strip(x, y, centre, hw_left, hw_right, base, tip)
    pw = _F(_petiole_width(px))
    parts.add(_strip(x, y, _F(0), pw, pw, -1.0, base + 0.02), vein=0.8)
    fold = _F(1.03) - _F(0.08) * (x >= centre)  # the halves tilt differently to the light
    parts.add(d_blade, vein=veins, shade=fold)


def _leaf_ovate(x, y, px, seed, parts):
    """Beech-like: ovate-elliptic, acute tip, straight parallel veins."""
    r = _rand(seed, 100, 6)
    base, tip = 0.05, 0.975 - 0.02 * r[0]
    t = np.clip((y - _F(base)) / _F(tip - base), 0, 1)
    n_veins = 8 + int(r[1] * 4)
    width = 0.37 + 0.04 * r[2]
    # A faint wave ending at each vein gives beech's slightly undulate margin;
    # the last fifth narrows faster into a short, acute tip.
    wave = 1 + _F(0.012) * np.cos(_F(2 * np.pi * n_veins) * t)
    point = 1 - _F(0.3) * _smoothstep(0.78, 1.0, t)
    hw = _F(width) * _beta_profile(t, 0.7, 0.85) * wave * point
    centre = _F(0.02 * (r[3] - 0.5)) * np.sin(_F(np.pi) * t)
    X = x - centre
    veins = np.maximum(
        _midrib(X, y, px, base, tip, 0.006, 0.0015),
        0.55 * _pinnate_veins(X, y, px, base + 0.06, tip - 0.14, n_veins, np.radians(50), 0.6, 0.0025, 0.3),
    )
    asym = _F(1 + 0.06 * (r[4] - 0.5))
    _single_leaf(parts, x, y, px, hw * asym, hw / asym, centre, base, tip, veins)


def _segment_into(out, x, y, x0, y0, x1, y1, width, px, strength) -> None:
    """Max a straight vein segment (x0, y0)-(x1, y1) into ``out`` (size, size)."""
    rows, cols = _window(out.shape[0], x0, x1, y0, y1)
    xs, ys = x[:, cols], y[rows]
    dx, dy = x1 - x0, y1 - y0
    s = np.clip(((xs - _F(x0)) * _F(dx) + (ys - _F(y0)) * _F(dy)) * _F(1 / (dx * dx + dy * dy)), 0, 1)
    ex = xs - _F(x0) - s * _F(dx)
    ey = ys - _F(y0) - s * _F(dy)
    line = _line(np.sqrt(ex * ex + ey * ey), _F(width), px) * _F(strength)
    np.maximum(out[rows, cols], line, out=out[rows, cols])


def _leaf_lobed(x, y, px, seed, parts):
    """Oak-like: obovate, narrow base, 4-5 rounded lobes a side, rounded sinuses."""
    r = _rand(seed, 200, 40)
    base, tip = 0.05, 0.975
    length = tip - base
    t = np.clip((y - _F(base)) / _F(length), 0, 1)
    n = 4 + int(r[0] * 2)
    spacing = 0.8 / n

    def envelope(tt):   # obovate: widest ~2/3 of the way up, as oak is
        return _F(0.45) * _beta_profile(tt, 1.1, 0.5)

    body = envelope(t) * _F(0.5)                     # leaf body between the sinuses, (size, 1)
    size = x.shape[1]
    d_blade = np.empty((y.shape[0], size), _F)
    veins = np.zeros_like(d_blade)
    for side, sign, cols in ((0, -1.0, slice(0, size // 2)), (1, 1.0, slice(size // 2, size))):
        ax = np.abs(x[:, cols])
        hw = np.broadcast_to(body, (y.shape[0], ax.shape[1]))
        offset = 0.0 if side == 0 else 0.45          # lobes alternate
        for k in range(n):
            tk = 0.08 + spacing * (k + 0.35 + offset * (k < n - 1))
            env_k = float(envelope(np.float32(tk)))
            reach = env_k * (0.85 + 0.3 * r[1 + k + 10 * side])
            # A lobe is a half ellipse standing on the body, a little less
            # tall than the lobe spacing so a sinus stays open between
            # neighbours (the smooth maximum rounds it); shearing it with |x|
            # points the lobe at the tip.
            dt = (t - _F(tk) - _F(0.25) * ax) * _F(1 / (0.42 * spacing))
            bump = np.sqrt(np.clip(1 - dt * dt, 0, 1))
            lobe = (_F(0.5 * env_k) + _F(reach - 0.5 * env_k) * bump) * (np.abs(dt) < 1)
            hw = _smax(hw, lobe, 0.035)
            yk = base + (tk + 0.25 * reach * 0.8) * length
            _segment_into(veins, x, y, 0.0, yk - 0.45 * reach, sign * reach * 0.8, yk, 0.0018, px, 0.5)
        # Rounded terminal lobe.
        dt = (t - _F(0.91)) * _F(1 / 0.09)
        hw = _smax(hw, _F(0.13) * np.sqrt(np.clip(1 - dt * dt, 0, 1)), 0.03)
        d_blade[:, cols] = ax - hw
    d_blade = np.maximum(d_blade, np.maximum(_F(base) - y, y - _F(tip)))
    veins = np.maximum(veins, _midrib(x, y, px, base, tip, 0.0065, 0.0015))
    pw = _F(_petiole_width(px))
    parts.add(_strip(x, y, _F(0), pw, pw, -1.0, base + 0.02), vein=0.8)
    parts.add(d_blade, vein=veins, shade=_F(1.03) - _F(0.08) * (x >= 0))


def _leaf_small(x, y, px, seed, parts):
    """Birch-like: triangular-ovate, broad base, drawn-out tip, double-serrate."""
    r = _rand(seed, 300, 6)
    base, tip = 0.12, 0.975
    t = np.clip((y - _F(base)) / _F(tip - base), 0, 1)
    n_teeth = 13 + int(r[0] * 5)
    # Sawtooth that rises towards the tip then drops: the teeth point forwards.
    saw = (t * _F(n_teeth) + _F(r[1])) % 1
    saw2 = (t * _F(2 * n_teeth)) % 1
    teeth = _F(0.07) * (1 - saw) + _F(0.03) * (1 - saw2)
    teeth *= _smoothstep(0.03, 0.12, t) * (1 - _smoothstep(0.8, 0.97, t))
    width = 0.42 + 0.04 * r[2]
    hw = _F(width) * _beta_profile(t, 0.38, 1.25) * (1 - teeth)
    veins = np.maximum(
        _midrib(x, y, px, base, tip, 0.0055, 0.0015),
        0.5 * _pinnate_veins(x, y, px, base + 0.03, tip - 0.3, 7, np.radians(42), 0.5, 0.0022, 0.25),
    )
    _single_leaf(parts, x, y, px, hw, hw, _F(0), base, tip, veins)


def _twig(parts, x, y, px, top, w0, w1, wiggle, seed, salt):
    """Union in a woody twig from row 0 up to ``top``; returns its centre (size, 1)."""
    r = _rand(seed, salt, 2)
    t = np.clip(y / _F(top), 0, 1)
    centre = _F(wiggle) * np.sin(_F(np.pi * (1.2 + 0.6 * r[0])) * t + _F(6.28 * r[1])) * t
    hw = np.maximum(_F(w0) + (_F(w1) - _F(w0)) * t, _F(0.75 * px))
    parts.add(_strip(x, y, centre, hw, hw, -1.0, top), twig=1.0)
    return centre


def _radiating(parts, X, y, px, n, y_start, spacing, angle, bend, shift, table, hw_fn,
               vein_w, vein_k, cols=slice(None)):
    """Union in thin organs (needles, pinnae) leaving a central axis at ``X = 0``.

    Organ ``k`` on each side starts near ``y_start + k * spacing`` (+ ``shift``
    on the right), leaves at ``angle`` (radians from the axis, towards the
    tip) and curves forward by ``bend``. A texel is projected back along that
    curve onto the axis; the organs starting just below and just above the
    projection are the only ones it can lie on, so two vectorised passes
    cover them all. ``table`` holds per-organ "y" start, "len", "shade", each
    (2 * n,) indexed by ``2 * k + side``; ``hw_fn(s, idx)`` is the half width
    at fraction ``s`` of the length. ``X`` covers the texture columns ``cols``
    only, so organs that cannot reach the edges cost less.
    """
    ax = np.abs(X)
    side = (X >= 0).astype(np.int32)
    sin_t, cos_t = _F(np.sin(angle)), _F(np.cos(angle))
    ya = y - ax * (cos_t / sin_t) - _F(bend / sin_t ** 3) * ax * ax - _F(y_start) - _F(shift) * side
    k_lo = np.floor(ya * _F(1 / spacing)).astype(np.int32)
    for dk in (0, 1):
        k = k_lo + dk
        valid = (k >= 0) & (k < n)
        idx = np.clip(k, 0, n - 1) * 2 + side
        dy = y - np.take(table["y"], idx)
        lk = np.take(table["len"], idx)
        along = ax * sin_t + dy * cos_t
        across = ax * cos_t - dy * sin_t + _F(bend) * along * along
        s = np.clip(along / lk, 0, 1)
        d = np.maximum(np.abs(across) - hw_fn(s, idx), np.maximum(-along, along - lk))
        d = d + _F(2 * _OUTSIDE) * ~valid        # never wins the union
        parts.add(d, vein=_line(across, _F(vein_w), px) * _F(vein_k),
                  shade=np.take(table["shade"], idx), cols=cols)


def _organ_table(y, length, shade) -> dict:
    """Per-organ float32 parameter arrays for ``_radiating``."""
    return {"y": np.asarray(y, _F), "len": np.maximum(np.asarray(length, _F), _F(1e-3)),
            "shade": np.asarray(shade, _F)}


def _leaf_needles(x, y, px, seed, parts):
    """Conifer spray: a twig with thin needles on both sides, pointing forward."""
    top = 0.95
    centre = _twig(parts, x, y, px, top, 0.011, 0.004, 0.02, seed, 400)
    # Two ranks of needles at different angles, as on a real shoot seen from above.
    # (angle from twig, length, spacing, first attachment, half width, forward curve, salt)
    layers = ((72, 0.34, 0.016, 0.04, 0.0055, 0.5, 410), (42, 0.25, 0.02, 0.05, 0.005, 0.4, 420))
    for angle_deg, length, spacing, y_start, hw0, bend, salt in layers:
        hw0 = _F(max(hw0, 0.7 * px))
        angle = np.radians(angle_deg)
        n = int((top - 0.04 - y_start) / spacing)
        j = _rand(seed, salt, 4 * n).reshape(2, 2 * n)
        k = np.repeat(np.arange(n), 2)
        yk = y_start + k * spacing + (j[0] - 0.5) * 0.4 * spacing
        lk = length * (1 - 0.45 * yk) * (0.8 + 0.3 * j[1])
        lk = np.minimum(lk, (0.985 - yk) / np.cos(angle))   # stay inside the texture
        # New growth near the twig tip is lighter; each needle differs a bit.
        shade = 0.82 + 0.3 * j[1] + 0.25 * np.clip((yk - 0.75) / 0.2, 0, 1)
        table = _organ_table(yk, lk, shade)
        reach = length * np.sin(angle) + 0.05
        cols = _window(x.shape[1], -reach, reach, 0, 1)[1]

        def needle_width(s, idx, hw0=hw0):
            return hw0 * np.sqrt(np.clip((1 - s) * 3, 0, 1))   # pointed tip

        _radiating(parts, x[:, cols] - centre, y, px, n, y_start, spacing, angle, bend, 0.0,
                   table, needle_width, hw0 * 0.3, 0.25, cols)


def _leaf_frond(x, y, px, seed, parts):
    """Fern frond: a rachis with pinnae, longest low down, shrinking to the tip."""
    r = _rand(seed, 500, 2)
    top = 0.975
    t_row = np.clip(y / _F(top), 0, 1)
    centre = _F(0.04 * (r[0] - 0.5)) * t_row * t_row
    hw_r = np.maximum(_F(0.0075) - _F(0.005) * t_row, _F(0.7 * px))
    parts.add(_strip(x, y, centre, hw_r, hw_r, -1.0, top), vein=1.0, shade=0.95)
    y_start, y_end, spacing = 0.09, 0.95, 0.041
    n = int((y_end - y_start) / spacing) + 1
    j = _rand(seed, 510, 2 * n)
    k = np.repeat(np.arange(n), 2)
    side = np.tile([0, 1], n)
    yk = y_start + k * spacing + 0.5 * spacing * side        # sub-opposite pinnae
    tk = np.clip((yk - y_start) / (y_end - y_start), 0, 1)
    # Lanceolate outline of the whole frond: short pinnae at base and tip.
    lk = (0.42 * np.clip(np.sin(np.pi * tk ** 0.5), 0, 1) ** 0.9 + 0.025) * (0.92 + 0.16 * j)
    table = _organ_table(yk, lk, 1.0 + 0.06 * (j - 0.5))
    w0 = np.minimum(0.02, 0.007 + 0.035 * lk).astype(_F)
    lobes = np.maximum(np.round(lk / 0.03), 1).astype(_F)

    def pinna_width(s, idx):
        # Pinnules: the margin swells and pinches ``lobes`` times along the pinna
        # (a parabola per lobe: cheaper than a cosine on every texel).
        z = s * np.take(lobes, idx)
        g = z - np.rint(z)
        lobing = _F(0.6) + _F(0.4) * (1 - 4 * g * g)
        return np.take(w0, idx) * np.sqrt(np.clip(1 - s * s, 0, 1)) * lobing

    _radiating(parts, x - centre, y, px, n, y_start, spacing, np.radians(62), 0.45, 0.5 * spacing,
               table, pinna_width, 0.0012, 0.5)


def _leaf_blade(x, y, px, seed, parts):
    """Grass: 3-5 thin tapering blades fanning out from the base, curving over."""
    r = _rand(seed, 600, 32)
    n = 3 + int(r[0] * 3)
    spread = np.linspace(-0.3, 0.3, n)
    for i in range(n):
        lean = spread[i] + 0.08 * (r[1 + i] - 0.5)
        length = 0.72 + 0.25 * r[8 + i]
        w0 = (0.04 + 0.016 * r[16 + i]) * (4 / n) ** 0.5   # fewer blades: broader ones
        bend = np.sign(lean) * (0.08 + 0.2 * r[24 + i])
        x0 = 0.03 * (r[24 + i] - 0.5)
        slope = np.tan(lean)
        reach = abs(x0 + slope * length + bend * length * length) + w0
        if reach > 0.45:  # keep the blade tip inside the texture
            slope, bend = slope * 0.45 / reach, bend * 0.45 / reach
        t = np.clip(y / _F(length), 0, 1)
        centre = _F(x0) + _F(slope) * y + _F(bend) * y * y
        hw = _F(w0) * (1 - t) ** _F(0.6) * (_F(0.75) + _F(0.25) * _smoothstep(0, 0.15, t))
        d = _strip(x, y, centre, hw, hw, -1.0, length)
        # Blades are folded along the midrib, so one half catches more light.
        fold = (_F(1.05) - _F(0.15) * (x >= centre)) * _F(0.88 + 0.24 * r[1 + i])
        parts.add(d, vein=_line(x - centre, _F(0.15 * w0), px) * _F(0.6), shade=fold)


def _leaf_shrub(x, y, px, seed, parts):
    """Shrub: a short twig carrying 3-5 small elliptic leaves."""
    r = _rand(seed, 700, 40)
    n = 3 + int(r[0] * 3)
    top = 0.42 + 0.1 * r[1]
    centre = _twig(parts, x, y, px, top, 0.009, 0.005, 0.015, seed, 710)[:, 0]
    size = centre.shape[0]
    grow = 1.0 + 0.08 * (5 - n)        # fewer leaves: each one larger
    for i in range(n):
        if i == n - 1:     # the terminal leaf carries on from the twig's top
            ya, phi, length = top, 0.12 * (r[2] - 0.5), 0.5
        else:
            side = 1 if i % 2 else -1
            ya = 0.1 + (top - 0.12) * (i + 0.5) / max(n - 1, 1)
            phi = side * (0.65 + 0.35 * r[3 + i])
            length = (0.38 + 0.08 * r[10 + i]) * grow
        xa = float(centre[min(int(ya * size), size - 1)])
        sin_p, cos_p = float(np.sin(phi)), float(np.cos(phi))
        # Shrink the leaf until its tip stays inside the texture.
        room = min((0.47 - abs(xa)) / max(abs(sin_p), 1e-3), (0.98 - ya) / max(cos_p, 1e-3))
        length = min(length, room)
        pet = 0.05 * length
        blade = length - pet
        half = 0.27 * blade
        # Corners of the leaf's bounding box, to work on that window only.
        cx = [xa + a * sin_p + b * cos_p for a in (0, length) for b in (-half, half)]
        cy = [ya + a * cos_p - b * sin_p for a in (0, length) for b in (-half, half)]
        rows, cols = _window(size, min(cx), max(cx), min(cy), max(cy))
        xs, ys = x[:, cols] - _F(xa), y[rows] - _F(ya)
        a = xs * _F(sin_p) + ys * _F(cos_p)
        b = xs * _F(cos_p) - ys * _F(sin_p)
        t = np.clip((a - _F(pet)) * _F(1 / blade), 0, 1)
        hw = _F(half) * np.sqrt(np.clip(t * (1 - t) * 4, 0, 1)) * (1 - _F(0.25) * t * t)
        d_blade = np.maximum(np.abs(b) - hw, np.maximum(_F(pet) - a, a - _F(length)))
        pw = _F(_petiole_width(px) * 0.8)
        d_pet = np.maximum(np.abs(b) - pw, np.maximum(-a, a - _F(pet + 0.02)))
        veins = np.maximum(
            _midrib(b, a, px, pet, length, 0.004, 0.001),
            0.45 * _pinnate_veins(b, a, px, pet + 0.03, length - 0.08, 5, np.radians(45), 0.8, 0.0018),
        )
        parts.add(d_pet, vein=0.7, rows=rows, cols=cols)
        fold = (_F(1.04) - _F(0.1) * (b >= 0)) * _F(0.9 + 0.2 * r[20 + i])
        parts.add(d_blade, vein=veins, shade=fold, rows=rows, cols=cols)


_LEAF = {
    "ovate": (_leaf_ovate, (72, 118, 40)),
    "lobed": (_leaf_lobed, (62, 102, 38)),
    "small": (_leaf_small, (112, 152, 50)),
    "needles": (_leaf_needles, (34, 74, 56)),
    "frond": (_leaf_frond, (76, 136, 46)),
    "blade": (_leaf_blade, (118, 160, 60)),
    "shrub": (_leaf_shrub, (66, 112, 46)),
}
_TWIG_RGB = (96, 72, 52)


def _one_sided_slope(d: np.ndarray, axis: int) -> np.ndarray:
    """|d'| along ``axis`` per texel: the smaller of the forward and backward step.

    Where two parts meet, or a profile steps between rows, ``d`` jumps; the
    jump shows on one side only, so taking the smaller step ignores it.
    """
    step = np.abs(np.diff(d, axis=axis))
    first = np.take(step, [0], axis=axis)
    last = np.take(step, [-1], axis=axis)
    return np.minimum(np.concatenate([step, last], axis=axis), np.concatenate([first, step], axis=axis))


def _coverage(d: np.ndarray, px: float) -> np.ndarray:
    """Anti-aliased coverage (0..1) from a signed distance field, (size, size).

    The builders' distances are exact across a strip but stretched where its
    edge slopes; dividing by the gradient length turns them into texel
    distances. The clamp keeps any leftover jump from faking an edge.
    """
    gx = _one_sided_slope(d, 1)
    gy = _one_sided_slope(d, 0)
    g = np.clip(np.sqrt(gx * gx + gy * gy) * _F(1 / px), 1, 64)
    return np.clip(_F(0.5) - d / (_F(px) * g), 0, 1)


def _colour_leaf(parts: _Parts, alpha, base, size, seed) -> np.ndarray:
    """Planar RGB (3, size, size): base colour, shading, veins, twig, mottling."""
    mottle = fractal_noise(size, 4, 4, seed, 90, octaves=3)
    fine = _grid_noise(size, min(64, size), min(64, size), seed, 91)
    bright = parts.shade * (_F(0.88) + _F(0.24) * mottle) * (_F(0.96) + _F(0.08) * fine)
    rgb = _rgb(base) * bright
    # Patches drift towards yellow: leaves are never one flat green.
    rgb = rgb + _rgb((18, 10, -6)) * _smoothstep(0.45, 0.8, mottle)
    light = np.minimum(np.asarray(base, _F) * _F(1.3) + _F(18), _F(255))
    light[2] = min(base[2] * 1.1, 255)
    rgb = _mix(rgb, light, parts.vein * _F(0.6))
    rgb = _mix(rgb, _TWIG_RGB, parts.twig)
    # Colour-dilate: texels outside the leaf take its mean colour, so filtered
    # and mipmapped lookups at the edge do not darken.
    w = float(alpha.sum())
    mean = (rgb * alpha).sum(axis=(1, 2)) / _F(w) if w > 0 else np.asarray(base, _F)
    mean = _rgb(np.clip(mean, 0, 255))
    return mean + (rgb - mean) * (alpha > 0)


def leaf_texture(shape: str, seed: int = 0, size: int = 256, color=None) -> np.ndarray:
    """Leaf of ``shape`` (one of ``SHAPES``), RGBA uint8 (size, size, 4).

    Alpha is the leaf shape; the leaf base (petiole, or twig end for sprays
    and clusters) is at ``LEAF_ATTACH_UV`` = (0.5, 0.0), the tip towards v = 1.
    ``color`` is an optional (r, g, b) in 0..255 replacing the shape's own
    base green; veins, mottling and shading are derived from it.
    """
    if shape not in _LEAF:
        raise ValueError(f"unknown leaf shape {shape!r}; expected one of {SHAPES}")
    size = _check_size(size)
    seed = _check_seed(seed)
    base = _check_color(color)
    builder, default_rgb = _LEAF[shape]
    if base is None:
        base = np.asarray(default_rgb, _F)
    px = 1.0 / size
    u, v = _uv(size)
    parts = _Parts(size)
    builder(u - _F(0.5), v, px, seed, parts)
    alpha = _coverage(parts.d, px)
    return _to_uint8(_colour_leaf(parts, alpha, base, size, seed), alpha)


def save_png(texture: np.ndarray, path) -> Path:
    """Write an RGBA (H, W, 4) uint8 texture as a PNG, rows as stored; returns the path."""
    from PIL import Image

    tex = np.asarray(texture)
    if tex.ndim != 3 or tex.shape[2] != 4 or tex.dtype != np.uint8:
        raise ValueError(f"texture must be (H, W, 4) uint8, got {tex.shape} {tex.dtype}")
    path = Path(path)
    Image.fromarray(tex, "RGBA").save(path)
    return path
