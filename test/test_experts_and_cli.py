"""Experts (round trip, unsafe files, wrong env, the bundled ones), the dataclass CLI, the sweep YAMLs."""
from __future__ import annotations

import dataclasses
import importlib.util
import json
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import pytest
import torch
import yaml

from torchrl_oirl.cli import config_fields, parse_config, save_config
from torchrl_oirl.experts import bundled_experts, expert_path, load_expert, save_expert
from torchrl_oirl.runs import build_policy, make_training_env
from torchrl_oirl.trainers import evaluate_policy

ROOT = Path(__file__).resolve().parents[1]
RECIPES = sorted((ROOT / "recipes").glob("*.py"))
SWEEPS = sorted((ROOT / "recipes" / "sweeps").glob("*.yaml"))


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCHRL_OIRL_CACHE", str(tmp_path / "cache"))


def _recipe_module(path: Path):
    spec = importlib.util.spec_from_file_location(f"recipe_{path.stem}", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses resolve string annotations through sys.modules
    spec.loader.exec_module(mod)
    return mod


def _recipe_config(path: Path):
    """The recipe's config dataclass (the one dataclass the recipe defines)."""
    mod = _recipe_module(path)
    classes = [v for v in vars(mod).values()
               if isinstance(v, type) and dataclasses.is_dataclass(v) and v.__module__ == mod.__name__]
    assert len(classes) == 1, f"{path.name} should define exactly one config dataclass, found {classes}"
    return mod, classes[0]


# ---------------------------------------------------------------- experts


def _actor(env_name, k, **env_kw):
    env = make_training_env(env_name, k, num_envs=2, seed=0, **env_kw)
    actor, _, arch = build_policy(env, k, env_name)
    return env, actor, arch


@pytest.mark.parametrize("k", [1, 2])
def test_expert_round_trip(tmp_path, k):
    env, actor, arch = _actor("GridWorld", k)
    for p in actor.parameters():  # move off the init so the check means something
        p.data.normal_()
    path = save_expert(tmp_path / "sub" / "e.pt", actor, env_name="GridWorld", arch=arch,
                       metadata={"seed": 3, "final_return_mean": 1.5})
    assert path.is_file() and path.with_suffix(".json").is_file()
    loaded, meta = load_expert(path, env, env_name="GridWorld")
    assert meta == {"env": "GridWorld", "seed": 3, "final_return_mean": 1.5}
    assert loaded.num_options == k and not loaded.training
    for (n, a), (_, b) in zip(actor.state_dict().items(), loaded.state_dict().items()):
        assert torch.equal(a, b), n
    td = env.reset()
    torch.manual_seed(1)
    a1 = actor(td.clone())["action"]
    torch.manual_seed(1)
    a2 = loaded(td.clone())["action"]
    assert torch.equal(a1, a2)


class _Payload:
    """Pickles to a call of os.makedirs(marker): what a malicious 'expert' would run on load."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.makedirs, (self.marker,))


def test_loading_refuses_an_arbitrary_pickle(tmp_path):
    env, actor, arch = _actor("GridWorld", 1)
    marker = tmp_path / "pwned"
    evil = tmp_path / "evil.pt"
    state = {k: v for k, v in actor.state_dict().items()}
    torch.save({"format": 1, "env": "GridWorld", "num_options": 1, "arch": arch, "actor": state,
                "extra": _Payload(marker)}, evil)
    with pytest.raises(ValueError, match="not safely loadable"):
        load_expert(evil, env)
    assert not marker.exists()  # the payload never ran
    # the same payload as the whole file
    torch.save(_Payload(marker), evil)
    with pytest.raises(ValueError, match="not safely loadable"):
        load_expert(evil, env)
    assert not marker.exists()


def test_loading_refuses_corrupt_or_foreign_files(tmp_path):
    env, actor, arch = _actor("GridWorld", 1)
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"\x00not a torch file")
    with pytest.raises(ValueError, match="corrupt"):
        load_expert(bad, env)
    torch.save({"weights": torch.zeros(3)}, bad)  # loadable, but not an expert
    with pytest.raises(ValueError, match="not a torchrl-oirl expert"):
        load_expert(bad, env)
    good = save_expert(tmp_path / "good.pt", actor, env_name="GridWorld", arch=arch, metadata={})
    good.write_bytes(good.read_bytes()[:200])  # truncated
    with pytest.raises(ValueError, match="corrupt"):
        load_expert(good, env)


def test_loading_refuses_a_wrong_env(tmp_path):
    env, actor, arch = _actor("GridWorld", 1)
    path = save_expert(tmp_path / "e.pt", actor, env_name="GridWorld", arch=arch, metadata={})
    with pytest.raises(ValueError, match="trained on 'GridWorld', not on 'LavaCrossing-M'"):
        load_expert(path, env, env_name="LavaCrossing-M")
    bigger = make_training_env("GridWorld", 1, num_envs=1, height=5, width=5)  # 25-dim observations
    with pytest.raises(ValueError, match="does not fit"):
        load_expert(path, bigger, env_name="GridWorld")


def test_expert_path_errors_list_the_bundled_ones(tmp_path):
    with pytest.raises(FileNotFoundError, match="bundled: .*LavaCrossing-M"):
        expert_path("NoSuchEnv")
    with pytest.raises(FileNotFoundError):
        expert_path(tmp_path / "missing.pt")


@pytest.mark.parametrize("name", ["LavaCrossing-M", "FlowerMaze-R"])
def test_bundled_minigrid_experts_solve_their_maze(name):
    assert name in bundled_experts()
    path = expert_path(name)
    assert path.stat().st_size < 200_000  # tens of KB: package data, not a model zoo
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["env"] == name and meta["command"].startswith("python recipes/train_expert.py")
    assert f"--env {name}" in meta["command"] and "seed" in meta and meta["commit"]
    assert meta["final_return_mean"] > 0.9
    env = make_training_env(name, 1, num_envs=4, seed=123)
    actor, _ = load_expert(name, env, env_name=name)
    res = evaluate_policy(env, actor, 4, deterministic=True)
    assert res["returns"].min() > 0.8


# ---------------------------------------------------------------- CLI


@dataclass
class _Cfg:
    """Every field type the recipes use."""

    count: int = field(default=3, metadata={"help": "an int"})
    rate: float = field(default=0.5, metadata={"help": "a float"})
    name: str = field(default="a", metadata={"help": "a string"})
    flag: bool = field(default=True, metadata={"help": "a bool"})
    ks: tuple[int, ...] = field(default=(1, 2), metadata={"help": "ints"})
    envs: tuple[str, ...] = field(default=("Ant",), metadata={"help": "strings"})
    limit: Optional[int] = field(default=None, metadata={"help": "optional int"})

    def validate(self):
        if self.count < 0:
            raise ValueError("count must be >= 0")


_PRESETS = {"big": {"count": 100, "ks": (4,)}, "broken": {"nope": 1}}


def _parse(argv, **kw):
    return parse_config(_Cfg, argv, presets=_PRESETS, quiet=True, **kw)


def test_cli_defaults_and_every_field_type():
    assert _parse([]) == _Cfg()
    cfg = _parse(["--count", "7", "--rate", "1e-3", "--name", "x y", "--flag", "false", "--ks", "1", "2", "4",
                  "--envs", "Ant", "BigAnt", "--limit", "5"])
    assert cfg == _Cfg(count=7, rate=1e-3, name="x y", flag=False, ks=(1, 2, 4), envs=("Ant", "BigAnt"), limit=5)
    assert isinstance(cfg.ks, tuple) and isinstance(cfg.rate, float)
    for text, value in [("yes", True), ("1", True), ("on", True), ("no", False), ("0", False), ("OFF", False)]:
        assert _parse(["--flag", text]).flag is value
    assert _parse(["--ks=3"]).ks == (3,)  # the --name=value form W&B sweeps pass


@dataclass
class _NewUnion:
    limit: int | None = None


def test_cli_pep604_optional():
    assert parse_config(_NewUnion, ["--limit", "5"], quiet=True).limit == 5


def test_cli_presets():
    assert _parse(["--preset", "big"]) == _Cfg(count=100, ks=(4,))
    assert _parse(["--preset", "big", "--count", "5"]).count == 5  # flags override the preset
    with pytest.raises(SystemExit):
        _parse(["--preset", "nope"])
    with pytest.raises(ValueError, match="unknown fields"):
        _parse(["--preset", "broken"])


@pytest.mark.parametrize("argv", [["--count", "x"], ["--count", "1.5"], ["--rate", "fast"], ["--flag", "maybe"],
                                  ["--ks", "1", "two"], ["--ks"], ["--unknown", "1"], ["--count", "-1"]])
def test_cli_bad_values_exit_with_usage_error(argv, capsys):
    with pytest.raises(SystemExit) as err:
        _parse(argv)
    assert err.value.code == 2
    assert "error" in capsys.readouterr().err


def test_cli_prints_and_saves_config(tmp_path, capsys):
    cfg = parse_config(_Cfg, ["--preset", "big"], presets=_PRESETS)
    out = capsys.readouterr().out
    assert "_Cfg (preset big)" in out and "count" in out and "100" in out
    save_config(cfg, tmp_path / "d" / "config.json")
    assert json.loads((tmp_path / "d" / "config.json").read_text())["ks"] == [4]


def test_cli_help_shows_field_help(capsys):
    with pytest.raises(SystemExit):
        _parse(["--help"])
    out = capsys.readouterr().out
    assert "--count" in out and "an int" in out and "--ks" in out


@pytest.mark.parametrize("path", RECIPES, ids=lambda p: p.stem)
def test_recipe_configs_are_documented_and_presets_valid(path):
    mod, cls = _recipe_config(path)
    assert cls.__doc__ and all(f.metadata.get("help") for f in dataclasses.fields(cls)), cls.__name__
    parse_config(cls, [], quiet=True)
    presets = getattr(mod, "PRESETS", {})
    if path.stem != "train_expert":
        assert {"paper", "smoke"} <= set(presets), path.name
    for name in presets:
        parse_config(cls, ["--preset", name], presets=presets, quiet=True)


@pytest.mark.parametrize("name", ["oirl_minigrid", "oirl_ant_hierarchical", "oirl_locomotion", "oirl_ant"])
def test_oirl_recipes_have_the_shared_training_fields(name):
    from torchrl_oirl.runs.transfer import TRAIN_FIELDS

    _, cls = _recipe_config(ROOT / "recipes" / f"{name}.py")
    assert set(TRAIN_FIELDS) <= set(config_fields(cls)), set(TRAIN_FIELDS) - set(config_fields(cls))


# ---------------------------------------------------------------- sweeps


def test_there_are_sweeps():
    assert {p.name for p in SWEEPS} >= {"oirl_ant.yaml", "oirl_minigrid.yaml"}


@pytest.mark.parametrize("path", SWEEPS, ids=lambda p: p.stem)
def test_sweep_yaml_references_real_config_fields(path):
    from wandb.sdk.launch.sweeps.utils import create_sweep_command_args

    sweep = yaml.safe_load(path.read_text())
    assert sweep["method"] in ("grid", "random", "bayes")
    if sweep["method"] == "bayes":
        assert sweep["metric"]["name"] and sweep["metric"]["goal"] in ("maximize", "minimize")
    program = ROOT / sweep["program"]
    assert program.is_file(), program
    command = sweep["command"]
    assert "${args}" in command
    if "${program}" in command:  # [${env}, ${interpreter}, ${program}, --logger, wandb, ${args}]
        i = command.index("--logger")
        assert command[i + 1] == "wandb"
    else:  # through a shell: [/bin/sh, -c, "exec python <program> --logger wandb ... \"$@\"", name, ${args}]
        assert command[0].endswith("sh") and command[1] == "-c"
        script = command[2]
        assert sweep["program"] in script and "--logger wandb" in script and '"$@"' in script
        assert command.index("${args}") == 4  # after $0
    mod, cls = _recipe_config(program)
    fields = config_fields(cls)
    params = sweep["parameters"]
    assert params
    for name, spec in params.items():
        assert name.replace("-", "_") in fields, f"{path.name}: {name!r} is not a field of {cls.__name__}"
        assert {"value", "values", "min", "distribution"} & set(spec), name
    # the exact command line W&B builds (`--name=value` per parameter) parses into the config
    def pick(spec):
        if "value" in spec:
            return spec["value"]
        if "values" in spec:
            return spec["values"][-1]
        return spec["min"]

    args = create_sweep_command_args({"args": {n: {"value": pick(s)} for n, s in params.items()}})["args"]
    cfg = parse_config(cls, ["--logger", "wandb", *args], presets=getattr(mod, "PRESETS", None), quiet=True)
    assert cfg.logger == "wandb"
    for name, spec in params.items():
        got = getattr(cfg, name.replace("-", "_"))
        want = pick(spec)
        assert (got == (want,) if isinstance(got, tuple) else got == want), (name, got, want)
