"""Atomic, safe checkpoints: written to a temp file then renamed; read with ``weights_only=True``."""
from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import torch

__all__ = ["save_checkpoint", "load_checkpoint", "latest_checkpoint", "CheckpointError"]


class CheckpointError(RuntimeError):
    """A checkpoint that is missing, truncated, corrupt or from an incompatible run."""


def save_checkpoint(state: dict[str, Any], path: str | os.PathLike) -> Path:
    """Write ``state`` to ``path`` atomically: a crash mid-write never leaves a half file
    under the final name, and the previous checkpoint survives until the rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(state, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def load_checkpoint(path: str | os.PathLike, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Load a checkpoint without unpickling arbitrary objects (``weights_only=True``)."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"No checkpoint at {path}.")
    try:
        state = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as err:  # truncated zip, bad pickle, disallowed global, ...
        raise CheckpointError(
            f"Checkpoint {path} is corrupt, truncated or contains objects that are not allowed "
            f"to be loaded safely ({type(err).__name__}: {err})."
        ) from err
    if not isinstance(state, dict) or "format" not in state:
        raise CheckpointError(f"{path} is not a torchrl-oirl checkpoint (no 'format' entry).")
    return state


def latest_checkpoint(directory: str | os.PathLike) -> Path | None:
    """The ``latest.pt`` in ``directory`` if present."""
    path = Path(directory) / "latest.pt"
    return path if path.is_file() else None
