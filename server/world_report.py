"""``cloudforest-bake world``: a world's numbers and pictures, positions never kept."""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from PIL import Image
from tqdm import tqdm

from shared.world.placement import plants_in_tile, tiles_in_region
from shared.world.spec import load_world
from shared.world.terrain import height, normal

# One colour per species (trees dark, undergrowth light), for the density map;
# species without one take the fallback.
COLOURS = {"spruce": (25, 60, 40), "oak": (60, 95, 25), "birch": (125, 150, 55),
           "hazel": (95, 135, 45), "fern": (150, 190, 95)}
FALLBACK = (110, 140, 80)
GROUND = np.array([200, 190, 140], float)   # open ground: clearings, meadows
WATER = np.array([70, 115, 170], float)     # below the world's water level


def report(ref: str, out: Path, region=None, pixel: float = 1.0) -> dict:
    """Count ``ref``'s plants over ``region`` (default the extent; 1 km^2 for an unbounded world) tile
    by tile, without keeping positions; save a density map and a shaded relief at ``pixel`` metres.

    Returns the world, region, tile count, plants per species and in total, seconds and height range."""
    world = load_world(ref)
    if region is None:
        if world.extent is None:
            region = (-500.0, -500.0, 500.0, 500.0)
        else:
            region = world.extent
    x0, z0, x1, z1 = region
    w = max(1, int(np.ceil((x1 - x0) / pixel)))
    h = max(1, int(np.ceil((z1 - z0) / pixel)))
    if w * h > 4096 * 4096:
        raise ValueError(f"picture of {w}x{h} pixels is too large; raise --pixel")
    counts = np.zeros((len(world.species), h, w), np.float32)
    per_species = np.zeros(len(world.species), np.int64)
    tiles = list(tiles_in_region(world, region))
    t0 = time.perf_counter()
    for tx, tz in tqdm(tiles, desc=f"{world.name} tiles", unit="tile"):
        p = plants_in_tile(world, tx, tz)
        if len(p) == 0:
            continue
        ix = ((p.positions[:, 0] - x0) / pixel).astype(np.int64)
        iz = ((p.positions[:, 2] - z0) / pixel).astype(np.int64)
        ok = (ix >= 0) & (ix < w) & (iz >= 0) & (iz < h)
        np.add.at(counts, (p.species[ok].astype(np.int64), iz[ok], ix[ok]), 1.0)
        per_species += np.bincount(p.species, minlength=len(world.species))
    seconds = time.perf_counter() - t0
    out.mkdir(parents=True, exist_ok=True)
    # Density map: colour by species mix, brightness by how many plants a pixel holds.
    from scipy import ndimage
    sm = np.stack([ndimage.gaussian_filter(c, 1.5) for c in counts])
    total = sm.sum(0)
    palette = np.array([COLOURS.get(r.species, FALLBACK) for r in world.species], float).reshape(-1, 3)
    mix = np.tensordot(np.moveaxis(sm, 0, -1), palette, axes=([2], [0])) / np.maximum(total, 1e-6)[..., None]
    shade = np.clip(np.log1p(total) / np.log1p(np.percentile(total, 99) + 1e-6), 0, 1)[..., None]
    # Pixels without plants: water below the water level, open ground elsewhere.
    px = x0 + (np.arange(w) + 0.5) * pixel
    pz = z0 + (np.arange(h) + 0.5) * pixel
    empty = GROUND
    if world.water_level is not None:
        wet = (height(world, px[None, :], pz[:, None]) < world.water_level)[..., None]
        empty = np.where(wet, WATER, GROUND)
    cover = np.clip(total / 0.5, 0, 1)[..., None]  # blend to the ground where plants thin out
    img = (mix * (0.35 + 0.65 * shade) * cover + empty * (1 - cover)).clip(0, 255)
    Image.fromarray(img[::-1].astype(np.uint8)).save(out / f"{world.name}_density.png")
    # Shaded relief.
    gx = np.linspace(x0, x1, min(w, 1024))
    gz = np.linspace(z0, z1, min(h, 1024))
    X, Z = np.meshgrid(gx, gz)
    n = normal(world, X, Z)
    sun = np.array([-0.5, 0.7, -0.5]); sun /= np.linalg.norm(sun)
    light = np.clip(n @ sun, 0, 1)
    hgt = height(world, X, Z)
    t = (hgt - hgt.min()) / max(np.ptp(hgt), 1e-6)
    base = np.stack([90 + 100 * t, 120 + 70 * t, 70 + 60 * t], -1)
    if world.water_level is not None:
        base = np.where((hgt < world.water_level)[..., None], WATER, base)
    relief = (base * (0.35 + 0.65 * light[..., None])).clip(0, 255).astype(np.uint8)
    Image.fromarray(relief[::-1]).save(out / f"{world.name}_relief.png")
    by_name: dict[str, int] = {}
    for r, c in zip(world.species, per_species):  # rules sharing a species name are summed
        by_name[r.species] = by_name.get(r.species, 0) + int(c)
    return {"world": world, "region": region, "tiles": len(tiles), "species": by_name,
            "total": int(per_species.sum()), "seconds": seconds,
            "height_range": (float(hgt.min()), float(hgt.max()))}
