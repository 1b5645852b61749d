"""The MuJoCo backend (issue 38): known labels on knife edges and the quickstart towers, early exit,
determinism, the same errors as the other engines, and the CLI paths that take a backend.

tests/test_backends.py runs its backend-parametrized cases on mujoco too; this file adds the cases
that pin down the fourth engine against the other three.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from goalrl.backends import make_backend
from goalrl.backends.grid import support_margin
from goalrl.backends.mujoco3d import FRICTION, IMPRATIO, MuJoCoBackend, scene_xml
from goalrl.cli import main
from goalrl.experiments.quickstart.tour import demo_towers
from goalrl.scene import Block, Scene
from goalrl.towers.sampling import sample_tower, scene_rng

ENGINES = ["grid", "pymunk", "pybullet", "mujoco"]
SIMULATORS = ["pymunk", "pybullet", "mujoco"]
LENGTH = 3.0  # m: the paper's 1 x 1 x 3 block, long side along x


def harmonic(n: int, scale: float) -> Scene:
    """The harmonic stack of ``n`` blocks with every overhang times ``scale``.

    At ``scale`` 1 block k from the top overhangs the one below by L / (2k), so the combined centre
    of mass of every sub-stack lies exactly over the edge of its support (a knife edge at every
    level at once); a scale s moves every one of them (1 - s) L / 2 inside (s < 1) or outside.
    """
    x = [0.0]
    for k in range(1, n):
        x.append(x[-1] - scale * LENGTH / (2 * k))
    x = x[::-1]  # bottom first
    return Scene(tuple(Block((xi - x[0], 0.0, 0.5 + i), (LENGTH, 1.0, 1.0)) for i, xi in enumerate(x)))


HARMONIC = {f"{n} blocks x{s}": (harmonic(n, s), s < 1) for n in (4, 6) for s in (0.94, 1.06)}


@pytest.fixture(scope="module")
def engines() -> dict:
    out = {name: make_backend(name) for name in ENGINES}
    yield out
    for b in out.values():
        b.close()


def test_harmonic_stacks_sit_on_a_knife_edge_at_every_level() -> None:
    assert support_margin(harmonic(6, 1.0)) == pytest.approx(0.0, abs=1e-9)
    assert support_margin(harmonic(6, 0.94)) == pytest.approx(0.03 * LENGTH)
    assert support_margin(harmonic(4, 1.06)) == pytest.approx(-0.03 * LENGTH)


@pytest.mark.parametrize("name", ENGINES)
@pytest.mark.parametrize("case", sorted(HARMONIC))
def test_harmonic_knife_edges(engines: dict, name: str, case: str) -> None:
    scene, stable = HARMONIC[case]
    r = engines[name].check_stability(scene, early_exit=False)
    assert r.stable is stable
    if name != "grid":
        assert (r.max_displacement < 0.01) if stable else (r.max_displacement > 1.0)


@pytest.mark.parametrize("name", ENGINES)
def test_quickstart_towers(engines: dict, name: str) -> None:
    labels = {t: engines[name].check_stability(s).stable for t, s in demo_towers().items()}
    assert labels == {"centred column": True, "top block past edge": False, "top block inside edge": True}


@pytest.mark.parametrize("case", sorted(HARMONIC))
def test_early_exit_gives_the_full_run_label(engines: dict, case: str) -> None:
    scene, stable = HARMONIC[case]
    b = engines["mujoco"]
    full, fast = b.check_stability(scene, early_exit=False), b.check_stability(scene)
    assert full.stable is fast.stable is stable
    assert (full.stop_reason, full.steps) == ("full_run", 2000)
    assert fast.stop_reason == ("at_rest" if stable else "moved") and fast.steps < 1000
    assert fast.extra["seconds_simulated"] == fast.steps / 1000


def test_settle_runs_a_falling_tower_until_it_rests(engines: dict) -> None:
    scene = demo_towers()["top block past edge"]
    b = engines["mujoco"]
    settled, full = b.check_stability(scene, settle=True), b.check_stability(scene, early_exit=False)
    assert settled.stop_reason == "settled" and settled.steps < 2000 and not settled.stable
    np.testing.assert_allclose(settled.extra["final_centers"], full.extra["final_centers"], atol=1e-3)


def test_a_seeded_3d_tower_gets_the_same_label_twice() -> None:
    group = "10B-3D-Uni"
    scenes = [sample_tower(group, scene_rng(0, group, i)) for i in range(2)]
    first = [MuJoCoBackend().check_stability(s, early_exit=False) for s in scenes]
    again = [MuJoCoBackend().check_stability(sample_tower(group, scene_rng(0, group, i)), early_exit=False)
             for i in range(2)]
    for a, b in zip(first, again, strict=True):
        assert a.stable is b.stable
        np.testing.assert_array_equal(a.displacements, b.displacements)
        np.testing.assert_array_equal(a.extra["final_quaternions"], b.extra["final_quaternions"])


BAD = {
    "seconds": ({"seconds": -1.0}, None),
    "hz": ({"hz": 2.5}, None),
    "tau": ({"tau": 0.0}, None),
    "overlap": ({}, Scene((Block((0, 0, 0.5), (3, 1, 1)), Block((2.0, 0, 0.5), (3, 1, 1))))),
    "below ground": ({}, Scene((Block((0, 0, 0.4), (3, 1, 1)),))),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_arguments_give_the_same_error_on_every_engine(engines: dict, case: str) -> None:
    kwargs, scene = BAD[case]
    scene = scene or demo_towers()["centred column"]
    messages = {}
    for name, b in engines.items():
        with pytest.raises(ValueError) as err:
            b.check_stability(scene, **kwargs)
        messages[name] = str(err.value)
    assert len(set(messages.values())) == 1, messages


def test_the_model_is_the_scene() -> None:
    scene = Scene((Block((0, 0, 0.5), (3, 1, 1)), Block((0.2, 0.1, 1.5), (1, 3, 1), yaw=np.pi / 2)))
    model = mujoco.MjModel.from_xml_string(scene_xml(scene, hz=500))
    assert model.nbody == 3 and model.njnt == 2 and model.ngeom == 3  # world (ground) + 2 boxes
    np.testing.assert_allclose(model.body_mass[1:], [b.mass for b in scene.blocks])
    np.testing.assert_allclose(model.geom_friction[:, 0], FRICTION)
    assert (model.geom_condim == 3).all()
    assert model.opt.timestep == 1 / 500 and model.opt.impratio == IMPRATIO
    assert model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    np.testing.assert_allclose(model.body_pos[1:], scene.centers)
    np.testing.assert_allclose(model.body_quat[2], [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])


def test_listing_backends_imports_no_engine() -> None:
    code = ("import sys, goalrl.backends as b; b.available_backends(); "
            "print(sorted(m for m in ('mujoco', 'pybullet', 'pymunk') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_data_generate_with_mujoco(tmp_path: Path) -> None:
    out = tmp_path / "towers"
    argv = ["data", "generate", "--out", str(out), "--groups", "4B-3D-Uni", "--per-group", "2",
            "--image-size", "32", "--backend", "mujoco", "--workers", "1", "--no-progress"]
    assert main(argv) == 0
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["config"]["backend"] == "mujoco"
    rows = [json.loads(line) for line in (out / "images" / "metadata.jsonl").read_text().splitlines()]
    assert len(rows) == 2 and {r["stable"] for r in rows} <= {True, False}
    assert len(list((out / "after").glob("*.png"))) == 2


def test_stacking_training_judged_by_mujoco(tmp_path: Path) -> None:
    from goalrl.agents.config import TrainConfig
    from goalrl.agents.trainer import train

    cfg = TrainConfig(env="stacking", blocks=2, judge="mujoco", steps=400, epochs=2, n_envs=8,
                      frames_per_batch=32, test_steps=60, device="cpu", logger="none")
    res = train(cfg, tmp_path, progress=False)
    assert set(res["final_judged"]) == {"mujoco", "grid"} and res["config"]["judge"] == "mujoco"
    assert all(j["episodes"] >= 1 for j in res["final_judged"].values())


def test_equilibrium_margin_measures_how_far_from_a_knife_edge() -> None:
    from goalrl.backends.grid import equilibrium_margin

    assert equilibrium_margin(harmonic(4, 1.06)) == support_margin(harmonic(4, 1.06))  # a tree
    pillars = (Block((-1.0, 0, 0.5), (1, 1, 1)), Block((0.2, 0, 0.5), (0.4, 1, 1)))
    bridge = {x: Scene((*pillars, Block((x, 0, 1.5), (3, 1, 1)))) for x in (0.3, 0.5)}
    assert equilibrium_margin(bridge[0.3]) == pytest.approx(0.1, abs=1e-5)  # 0.1 m inside 0.4
    assert equilibrium_margin(bridge[0.5]) == pytest.approx(-0.1, abs=1e-5)  # 0.1 m past it
    assert equilibrium_margin(Scene()) is None


def test_contact_kind_names_how_blocks_touch() -> None:
    from goalrl.backends.grid import contact_kind

    base = Block((0, 0, 0.5), (3, 1, 1))
    assert contact_kind(harmonic(4, 1.0)) == "tree"
    assert contact_kind(Scene((base, Block((3.0, 0, 0.5), (3, 1, 1))))) == "side contact"
    assert contact_kind(Scene((base, Block((3.5, 0, 0.5), (3, 1, 1)),
                               Block((1.75, 0, 1.5), (3, 1, 1))))) == "multi support"
    assert contact_kind(Scene((Block((0, 0, 1.5), (3, 1, 1)),))) == "floating"
    assert contact_kind(Scene()) == "empty"
