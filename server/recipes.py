"""What each baked asset is made from, and its content id.

An asset id is the hash of its recipe (plus the bake code's version), so the
server knows an asset's id before baking it, the cache is keyed by it, and a
changed recipe or baker can never serve a stale file.
"""
from __future__ import annotations

import hashlib
import json

from shared.cloud.params import CHAIN_OVERRIDES, CLOUD_CHAIN, CLOUD_CODECS, COARSE_LEVEL, HORIZON_CODECS, build_params
from shared.world.tiles import LodConfig

BAKE_VERSION = 7  # bump when a baker's output changes for the same recipe (6: compact wire, visibility
                 # atlases; 7: the trunk's crossed pair, the back's colour filled from the front's nearest texels)

# Near/middle rings use the full cloud; far tiles merge every plant's coarse cloud.
# The full parameter sets: a cloud's recipe, and so its id, covers every parameter.
CHAIN_PARAMS = tuple(build_params(n_billboards=n, atlas_size=a, refine=r, **CHAIN_OVERRIDES)
                     for n, a, r in CLOUD_CHAIN)
CLOUD_PARAMS = CHAIN_PARAMS[0]
COARSE_PARAMS = CHAIN_PARAMS[COARSE_LEVEL]
MODEL_DETAIL = 0.2  # near-ring geometry (oak ~34k triangles); llvmpipe pays per triangle
# Slices per tile side; texels per slice from the LOD config, which places the slice switch by them.
# (256 texels made 4 MB tiles: 855 MB streamed over forest-1000's path.) The slices' normals are
# averaged over a Gaussian of normal_sigma texels (server.bake.atlas.smooth_normals): a texel's
# own is its frontmost leaf's, noise that WebP turned by 14 degrees on average, which showed as
# speckle once slices were drawn from 90 m.
HORIZON = {"k": 3, "texels": LodConfig().horizon_texels, "normal_sigma": 1.5}

# How baked assets travel, and so their bytes and ids: "compact" (the default) sends atlases
# as WebP with 1-bit coverage (shared.cloud.atlas_codec), models with 16-bit vertices
# (shared.plant.mesh_codec) and far tiles as plant lists the client merges; "exact" keeps
# float models, lossless atlases and merged far-tile vertices (2 to 100x more bytes).
WIRE_MODES = ("compact", "exact")

KINDS = ("model", "cloud", "far", "horizon")
MEDIA_TYPES = {"model": "application/x-cloudforest-plant", "cloud": "application/x-cloudforest-cloud",
               "far": "application/x-cloudforest-fartile", "horizon": "application/x-cloudforest-cloud"}


def asset_id(recipe: dict) -> str:
    """Content id of an asset: the hash of its recipe and the bake code's version."""
    blob = json.dumps({"recipe": recipe, "bake_version": BAKE_VERSION}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:32]


def model_recipe(species: str, seed: int = 0, detail: float = MODEL_DETAIL, wire: str = "compact") -> dict:
    """Recipe of a species' generated model (near-ring detail by default); on the compact wire its
    mesh quantised and its textures lossless WebP (:mod:`shared.plant.mesh_codec`)."""
    recipe = {"kind": "model", "species": species, "seed": int(seed), "detail": float(detail)}
    return {**recipe, "format": "compact"} if check_wire(wire) == "compact" else recipe


def check_wire(wire: str) -> str:
    """``wire`` when it is one of :data:`WIRE_MODES`; ValueError naming it otherwise."""
    if wire not in WIRE_MODES:
        raise ValueError(f"wire {wire!r} must be one of {WIRE_MODES}")
    return wire


def _codecs(wire: str, codecs: dict):
    return {k: dict(v) for k, v in codecs.items()} if check_wire(wire) == "compact" else None


def cloud_recipe(species: str, params: dict, seed: int = 0, detail: float = MODEL_DETAIL,
                 wire: str = "compact") -> dict:
    """Recipe of a species' billboard cloud: its model's recipe, the full build parameters
    and the atlases' encoding."""
    return {"kind": "cloud", "model": model_recipe(species, seed, detail, wire="exact"), "params": dict(params),
            "codecs": _codecs(wire, CLOUD_CODECS)}


def far_recipe(world: dict, key: tuple[int, int, int], coarse_ids: list[str], wire: str = "compact") -> dict:
    """Recipe of a far tile: the world, the tile key, the coarse clouds it merges and its
    payload (a plant list the client merges, or the merged vertices)."""
    return {"kind": "far", "world": world, "tile": list(key), "coarse": list(coarse_ids),
            "format": "plants" if check_wire(wire) == "compact" else "merged"}


def horizon_recipe(world: dict, key: tuple[int, int, int], coarse_ids: list[str], wire: str = "compact") -> dict:
    """Recipe of a horizon tile: a far tile's inputs plus the slicing settings and atlas encoding."""
    return {"kind": "horizon", "world": world, "tile": list(key), "coarse": list(coarse_ids), **HORIZON,
            "codecs": _codecs(wire, HORIZON_CODECS)}
