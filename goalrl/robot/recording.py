"""rerun recordings of Baxter: joints, gripper, block poses and camera frames per executed step.

The entity paths, timelines and app id are goalrl.core.recording's (``ROBOT_*``, documented there).
Steps of one or more runs (``StepLog`` lists from goalrl.robot.primitives) go on the ``robot_step``
timeline, one row per step, runs one after another; ``sim_time`` carries the simulated seconds.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from goalrl.core.recording import (
    ROBOT_APP,
    ROBOT_BLOCKS,
    ROBOT_CAMERA,
    ROBOT_EVENT,
    ROBOT_GRIPPER,
    ROBOT_JOINTS,
    ROBOT_STEP,
    ROBOT_TITLE,
    SIM_TIME,
    child,
    entity_rows,
)
from goalrl.robot.primitives import StepLog
from goalrl.robot.sim import RIGHT_ARM


def record_robot(path: str | Path, runs: Sequence[Sequence[StepLog]],
                 half_sizes: Sequence[np.ndarray], *, app_id: str = ROBOT_APP,
                 title: str = "") -> dict[str, int]:
    """Write ``runs`` (each a list of StepLog) to an .rrd file; return ``{"runs", "steps", "frames"}``.

    half_sizes: per run, the blocks' half sizes (N, 3) m in the order the run added them.
    """
    import rerun as rr

    rec = rr.RecordingStream(app_id)
    rec.save(str(path))
    if title:
        rec.log(ROBOT_TITLE, rr.TextDocument(title), static=True)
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

    rec.set_time(ROBOT_STEP, sequence=step)
    rec.set_time(SIM_TIME, duration=log.time)
    if log.frame is not None:
        rec.log(ROBOT_CAMERA, rr.Image(log.frame))
    for name in RIGHT_ARM:
        rec.log(child(ROBOT_JOINTS, name), rr.Scalars(log.joints[name]))
    rec.log(ROBOT_GRIPPER, rr.Points3D([log.ee], radii=0.005))
    n = len(log.centers)
    if n:
        rec.log(ROBOT_BLOCKS, rr.Boxes3D(centers=log.centers, half_sizes=halves[:n],
                                         quaternions=log.quaternions))
    rec.log(ROBOT_EVENT, rr.TextLog(f"run {run} block {log.block}: {log.event}"))


def read_robot_recording(path: str | Path) -> dict[str, int]:
    """Rows per entity path of a robot recording (``goalrl.core.recording.entity_rows``)."""
    return entity_rows(path)
