"""The study server against hostile input (issue 36): ``--allow-host`` checked at start, nested JSON
a 400, a body that trickles in refused after a timeout."""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from test_study import make_study

from goalrl.cli import main
from goalrl.study.app import create_app
from goalrl.study.guard import RequestGuard, check_allowed

HOST = "testserver"


def _error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err.removeprefix("goalrl: error: ").rstrip("\n")


@pytest.mark.parametrize("entry", ["evil@x", "a b", "x/y", "-bad.example", "exa mple:80", ""])
def test_serve_refuses_a_bad_allow_host_before_binding(tmp_path: Path, capsys, entry: str) -> None:
    db = tmp_path / "study.sqlite"
    assert main(["study", "serve", "--data", str(tmp_path / "data"), "--db", str(db),
                 f"--allow-host={entry}", "--port", "1"]) == 2
    assert _error(capsys) == f"--allow-host {entry!r} is not a host name, IP address or host:port"
    assert not db.exists()


@pytest.mark.parametrize("entry", ["study.example.org", "lab-pc", "10.0.0.7:8000", "[::1]:8000",
                                   "my_host", "host.local."])
def test_real_host_names_are_allowed(entry: str) -> None:
    assert check_allowed(entry)[0]


def test_create_app_refuses_a_bad_host_at_once(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="allowed host 'evil@x' is not a host name or host:port"):
        create_app(make_study(tmp_path), allowed_hosts=["evil@x"])


def test_nested_json_is_a_400(tmp_path: Path) -> None:
    client = TestClient(create_app(make_study(tmp_path), allowed_hosts=[HOST]),
                        headers={"Origin": f"http://{HOST}"})
    for body in (b"[" * 4096, b'{"subject": ' + b"[" * 2000 + b"]" * 2000 + b"}"):
        response = client.post("/api/rate", content=body,
                               headers={"Content-Type": "application/json"})
        assert response.status_code == 400, response.text
        assert response.json() == {"detail": "request body must be JSON {subject, image_id, rating}"}


def test_a_body_that_never_ends_is_refused_after_the_timeout() -> None:
    reached: list[str] = []

    async def app(scope: Any, receive: Any, send: Any) -> None:
        reached.append("app")

    guard = RequestGuard(app, allowed_hosts=[HOST], max_body=4096, body_timeout=0.05)
    sent: list[dict[str, Any]] = []

    async def trickle() -> dict[str, Any]:
        await asyncio.sleep(3600)  # the client sends the headers, then nothing
        return {"type": "http.request", "body": b"", "more_body": False}

    async def send(message: dict[str, Any]) -> None:
        sent.append(message)

    scope = {"type": "http", "method": "POST", "path": "/api/rate", "query_string": b"",
             "headers": [(b"host", HOST.encode()), (b"origin", f"http://{HOST}".encode()),
                         (b"content-type", b"application/json")]}
    asyncio.run(asyncio.wait_for(guard(scope, trickle, send), 5))
    assert sent[0]["status"] == 408 and not reached
    assert b"request body not received within 0.05 s" in sent[1]["body"]
    assert (b"connection", b"close") in sent[0]["headers"]
