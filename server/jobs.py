"""Bake jobs: pure functions from a recipe (and input payloads) to bytes.

They run in worker processes (GL contexts live there, never in the server's
event loop) and take only plain data, so the same functions can run on a Dask
or Ray cluster. Each worker makes its GL context on first use.
"""
from __future__ import annotations

import math

import numpy as np

from . import recipes

_ctx = None


def gl():
    """This process's headless GL context, made on first use (a worker keeps it for all its bakes)."""
    global _ctx
    if _ctx is None:
        from shared.gl.context import create_context
        _ctx = create_context(window=False)
    return _ctx


def far_species_mask(world, level: int) -> np.ndarray:
    """(n_species,) bool: which species slots of ``world`` a far tile of ``level`` keeps."""
    from shared.plant.species import get_species
    from shared.world.far_tile import far_species_mask as by_height
    return by_height([get_species(r.species).height for r in world.species], level)


def tile_plants(world, key: tuple[int, int, int], keep: np.ndarray | None = None):
    """All plants of the base tiles under pyramid tile ``key`` (level, x, z), concatenated.

    ``keep`` (n_species,) bool drops the species it marks False. Returns positions (N, 3),
    rotation (N,), scale (N,) and species (N,) int arrays.
    """
    from shared.world.placement import plants_in_tile
    level, x, z = key
    n = 1 << level
    xs, zs = range(x * n, (x + 1) * n), range(z * n, (z + 1) * n)
    if world.extent is not None:  # base tiles outside a bounded world hold no plants: skip them
        ex0, ez0, ex1, ez1 = world.extent
        s = world.tile_size
        xs = range(max(xs.start, math.floor(ex0 / s)), min(xs.stop, math.ceil(ex1 / s)))
        zs = range(max(zs.start, math.floor(ez0 / s)), min(zs.stop, math.ceil(ez1 / s)))
    parts = []
    for bx in xs:
        for bz in zs:
            p = plants_in_tile(world, bx, bz)
            sel = np.ones(len(p.species), bool) if keep is None else keep[p.species]
            parts.append((p.positions[sel], p.rotation[sel], p.scale[sel], p.species[sel]))
    if not parts:
        return np.zeros((0, 3)), np.zeros(0), np.zeros(0), np.zeros(0, np.int64)
    return tuple(np.concatenate(c) for c in zip(*parts))


def run(recipe: dict, inputs: dict[str, bytes] | None = None) -> bytes:
    """Bake one asset. ``inputs`` maps the asset ids the recipe names to their payloads."""
    kind = recipe["kind"]
    inputs = inputs or {}
    if kind == "model":
        from shared.plant.generator import generate
        model = generate(recipe["species"], seed=recipe["seed"], detail=recipe["detail"])
        return model.to_bytes(compact=recipe.get("format") == "compact")
    if kind == "cloud":
        from server.bake.cloud_baker import build_cloud
        from shared.plant.generator import generate
        m = recipe["model"]
        model = generate(m["species"], seed=m["seed"], detail=m["detail"])
        cloud = build_cloud(model, ctx=gl(), known_id=recipes.asset_id(recipe), **recipe["params"])
        return cloud.to_bytes(recipe.get("codecs"))
    if kind in ("far", "horizon"):
        from shared.cloud.asset import BillboardCloud
        from shared.world.far_tile import encode_far_plants, merge_far_tile
        from shared.world.spec import WorldSpec
        from shared.world.tiles import TileKey
        world = WorldSpec.from_dict(recipe["world"])
        level = recipe["tile"][0]
        pos, rot, scale, sp = tile_plants(world, tuple(recipe["tile"]), far_species_mask(world, level))
        meta = {"tile": recipe["tile"], "world": world.id}
        if kind == "far" and recipe.get("format") == "plants":  # the client merges: no clouds needed here
            return encode_far_plants(TileKey(*recipe["tile"]).bounds(world.tile_size), pos, rot, scale, sp,
                                     layers=list(recipe["coarse"]), meta=meta)
        clouds = [BillboardCloud.from_bytes(inputs[i]) for i in recipe["coarse"]]
        tile = merge_far_tile(clouds, pos, rot, scale, sp, meta=meta)
        if kind == "far":
            return tile.to_bytes()
        if tile.n_plants == 0 or len(tile.indices) == 0:  # a clearing or a lake: nothing to slice
            from server.bake.horizon import empty_horizon
            return empty_horizon(level, tile).to_bytes(recipe.get("codecs"))
        from server.bake.horizon import bake_horizon_tile
        from shared.render.passes.far_tiles import FarTilePass
        fp = FarTilePass(gl(), clouds)
        try:
            horizon = bake_horizon_tile(gl(), fp, tile, level, k=recipe["k"], texels=recipe["texels"],
                                        normal_sigma=recipe["normal_sigma"])
            return horizon.to_bytes(recipe.get("codecs"))
        finally:
            fp.release_all()
    raise ValueError(f"unknown recipe kind {kind!r}; expected one of {recipes.KINDS}")
