"""Typed dataclass configs as command lines, shared by every recipe.

``parse_config(MyConfig, presets={"paper": {...}})`` turns each field into ``--field``
(type from the annotation, help from ``field(metadata={"help": ...})`` followed by the field's
default, once), adds
``--preset NAME``, validates, prints and returns the config. An unknown flag or field is an
error that names the closest known one.
"""
from __future__ import annotations

import argparse
import dataclasses
import difflib
import json
import types
import typing
from pathlib import Path
from typing import Any, Mapping, Sequence, TypeVar

from torchrl_oirl.data.demos import atomic_file

__all__ = ["parse_config", "save_config", "config_fields", "config_from_dict"]

T = TypeVar("T")


def _bool(text: str) -> bool:
    low = text.lower()
    if low in ("1", "true", "yes", "y", "on"):
        return True
    if low in ("0", "false", "no", "n", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected a boolean (true/false), got {text!r}")


def config_fields(cls) -> dict[str, dataclasses.Field]:
    return {f.name: f for f in dataclasses.fields(cls)}


def _did_you_mean(word: str, choices: Sequence[str]) -> str:
    close = difflib.get_close_matches(word, choices, n=1)
    return f" ({word}: did you mean {close[0]}?)" if close else ""


def _check_fields(cls, values: Mapping[str, Any], what: str) -> None:
    fields = config_fields(cls)
    unknown = sorted(set(values) - set(fields))
    if unknown:
        hints = "".join(_did_you_mean(name, list(fields)) for name in unknown)
        raise ValueError(f"The {what} sets unknown fields of {cls.__name__} {unknown}{hints}: remove or rename "
                         f"them; the fields are: {', '.join(fields)}.")


def config_from_dict(cls: type[T], values: Mapping[str, Any], *, what: str = "config") -> T:
    """``cls(**values)``, refusing unknown fields with a message that names the closest field
    (``what`` says where the values come from, e.g. ``"runs/x/config.json"``), where the dataclass's
    own ``TypeError`` would only say "unexpected keyword argument"."""
    _check_fields(cls, values, what)
    return cls(**values)


def _parser_type(tp):
    origin = typing.get_origin(tp)
    if origin in (tuple, list):
        (inner, *_) = typing.get_args(tp) or (str,)
        return _parser_type(inner)[0], "+"
    if origin is typing.Union or origin is types.UnionType:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return _parser_type(args[0])
    if tp is bool:
        return _bool, None
    if tp in (int, float, str):
        return tp, None
    return str, None


def parse_config(cls: type[T], argv: Sequence[str] | None = None, *, presets: dict[str, dict[str, Any]] | None = None,
                 description: str | None = None, quiet: bool = False) -> T:
    """Build ``cls`` from the command line (``argv=None`` reads ``sys.argv``)."""
    presets = presets or {}
    hints = typing.get_type_hints(cls)
    # the plain formatter: each flag's help states the dataclass default itself (the parser's default is
    # None, "not given", which ArgumentDefaultsHelpFormatter would append a second time)
    parser = argparse.ArgumentParser(description=description or cls.__doc__)
    parser.add_argument("--preset", choices=sorted(presets), default=None,
                        help="named group of settings applied before the other flags (default: none)")
    flags = ["--preset"]
    for name, f in config_fields(cls).items():
        conv, nargs = _parser_type(hints[name])
        default = f.default if f.default is not dataclasses.MISSING else (
            f.default_factory() if f.default_factory is not dataclasses.MISSING else None)
        names = [f"--{name.replace('_', '-')}"] + ([f"--{name}"] if "_" in name else [])
        flags += names
        text = f.metadata.get("help", "")
        if "(default" not in text:  # a help that explains its default itself (e.g. "" = the bundled expert) keeps it
            text = f"{text} (default: {default})"
        parser.add_argument(*names, dest=name, type=conv, nargs=nargs, default=None, help=text)
    args, extra = parser.parse_known_args(argv)
    if extra:
        suggestions = "".join(_did_you_mean(a.split("=", 1)[0], flags) for a in extra if a.startswith("--"))
        parser.error(f"unrecognized arguments: {' '.join(extra)}{suggestions}; --help lists every flag")
    values: dict[str, Any] = {}
    if args.preset:
        _check_fields(cls, presets[args.preset], f"preset {args.preset!r}")
        values.update(presets[args.preset])
    for name in config_fields(cls):
        v = getattr(args, name)
        if v is not None:
            values[name] = tuple(v) if isinstance(v, list) else v
    config = cls(**values)
    validate = getattr(config, "validate", None)
    if validate is not None:
        try:
            validate()
        except ValueError as err:
            parser.error(str(err))
    if not quiet:
        print(f"{cls.__name__}" + (f" (preset {args.preset})" if args.preset else ""))
        for k, v in dataclasses.asdict(config).items():
            print(f"  {k:<24} {v}")
    return config


def save_config(config, path: str | Path) -> None:
    text = json.dumps(dataclasses.asdict(config), indent=2, default=str)
    with atomic_file(path) as tmp:  # two runs sharing a run dir never leave a half-written config.json
        tmp.write_text(text)
