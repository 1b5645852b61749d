"""Evaluate single-block stacking on a test scene: predict every candidate, place the stable ones.

The paper's metrics ("Manipulation Test"): prediction accuracy over all candidates, and the
manipulation success rate = #successful placements / #all ground-truth-stable placements, where
Baxter attempts (up to 3 times) every candidate the classifier predicts stable. Baselines it
discusses: placing at the structure's centre of mass (the candidate nearest the structure's
centre-of-mass x, per configuration) and the analytic oracle (grid backend) as an upper bound.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from goalrl.backends.grid import analytic_stable
from goalrl.placement import scenes as sb
from goalrl.placement.candidates import (
    CONFIGURATIONS,
    Candidate,
    Scorer,
    Surface,
    foreground_mask,
    make_candidates,
    score_candidates,
    top_surface,
)
from goalrl.robot.primitives import StepLog
from goalrl.scene import Block, Scene

STABLE_THRESHOLD = 0.5  # P(stable) at or above which a candidate is predicted stable


@dataclass
class CandidateOutcome:
    """One candidate: its pixel placement, world block, P(stable), truths and Baxter's result.

    placed: None when not attempted (predicted unstable), else whether an attempt succeeded;
    logs: Baxter's step logs of all its attempts, one after another; others: P(stable) by the
    other classifiers compared (name -> probability).
    """

    candidate: Candidate
    block: Block
    p_stable: float
    truth: bool
    oracle: bool
    placed: bool | None = None
    attempts: int = 0
    logs: list[StepLog] = field(default_factory=list)
    others: dict[str, float] = field(default_factory=dict)

    @property
    def predicted(self) -> bool:
        return self.p_stable >= STABLE_THRESHOLD


@dataclass
class SceneOutcome:
    """Every candidate of one test scene, and the centre-of-mass baseline's choice per config.

    placing: whether Baxter was run (False: prediction only, manipulation metrics are None).
    """

    index: int
    surface: Surface
    outcomes: list[CandidateOutcome]
    com_choice: dict[str, int]
    placing: bool


def evaluate_scene(scene: sb.TestScene, scorer: Scorer, out_dir: str | os.PathLike[str],
                   rng: np.random.Generator | None = None, attempts: int = 3,
                   max_placements: int | None = None,
                   frame_every: int | None = None, others: Mapping[str, Scorer] | None = None,
                   window: bool = True, place_stable: bool = False,
                   max_total: int | None = None) -> SceneOutcome:
    """Candidates of ``scene`` scored by ``scorer`` (and by each of ``others``, for comparison);
    Baxter places the predicted-stable ones when ``rng`` is given (execution noise), at most
    ``max_placements`` of them (None: all, in candidate order), grabbing camera frames when
    ``frame_every`` is set; ``place_stable``: also the ground-truth-stable ones predicted unstable
    (the robot's own success rate, beside the paper's metric); ``max_total``: at most this many
    placements in all (None: no cap; a fingerprint's cut). ``window``: candidate masks at the
    one training scale (``placement.windows``); False: each cropped to fit (the fit camera)."""
    mask = foreground_mask(scene.image, scene.background)
    surface = top_surface(mask)
    cands = make_candidates(surface, sb.block_pixels(scene.camera, surface))
    px = px_per_metre(scene, surface) if window else None
    scores = score_candidates(mask, cands, scorer, out_dir, px_per_m=px)
    outcomes = [_outcome(scene, c, s) for c, s in zip(cands, scores, strict=True)]
    for name, other in (others or {}).items():
        for o, p in zip(outcomes, score_candidates(mask, cands, other, Path(out_dir) / name,
                                                   px_per_m=px), strict=True):
            o.others[name] = p
    if rng is not None:
        _place(scene.structure, outcomes, rng, attempts, max_placements, frame_every, place_stable,
               max_total)
    return SceneOutcome(scene.index, surface, outcomes, _com_choice(scene.structure, outcomes),
                        rng is not None)


def px_per_metre(scene: sb.TestScene, surface: Surface) -> float:
    """The test image's pixels per training metre (one block unit) at the stacking surface."""
    long_px, short_px = sb.block_pixels(scene.camera, surface)
    return (long_px / sb.LYING[0] + short_px / sb.LYING[2]) / 2


def summarize(result: SceneOutcome) -> dict[str, dict[str, float | int | None]]:
    """Per configuration: ``metrics`` of its candidates and the CoM baseline's truth."""
    out: dict[str, dict[str, float | int | None]] = {}
    for config in CONFIGURATIONS:
        rows = [o for o in result.outcomes if o.candidate.configuration == config]
        out[config] = {**metrics(rows, result.placing),
                       "com_baseline_stable": int(rows[result.com_choice[config]].truth)}
    return out


def metrics(outcomes: Sequence[CandidateOutcome], placing: bool) -> dict[str, float | int | None]:
    """The scores of a set of candidates (one configuration of a scene, or all of them).

    Prediction / oracle accuracy (and ``prediction_accuracy_<name>`` of each other classifier);
    the paper's manipulation success = successful placements of predicted-stable,
    ground-truth-stable candidates / ground-truth-stable ones (None without Baxter), and
    ``manipulation_success_<name>`` on the same placements when every ground-truth-stable
    candidate was tried (``place_stable``); Baxter's own record on the ground-truth-stable ones it
    tried (``stable_tried``, ``stable_placed``); ``unstable_stood``: ground-truth-unstable ones
    that stood where Baxter put them (execution noise moved them onto support; not successes).
    """
    stable = [o for o in outcomes if o.truth]
    tried = [o for o in stable if o.placed is not None]
    success = _placed(stable, lambda o: o.predicted) if placing else None
    out: dict[str, float | int | None] = {
        "n": len(outcomes),
        "prediction_accuracy": _accuracy(outcomes, lambda o: o.predicted),
        "oracle_accuracy": _accuracy(outcomes, lambda o: o.oracle),
        "ground_truth_stable": len(stable),
        "attempted": sum(o.placed is not None for o in outcomes),
        "successful_placements": success,
        "manipulation_success": success / len(stable) if success is not None and stable else None,
        "stable_tried": len(tried),
        "stable_placed": sum(bool(o.placed) for o in tried),
        "unstable_stood": sum(bool(o.placed) and not o.truth for o in outcomes),
    }
    every = placing and len(tried) == len(stable) and bool(stable)
    for name in sorted({n for o in outcomes for n in o.others}):
        says = _says(name)
        out[f"prediction_accuracy_{name}"] = _accuracy(outcomes, says)
        out[f"manipulation_success_{name}"] = _placed(stable, says) / len(stable) if every else None
    return out


def _says(name: str) -> Callable[[CandidateOutcome], bool]:
    """Whether the compared classifier ``name`` called a candidate stable."""
    return lambda o: o.others[name] >= STABLE_THRESHOLD


def _accuracy(outcomes: Sequence[CandidateOutcome], said: Callable[[CandidateOutcome], bool]) -> float:
    return float(np.mean([said(o) == o.truth for o in outcomes]))


def _placed(stable: Sequence[CandidateOutcome], chose: Callable[[CandidateOutcome], bool]) -> int:
    """Ground-truth-stable candidates that ``chose`` picked and Baxter placed."""
    return sum(bool(o.placed) and chose(o) for o in stable)


def _outcome(scene: sb.TestScene, cand: Candidate, p_stable: float) -> CandidateOutcome:
    block = sb.candidate_block(scene.structure, scene.camera, cand)
    oracle, _, _ = analytic_stable(Scene((*scene.structure.blocks, block)), validate=False)
    return CandidateOutcome(cand, block, p_stable, sb.ground_truth(scene.structure, block), oracle)


def _place(structure: Scene, outcomes: list[CandidateOutcome], rng: np.random.Generator,
           attempts: int, max_placements: int | None, frame_every: int | None,
           place_stable: bool, max_total: int | None = None) -> None:
    from goalrl.robot.place import place_block  # loads Baxter: only when placing

    chosen = [o for o in outcomes if o.predicted][:max_placements]
    if place_stable:
        chosen += [o for o in outcomes if o.truth and not o.predicted]
    for o in chosen[:max_total]:
        r = place_block(structure, o.block, rng, attempts=attempts, frame_every=frame_every)
        o.placed, o.attempts = r.success, len(r.attempts)
        o.logs = [log for a in r.attempts for log in a.logs]


def _com_choice(structure: Scene, outcomes: list[CandidateOutcome]) -> dict[str, int]:
    """Index (within its configuration) of the candidate nearest the structure's CoM x."""
    masses = np.array([b.mass for b in structure.blocks])
    com_x = float(masses @ structure.centers[:, 0] / masses.sum())
    choice = {}
    for config in CONFIGURATIONS:
        xs = [o.block.center[0] for o in outcomes if o.candidate.configuration == config]
        choice[config] = int(np.argmin(np.abs(np.array(xs) - com_x)))
    return choice
