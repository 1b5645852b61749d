"""``rl train --resume`` after a kill (issue 36): the run goes on from its last finished test
epoch (``RUN/resume.pt``, ``goalrl.agents.resume``) and finishes with the numbers, weights and
metrics of a run that was never interrupted, bit for bit on the CPU.

The kill is SIGKILL at a seeded point: a driver process wraps the trainer's checkpoint writer
and kills itself right after the resume state of test epoch K was saved, or while it is being
saved (its temporary written, not yet renamed into place).
"""

from __future__ import annotations

import filecmp
import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import torch

import goalrl.agents.trainer as trainer
from goalrl.agents.config import TrainConfig
from goalrl.agents.resume import RESUME_NAME
from goalrl.cli import main
from goalrl.core.folders import write_marker
from goalrl.core.provenance import digest

ROOT = Path(__file__).resolve().parents[1]
RUN = ["rl", "train", "--env", "stacking", "--blocks", "2", "--steps", "640", "--epochs", "4",
       "--n-envs", "8", "--test-steps", "80", "--device", "cpu", "--no-progress"]
TIMINGS = {"wall_time_s", "steps_per_s", "cpu_time_s", "epoch_wall_s", "provenance"}

# the test epochs of RUN (and RUN --her) as the code before resume.pt computed them (commit
# 7f40db6): saving the resume state draws no random number and changes no draw's order
BEFORE = {
    False: [(0.0, 0.0, 0.0014566420331902918), (0.0, 0.05000000074505806, 0.00013244221204331553),
            (0.0, 0.0, 0.000228744419632676), (0.0, 0.02500000037252903, 0.0007611027272560022)],
    True: [(0.0, 0.006666666828095913, None), (0.0, 0.10000000149011612, 0.10212277714890661),
           (0.0, 0.10000000149011612, 0.06652951131109149), (0.0, 0.0, 0.05213556720991619)],
}

KILLER = """
import os, signal, sys
import goalrl.agents.policy as policy
when, epoch = sys.argv[1], int(sys.argv[2])
real_replace, saves = os.replace, []

def replace(src, dst):  # write_payload's rename of resume.pt.tmp into resume.pt
    if str(dst).endswith("resume.pt"):
        saves.append(dst)
        if when == "during" and len(saves) == epoch:
            os.kill(os.getpid(), signal.SIGKILL)
    real_replace(src, dst)
    if when == "after" and str(dst).endswith("resume.pt") and len(saves) == epoch:
        os.kill(os.getpid(), signal.SIGKILL)

policy.os = type(os)("os_with_a_kill")
policy.os.__dict__.update(os.__dict__, replace=replace)
from goalrl.cli import main
from goalrl.core.folders import write_marker
sys.exit(main(sys.argv[3:]))
"""


def _numbers(run: Path) -> Any:
    """results.json without its timings and provenance."""
    def strip(obj: Any) -> Any:
        if isinstance(obj, dict):
            return {k: strip(v) for k, v in obj.items() if k not in TIMINGS}
        if isinstance(obj, list):
            return [strip(v) for v in obj]
        return obj

    return strip(json.loads((run / "results.json").read_text()))


def _same_weights(a: Path, b: Path) -> bool:
    pa, pb = (torch.load(p, weights_only=True) for p in (a, b))
    return pa["epoch"] == pb["epoch"] and pa["state_dict"].keys() == pb["state_dict"].keys() and all(
        torch.equal(pa["state_dict"][k], pb["state_dict"][k]) for k in pa["state_dict"])


def _kill(args: list[str], out: Path, when: str, epoch: int) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "GOALRL_THREADS": "1"}
    return subprocess.run([sys.executable, "-c", KILLER, when, str(epoch), *args, "--out", str(out)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)


def _error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err.removeprefix("goalrl: error: ").rstrip("\n")


@pytest.mark.parametrize(("her", "when", "epoch", "saved"), [
    (False, "after", 2, 2),  # killed right after epoch 2 was saved
    (True, "during", 3, 2),  # HER (episodes still being assembled), killed while saving epoch 3
])
def test_a_run_killed_by_sigkill_resumes_to_the_uninterrupted_result(
    tmp_path: Path, her: bool, when: str, epoch: int, saved: int, capsys: pytest.CaptureFixture[str],
) -> None:
    args = RUN + (["--her"] if her else [])
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    assert main([*args, "--out", str(whole)]) == 0
    assert not (whole / RESUME_NAME).exists()  # a finished run keeps no resume state
    history = json.loads((whole / "results.json").read_text())["history"]
    assert [(h["success_rate"], h["overlap_ratio"], h["loss"]) for h in history] == BEFORE[her]

    proc = _kill(args, killed, when, epoch)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    assert not (killed / "results.json").exists()
    state = torch.load(killed / RESUME_NAME, weights_only=True)
    assert len(state["history"]) == saved
    assert (killed / f"{RESUME_NAME}.tmp").exists() == (when == "during")
    if her:
        assert state["collector"]["partial"]  # unfinished episodes went into the state

    assert main([*args, "--out", str(killed), "--resume"]) == 0
    whole_line, killed_line = capsys.readouterr().out.splitlines()
    assert killed_line.split(", final")[0] == whole_line.split(", final")[0]
    assert _numbers(killed) == _numbers(whole)
    for name in ("policy_best.pt", "policy_final.pt"):
        assert _same_weights(whole / name, killed / name), name
    scalars = sorted(p.name for p in (whole / "metrics" / "scalars").iterdir())
    assert scalars == sorted(p.name for p in (killed / "metrics" / "scalars").iterdir())
    for name in scalars:  # the csv metrics, rebuilt from the history, are the same lines
        if name != "epoch_wall_s.csv":
            assert filecmp.cmp(whole / "metrics" / "scalars" / name,
                               killed / "metrics" / "scalars" / name, shallow=False), name
    assert sorted(p.name for p in killed.iterdir()) == sorted(p.name for p in whole.iterdir())


class Crash(Exception):
    """A run that stopped after its first saved test epoch (in this process)."""


@pytest.fixture(scope="module")
def crashed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The folder of a run of RUN that stopped right after saving test epoch 1."""
    out = tmp_path_factory.mktemp("crashed") / "run"
    out.mkdir()
    write_marker(out, "rl train")  # as the CLI does first
    real = trainer.write_payload

    def write_then_crash(path: Path, payload: dict[str, Any]) -> None:
        real(path, payload)
        if path.name == RESUME_NAME:
            raise Crash

    trainer.write_payload = write_then_crash  # type: ignore[assignment]
    try:
        cfg = TrainConfig(env="stacking", blocks=2, steps=640, epochs=4, n_envs=8, test_steps=80,
                          frames_per_batch=32, device="cpu")
        with pytest.raises(Crash):
            trainer.train(cfg, out, progress=False)
    finally:
        trainer.write_payload = real  # type: ignore[assignment]
    return out


@pytest.fixture
def run(crashed: Path, tmp_path: Path) -> Path:
    out = tmp_path / "run"
    shutil.copytree(crashed, out)
    return out


def test_resume_of_another_config_is_refused(run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    before = (run / RESUME_NAME).read_bytes()
    assert main([*RUN, "--lr", "0.002", "--out", str(run), "--resume"]) == 2
    assert _error(capsys) == (f"--resume: {run} holds an unfinished run of another config "
                              "(--lr 0.002, not 0.001); pass --overwrite to train it afresh")
    assert (run / RESUME_NAME).read_bytes() == before  # nothing lost


def test_resume_after_the_code_changed_is_refused(run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    state = torch.load(run / RESUME_NAME, weights_only=True)
    files = {"goalrl/__init__.py": "0" * 64}  # a hash the file does not have
    state["code"] = {"sha256": digest(files), "files": files}
    torch.save(state, run / RESUME_NAME)
    assert main([*RUN, "--out", str(run), "--resume"]) == 2
    assert _error(capsys) == (f"--resume: the code changed since {run} was last saved, so the "
                              "resumed run would not match an uninterrupted one; pass --overwrite "
                              "to train it afresh")
    assert not (run / "results.json").exists()


class Planted:
    def __reduce__(self) -> tuple[Any, ...]:
        return (os.system, ("touch planted",))


def test_a_planted_resume_state_is_refused_and_nothing_in_it_runs(
    run: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.chdir(run)
    torch.save({"schema": Planted()}, run / RESUME_NAME)  # a torch file whose pickle runs code
    assert main([*RUN, "--out", str(run), "--resume"]) == 2
    assert _error(capsys) == (f"{run / RESUME_NAME}: not a goalrl checkpoint (it holds a pickled "
                              "posix.system, which could run code; goalrl loads tensors and plain "
                              "values only)")
    assert not (run / "planted").exists()


def test_a_truncated_resume_state_is_refused(run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = (run / RESUME_NAME).read_bytes()
    (run / RESUME_NAME).write_bytes(data[: len(data) // 2])
    assert main([*RUN, "--out", str(run), "--resume"]) == 2
    assert _error(capsys).startswith(f"{run / RESUME_NAME}: not a goalrl checkpoint (truncated or "
                                     "corrupt: ")
