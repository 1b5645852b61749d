"""Benchmark: training and inference images/s of the stability CNNs at 64/128/224 px, 1 and 2 threads.

Random inputs (speed does not depend on content). Training = forward + backward + AdamW step at
batch 32; inference = forward in eval mode under no_grad at batch 64. Prints a table and writes
bench/results/vision.json (with peak resident memory).

    python bench/vision.py [--sizes 64,128,224] [--threads 1,2] [--seconds 3]
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import sys
import time
from pathlib import Path

import torch
import torch.nn.functional as F

from goalrl import __version__
from goalrl.core.io import atomic_write_text
from goalrl.core.threads import set_threads
from goalrl.vision.models import MODELS, count_parameters, make_model

OUT = Path("bench/results/vision.json")


def _rate(step, batch: int, seconds: float) -> float:
    """Images/s of ``step()`` run repeatedly for at least ``seconds`` after one warm-up call."""
    step()
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds or n < 2:
        step()
        n += 1
    return n * batch / (time.perf_counter() - start)


def measure(name: str, size: int, threads: int, seconds: float) -> dict:
    """Training and inference images/s of model ``name`` at ``size`` px on ``threads`` threads."""
    set_threads(threads)
    torch.manual_seed(0)
    model = make_model(name)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    xb, yb = torch.rand(32, 3, size, size), torch.randint(0, 2, (32,))
    xi = torch.rand(64, 3, size, size)

    def train_step() -> None:
        model.train()
        loss = F.cross_entropy(model(xb), yb)
        opt.zero_grad()
        loss.backward()
        opt.step()

    def infer_step() -> None:
        model.eval()
        with torch.no_grad():
            model(xi)

    return {
        "model": name, "image_size": size, "threads": threads,
        "parameters": count_parameters(model),
        "train_img_per_s": round(_rate(train_step, 32, seconds), 1),
        "infer_img_per_s": round(_rate(infer_step, 64, seconds), 1),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", default="64,128,224")
    p.add_argument("--threads", default="1,2")
    p.add_argument("--seconds", type=float, default=3.0, help="time per measurement")
    p.add_argument("--out", type=Path, default=OUT)
    args = p.parse_args(argv)
    rows = []
    print(f"{'model':<7} {'px':>4} {'thr':>3} {'params':>8} {'train img/s':>12} {'infer img/s':>12}")
    for name in sorted(MODELS):
        for size in [int(s) for s in args.sizes.split(",")]:
            for threads in [int(t) for t in args.threads.split(",")]:
                r = measure(name, size, threads, args.seconds)
                rows.append(r)
                print(f"{name:<7} {size:>4} {threads:>3} {r['parameters']:>8} "
                      f"{r['train_img_per_s']:>12.1f} {r['infer_img_per_s']:>12.1f}")
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    payload = {"rows": rows, "peak_rss_mb": round(peak_mb, 1), "goalrl_version": __version__,
               "torch": torch.__version__, "platform": platform.platform(),
               "note": "shared 2-core machine: other jobs ran at the same time"}
    atomic_write_text(args.out, json.dumps(payload, indent=2))
    print(f"peak RSS {peak_mb:.0f} MB; wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
