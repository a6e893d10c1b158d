"""The server's view of the implicit forest: worlds, their assets, and tile payloads.

Knows every asset's recipe by id (species assets of every world from the start,
tile assets when a tile is asked for, in a bounded memory), fetches from a
bounded memory of hot payloads, the cache, or bakes through the bakery, and
computes instance tiles on the fly (cheap, never stored on disk). The memories of
streamed tiles hold each payload as the shared body of its websocket tile frame
(:func:`shared.wire.protocol.tile_body`), encoded once for every client.
"""
from __future__ import annotations

import asyncio
import math
from collections import OrderedDict
from dataclasses import dataclass

from shared.cloud.params import HORIZON_LEVEL
from shared.wire.instances import MAX_ABS_COORD, encode_instances
from shared.wire.protocol import MAX_BAKE_LEVEL, MAX_TILE_INDEX, body_payload, tile_body
from shared.world.placement import plants_in_tile
from shared.world.spec import BUILTIN_WORLDS, WorldSpec, load_world
from shared.world.tiles import MAX_LEVEL, LodConfig, TileKey

from . import recipes
from .bakery import Bakery
from .cache import AssetCache, check_id

TILE_IDS = 100_000          # tile asset ids remembered (about 200 bytes each), least recent forgotten first
HOT_BYTES = 256 << 20       # streamed tile payloads kept in memory, shared by every session
INPUT_BYTES = 32 << 20      # coarse clouds kept in memory as bake inputs, shared by every pending bake


class NotFound(LookupError):
    """Unknown world, asset, or a tile outside the world (a 404)."""


class BadRequest(ValueError):
    """A request that can never succeed as asked (a 400)."""


@dataclass(frozen=True)
class SpeciesAssets:
    """The asset ids of one species of a world: its model, full cloud, coarse cloud (for far tiles)
    and its cloud LOD chain (a level of which horizon tiles are sliced from)."""

    name: str
    model: str
    cloud: str    # the chain's finest cloud
    coarse: str   # the chain level far tiles merge
    chain: tuple = ()  # every cloud of the LOD chain, finest first

    @property
    def sliced(self) -> str:
        """The chain level a horizon tile's slices are drawn from (``HORIZON_LEVEL``)."""
        return self.chain[HORIZON_LEVEL]


class Forest:
    """Worlds by id, the recipes of every asset id handed out, and a bounded memory of instance tiles.

    ``world`` is the default world; the built-in worlds are served too. ``lod`` is the one
    LOD configuration: tile selection here, the per-plant rings on the client (welcome)."""

    def __init__(self, world: WorldSpec, cache: AssetCache, bakery: Bakery, lod: LodConfig | None = None,
                 wire: str = "compact"):
        self.wire = recipes.check_wire(wire)
        self.default = world
        self.lod = lod or LodConfig()
        self.cache = cache
        self.bakery = bakery
        self.worlds: dict[str, WorldSpec] = {w.id: w for w in BUILTIN_WORLDS.values()}
        self.worlds[world.id] = world
        self.recipes: dict[str, dict] = {}  # species assets: a few per world, kept for good
        self._species: dict[str, list[SpeciesAssets]] = {}
        # Tile assets by id and back, bounded: a tile's recipe (3.5 KB, the world spec)
        # is rebuilt from (world id, key, kind) when it is baked.
        self._tile_ids: "OrderedDict[tuple, str]" = OrderedDict()
        self._tile_refs: dict[str, tuple] = {}
        self.tile_id_memory = TILE_IDS
        self._hot: "OrderedDict[str, tuple[bytes, int]]" = OrderedDict()  # id -> (frame body, payload size)
        self._hot_bytes = 0
        self.hot_bytes = HOT_BYTES
        self._inputs: "OrderedDict[str, bytes]" = OrderedDict()
        # Instance tiles are cheap but not free (5-20 ms) and every viewer nearby
        # asks for the same ones: keep the most recent encoded tiles in memory.
        self._instances: "OrderedDict[tuple, tuple[bytes, int]]" = OrderedDict()  # as _hot
        self._instances_bytes = 0
        self.instance_cache_bytes = 64 << 20
        for w in self.worlds.values():  # every species id is known from the start, restarts included
            self.species(w)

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
                for recipe in (recipes.model_recipe(rule.species, wire=self.wire),
                               *(recipes.cloud_recipe(rule.species, p, wire=self.wire) for p in recipes.CHAIN_PARAMS)):
                    aid = recipes.asset_id(recipe)
                    self.recipes[aid] = recipe
                    ids.append(aid)
                chain = tuple(ids[1:])
                out.append(SpeciesAssets(rule.species, ids[0], chain[0], chain[recipes.COARSE_LEVEL], chain))
            self._species[world.id] = out
        return out

    # ---- tiles -------------------------------------------------------------------
    def check_tile(self, world: WorldSpec, level: int, x: int, z: int, kind: str = "instances") -> TileKey:
        """The :class:`TileKey` of a tile in ``world``: BadRequest for a bad level or index,
        (beyond +-MAX_TILE_INDEX) or a far/horizon ``kind`` above MAX_BAKE_LEVEL; NotFound for a tile outside a bounded
        world or beyond the coordinate range plants are placed in (+-MAX_ABS_COORD)."""
        top = MAX_LEVEL if kind == "instances" else MAX_BAKE_LEVEL
        if not 0 <= level <= top:
            raise BadRequest(f"level {level} must be within 0..{top} for {kind} tiles")
        if not all(-MAX_TILE_INDEX <= v < MAX_TILE_INDEX for v in (x, z)):
            raise BadRequest(f"tile index ({x}, {z}) must be within [-{MAX_TILE_INDEX}, {MAX_TILE_INDEX})")
        try:
            key = TileKey(level, x, z)
            x0, z0, x1, z1 = key.bounds(world.tile_size)
        except ValueError:
            x0 = z0 = x1 = z1 = math.inf  # beyond the quadtree's index range at this level
        if max(abs(x0), abs(z0), abs(x1), abs(z1)) > MAX_ABS_COORD:
            raise NotFound(f"tile {level}/{x}/{z} lies beyond the +-{MAX_ABS_COORD:g} m where plants are placed")
        if world.extent is not None:
            ex0, ez0, ex1, ez1 = world.extent
            if x1 <= ex0 or x0 >= ex1 or z1 <= ez0 or z0 >= ez1:
                raise NotFound(f"tile {level}/{x}/{z} lies outside the world {world.name!r} "
                               f"(extent {world.extent})")
        return key

    async def instances(self, world: WorldSpec, key: TileKey) -> bytes:
        """The encoded plant instances of a level-0 tile (computed off the event loop, kept in a bounded LRU)."""
        body, size = await self._instance_entry(world, key)
        return body_payload(body, size)

    async def instance_body(self, world: WorldSpec, key: TileKey) -> bytes:
        """:meth:`instances` as the shared body of its tile frame (``asset`` nil)."""
        return (await self._instance_entry(world, key))[0]

    async def _instance_entry(self, world: WorldSpec, key: TileKey) -> tuple[bytes, int]:
        if key.level != 0:
            raise BadRequest(f"instance tiles exist at level 0 only, got level {key.level}")

        ck = (world.id, key.x, key.z)
        entry = self._instances.get(ck)
        if entry is not None:
            self._instances.move_to_end(ck)
            return entry

        def make():
            data = encode_instances(world, key.x, key.z, plants_in_tile(world, key.x, key.z),
                                    deflate=self.wire == "compact")
            return tile_body(None, data), len(data)

        entry = self._instances[ck] = await asyncio.to_thread(make)
        self._instances_bytes += len(entry[0])
        while self._instances_bytes > self.instance_cache_bytes and self._instances:
            _, (old, _) = self._instances.popitem(last=False)
            self._instances_bytes -= len(old)
        return entry

    def _tile_recipe(self, world: WorldSpec, key: tuple, kind: str) -> dict:
        coarse = [s.coarse if kind == "far" else s.sliced for s in self.species(world)]
        make = recipes.far_recipe if kind == "far" else recipes.horizon_recipe
        return make(world.to_dict(), tuple(key), coarse, wire=self.wire)

    def tile_asset_id(self, world: WorldSpec, key: TileKey, kind: str) -> str:
        """The asset id of a tile's ``kind`` (``far`` or ``horizon``) asset, remembered (bounded) so it can be baked."""
        ref = (world.id, *key, kind)
        aid = self._tile_ids.get(ref)
        if aid is not None:
            self._tile_ids.move_to_end(ref)
            return aid
        aid = recipes.asset_id(self._tile_recipe(world, key, kind))
        self._tile_ids[ref] = aid
        self._tile_refs[aid] = ref
        while len(self._tile_ids) > self.tile_id_memory:
            _, old = self._tile_ids.popitem(last=False)
            self._tile_refs.pop(old, None)
        return aid

    # ---- assets ------------------------------------------------------------------
    def recipe(self, asset_id: str) -> dict | None:
        """The recipe of an asset id handed out (and still remembered), or None."""
        r = self.recipes.get(asset_id)
        if r is not None:
            return r
        ref = self._tile_refs.get(asset_id)
        if ref is None:
            return None
        world_id, level, x, z, kind = ref
        return self._tile_recipe(self.worlds.get(world_id) or self.world(world_id), (level, x, z), kind)

    def kind(self, asset_id: str) -> str | None:
        """The recipe kind of an asset id handed out (model, cloud, far, horizon), or None when unknown."""
        r = self.recipes.get(asset_id)
        if r is not None:
            return r["kind"]
        ref = self._tile_refs.get(asset_id)
        return ref[-1] if ref else None

    def _remember(self, asset_id: str, data: bytes) -> bytes:
        """Keep a streamed tile's payload in memory, as its frame body. Other kinds are read from
        the disk each time, so a corrupt file is caught (and rebaked) when it is asked for."""
        if self.kind(asset_id) in ("far", "horizon") and len(data) <= self.hot_bytes // 16:
            body = tile_body(asset_id, data)
            old = self._hot.pop(asset_id, None)
            self._hot_bytes += len(body) - (len(old[0]) if old else 0)
            self._hot[asset_id] = (body, len(data))
            while self._hot_bytes > self.hot_bytes:
                _, (old, _) = self._hot.popitem(last=False)
                self._hot_bytes -= len(old)
        return data

    async def tile_body(self, asset_id: str) -> bytes:
        """The shared body of the tile frame carrying asset ``asset_id`` (as :meth:`asset`)."""
        entry = self._hot.get(asset_id)
        if entry is not None:
            self._hot.move_to_end(asset_id)
            return entry[0]
        data = await self.asset(asset_id)
        entry = self._hot.get(asset_id)  # remembered unless too big for the memory
        return entry[0] if entry is not None else tile_body(asset_id, data)

    async def asset(self, asset_id: str) -> bytes:
        """An asset's payload: from the cache, or baked (its coarse-cloud inputs first) when its recipe is known.

        NotFound for an id neither cached nor known; :class:`server.cache.Busy` when too many
        bakes are pending."""
        check_id(asset_id)
        entry = self._hot.get(asset_id)
        if entry is not None:
            self._hot.move_to_end(asset_id)
            return body_payload(*entry)
        recipe = self.recipe(asset_id)
        if recipe is None:
            data = await asyncio.to_thread(self.cache.get, asset_id)
            if data is None:
                raise NotFound(f"unknown asset {asset_id}")
            return self._remember(asset_id, data)

        async def bake() -> bytes:
            inputs = {}
            # a far tile's plant list is merged by the client: it needs no clouds to bake
            for dep in recipe.get("coarse", []) if recipe.get("format") != "plants" else ():
                inputs[dep] = await self._input(dep)
            return await self.bakery.bake(recipe, inputs)

        return self._remember(asset_id, await self.cache.get_or_bake(asset_id, bake))

    async def _input(self, asset_id: str) -> bytes:
        """A bake input's payload: one copy in memory however many pending bakes need it."""
        data = self._inputs.get(asset_id)
        if data is None:
            data = self._inputs[asset_id] = await self.asset(asset_id)
            while sum(map(len, self._inputs.values())) > INPUT_BYTES and len(self._inputs) > 1:
                self._inputs.popitem(last=False)
        else:
            self._inputs.move_to_end(asset_id)
        return data


def resolve_world(ref: str | None) -> WorldSpec:
    """The world a command line names (built-in name, id or file); the default when None."""
    return load_world(ref) if ref else load_world()
