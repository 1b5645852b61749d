"""Rating study end to end: `goalrl study serve` on 127.0.0.1, headless Chromium via Playwright.

Never skips: without Debian's Chromium (/usr/bin/chromium) every test here fails saying how to
install it (`make browser`, which `make test` runs).
"""

from __future__ import annotations

import http.client
import socket
import sqlite3
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from test_study import make_dataset

from goalrl.cli import main

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic"]

MISSING = (f"Chromium is missing ({CHROMIUM}): install it with `make browser` (as root: apt-get "
           "install chromium); `make test` does that first")


@pytest.fixture(autouse=True)
def _chromium() -> None:
    if not CHROMIUM.exists():
        pytest.fail(MISSING, pytrace=False)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def server(tmp_path: Path) -> Iterator[str]:
    """A real `goalrl study serve` process; yields its base URL."""
    make_dataset(tmp_path / "data")
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "goalrl.cli", "study", "serve", "--data", str(tmp_path / "data"),
         "--db", str(tmp_path / "study.sqlite"), "--port", str(port)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    try:
        wait_until_up(url, proc)
        yield url
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def wait_until_up(url: str, proc: subprocess.Popen[bytes], timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"server exited: {proc.stdout.read().decode() if proc.stdout else ''}")
        try:
            if httpx.get(f"{url}/api/choices", timeout=1.0).status_code == 200:
                return
        except httpx.TransportError:
            time.sleep(0.2)
    raise RuntimeError(f"server at {url} did not come up in {timeout_s} s")


def raw_get(url: str, path: str) -> int:
    """GET a path exactly as written (no client-side '..' normalization); the status."""
    host, port = url.removeprefix("http://").split(":")
    conn = http.client.HTTPConnection(host, int(port), timeout=5)
    conn.request("GET", path)
    status = conn.getresponse().status
    conn.close()
    return status


def test_raw_traversal_paths_get_404(server: str) -> None:
    for path in ("/images/../metadata.json", "/images/../images/metadata.jsonl",
                 "/images/..%2fmetadata.json", "/static/../study.py", "/images/../../study.sqlite"):
        assert raw_get(server, path) == 404, path


def test_rate_in_the_browser_with_keys_and_clicks(server: str, tmp_path: Path) -> None:
    from playwright.sync_api import expect, sync_playwright

    with sync_playwright() as p:
        context = p.chromium.launch_persistent_context(
            str(tmp_path / "profile"), executable_path=str(CHROMIUM), args=CHROMIUM_ARGS,
            headless=True)
        try:
            page = context.new_page()
            page.goto(server + "/")
            page.fill("#subject", "alice")
            page.click("#start-button")
            progress = page.locator("#progress-text")
            expect(progress).to_have_text("1 / 18")
            assert page.evaluate("document.getElementById('tower').naturalWidth") == 16
            page.keyboard.press("5")
            expect(progress).to_have_text("2 / 18")
            page.keyboard.press("1")
            expect(progress).to_have_text("3 / 18")
            page.click("#choices button[data-rating='3']")
            expect(progress).to_have_text("4 / 18")
            page.click("#choices button[data-rating='4']")
            expect(progress).to_have_text("5 / 18")

            other = context.new_page()  # a second subject at the same time
            other.goto(server + "/?subject=bob")
            expect(other.locator("#progress-text")).to_have_text("1 / 18")
            other.keyboard.press("2")
            expect(other.locator("#progress-text")).to_have_text("2 / 18")

            page.goto(server + "/?subject=alice")  # coming back resumes
            expect(progress).to_have_text("5 / 18")
            for k in range(14):
                page.keyboard.press(str(1 + k % 5))
                expect(progress).to_have_text(f"{min(6 + k, 18)} / 18")
            expect(page.locator("#done")).to_be_visible()
            expect(page.locator("#done-count")).to_have_text("18")
        finally:
            context.close()
    check_database_and_report(tmp_path)


def check_database_and_report(tmp: Path) -> None:
    with sqlite3.connect(tmp / "study.sqlite") as conn:
        rows = conn.execute("SELECT subject, rating, response_ms FROM ratings ORDER BY rowid")
        rows = rows.fetchall()
        assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    alice = [r for s, r, _ in rows if s == "alice"]
    assert alice[:4] == [5, 1, 3, 4] and len(alice) == 18
    assert [r for s, r, _ in rows if s == "bob"] == [2]
    assert all(ms is not None and ms >= 0 for _, _, ms in rows)
    out = tmp / "report"
    assert main(["study", "report", "--db", str(tmp / "study.sqlite"),
                 "--data", str(tmp / "data"), "--out", str(out)]) == 0
    md = (out / "human_vs_model.md").read_text()
    assert "2 subjects, 19 ratings" in md and "| 4B |" in md
