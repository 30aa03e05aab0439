"""The rows of a result table: each method's name, recursion depth and run dir, and the reference rows."""
from __future__ import annotations

from pathlib import Path

__all__ = ["EXPERT_ROW", "GROUND_TRUTH_ROW", "method_depth", "method_name", "method_run_dir"]

EXPERT_ROW = "Expert (source policy)"
GROUND_TRUTH_ROW = "Ground truth (PPO on target)"


def method_depth(cfg, num_options: int) -> int:
    """Recursion depth a method trains with: ``cfg.airl_depth`` for the AIRL row (K = 1; the paper's
    baseline is primitive AIRL, depth 0), ``cfg.depth`` for the oIRL rows."""
    return cfg.airl_depth if num_options == 1 else cfg.depth


def method_name(num_options: int, depth: int) -> str:
    """Row name of a method, saying its depth: ``AIRL (K=1, depth 0)`` or ``oIRL (K=k, depth d)``.

    >>> method_name(1, 0), method_name(4, 1)
    ('AIRL (K=1, depth 0)', 'oIRL (K=4, depth 1)')
    """
    return f"AIRL (K=1, depth {depth})" if num_options == 1 else f"oIRL (K={num_options}, depth {depth})"


def method_run_dir(root: str | Path, num_options: int, depth: int) -> Path:
    """Where one method's training run lives (its depth is part of the name, so runs of different
    depths never resume each other)."""
    return Path(root) / f"K{num_options}-depth{depth}"
