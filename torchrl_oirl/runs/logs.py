"""Sending a recipe's results to the run's logger: final scalars (CSV or W&B), and the table and plots (W&B).

Nothing here raises: a logger failure must not lose a finished run.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

__all__ = ["log_metrics", "log_plots", "log_table"]


def log_metrics(trainer, metrics: dict[str, float]) -> None:
    """Log scalars through the trainer's logger (CSV or W&B) at its last step; never raises."""
    logger = getattr(trainer, "logger", None)
    if logger is None:
        return
    for k, v in metrics.items():
        if math.isfinite(v):
            try:
                logger.log_scalar(k, float(v), step=trainer.frames)
            except Exception as err:  # a logger failure must not lose a finished run
                print(f"      (could not log {k}: {type(err).__name__}: {err})")


def log_plots(paths: Sequence[Path], kind: str) -> None:
    """Send PNGs to the active W&B run when ``kind == "wandb"``; never raises."""
    if kind != "wandb":
        return
    try:
        import wandb

        if wandb.run is not None:
            wandb.run.log({f"plots/{Path(p).stem}": wandb.Image(str(p)) for p in paths if Path(p).is_file()})
    except Exception as err:
        print(f"(plots not sent to W&B: {type(err).__name__}: {err})")


def log_table(table: dict[str, dict[str, str]], columns: Sequence[str], kind: str) -> None:
    """Send the transfer table to the active W&B run as a ``wandb.Table`` when ``kind == "wandb"``; never raises."""
    if kind != "wandb":
        return
    try:
        import wandb

        if wandb.run is not None:
            rows = [[row, *(cells.get(c, "") for c in columns)] for row, cells in table.items()]
            wandb.run.log({"transfer_table": wandb.Table(columns=["method", *columns], data=rows)})
    except Exception as err:
        print(f"(table not sent to W&B: {type(err).__name__}: {err})")
