"""Inverse kinematics of Baxter's right arm in pybullet: position + fixed orientation, to ~0.1 mm.

pybullet's null-space IK (joint limits, rest poses) keeps the arm in a sensible posture but stops
millimetres short of the target (measured: 3-35 mm); its plain damped-least-squares IK is accurate
(0.01 mm) but ignores joint limits. ``ArmIK.solve`` therefore runs a few null-space passes, then
plain passes, clipping to the limits after each, applying every pass with ``resetJointState`` so
that the next pass linearises at the new configuration. The arm's state is restored afterwards:
solving never moves the simulated robot.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from goalrl.backends.engine import pybullet as p

Numbers = Sequence[float] | np.ndarray

# rad: a relaxed right-arm posture with the gripper in front of the robot (the null-space target)
REST_POSE = {
    "right_s0": 0.08, "right_s1": -1.0, "right_e0": 1.19, "right_e1": 1.94,
    "right_w0": -0.67, "right_w1": 1.03, "right_w2": 0.5,
    "left_s0": -0.08, "left_s1": -1.0, "left_e0": -1.19, "left_e1": 1.94,
    "left_w0": 0.67, "left_w1": 1.03, "left_w2": -0.5,
}
NULL_SPACE_PASSES = 2  # IK passes with limits and rest poses (posture)
PLAIN_PASSES = 5  # IK passes without them (accuracy), clipped to the limits
INNER_ITERATIONS = 100  # pybullet's own iterations per pass
RESIDUAL = 1e-5  # m: pybullet's stopping residual per pass
CONVERGED = 2e-5  # m: stop the plain passes once the end effector is this close
ARM_PREFIX = "right_"


class ArmIK:
    """IK for the end-effector link ``ee`` of ``robot`` at world ``orientation`` (xyzw)."""

    def __init__(self, client: int, robot: int, ee: int,
                 orientation: Sequence[float]) -> None:
        self.client, self.robot, self.ee = client, robot, ee
        self.orientation = tuple(orientation)
        infos = [p.getJointInfo(robot, i, physicsClientId=client)
                 for i in range(p.getNumJoints(robot, physicsClientId=client))]
        movable = [j for j in infos if j[2] != p.JOINT_FIXED]
        self.ids = [j[0] for j in movable]
        self.names = [j[1].decode() for j in movable]
        self.lower = np.array([j[8] for j in movable])
        self.upper = np.array([j[9] for j in movable])
        self.rest = [REST_POSE.get(n, 0.0) for n in self.names]
        self.arm = [k for k, n in enumerate(self.names) if n.startswith(ARM_PREFIX)]

    def solve(self, xyz: Numbers) -> dict[str, float]:
        """Right-arm joint angles (rad, by name) putting the end effector at ``xyz`` (m, world)."""
        saved = self._save()
        try:
            for k in range(NULL_SPACE_PASSES + PLAIN_PASSES):
                q = self._pass(xyz, with_limits=k < NULL_SPACE_PASSES)
                self.set_positions(np.clip(q, self.lower, self.upper))
                if k >= NULL_SPACE_PASSES and self._miss(xyz) < CONVERGED:
                    break
            solved = self.positions()
        finally:
            self._restore(saved)
        return {self.names[k]: float(solved[k]) for k in self.arm}

    def error(self, xyz: Numbers) -> float:
        """Distance (m) between the solved end-effector position and ``xyz`` (kinematics only)."""
        saved = self._save()
        try:
            q = dict(zip(self.names, self.positions(), strict=True)) | self.solve(xyz)
            self.set_positions([q[n] for n in self.names])
            return self._miss(xyz)
        finally:
            self._restore(saved)

    def ee_position(self) -> np.ndarray:
        """World position (m) of the end-effector link frame, shape (3,)."""
        state = p.getLinkState(self.robot, self.ee, computeForwardKinematics=True,
                               physicsClientId=self.client)
        return np.array(state[4], dtype=np.float64)

    def positions(self) -> list[float]:
        """Current value of every movable joint, in ``self.names`` order."""
        return [s[0] for s in p.getJointStates(self.robot, self.ids, physicsClientId=self.client)]

    def set_positions(self, q: Numbers) -> None:
        """Teleport every movable joint to ``q`` (zero velocity); for IK and the initial pose."""
        for i, v in zip(self.ids, q, strict=True):
            p.resetJointState(self.robot, i, float(v), physicsClientId=self.client)

    def _pass(self, xyz: Numbers, with_limits: bool) -> list[float]:
        kwargs: dict[str, object] = {}
        if with_limits:
            kwargs = {"lowerLimits": list(self.lower), "upperLimits": list(self.upper),
                      "jointRanges": list(self.upper - self.lower), "restPoses": self.rest}
        return list(p.calculateInverseKinematics(
            self.robot, self.ee, list(xyz), self.orientation, maxNumIterations=INNER_ITERATIONS,
            residualThreshold=RESIDUAL, physicsClientId=self.client, **kwargs,
        ))

    def _miss(self, xyz: Numbers) -> float:
        return float(np.linalg.norm(self.ee_position() - np.asarray(xyz)))

    def _save(self) -> list[tuple[float, float]]:
        states = p.getJointStates(self.robot, self.ids, physicsClientId=self.client)
        return [(s[0], s[1]) for s in states]

    def _restore(self, saved: list[tuple[float, float]]) -> None:
        for i, (q, v) in zip(self.ids, saved, strict=True):
            p.resetJointState(self.robot, i, q, v, physicsClientId=self.client)
