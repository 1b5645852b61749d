"""rerun recordings: the one place that knows goalrl's entity paths.

RL test episodes live on the ``step`` timeline (one row per env step, episodes one after another):

==========================  ==============  =================================================
entity                      archetype       content
==========================  ==============  =================================================
``rl/state``                Image           state grid (uint8 0/255, H x W)
``rl/goal``                 Image           desired goal grid
``rl/moving_block``         Boxes2D         bounding box of the moving block (or the agent)
``rl/q/<action>``           Scalars         Q value of each action
``rl/reward``               Scalars         reward of the step
``rl/episode_end``          TextLog         ``episode K: success|failure after N steps``
==========================  ==============  =================================================

``summarize_recording(path)`` reads a file back (episodes, steps, successes) without a viewer.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from tensordict import TensorDictBase

STEP_TIMELINES = ("step", "robot_step")  # sequence timelines counted as steps
STATE, GOAL, MOVING, REWARD, EPISODE_END = (
    "rl/state", "rl/goal", "rl/moving_block", "rl/reward", "rl/episode_end",
)
Q_PREFIX = "rl/q"
_END_RE = re.compile(r"episode (\d+): (success|failure) after (\d+) steps")


def moving_cells(observation: np.ndarray, achieved: np.ndarray) -> np.ndarray:
    """Cells of the moving block: in the state but not in the placed structure (else the state)."""
    moving = (observation > 0) & ~(achieved > 0)
    return moving if moving.any() else observation > 0


def cell_box(mask: np.ndarray) -> tuple[list[float], list[float]] | None:
    """(min [x, y], size [w, h]) of the cells of ``mask`` in pixel units, or None when empty."""
    rows, cols = np.nonzero(mask)
    if rows.size == 0:
        return None
    return [float(cols.min()), float(rows.min())], [
        float(cols.max() - cols.min() + 1), float(rows.max() - rows.min() + 1)
    ]


def record_rollout(
    path: str | Path,
    rollout: TensorDictBase,
    *,
    app_id: str = "goalrl-rl",
    title: str = "",
    action_names: Sequence[str] | None = None,
    max_envs: int = 4,
) -> dict[str, int]:
    """Write the episodes of a test rollout ``[N, T]`` (first ``max_envs`` envs) to an .rrd file.

    Needs ``observation``, ``achieved_goal``, ``desired_goal``, ``action_value`` and ``next/reward``,
    ``next/done``, ``next/is_success``. Returns ``{"episodes", "steps", "successes"}`` written.
    """
    import rerun as rr

    rec = rr.RecordingStream(app_id)
    rec.save(str(path))
    if title:
        rec.log("rl/title", rr.TextDocument(title), static=True)
    counts = {"episodes": 0, "steps": 0, "successes": 0}
    for env in range(min(max_envs, int(rollout.batch_size[0]))):
        _record_env(rec, rollout[env], counts, action_names)
    rec.flush()
    rec.disconnect()
    return counts


def _record_env(rec: Any, traj: TensorDictBase, counts: dict[str, int], names: Sequence[str] | None) -> None:
    """Log one env's trajectory ``[T]``; only whole episodes (ones that end inside it) are kept."""
    done = traj.get(("next", "done")).reshape(-1).numpy()
    if not done.any():
        return
    last = int(np.nonzero(done)[0][-1])
    start = 0
    for t in range(last + 1):
        _log_step(rec, counts["steps"], traj[t], names)
        counts["steps"] += 1
        if done[t]:
            _log_end(rec, counts, traj[t], t - start + 1)
            start = t + 1


def _log_step(rec: Any, step: int, td: TensorDictBase, names: Sequence[str] | None) -> None:
    import rerun as rr

    rec.set_time("step", sequence=step)
    obs, achieved = td.get("observation").numpy(), td.get("achieved_goal").numpy()
    rec.log(STATE, rr.Image((obs > 0).astype(np.uint8) * 255))
    rec.log(GOAL, rr.Image((td.get("desired_goal").numpy() > 0).astype(np.uint8) * 255))
    box = cell_box(moving_cells(obs, achieved))
    if box is not None:
        rec.log(MOVING, rr.Boxes2D(mins=[box[0]], sizes=[box[1]]))
    q = td.get("action_value").numpy()
    for a, value in enumerate(q):
        label = names[a] if names else str(a)
        rec.log(f"{Q_PREFIX}/{label}", rr.Scalars(float(value)))
    rec.log(REWARD, rr.Scalars(float(td.get(("next", "reward")).reshape(-1)[0])))


def _log_end(rec: Any, counts: dict[str, int], td: TensorDictBase, length: int) -> None:
    import rerun as rr

    success = bool(td.get(("next", "is_success")).reshape(-1)[0])
    word = "success" if success else "failure"
    rec.log(EPISODE_END, rr.TextLog(f"episode {counts['episodes']}: {word} after {length} steps"))
    counts["episodes"] += 1
    counts["successes"] += int(success)


def summarize_recording(path: str | Path) -> dict[str, Any]:
    """Read an .rrd back: ``{"episodes", "successes", "steps", "entities"}`` (no viewer needed)."""
    import rerun as rr

    if not Path(path).is_file():
        raise FileNotFoundError(f"no recording at {path}")
    steps: set[tuple[str, int]] = set()
    entities: set[str] = set()
    ends: list[tuple[int, str, int]] = []
    for chunk in rr.chunk.RrdReader(str(path)).stream():
        entities.add(chunk.entity_path)
        batch = chunk.to_record_batch()
        names = batch.schema.names
        for timeline in STEP_TIMELINES:  # RL test episodes, Baxter executions
            if timeline in names:
                steps.update((timeline, int(s)) for s in batch.column(names.index(timeline)).to_pylist())
        if chunk.entity_path.strip("/") == EPISODE_END:
            ends += _parse_ends(batch.column(names.index("TextLog:text")).to_pylist())
    return {
        "episodes": len(ends),
        "successes": sum(1 for _, word, _ in ends if word == "success"),
        "steps": len(steps),
        "entities": sorted(entities),
    }


def _parse_ends(rows: list[Any]) -> list[tuple[int, str, int]]:
    """(episode, success|failure, length) of each ``rl/episode_end`` text row."""
    out = []
    for value in rows:
        for text in value if isinstance(value, list) else [value]:
            match = _END_RE.fullmatch(str(text))
            if match:
                out.append((int(match[1]), match[2], int(match[3])))
    return out
