"""Bench: milliseconds per learner update, the TensorDict path against the lean one (one thread).

One learner update is what the trainer does per minibatch: its share of the replay draw (one
``sample`` of k x 128 split in k = 16, the tables' rate), the loss forward, backward, gradient
clip, Adam step and target update. ``Learner(lean=False).learn`` is the path before issue 37
(``buffer.sample`` + ``Learner.update`` per minibatch); ``Learner().learn`` is the lean one
(``goalrl.agents.lean``, bit-identical weights). Both learn from the same replay buffer, filled
by the real stacking env (2 blocks, 8 x 12 grids) under a uniform random policy, and alternate
round by round so that a machine's load weighs on both alike. Per network (the paper's MLP 2 x
64, the 2 x 256 of target_stacking_width, the CNN of target_stacking_unseen_arch) it prints the
median and the best round of each path and their ratio; ``--parts`` also splits the lean update
into draw / target forward / loss + backward / clip + Adam / the rest, with a floor (the same
replay draw, forward and backward with no optimizer at all) and, for an MLP, the time of its
matrix products alone on operands of the same shapes (what no dispatch saving can take away).
Writes bench/results/learner.json.

    python bench/learner.py [--rounds 40] [--nets mlp64,mlp256,cnn] [--parts]
"""

from __future__ import annotations

import argparse
import copy
import json
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import torch

from goalrl.agents import lean
from goalrl.agents.config import TrainConfig
from goalrl.agents.networks import make_qvalue_actor
from goalrl.agents.trainer import Learner, grid_shape_of, make_buffer, make_collector, make_env
from goalrl.core.io import atomic_write_text
from goalrl.core.provenance import provenance
from goalrl.core.threads import set_threads

OUT = Path("bench/results/learner.json")
NETS = {"mlp64": ("mlp", 64), "mlp256": ("mlp", 256), "cnn": ("cnn", 64)}
BATCH, K = 128, 16  # the tables' 16 batches of 128 per collector batch


def filled_buffer(cfg: TrainConfig, frames: int) -> Any:
    """A replay buffer of ``frames`` transitions of the stacking env under uniform random play."""
    from tensordict.nn import TensorDictSequential
    from torchrl.modules import EGreedyModule

    env = make_env(cfg, cfg.n_envs, cfg.seed)
    actor = make_qvalue_actor(grid_shape_of(env), int(env.action_spec.space.n))
    policy = TensorDictSequential(actor, EGreedyModule(env.action_spec, eps_init=1.0, eps_end=1.0))
    buffer = make_buffer(cfg)
    collector = make_collector(cfg, env, policy, buffer)
    for batch in collector:
        buffer.extend(batch.reshape(-1))
    collector.shutdown()
    return buffer, grid_shape_of(env), int(env.action_spec.space.n)


def per_update_ms(learner: Learner, buffer: Any, batch: int = BATCH) -> float:
    tic = time.perf_counter()
    learner.learn(buffer, batch, K)
    return 1e3 * (time.perf_counter() - tic) / K


def _loss_backward(steps: lean.LeanSteps, batch: tuple[torch.Tensor, ...], next_q: torch.Tensor,
                   grads: list[torch.Tensor]) -> None:
    """One minibatch's loss and backward as the lean update runs them: an MLP's by hand into
    ``grads``, a CNN's through autograd into the parameters' ``.grad``."""
    if steps.by_hand is not None:
        with torch.no_grad():
            steps._loss_and_grads(*batch, next_q, grads)
        return
    value = steps._loss(*batch, next_q)
    for p in steps.params:
        p.grad = None
    lean._backward(value)


def parts_ms(learner: Learner, buffer: Any) -> dict[str, float]:
    """One lean run of K updates split into its parts (ms per update)."""
    steps = lean.LeanSteps.of(learner, buffer)
    assert steps is not None
    pc = time.perf_counter
    spent = dict.fromkeys(("draw", "target forward", "loss + backward", "clip + Adam", "target, rest"), 0.0)
    tic = pc()
    draw = steps._draw(BATCH, K)
    batches = list(zip(*(t.split(BATCH) for t in draw), strict=True))
    adam = lean._FlatAdam.of(learner.optim, steps.params, K)
    assert adam is not None
    spent["draw"] = pc() - tic
    next_qs: list[torch.Tensor] = []
    for i, batch in enumerate(batches):
        t0 = pc()
        if i == len(next_qs):
            next_qs += steps._next_q(draw[1], i, K, BATCH)
        t1 = pc()
        _loss_backward(steps, batch, next_qs[i], adam.grad_views)
        t2 = pc()
        with torch.no_grad():
            grads = adam.grad_views if steps.by_hand is not None else [p.grad for p in steps.params]
            adam.step(grads, 10.0)  # type: ignore[arg-type]
        t3 = pc()
        lean._target_step(learner.updater)
        learner.steps += 1
        spent["target forward"] += t1 - t0
        spent["loss + backward"] += t2 - t1
        spent["clip + Adam"] += t3 - t2
        spent["target, rest"] += pc() - t3
    tic = pc()
    adam.close()
    spent["target, rest"] += pc() - tic
    return {k: 1e3 * v / K for k, v in spent.items()}


def floor_ms(learner: Learner, buffer: Any) -> float:
    """The lean draw, target forward, loss and backward of K minibatches; no clip, optimizer or
    target update."""
    steps = lean.LeanSteps.of(learner, buffer)
    assert steps is not None
    scratch = [torch.empty_like(p) for p in steps.params]
    tic = time.perf_counter()
    draw = steps._draw(BATCH, K)
    with torch.no_grad():  # no target updates here: one forward over all K minibatches
        next_qs = lean._run(steps.target_body, draw[1].to(torch.float32)).split(BATCH)
    for batch, next_q in zip(zip(*(t.split(BATCH) for t in draw), strict=True), next_qs, strict=True):
        _loss_backward(steps, batch, next_q, scratch)
    return 1e3 * (time.perf_counter() - tic) / K


def matmul_ms(learner: Learner, buffer: Any, reps: int = 4) -> float | None:
    """The matrix products alone of one lean MLP update (ms, best of ``reps`` runs of K): per
    minibatch the online forward's ``addmm`` per layer, the backward's weight product per layer
    and input product per layer but the first, and a 1/K share of the target forward over all K
    minibatches; on operands of the same shapes. None for a CNN."""
    steps = lean.LeanSteps.of(learner, buffer)
    if steps is None or steps.by_hand is None:
        return None
    layers = [extra for fn, extra in steps.body if fn is torch._C._nn.linear]
    with torch.no_grad():
        ws = [(w.detach().clone(), b.detach().clone()) for w, b, *_ in layers]
        x = torch.rand(BATCH * K, ws[0][0].shape[1])
        acts = [x[:BATCH]] + [torch.rand(BATCH, w.shape[0]) for w, _ in ws]
        best = float("inf")
        for _ in range(reps):
            tic = time.perf_counter()
            h = x
            for w, b in ws:  # the target forward, once per K
                h = torch.addmm(b, h, w.t())
            for _ in range(K):
                for (w, b), a in zip(ws, acts, strict=False):
                    torch.addmm(b, a, w.t())
                for j, (w, _) in enumerate(ws):
                    d = acts[j + 1]
                    torch.mm(d.t(), acts[j])
                    if j:
                        torch.mm(d, w)
            best = min(best, time.perf_counter() - tic)
    return 1e3 * best / K


def net_setup(name: str) -> tuple[TrainConfig, Any, Any]:
    """The config, the filled replay buffer and a fresh Q actor of network ``name`` (of NETS)."""
    arch, hidden = NETS[name]
    cfg = TrainConfig(env="stacking", blocks=2, steps=8192, n_envs=64, buffer_size=200_000,
                      arch=arch, hidden=hidden, logger="none").resolved()
    torch.manual_seed(0)
    buffer, shape, n_actions = filled_buffer(cfg, cfg.steps or 0)
    actor = make_qvalue_actor(shape, n_actions, arch=arch, hidden=hidden)  # type: ignore[arg-type]
    return cfg, buffer, actor


def bench_net(name: str, rounds: int, parts: bool) -> dict[str, Any]:
    arch, hidden = NETS[name]
    cfg, buffer, actor = net_setup(name)
    old, new = Learner(actor, cfg, lean=False), Learner(copy.deepcopy(actor), cfg)
    assert lean.LeanSteps.of(new, buffer) is not None, "the lean path does not run"
    times: dict[str, list[float]] = {"old": [], "lean": []}
    split: list[dict[str, float]] = []
    floors: list[float] = []
    matmuls: list[float] = []
    old.learn(buffer, BATCH, K), new.learn(buffer, BATCH, K)  # warm-up; Adam's state set up
    for _ in range(rounds):
        times["old"].append(per_update_ms(old, buffer))
        times["lean"].append(per_update_ms(new, buffer))
        if parts:
            split.append(parts_ms(new, buffer))
            floors.append(floor_ms(new, buffer))
            if (mm := matmul_ms(new, buffer)) is not None:
                matmuls.append(mm)
    row: dict[str, Any] = {"net": name, "arch": arch, "hidden": hidden, "batch": BATCH, "k": K,
                           "rounds": rounds, "transitions": len(buffer)}
    for path, ts in times.items():
        row[f"{path}_ms_median"] = statistics.median(ts)
        row[f"{path}_ms_best"] = min(ts)
    row["ratio_median"] = row["lean_ms_median"] / row["old_ms_median"]
    row["ratio_best"] = row["lean_ms_best"] / row["old_ms_best"]
    if parts:
        row["lean_parts_ms_median"] = {k: statistics.median(s[k] for s in split) for k in split[0]}
        row["floor_ms_median"] = statistics.median(floors)
        if matmuls:
            row["matmul_ms_median"] = statistics.median(matmuls)
    return row


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=40, help="alternating rounds of K updates per path")
    p.add_argument("--nets", default="mlp64,mlp256,cnn", help=f"comma-separated of {','.join(NETS)}")
    p.add_argument("--parts", action="store_true", help="also time the lean update's parts and the floor")
    args = p.parse_args()
    nets = args.nets.split(",")
    if unknown := [n for n in nets if n not in NETS]:
        p.error(f"--nets: unknown {unknown}; expected some of {list(NETS)}")
    set_threads(1)
    rows = []
    for name in nets:
        rounds = args.rounds if name != "cnn" else max(3, args.rounds // 8)  # ~40 ms per update
        rows.append(bench_net(name, rounds, args.parts))
    print(f"{'net':<8} {'old ms':>8} {'lean ms':>8} {'lean/old':>9} {'best old':>9} {'best lean':>10}")
    for r in rows:
        print(f"{r['net']:<8} {r['old_ms_median']:>8.3f} {r['lean_ms_median']:>8.3f} "
              f"{r['ratio_median']:>9.2f} {r['old_ms_best']:>9.3f} {r['lean_ms_best']:>10.3f}")
    for r in rows:
        if "lean_parts_ms_median" in r:
            parts = ", ".join(f"{k} {v:.3f}" for k, v in r["lean_parts_ms_median"].items())
            print(f"{r['net']} lean parts (ms per update, medians): {parts}; "
                  f"floor (draw + forward + backward only) {r['floor_ms_median']:.3f}"
                  + (f"; its matrix products alone {r['matmul_ms_median']:.3f}"
                     if "matmul_ms_median" in r else ""))
    payload = {"bench": "learner", "threads": 1, "batch": BATCH, "updates_per_draw": K,
               "rows": rows, "provenance": provenance(cells=False),
               "note": "ms per learner update (its share of one k x 128 replay draw, loss forward, "
                       "backward, clip, Adam, target update); old = Learner(lean=False), the path "
                       "before issue 37; both paths alternate round by round on the same buffer; "
                       "median and best of the rounds"}
    atomic_write_text(OUT, json.dumps(payload, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
