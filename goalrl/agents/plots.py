"""Learning-curve plot of a run: test SR (and OR) per epoch."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def plot_learning_curve(history: list[dict[str, Any]], path: Path, *, title: str) -> None:
    """Write a PNG of success rate (and overlap ratio when present) against training steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = [row["steps"] for row in history]
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
    ax.plot(steps, [row["success_rate"] for row in history], label="success rate (SR)")
    if any(row.get("overlap_ratio") is not None for row in history):
        ax.plot(steps, [row["overlap_ratio"] or 0.0 for row in history], label="overlap ratio (OR)")
    ax.set(xlabel="training steps", ylabel="test metric", ylim=(-0.02, 1.02), title=title)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    tmp.replace(path)
