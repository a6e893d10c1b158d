"""What the REST routes answer, as OpenAPI sees it: JSON models, binary media types, errors.

The routes declare these, so ``/openapi.json`` says what the server really
sends (status codes, content types, headers, bodies) and a schema-driven
tester can hold the server to it.
"""
from __future__ import annotations

from typing import Optional

from pydantic import BaseModel, ConfigDict

from . import recipes


class Error(BaseModel):
    """Every error: a stable code for programs and a sentence for people."""

    error: str
    detail: str


class Health(BaseModel):
    """Liveness and counters of the server process that answered; websocket counters appear once they are
    non-zero."""

    model_config = ConfigDict(extra="allow")
    status: str
    world: str
    cache_bytes: int
    bakes: int
    pending_bakes: int
    connections: int
    pid: int
    process: int      # this process's index among those sharing the port (serve --processes)
    processes: int


class WorldSummary(BaseModel):
    """A world in the list of served worlds."""
    id: str
    name: str
    extent: Optional[list[float]]
    tile_size: float
    default: bool


class WorldSpecOut(BaseModel):
    """A world's full spec: what its tiles are computed from (see shared.world.spec)."""

    model_config = ConfigDict(extra="allow")
    id: str
    name: str
    seed: int
    extent: Optional[list[float]]
    tile_size: float
    terrain: dict
    species: list[dict]


class SpeciesOut(BaseModel):
    """A species' asset ids: model, full and coarse cloud, and the whole cloud LOD chain."""
    name: str
    model: str
    cloud: str
    coarse: str
    chain: list[str] = []


def _binary(*media: str) -> dict:
    return {m: {"schema": {"type": "string", "format": "binary"}} for m in media}


def _errors(*statuses: int) -> dict:
    why = {400: "a malformed request that can never succeed", 404: "no such world, tile or asset",
           503: "the bake failed (bake_failed) or too many bakes are pending (busy, with Retry-After)"}
    return {s: {"model": Error, "description": why[s]} for s in statuses}


_ETAG = {"ETag": {"description": "the asset id, quoted", "schema": {"type": "string"}},
         "Cache-Control": {"description": "immutable for content-addressed URLs, no-cache for URLs by name",
                           "schema": {"type": "string"}}}
_CACHE = {"Cache-Control": _ETAG["Cache-Control"]}
NOT_MODIFIED = {304: {"description": "If-None-Match matched the ETag (RFC 9110: a list, W/ tags, or *)",
                      "headers": _ETAG}}

ASSET_TYPES = sorted(set(recipes.MEDIA_TYPES.values())) + ["application/octet-stream"]

INSTANCES = {200: {"description": "the plant instances (shared.wire.instances.decode_instances)",
                   "content": _binary("application/x-cloudforest-instances"), "headers": _CACHE},
             **_errors(400, 404)}
TILE_ASSET = {200: {"description": "the far tile or horizon cloud, baked on first request",
                    "content": _binary(recipes.MEDIA_TYPES["far"], recipes.MEDIA_TYPES["horizon"]),
                    "headers": _ETAG}, **NOT_MODIFIED, **_errors(400, 404, 503)}
ASSET = {200: {"description": "the asset's payload", "content": _binary(*ASSET_TYPES), "headers": _ETAG},
         **NOT_MODIFIED, **_errors(400, 404, 503)}
PNG = {200: {"description": "one atlas layer", "content": _binary("image/png"), "headers": _ETAG},
       **NOT_MODIFIED, **_errors(400, 404, 503)}
GLB = {200: {"description": "binary glTF", "content": _binary("model/gltf-binary"), "headers": _ETAG},
       **NOT_MODIFIED, **_errors(400, 404, 503)}
NOT_FOUND = _errors(404)
BAD = _errors(400)
