"""Every recipe's ``--help`` states each option's default once (the dataclass default, not argparse's
"not given" ``None`` a second time)."""
import dataclasses
import re
from pathlib import Path

import pytest
from helpers import ROOT, load_recipe

from torchrl_oirl.cli import parse_config

RECIPES = sorted((ROOT / "recipes").glob("*.py"))


def _config_class(path: Path):
    mod = load_recipe(path.stem)
    (cls,) = [v for v in vars(mod).values()
              if isinstance(v, type) and dataclasses.is_dataclass(v) and v.__module__ == mod.__name__]
    return mod, cls


def _option_entries(text: str) -> dict[str, str]:
    """``--flag`` → its help entry (the flag line and its indented continuation lines, joined)."""
    entries: dict[str, list[str]] = {}
    current = None
    for line in text.splitlines():
        if re.match(r"^  -", line):
            current = line.split()[0].rstrip(",")
            entries[current] = [line]
        elif current is not None and line.startswith("    "):
            entries[current].append(line)
        else:
            current = None
    return {flag: " ".join(" ".join(lines).split()) for flag, lines in entries.items()}


@pytest.mark.parametrize("path", RECIPES, ids=lambda p: p.stem)
def test_recipe_help_shows_each_default_once(path, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "100")
    mod, cls = _config_class(path)
    with pytest.raises(SystemExit):
        parse_config(cls, ["--help"], presets=getattr(mod, "PRESETS", None))
    entries = _option_entries(capsys.readouterr().out)
    for f in dataclasses.fields(cls):
        flag = f"--{f.name.replace('_', '-')}"
        assert flag in entries, f"{flag} is missing from {path.name}'s --help"
        count = entries[flag].count("(default")
        assert count == 1, f"{path.name} --help: {flag} states its default {count} times: {entries[flag]!r}"
