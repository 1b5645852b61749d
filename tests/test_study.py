"""Rating study: catalog loading, balanced per-subject samples, the SQLite store.

``make_dataset`` builds a tiny dataset in the on-disk layout of DESIGN.md; the other study tests
import it from here.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from goalrl.study.catalog import Catalog, Study, StudyInputError, subject_sample
from goalrl.study.store import RatingStore

GROUPS = ("4B-2D-Uni", "4B-3D-NonUni", "14B-3D-Uni")


def make_dataset(root: Path, groups: tuple[str, ...] = GROUPS, per_group: int = 8,
                 train_per_group: int = 2) -> Path:
    """A dataset folder: ``per_group`` test and ``train_per_group`` train images per group.

    Image ``k`` of a group is stable iff ``k`` is even. Ids are ``<group>-<split>-<k>``.
    """
    (root / "images").mkdir(parents=True)
    (root / "masks").mkdir()
    rows = []
    for g_index, group in enumerate(groups):
        for split, n in (("test", per_group), ("train", train_per_group)):
            for k in range(n):
                image_id = f"{group}-{split}-{k:03d}"
                pixels = np.full((16, 16, 3), (40 * g_index, 7 * k, 100), dtype=np.uint8)
                Image.fromarray(pixels).save(root / "images" / f"{image_id}.png")
                Image.fromarray(pixels[..., 0] > 50).save(root / "masks" / f"{image_id}.png")
                rows.append({"file_name": f"{image_id}.png", "id": image_id, "group": group,
                             "split": split, "seed": k, "stable": k % 2 == 0,
                             "max_displacement": 0.0 if k % 2 == 0 else 0.5})
    lines = "\n".join(json.dumps(r) for r in rows) + "\n"
    (root / "images" / "metadata.jsonl").write_text(lines)
    (root / "metadata.json").write_text(json.dumps({"schema": 1, "seed": 0}))
    return root


def make_study(tmp_path: Path, **kwargs: object) -> Study:
    catalog = Catalog.load(make_dataset(tmp_path / "data", **kwargs))  # type: ignore[arg-type]
    return Study(catalog, RatingStore(tmp_path / "study.sqlite"))


def test_catalog_keeps_only_the_test_split(tmp_path: Path) -> None:
    catalog = Catalog.load(make_dataset(tmp_path / "data"))
    assert catalog.groups() == sorted(GROUPS)
    assert len(catalog.images) == 3 * 8
    assert all("-test-" in i for i in catalog.images)
    assert catalog.images["4B-2D-Uni-test-002"].stable is True


def test_missing_dataset_folder_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="dataset folder not found: .*nowhere"):
        Catalog.load(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="is not a goalrl dataset"):
        Catalog.load(tmp_path / "empty")


@pytest.mark.parametrize(
    ("row", "message"),
    [
        ("{not json", "metadata.jsonl:1: not valid JSON"),
        ('{"id": "a"}', "metadata.jsonl:1: a row needs the keys file_name, id, group, split"),
        ('{"file_name": "../x.png", "id": "a", "group": "4B-2D-Uni", "split": "test", '
         '"stable": true}', "metadata.jsonl:1: file_name '../x.png' is outside"),
        ('{"file_name": "a.png", "id": "../a", "group": "4B-2D-Uni", "split": "test", '
         '"stable": true}', "metadata.jsonl:1: bad image id '../a'"),
    ],
)
def test_malformed_metadata_rows_are_rejected(tmp_path: Path, row: str, message: str) -> None:
    (tmp_path / "images").mkdir()
    (tmp_path / "images" / "metadata.jsonl").write_text(row + "\n")
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        Catalog.load(tmp_path)


def test_sample_is_balanced_deterministic_and_per_subject(tmp_path: Path) -> None:
    catalog = Catalog.load(make_dataset(tmp_path / "data"))
    alice = subject_sample(catalog, "alice")
    assert alice == subject_sample(catalog, "alice")
    assert len(alice) == len(set(alice)) == 6 * 3
    assert {g: sum(catalog.images[i].group == g for i in alice) for g in GROUPS} == dict.fromkeys(
        GROUPS, 6)
    assert alice != subject_sample(catalog, "bob")
    assert alice != subject_sample(catalog, "alice", seed=1)


def test_small_groups_give_all_they_have(tmp_path: Path) -> None:
    catalog = Catalog.load(make_dataset(tmp_path / "data", groups=("6B-2D-Uni",), per_group=4))
    assert sorted(subject_sample(catalog, "x")) == sorted(catalog.images)


def test_store_is_wal_and_keeps_ratings_across_reopen(tmp_path: Path) -> None:
    store = RatingStore(tmp_path / "db" / "study.sqlite")
    assert store.journal_mode() == "wal"
    store.assign("s1", ["a", "b"])
    assert store.assign("s1", ["c"]) == ["a", "b"]
    store.add("s1", "a", 4, 1200)
    again = RatingStore(tmp_path / "db" / "study.sqlite")
    assert [(r.subject, r.image_id, r.rating, r.response_ms) for r in again.ratings()] == [
        ("s1", "a", 4, 1200)]
    with pytest.raises(StudyInputError, match="subject 's1' has already rated image 'a'"):
        again.add("s1", "a", 2, None)


def test_next_walks_the_sample_and_resumes(tmp_path: Path) -> None:
    study = make_study(tmp_path)
    first = study.next("alice")
    assert (first["rated"], first["total"], first["done"]) == (0, 18, False)
    after = study.rate({"subject": "alice", "image_id": first["image_id"], "rating": 5})["next"]
    assert after["rated"] == 1 and after["image_id"] != first["image_id"]
    reopened = Study(study.catalog, RatingStore(tmp_path / "study.sqlite"))
    assert reopened.next("alice") == after


def test_a_database_keeps_its_sampling_settings(tmp_path: Path) -> None:
    study = make_study(tmp_path)
    assert Study(study.catalog, study.store).per_group == 6
    with pytest.raises(ValueError, match=r"study.sqlite was started with per_group=6, seed=0: "
                                         r"keep those settings or use a new --db"):
        Study(study.catalog, RatingStore(tmp_path / "study.sqlite"), per_group=4, seed=1)


@pytest.mark.parametrize(
    ("extra", "message"),
    [(["--data", "nowhere"], "goalrl: error: dataset folder not found: nowhere"),
     (["--data", "data", "--port", "0"], "goalrl: error: --port must be 1-65535, got 0"),
     (["--data", "data", "--per-group", "0"], "goalrl: error: --per-group must be at least 1, got 0")],
)
def test_serve_input_errors(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, extra: list[str],
                            message: str, capsys: pytest.CaptureFixture[str]) -> None:
    from goalrl.cli import main

    make_dataset(tmp_path / "data")
    monkeypatch.chdir(tmp_path)
    assert main(["study", "serve", "--db", "study.sqlite", *extra]) == 2
    assert capsys.readouterr().err.strip() == message
    assert not (tmp_path / "study.sqlite").exists()  # nothing written on bad input


def test_a_database_refuses_another_dataset(tmp_path: Path) -> None:
    study = make_study(tmp_path)
    study.next("alice")
    other = Catalog.load(make_dataset(tmp_path / "other", groups=("6B-2D-Uni",)))
    with pytest.raises(ValueError, match=r"^18 images in the samples of .*study.sqlite are not in "
                                         r"the test split of .*other, e.g. '.*': wrong --data\?$"):
        Study(other, study.store)


def test_serve_reports_a_taken_port_before_printing_the_url(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    import socket

    from goalrl.cli import main

    make_dataset(tmp_path / "data")
    monkeypatch.chdir(tmp_path)
    with socket.create_server(("127.0.0.1", 0)) as taken:
        port = taken.getsockname()[1]
        assert main(["study", "serve", "--data", "data", "--db", "study.sqlite",
                     "--port", str(port)]) == 2
    out, err = capsys.readouterr()
    assert err.strip() == (f"goalrl: error: listening on 127.0.0.1:{port} is taken "
                           "(is another server running there?)")
    assert out == "" and not (tmp_path / "study.sqlite").exists()


def test_serve_refuses_a_db_that_is_not_sqlite(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    import socket

    from goalrl.cli import main

    make_dataset(tmp_path / "data")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "notes.txt").write_text("these are my notes, not a database\n" * 10)
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    assert main(["study", "serve", "--data", "data", "--db", "notes.txt", "--port", str(port)]) == 2
    out, err = capsys.readouterr()
    assert err.strip() == ("goalrl: error: --db notes.txt is not a SQLite database of the study "
                           "(file is not a database)")
    assert out == "" and (tmp_path / "notes.txt").read_text().startswith("these are my notes")


def test_served_hosts_follow_the_bind_address() -> None:
    from goalrl.cli.study import served_hosts

    assert served_hosts("127.0.0.1", 8000, []) == ["127.0.0.1:8000", "localhost:8000", "[::1]:8000"]
    assert served_hosts("10.0.0.5", 80, ["lab.example", "proxy.example:8443"]) == [
        "10.0.0.5:80", "lab.example:80", "proxy.example:8443"]
    import socket

    wildcard = served_hosts("0.0.0.0", 8000, [])
    assert wildcard[:3] == ["127.0.0.1:8000", "localhost:8000", "[::1]:8000"]
    assert f"{socket.gethostname()}:8000" in wildcard
