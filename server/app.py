"""The FastAPI application: the routes of :mod:`server.routes` over one world's forest."""
from __future__ import annotations

from contextlib import asynccontextmanager

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from shared.world.spec import WorldSpec

from .bakery import BakeError, Bakery
from .cache import AssetCache, InvalidAssetId
from .forest import BadRequest, Forest, NotFound
from .routes import router


def _error(status: int, code: str, detail: str) -> JSONResponse:
    return JSONResponse({"error": code, "detail": detail}, status_code=status)


def _handler(status: int, code: str):
    """An exception handler answering ``status`` with ``{"error": code, "detail": str(err)}``."""
    async def handle(request: Request, err: Exception) -> JSONResponse:
        return _error(status, code, str(err))
    return handle


async def _invalid(request: Request, err: RequestValidationError) -> JSONResponse:
    return _error(400, "bad_request", "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in err.errors()))


# Domain errors answer JSON {"error": code, "detail": message}; clients match on the code.
ERRORS = {NotFound: _handler(404, "not_found"), InvalidAssetId: _handler(400, "bad_asset_id"),
          BadRequest: _handler(400, "bad_request"), RequestValidationError: _invalid,
          BakeError: _handler(503, "bake_failed")}


@asynccontextmanager
async def lifespan(app: FastAPI):
    """Stops the bake workers when the server shuts down."""
    try:
        yield
    finally:
        app.state.forest.bakery.close()


def create_app(world: WorldSpec, cache: AssetCache, bakery: Bakery) -> FastAPI:
    """The app serving ``world`` (and the built-in worlds) from ``cache``, baking misses on ``bakery``."""
    app = FastAPI(title="cloudforest", version="0.1.0",
                  description="Implicit forests: baked billboard clouds and tiles, streamed.",
                  exception_handlers=ERRORS, lifespan=lifespan)
    app.state.forest = Forest(world, cache, bakery)
    app.state.stats = {"connections": 0}
    app.include_router(router)
    return app
