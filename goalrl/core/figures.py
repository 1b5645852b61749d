"""Figures: matplotlib without a display, PNGs written atomically, and the one learning-curve plot.

``pyplot()`` gives ``matplotlib.pyplot`` on the Agg backend (imported on first use, never at module
level). ``png_bytes(fig)`` renders and closes a figure; ``save_png(fig, path)`` writes it through
``goalrl.core.io`` (a reader never sees half a file). ``plot_learning_curve`` draws the metrics of a
training history, one panel per ``Panel``: the RL trainer (success / overlap ratio per env step)
and the vision trainer (loss; train / test accuracy per epoch) both use it.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from goalrl.core.io import atomic_write_bytes


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the non-interactive Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def png_bytes(fig: Any, **savefig: Any) -> bytes:
    """The PNG of ``fig`` (``savefig`` keywords passed on, e.g. dpi, bbox_inches); closes it."""
    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", **savefig)
    finally:
        pyplot().close(fig)
    return buf.getvalue()


def save_png(fig: Any, path: Path | str, **savefig: Any) -> Path:
    """Write ``fig`` as a PNG to ``path`` atomically and close it; return the path."""
    out = Path(path)
    atomic_write_bytes(out, png_bytes(fig, **savefig))
    return out


@dataclass(frozen=True)
class Panel:
    """One axes of a learning curve: ``curves`` maps a history key to its legend label.

    A curve is drawn through the rows where its key holds a value (not None); a curve with fewer
    points than the history (e.g. evaluated every few epochs) is drawn with markers.
    """

    curves: Mapping[str, str]
    ylabel: str = ""
    ylim: tuple[float, float] | None = None
    legend: str = "best"  # matplotlib legend location


@dataclass(frozen=True)
class CurveStyle:
    """Size and layout of a learning-curve figure."""

    width: float = 6.0  # inches per panel
    height: float = 3.5  # inches
    dpi: int = 100
    title_size: float | None = None  # fontsize of the title (None: matplotlib's default)
    savefig: dict[str, Any] = field(default_factory=dict)  # e.g. {"bbox_inches": "tight"}


def plot_learning_curve(
    history: Sequence[Mapping[str, Any]],
    path: Path | str,
    *,
    title: str,
    panels: Sequence[Panel],
    x: str = "steps",
    xlabel: str = "training steps",
    style: CurveStyle | None = None,
) -> Path:
    """Write a PNG of ``history`` (one dict per evaluation): ``panels`` side by side against ``x``."""
    style = style or CurveStyle()
    plt = pyplot()
    fig, axes = plt.subplots(1, len(panels), figsize=(style.width * len(panels), style.height),
                             dpi=style.dpi, squeeze=False)
    for ax, panel in zip(axes[0], panels, strict=True):
        _draw_panel(ax, history, panel, x, xlabel)
    if len(panels) == 1:  # the title over the axes, laid out tight
        axes[0][0].set_title(title, fontsize=style.title_size)
        fig.tight_layout()
    else:  # one title over all panels (pass bbox_inches="tight" to crop)
        fig.suptitle(title, fontsize=style.title_size)
    return save_png(fig, path, **style.savefig)


def _draw_panel(ax: Any, history: Sequence[Mapping[str, Any]], panel: Panel, x: str,
                xlabel: str) -> None:
    for key, label in panel.curves.items():
        rows = [r for r in history if r.get(key) is not None]
        if rows:
            marker = "o-" if len(rows) < len(history) else "-"
            ax.plot([r[x] for r in rows], [r[key] for r in rows], marker, label=label)
    ax.set(xlabel=xlabel, ylabel=panel.ylabel)
    if panel.ylim is not None:
        ax.set_ylim(*panel.ylim)
    ax.grid(alpha=0.3)
    ax.legend(loc=panel.legend)
