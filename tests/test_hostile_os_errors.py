"""OS errors, worker failures and Ctrl-C (issue 36): one line, ``goalrl: error: ...`` naming the
path, exit 2; Ctrl-C is ``goalrl: interrupted``, exit 130. Handled once, in ``goalrl.cli.main``.

The machine runs the tests as root, so a full disk, a read-only mount and a denied permission are
simulated where the file system would raise them (``tempfile.mkstemp``); a file where a folder
should be (ENOTDIR) and a folder where a file should be (EISDIR) are real.
"""

from __future__ import annotations

import errno
import json
import os
import tempfile
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import pytest
from test_study import make_study

from goalrl.cli import error_line, main
from goalrl.core.io import atomic_write_text


def _error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err.removeprefix("goalrl: error: ").rstrip("\n")


@pytest.fixture
def study(tmp_path: Path) -> list[str]:
    """``study report`` of a small rated study (model predictions from a file): it writes OUT."""
    s = make_study(tmp_path)
    item = s.next("alice")
    s.rate({"subject": "alice", "image_id": item["image_id"], "rating": 5})
    (tmp_path / "p.json").write_text(json.dumps(dict.fromkeys(s.catalog.images, 0.9)))
    return ["study", "report", "--db", str(tmp_path / "study.sqlite"), "--data",
            str(tmp_path / "data"), "--predictions", str(tmp_path / "p.json")]


def test_a_full_disk_is_one_line_naming_the_file(tmp_path: Path, study: list[str], capsys,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    real = tempfile.mkstemp

    def full(*args, **kwargs):  # a real temporary, but writes go to /dev/full (ENOSPC)
        fd, name = real(*args, **kwargs)
        os.close(fd)
        return os.open("/dev/full", os.O_WRONLY), name

    monkeypatch.setattr(tempfile, "mkstemp", full)
    out = tmp_path / "report"
    assert main([*study, "--out", str(out)]) == 2
    assert _error(capsys) == f"{out / 'human_vs_model.json'}: no space left on device"
    assert not out.exists()  # the temporary is gone, and the folder the report made for it


@pytest.mark.parametrize(("code", "why"), [
    (errno.EROFS, "read-only file system"), (errno.EACCES, "permission denied"),
])
def test_a_read_only_or_forbidden_folder_is_one_line(tmp_path: Path, study: list[str], capsys,
                                                     monkeypatch: pytest.MonkeyPatch, code: int,
                                                     why: str) -> None:
    def refused(*, dir: str, prefix: str, suffix: str) -> tuple[int, str]:  # noqa: A002
        raise OSError(code, os.strerror(code), os.path.join(dir, f"{prefix}abc123{suffix}"))

    monkeypatch.setattr(tempfile, "mkstemp", refused)
    out = tmp_path / "report"
    assert main([*study, "--out", str(out)]) == 2
    assert _error(capsys) == f"{out / 'human_vs_model.json'}: {why}"


def test_out_under_a_file_is_one_line(tmp_path: Path, study: list[str], capsys) -> None:
    (tmp_path / "afile").write_text("x")
    out = tmp_path / "afile" / "report"
    assert main([*study, "--out", str(out)]) == 2
    assert _error(capsys) == f"{out}: not a directory"
    assert (tmp_path / "afile").read_text() == "x"


def test_a_folder_where_a_file_goes_is_one_line(tmp_path: Path, study: list[str], capsys) -> None:
    out = tmp_path / "report"
    (out / "human_vs_model.json").mkdir(parents=True)
    assert main([*study, "--out", str(out)]) == 2
    assert _error(capsys) == f"{out / 'human_vs_model.json'}: is a directory"
    assert [p.name for p in out.iterdir()] == ["human_vs_model.json"]  # no temporary left


def test_atomic_write_names_the_target_not_its_temporary(tmp_path: Path) -> None:
    (tmp_path / "x.json").mkdir()
    with pytest.raises(IsADirectoryError) as exc:
        atomic_write_text(tmp_path / "x.json", "{}")
    assert (exc.value.filename, exc.value.filename2) == (str(tmp_path / "x.json"), None)


def test_a_worker_that_fails_its_job_is_one_line(tmp_path: Path, capsys) -> None:
    out = tmp_path / "ds"
    assert main(["data", "generate", "--out", str(out), "--groups", "4B-2D-Uni", "--per-group",
                 "4", "--image-size", "32", "--max-attempts", "1", "--workers", "1",
                 "--no-progress"]) == 2
    assert _error(capsys) == "no unstable tower for 4B-2D-Uni-00001 in 1 attempts"


def test_a_worker_pool_that_broke_is_one_line(tmp_path: Path, capsys,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    import goalrl.towers.writer as writer

    def broken(*args, **kwargs):
        raise BrokenProcessPool("A process in the process pool was terminated abruptly")

    monkeypatch.setattr(writer, "run_jobs", broken)
    assert main(["data", "generate", "--out", str(tmp_path / "ds"), "--groups", "4B-2D-Uni",
                 "--per-group", "2", "--image-size", "32", "--no-progress"]) == 2
    assert _error(capsys) == ("a worker process ended abruptly (killed, or out of memory?); "
                              "nothing it had not finished was written")


def test_ctrl_c_is_one_line_and_exit_130(tmp_path: Path, capsys,
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    import goalrl.towers.writer as writer

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(writer, "run_jobs", interrupted)
    assert main(["data", "generate", "--out", str(tmp_path / "ds"), "--groups", "4B-2D-Uni",
                 "--per-group", "2", "--image-size", "32", "--no-progress"]) == 130
    assert capsys.readouterr().err == "goalrl: interrupted\n"


def test_rl_eval_refuses_a_json_path_it_cannot_write_before_rolling(tmp_path: Path, capsys) -> None:
    assert main(["rl", "eval", str(tmp_path / "run"), "--json", str(tmp_path)]) == 2
    assert _error(capsys) == f"--json {tmp_path} is a folder; give a FILE.json"
    assert main(["rl", "eval", str(tmp_path / "run"), "--json", str(tmp_path / "no" / "x.json")]) == 2
    assert _error(capsys) == f"--json {tmp_path / 'no' / 'x.json'}: folder {tmp_path / 'no'} does not exist"


def test_a_bug_still_shows_its_traceback() -> None:
    assert error_line(RuntimeError("a bug")) is None
    assert error_line(KeyError("k")) is None
    assert error_line(OSError(errno.ENOSPC, "No space left on device")) == "no space left on device"
    assert error_line(MemoryError()) == "out of memory"
