"""rerun recordings: the one place that knows goalrl's entity paths, timelines and app ids.

Every module that logs to rerun uses the constants below (no entity path is spelled elsewhere).

RL test episodes (``record_rollout``, app ``goalrl-rl``) live on the ``step`` timeline, one row per
env step, episodes one after another:

==========================  ==============  =================================================
entity                      archetype       content
==========================  ==============  =================================================
``rl/title``                TextDocument    what was recorded (static)
``rl/state``                Image           state grid (uint8 0/255, H x W)
``rl/goal``                 Image           desired goal grid
``rl/moving_block``         Boxes2D         bounding box of the moving block (or the agent)
``rl/q/<action>``           Scalars         Q value of each action
``rl/reward``               Scalars         reward of the step
``rl/episode_end``          TextLog         ``episode K: success|failure after N steps``
==========================  ==============  =================================================

Baxter executions (``goalrl.robot.recording``, app ``goalrl-robot``) live on the ``robot_step``
timeline, one row per executed step, runs one after another; ``sim_time`` carries simulated seconds:

==========================  ==============  =================================================
``robot/title``             TextDocument    what was recorded (static)
``robot/camera``            Image           RGB frame of the fixed camera (steps that have one)
``robot/joints/<name>``     Scalars         angle of each right-arm joint (rad)
``robot/gripper``           Points3D        the ``right_gripper`` frame's position (m, world)
``robot/blocks``            Boxes3D         every block: centre, half sizes, orientation
``robot/event``             TextLog         ``run K block B: spawn|move|release|checked``
==========================  ==============  =================================================

Stability predictions (``goalrl.vision.cam.record_predictions``, app ``goalrl-vision-eval``) live on
the ``step`` timeline, one row per test image:

==========================  ==============  =================================================
``vision/image``            Image           the test image (RGB, or the mask repeated)
``vision/cam``              Image           unstable-class CAM overlaid on the image
``vision/p_stable``         Scalars         the model's P(stable)
``vision/label``            TextLog         ``<id> <group>: stable|unstable, P(stable)=p``
==========================  ==============  =================================================

``summarize_recording(path)`` reads a file back (what it holds, by app id: episodes, steps,
successes; images) and ``entity_rows(path)`` counts rows per entity, both without a viewer. A file
that is not an .rrd, or one cut short (no footer: its writer stopped), is a ValueError naming it.
``check_record_path(path)`` refuses, before any work, a path that could not be written.
"""

from __future__ import annotations

import os
import re
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # annotations only: config validation imports this module without torch
    from tensordict import TensorDictBase

# timelines
STEP = "step"  # RL env steps; vision test images
ROBOT_STEP = "robot_step"  # executed Baxter steps
SIM_TIME = "sim_time"  # simulated seconds of a Baxter run
STEP_TIMELINES = (STEP, ROBOT_STEP)  # sequence timelines counted as steps

# application ids
RL_APP, ROBOT_APP, VISION_APP = "goalrl-rl", "goalrl-robot", "goalrl-vision-eval"
APP_CONTENT = {RL_APP: "RL test episodes", ROBOT_APP: "Baxter executions",
               VISION_APP: "stability predictions"}  # what each app's recordings hold

# RL test episodes
RL_TITLE = "rl/title"
STATE, GOAL, MOVING, REWARD, EPISODE_END = (
    "rl/state", "rl/goal", "rl/moving_block", "rl/reward", "rl/episode_end",
)
Q_PREFIX = "rl/q"  # + "/<action name>"

# Baxter
ROBOT_TITLE = "robot/title"
ROBOT_CAMERA, ROBOT_JOINTS, ROBOT_GRIPPER, ROBOT_BLOCKS, ROBOT_EVENT = (
    "robot/camera", "robot/joints", "robot/gripper", "robot/blocks", "robot/event",
)  # ROBOT_JOINTS + "/<joint name>"

# stability predictions
VISION_IMAGE, VISION_CAM, VISION_P_STABLE, VISION_LABEL = (
    "vision/image", "vision/cam", "vision/p_stable", "vision/label",
)

_END_RE = re.compile(r"episode (\d+): (success|failure) after (\d+) steps")


def child(parent: str, name: str) -> str:
    """The entity ``parent/name`` (one Q value per action, one scalar per joint)."""
    return f"{parent}/{name}"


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
    app_id: str = RL_APP,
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
        rec.log(RL_TITLE, rr.TextDocument(title), static=True)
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

    rec.set_time(STEP, sequence=step)
    obs, achieved = td.get("observation").numpy(), td.get("achieved_goal").numpy()
    rec.log(STATE, rr.Image((obs > 0).astype(np.uint8) * 255))
    rec.log(GOAL, rr.Image((td.get("desired_goal").numpy() > 0).astype(np.uint8) * 255))
    box = cell_box(moving_cells(obs, achieved))
    if box is not None:
        rec.log(MOVING, rr.Boxes2D(mins=[box[0]], sizes=[box[1]]))
    q = td.get("action_value").numpy()
    for a, value in enumerate(q):
        label = names[a] if names else str(a)
        rec.log(child(Q_PREFIX, label), rr.Scalars(float(value)))
    rec.log(REWARD, rr.Scalars(float(td.get(("next", "reward")).reshape(-1)[0])))


def _log_end(rec: Any, counts: dict[str, int], td: TensorDictBase, length: int) -> None:
    import rerun as rr

    success = bool(td.get(("next", "is_success")).reshape(-1)[0])
    word = "success" if success else "failure"
    rec.log(EPISODE_END, rr.TextLog(f"episode {counts['episodes']}: {word} after {length} steps"))
    counts["episodes"] += 1
    counts["successes"] += int(success)


def check_record_path(path: str | Path, flag: str = "--record") -> None:
    """ValueError naming ``flag`` when ``path`` could not be written: a folder, a missing or
    read-only parent folder, or a name without ``.rrd``."""
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if path.suffix != ".rrd":
        raise ValueError(f"{flag} {path}: a recording file ends in .rrd")
    if path.is_dir():
        raise ValueError(f"{flag} {path} is a folder; give a FILE.rrd")
    if not parent.is_dir():
        raise ValueError(f"{flag} {path}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise ValueError(f"{flag} {path}: folder {parent} is not writable")


def summarize_recording(path: str | Path) -> dict[str, Any]:
    """Read an .rrd back (no viewer needed): ``{"app", "holds", "episodes", "successes", "steps",
    "images", "entities"}``; ``holds`` names the content (``APP_CONTENT``), ``images`` counts the
    vision test images."""
    steps: set[tuple[str, int]] = set()
    entities: set[str] = set()
    ends: list[tuple[int, str, int]] = []
    images = 0
    reader = _reader(path)
    app = next((s.application_id for s in reader.recordings()), "")
    for chunk in reader.stream():
        entities.add(chunk.entity_path)
        batch = chunk.to_record_batch()
        names = batch.schema.names
        for timeline in STEP_TIMELINES:  # RL test episodes, Baxter executions
            if timeline in names:
                steps.update((timeline, int(s)) for s in batch.column(names.index(timeline)).to_pylist())
        if chunk.entity_path.strip("/") == EPISODE_END:
            ends += _parse_ends(batch.column(names.index("TextLog:text")).to_pylist())
        if chunk.entity_path.strip("/") == VISION_IMAGE:
            images += batch.num_rows
    return {
        "app": app,
        "holds": APP_CONTENT.get(app, f"an unknown app {app!r}"),
        "episodes": len(ends),
        "successes": sum(1 for _, word, _ in ends if word == "success"),
        "steps": len(steps),
        "images": images,
        "entities": sorted(entities),
    }


def describe_recording(path: str | Path, summary: dict[str, Any]) -> str:
    """One line naming what a recording holds, e.g. ``r.rrd: RL test episodes (goalrl-rl): ...``."""
    head = f"{path}: {summary['holds']} ({summary['app']})"
    if summary["app"] == VISION_APP:
        return f"{head}: {summary['images']} test images, each with its CAM and P(stable)"
    if summary["app"] == ROBOT_APP:
        return f"{head}: {summary['steps']} executed steps"
    return (f"{head}: {summary['episodes']} episodes, {summary['steps']} steps, "
            f"{summary['successes']} successes")


def entity_rows(path: str | Path) -> dict[str, int]:
    """Rows per entity path (no leading ``/``) of an .rrd file (no viewer needed)."""
    counts: dict[str, int] = {}
    for chunk in _chunks(path):
        entity = chunk.entity_path.strip("/")
        counts[entity] = counts.get(entity, 0) + chunk.to_record_batch().num_rows
    return counts


def _chunks(path: str | Path) -> Iterator[Any]:
    """The chunks of an .rrd file (errors as ``_reader``)."""
    yield from _reader(path).stream()


def _reader(path: str | Path) -> Any:
    """An ``RrdReader`` of a whole .rrd file: FileNotFoundError when there is none, ValueError
    naming the file when it is no .rrd or was cut short (no footer, the writer stopped)."""
    import rerun as rr

    if not Path(path).is_file():
        raise FileNotFoundError(f"no recording at {path}")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # rerun warns, then reads on, where a footer is missing
        try:
            reader = rr.chunk.RrdReader(str(path))
        except Warning:
            raise ValueError(f"{path}: the recording is truncated (no footer: its writer stopped "
                             "before closing it)") from None
        except (RuntimeError, ValueError, OSError) as exc:
            raise ValueError(f"{path}: not a rerun recording (.rrd): {_first_line(exc)}") from None
    if not reader.recordings():
        raise ValueError(f"{path}: the .rrd holds no recording")
    return reader


def _first_line(exc: BaseException) -> str:
    return str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__


def _parse_ends(rows: list[Any]) -> list[tuple[int, str, int]]:
    """(episode, success|failure, length) of each ``rl/episode_end`` text row."""
    out = []
    for value in rows:
        for text in value if isinstance(value, list) else [value]:
            match = _END_RE.fullmatch(str(text))
            if match:
                out.append((int(match[1]), match[2], int(match[3])))
    return out
