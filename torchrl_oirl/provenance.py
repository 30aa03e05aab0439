"""Which code produced a result: the git commit of the checkout the package runs from.

One helper, so the recipes' results, the benchmarks' JSON and the run records name their code the
same way. Read-only (``git rev-parse`` / ``git status``); outside a git checkout it says ``unknown``.
"""
from __future__ import annotations

import subprocess
from pathlib import Path

__all__ = ["git_commit", "CHECKOUT"]

CHECKOUT = Path(__file__).resolve().parents[1]
"""The directory above the package (the repository root of a source checkout)."""


def git_commit(root: str | Path | None = None, *, mark_dirty: bool = True) -> str:
    """``git rev-parse HEAD`` of ``root`` (default: :data:`CHECKOUT`), with ``-dirty`` appended when
    tracked files have uncommitted changes (``mark_dirty``), or ``"unknown"`` when ``root`` is not a
    git checkout (or git is missing).

    Example:
        >>> sha = git_commit(mark_dirty=False)
        >>> sha == "unknown" or len(sha) == 40
        True
    """
    cwd = CHECKOUT if root is None else Path(root)
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True, text=True,
                             check=True).stdout.strip()
        if not mark_dirty:
            return sha
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=cwd,
                               capture_output=True, text=True, check=True).stdout.strip()
        return sha + ("-dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
