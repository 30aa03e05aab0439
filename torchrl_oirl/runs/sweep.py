"""Run dirs under a W&B sweep agent: one per sweep run, so that runs never resume each other."""
from __future__ import annotations

import os
from pathlib import Path

__all__ = ["sweep_run_dir"]


def sweep_run_dir(run_dir: str | Path) -> Path:
    """``run_dir``, or ``run_dir/sweep-<id>/<run id>`` under a W&B sweep agent (``WANDB_SWEEP_ID``
    and ``WANDB_RUN_ID`` set), so that the runs of a sweep never resume each other's checkpoints
    (an agent retrying a run id resumes that run)."""
    sweep, run = os.environ.get("WANDB_SWEEP_ID"), os.environ.get("WANDB_RUN_ID")
    if sweep and run:
        return Path(run_dir) / f"sweep-{sweep}" / run
    return Path(run_dir)
