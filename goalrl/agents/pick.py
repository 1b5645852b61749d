"""Pick a run's checkpoint on validation episodes; test the pick on fresh ones (ours).

The paper reports the best test epoch: the highest SR over 100 test epochs of about 1000 steps,
a maximum of noisy readings, above what its checkpoint builds over full episodes
(docs/agents.md). ``pick_checkpoint(run)`` rolls every checkpoint the run holds (``best``,
``final`` and the ``epochN`` that ``rl train --keep-every`` kept) greedily over ``episodes``
validation episodes (seed ``VALIDATION_SEED``) and picks the highest SR (ties: the first of best,
final, then by epoch). ``evaluate_pick`` rolls the pick over fresh episodes of the evaluation seed
(``DEFAULT_SEED``), which took no part in the choice: its SR is what the picked policy builds.
The validation maximum itself is not (it carries the pick's own optimism), so it is never
reported as a result. ``QEnsemble`` acts greedily on the mean Q values of several checkpoints of
one run (``evaluate_ensemble``; ``rl pick --ensemble K`` takes the K best on validation, distinct
epochs): one more policy whose members were chosen on validation episodes only. ``goalrl rl pick
RUN`` does all of it.

    pick = pick_checkpoint("runs/x", episodes=500)
    pick.picked, pick.validation["final"].success_rate        # 'epoch87', 0.882
    evaluate_pick("runs/x", pick, episodes=2000).success_rate  # 0.93
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from goalrl.agents.evaluate import DEFAULT_SEED, Evaluation, evaluate_checkpoint

if TYPE_CHECKING:  # torch-free at import: the CLI parser reads VALIDATION_SEED from here
    from tensordict import TensorDictBase

VALIDATION_SEED = 20_000  # the episodes that pick a checkpoint (DEFAULT_SEED's are reported)
NAMED = ("best", "final")  # rl train's two checkpoints, first in a tie


@dataclass
class Pick:
    """Each checkpoint's validation rollout and the one picked (highest SR)."""

    validation: dict[str, Evaluation]
    picked: str
    episodes: int
    seed: int

    def rates(self) -> dict[str, float]:
        """Validation SR per checkpoint, in the order they were rolled."""
        return {name: ev.success_rate for name, ev in self.validation.items()}

    def top(self, k: int, epochs: dict[str, int]) -> list[str]:
        """The ``k`` checkpoints of highest validation SR, one per training epoch (``epochs``:
        each name's; best and final hold an epoch a kept checkpoint may hold too), ties in order."""
        ranked = sorted(self.rates().items(), key=lambda item: -item[1])  # stable: ties in order
        chosen: dict[int, str] = {}
        for name, _ in ranked:
            chosen.setdefault(epochs[name], name)
        return list(chosen.values())[:k]


class QEnsemble:
    """``policy(td)`` greedy on the mean of several Q actors' ``action_value`` (one run's
    checkpoints: the same network, inputs and actions); writes ``action_value`` and ``action``."""

    def __init__(self, actors: Iterable[Any]) -> None:
        self.actors = list(actors)
        if not self.actors:
            raise ValueError("an ensemble needs at least one actor")

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        import torch

        values = torch.stack([actor(td.clone()).get("action_value") for actor in self.actors]).mean(0)
        td.set("action_value", values)
        td.set("action", values.argmax(-1))
        return td


def run_checkpoints(run: str | Path) -> list[str]:
    """The checkpoints ``run`` holds: best and final, then the kept ``epochN`` by epoch;
    FileNotFoundError when it holds none."""
    from goalrl.agents.policy import checkpoint_path, kept_checkpoints

    names = [n for n in NAMED if checkpoint_path(run, n).is_file()] + kept_checkpoints(run)
    if not names:
        raise FileNotFoundError(f"no checkpoint in {run} (policy_best.pt, policy_final.pt or "
                                f"checkpoints/policy_epochNNN.pt)")
    return names


def pick_checkpoint(run: str | Path, *, episodes: int = 500, seed: int = VALIDATION_SEED,
                    split: str | None = None, split_by: str | None = None,
                    progress: bool = False) -> Pick:
    """Roll each of ``run``'s checkpoints over the same ``episodes`` validation episodes (seed
    ``seed``; ``split``: stacking-unseen's structures to pick on, train in a held-out study) and
    pick the one with the highest SR."""
    validation = {name: evaluate_checkpoint(run, which=name, episodes=episodes, seed=seed,
                                            split=split, split_by=split_by)
                  for name in _bar(run_checkpoints(run), progress)}
    rates = {name: ev.success_rate for name, ev in validation.items()}
    picked = max(rates, key=lambda name: rates[name])  # max keeps the first of equals
    return Pick(validation, picked, episodes, seed)


def evaluate_pick(run: str | Path, pick: Pick, *, episodes: int = 2000, seed: int = DEFAULT_SEED,
              split: str | None = None, split_by: str | None = None) -> Evaluation:
    """Roll the picked checkpoint over ``episodes`` fresh episodes (seed ``seed``); ValueError
    when ``seed`` is the validation seed (the test would reuse the pick's episodes)."""
    if seed == pick.seed:
        raise ValueError(f"the test seed {seed} is the validation seed: the pick's own episodes "
                         f"would be its test; choose another")
    return evaluate_checkpoint(run, which=pick.picked, episodes=episodes, seed=seed, split=split,
                               split_by=split_by)


def evaluate_ensemble(run: str | Path, names: Iterable[str], *, episodes: int = 2000,
                      seed: int = DEFAULT_SEED, split: str | None = None,
                      split_by: str | None = None) -> Evaluation:
    """Roll the ``QEnsemble`` of ``run``'s checkpoints ``names`` over ``episodes`` fresh episodes."""
    from goalrl.agents.evaluate import checkpoint_config, eval_config, evaluate_policy
    from goalrl.agents.policy import load_policy

    names = list(names)
    policy = QEnsemble(load_policy(run, name) for name in names)
    cfg = eval_config(checkpoint_config(run, names[0]), split, split_by)
    return evaluate_policy(policy, cfg, episodes=episodes, seed=seed)


def checkpoint_epochs(run: str | Path, names: Iterable[str]) -> dict[str, int]:
    """The training epoch (0-based) each named checkpoint of ``run`` holds."""
    from goalrl.agents.policy import read_checkpoint

    return {name: int(read_checkpoint(run, name)[1].get("epoch", -1)) for name in names}


def plot_pick(run: str | Path, pick: Pick, test: Evaluation | None, path: str | Path) -> Path:
    """A PNG of the validation SR per checkpoint against its epoch, and the pick's test SR."""
    from goalrl.core.figures import Panel, plot_learning_curve

    epochs = checkpoint_epochs(run, pick.validation)
    rows: dict[int, dict[str, Any]] = {}
    for name, sr in pick.rates().items():
        row = rows.setdefault(epochs[name], {"epoch": epochs[name]})
        row.setdefault("validation", sr)  # best / final hold an epoch a kept one may hold too
    if test is not None:
        rows[epochs[pick.picked]]["test"] = test.success_rate
    curves = {"validation": f"validation SR ({pick.episodes} ep., seed {pick.seed})",
              "test": f"picked {pick.picked}: test SR" + (f" ({len(test.outcomes)} ep.)" if test else "")}
    return plot_learning_curve([rows[e] for e in sorted(rows)], path, title=f"checkpoint pick: {run}",
                               panels=[Panel(curves, ylabel="success rate", legend="lower right")],
                               x="epoch", xlabel="training epoch (test epochs of the run)")


def _bar(names: list[str], progress: bool) -> Iterable[str]:
    from tqdm.auto import tqdm

    return tqdm(names, desc="validation", unit="ckpt", disable=not progress)
