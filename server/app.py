"""The FastAPI application: the routes of :mod:`server.routes` over one world's forest.

Every error is JSON ``{"error": code, "detail": message}``, unmatched routes and
unexpected failures included, and ``/openapi.json`` documents the 400s the
server really sends (not FastAPI's default 422).
"""
from __future__ import annotations

import logging
import os
from contextlib import asynccontextmanager

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.utils import get_openapi
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException

from shared.world.spec import WorldSpec

from . import docs
from .bakery import BakeError, Bakery
from .cache import AssetCache, Busy, InvalidAssetId
from .forest import BadRequest, Forest, NotFound
from .limits import Limits
from .routes import router

log = logging.getLogger("cloudforest.app")
HTTP_CODES = {404: "not_found", 405: "method_not_allowed"}


def _error(status: int, code: str, detail: str, headers: dict | None = None) -> JSONResponse:
    return JSONResponse({"error": code, "detail": detail}, status_code=status, headers=headers)


def _handler(status: int, code: str, headers: dict | None = None):
    """An exception handler answering ``status`` with ``{"error": code, "detail": str(err)}``."""
    async def handle(request: Request, err: Exception) -> JSONResponse:
        return _error(status, code, str(err), headers)
    return handle


async def _invalid(request: Request, err: RequestValidationError) -> JSONResponse:
    errors = err.errors()
    code = "bad_asset_id" if any(tuple(e["loc"]) == ("path", "asset_id") for e in errors) else "bad_request"
    return _error(400, code, "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in errors))


async def _http(request: Request, err: HTTPException) -> JSONResponse:
    """Starlette's own errors (no route, method not allowed), in the server's error shape."""
    return _error(err.status_code, HTTP_CODES.get(err.status_code, "http_error"), str(err.detail), err.headers)


async def _internal(request: Request, err: Exception) -> JSONResponse:
    """A bug: logged with its traceback, answered as JSON (should never happen)."""
    log.error("unexpected error on %s %s", request.method, request.url.path, exc_info=err)
    return _error(500, "internal", f"unexpected {type(err).__name__}; see the server log")


# Domain errors answer JSON {"error": code, "detail": message}; clients match on the code.
ERRORS = {NotFound: _handler(404, "not_found"), InvalidAssetId: _handler(400, "bad_asset_id"),
          BadRequest: _handler(400, "bad_request"), RequestValidationError: _invalid,
          BakeError: _handler(503, "bake_failed"), Busy: _handler(503, "busy", {"Retry-After": "1"}),
          HTTPException: _http, Exception: _internal}


@asynccontextmanager
async def lifespan(app: FastAPI):
    """Stops the bake workers when the server shuts down."""
    try:
        yield
    finally:
        app.state.forest.bakery.close()


def _openapi(app: FastAPI):
    """FastAPI's document, less the 422 it adds to every operation (validation errors are 400s
    here), with a real asset id (the default world's first coarse cloud) as the asset example."""
    def make() -> dict:
        if app.openapi_schema is None:
            doc = get_openapi(title=app.title, version=app.version, description=app.description, routes=app.routes)
            forest = app.state.forest
            example = forest.species(forest.default)[0].coarse
            for ops in doc["paths"].values():
                for op in ops.values():
                    op.get("responses", {}).pop("422", None)
                    for p in op.get("parameters", []):
                        if p["name"] == "asset_id":
                            p["schema"]["examples"] = [example]
            for name in ("HTTPValidationError", "ValidationError"):
                doc.get("components", {}).get("schemas", {}).pop(name, None)
            app.openapi_schema = doc
        return app.openapi_schema
    return make


def create_app(world: WorldSpec, cache: AssetCache, bakery: Bakery, limits: Limits | None = None,
               wire: str = "compact", process: tuple[int, int] = (0, 1)) -> FastAPI:
    """The app serving ``world`` (and the built-in worlds) from ``cache``, baking misses on ``bakery``.

    ``wire`` picks the assets' encoding (:data:`server.recipes.WIRE_MODES`); ``process``: (index,
    count) of this server process among those sharing its port (``--processes``)."""
    limits = limits or Limits()
    app = FastAPI(title="cloudforest", version="0.1.0",
                  description="Implicit forests: baked billboard clouds and tiles, streamed. Errors are "
                              '`{"error": code, "detail": sentence}`; see docs/server.md.',
                  exception_handlers=ERRORS, lifespan=lifespan, docs_url=None, redoc_url=None)
    cache.max_pending = limits.max_pending_bakes
    app.state.forest = Forest(world, cache, bakery, wire=wire)
    app.state.limits = limits
    app.state.stats = {"connections": 0}
    app.state.process = {"pid": os.getpid(), "process": process[0], "processes": process[1]}
    app.include_router(router)
    app.include_router(docs.router)
    app.openapi = _openapi(app)
    return app
