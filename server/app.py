"""The FastAPI application: read-only REST for worlds and baked assets, /ws for streaming."""
from __future__ import annotations

import io
import logging

from fastapi import FastAPI, Request, WebSocket
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response

from shared.world.spec import WorldSpec

from . import recipes
from .bakery import Bakery, BakeError
from .cache import AssetCache, InvalidAssetId
from .forest import BadRequest, Forest, NotFound
from .stream import Session

log = logging.getLogger("cloudforest.server")
IMMUTABLE = "public, max-age=31536000, immutable"


def _error(status: int, code: str, detail: str) -> JSONResponse:
    return JSONResponse({"error": code, "detail": detail}, status_code=status)


REVALIDATE = "no-cache"  # name-addressed URLs: their content changes when a world's spec does


def create_app(world: WorldSpec, cache: AssetCache, bakery: Bakery) -> FastAPI:
    app = FastAPI(title="cloudforest", version="0.1.0",
                  description="Implicit forests: baked billboard clouds and tiles, streamed.")
    forest = Forest(world, cache, bakery)
    app.state.forest = forest
    app.state.stats = {"connections": 0}

    @app.exception_handler(NotFound)
    async def _nf(request: Request, err: NotFound):
        return _error(404, "not_found", str(err))

    @app.exception_handler(InvalidAssetId)
    async def _bad_id(request: Request, err: InvalidAssetId):
        return _error(400, "bad_asset_id", str(err))

    @app.exception_handler(BadRequest)
    async def _bad(request: Request, err: BadRequest):
        return _error(400, "bad_request", str(err))

    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, err: RequestValidationError):
        return _error(400, "bad_request", "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in err.errors()))

    @app.exception_handler(BakeError)
    async def _bake(request: Request, err: BakeError):
        return _error(503, "bake_failed", str(err))

    def etagged(request: Request, asset_id: str, data: bytes, media: str, cache: str = IMMUTABLE) -> Response:
        headers = {"ETag": f'"{asset_id}"', "Cache-Control": cache}
        tags = {t.strip() for t in request.headers.get("if-none-match", "").split(",")}
        if tags & {f'"{asset_id}"', asset_id, f'W/"{asset_id}"', "*"}:
            return Response(status_code=304, headers=headers)
        return Response(data, media_type=media, headers=headers)

    @app.get("/api/health")
    async def health():
        return {"status": "ok", "world": forest.default.id, "cache_bytes": cache.total_bytes,
                "bakes": cache.bakes, **app.state.stats}

    @app.get("/api/worlds")
    async def worlds():
        return [{"id": i, "name": w.name, "extent": w.extent, "tile_size": w.tile_size,
                 "default": w is forest.default} for i, w in forest.worlds.items()]

    @app.get("/api/worlds/{world_id}")
    async def world_spec(world_id: str):
        w = forest.world(world_id)
        return {"id": w.id, **w.to_dict()}

    @app.get("/api/worlds/{world_id}/species")
    async def species(world_id: str):
        return [s.__dict__ for s in forest.species(forest.world(world_id))]

    @app.get("/api/worlds/{world_id}/tiles/{level}/{x}/{z}")
    async def tile_instances(world_id: str, level: int, x: int, z: int, request: Request):
        w = forest.world(world_id)
        key = forest.check_tile(w, level, x, z)
        data = await forest.instances(w, key)
        return Response(data, media_type="application/x-cloudforest-instances",
                        headers={"Cache-Control": REVALIDATE})

    @app.get("/api/worlds/{world_id}/tiles/{level}/{x}/{z}/{kind}")
    async def tile_asset(world_id: str, level: int, x: int, z: int, kind: str, request: Request):
        if kind not in ("far", "horizon"):
            raise BadRequest(f"tile kind {kind!r} must be 'far' or 'horizon'")
        w = forest.world(world_id)
        key = forest.check_tile(w, level, x, z)
        aid = forest.tile_asset_id(w, key, kind)
        return etagged(request, aid, await forest.asset(aid), recipes.MEDIA_TYPES[kind], cache=REVALIDATE)

    @app.get("/api/assets/{asset_id}")
    async def asset(asset_id: str, request: Request):
        data = await forest.asset(asset_id)
        return etagged(request, asset_id, data, recipes.MEDIA_TYPES.get(forest.kind(asset_id) or "",
                                                                      "application/octet-stream"))

    async def cloud_of(asset_id: str):
        from shared.cloud.asset import BillboardCloud
        if forest.kind(asset_id) not in ("cloud", "horizon"):
            raise NotFound(f"asset {asset_id} is not a billboard cloud")
        return BillboardCloud.from_bytes(await forest.asset(asset_id))

    @app.get("/api/assets/{asset_id}/atlas.png")
    async def atlas_png(asset_id: str, request: Request, layer: str = "color"):
        if layer not in ("color", "normal", "prelit"):
            raise BadRequest(f"layer {layer!r} must be color, normal or prelit")
        from PIL import Image
        cloud = await cloud_of(asset_id)
        buf = io.BytesIO()
        Image.fromarray(getattr(cloud, layer)).save(buf, format="PNG")
        return etagged(request, f"{asset_id}-{layer}", buf.getvalue(), "image/png")

    @app.get("/api/assets/{asset_id}/cloud.glb")
    async def cloud_glb(asset_id: str, request: Request):
        cloud = await cloud_of(asset_id)
        return etagged(request, f"{asset_id}-glb", cloud.to_glb(), "model/gltf-binary")

    @app.websocket("/ws")
    async def ws(websocket: WebSocket):
        app.state.stats["connections"] += 1
        try:
            await Session(websocket, forest, app.state.stats).run()
        finally:
            app.state.stats["connections"] -= 1

    @app.on_event("shutdown")
    async def _shutdown():
        bakery.close()

    return app
