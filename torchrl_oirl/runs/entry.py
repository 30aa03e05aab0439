"""A recipe's command-line entry: its config from ``argv``, then its ``run(cfg)``; and the command it was run with."""
from __future__ import annotations

import shlex
import sys
from typing import Any, Callable, Sequence

from torchrl_oirl.runs.experts import MissingExpertError

__all__ = ["run_recipe", "recipe_command"]


def run_recipe(config_cls: type, run: Callable[[Any], dict], argv: Sequence[str] | None = None,
               presets: dict[str, dict] | None = None) -> dict:
    """A recipe's ``main``: parse ``argv`` into ``config_cls`` (with ``presets``), then ``run(cfg)``;
    a missing expert ends the program with its message instead of a traceback."""
    from torchrl_oirl.cli import parse_config

    cfg = parse_config(config_cls, argv, presets=presets)
    try:
        return run(cfg)
    except MissingExpertError as err:
        raise SystemExit(f"error: {err}") from None


def recipe_command() -> str:
    """The command line of this process, as ``python <script> <args>`` (for ``results.json``)."""
    return "python " + " ".join(shlex.quote(a) for a in sys.argv)
