"""MuJoCo backend: 3D rigid-body stability, one freshly compiled model per scene.

Written only against the public Backend protocol and the shared label logic of
``goalrl.backends._monitor`` (tau, early exit, argument checks): the proof that a fourth engine
plugs in without touching the others. The scene becomes an MJCF document (``scene_xml``): a ground
plane at z = 0 and one free box per block (mass from the block's volume at ``goalrl.scene.DENSITY``,
as in the other engines; inertia from the box). A new ``MjModel`` / ``MjData`` per scene: nothing
can leak from one scene to the next.

Solver settings (docs/stability.md gives the evidence): the time step is 1/hz (1 ms at the paper's
1000 Hz); pyramidal friction cones with ``IMPRATIO`` = 10, so the soft friction constraint is ten
times stiffer than the normal one (MuJoCo's contacts are soft: at the default impratio 1 a carried
load 0.1 % inside its support edge crept 22 mm in 2 s; at 10 it stays within 0.5 mm); Newton
solver; MuJoCo's default semi-implicit Euler integrator (free boxes have no damping or actuators:
``implicitfast`` gave the same labels and 10-20 % fewer towers/s); MuJoCo's default contact
softness (``solref`` 0.02 s, ``solimp`` 0.9 / 0.95): the top of a six-block column sinks 0.1 mm
(at 1 m and at 5 cm block heights alike), far below tau.
Measured and rejected: elliptic cones (at impratio 10 or 100 a stepped load 0.2 % inside its edge
and a six-block harmonic stack 2 % inside walked off: unstable), and a noslip pass (10 iterations:
with elliptic cones it made a load 0.5 % inside its edge fall; with pyramidal ones it changed no
label and cost 1.2-1.6x the time).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from goalrl.backends._monitor import (
    Monitor,
    check_every,
    default_tau,
    empty_result,
    validate_run_args,
)
from goalrl.backends.base import DEFAULT_HZ, DEFAULT_SECONDS, StabilityResult, register_backend
from goalrl.scene import Block, Scene

GRAVITY = 9.81  # m/s^2
FRICTION = 0.6  # Coulomb coefficient (block-block and block-ground), as in the other engines
CONDIM = 3  # contact dimensionality: normal force + 2D sliding friction (no torsion, no rolling)
CONE = "pyramidal"  # friction cone: MuJoCo's default; elliptic walks knife-edge loads off
IMPRATIO = 10.0  # friction-to-normal impedance ratio: stiff static friction, no slow creep
INTEGRATOR = "Euler"  # MuJoCo's default
SOLVER = "Newton"
SOLVER_ITERATIONS = 100  # MuJoCo's default; Newton converges in a few on these scenes
NOSLIP_ITERATIONS = 0  # 0: no post-solve slip removal
GROUND_HALF_EXTENT = 50.0  # m: half side of the ground plane (a plane collides everywhere anyway)


def _num(v: float) -> str:
    """A float as MJCF text that parses back to the same double."""
    return repr(float(v))


def _vec(values: tuple[float, ...] | list[float]) -> str:
    return " ".join(_num(v) for v in values)


def _body(index: int, block: Block) -> str:
    half = tuple(s / 2 for s in block.size)
    quat = (math.cos(block.yaw / 2), 0.0, 0.0, math.sin(block.yaw / 2))  # w x y z
    return (
        f'    <body name="block{index}" pos="{_vec(block.center)}" quat="{_vec(quat)}">\n'
        f"      <freejoint/>\n"
        f'      <geom type="box" size="{_vec(half)}" mass="{_num(block.mass)}"/>\n'
        f"    </body>\n"
    )


def scene_xml(scene: Scene, hz: int = DEFAULT_HZ) -> str:
    """The MJCF document of ``scene``: options, a ground plane and one free box per block."""
    g = _num(GROUND_HALF_EXTENT)
    bodies = "".join(_body(i, b) for i, b in enumerate(scene.blocks))
    return (
        '<mujoco model="goalrl-scene">\n'
        '  <compiler angle="radian"/>\n'
        f'  <option timestep="{_num(1.0 / hz)}" gravity="0 0 {_num(-GRAVITY)}" '
        f'integrator="{INTEGRATOR}" solver="{SOLVER}" iterations="{SOLVER_ITERATIONS}" '
        f'cone="{CONE}" impratio="{_num(IMPRATIO)}" noslip_iterations="{NOSLIP_ITERATIONS}"/>\n'
        "  <default>\n"
        f'    <geom condim="{CONDIM}" friction="{_num(FRICTION)} 0 0"/>\n'
        "  </default>\n"
        "  <worldbody>\n"
        f'    <geom name="ground" type="plane" size="{g} {g} 1"/>\n'
        f"{bodies}"
        "  </worldbody>\n"
        "</mujoco>\n"
    )


def build_model(scene: Scene, hz: int = DEFAULT_HZ) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """Compile ``scene`` (``scene_xml``); the data holds the initial state (forward-computed)."""
    model = mujoco.MjModel.from_xml_string(scene_xml(scene, hz))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def read_state(data: mujoco.MjData, n: int) -> tuple[np.ndarray, ...]:
    """Centres (n, 3) m, quaternions (n, 4) xyzw, linear (n,) m/s and angular (n,) rad/s speeds.

    Every body has one free joint, in block order: qpos is (x, y, z, qw, qx, qy, qz) per body,
    qvel (vx, vy, vz) in the world frame then the angular velocity in the body frame (its norm is
    frame-free).
    """
    qpos = data.qpos.reshape(n, 7)
    qvel = data.qvel.reshape(n, 6)
    quats = qpos[:, [4, 5, 6, 3]].copy()
    return (qpos[:, :3].copy(), quats, np.linalg.norm(qvel[:, :3], axis=1),
            np.linalg.norm(qvel[:, 3:], axis=1))


@register_backend("mujoco")
class MuJoCoBackend:
    """Rigid boxes on a ground plane in MuJoCo. A new model per scene; nothing to close."""

    name = "mujoco"

    def check_stability(
        self,
        scene: Scene,
        seconds: float = DEFAULT_SECONDS,
        hz: int = DEFAULT_HZ,
        tau: float | None = None,
        early_exit: bool = True,
        settle: bool = False,
    ) -> StabilityResult:
        """Simulate ``scene`` for ``seconds`` at ``hz`` and label it (see goalrl.backends._monitor).

        extra: "final_centers" (N, 3) m, "final_quaternions" (N, 4) xyzw, "seconds_simulated".
        """
        validate_run_args(seconds, hz, tau)
        if not len(scene):
            return empty_result(tau)
        scene.validate()
        model, data = build_model(scene, hz)
        monitor = Monitor.for_scene(scene, default_tau(scene) if tau is None else tau, early_exit, settle)
        steps, reason = _run(model, data, monitor, len(scene), round(seconds * hz), hz)
        centers, quats, _, _ = read_state(data, len(scene))
        extra = {"final_centers": centers, "final_quaternions": quats, "seconds_simulated": steps / hz}
        return monitor.result(steps, reason, extra)

    def close(self) -> None:
        """Nothing to release: every scene gets its own model."""


def _run(
    model: mujoco.MjModel, data: mujoco.MjData, monitor: Monitor, n: int, total: int, hz: int
) -> tuple[int, str]:
    every = check_every(hz) if monitor.early_exit else total
    step = 0
    while step < total:
        k = min(every, total - step)
        mujoco.mj_step(model, data, nstep=k)
        step += k
        centers, _, lin, ang = read_state(data, n)
        reason = monitor.observe(step / hz, centers, lin, ang)
        if reason is not None:
            return step, reason
    return step, "full_run"
