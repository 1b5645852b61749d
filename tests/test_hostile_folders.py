"""Only our own folders touched (issue 36): a run folder carries ``goalrl-run.json`` (written
first, naming the command); ``--overwrite`` removes only a marked folder's own files;
``--resume`` and ``--overwrite`` refuse an unmarked folder or another command's; every command
that writes a folder holds its lock, so a second writer is refused with one line; a refused or
failed run leaves no empty folder; ``quickstart`` refuses a folder that is not its own.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

import goalrl.agents.trainer as trainer
import goalrl.experiments.quickstart as quickstart
from goalrl.cli import main
from goalrl.core.folders import MARKER_NAME, folder_lock, write_marker

RL = ["rl", "train", "--env", "navigation", "--steps", "200", "--epochs", "2", "--n-envs", "4",
      "--test-steps", "20", "--device", "cpu", "--no-progress"]
VISION = ["vision", "train", "--data", "no-such-data", "--epochs", "1", "--no-progress"]
LEGACY = ("holds a run written before goalrl marked its run folders (no goalrl-run.json), so "
          "goalrl leaves it alone; delete it yourself or pass a new --out")
RESULTS = {"success_rate": 0.5, "best_epoch": 1, "overlap_ratio": None, "final_success_rate": 0.5,
           "wall_time_s": 1.0}


def _error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err.removeprefix("goalrl: error: ").rstrip("\n")


def _listing(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


@pytest.fixture
def seen(monkeypatch: pytest.MonkeyPatch) -> list[dict[str, Any]]:
    """rl train's trainer replaced: each call records the run folder as the trainer found it."""
    calls: list[dict[str, Any]] = []

    def fake_train(cfg: Any, out: Any, *, progress: bool = True, resume: bool = False,
                   keep_every: int = 0) -> dict[str, Any]:
        out = Path(out)
        calls.append({"listing": _listing(out), "resume": resume,
                      "marker": json.loads((out / MARKER_NAME).read_text())})
        (out / "results.json").write_text("{}")
        return RESULTS

    monkeypatch.setattr(trainer, "train", fake_train)
    return calls


def test_the_marker_is_written_first_and_names_the_command(tmp_path: Path, seen) -> None:
    out = tmp_path / "run"
    assert main([*RL, "--out", str(out)]) == 0
    assert seen[0]["listing"] == [MARKER_NAME]  # before the trainer wrote anything
    assert seen[0]["marker"]["command"] == "rl train"
    assert seen[0]["marker"]["schema"] == "goalrl.run-folder/1"
    assert not seen[0]["resume"]


def test_resume_of_a_marked_run_killed_before_its_first_epoch_trains_it(tmp_path: Path, seen) -> None:
    out = tmp_path / "run"
    out.mkdir()
    write_marker(out, "rl train")
    (out / "metrics").mkdir()  # all a run killed in its first epoch leaves
    assert main([*RL, "--out", str(out), "--resume"]) == 0
    assert seen[0]["resume"] and seen[0]["listing"] == [MARKER_NAME, "metrics"]


def test_overwrite_removes_only_the_files_rl_train_writes(tmp_path: Path, seen) -> None:
    out = tmp_path / "run"
    (out / "metrics" / "scalars").mkdir(parents=True)
    (out / "data").mkdir()
    write_marker(out, "rl train")
    for name in ("results.json", "policy_best.pt", "policy_final.pt", "resume.pt", "learning_curve.png",
                 "metrics/scalars/loss.csv", ".results.json.x1y2.tmp", "policy_best.pt.tmp",
                 "notes.txt", "data/keep.csv", "results.json.bak"):
        (out / name).write_text("x")
    assert main([*RL, "--out", str(out), "--overwrite"]) == 0
    assert seen[0]["listing"] == ["data", MARKER_NAME, "notes.txt", "results.json.bak"]
    assert (out / "data" / "keep.csv").read_text() == "x"


@pytest.mark.parametrize("flag", [[], ["--resume"], ["--overwrite"]])
def test_a_folder_not_marked_by_rl_train_is_never_touched(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], flag: list[str], seen,
) -> None:
    prefix = {"--resume": "--resume: ", "--overwrite": "--overwrite: "}.get(flag[0] if flag else "", "")
    mine, old, vision = tmp_path / "mine", tmp_path / "old", tmp_path / "vision"
    for folder, name in ((mine, "notes.txt"), (old, "results.json"), (vision, "model.pt")):
        folder.mkdir()
        (folder / name).write_text("x")
    write_marker(vision, "vision train")
    before = {f: _listing(f) for f in (mine, old, vision)}

    assert main([*RL, "--out", str(mine), *flag]) == 2
    assert _error(capsys) == (f"{prefix}--out {mine} is not empty and holds no run of `goalrl rl "
                              "train` (no goalrl-run.json); not touching it: pass a new --out")
    assert main([*RL, "--out", str(old), *flag]) == 2  # a run of rl train from before the marker
    assert _error(capsys) == f"{prefix}--out {old} {LEGACY}"
    assert main([*RL, "--out", str(vision), *flag]) == 2
    assert _error(capsys) == (f"{prefix}--out {vision} holds a run of `goalrl vision train`, not "
                              "of `goalrl rl train`; pass a new --out")
    assert {f: _listing(f) for f in (mine, old, vision)} == before and not seen


def test_a_broken_marker_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str], seen) -> None:
    (tmp_path / MARKER_NAME).write_text("not json")
    assert main([*RL, "--out", str(tmp_path), "--overwrite"]) == 2
    assert _error(capsys) == (f"{tmp_path / MARKER_NAME} is not a goalrl run-folder marker; goalrl "
                              f"does not touch {tmp_path}: delete it yourself or pass a new --out")
    assert _listing(tmp_path) == [MARKER_NAME] and not seen


def test_a_failed_run_leaves_no_empty_folder_and_no_lone_marker(
    tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    out, empty = tmp_path / "run", tmp_path / "empty"
    assert main([*VISION, "--out", str(out)]) == 2  # no dataset: refused after claiming --out
    assert _error(capsys) == ("no dataset at no-such-data: no-such-data/images/metadata.jsonl is "
                              "missing (this folder is not a goalrl dataset)")
    assert not out.exists()
    empty.mkdir()
    assert main([*VISION, "--out", str(empty)]) == 2
    capsys.readouterr()
    assert empty.is_dir() and _listing(empty) == []  # as it was


@pytest.mark.parametrize(("argv", "flag"), [
    (VISION, "--out"), (RL, "--out"), (["quickstart", "--scale", "smoke", "--no-progress"], "--out"),
])
def test_a_second_writer_of_a_folder_is_refused_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], flag: str, seen,
) -> None:
    out = tmp_path / "run"
    with folder_lock(out):  # what the first run holds while it writes (any process, this one too)
        assert main([*argv, "--out", str(out)]) == 2
    assert _error(capsys) == (f"--out {out} is being written by another goalrl command (it holds "
                              "the folder's lock); wait for it to finish or pass another --out")
    assert _listing(out) == [] and not seen


def test_vision_eval_waits_for_the_run_it_would_write_into(
    tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    with folder_lock(tmp_path):
        assert main(["vision", "eval", "--run", str(tmp_path), "--data", "x", "--no-progress"]) == 2
    assert _error(capsys) == (f"--run {tmp_path} is being written by another goalrl command (it "
                              "holds the folder's lock); wait for it to finish")


def test_quickstart_refuses_a_folder_that_is_not_its_own(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
) -> None:
    ran: list[list[str]] = []
    monkeypatch.setattr(quickstart, "run", lambda args: ran.append(_listing(Path(args.out))) or 0)
    base = ["quickstart", "--scale", "smoke", "--no-progress", "--out"]
    mine, old, own = tmp_path / "mine", tmp_path / "demo-output", tmp_path / "own"
    for folder, name in ((mine, "notes.txt"), (old, "report.md"), (own, "report.md")):
        folder.mkdir()
        (folder / name).write_text("x")
    assert main([*base, str(mine)]) == 2
    assert _error(capsys) == (f"--out {mine} is not empty and holds no run of `goalrl quickstart` "
                              "(no goalrl-run.json); not touching it: pass a new --out")
    assert main([*base, str(old)]) == 2  # a quickstart from before the marker
    assert _error(capsys) == f"--out {old} {LEGACY}"
    assert not ran
    write_marker(own, "quickstart")
    assert main([*base, str(own)]) == 0  # its own: it goes on (each stage resumes or redoes)
    assert main([*base, str(tmp_path / "new")]) == 0
    assert ran == [[MARKER_NAME, "report.md"], [MARKER_NAME]]


# ------------------------------------------------------------------ data view
@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from goalrl.towers.writer import GenerateConfig, generate

    root = tmp_path_factory.mktemp("view-src") / "src"
    generate(root, GenerateConfig(groups=("4B-2D-Uni",), per_group=4, image_size=32, seed=5),
             workers=1, progress=False)
    return root


@pytest.fixture(scope="module")
def whole(source: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    from goalrl.towers.views import View, render_view

    out = tmp_path_factory.mktemp("view-whole") / "view"
    render_view(source, out, View(elevation_deg=30.0), 32, progress=False)  # as the CLI passes it
    return out


VIEW = ["--elevation", "30", "--image-size", "32", "--no-progress"]


def _tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_data_view_resumes_after_a_crash(
    source: Path, whole: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import goalrl.towers.views as views

    real, drawn = views._draw_chunk, []

    def crash_after_two(dst: Path, scale: Any, rows: list[dict[str, Any]]) -> Any:
        if len(drawn) == 2:
            raise KeyboardInterrupt  # as a kill: the run stops between two scenes
        drawn.extend(row["id"] for row in rows)
        return real(dst, scale, rows)

    monkeypatch.setattr(views, "CHUNK", 1)
    monkeypatch.setattr(views, "_draw_chunk", crash_after_two)
    out = tmp_path / "view"
    assert main(["data", "view", str(source), "--out", str(out), *VIEW]) == 130
    assert (out / "metadata.json").is_file() and not (out / "images" / "metadata.jsonl").exists()
    (out / "images" / ".x.png.1a2b.tmp").write_bytes(b"half")  # a write the kill cut short
    capsys.readouterr()
    drawn.clear()
    assert main(["data", "view", str(source), "--out", str(out), *VIEW]) == 0  # no longer blocked
    assert capsys.readouterr().out == f"{out}: 4 scenes drawn from view e30-full at 32 px\n"
    assert len(drawn) == 2  # the two finished scenes were kept
    assert _tree(out) == _tree(whole)  # the same bytes as a run never interrupted


def test_data_view_finishes_a_folder_an_older_goalrl_left_half_written(
    source: Path, whole: Path, tmp_path: Path,
) -> None:
    out = tmp_path / "view"
    for folder in ("images", "masks"):  # images first, metadata last: what older views left
        (out / folder).mkdir(parents=True)
        name = next(p.name for p in (whole / folder).glob("*.png"))
        (out / folder / name).write_bytes(b"stale")
    assert main(["data", "view", str(source), "--out", str(out), *VIEW]) == 0
    assert _tree(out) == _tree(whole)


def test_a_refused_data_view_leaves_no_folder(
    source: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    out = tmp_path / "view"
    assert main(["data", "view", str(tmp_path / "nothing"), "--out", str(out), *VIEW]) == 2
    capsys.readouterr()
    assert not out.exists()
    with folder_lock(out):
        assert main(["data", "view", str(source), "--out", str(out), *VIEW]) == 2
    assert _error(capsys) == (f"{out} is being written by another `goalrl data view` (it holds the "
                              "folder's lock); wait for it to finish, then rerun to resume")
    assert _listing(out) == []
