"""SQLite store of the rating study: each subject's sample (in order) and their ratings.

One short-lived connection per call, so request threads never share one; WAL journal so raters
read while another writes; ``synchronous=FULL`` so a rating is on disk when ``add`` returns.
"""

from __future__ import annotations

import sqlite3
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from goalrl import __version__

SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS assignments (
    subject TEXT NOT NULL, position INTEGER NOT NULL, image_id TEXT NOT NULL,
    PRIMARY KEY (subject, position), UNIQUE (subject, image_id));
CREATE TABLE IF NOT EXISTS ratings (
    subject TEXT NOT NULL, image_id TEXT NOT NULL,
    rating INTEGER NOT NULL CHECK (rating BETWEEN 1 AND 5),
    rated_at TEXT NOT NULL, response_ms INTEGER,
    PRIMARY KEY (subject, image_id));
"""


class StudyInputError(ValueError):
    """Bad input from a rater; ``status`` is the HTTP status the app answers with."""

    def __init__(self, message: str, status: int = 400) -> None:
        super().__init__(message)
        self.status = status


@dataclass(frozen=True)
class Rating:
    """One stored rating; ``rated_at`` is UTC ISO 8601, ``response_ms`` as the page measured."""

    subject: str
    image_id: str
    rating: int
    rated_at: str
    response_ms: int | None


class RatingStore:
    """The study database at ``path`` (created with its parent folder if missing)."""

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        if self.path.is_dir():
            raise ValueError(f"--db must be a file, {self.path} is a folder")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._set_up()
        except sqlite3.DatabaseError as exc:  # a file that is not SQLite: 'file is not a database'
            raise ValueError(f"--db {self.path} is not a SQLite database of the study ({exc})"
                             ) from None

    def _set_up(self) -> None:
        with self._connect() as conn:
            mode = conn.execute("PRAGMA journal_mode=WAL").fetchone()[0]
            if mode != "wal":
                raise ValueError(f"{self.path}: SQLite refused WAL mode (got {mode!r})")
            conn.executescript(SCHEMA)
            conn.execute("INSERT OR IGNORE INTO meta VALUES ('goalrl_version', ?)", (__version__,))

    @contextmanager
    def _connect(self) -> Iterator[sqlite3.Connection]:
        conn = sqlite3.connect(self.path, timeout=30.0, isolation_level=None)
        try:
            conn.execute("PRAGMA synchronous=FULL")
            yield conn
        finally:
            conn.close()

    def journal_mode(self) -> str:
        """The database's journal mode as SQLite reports it ('wal')."""
        with self._connect() as conn:
            return str(conn.execute("PRAGMA journal_mode").fetchone()[0])

    def bind_settings(self, settings: dict[str, str]) -> None:
        """Record the study's settings on first use; ValueError if the database holds others."""
        with self._connect() as conn:
            conn.execute("BEGIN IMMEDIATE")
            for key, value in settings.items():
                conn.execute("INSERT OR IGNORE INTO meta VALUES (?, ?)", (key, value))
            stored = dict(conn.execute("SELECT key, value FROM meta").fetchall())
            conn.execute("COMMIT")
        clash = [f"{k}={stored[k]}" for k, v in settings.items() if stored[k] != v]
        if clash:
            raise ValueError(f"{self.path} was started with {', '.join(clash)}: "
                             "keep those settings or use a new --db")

    def assignment(self, subject: str) -> list[str]:
        """The subject's image ids in presentation order (empty for an unknown subject)."""
        with self._connect() as conn:
            rows = conn.execute(
                "SELECT image_id FROM assignments WHERE subject = ? ORDER BY position", (subject,)
            ).fetchall()
        return [r[0] for r in rows]

    def assign(self, subject: str, image_ids: list[str]) -> list[str]:
        """Store the subject's sample unless one is stored already; return the stored one."""
        with self._connect() as conn:
            conn.execute("BEGIN IMMEDIATE")
            try:
                known = conn.execute(
                    "SELECT COUNT(*) FROM assignments WHERE subject = ?", (subject,)
                ).fetchone()[0]
                if not known:
                    conn.executemany(
                        "INSERT INTO assignments VALUES (?, ?, ?)",
                        [(subject, k, i) for k, i in enumerate(image_ids)],
                    )
                conn.execute("COMMIT")
            except BaseException:
                conn.execute("ROLLBACK")
                raise
        return self.assignment(subject)

    def assigned_ids(self) -> set[str]:
        """Every image id in any subject's sample."""
        with self._connect() as conn:
            return {r[0] for r in conn.execute("SELECT DISTINCT image_id FROM assignments")}

    def rated_ids(self, subject: str) -> set[str]:
        """Ids the subject has rated."""
        with self._connect() as conn:
            rows = conn.execute("SELECT image_id FROM ratings WHERE subject = ?", (subject,))
            return {r[0] for r in rows.fetchall()}

    def add(self, subject: str, image_id: str, rating: int, response_ms: int | None) -> Rating:
        """Insert one rating and commit; StudyInputError (409) if this pair is already rated."""
        stamp = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
        row = Rating(subject, image_id, rating, stamp, response_ms)
        try:
            with self._connect() as conn:
                conn.execute(
                    "INSERT INTO ratings VALUES (?, ?, ?, ?, ?)",
                    (subject, image_id, rating, stamp, response_ms),
                )
        except sqlite3.IntegrityError:
            raise StudyInputError(
                f"subject {subject!r} has already rated image {image_id!r}", status=409
            ) from None
        return row

    def ratings(self) -> list[Rating]:
        """Every stored rating, ordered by subject then time."""
        with self._connect() as conn:
            rows = conn.execute(
                "SELECT subject, image_id, rating, rated_at, response_ms FROM ratings "
                "ORDER BY subject, rated_at, rowid"
            ).fetchall()
        return [Rating(*r) for r in rows]
