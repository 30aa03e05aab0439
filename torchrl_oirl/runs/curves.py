"""Learning curves from trainer histories: per-run points, mean ± std over seeds, panel plots."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

__all__ = ["learning_curve", "mean_curve", "plot_curve_panels"]


def learning_curve(history: Sequence[dict], key: str) -> list[tuple[float, float]]:
    """``(frames, value)`` points of ``key`` in a trainer history (entries without it are skipped)."""
    return [(float(h["frames"]), float(h[key])) for h in history
            if key in h and "frames" in h and math.isfinite(h[key])]


def mean_curve(histories: Sequence[Sequence[dict]], key: str) -> dict[str, list[float]]:
    """Mean and std over runs (seeds) of ``key``: each run is interpolated onto the frames of all
    runs within the range every run covers. Returns ``{"frames", "mean", "std", "runs"}``
    (empty lists when no run logged ``key``)."""
    curves = [c for c in (learning_curve(h, key) for h in histories) if c]
    if not curves:
        return {"frames": [], "mean": [], "std": [], "runs": 0}
    lo = max(c[0][0] for c in curves)
    hi = min(c[-1][0] for c in curves)
    grid = np.array(sorted({x for c in curves for x, _ in c if lo <= x <= hi}) or [hi])
    ys = np.stack([np.interp(grid, [x for x, _ in c], [y for _, y in c]) for c in curves])
    return {"frames": grid.tolist(), "mean": ys.mean(0).tolist(), "std": ys.std(0).tolist(), "runs": len(curves)}


def plot_curve_panels(path: str | Path, panels: dict[str, dict[str, dict]], ylabel: str, title: str = "",
                      references: dict[str, dict[str, float]] | None = None) -> None:
    """One subplot per panel (e.g. env), one line per method with a ±std band (``mean_curve``
    dicts), and dashed horizontal ``references`` (e.g. the expert's return)."""
    from torchrl_oirl.runs.report import _plt

    plt = _plt()
    n = max(len(panels), 1)
    fig, axes = plt.subplots(1, n, figsize=(4.5 * n, 3.6), squeeze=False)
    for ax, (panel, methods) in zip(axes[0], panels.items()):
        for name, c in methods.items():
            if not c["frames"]:
                continue
            x, m, s = np.array(c["frames"]), np.array(c["mean"]), np.array(c["std"])
            (line,) = ax.plot(x, m, label=name, marker="o" if len(x) < 20 else None)
            ax.fill_between(x, m - s, m + s, color=line.get_color(), alpha=0.2)
        for label, y in (references or {}).get(panel, {}).items():
            ax.axhline(y, linestyle="--", color="k", alpha=0.6, label=label)
        ax.set_title(panel)
        ax.set_xlabel("environment steps")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0, 0].set_ylabel(ylabel)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
