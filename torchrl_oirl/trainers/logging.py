"""Loggers: TorchRL's CSV logger by default, W&B on request, never crashing a run."""
from __future__ import annotations

import os
import uuid
import warnings
from pathlib import Path
from typing import Any

from torchrl.record.loggers import CSVLogger, Logger

__all__ = ["make_logger"]


def make_logger(
    kind: str,
    run_dir: str | os.PathLike,
    exp_name: str,
    *,
    project: str = "torchrl-oirl",
    run_id: str | None = None,
    config: dict[str, Any] | None = None,
) -> tuple[Logger | None, str]:
    """Build a TorchRL logger; returns ``(logger, run_id)``.

    ``kind``: ``"csv"`` (default, under ``run_dir/exp_name``), ``"wandb"`` or ``"none"``.
    W&B runs offline when there is no API key (``WANDB_API_KEY`` or a netrc login) or
    when ``WANDB_MODE=offline``; if W&B cannot start at all the run falls back to CSV
    with a warning. Passing the ``run_id`` of a previous run resumes that run.
    """
    run_dir = Path(run_dir)
    run_id = run_id or uuid.uuid4().hex[:8]
    if kind in ("none", "", None):
        return None, run_id
    if kind == "csv":
        return CSVLogger(exp_name, log_dir=str(run_dir)), run_id
    if kind != "wandb":
        raise ValueError(f"Unknown logger {kind!r}; choose 'csv', 'wandb' or 'none'.")
    offline = os.environ.get("WANDB_MODE") in ("offline", "dryrun") or not _wandb_has_credentials()
    if offline:
        os.environ["WANDB_MODE"] = "offline"
    try:
        from torchrl.record.loggers.wandb import WandbLogger

        logger = WandbLogger(
            exp_name=exp_name,
            offline=offline,
            save_dir=str(run_dir),
            id=run_id,
            project=project,
            config=config or {},
            log_env_packages=False,
            settings=_wandb_settings(),
        )
        return logger, run_id
    except Exception as err:  # no network, bad key, broken install: keep training
        warnings.warn(f"W&B could not start ({type(err).__name__}: {err}); logging to CSV instead.")
        return CSVLogger(exp_name, log_dir=str(run_dir)), run_id


def _wandb_has_credentials() -> bool:
    if os.environ.get("WANDB_API_KEY"):
        return True
    netrc = Path.home() / ".netrc"
    return netrc.is_file() and "api.wandb.ai" in netrc.read_text(errors="ignore")


def _wandb_settings():
    import wandb

    # short timeouts so an unreachable server cannot stall a run
    return wandb.Settings(init_timeout=30, silent=True)
