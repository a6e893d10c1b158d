"""Procedural terrain: a height field of fractal gradient noise from the seed.

Nothing here keeps state: every value is a pure function of the world seed
and the coordinates, so the server and any number of clients agree on the
ground without ever storing it.

Y is up; the ground plane is (x, z) in metres.

Height model: ``h(x, z) = amplitude * fbm(x, z) - sum_b depth_b * (1 - d_b**2 / R_b**2)**2``
with the fractal Perlin noise of :func:`shared.world.noise.fbm` (in [-1, 1])
keyed by the seed and configured by the world's
:class:`shared.world.spec.TerrainSpec`, and one smooth bowl per basin
(centre distance d_b < radius R_b; zero, with a zero slope, at the rim), so
``-amplitude - sum depth <= h <= amplitude`` (:func:`height_bounds`). The
gradient is evaluated analytically, so normals and slopes are exact
derivatives, not finite differences; the noise interpolates in float32, which
leaves micrometre-level noise on the heights.
"""
from __future__ import annotations

import numpy as np

from shared.world.hashing import derive_key
from shared.world.noise import fbm
from shared.world.spec import MAX_ABS_COORD

__all__ = [
    "height",
    "height_bounds",
    "height_and_gradient",
    "normal",
    "slope_deg",
    "terrain_tile_mesh",
    "terrain_key",
]


def terrain_key(world) -> int:
    """Hash key of the terrain noise of ``world`` (a WorldSpec)."""
    return derive_key(world.seed, "terrain")


def height_bounds(world) -> tuple[float, float]:
    """(lowest, highest) terrain height the world can have, metres."""
    t = world.terrain
    return -t.amplitude - sum(b[3] for b in t.basins), t.amplitude


def _carve(t, x, z, h, gx=None, gz=None):
    """Heights h (and gradients gx, gz) with the basins of TerrainSpec t
    carved in; x, z, h, gx, gz of one shape."""
    for bx, bz, radius, depth in t.basins:
        dx, dz = x - bx, z - bz
        s = np.maximum(1.0 - (dx * dx + dz * dz) / (radius * radius), 0.0)
        h = h - depth * s * s
        if gx is not None:
            # d/dx of -depth * s**2 with s = 1 - d**2 / R**2
            k = (4.0 * depth / (radius * radius)) * s
            gx = gx + k * dx
            gz = gz + k * dz
    return h, gx, gz


def height_and_gradient(world, x, z):
    """Heights and their gradients: (h, dh/dx, dh/dz), each of the broadcast shape of x, z."""
    t = world.terrain
    x, z = np.broadcast_arrays(np.asarray(x, dtype=np.float64), np.asarray(z, dtype=np.float64))
    if t.amplitude == 0.0:
        h, gx, gz = np.zeros(x.shape), np.zeros(x.shape), np.zeros(x.shape)
    else:
        n, gx, gz = fbm(terrain_key(world), x, z, t.wavelength, t.octaves, t.lacunarity, t.gain, grad=True)
        a = t.amplitude
        h, gx, gz = n * a, gx * a, gz * a
    if t.basins:
        h, gx, gz = _carve(t, x, z, h, gx, gz)
    return h, gx, gz


def height(world, x, z) -> np.ndarray:
    """Terrain height (metres, float64) at x, z (arrays broadcast together; result has their shape)."""
    t = world.terrain
    if t.amplitude == 0.0:
        x, z = np.broadcast_arrays(np.asarray(x, dtype=np.float64), np.asarray(z, dtype=np.float64))
        h = np.zeros(x.shape)
    else:
        h = t.amplitude * fbm(terrain_key(world), x, z, t.wavelength, t.octaves, t.lacunarity, t.gain)
    if t.basins:
        x, z = np.broadcast_arrays(np.asarray(x, dtype=np.float64), np.asarray(z, dtype=np.float64))
        h = _carve(t, x, z, h)[0]
    return h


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
