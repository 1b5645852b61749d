"""Rating study over HTTP (FastAPI TestClient): the page, the API, images, bad input."""

from __future__ import annotations

import os
import socket
import sqlite3
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest
import uvicorn
from fastapi.testclient import TestClient
from live_server import serving
from test_study import make_study

from goalrl.cli.study import listen
from goalrl.study.app import MAX_BODY_BYTES, create_app
from goalrl.study.catalog import Study
from goalrl.study.store import RatingStore

HOST = "testserver"  # TestClient's Host header


def app_client(study: Study) -> TestClient:
    """A client of ``study``'s app that talks as the study page does: same Host, same Origin."""
    return TestClient(create_app(study, allowed_hosts=[HOST]), headers={"Origin": f"http://{HOST}"})


@pytest.fixture
def client(tmp_path: Path) -> TestClient:
    return app_client(make_study(tmp_path))


def rate(client: TestClient, subject: str, image_id: str, rating: object) -> dict:
    response = client.post("/api/rate", json={"subject": subject, "image_id": image_id,
                                              "rating": rating})
    assert response.status_code == 200, response.text
    return response.json()


def test_page_and_static_files_are_served(client: TestClient) -> None:
    page = client.get("/")
    assert page.status_code == 200
    assert "Definitely unstable" in page.text and "/static/study.js" in page.text
    assert client.get("/static/study.js").status_code == 200
    choices = client.get("/api/choices").json()["choices"]
    assert [c["rating"] for c in choices] == [1, 2, 3, 4, 5]


def test_next_gives_an_image_that_is_served(client: TestClient) -> None:
    item = client.get("/api/next", params={"subject": "alice"}).json()
    assert (item["rated"], item["total"], item["done"]) == (0, 18, False)
    assert "stable" not in item and "group" not in item  # the page must not leak the label
    image = client.get(item["image_url"])
    assert image.status_code == 200 and image.headers["content-type"] == "image/png"
    assert image.content[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "url",
    ["/images/../metadata.json", "/images/..%2F..%2Fmetadata.json", "/images/%2e%2e%2fstudy.sqlite",
     "/images/metadata.jsonl", "/images/4B-2D-Uni-train-000.png", "/images/nope.png",
     "/images/4B-2D-Uni-test-000.PNG", "/images/%00.png", "/static/../study.py"],
)
def test_nothing_outside_the_test_images_is_served(client: TestClient, url: str) -> None:
    response = client.get(url)
    assert response.status_code == 404
    assert not response.content.startswith(b"\x89PNG") and b"schema" not in response.content


def test_bad_subjects_are_rejected(client: TestClient) -> None:
    assert client.get("/api/next").json() == {
        "detail": "subject is required (letters, digits, '_.@-', at most 64)"}
    response = client.get("/api/next", params={"subject": "../../etc"})
    assert response.status_code == 400
    assert response.json()["detail"] == (
        "bad subject id '../../etc': use letters, digits, '_.@-', at most 64")


@pytest.mark.parametrize(
    ("rating", "detail"),
    [(0, "rating must be an integer from 1 to 5, got 0"),
     (6, "rating must be an integer from 1 to 5, got 6"),
     (2.5, "rating must be an integer from 1 to 5, got 2.5"),
     ("3", "rating must be an integer from 1 to 5, got '3'"),
     (True, "rating must be an integer from 1 to 5, got True"),
     (None, "rating must be an integer from 1 to 5, got None")],
)
def test_ratings_outside_1_to_5_are_rejected(client: TestClient, rating: object,
                                             detail: str) -> None:
    image_id = client.get("/api/next", params={"subject": "alice"}).json()["image_id"]
    response = client.post("/api/rate", json={"subject": "alice", "image_id": image_id,
                                              "rating": rating})
    assert (response.status_code, response.json()) == (400, {"detail": detail})


@pytest.mark.parametrize(
    ("body", "detail"),
    [({"subject": "alice", "image_id": "nope", "rating": 3}, "unknown image id 'nope'"),
     ({"subject": "alice", "image_id": "../images/x", "rating": 3},
      "unknown image id '../images/x'"),
     ({"subject": "alice", "image_id": "4B-2D-Uni-train-000", "rating": 3},
      "unknown image id '4B-2D-Uni-train-000'"),
     ({"subject": "carol", "image_id": "4B-2D-Uni-test-000", "rating": 3},
      "unknown subject 'carol': ask GET /api/next first"),
     ({"subject": "alice", "rating": 3}, "image_id must be a string"),
     ([1, 2], "body must be a JSON object {subject, image_id, rating}")],
)
def test_unknown_ids_and_subjects_are_rejected(client: TestClient, body: object,
                                               detail: str) -> None:
    client.get("/api/next", params={"subject": "alice"})
    response = client.post("/api/rate", json=body)
    assert (response.status_code, response.json()) == (400, {"detail": detail})


@pytest.mark.parametrize("response_ms", [-1, 1e300, "5", True])
def test_bad_response_times_are_rejected(client: TestClient, response_ms: object) -> None:
    image_id = client.get("/api/next", params={"subject": "alice"}).json()["image_id"]
    response = client.post("/api/rate", json={"subject": "alice", "image_id": image_id,
                                              "rating": 3, "response_ms": response_ms})
    assert response.status_code == 400
    assert response.json()["detail"] == (
        f"response_ms must be a number from 0 to 1e15, got {response_ms!r}")


def test_non_json_body_is_rejected(client: TestClient) -> None:
    response = client.post("/api/rate", content=b"rating=3",
                           headers={"Content-Type": "application/json"})
    assert response.status_code == 400
    assert response.json() == {"detail": "request body must be JSON {subject, image_id, rating}"}


def test_an_image_outside_the_subjects_sample_is_rejected(tmp_path: Path) -> None:
    study = make_study(tmp_path)
    client = app_client(study)
    client.get("/api/next", params={"subject": "alice"})
    other = sorted(set(study.catalog.images) - set(study.store.assignment("alice")))[0]
    response = client.post("/api/rate", json={"subject": "alice", "image_id": other, "rating": 1})
    assert response.status_code == 400
    assert response.json()["detail"] == f"image {other!r} is not in the sample of subject 'alice'"


def test_rating_is_committed_and_a_second_one_is_refused(client: TestClient,
                                                         tmp_path: Path) -> None:
    item = client.get("/api/next", params={"subject": "alice"}).json()
    rate(client, "alice", item["image_id"], 2)
    with sqlite3.connect(tmp_path / "study.sqlite") as conn:  # a second, independent reader
        rows = conn.execute("SELECT subject, image_id, rating FROM ratings").fetchall()
        mode = conn.execute("PRAGMA journal_mode").fetchone()[0]
    assert rows == [("alice", item["image_id"], 2)] and mode == "wal"
    again = client.post("/api/rate", json={"subject": "alice", "image_id": item["image_id"],
                                           "rating": 5})
    assert again.status_code == 409
    assert again.json()["detail"] == f"subject 'alice' has already rated image {item['image_id']!r}"


def test_a_returning_subject_resumes_and_finishes(tmp_path: Path) -> None:
    study = make_study(tmp_path)
    client = app_client(study)
    item = client.get("/api/next", params={"subject": "alice"}).json()
    for _ in range(5):
        item = rate(client, "alice", item["image_id"], 4)["next"]
    fresh = app_client(Study(study.catalog, RatingStore(tmp_path / "study.sqlite")))
    resumed = fresh.get("/api/next", params={"subject": "alice"}).json()
    assert resumed == item and resumed["rated"] == 5
    while not item["done"]:
        item = rate(fresh, "alice", item["image_id"], 1)["next"]
    assert item == {"subject": "alice", "total": 18, "rated": 18, "done": True}


def test_two_subjects_rate_at_the_same_time(client: TestClient, tmp_path: Path) -> None:
    errors: list[BaseException] = []

    def session(subject: str) -> None:
        try:
            item = client.get("/api/next", params={"subject": subject}).json()
            while not item["done"]:
                item = rate(client, subject, item["image_id"], 3)["next"]
        except BaseException as exc:  # surfaced below: a thread's failure must fail the test
            errors.append(exc)

    threads = [threading.Thread(target=session, args=(s,)) for s in ("alice", "bob")]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    assert errors == []
    with sqlite3.connect(tmp_path / "study.sqlite") as conn:
        counts = conn.execute("SELECT subject, COUNT(*) FROM ratings GROUP BY subject").fetchall()
    assert sorted(counts) == [("alice", 18), ("bob", 18)]


# --- hardening: origin, Host, content type, body size, subject names, symlinks ------------------


def stored(tmp_path: Path) -> list[tuple]:
    with sqlite3.connect(tmp_path / "study.sqlite") as conn:
        return conn.execute("SELECT subject, image_id, rating FROM ratings").fetchall()


@pytest.mark.parametrize(
    ("headers", "status", "detail"),
    [({"Content-Type": "text/plain"}, 415,
      "Content-Type must be application/json, got 'text/plain'"),
     ({"Content-Type": "application/x-www-form-urlencoded"}, 415,
      "Content-Type must be application/json, got 'application/x-www-form-urlencoded'"),
     ({"Content-Type": ""}, 415, "Content-Type must be application/json, got ''"),
     ({"Origin": "http://evil.example"}, 403,
      "cross-origin request from 'http://evil.example' refused"),
     ({"Origin": "null"}, 403, "cross-origin request from 'null' refused"),
     ({"Origin": "http://testserver:8080"}, 403,
      "cross-origin request from 'http://testserver:8080' refused"),
     ({"Sec-Fetch-Site": "cross-site"}, 403,
      "cross-site request refused (Sec-Fetch-Site: cross-site)"),
     ({"Sec-Fetch-Site": "same-site"}, 403,
      "cross-site request refused (Sec-Fetch-Site: same-site)")],
)
def test_cross_site_and_non_json_posts_are_refused_and_not_stored(
        client: TestClient, tmp_path: Path, headers: dict[str, str], status: int,
        detail: str) -> None:
    image_id = client.get("/api/next", params={"subject": "alice"}).json()["image_id"]
    body = f'{{"subject": "alice", "image_id": "{image_id}", "rating": 3}}'
    sent = {"Content-Type": "application/json", **headers}
    response = client.post("/api/rate", content=body, headers=sent)
    assert (response.status_code, response.json()) == (status, {"detail": detail})
    assert stored(tmp_path) == []


def test_a_post_needs_an_origin_or_a_same_origin_referer(tmp_path: Path) -> None:
    study = make_study(tmp_path)
    bare = TestClient(create_app(study, allowed_hosts=[HOST]))  # sends no Origin
    image_id = bare.get("/api/next", params={"subject": "alice"}).json()["image_id"]
    body = {"subject": "alice", "image_id": image_id, "rating": 2}
    refused = bare.post("/api/rate", json=body)
    assert (refused.status_code, refused.json()) == (
        403, {"detail": "a POST needs an Origin or Referer header of this server"})
    assert bare.post("/api/rate", json=body,
                     headers={"Referer": "http://evil.example/testserver"}).status_code == 403
    ok = bare.post("/api/rate", json=body, headers={"Referer": "http://testserver/?subject=alice",
                                                    "Sec-Fetch-Site": "same-origin"})
    assert ok.status_code == 200, ok.text
    assert stored(tmp_path) == [("alice", image_id, 2)]


def test_cross_site_api_reads_are_refused(client: TestClient, tmp_path: Path) -> None:
    evil = client.get("/api/next", params={"subject": "alice"},
                      headers={"Origin": "http://evil.example"})
    assert evil.status_code == 403
    img_tag = client.get("/api/next", params={"subject": "alice"},
                         headers={"Sec-Fetch-Site": "cross-site"})
    assert img_tag.status_code == 403
    assert RatingStore(tmp_path / "study.sqlite").assignment("alice") == []  # nothing drawn
    typed = client.get("/api/next", params={"subject": "alice"}, headers={"Sec-Fetch-Site": "none"})
    assert typed.status_code == 200


@pytest.mark.parametrize("host", ["evil.example", "evil.example:8000", "127.0.0.1:8001",
                                  "127.0.0.1:8000@evil.example", "", "[::1", "127.0.0.1:x"])
def test_a_host_header_outside_the_allowed_ones_is_refused(tmp_path: Path, host: str) -> None:
    app = create_app(make_study(tmp_path), allowed_hosts=["127.0.0.1:8000", "localhost:8000"])
    client = TestClient(app, base_url="http://127.0.0.1:8000")
    for path in ("/", "/api/next?subject=alice", "/images/4B-2D-Uni-test-000.png"):
        assert client.get(path).status_code == 200, path
        refused = client.get(path, headers={"Host": host})
        assert refused.status_code == 400, (path, host)
        assert refused.json() == {"detail": f"unknown Host header {host!r}: "
                                            "open the address the server printed"}
    assert client.get("/", headers={"Host": "LOCALHOST:8000"}).status_code == 200


def test_by_default_only_loopback_names_are_answered(tmp_path: Path) -> None:
    app = create_app(make_study(tmp_path))
    assert TestClient(app).get("/").status_code == 400  # Host: testserver
    for base in ("http://127.0.0.1:8123", "http://localhost", "http://[::1]:9000"):
        assert TestClient(app, base_url=base).get("/").status_code == 200, base


def test_a_body_over_the_limit_is_refused_and_one_at_it_is_read(client: TestClient,
                                                                tmp_path: Path) -> None:
    image_id = client.get("/api/next", params={"subject": "alice"}).json()["image_id"]
    body = f'{{"subject": "alice", "image_id": "{image_id}", "rating": 4}}'.encode()
    at_limit = body + b" " * (MAX_BODY_BYTES - len(body))
    headers = {"Content-Type": "application/json"}
    over = client.post("/api/rate", content=at_limit + b" ", headers=headers)
    assert (over.status_code, over.json()) == (413, {"detail": "request body over 4096 bytes"})
    assert stored(tmp_path) == []
    assert client.post("/api/rate", content=at_limit, headers=headers).status_code == 200
    assert stored(tmp_path) == [("alice", image_id, 4)]


@pytest.mark.parametrize("subject", ["alice\n", "alice\r\n", "\nalice", "al ice", "alice\x00",
                                     "a" * 65])
def test_subject_names_must_match_in_full(client: TestClient, tmp_path: Path, subject: str) -> None:
    response = client.get("/api/next", params={"subject": subject})
    assert response.status_code == 400
    assert response.json()["detail"].startswith("bad subject id ")
    image_id = client.get("/api/next", params={"subject": "alice"}).json()["image_id"]
    posted = client.post("/api/rate", json={"subject": subject, "image_id": image_id, "rating": 3})
    assert posted.status_code == 400
    assert RatingStore(tmp_path / "study.sqlite").assignment(subject) == []


def test_a_symlink_swapped_in_after_startup_is_not_followed(tmp_path: Path) -> None:
    study = make_study(tmp_path)
    client = app_client(study)
    image = study.catalog.get("4B-2D-Uni-test-000").path
    secret = tmp_path / "secret.png"
    secret.write_bytes(b"\x89PNG\r\n\x1a\n secret")
    image.unlink()
    image.symlink_to(secret)
    response = client.get("/images/4B-2D-Uni-test-000.png")
    assert response.status_code == 404 and b"secret" not in response.content
    image.unlink()
    os.mkfifo(image)  # not a regular file: refused at once, no blocking open
    assert client.get("/images/4B-2D-Uni-test-000.png").status_code == 404


def test_a_folder_swapped_in_after_startup_is_not_followed(tmp_path: Path) -> None:
    study = make_study(tmp_path)
    client = app_client(study)
    folder = study.catalog.get("4B-2D-Uni-test-001").path.parent
    original = client.get("/images/4B-2D-Uni-test-001.png").content
    folder.rename(tmp_path / "moved")
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "elsewhere" / "4B-2D-Uni-test-001.png").write_bytes(b"\x89PNG\r\n\x1a\n other")
    folder.symlink_to(tmp_path / "elsewhere", target_is_directory=True)
    again = client.get("/images/4B-2D-Uni-test-001.png")
    assert again.status_code == 200 and again.content == original  # the folder opened at startup


# --- a real server: bodies are refused while they stream --------------------------------------


@pytest.fixture
def live(tmp_path: Path) -> Iterator[tuple[str, int]]:
    """The app under uvicorn on 127.0.0.1 (a free port) in a thread; yields (host, port)."""
    study = make_study(tmp_path)
    with serving(listen("127.0.0.1", 0), lambda port: uvicorn.Config(
            create_app(study, allowed_hosts=[f"127.0.0.1:{port}", f"localhost:{port}"]),
            log_level="warning")) as port:
        yield "127.0.0.1", port


def post_head(port: int, *extra: str) -> bytes:
    lines = ["POST /api/rate HTTP/1.1", f"Host: 127.0.0.1:{port}",
             f"Origin: http://127.0.0.1:{port}", "Content-Type: application/json", *extra]
    return ("\r\n".join(lines) + "\r\n\r\n").encode()


def status_of(conn: socket.socket) -> bytes:
    reply = b""
    while b"\r\n" not in reply:
        chunk = conn.recv(4096)
        if not chunk:
            break
        reply += chunk
    return reply.split(b"\r\n")[0]


def test_a_chunked_body_is_refused_at_the_limit_before_it_ends(live: tuple[str, int]) -> None:
    with socket.create_connection(live, timeout=5) as conn:
        conn.sendall(post_head(live[1], "Transfer-Encoding: chunked"))
        for _ in range(5):  # 5 KiB of a body that never ends: waiting for its end would time out
            conn.sendall(b"400\r\n" + b" " * 1024 + b"\r\n")
        assert status_of(conn) == b"HTTP/1.1 413 Request Entity Too Large"


def test_a_declared_length_over_the_limit_is_refused_before_any_byte(live: tuple[str, int]) -> None:
    with socket.create_connection(live, timeout=5) as conn:
        conn.sendall(post_head(live[1], f"Content-Length: {300 << 20}"))
        assert status_of(conn) == b"HTTP/1.1 413 Request Entity Too Large"


CHROMIUM = Path("/usr/bin/chromium")
POST_FROM_PAGE = """async ([url, body, type, mode]) => {
  const headers = {"Content-Type": type};
  try { return (await fetch(url, {method: "POST", mode, headers, body})).status; }
  catch (e) { return "blocked"; }
}"""


@pytest.mark.skipif(not CHROMIUM.exists(), reason="needs Debian chromium at /usr/bin/chromium")
def test_in_chromium_only_a_same_origin_page_can_rate(live: tuple[str, int],
                                                      tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    port = live[1]
    url = f"http://127.0.0.1:{port}/api/rate"
    image_id = app_client(make_study(tmp_path / "peek")).get(
        "/api/next", params={"subject": "alice"}).json()["image_id"]  # same seed, same sample
    body = f'{{"subject": "alice", "image_id": "{image_id}", "rating": 5}}'
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), headless=True,
                                    args=["--no-sandbox", "--disable-gpu"])
        try:
            page = browser.new_page()
            page.goto(f"http://127.0.0.1:{port}/")
            assert page.evaluate("fetch('/api/next?subject=alice').then(r => r.status)") == 200
            page.goto(f"http://localhost:{port}/")  # another origin (an allowed Host, too)
            for kind, mode in (("text/plain", "no-cors"), ("application/json", "cors")):
                page.evaluate(POST_FROM_PAGE, [url, body, kind, mode])
            assert stored(tmp_path) == []
            page.goto(f"http://127.0.0.1:{port}/")
            same = page.evaluate(POST_FROM_PAGE, ["/api/rate", body, "application/json", "cors"])
            assert same == 200
        finally:
            browser.close()
    assert stored(tmp_path) == [("alice", image_id, 5)]
