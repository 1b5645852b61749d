"""Rating study over HTTP (FastAPI TestClient): the page, the API, images, bad input."""

from __future__ import annotations

import sqlite3
import threading
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from test_study import make_study

from goalrl.study.app import create_app
from goalrl.study.catalog import Study
from goalrl.study.store import RatingStore


@pytest.fixture
def client(tmp_path: Path) -> TestClient:
    return TestClient(create_app(make_study(tmp_path)))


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
    response = client.post("/api/rate", content=b"rating=3")
    assert response.status_code == 400
    assert response.json() == {"detail": "request body must be JSON {subject, image_id, rating}"}


def test_an_image_outside_the_subjects_sample_is_rejected(tmp_path: Path) -> None:
    study = make_study(tmp_path)
    client = TestClient(create_app(study))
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
    client = TestClient(create_app(study))
    item = client.get("/api/next", params={"subject": "alice"}).json()
    for _ in range(5):
        item = rate(client, "alice", item["image_id"], 4)["next"]
    fresh = TestClient(create_app(Study(study.catalog, RatingStore(tmp_path / "study.sqlite"))))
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
