"""goalrl.core: the one table writer, figures written atomically, thread setup, provenance."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from goalrl.core.figures import CurveStyle, Panel, plot_learning_curve, pyplot, save_png
from goalrl.core.provenance import provenance
from goalrl.core.tables import markdown_table, records_table
from goalrl.core.threads import THREADS_ENV, set_threads


def test_markdown_table_lines() -> None:
    text = markdown_table(["", "SR"], [["a", 0.5], ["b", None]])
    assert text == "|  | SR |\n|---|---|\n| a | 0.5 |\n| b | None |"


def test_records_table_formats_cells() -> None:
    assert records_table([{"k": 1, "v": 0.25, "n": None}]) == (
        "| k | v | n |\n|---|---|---|\n| 1 | 0.250 |  |"
    )
    assert records_table([]) == "_(no rows)_"


def test_save_png_writes_a_whole_png_and_nothing_else(tmp_path: Path) -> None:
    fig, ax = pyplot().subplots()
    ax.plot([0, 1], [1, 0])
    path = save_png(fig, tmp_path / "sub" / "f.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in path.parent.iterdir()) == ["f.png"]


def test_learning_curve_one_and_two_panels(tmp_path: Path) -> None:
    history = [{"steps": 10 * i, "epoch": i, "sr": i / 4, "loss": 1 / (i + 1),
                "test": (0.5 if i % 2 else None)} for i in range(5)]
    one = plot_learning_curve(history, tmp_path / "one.png", title="t",
                              panels=[Panel({"sr": "SR", "absent": "never"}, ylim=(0, 1))])
    two = plot_learning_curve(history, tmp_path / "two.png", title="t", x="epoch", xlabel="epoch",
                              panels=[Panel({"loss": "loss"}), Panel({"sr": "SR", "test": "test"})],
                              style=CurveStyle(width=3.0, savefig={"bbox_inches": "tight"}))
    for path in (one, two):
        assert path.read_bytes()[:4] == b"\x89PNG"


def test_set_threads_reads_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    before = torch.get_num_threads()
    try:
        monkeypatch.setenv(THREADS_ENV, "2")
        assert set_threads() == 2 == torch.get_num_threads()
        monkeypatch.delenv(THREADS_ENV)
        assert set_threads() == 1 == torch.get_num_threads()
        assert set_threads(3) == 3 == torch.get_num_threads()
        with pytest.raises(ValueError, match="threads must be >= 1"):
            set_threads(0)
    finally:
        torch.set_num_threads(before)


def test_provenance_names_the_code() -> None:
    p = provenance()
    assert {"goalrl_version", "python", "platform", "argv", "time_utc"} <= set(p)


def test_rollout_recording_reads_back_under_the_named_entities(tmp_path: Path) -> None:
    from tensordict import TensorDict

    from goalrl.core.recording import (
        EPISODE_END,
        GOAL,
        MOVING,
        Q_PREFIX,
        REWARD,
        STATE,
        child,
        entity_rows,
        record_rollout,
        summarize_recording,
    )

    t = 3
    obs = torch.zeros(1, t, 4, 4)
    obs[0, :, 0, 1] = 1.0  # the moving block
    done = torch.tensor([False, True, False]).reshape(1, t, 1)
    rollout = TensorDict({
        "observation": obs, "achieved_goal": torch.zeros(1, t, 4, 4),
        "desired_goal": torch.ones(1, t, 4, 4), "action_value": torch.rand(1, t, 2),
        "next": {"reward": torch.ones(1, t, 1), "done": done, "is_success": done.clone()},
    }, batch_size=[1, t])
    counts = record_rollout(tmp_path / "r.rrd", rollout, title="t", action_names=["L", "R"])
    assert counts == {"episodes": 1, "steps": 2, "successes": 1}
    summary = summarize_recording(tmp_path / "r.rrd")
    assert (summary["episodes"], summary["steps"], summary["successes"]) == (1, 2, 1)
    rows = entity_rows(tmp_path / "r.rrd")
    for entity in (STATE, GOAL, MOVING, REWARD, child(Q_PREFIX, "L"), child(Q_PREFIX, "R")):
        assert rows[entity] == 2, entity
    assert rows[EPISODE_END] == 1
    with pytest.raises(FileNotFoundError, match="no recording at"):
        entity_rows(tmp_path / "none.rrd")
