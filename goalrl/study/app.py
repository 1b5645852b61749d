"""The rating study's web app (FastAPI): the page, its JSON API and the dataset's test images.

Routes: ``GET /`` the page; ``GET /static/*`` its script and style; ``GET /api/next?subject=ID``;
``POST /api/rate`` with ``{subject, image_id, rating[, response_ms]}``; ``GET /images/<id>.png``
(only ids of the catalog, served from the path the catalog resolved: nothing else on disk).
Bad input answers ``{"detail": message}`` with status 400 (409 for a pair rated twice).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from fastapi import FastAPI, Request
from fastapi.responses import FileResponse, JSONResponse
from fastapi.staticfiles import StaticFiles
from starlette.concurrency import run_in_threadpool

from goalrl.study.catalog import CHOICES, Study, StudyInputError

STATIC_DIR = Path(__file__).with_name("static")
MAX_BODY_BYTES = 4096


def create_app(study: Study) -> FastAPI:
    """The app serving ``study``; one process can serve many subjects at once."""
    app = FastAPI(title="goalrl stability rating study", docs_url=None, redoc_url=None)
    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")

    @app.exception_handler(StudyInputError)
    async def _bad_input(request: Request, exc: StudyInputError) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=exc.status)

    @app.get("/", include_in_schema=False)
    async def page() -> FileResponse:
        return FileResponse(STATIC_DIR / "index.html", headers={"Cache-Control": "no-store"})

    @app.get("/api/choices")
    async def choices() -> dict[str, Any]:
        return {"choices": [{"rating": k, "label": v} for k, v in CHOICES.items()]}

    @app.get("/api/next")
    async def next_item(subject: str | None = None) -> JSONResponse:
        item = await run_in_threadpool(study.next, subject)
        return _no_store(item)

    @app.post("/api/rate")
    async def rate(request: Request) -> JSONResponse:
        payload = _parse_json(await request.body())
        result = await run_in_threadpool(study.rate, payload)
        return _no_store(result)

    @app.get("/images/{file_name}")
    async def image(file_name: str) -> FileResponse:
        stem, dot, ext = file_name.rpartition(".")
        if not dot or ext != "png":
            raise StudyInputError(f"unknown image {file_name[:80]!r}", status=404)
        try:
            found = study.catalog.get(stem)
        except StudyInputError:
            raise StudyInputError(f"unknown image {file_name[:80]!r}", status=404) from None
        return FileResponse(found.path, media_type="image/png")

    return app


def _parse_json(body: bytes) -> object:
    if len(body) > MAX_BODY_BYTES:
        raise StudyInputError(f"request body over {MAX_BODY_BYTES} bytes")
    try:
        return json.loads(body)
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise StudyInputError("request body must be JSON {subject, image_id, rating}") from None


def _no_store(content: dict[str, Any]) -> JSONResponse:
    return JSONResponse(content, headers={"Cache-Control": "no-store"})
