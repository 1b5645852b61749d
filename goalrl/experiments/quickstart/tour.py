"""`goalrl quickstart`: a short end-to-end tour of every part; writes DIR/report.md and report.html.

Stages, each feeding the report:
1. physics: label hand-built towers with the three backends (grid, pymunk, pybullet);
2. data: generate a small tower dataset and draw a contact sheet of towers with their labels;
3. vision: train the stability CNN briefly, evaluate it, draw CAM vs optical-flow examples;
4. rl: train GDQN on 2-block target stacking, record greedy test episodes to rerun and draw one
   episode as an image strip.

``--scale smoke`` is the tiny version the tests run; ``--scale default`` is ``make demo``.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from goalrl.core.tables import records_table
from goalrl.experiments.quickstart.report import Report
from goalrl.scene import Block, Scene


@dataclass(frozen=True)
class QuickstartScale:
    """How much work each stage does."""

    groups: tuple[str, ...]  # tower groups of the small dataset
    per_group: int  # scenes per group (half train, half test)
    image_size: int  # px
    vision_epochs: int
    rl_steps: int  # GDQN training steps on 2-block stacking
    rl_epochs: int  # test epochs over those steps


# default: 600 scenes per group (300 to train): the classifier reaches 0.930 / 0.860 on the two
# groups' 300 test scenes each (0.895 in all; seed 0, group camera, 12 epochs); at 160 (80 to
# train) it read 0.763 / 0.520, within 5 points of the majority baseline on 6B-2D-Uni (issue 34)
SCALES = {
    "smoke": QuickstartScale(("4B-2D-Uni",), 8, 48, 1, 2_000, 4),
    "default": QuickstartScale(("4B-2D-Uni", "6B-2D-Uni"), 600, 64, 12, 400_000, 40),
}


def demo_towers() -> dict[str, Scene]:
    """Hand-built towers with known answers (blocks 3 x 1 x 1 m, long side along x)."""
    size = (3.0, 1.0, 1.0)
    return {
        "centred column": Scene(tuple(Block((0, 0, 0.5 + k), size) for k in range(3))),
        "top block past edge": Scene((Block((0, 0, 0.5), size), Block((1.9, 0, 1.5), size))),
        "top block inside edge": Scene((Block((0, 0, 0.5), size), Block((1.2, 0, 1.5), size))),
    }


def label_table(backends: list[str]) -> list[dict[str, object]]:
    """One row per (backend, demo tower): label, largest displacement and time."""
    from goalrl.backends import make_backend

    rows: list[dict[str, object]] = []
    for name in backends:
        backend = make_backend(name)
        for tower, scene in demo_towers().items():
            t0 = time.perf_counter()
            r = backend.check_stability(scene)
            ms = 1000 * (time.perf_counter() - t0)
            rows.append({"backend": name, "tower": tower, "stable": r.stable,
                         "max_displacement_m": round(r.max_displacement, 4),
                         "stop": r.stop_reason, "ms": round(ms, 1)})
        backend.close()
    return rows


def stage_physics(report: Report) -> None:
    rows = label_table(["grid", "pymunk", "pybullet"])
    print(records_table(rows))
    report.add("Physics: one label, three engines", records_table(rows) + "\n\nThe grid backend is "
               "analytic (support rule + static-equilibrium LP); pymunk and pybullet simulate "
               "2 s at 1000 Hz and call a tower unstable when a block moves more than tau.")


def stage_data(report: Report, out: Path, scale: QuickstartScale, seed: int, progress: bool) -> Path:
    from goalrl.towers.contact_sheet import contact_sheet
    from goalrl.towers.writer import GenerateConfig, generate

    root = out / "towers"
    cfg = GenerateConfig(groups=scale.groups, per_group=scale.per_group,
                         image_size=scale.image_size, seed=seed)
    t0 = time.perf_counter()
    rep = generate(root, cfg, progress=progress)
    wall = time.perf_counter() - t0
    contact_sheet(root, out / "contact_sheet.png", n=16)
    balance = [{"group": g, **{k: v for k, v in s.items() if not isinstance(v, dict)}}
               for g, s in rep.summary["groups"].items()]
    report.add("Tower data", f"{rep.built + rep.resumed} scenes in {wall:.0f} s "
               f"({scale.image_size} px) under `{root}`.\n\n" + records_table(balance)
               + "\n\n![contact sheet](contact_sheet.png)")
    return root


def stage_vision(report: Report, out: Path, data: Path, scale: QuickstartScale, seed: int,
                 progress: bool) -> dict[str, Any]:
    import numpy as np

    from goalrl.vision.cam import save_cam_figure
    from goalrl.vision.cam_flow import analyze
    from goalrl.vision.config import TrainConfig
    from goalrl.vision.predict import load_model
    from goalrl.vision.train import fit

    run = out / "vision-run"
    cfg = TrainConfig(data=str(data), out=str(run), epochs=scale.vision_epochs,
                      image_size=scale.image_size, seed=seed, progress=progress)
    t0 = time.perf_counter()
    ev = fit(cfg)
    wall = time.perf_counter() - t0
    print(f"stability classifier: test accuracy {ev['accuracy']:.3f}")
    verdict = baseline_verdict(ev)
    print(verdict)
    majority = ev.get("majority_baseline_per_group", {})
    rows = [{"group": g, "accuracy": a, "majority baseline": majority.get(g)}
            for g, a in ev["accuracy_per_group"].items()]
    body = (f"Test accuracy **{ev['accuracy']:.3f}** after {scale.vision_epochs} epochs "
            f"({wall:.0f} s). {verdict}\n\n" + records_table(rows)
            + "\n\n![learning curve](vision-run/learning_curve.png)")
    try:
        res = analyze(load_model(run), data, np.random.default_rng(seed), limit=4, progress=progress)
        ex = res.examples[:4]
        save_cam_figure([e["before"] for e in ex], [e["cam"] for e in ex], [e["flow"] for e in ex],
                        out / "cam_examples.png")
        body += "\n\nClass activation maps of the unstable class beside the optical flow of the " \
                "collapse:\n\n![CAM examples](cam_examples.png)"
    except ValueError as exc:  # too few unstable test scenes at smoke scale
        body += f"\n\n(CAM examples skipped: {exc})"
    report.add("Visual stability prediction", body)
    return ev


NEAR_BASELINE = 0.05  # a classifier this close to guessing the majority class has learnt nothing


def baseline_verdict(ev: dict[str, Any]) -> str:
    """One plain sentence: whether the classifier beats guessing the majority class of each group
    by more than ``NEAR_BASELINE``, naming the groups where it does not."""
    majority = ev.get("majority_baseline_per_group", {})
    near = [g for g, a in ev["accuracy_per_group"].items()
            if g in majority and a - majority[g] <= NEAR_BASELINE]
    if not near:
        return "It beats guessing the majority class by more than 5 points on every group."
    return (f"It is within 5 points of guessing the majority class on {', '.join(near)}: there it "
            "has not learnt to see stability (more scenes or epochs are needed).")


def stage_rl(report: Report, out: Path, scale: QuickstartScale, seed: int,
             progress: bool) -> dict[str, Any]:
    from goalrl.agents.config import TrainConfig
    from goalrl.agents.trainer import train
    from goalrl.experiments.quickstart.figures import episode_strip

    run = out / "rl-run"
    # GDQN + overlap-ratio shaping: the best 2-block variant of recipes/target_stacking.py
    cfg = TrainConfig(env="stacking", blocks=2, agent="gdqn", reward="overlap",
                      steps=scale.rl_steps, epochs=scale.rl_epochs, seed=seed,
                      record=str(out / "stacking.rrd"))
    res = train(cfg, run, progress=progress)
    print(f"GDQN 2-block stacking: success rate {res['success_rate']:.3f}")
    episode_strip(run, out / "episode_strip.png", seed=seed)
    report.add("Target stacking with GDQN", (
        f"GDQN + overlap-ratio shaping, {scale.rl_steps} steps "
        f"({res['wall_time_s']:.0f} s): best test success rate **{res['success_rate']:.3f}**, "
        f"overlap ratio {res['overlap_ratio']:.3f} (paper, GDQN + OR, 2 blocks: SR 0.77, OR 0.84)."
        "\n\n![learning curve](rl-run/learning_curve.png)\n\nOne greedy test episode:\n\n"
        f"![episode](episode_strip.png)\n\nReplay all test episodes: `goalrl replay {out}/stacking.rrd`"
    ))
    return res


# what the quickstart writes into --out: a folder holding one of these but no goalrl-run.json is
# a quickstart written before run folders were marked (refused, like any unmarked folder)
QUICKSTART_OWNED = ("report.md", "report.html", "summary.json", "towers", "vision-run", "rl-run",
                    "contact_sheet.png", "cam_examples.png", "episode_strip.png", "stacking.rrd")


def run(args: argparse.Namespace) -> int:
    """The tour into ``args.out`` (the command line claims and locks the folder first:
    ``goalrl.cli.quickstart``; each stage resumes or redoes its part)."""
    out = Path(args.out)
    scale, progress = SCALES[args.scale], not args.no_progress
    report = Report("goalrl quickstart")
    t0 = time.perf_counter()
    stage_physics(report)
    data = stage_data(report, out, scale, args.seed, progress)
    vision = stage_vision(report, out, data, scale, args.seed, progress)
    rl = stage_rl(report, out, scale, args.seed, progress)
    wall = time.perf_counter() - t0
    report.add("Run", f"Scale `{args.scale}`, seed {args.seed}, {wall:.0f} s in all.")
    md, html = report.save(out)
    summary = {"vision_accuracy": vision["accuracy"], "rl_success_rate": rl["success_rate"],
               "wall_time_s": round(wall, 1), "scale": args.scale, "seed": args.seed}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(f"wrote {md} and {html} ({wall:.0f} s)")
    return 0
