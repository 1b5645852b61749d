"""The rating study's web app (FastAPI): the page, its JSON API and the dataset's test images.

Routes: ``GET /`` the page; ``GET /static/*`` its script and style; ``GET /api/next?subject=ID``;
``POST /api/rate`` with ``{subject, image_id, rating[, response_ms]}``; ``GET /images/<id>.png``
(only ids of the catalog, served from the path the catalog resolved: nothing else on disk).
Bad input answers ``{"detail": message}`` with status 400 (409 for a pair rated twice); every
request first passes ``goalrl.study.guard.RequestGuard`` (Host allow-list, same origin, JSON
content type, streamed body limit: 400/403/415/413).

Image folders are opened once, when the app is built; an image is then opened relative to its
folder's descriptor with ``O_NOFOLLOW``, so a symlink swapped in later is refused (404), and a
folder renamed or replaced later is not followed either.
"""

from __future__ import annotations

import json
import os
import stat
import weakref
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from fastapi import FastAPI, Request
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.concurrency import run_in_threadpool

from goalrl.study.catalog import CHOICES, Study, StudyInputError
from goalrl.study.guard import LOOPBACK_HOSTS, RequestGuard, check_allowed

STATIC_DIR = Path(__file__).with_name("static")
MAX_BODY_BYTES = 4096
MAX_IMAGE_BYTES = 64 << 20
_OPEN_FILE = os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC


def create_app(study: Study, *, allowed_hosts: Iterable[str] = LOOPBACK_HOSTS) -> FastAPI:
    """The app serving ``study``; one process can serve many subjects at once.

    ``allowed_hosts``: the ``Host`` values it answers (``name`` or ``name:port``, see
    ``goalrl.study.guard``); the CLI passes the bind address and port.
    """
    hosts = list(allowed_hosts)
    for host in hosts:  # now: Starlette builds the middleware on the first request (a 500 there)
        check_allowed(host)
    app = FastAPI(title="goalrl stability rating study", docs_url=None, redoc_url=None)
    app.add_middleware(RequestGuard, allowed_hosts=hosts, max_body=MAX_BODY_BYTES)
    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")
    folders = _open_folders(study, app)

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
    async def image(file_name: str) -> Response:
        unknown = StudyInputError(f"unknown image {file_name[:80]!r}", status=404)
        stem, dot, ext = file_name.rpartition(".")
        if not dot or ext != "png":
            raise unknown
        try:
            path = study.catalog.get(stem).path
        except StudyInputError:
            raise unknown from None
        data = await run_in_threadpool(read_no_follow, folders[path.parent], path.name)
        if data is None:
            raise unknown
        return Response(data, media_type="image/png")

    return app


def _open_folders(study: Study, app: FastAPI) -> dict[Path, int]:
    """A descriptor per image folder of the catalog, closed when the app is collected."""
    folders: dict[Path, int] = {}
    for image in study.catalog.images.values():
        if image.path.parent not in folders:
            fd = os.open(image.path.parent, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
            folders[image.path.parent] = fd
            weakref.finalize(app, os.close, fd)
    return folders


def read_no_follow(folder_fd: int, name: str) -> bytes | None:
    """The bytes of regular file ``name`` in the folder, or None: missing, a symlink (not
    followed), not a regular file, or over ``MAX_IMAGE_BYTES``."""
    try:
        fd = os.open(name, _OPEN_FILE, dir_fd=folder_fd)
    except OSError:
        return None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode) or info.st_size > MAX_IMAGE_BYTES:
            return None
        with open(fd, "rb", closefd=False) as f:
            return f.read(MAX_IMAGE_BYTES)
    finally:
        os.close(fd)


def _parse_json(body: bytes) -> object:
    try:
        return json.loads(body)
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError):  # RecursionError: [[[[...
        raise StudyInputError("request body must be JSON {subject, image_id, rating}") from None


def _no_store(content: dict[str, Any]) -> JSONResponse:
    return JSONResponse(content, headers={"Cache-Control": "no-store"})
