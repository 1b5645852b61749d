"""Evaluate single-block stacking on a test scene: predict every candidate, place the stable ones.

The paper's metrics ("Manipulation Test"): prediction accuracy over all candidates, and the
manipulation success rate = #successful placements / #all ground-truth-stable placements, where
Baxter attempts (up to 3 times) every candidate the classifier predicts stable. Baselines it
discusses: placing at the structure's centre of mass (the candidate nearest the structure's
centre-of-mass x, per configuration) and the analytic oracle (grid backend) as an upper bound.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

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
    logs: Baxter's step logs of all its attempts, one after another.
    """

    candidate: Candidate
    block: Block
    p_stable: float
    truth: bool
    oracle: bool
    placed: bool | None = None
    attempts: int = 0
    logs: list[StepLog] = field(default_factory=list)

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
                   frame_every: int | None = None) -> SceneOutcome:
    """Candidates of ``scene`` scored by ``scorer``; Baxter places the predicted-stable ones when
    ``rng`` is given (execution noise), at most ``max_placements`` of them (None: all, in
    candidate order), grabbing camera frames when ``frame_every`` is set."""
    mask = foreground_mask(scene.image, scene.background)
    surface = top_surface(mask)
    cands = make_candidates(surface, sb.block_pixels(scene.camera, surface))
    scores = score_candidates(mask, cands, scorer, out_dir)
    outcomes = [_outcome(scene, c, s) for c, s in zip(cands, scores, strict=True)]
    if rng is not None:
        _place_predicted(scene.structure, outcomes, rng, attempts, max_placements, frame_every)
    return SceneOutcome(scene.index, surface, outcomes, _com_choice(scene.structure, outcomes),
                        rng is not None)


def summarize(result: SceneOutcome) -> dict[str, dict[str, float | int | None]]:
    """Per configuration: prediction / oracle accuracy, mani. success counts and rate, CoM truth."""
    out: dict[str, dict[str, float | int | None]] = {}
    for config in CONFIGURATIONS:
        rows = [o for o in result.outcomes if o.candidate.configuration == config]
        stable = sum(o.truth for o in rows)
        success = sum(bool(o.placed) for o in rows) if result.placing else None
        out[config] = {
            "n": len(rows),
            "prediction_accuracy": float(np.mean([o.predicted == o.truth for o in rows])),
            "oracle_accuracy": float(np.mean([o.oracle == o.truth for o in rows])),
            "ground_truth_stable": stable,
            "attempted": sum(o.placed is not None for o in rows),
            "successful_placements": success,
            "manipulation_success": success / stable if success is not None and stable else None,
            "com_baseline_stable": int(rows[result.com_choice[config]].truth),
        }
    return out


def _outcome(scene: sb.TestScene, cand: Candidate, p_stable: float) -> CandidateOutcome:
    block = sb.candidate_block(scene.structure, scene.camera, cand)
    oracle, _, _ = analytic_stable(Scene((*scene.structure.blocks, block)), validate=False)
    return CandidateOutcome(cand, block, p_stable, sb.ground_truth(scene.structure, block), oracle)


def _place_predicted(structure: Scene, outcomes: list[CandidateOutcome],
                     rng: np.random.Generator, attempts: int, max_placements: int | None,
                     frame_every: int | None) -> None:
    from goalrl.robot.place import place_block  # loads Baxter: only when placing

    chosen = [o for o in outcomes if o.predicted][:max_placements]
    for o in chosen:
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
