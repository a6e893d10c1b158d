"""The server's endpoints: read-only REST for worlds and baked assets, /ws for streaming.

The routes hold no state of their own: the :class:`Forest` and the connection
counters live on ``app.state`` (set by :func:`server.app.create_app`), so one
router serves any app it is included in.
"""
from __future__ import annotations

import io
from typing import Annotated

from fastapi import APIRouter, Depends, Request, WebSocket
from fastapi.responses import Response

from . import recipes
from .forest import BadRequest, Forest, NotFound
from .stream import Session

IMMUTABLE = "public, max-age=31536000, immutable"  # content-addressed URLs never change
REVALIDATE = "no-cache"  # name-addressed URLs: their content changes when a world's spec does

router = APIRouter()


async def get_forest(request: Request) -> Forest:
    """The app's forest. A dependency (no OpenAPI parameter); async, so it needs no worker thread."""
    return request.app.state.forest


ForestDep = Annotated[Forest, Depends(get_forest)]


def etagged(request: Request, asset_id: str, data: bytes, media: str, cache: str = IMMUTABLE) -> Response:
    """``data`` with ``asset_id`` as its ETag, or an empty 304 when the client's If-None-Match holds it."""
    headers = {"ETag": f'"{asset_id}"', "Cache-Control": cache}
    tags = {t.strip() for t in request.headers.get("if-none-match", "").split(",")}
    if tags & {f'"{asset_id}"', asset_id, f'W/"{asset_id}"', "*"}:
        return Response(status_code=304, headers=headers)
    return Response(data, media_type=media, headers=headers)


@router.get("/api/health")
async def health(request: Request, forest: ForestDep):
    """Liveness, the default world, cache size and bake count, open connections."""
    return {"status": "ok", "world": forest.default.id, "cache_bytes": forest.cache.total_bytes,
            "bakes": forest.cache.bakes, **request.app.state.stats}


@router.get("/api/worlds")
async def worlds(forest: ForestDep):
    """Every world served, with its extent and tile size."""
    return [{"id": i, "name": w.name, "extent": w.extent, "tile_size": w.tile_size,
             "default": w is forest.default} for i, w in forest.worlds.items()]


@router.get("/api/worlds/{world_id}")
async def world_spec(world_id: str, forest: ForestDep):
    """A world's full spec (what its tiles are computed from)."""
    w = forest.world(world_id)
    return {"id": w.id, **w.to_dict()}


@router.get("/api/worlds/{world_id}/species")
async def species(world_id: str, forest: ForestDep):
    """A world's species and the asset ids of their model, cloud and coarse cloud."""
    return [s.__dict__ for s in forest.species(forest.world(world_id))]


@router.get("/api/worlds/{world_id}/tiles/{level}/{x}/{z}")
async def tile_instances(world_id: str, level: int, x: int, z: int, forest: ForestDep):
    """A level-0 tile's plant instances, computed on request (never baked)."""
    w = forest.world(world_id)
    key = forest.check_tile(w, level, x, z)
    data = await forest.instances(w, key)
    return Response(data, media_type="application/x-cloudforest-instances",
                    headers={"Cache-Control": REVALIDATE})


@router.get("/api/worlds/{world_id}/tiles/{level}/{x}/{z}/{kind}")
async def tile_asset(world_id: str, level: int, x: int, z: int, kind: str, request: Request, forest: ForestDep):
    """A tile's far or horizon asset, baked on first request."""
    if kind not in ("far", "horizon"):
        raise BadRequest(f"tile kind {kind!r} must be 'far' or 'horizon'")
    w = forest.world(world_id)
    key = forest.check_tile(w, level, x, z)
    aid = forest.tile_asset_id(w, key, kind)
    return etagged(request, aid, await forest.asset(aid), recipes.MEDIA_TYPES[kind], cache=REVALIDATE)


@router.get("/api/assets/{asset_id}")
async def asset(asset_id: str, request: Request, forest: ForestDep):
    """Any asset by content id (baked on first request when its recipe is known)."""
    data = await forest.asset(asset_id)
    return etagged(request, asset_id, data, recipes.MEDIA_TYPES.get(forest.kind(asset_id) or "",
                                                                  "application/octet-stream"))


async def cloud_of(forest: Forest, asset_id: str):
    """The :class:`BillboardCloud` of a cloud or horizon asset; NotFound for any other kind."""
    from shared.cloud.asset import BillboardCloud
    if forest.kind(asset_id) not in ("cloud", "horizon"):
        raise NotFound(f"asset {asset_id} is not a billboard cloud")
    return BillboardCloud.from_bytes(await forest.asset(asset_id))


@router.get("/api/assets/{asset_id}/atlas.png")
async def atlas_png(asset_id: str, request: Request, forest: ForestDep, layer: str = "color"):
    """One atlas layer of a billboard cloud as PNG, for looking at."""
    if layer not in ("color", "normal", "prelit"):
        raise BadRequest(f"layer {layer!r} must be color, normal or prelit")
    from PIL import Image
    cloud = await cloud_of(forest, asset_id)
    buf = io.BytesIO()
    Image.fromarray(getattr(cloud, layer)).save(buf, format="PNG")
    return etagged(request, f"{asset_id}-{layer}", buf.getvalue(), "image/png")


@router.get("/api/assets/{asset_id}/cloud.glb")
async def cloud_glb(asset_id: str, request: Request, forest: ForestDep):
    """A billboard cloud as glTF binary, for other viewers."""
    cloud = await cloud_of(forest, asset_id)
    return etagged(request, f"{asset_id}-glb", cloud.to_glb(), "model/gltf-binary")


@router.websocket("/ws")
async def ws(websocket: WebSocket):
    """One streaming session (server.stream), counted in the health stats while open."""
    stats = websocket.app.state.stats
    stats["connections"] += 1
    try:
        await Session(websocket, websocket.app.state.forest, stats).run()
    finally:
        stats["connections"] -= 1
