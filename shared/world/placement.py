"""Implicit forest: plant instances of a tile recomputed from integer hashes.

Nothing is stored and no stateful RNG is used: every plant is a pure function
of (world seed, species index, cell ix, cell iz), so any tile can be generated
alone, in any order, in any process, and neighbouring tiles agree on their
common border.

Placement rule, per species rule s (radius r = min_distance, density D):

1. Candidates. A square grid of cell size c = r / rho, anchored at the world
   origin, holds one candidate per cell, jittered uniformly inside it (24-bit
   fractions of the cell hash), with a 32-bit hash priority. rho is the
   smallest of a table (0.25 .. 0.9) at which step 3 keeps at most 85 %
   (rules near the packing limit keep more); rho < 1, so only the 8
   neighbouring cells can hold a candidate closer than r.
2. Priority dart throwing (Matern type II). A candidate survives if no
   candidate of the same rule closer than r has a priority >= its own. The
   decision reads only hashes of the 3 x 3 cells around it, so it is the same
   whichever tile asks, and no two survivors are closer than r.
3. Thinning to the density. A survivor is kept with probability
   q = D * c**2 / S(rho), S = survival probability of step 2 (calibrated,
   :data:`_SURVIVAL`), so the expected density is exactly D where nothing else
   removes plants. ``density`` is therefore the density *before* the filters of
   step 4, which only remove plants (never move or add them).
4. Filters, all pure functions of the position: the world extent, the rule's
   noise mask, the landscape (its moisture range in the world's moisture
   field, its clearing mode against the world's clearing noise), its
   elevation range and max slope and the world's water level (terrain of
   :mod:`shared.world.terrain`), and precedence between rules: rules are ranked by
   min_distance (larger first, ties by rule order; trees before shrubs before
   ferns), and a plant of rule a is removed when a final plant of a
   higher-ranked rule b stands closer than R(a, b) = sqrt(r_a * r_b) (the
   geometric mean: r for the same rule, a trunk's clearance of about 1 m
   for a fern by a tree). Higher ranks are generated first, over the tile grown by a
   halo big enough for every lower rank's checks, so this too agrees across
   tiles.

Output order: by species index, then by cell (row-major: z, then x).

Coordinates: tiles must lie within +-:data:`shared.world.spec.MAX_ABS_COORD` metres.
All placement maths is float64; the returned positions are float32 world
coordinates, whose resolution is coarse far from the origin (about 1 cm at
100 km, 4 m at 5e7 m); :func:`shared.wire.instances.encode_instances` stores
tile-relative values.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from functools import lru_cache
from typing import Callable, Iterator

import numpy as np
from scipy.special import ndtr

from shared.wire.instances import TilePlants, check_tile_index
from shared.world.hashing import GOLDEN, derive_key, hash1, mix1, mix64
from shared.world.jit import kernel
from shared.world.noise import fbm
from shared.world.spec import MAX_ABS_COORD, WorldSpec
from shared.world.terrain import height, height_and_gradient, height_bounds

__all__ = [
    "plants_in_tile",
    "plants_in_region",
    "count_plants",
    "tiles_in_region",
    "cross_distance",
    "precedence",
    "mask_value",
    "moisture_value",
    "clearing_value",
]

# Survival probability S(rho) of a jittered-grid candidate under step 2 for
# rho = r / c; Monte-Carlo estimates with 2e7 samples each (standard error
# < 7e-5), re-checked by tests/shared/world/test_placement.py.
_RHO = np.round(np.arange(0.25, 0.9001, 0.05), 2)
_SURVIVAL = np.array([0.98029, 0.96643, 0.94752, 0.92320, 0.89309, 0.85714, 0.81541,
                      0.76860, 0.71752, 0.66346, 0.60798, 0.55270, 0.49916, 0.44825])
_PACKING = _SURVIVAL * _RHO ** 2        # plants per r**2 reachable at each rho with q = 1
_KEEP_TARGET = 0.85                     # aim thinning at <= 85 % so the grid never shows
_OFFSETS = [(dx, dz) for dz in (-1, 0, 1) for dx in (-1, 0, 1) if (dx, dz) != (0, 0)]
# Forward half of _OFFSETS: each neighbour pair is evaluated once, for both
# of its cells; as arrays for the kernel, float32 too for the distances.
_HALF = [(1, 0), (-1, 1), (0, 1), (1, 1)]
_HALF_DX, _HALF_DZ = (np.array(v) for v in zip(*_HALF))
_HALF_FX, _HALF_FZ = _HALF_DX.astype(np.float32), _HALF_DZ.astype(np.float32)

# Salts of the per-candidate hash streams (derived from the cell hash).
_SALT_PRIORITY = np.uint64(0x5851F42D4C957F2D)  # high 32 bits priority, low 32 thinning
_SALT_LOOK = np.uint64(0x2545F4914F6CDD1D)
_LOW32 = np.uint64(0xFFFFFFFF)
_LOW24 = np.uint64(0xFFFFFF)
_S16, _S32, _S40 = np.uint64(16), np.uint64(32), np.uint64(40)
_INV24 = np.float32(1.0 / 16777216.0)
_BELOW_TWO_PI = np.nextafter(np.float32(2 * np.pi), np.float32(0))  # float32(2 pi) > 2 pi
_MASK_OCTAVES = 3
_MASK_STEPS = 16                        # mask lattice nodes per scale_m
_CHUNK = 64                             # mask lattice cells per cached chunk side
_MASK_SIGMA = 0.1995                    # std of 3-octave fbm; Phi(n / sigma) is ~uniform
_DENSE_COST = 3.0                       # a cell visited by _block against one by _near (measured)
_BLOCK_CELLS = 2.5e5                    # candidate cells per block of tiles (2 x 2 tiles of mixed-300)
_BLOCKS = 8                             # cached blocks of tiles: about 2 MiB each


@dataclass(frozen=True)
class _Plan:
    index: int
    r: float
    cell: float
    rho2: np.float32   # (r / cell) ** 2, distances are compared in cell units
    keep32: int        # thinning: keep when the low 32 hash bits are below this
    key: int
    halo: float
    checks: tuple      # ((higher rule index, R), ...)
    targeted: bool     # a lower rule with plants checks against this one
    mask_share: float  # expected share of the ground the mask keeps


def cross_distance(world: WorldSpec, a: int, b: int) -> float:
    """Closest distance (m) allowed between plants of rules a and b."""
    return math.sqrt(world.species[a].min_distance * world.species[b].min_distance)


def precedence(world: WorldSpec) -> list[int]:
    """Rule indices from highest to lowest precedence (larger min_distance first)."""
    return sorted(range(len(world.species)), key=lambda i: (-world.species[i].min_distance, i))


def _choose_rho(packing: float) -> int:
    """Index into _RHO: the smallest rho whose thinning keeps <= _KEEP_TARGET."""
    ok = np.nonzero(_PACKING * _KEEP_TARGET >= packing)[0]
    return int(ok[0]) if ok.size else len(_RHO) - 1


@lru_cache(maxsize=64)
def _plans(world: WorldSpec) -> tuple[_Plan, ...]:
    """Per-rule constants, in precedence order."""
    order = precedence(world)
    halo = {i: 0.0 for i in order}
    for pos in range(len(order) - 1, -1, -1):
        j = order[pos]
        for m in order[pos + 1:]:
            halo[j] = max(halo[j], halo[m] + cross_distance(world, m, j))
    plans = []
    for pos, i in enumerate(order):
        rule = world.species[i]
        r = rule.min_distance
        packing = rule.density / 1e4 * r * r
        k = _choose_rho(packing)
        cell = r / float(_RHO[k])
        q = rule.density / 1e4 * cell * cell / float(_SURVIVAL[k])
        checks = tuple((j, cross_distance(world, i, j)) for j in order[:pos])
        targeted = any(world.species[m].density > 0.0 for m in order[pos + 1:])
        share = 1.0 if rule.mask is None else (rule.mask[1] if rule.mask[2] else 1.0 - rule.mask[1])
        plans.append(_Plan(i, r, cell, np.float32(_RHO[k] ** 2 * (1 + 1e-6)), min(round(q * 2.0**32), 2**32),
                           derive_key(world.seed, "plants", i), halo[i], checks, targeted, share))
    return tuple(plans)


@lru_cache(maxsize=256)  # float32 chunks of 16 KiB: at most 4 MiB
def _mask_chunk(key: int, scale_m: float, cx: int, cz: int) -> np.ndarray:
    """Mask node values of one chunk: (C + 1)**2 nodes from node (cx*C, cz*C), flat.

    A pure function of its arguments, cached because neighbouring tiles (and
    rules sharing a mask) read the same chunks; whatever is cached, values are
    the same as evaluated directly.
    """
    i = np.arange(cx * _CHUNK, (cx + 1) * _CHUNK + 1, dtype=np.int64)
    k = np.arange(cz * _CHUNK, (cz + 1) * _CHUNK + 1, dtype=np.int64)
    v = _mask_nodes(key, scale_m, i[None, :], k[:, None]).ravel()
    v.flags.writeable = False
    return v


def _mask_nodes(key: int, scale_m: float, i, k) -> np.ndarray:
    """Mask values (float32: plenty for a threshold) at integer lattice nodes."""
    step = scale_m / _MASK_STEPS
    return ndtr(fbm(key, i * step, k * step, scale_m, _MASK_OCTAVES) / _MASK_SIGMA).astype(np.float32)


def mask_value(world: WorldSpec, scale_m: float, x, z) -> np.ndarray:
    """Mask noise in [0, 1] (about uniform) at x, z (broadcast shape); seed and scale_m only.

    Defined as the bilinear interpolation of Phi(fbm / sigma) sampled on a
    world-anchored lattice of spacing scale_m / 16: its smallest octave has a
    wavelength of scale_m / 4, so the interpolation is invisible, and the
    lattice values are computed once per chunk of 64 x 64 cells, not per plant.
    """
    if isinstance(scale_m, bool) or not isinstance(scale_m, numbers.Real) or not 0 < scale_m < math.inf:
        raise ValueError(f"mask_value: scale_m must be a positive finite number, got {scale_m!r}")
    return _field(*_mask_field(world, scale_m), x, z)


def _mask_field(world: WorldSpec, scale_m: float) -> tuple[int, float]:
    """(hash key, scale) of the mask field of wavelength scale_m."""
    return derive_key(world.seed, "mask", float(scale_m)), float(scale_m)


def moisture_value(world: WorldSpec, x, z) -> np.ndarray:
    """The world's moisture in [0, 1] (about uniform) at x, z (broadcast shape):
    a field like :func:`mask_value`'s of wavelength ``world.moisture_scale``,
    with its own key, so it is independent of every mask."""
    return _field(*_moisture_field(world), x, z)


def _moisture_field(world: WorldSpec) -> tuple[int, float]:
    return derive_key(world.seed, "moisture"), world.moisture_scale


def clearing_value(world: WorldSpec, x, z) -> np.ndarray:
    """The world's clearing noise in [0, 1] at x, z (broadcast shape): a
    clearing where it is below ``world.clearings[1]``; 1 (never a clearing)
    in a world without clearings."""
    if world.clearings is None:
        x, z = np.broadcast_arrays(np.asarray(x, dtype=np.float64), np.asarray(z, dtype=np.float64))
        return np.ones(x.shape)
    return _field(*_clearing_field(world), x, z)


def _clearing_field(world: WorldSpec) -> tuple[int, float]:
    return derive_key(world.seed, "clearing", world.clearings[0]), world.clearings[0]


# Margin of the settled lattice cells of _field_keep: the interpolation of
# float64 corner values in [0, 1] errs by about 1e-15 at most.
_SETTLED = 1e-9
_OUT, _IN, _UNSETTLED = 0, 1, 2
# Below this many points interpolating them all costs no more than the
# lookups (measured: even at 6,000 to 12,000 points, twice as fast at 20,000).
_SETTLE_POINTS = 10000


@lru_cache(maxsize=512)  # int8 chunks of 4 KiB: at most 2 MiB
def _chunk_states(key: int, scale_m: float, cx: int, cz: int, lo: float, hi: float) -> np.ndarray:
    """Per lattice cell of chunk (cx, cz) (C x C cells, rows of z, flat):
    _IN where every value interpolated in it lies in [lo, hi], _OUT where
    none does, by the margin _SETTLED; _UNSETTLED elsewhere. The bilinear
    interpolation is a convex combination of the cell's four corners, so it
    lies between their least and greatest value."""
    v = _mask_chunk(key, scale_m, cx, cz).reshape(_CHUNK + 1, _CHUNK + 1).astype(np.float64)
    corners = (v[:-1, :-1], v[:-1, 1:], v[1:, :-1], v[1:, 1:])
    least = np.minimum(np.minimum(corners[0], corners[1]), np.minimum(corners[2], corners[3]))
    most = np.maximum(np.maximum(corners[0], corners[1]), np.maximum(corners[2], corners[3]))
    state = np.full(least.shape, _UNSETTLED, np.int8)
    state[(least >= lo + _SETTLED) & (most <= hi - _SETTLED)] = _IN
    state[(most < lo - _SETTLED) | (least > hi + _SETTLED)] = _OUT
    state = state.ravel()
    state.flags.writeable = False
    return state


def _field_keep(field: tuple[int, float], x: np.ndarray, z: np.ndarray, lo: float, hi: float,
                exact: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """exact(_field(*field, x, z)) for 1-d x, z, where ``exact`` keeps
    values inside [lo, hi] (ends either way) and drops those outside.

    Most points lie in lattice cells whose four corners settle the test (all
    well inside or all well outside, :func:`_chunk_states`); only the others
    are interpolated, so the result is the same at a fraction of the cost.
    """
    key, scale_m = field
    if x.size < _SETTLE_POINTS:
        return exact(_field(key, scale_m, x, z))
    step = scale_m / _MASK_STEPS
    cx0, cz0, ncx, ncz = _chunk_range(x, z, step)
    if ncx * ncz > 64:  # scattered points: interpolate them all
        return exact(_field(key, scale_m, x, z))
    w = ncx * _CHUNK
    grid = np.empty((ncz * _CHUNK, w), np.int8)
    for a in range(ncz):
        for b in range(ncx):
            grid[a * _CHUNK:(a + 1) * _CHUNK, b * _CHUNK:(b + 1) * _CHUNK] = \
                _chunk_states(key, scale_m, cx0 + b, cz0 + a, lo, hi).reshape(_CHUNK, _CHUNK)
    state = np.empty(x.shape[0], np.int8)
    _cell_states(grid.ravel(), w, cx0 * _CHUNK, cz0 * _CHUNK, step, x, z, state)
    ok = state == _IN
    open_ = np.flatnonzero(state == _UNSETTLED)
    if open_.size:
        ok[open_] = exact(_field(key, scale_m, np.take(x, open_), np.take(z, open_)))
    return ok


def _chunk_range(x, z, step):
    """(cx0, cz0, ncx, ncz): the chunks of lattice spacing step covering the
    points (x, z): x / step and floor are monotonic, so the least cell is
    floor(min(x) / step)."""
    ix0, ix1 = math.floor(x.min() / step), math.floor(x.max() / step)
    iz0, iz1 = math.floor(z.min() / step), math.floor(z.max() / step)
    cx0, cz0 = ix0 // _CHUNK, iz0 // _CHUNK
    return cx0, cz0, ix1 // _CHUNK - cx0 + 1, iz1 // _CHUNK - cz0 + 1


@kernel
def _cell_states(grid, w, ox, oz, step, x, z, state):
    """state (N,) int8: the entry of each point's lattice cell (floor(x /
    step), floor(z / step)) in grid (rows of w cells from cell (ox, oz), flat)."""
    for p in range(x.shape[0]):
        i, k = np.int64(np.floor(x[p] / step)) - ox, np.int64(np.floor(z[p] / step)) - oz
        state[p] = grid[k * w + i]


@kernel
def _interpolate(grid, w, ox, oz, step, x, z, out):
    """out (N,) float64: the bilinear interpolation at the points (x, z) of
    grid (rows of w float64 nodes from node (ox, oz), flat, spacing step):
    a = v00 + fx (v10 - v00), b likewise, a + fz (b - a)."""
    for p in range(x.shape[0]):
        gx, gz = x[p] / step, z[p] / step
        fx0, fz0 = np.floor(gx), np.floor(gz)
        fx, fz = gx - fx0, gz - fz0
        f = (np.int64(fz0) - oz) * w + (np.int64(fx0) - ox)
        v00, v10, v01, v11 = grid[f], grid[f + 1], grid[f + w], grid[f + w + 1]
        a = (v10 - v00) * fx + v00
        b = (v11 - v01) * fx + v01
        out[p] = (b - a) * fz + a


def _field(key: int, scale_m: float, x, z) -> np.ndarray:
    """A lattice noise field of :func:`mask_value`'s kind under hash key ``key``."""
    x, z = np.broadcast_arrays(np.asarray(x, dtype=np.float64), np.asarray(z, dtype=np.float64))
    shape = x.shape
    x, z = x.ravel(), z.ravel()
    if x.size == 0:
        return np.zeros(shape)
    step = scale_m / _MASK_STEPS
    cx0, cz0, ncx, ncz = _chunk_range(x, z, step)
    if ncx * ncz <= 64:
        # Stitch the cached chunks covering the points (they share edge nodes).
        w, hgt = ncx * _CHUNK + 1, ncz * _CHUNK + 1
        grid = np.empty((hgt, w))  # float64: the interpolation stays float64
        for a in range(ncz):
            for b in range(ncx):
                chunk = _mask_chunk(key, scale_m, cx0 + b, cz0 + a).reshape(_CHUNK + 1, _CHUNK + 1)
                grid[a * _CHUNK:(a + 1) * _CHUNK + 1, b * _CHUNK:(b + 1) * _CHUNK + 1] = chunk
        out = np.empty(x.shape[0])
        _interpolate(grid.ravel(), w, cx0 * _CHUNK, cz0 * _CHUNK, step, x, z, out)
        return out.reshape(shape)
    # Scattered points: evaluate their corner nodes directly (the same values)
    # and interpolate as _interpolate does, in place on the corner arrays.
    gx, gz = x / step, z / step
    fx0, fz0 = np.floor(gx), np.floor(gz)
    fx, fz = gx - fx0, gz - fz0
    ix, iz = fx0.astype(np.int64), fz0.astype(np.int64)
    v00, v10, v01, v11 = (_mask_nodes(key, scale_m, ix + a, iz + b).astype(np.float64)
                          for a, b in ((0, 0), (1, 0), (0, 1), (1, 1)))
    v10 -= v00
    v10 *= fx
    v10 += v00
    v11 -= v01
    v11 *= fx
    v11 += v01
    v11 -= v10
    v11 *= fz
    v11 += v10
    return v11.reshape(shape)


def _check_tile(world: WorldSpec, tx, tz):
    if not isinstance(world, WorldSpec):
        raise ValueError(f"world must be a WorldSpec, got {type(world).__name__}")
    return check_tile_index(world.tile_size, tx, tz)


@kernel
def _throw(key, ix_first, iz_first, w, hgt, c, rho2, keep32, h, gx, gz, dead):
    """Steps 1-3 on a padded grid of hgt rows of w cells from cell (ix_first,
    iz_first), size c, into its flat (hgt * w,) arrays: h the uint64 cell
    hashes, gx, gz the float64 candidate positions, dead whether step 2 or 3
    removes the candidate (ring cells' flags are not meaningful).

    rho2 float32, keep32 uint64: :class:`_Plan`'s. The hash of cell (i, k) is
    hash_ints(key, i, k), whichever grid it is part of.
    """
    n = w * hgt
    ux, uz, prio = np.empty(n, np.float32), np.empty(n, np.float32), np.empty(n, np.uint64)
    cols = np.empty(w, np.uint64)
    for j in range(w):
        cols[j] = hash1(key, ix_first + j)  # hash_ints' first round, once per column
    for r in range(hgt):
        kz = np.uint64(iz_first + r) * GOLDEN
        for j in range(w):
            a = r * w + j
            hb = mix1(cols[j] ^ kz)
            h[a] = hb
            # Jitter as 24-bit fractions of the cell: exact in float32, so
            # distances can be taken in cell units in float32 and stay
            # exactly symmetric.
            ux[a] = np.float32(hb >> _S40) * _INV24
            uz[a] = np.float32((hb >> _S16) & _LOW24) * _INV24
            g = mix1(hb ^ _SALT_PRIORITY)
            prio[a] = g >> _S32
            dead[a] = (g & _LOW32) >= keep32
            # float32 jitter + integer cell, in float64, times the cell size.
            gx[a] = (np.float64(ux[a]) + np.float64(ix_first + j)) * c
            gz[a] = (np.float64(uz[a]) + np.float64(iz_first + r)) * c
    # Each neighbour pair once, for both of its cells, on the flat grid: a
    # pair that wraps around a row end joins two ring cells, whose results
    # are never read. One offset at a time and without branches (whether a
    # pair is close is a coin toss), so the compiler vectorises each loop.
    ka, kb = np.empty(n, np.bool_), np.empty(n, np.bool_)
    for q in range(4):
        dx, dz, fx, fz = _HALF_DX[q], _HALF_DZ[q], _HALF_FX[q], _HALF_FZ[q]
        o = dz * w + dx
        m = n - o
        for a in range(m):
            t = ux[a + o] - ux[a]
            if dx:  # adding 0 could only turn -0 into +0, which squares the same
                t += fx
            s = uz[a + o] - uz[a]
            if dz:
                s += fz
            close = t * t + s * s < rho2
            # >= : equal priorities remove both, which keeps the rule symmetric.
            ka[a] = close & (prio[a + o] >= prio[a])
            kb[a] = close & (prio[a] >= prio[a + o])
        for a in range(m):
            dead[a] |= ka[a]
        for a in range(m):
            dead[a + o] |= kb[a]


def _candidates(plan: _Plan, box, blockers=()):
    """Steps 1-3 for one rule inside box = (x0, z0, x1, z1) (half-open), and
    the precedence checks ``blockers`` ((bx, bz, R): plants of a higher rule).

    Returns (x, z, h, cells, geometry): float64 positions and flat
    padded-grid cells of the M survivors, in cell order (row-major z, x), and
    the uint64 hashes of the whole padded grid (the filters carry only cells;
    a plant's hash is read at the end); geometry = (ix_first, iz_first, width,
    height) of the padded grid, which the precedence check uses as a
    ready-made spatial index.
    """
    x0, z0, x1, z1 = box
    c = plan.cell
    ix0, ix1 = math.floor(x0 / c), math.floor(x1 / c)
    iz0, iz1 = math.floor(z0 / c), math.floor(z1 / c)
    nx, nz = ix1 - ix0 + 1, iz1 - iz0 + 1
    # One ring of extra cells: the neighbours that the dart throwing reads.
    w, n = nx + 2, (nx + 2) * (nz + 2)
    h, gx, gz, dead = np.empty(n, np.uint64), np.empty(n), np.empty(n), np.empty(n, bool)
    _throw(np.uint64(plan.key), ix0 - 1, iz0 - 1, w, nz + 2, c, plan.rho2, np.uint64(plan.keep32), h, gx, gz, dead)
    for bx, bz, rad in blockers:
        _block(dead, gx, gz, w, ix0 - 1, iz0 - 1, c, bx, bz, rad, math.ceil(rad / c))
    ring = dead.reshape(-1, w)
    ring[0] = ring[-1] = ring[:, 0] = ring[:, -1] = True  # the ring only serves the dart throwing
    _outside_box(ring, gx.reshape(-1, w), gz.reshape(-1, w), box)
    f = np.flatnonzero(~dead)
    return np.take(gx, f), np.take(gz, f), h, f, (ix0 - 1, iz0 - 1, w, nz + 2)


def _outside_box(dead, gx, gz, box):
    """Marks dead (in place) the cells of the padded grid (rows of z, ring
    included; dead, gx, gz of shape (rows, w)) whose candidate lies outside
    the half-open box (x0, z0, x1, z1) of the grid's cells.

    Only the first real column and row and the last two can hold one: with
    i0 = floor(x0 / c), x0 < (i0 + 1) c, so every candidate of a later cell
    passes x >= x0 (rounding is monotonic); with i1 = floor(x1 / c), (i1 - 1) c
    lies about c below x1, so the candidates of cells before i1 - 1 pass
    x < x1; z likewise. The other cells need no comparison.
    """
    x0, z0, x1, z1 = box
    dead[:, 1] |= gx[:, 1] < x0
    dead[:, -3:-1] |= gx[:, -3:-1] >= x1
    dead[1] |= gz[1] < z0
    dead[-3:-1] |= gz[-3:-1] >= z1


@kernel
def _block(dead, gx, gz, w, ix_first, iz_first, c, bx, bz, rad, k):
    """Marks dead (in place) the cells whose candidate lies closer than rad to
    one of the points (bx, bz) ((P,) float64), visiting the (2k + 1)**2
    cells around each point; k * c >= rad, so no candidate closer than rad
    is missed. Beyond the grid the cells clip to its edge.

    dead, gx, gz: flat padded grid (rows of w cells from cell (ix_first,
    iz_first), size c) of flags and candidate positions.
    """
    hgt = dead.shape[0] // w
    r2 = rad * rad
    for p in range(bx.shape[0]):
        px, pz = bx[p], bz[p]
        ci, ck = np.int64(np.floor(px / c)) - ix_first, np.int64(np.floor(pz / c)) - iz_first
        i0, i1 = min(max(ci - k, 0), w - 1), min(max(ci + k, 0), w - 1)
        k0, k1 = min(max(ck - k, 0), hgt - 1), min(max(ck + k, 0), hgt - 1)
        for row in range(k0, k1 + 1):
            for col in range(i0, i1 + 1):
                f = row * w + col
                dx, dz = gx[f] - px, gz[f] - pz
                if dx * dx + dz * dz < r2:
                    dead[f] = True


def _keep(ok: np.ndarray, *arrays: np.ndarray) -> tuple:
    """The arrays (each of ok's shape, read flat) at the True entries of ok, 1-d.

    A take at ``flatnonzero(ok)`` gives the same values as boolean indexing
    and is 2 to 7 times faster where ok mixes True and False at random (a
    mask, a precedence check), on which boolean indexing mispredicts its
    branches; where almost all are True (the tile's inside) boolean indexing
    is the faster (measured).
    """
    if np.count_nonzero(ok) > 0.95 * ok.size:
        return tuple(a[ok] for a in arrays)
    f = np.flatnonzero(ok)
    return tuple(np.take(a, f) for a in arrays)


def _clip(box, extent):
    if extent is None:
        return box
    b = (max(box[0], extent[0]), max(box[1], extent[1]), min(box[2], extent[2]), min(box[3], extent[3]))
    return b if b[0] < b[2] and b[1] < b[3] else None


def _tile_box(world: WorldSpec, tx: int, tz: int, n: int = 1):
    """Box of the n x n base tiles from (tx, tz), from integer tile bounds so
    that neighbouring tiles and blocks share their border values bit for bit."""
    ts = world.tile_size
    return (tx * ts, tz * ts, (tx + n) * ts, (tz + n) * ts)


def _region_arrays(world: WorldSpec, tile, heights: bool = True):
    """Per rule index: (x, z, y, h) of the final plants in box ``tile`` =
    (x0, z0, x1, z1), half-open (float64, uint64). The plants of a box are
    exactly the union of those of the tiles it is made of. With ``heights``
    False (counting), y is None wherever the terrain filters did not need it,
    and h is None."""
    if tile[0] >= tile[2] or tile[1] >= tile[3] or _clip(tile, world.extent) is None:
        return {}
    plans = [p for p in _plans(world) if world.species[p.index].density > 0.0]
    final, out = {}, {}
    # Highest rank first: a rule's precedence check needs the final plants of
    # the ranks above it. Every filter only removes candidates, so they run
    # cheapest first: the terrain (the dearest) only on what is left.
    for plan in plans:
        i = plan.index
        rule = world.species[i]
        g = plan.halo
        box = _clip((tile[0] - g, tile[1] - g, tile[2] + g, tile[3] + g), world.extent)
        if box is None:
            continue
        # Each precedence check runs from whichever side visits fewer cells:
        # from the higher rule's plants over this rule's dense candidate grid
        # (before compaction), or from this rule's survivors over the higher
        # rule's grid. Both evaluate the same distances, so the result is the same.
        expected = rule.density / 1e4 * (box[2] - box[0]) * (box[3] - box[1]) * plan.mask_share
        dense, sparse = [], []
        for j, rad in plan.checks:
            if j in final:
                bx, bz = final[j][:2]
                k = math.ceil(rad / plan.cell)
                if _DENSE_COST * bx.shape[0] * (2 * k + 1) ** 2 < expected * 9:
                    dense.append((bx, bz, rad))
                else:
                    sparse.append((j, rad))
        x, z, h, cells, geometry = _candidates(plan, box, dense)
        if rule.mask is not None and x.size:
            scale_m, threshold, invert = rule.mask
            if invert:
                ok = _field_keep(_mask_field(world, scale_m), x, z, -math.inf, threshold, lambda m: m < threshold)
            else:
                ok = _field_keep(_mask_field(world, scale_m), x, z, threshold, math.inf, lambda m: m >= threshold)
            x, z, cells = _keep(ok, x, z, cells)
        ok = _landscape(world, rule, x, z) if x.size else None
        if ok is not None:
            x, z, cells = _keep(ok, x, z, cells)
        for j, rad in sparse:
            if not x.size:
                break
            free = ~_near(_grid_of(final[j]), x, z, rad)
            x, z, cells = _keep(free, x, z, cells)
        lo, hi = rule.elevation
        if world.water_level is not None:
            lo = max(lo, world.water_level)  # no plants in the water
        bottom, top = height_bounds(world)
        slack = 1e-3 * (top - bottom)  # float32 rounding of the noise aside
        if rule.max_slope < 90.0 or lo > bottom - slack or hi < top + slack:
            if rule.max_slope < 90.0:
                y, gx, gz = height_and_gradient(world, x, z)
                ok = (y >= lo) & (y <= hi) & (gx * gx + gz * gz <= math.tan(math.radians(rule.max_slope)) ** 2)
            else:
                y = height(world, x, z)
                ok = (y >= lo) & (y <= hi)
            if not ok.all():
                x, z, y, cells = _keep(ok, x, z, y, cells)
        else:
            y = None  # the terrain cannot remove any: heights later, for the tile only
        if plan.targeted:
            final[i] = [x, z, cells, geometry, plan.cell]  # gridded on first use by _grid_of
        if g > 0.0:
            inside = (x >= tile[0]) & (x < tile[2]) & (z >= tile[1]) & (z < tile[3])
            x, z, cells = _keep(inside, x, z, cells)
            y = None if y is None else _keep(inside, y)[0]
        out[i] = (x, z, y, np.take(h, cells) if heights else None)
    later = [i for i in out if out[i][2] is None]
    if later and heights:
        ys = height(world, np.concatenate([out[i][0] for i in later]), np.concatenate([out[i][1] for i in later]))
        start = 0
        for i in later:
            x, z, _, hh = out[i]
            out[i] = (x, z, ys[start:start + x.shape[0]], hh)
            start += x.shape[0]
    return out


def _landscape(world: WorldSpec, rule, x, z):
    """Which of the points (x, z) the rule's moisture range and clearing mode
    keep (bool array), or None when they keep all."""
    ok = None
    lo, hi = rule.moisture
    if lo > 0.0 or hi < 1.0:
        ok = _field_keep(_moisture_field(world), x, z, lo, hi, lambda m: (m >= lo) & (m <= hi))
    if rule.clearing != "any" and world.clearings is not None:
        _, threshold, edge = world.clearings
        field = _clearing_field(world)
        if rule.clearing == "outside":
            keep = _field_keep(field, x, z, threshold, math.inf, lambda c: c >= threshold)
        elif rule.clearing == "forest":
            keep = _field_keep(field, x, z, threshold - edge, math.inf, lambda c: c >= threshold - edge)
        elif rule.clearing == "inside":
            keep = _field_keep(field, x, z, -math.inf, threshold - edge, lambda c: c < threshold - edge)
        else:  # "edge"
            keep = _field_keep(field, x, z, threshold - edge, threshold + edge,
                               lambda c: np.abs(c - threshold) <= edge)
        ok = keep if ok is None else ok & keep
    return ok


def _grid_of(entry):
    """Padded-grid arrays of a rule's final plants, built once from its entry
    [x, z, cells, geometry, cell size] of _region_arrays: positions (inf
    where none) and whether any of the 3 x 3 cells around a cell holds one."""
    if len(entry) == 5:
        x, z, cells, (ix_first, iz_first, w, hgt), cell = entry
        gx = np.full(w * hgt, np.inf)
        gz = np.full(w * hgt, np.inf)
        gx[cells] = x
        gz[cells] = z
        n = w * hgt
        any9 = np.zeros(n, bool)
        any9[cells] = True
        for o in (1, w):  # separable 3 x 3 dilation (a row wrap only touches ring cells)
            grown = any9.copy()
            grown[o:] |= any9[:n - o]
            grown[:n - o] |= any9[o:]
            any9 = grown
        entry.append((gx, gz, any9, ix_first, iz_first, w, cell))
    return entry[5]


def _near(grid, x, z, rad):
    """Whether a plant of the gridded rule is closer than rad to each (x, z) ((N,) float64)."""
    gx, gz, any9, ix_first, iz_first, w, cell = grid
    near = np.empty(x.shape[0], bool)
    _near_kernel(gx, gz, any9, ix_first, iz_first, w, cell, x, z, rad, near)
    return near


@kernel
def _near_kernel(gx, gz, any9, ix_first, iz_first, w, cell, x, z, rad, near):
    """:func:`_near` into near. rad <= the gridded rule's min_distance < its
    cell size (rho <= 0.9), so the 3 x 3 cells around a point hold every
    candidate closer than rad; points with none there are free without a distance."""
    r2 = rad * rad
    for p in range(x.shape[0]):
        near[p] = False
        flat = (np.int64(np.floor(z[p] / cell)) - iz_first) * w + (np.int64(np.floor(x[p] / cell)) - ix_first)
        # Compiled code checks no bounds: a point off the grid is an error here.
        if flat < 0 or flat >= any9.shape[0]:
            raise RuntimeError("_near: a point lies outside the padded grid it is checked against")
        if not any9[flat]:
            continue
        if flat - (w + 1) < 0 or flat + w + 1 >= gx.shape[0]:
            raise RuntimeError("_near: a point lies outside the padded grid it is checked against")
        for q in range(9):  # the 3 x 3 cells, until one holds a plant closer than rad
            f = flat + (q // 3 - 1) * w + (q % 3 - 1)
            ex, ez = gx[f] - x[p], gz[f] - z[p]
            if ex * ex + ez * ez < r2:
                near[p] = True
                break


def _looks(world: WorldSpec, index: int, h: np.ndarray):
    """Rotation and scale (float32) of plants from their cell hashes."""
    g = mix64(h ^ _SALT_LOOK)
    rot = ((g >> _S32).astype(np.float64) * (2 * np.pi / 4294967296.0)).astype(np.float32)
    np.minimum(rot, _BELOW_TWO_PI, out=rot)
    lo, hi = world.species[index].scale
    sc = (lo + (g & _LOW32).astype(np.float64) * ((hi - lo) / 4294967295.0)).astype(np.float32)
    return rot, sc


def _to_plants(world: WorldSpec, arrays: dict) -> TilePlants:
    if not arrays:
        return TilePlants.empty()
    pos, rot, sc, sp = [], [], [], []
    for i in sorted(arrays):
        x, z, y, h = arrays[i]
        p = np.empty((x.shape[0], 3), np.float32)  # cast straight in: no float64 (N, 3) stack
        p[:, 0], p[:, 1], p[:, 2] = x, y, z
        pos.append(p)
        r, s = _looks(world, i, h)
        rot.append(r)
        sc.append(s)
        sp.append(np.full(x.shape[0], i, np.uint8))
    return TilePlants(np.concatenate(pos), np.concatenate(rot), np.concatenate(sc), np.concatenate(sp))


def _bounds_below(v: np.ndarray, bounds: list) -> np.ndarray:
    """uint16 count of the ascending bounds <= each v (searchsorted, side
    "right"): with the < 16 bounds of a block, one comparison pass per bound
    is some 15 times faster than a binary search per element."""
    k = np.zeros(v.shape[0], np.uint16)
    for b in bounds:
        k += v >= b
    return k


@lru_cache(maxsize=_BLOCKS)
def _tile_block(world: WorldSpec, bx: int, bz: int, n: int):
    """The plants of the n x n tiles from (bx, bz), generated at once and
    sorted by tile (row-major), each tile's in its own order (species, then
    cell): (TilePlants, start of each tile and the end). A block is a pure
    function of its arguments, so whatever is cached, tiles are the same."""
    arrays = _region_arrays(world, _tile_box(world, bx, bz, n))
    plants = _to_plants(world, arrays)
    if not arrays:
        return plants, np.zeros(n * n + 1, np.int64)
    # A plant's tile from its float64 position and the tile bounds of
    # _tile_box (float32 positions may round across a border).
    ts = world.tile_size
    x = np.concatenate([arrays[i][0] for i in sorted(arrays)])
    z = np.concatenate([arrays[i][1] for i in sorted(arrays)])
    kx = _bounds_below(x, [(bx + k) * ts for k in range(1, n)])
    kz = _bounds_below(z, [(bz + k) * ts for k in range(1, n)])
    # uint16 keys (n <= 16): numpy's stable sort is then a radix sort, some
    # 10 times faster than on int64, and the same order.
    kz *= np.uint16(n)
    tile = kz + kx
    order = np.argsort(tile, kind="stable")
    starts = np.concatenate([[0], np.cumsum(np.bincount(tile, minlength=n * n))])
    fields = (plants.positions, plants.rotation, plants.scale, plants.species)
    return TilePlants(*(np.take(a, order, axis=0) for a in fields)), starts


def plants_in_tile(world: WorldSpec, tx: int, tz: int) -> TilePlants:
    """All plants of base tile (tx, tz): x in [tx*S, (tx+1)*S), z likewise, S = tile_size.

    Sparse tiles are generated a block of tiles at a time (the block is
    cached, so its neighbours come almost for free): the same plants as
    generated alone. Raises ValueError for non-integer tiles or tiles beyond
    MAX_ABS_COORD.
    """
    tx, tz = _check_tile(world, tx, tz)
    n, ox, oz = _block_grid(world)
    bx, bz = tx - (tx - ox) % n, tz - (tz - oz) % n
    if n == 1 or max(abs(bx), abs(bz), abs(bx + n), abs(bz + n)) * world.tile_size > MAX_ABS_COORD:
        return _to_plants(world, _region_arrays(world, _tile_box(world, tx, tz)))
    block, starts = _tile_block(world, bx, bz, n)
    k = (tz - bz) * n + (tx - bx)
    part = slice(starts[k], starts[k + 1])
    return TilePlants(block.positions[part].copy(), block.rotation[part].copy(),
                      block.scale[part].copy(), block.species[part].copy())


def plants_in_region(world: WorldSpec, region) -> TilePlants:
    """All plants in the half-open box region (x0, z0, x1, z1), generated at once.

    The same plants as the tiles covering it, cropped to it, but ordered by
    species, then cell over the whole region. Handy for blocks of tiles (a
    far tile of 2**L x 2**L base tiles); memory grows with the region.
    """
    r = _check_region(world, region)
    return _to_plants(world, _region_arrays(world, r))


def _check_region(world: WorldSpec, region):
    if region is None:
        if world.extent is None:
            raise ValueError(f"world {world.name!r} is unbounded: pass a region (x0, z0, x1, z1)")
        return tuple(world.extent)
    if isinstance(region, (str, bytes)) or not hasattr(region, "__len__") or len(region) != 4:
        raise ValueError(f"region must be (x0, z0, x1, z1), got {region!r}")
    if not all(isinstance(v, numbers.Real) and not isinstance(v, bool) for v in region):
        raise ValueError(f"region {region!r} must hold four numbers")
    r = tuple(float(v) for v in region)
    if not all(math.isfinite(v) and abs(v) <= MAX_ABS_COORD for v in r):
        raise ValueError(f"region {region!r} must be finite and within +-{MAX_ABS_COORD:g} m")
    if not (r[0] < r[2] and r[1] < r[3]):
        raise ValueError(f"region {region!r} is inverted or empty: need x0 < x1 and z0 < z1")
    return r


def _tile_range(world: WorldSpec, r):
    """Inclusive (tx0, tz0, tx1, tz1) of the tiles meeting region r, or None."""
    if world.extent is not None:
        r = _clip(r, world.extent)
        if r is None:
            return None
    ts = world.tile_size
    return (math.floor(r[0] / ts), math.floor(r[1] / ts), math.ceil(r[2] / ts) - 1, math.ceil(r[3] / ts) - 1)


def tiles_in_region(world: WorldSpec, region=None) -> Iterator[tuple[int, int]]:
    """Base tiles (tx, tz) meeting the half-open region [x0, x1) x [z0, z1), rows of z.

    region: (x0, z0, x1, z1) metres, or None for the world's extent (an error for
    an unbounded world). Tiles outside a bounded world's extent are skipped.
    """
    tr = _tile_range(world, _check_region(world, region))
    if tr is None:
        return iter(())
    tx0, tz0, tx1, tz1 = tr
    return ((tx, tz) for tz in range(tz0, tz1 + 1) for tx in range(tx0, tx1 + 1))


@lru_cache(maxsize=64)
def _block_side(world: WorldSpec) -> int:
    """Tiles per side of the blocks generated at once: up to about
    _BLOCK_CELLS candidate cells each, so per-call overhead is amortised
    while the peak memory stays about 16 MiB whatever the region. A bounded
    world is cut into as few blocks per side as that allows, of equal sides
    (20 tiles: 4 blocks of 5, not 6 + 6 + 6 + 2, whose halos cost more)."""
    cells = sum((world.tile_size / p.cell) ** 2 for p in _plans(world)
                if world.species[p.index].density > 0.0)
    n = max(1, min(16, int(math.sqrt(_BLOCK_CELLS / max(cells, 1.0)))))
    if world.extent is not None:
        tx0, tz0, tx1, tz1 = _tile_range(world, world.extent)
        span = max(tx1 - tx0, tz1 - tz0) + 1
        n = -(-span // -(-span // n))
    return n


@lru_cache(maxsize=64)
def _block_grid(world: WorldSpec) -> tuple[int, int, int]:
    """(n, tx0, tz0): plants_in_tile's cached blocks of n x n tiles start at
    tile (tx0, tz0) (a bounded world's first tile, so no block is wasted on
    its outside) plus multiples of n."""
    if world.extent is None:
        return _block_side(world), 0, 0
    tx0, tz0, _, _ = _tile_range(world, world.extent)
    return _block_side(world), tx0, tz0


def count_plants(world: WorldSpec, region=None,
                 progress: Callable[[int, int], None] | None = None) -> dict[str, int]:
    """Plants per species name in region (x0, z0, x1, z1) or the whole extent.

    Generates block by block (a few tiles at a time; the same plants as tile by
    tile) and keeps only the counts, so memory stays flat. ``progress(done,
    total)`` is called after each block with the number of tiles done. Rules
    sharing a species name are summed.
    """
    r = _check_region(world, region)
    counts = np.zeros(len(world.species), np.int64)
    tr = _tile_range(world, r)
    if tr is not None:
        tx0, tz0, tx1, tz1 = tr
        total = (tx1 - tx0 + 1) * (tz1 - tz0 + 1)
        n = _block_side(world)
        done = 0
        for bz in range(tz0, tz1 + 1, n):
            for bx in range(tx0, tx1 + 1, n):
                b = _tile_box(world, bx, bz, n)
                box = (max(b[0], r[0]), max(b[1], r[1]), min(b[2], r[2]), min(b[3], r[3]))
                for i, (x, _, _, _) in _region_arrays(world, box, heights=False).items():
                    counts[i] += x.shape[0]
                done += (min(bx + n, tx1 + 1) - bx) * (min(bz + n, tz1 + 1) - bz)
                if progress is not None:
                    progress(done, total)
    out: dict[str, int] = {}
    for rule, c in zip(world.species, counts):
        out[rule.species] = out.get(rule.species, 0) + int(c)
    return out
