"""What each baked asset is made from, and its content id.

An asset id is the hash of its recipe (plus the bake code's version), so the
server knows an asset's id before baking it, the cache is keyed by it, and a
changed recipe or baker can never serve a stale file.
"""
from __future__ import annotations

import hashlib
import json

from shared.cloud.params import CLOUD_CHAIN, COARSE_LEVEL, build_params
from shared.world.tiles import LodConfig

BAKE_VERSION = 5  # bump when a baker's output changes for the same recipe (5: visibility atlases)

# Near/middle rings use the full cloud; far tiles merge every plant's coarse cloud.
# The full parameter sets: a cloud's recipe, and so its id, covers every parameter.
CHAIN_PARAMS = tuple(build_params(n_billboards=n, atlas_size=a) for n, a in CLOUD_CHAIN)
CLOUD_PARAMS = CHAIN_PARAMS[0]
COARSE_PARAMS = CHAIN_PARAMS[COARSE_LEVEL]
MODEL_DETAIL = 0.2  # near-ring geometry (oak ~34k triangles); llvmpipe pays per triangle
# Slices per tile side; texels per slice from the LOD config, which places the slice switch by them.
# (256 texels made 4 MB tiles: 855 MB streamed over forest-1000's path.)
HORIZON = {"k": 3, "texels": LodConfig().horizon_texels}

KINDS = ("model", "cloud", "far", "horizon")
MEDIA_TYPES = {"model": "application/x-cloudforest-plant", "cloud": "application/x-cloudforest-cloud",
               "far": "application/x-cloudforest-fartile", "horizon": "application/x-cloudforest-cloud"}


def asset_id(recipe: dict) -> str:
    """Content id of an asset: the hash of its recipe and the bake code's version."""
    blob = json.dumps({"recipe": recipe, "bake_version": BAKE_VERSION}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:32]


def model_recipe(species: str, seed: int = 0, detail: float = MODEL_DETAIL) -> dict:
    """Recipe of a species' generated model (near-ring detail by default)."""
    return {"kind": "model", "species": species, "seed": int(seed), "detail": float(detail)}


def cloud_recipe(species: str, params: dict, seed: int = 0, detail: float = MODEL_DETAIL) -> dict:
    """Recipe of a species' billboard cloud: its model's recipe and the full build parameters."""
    return {"kind": "cloud", "model": model_recipe(species, seed, detail), "params": dict(params)}


def far_recipe(world: dict, key: tuple[int, int, int], coarse_ids: list[str]) -> dict:
    """Recipe of a merged far tile: the world, the tile key and the coarse clouds it merges."""
    return {"kind": "far", "world": world, "tile": list(key), "coarse": list(coarse_ids)}


def horizon_recipe(world: dict, key: tuple[int, int, int], coarse_ids: list[str]) -> dict:
    """Recipe of a horizon tile: a far tile's inputs plus the slicing settings."""
    return {"kind": "horizon", "world": world, "tile": list(key), "coarse": list(coarse_ids), **HORIZON}
