"""rerun recordings of Baxter: joints, gripper, block poses and camera frames per executed step.

Written beside goalrl/core/recording.py (whose owner may fold it in: entity paths belong there). Steps
of one or more runs (``StepLog`` lists from goalrl.robot.primitives) go on the ``robot_step``
timeline, one row per step, runs one after another; ``sim_time`` carries the simulated seconds.

==========================  ==============  =================================================
entity                      archetype       content
==========================  ==============  =================================================
``robot/camera``            Image           RGB frame of the fixed camera (steps that have one)
``robot/joints/<name>``     Scalars         angle of each right-arm joint (rad)
``robot/gripper``           Points3D        the ``right_gripper`` frame's position (m, world)
``robot/blocks``            Boxes3D         every block: centre, half sizes, orientation
``robot/event``             TextLog         ``run K block B: spawn|move|release|checked``
==========================  ==============  =================================================
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from goalrl.robot.primitives import StepLog
from goalrl.robot.sim import RIGHT_ARM

CAMERA, JOINTS, GRIPPER, BLOCKS, EVENT = (
    "robot/camera", "robot/joints", "robot/gripper", "robot/blocks", "robot/event",
)


def record_robot(path: str | Path, runs: Sequence[Sequence[StepLog]],
                 half_sizes: Sequence[np.ndarray], *, app_id: str = "goalrl-robot",
                 title: str = "") -> dict[str, int]:
    """Write ``runs`` (each a list of StepLog) to an .rrd file; return ``{"runs", "steps", "frames"}``.

    half_sizes: per run, the blocks' half sizes (N, 3) m in the order the run added them.
    """
    import rerun as rr

    rec = rr.RecordingStream(app_id)
    rec.save(str(path))
    if title:
        rec.log("robot/title", rr.TextDocument(title), static=True)
    counts = {"runs": 0, "steps": 0, "frames": 0}
    for k, (logs, halves) in enumerate(zip(runs, half_sizes, strict=True)):
        for log in logs:
            _log_step(rec, counts["steps"], k, log, np.asarray(halves))
            counts["steps"] += 1
            counts["frames"] += log.frame is not None
        counts["runs"] += 1
    rec.flush()
    rec.disconnect()
    return counts


def _log_step(rec: Any, step: int, run: int, log: StepLog, halves: np.ndarray) -> None:
    import rerun as rr

    rec.set_time("robot_step", sequence=step)
    rec.set_time("sim_time", duration=log.time)
    if log.frame is not None:
        rec.log(CAMERA, rr.Image(log.frame))
    for name in RIGHT_ARM:
        rec.log(f"{JOINTS}/{name}", rr.Scalars(log.joints[name]))
    rec.log(GRIPPER, rr.Points3D([log.ee], radii=0.005))
    n = len(log.centers)
    if n:
        rec.log(BLOCKS, rr.Boxes3D(centers=log.centers, half_sizes=halves[:n],
                                   quaternions=log.quaternions))
    rec.log(EVENT, rr.TextLog(f"run {run} block {log.block}: {log.event}"))


def read_robot_recording(path: str | Path) -> dict[str, int]:
    """Rows per entity path read back from an .rrd file (no viewer needed)."""
    import rerun as rr

    if not Path(path).is_file():
        raise FileNotFoundError(f"no recording at {path}")
    counts: dict[str, int] = {}
    for chunk in rr.chunk.RrdReader(str(path)).stream():
        entity = chunk.entity_path.strip("/")
        counts[entity] = counts.get(entity, 0) + chunk.to_record_batch().num_rows
    return counts
