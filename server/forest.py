"""The server's view of the implicit forest: worlds, their assets, and tile payloads.

Knows every asset's recipe by id (species assets when a world is served,
tile assets when a tile is asked for), fetches from the cache or bakes
through the bakery, and computes instance tiles on the fly (cheap, never stored).
"""
from __future__ import annotations

import asyncio
from collections import OrderedDict
from dataclasses import dataclass

from shared.wire.instances import encode_instances
from shared.world.placement import plants_in_tile
from shared.world.spec import BUILTIN_WORLDS, WorldSpec, load_world
from shared.world.tiles import MAX_LEVEL, LodConfig, TileKey

from . import recipes
from .bakery import Bakery
from .cache import AssetCache, check_id


class NotFound(LookupError):
    """Unknown world, asset, or a tile outside the world (a 404)."""


class BadRequest(ValueError):
    """A request that can never succeed as asked (a 400)."""


@dataclass(frozen=True)
class SpeciesAssets:
    """The asset ids of one species of a world: its model, full cloud and coarse cloud (for far tiles)."""

    name: str
    model: str
    cloud: str    # the chain's finest cloud
    coarse: str   # the chain level far tiles merge
    chain: tuple = ()  # every cloud of the LOD chain, finest first


class Forest:
    """Worlds by id, the recipes of every asset id handed out, and a bounded memory of instance tiles.

    ``world`` is the default world; the built-in worlds are served too. ``lod`` is the one
    LOD configuration: tile selection here, the per-plant rings on the client (welcome)."""

    def __init__(self, world: WorldSpec, cache: AssetCache, bakery: Bakery, lod: LodConfig | None = None):
        self.default = world
        self.lod = lod or LodConfig()
        self.cache = cache
        self.bakery = bakery
        self.worlds: dict[str, WorldSpec] = {w.id: w for w in BUILTIN_WORLDS.values()}
        self.worlds[world.id] = world
        self.recipes: dict[str, dict] = {}
        self._species: dict[str, list[SpeciesAssets]] = {}
        # Instance tiles are cheap but not free (5-20 ms) and every viewer nearby
        # asks for the same ones: keep the most recent encoded tiles in memory.
        self._instances: "OrderedDict[tuple, bytes]" = OrderedDict()
        self._instances_bytes = 0
        self.instance_cache_bytes = 64 << 20

    # ---- worlds ------------------------------------------------------------------
    def world(self, ref: str | None) -> WorldSpec:
        """The world ``ref`` names (an id or built-in name; None: the default); NotFound otherwise."""
        if ref is None:
            return self.default
        if ref in self.worlds:
            return self.worlds[ref]
        if ref in BUILTIN_WORLDS:
            return BUILTIN_WORLDS[ref]
        raise NotFound(f"unknown world {ref!r}; known: " + ", ".join(
            f"{w.name} ({i})" for i, w in self.worlds.items()))

    def species(self, world: WorldSpec) -> list[SpeciesAssets]:
        """The assets of each of the world's species, their recipes recorded (so their ids can be baked)."""
        out = self._species.get(world.id)
        if out is None:
            out = []
            for rule in world.species:
                ids = []
                for recipe in (recipes.model_recipe(rule.species),
                               *(recipes.cloud_recipe(rule.species, p) for p in recipes.CHAIN_PARAMS)):
                    aid = recipes.asset_id(recipe)
                    self.recipes[aid] = recipe
                    ids.append(aid)
                chain = tuple(ids[1:])
                out.append(SpeciesAssets(rule.species, ids[0], chain[0], chain[recipes.COARSE_LEVEL], chain))
            self._species[world.id] = out
        return out

    # ---- tiles -------------------------------------------------------------------
    def check_tile(self, world: WorldSpec, level: int, x: int, z: int) -> TileKey:
        """The :class:`TileKey` of a tile in ``world``: BadRequest for a bad level or index,
        NotFound for a tile outside a bounded world."""
        if not 0 <= level <= MAX_LEVEL:
            raise BadRequest(f"level {level} must be within 0..{MAX_LEVEL}")
        try:
            key = TileKey(level, x, z)
            x0, z0, x1, z1 = key.bounds(world.tile_size)
        except ValueError as err:
            raise BadRequest(str(err)) from None
        if world.extent is not None:
            ex0, ez0, ex1, ez1 = world.extent
            if x1 <= ex0 or x0 >= ex1 or z1 <= ez0 or z0 >= ez1:
                raise NotFound(f"tile {level}/{x}/{z} lies outside the world {world.name!r} "
                               f"(extent {world.extent})")
        return key

    async def instances(self, world: WorldSpec, key: TileKey) -> bytes:
        """The encoded plant instances of a level-0 tile (computed off the event loop, kept in a bounded LRU)."""
        if key.level != 0:
            raise BadRequest(f"instance tiles exist at level 0 only, got level {key.level}")

        ck = (world.id, key.x, key.z)
        data = self._instances.get(ck)
        if data is not None:
            self._instances.move_to_end(ck)
            return data

        def make():
            return encode_instances(world, key.x, key.z, plants_in_tile(world, key.x, key.z))

        data = await asyncio.to_thread(make)
        self._instances[ck] = data
        self._instances_bytes += len(data)
        while self._instances_bytes > self.instance_cache_bytes and self._instances:
            _, old = self._instances.popitem(last=False)
            self._instances_bytes -= len(old)
        return data

    def tile_asset_id(self, world: WorldSpec, key: TileKey, kind: str) -> str:
        """The asset id of a tile's ``kind`` (``far`` or ``horizon``) asset, its recipe recorded."""
        coarse = [s.coarse for s in self.species(world)]
        make = recipes.far_recipe if kind == "far" else recipes.horizon_recipe
        recipe = make(world.to_dict(), tuple(key), coarse)
        aid = recipes.asset_id(recipe)
        self.recipes[aid] = recipe
        return aid

    # ---- assets ------------------------------------------------------------------
    def kind(self, asset_id: str) -> str | None:
        """The recipe kind of an asset id handed out (model, cloud, far, horizon), or None when unknown."""
        r = self.recipes.get(asset_id)
        return r["kind"] if r else None

    async def asset(self, asset_id: str) -> bytes:
        """An asset's payload: from the cache, or baked (its coarse-cloud inputs first) when its recipe is known.

        NotFound for an id neither cached nor known."""
        check_id(asset_id)
        recipe = self.recipes.get(asset_id)
        if recipe is None:
            data = await asyncio.to_thread(self.cache.get, asset_id)
            if data is None:
                raise NotFound(f"unknown asset {asset_id}")
            return data

        async def bake() -> bytes:
            inputs = {}
            for dep in recipe.get("coarse", []):
                inputs[dep] = await self.asset(dep)
            return await self.bakery.bake(recipe, inputs)

        return await self.cache.get_or_bake(asset_id, bake)


def resolve_world(ref: str | None) -> WorldSpec:
    """The world a command line names (built-in name, id or file); the default when None."""
    return load_world(ref) if ref else load_world()
