"""``/docs``: Swagger UI served from the ``fastapi-offline`` package's files, so it works with no network."""
from __future__ import annotations

from importlib.resources import files

from fastapi import APIRouter, HTTPException
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import HTMLResponse, Response

ASSETS = {"swagger-ui-bundle.js": "text/javascript", "swagger-ui.css": "text/css", "favicon.png": "image/png"}
PREFIX = "/docs-assets"

router = APIRouter(include_in_schema=False)


@router.get("/docs")
async def docs() -> HTMLResponse:
    """Swagger UI for the OpenAPI document, its scripts served from the package (works offline)."""
    return get_swagger_ui_html(openapi_url="/openapi.json", title="cloudforest API",
                               swagger_js_url=f"{PREFIX}/swagger-ui-bundle.js",
                               swagger_css_url=f"{PREFIX}/swagger-ui.css", swagger_favicon_url=f"{PREFIX}/favicon.png")


@router.get(PREFIX + "/{name}")
async def asset(name: str) -> Response:
    """One of Swagger UI's bundled files (404 for any other name)."""
    if name not in ASSETS:
        raise HTTPException(404, f"no docs asset {name!r}")
    data = (files("fastapi_offline") / "static" / name).read_bytes()
    return Response(data, media_type=ASSETS[name], headers={"Cache-Control": "public, max-age=86400"})
