"""The server's endpoints: read-only REST for worlds and baked assets, /ws for streaming.

The routes hold no state of their own: the :class:`Forest`, the limits and the
connection counters live on ``app.state`` (set by :func:`server.app.create_app`),
so one router serves any app it is included in. Every GET also answers HEAD.
Their responses are declared in :mod:`server.schemas`, so ``/openapi.json`` is
what they really send.
"""
from __future__ import annotations

import asyncio
import io
from typing import Annotated, Literal

from fastapi import APIRouter, Depends, Path, Query, Request, WebSocket
from fastapi.responses import Response

from shared.wire import protocol as P
from shared.world.spec import WorldSpec

from . import recipes, schemas
from .forest import Forest, NotFound
from .limits import origin_allowed
from .stream import Session

IMMUTABLE = "public, max-age=31536000, immutable"  # content-addressed URLs never change
REVALIDATE = "no-cache"  # name-addressed URLs: their content changes when a world's spec does

router = APIRouter()


def get(path: str, **kw):
    """Register a GET route and its HEAD twin (a separate OpenAPI operation, same handler)."""
    def register(fn):
        for method in ("GET", "HEAD"):
            router.add_api_route(path, fn, methods=[method], **kw)
        return fn
    return register

WorldId = Annotated[str, Path(description="a world's name or id", examples=["mixed-300"])]
Index = Annotated[int, Path(ge=-P.MAX_TILE_INDEX, lt=P.MAX_TILE_INDEX, description="tile index of its level")]
AssetId = Annotated[str, Path(pattern=r"^[0-9a-f]{16,64}$", description="a content id (lowercase hex)")]


async def get_forest(request: Request) -> Forest:
    """The app's forest. A dependency (no OpenAPI parameter); async, so it needs no worker thread."""
    return request.app.state.forest


ForestDep = Annotated[Forest, Depends(get_forest)]


def etag_matches(header: str, tag: str) -> bool:
    """RFC 9110 If-None-Match with weak comparison: ``*``, or any listed tag (``"t"``, ``W/"t"``; bare ``t``
    is taken too) equal to ``tag``."""
    for t in header.split(","):
        t = t.strip()
        if t == "*" or t.removeprefix("W/").strip('"') == tag:
            return True
    return False


def etagged(request: Request, asset_id: str, data: bytes, media: str, cache: str = IMMUTABLE) -> Response:
    """``data`` with ``asset_id`` as its ETag, or an empty 304 when the client's If-None-Match holds it."""
    headers = {"ETag": f'"{asset_id}"', "Cache-Control": cache}
    if etag_matches(request.headers.get("if-none-match", ""), asset_id):
        return Response(status_code=304, headers=headers)
    return Response(data, media_type=media, headers=headers)


def by_name(world: WorldSpec, ref: str) -> str:
    """Cache-Control of a URL naming ``world`` as ``ref``: its id fixes the content, a name does not."""
    return IMMUTABLE if ref == world.id else REVALIDATE


@get("/api/health", response_model=schemas.Health)
async def health(request: Request, forest: ForestDep):
    """Liveness, the default world, cache size, bake counts, open connections: of the one server
    process that answers (``pid``, ``process`` of ``processes`` behind the port)."""
    return {"status": "ok", "world": forest.default.id, "cache_bytes": forest.cache.total_bytes,
            "bakes": forest.cache.bakes, "pending_bakes": forest.cache.pending, **request.app.state.process,
            **request.app.state.stats}


@get("/api/worlds", response_model=list[schemas.WorldSummary])
async def worlds(forest: ForestDep):
    """Every world served, with its extent and tile size."""
    return [{"id": i, "name": w.name, "extent": w.extent, "tile_size": w.tile_size,
             "default": w is forest.default} for i, w in forest.worlds.items()]


@get("/api/worlds/{world_id}", response_model=schemas.WorldSpecOut,
                  responses=schemas.NOT_FOUND)
async def world_spec(world_id: WorldId, forest: ForestDep):
    """A world's full spec (what its tiles are computed from)."""
    w = forest.world(world_id)
    return {"id": w.id, **w.to_dict()}


@get("/api/worlds/{world_id}/species", response_model=list[schemas.SpeciesOut],
                  responses=schemas.NOT_FOUND)
async def species(world_id: WorldId, forest: ForestDep):
    """A world's species and the asset ids of their model, cloud and coarse cloud."""
    return [s.__dict__ for s in forest.species(forest.world(world_id))]


@get("/api/worlds/{world_id}/tiles/{level}/{x}/{z}", response_class=Response,
                  responses=schemas.INSTANCES)
async def tile_instances(world_id: WorldId, level: Annotated[int, Path(ge=0, le=0)], x: Index, z: Index,
                         forest: ForestDep):
    """A level-0 tile's plant instances, computed on request (never baked)."""
    w = forest.world(world_id)
    key = forest.check_tile(w, level, x, z)
    data = await forest.instances(w, key)
    return Response(data, media_type="application/x-cloudforest-instances",
                    headers={"Cache-Control": by_name(w, world_id)})


@get("/api/worlds/{world_id}/tiles/{level}/{x}/{z}/{kind}", response_class=Response,
                  responses=schemas.TILE_ASSET)
async def tile_asset(world_id: WorldId, level: Annotated[int, Path(ge=0, le=P.MAX_BAKE_LEVEL)], x: Index,
                     z: Index, kind: Literal["far", "horizon"], request: Request, forest: ForestDep):
    """A tile's far or horizon asset, baked on first request."""
    w = forest.world(world_id)
    key = forest.check_tile(w, level, x, z, kind)
    aid = forest.tile_asset_id(w, key, kind)
    return etagged(request, aid, await forest.asset(aid), recipes.MEDIA_TYPES[kind], cache=by_name(w, world_id))


@get("/api/assets/{asset_id}", response_class=Response, responses=schemas.ASSET)
async def asset(asset_id: AssetId, request: Request, forest: ForestDep):
    """Any asset by content id (baked on first request when its recipe is known)."""
    data = await forest.asset(asset_id)
    return etagged(request, asset_id, data, recipes.MEDIA_TYPES.get(forest.kind(asset_id) or "",
                                                                  "application/octet-stream"))


async def cloud_of(forest: Forest, asset_id: str):
    """The :class:`BillboardCloud` of a cloud or horizon asset (decoded off the event loop);
    NotFound for any other kind."""
    from shared.cloud.asset import BillboardCloud
    if forest.kind(asset_id) not in ("cloud", "horizon"):
        raise NotFound(f"asset {asset_id} is not a billboard cloud")
    return await asyncio.to_thread(BillboardCloud.from_bytes, await forest.asset(asset_id))


def _png(pixels) -> bytes:
    from PIL import Image
    buf = io.BytesIO()
    Image.fromarray(pixels).save(buf, format="PNG")
    return buf.getvalue()


@get("/api/assets/{asset_id}/atlas.png", response_class=Response, responses=schemas.PNG)
async def atlas_png(asset_id: AssetId, request: Request, forest: ForestDep,
                    layer: Annotated[Literal["color", "normal", "prelit", "visibility"], Query()] = "color"):
    """One atlas layer of a billboard cloud as PNG, for looking at (encoded off the event loop)."""
    tag = f"{asset_id}-{layer}"
    if etag_matches(request.headers.get("if-none-match", ""), tag) and forest.kind(asset_id) in ("cloud", "horizon"):
        return etagged(request, tag, b"", "image/png")
    cloud = await cloud_of(forest, asset_id)
    return etagged(request, tag, await asyncio.to_thread(_png, getattr(cloud, layer)), "image/png")


@get("/api/assets/{asset_id}/cloud.glb", response_class=Response, responses=schemas.GLB)
async def cloud_glb(asset_id: AssetId, request: Request, forest: ForestDep):
    """A billboard cloud as glTF binary, for other viewers (encoded off the event loop)."""
    tag = f"{asset_id}-glb"
    if etag_matches(request.headers.get("if-none-match", ""), tag) and forest.kind(asset_id) in ("cloud", "horizon"):
        return etagged(request, tag, b"", "model/gltf-binary")
    cloud = await cloud_of(forest, asset_id)
    return etagged(request, tag, await asyncio.to_thread(cloud.to_glb), "model/gltf-binary")


@router.websocket("/ws")
async def ws(websocket: WebSocket):
    """One streaming session (server.stream), counted in the health stats while open.

    A handshake whose Origin is not allowed is refused (HTTP 403); past the connection
    limit the socket is accepted and closed with 1013."""
    app = websocket.app
    limits, stats = app.state.limits, app.state.stats
    if not origin_allowed(websocket.headers.get("origin"), websocket.headers.get("host"), limits.origins):
        await websocket.close(P.CLOSE_POLICY)
        return
    if stats["connections"] >= limits.max_connections:
        await websocket.accept()
        try:
            await websocket.send_bytes(P.make_error("too_many_connections", f"the server has its maximum of "
                                                    f"{limits.max_connections} connections; try again later"))
            await websocket.close(P.CLOSE_TRY_LATER)
        except Exception:
            pass
        return
    stats["connections"] += 1
    try:
        await Session(websocket, app.state.forest, stats, limits).run()
    finally:
        stats["connections"] -= 1
