"""The canopy's shadow on the ground beyond the shadow map: a leaf-area grid per far tile.

Past the near and middle rings no shadow map is drawn; there the ground under a
far or horizon tile is darkened by the light its canopy lets through, after the
Beer-Lambert law of canopy gap fraction (Monsi and Saeki): the sun reaches the
ground with probability exp(-K * LAI / sin(elevation)), LAI the one-sided leaf
area per ground area above the point and K = 0.5 for leaves of random
orientation. The leaf area comes from the tile's own cards (their area times the
share of it their coverage fills), so clearings in a far tile stay lit and dense
stands go dark, and the grid is built once, when the tile is uploaded.
"""
from __future__ import annotations

import numpy as np

from shared.cloud.asset import BillboardCloud
from shared.cloud.cards import cloud_cards

EXTINCTION = 0.5   # K: projected leaf area per unit leaf area, random leaf angles
GRID = 32          # cells per side of a far tile's grid


def card_fill(cloud: BillboardCloud) -> float:
    """The share of its cards' area a cloud's coverage fills (covered texels over card texels)."""
    cards = cloud_cards(cloud)
    if len(cards.triangles) == 0:
        return 0.0
    h, w = cloud.color.shape[:2]
    uv = cards.uvs[cards.triangles].astype(np.float64)                         # (T, 3, 2)
    e1, e2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    card_texels = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]).sum() * w * h
    covered = np.count_nonzero(cloud.color[..., 3] >= 128)
    return float(min(1.0, covered / max(card_texels, 1.0)))


def leaf_area_grid(positions: np.ndarray, triangles: np.ndarray, fill: np.ndarray, lo, size,
                   grid: int = GRID) -> tuple[np.ndarray, float]:
    """(grid, grid) float32 leaf area index over the ground box ``lo`` (x, z) .. ``lo + size``,
    rows along z, and the leaf-area-weighted mean height of the leaves above ``lo``'s floor.

    positions (V, 3) world metres; triangles (T, 3) vertex indices; fill (T,) the share of
    each triangle its coverage fills. Each triangle's area lands in the cell of its centroid
    (far tiles' cards are a few metres across, cells of a level-0 tile 1.6 m).
    """
    p = np.asarray(positions, np.float64).reshape(-1, 3)
    t = np.asarray(triangles, np.int64).reshape(-1, 3)
    f = np.asarray(fill, np.float64).reshape(-1)
    if len(f) != len(t):
        raise ValueError(f"fill has {len(f)} values for {len(t)} triangles")
    lo, size = np.asarray(lo, np.float64).reshape(2), np.asarray(size, np.float64).reshape(2)
    if np.any(size <= 0):
        raise ValueError(f"ground box size {size.tolist()} must be positive")
    out = np.zeros((grid, grid), np.float64)
    if len(t) == 0:
        return out.astype(np.float32), 0.0
    v = p[t]                                                                   # (T, 3, 3)
    area = 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1) * f
    c = v.mean(axis=1)
    cell = np.clip(((c[:, [0, 2]] - lo) / size * grid).astype(np.int64), 0, grid - 1)
    np.add.at(out, (cell[:, 1], cell[:, 0]), area)
    out /= float(np.prod(size)) / grid ** 2
    floor = p[:, 1].min()
    height = float((area * (c[:, 1] - floor)).sum() / max(area.sum(), 1e-9))
    return out.astype(np.float32), height


def far_tile_canopy(tile, fills) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(LAI grid, ground lo (2,), size (2,), mean leaf height) of a merged far tile
    (:class:`shared.world.far_tile.FarTile`); ``fills`` (L,) :func:`card_fill` of each layer's cloud."""
    lo, hi = np.asarray(tile.bounds, np.float64)
    tris = np.asarray(tile.indices, np.int64).reshape(-1, 3)
    layer = tile.vertices["layer"][tris[:, 0]].astype(np.int64)
    ground_lo, size = lo[[0, 2]], np.maximum(hi[[0, 2]] - lo[[0, 2]], 1e-3)
    lai, height = leaf_area_grid(tile.positions(), tris, np.asarray(fills, np.float64)[layer], ground_lo, size)
    return lai, ground_lo, size, height


def cloud_canopy(cloud: BillboardCloud) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """The same, one cell, for a horizon tile (its slices' cards, in world metres): their
    coverage lies in the slices' textures, which no grid of card centroids can place."""
    cards = cloud_cards(cloud)
    p = cards.positions.astype(np.float64)
    if len(p) == 0:
        return np.zeros((1, 1), np.float32), np.zeros(2), np.ones(2), 0.0
    lo, hi = p.min(0), p.max(0)
    ground_lo, size = lo[[0, 2]], np.maximum(hi[[0, 2]] - lo[[0, 2]], 1e-3)
    lai, height = leaf_area_grid(p, cards.triangles, np.full(len(cards.triangles), card_fill(cloud)),
                                 ground_lo, size, grid=1)
    return lai, ground_lo, size, height
