"""The paper-budget policies shipped with the package, and the table the main job prints of them.

``benchmarks/paper_tables.py`` trains the gait table's runs at the paper's budget (500 iterations of 2,048
steps; ground truth: PPO 2M steps on each target) and bundles each finished run's final policy as
``torchrl_oirl/paper_policies/<source>/<run>.pt`` with its ``.json`` (method, seed, frames, the envs it is
evaluated on, command, commit and the run's own evaluation) — written by :func:`save_paper_policy`, the
experts' format (:func:`~torchrl_oirl.experts.save_expert`, loaded with ``weights_only=True``); the oIRL/AIRL
runs' learned reward (the per-option discriminator: g_ω, h_ω) beside it as ``<source>/rewards/<run>.pt``, for
reward transfer (:func:`load_paper_reward`, then :func:`~torchrl_oirl.runs.oirl.train_on_learned_reward`).

``recipes/oirl_ant.py`` evaluates every bundled policy of its source env on the source and target bodies in
the same run (:func:`paper_policy_rows`) and prints them beside its own small-budget rows, so one command
shows the paper's table as far as it has been reproduced.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Sequence

import torch

from torchrl_oirl.data.demos import atomic_file
from torchrl_oirl.experts import load_expert, save_expert
from torchrl_oirl.runs.common import make_training_env
from torchrl_oirl.runs.methods import GROUND_TRUTH_ROW
from torchrl_oirl.runs.oirl import evaluate_on, make_discriminator

__all__ = ["PAPER_POLICY_DIR", "save_paper_policy", "bundled_paper_policies", "load_paper_policy",
           "load_paper_reward", "reward_path", "paper_policy_rows"]

PAPER_POLICY_DIR = Path(__file__).resolve().parent.parent / "paper_policies"
"""``<source env>/<run>.pt`` + ``.json`` per bundled policy (package data)."""

_REQUIRED = ("method", "row", "seed", "frames", "evaluate_on")


def reward_path(policy_path: str | Path) -> Path:
    """Where the learned reward of the bundled policy ``policy_path`` lies: ``rewards/<name>.pt`` beside it."""
    policy_path = Path(policy_path)
    return policy_path.parent / "rewards" / policy_path.name


def save_paper_policy(path: str | Path, actor, *, env_name: str, arch: dict[str, Any], row: str, method: str,
                      seed: int, frames: int, evaluate_on: Sequence[str], metadata: dict[str, Any],
                      discriminator=None) -> Path:
    """Bundle one finished run's ``actor`` (trained on ``env_name``) at ``path``: ``row`` is its table row's
    name (e.g. ``AIRL (K=1, depth 0)``), ``evaluate_on`` the envs the main job runs it on; with ``discriminator``
    (an oIRL/AIRL run's) also its learned reward at :func:`reward_path`."""
    meta = {**metadata, "row": row, "method": method, "seed": int(seed), "frames": int(frames),
            "evaluate_on": list(evaluate_on), "reward": discriminator is not None}
    if discriminator is not None:  # first: a policy whose metadata says "reward" always has it
        target = reward_path(path)
        target.parent.mkdir(parents=True, exist_ok=True)
        with atomic_file(target) as tmp:
            torch.save({"env": env_name, "num_options": actor.num_options,
                        "discriminator": {k: v.detach().cpu().clone() for k, v in discriminator.state_dict().items()}},
                       tmp)
    return save_expert(path, actor, env_name=env_name, arch=arch, metadata=meta)


def bundled_paper_policies(source_env: str, directory: str | Path | None = None) -> list[tuple[Path, dict]]:
    """``(path, metadata)`` of each policy bundled for ``source_env``'s table (under ``directory``, default
    :data:`PAPER_POLICY_DIR`), ordered by file name. A ``.pt`` without a readable ``.json`` (or missing one of
    its fields) is an error naming the file."""
    out = []
    for path in sorted((Path(directory or PAPER_POLICY_DIR) / source_env).glob("*.pt")):
        meta_path = path.with_suffix(".json")
        try:
            meta = json.loads(meta_path.read_text())
        except (OSError, ValueError) as err:
            raise ValueError(f"bundled paper policy {path} has no readable metadata {meta_path} ({err}); "
                             f"re-bundle it (benchmarks/paper_tables.py --bundle) or delete both files.") from err
        missing = [k for k in _REQUIRED if k not in meta]
        if missing:
            raise ValueError(f"bundled paper policy metadata {meta_path} lacks {missing}; re-bundle it "
                             f"(benchmarks/paper_tables.py --bundle) or delete {path} and its .json.")
        out.append((path, meta))
    return out


def _load_policy(path: str | Path):
    """``(actor, env, env name)``: a bundled policy rebuilt on (a one-env copy of) the env it was trained on."""
    blob = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(blob, dict) or "env" not in blob or "num_options" not in blob:
        raise ValueError(f"{path} is not a bundled policy (save_paper_policy writes them); re-bundle it "
                         f"(benchmarks/paper_tables.py --bundle).")
    env = make_training_env(blob["env"], blob["num_options"], num_envs=1)
    actor, _ = load_expert(path, env, env_name=blob["env"])
    return actor, env, blob["env"]


def load_paper_policy(path: str | Path):
    """The :class:`~torchrl_oirl.modules.OptionActor` of a bundled policy, rebuilt on the env it was trained on."""
    return _load_policy(path)[0]


def load_paper_reward(path: str | Path):
    """``(actor, discriminator)`` of the bundled oIRL/AIRL policy ``path``: the policy (its option selector
    weighs the per-option rewards) and its learned reward, rebuilt on the env it was trained on — what
    :func:`~torchrl_oirl.runs.oirl.train_on_learned_reward` takes for reward transfer."""
    target = reward_path(path)
    if not target.is_file():
        raise FileNotFoundError(f"{path} has no bundled learned reward ({target}): only oIRL/AIRL runs bundle one; "
                                f"re-bundle it (benchmarks/paper_tables.py --bundle) from its run directory.")
    blob = torch.load(target, map_location="cpu", weights_only=True)
    actor, env, env_name = _load_policy(path)  # the discriminator is built on the policy's env and normaliser
    disc = make_discriminator(env_name, env, actor.num_options, actor)
    disc.load_state_dict(blob["discriminator"])
    return actor, disc.eval()


def _mean_std(values: list[float]) -> tuple[float, float]:
    t = torch.tensor(values, dtype=torch.float64)
    return float(t.mean()), float(t.std(unbiased=False)) if len(values) > 1 else 0.0


def paper_policy_rows(source_env: str, envs: Sequence[str], episodes: int, seed: int,
                      directory: str | Path | None = None) -> dict[str, dict[str, dict]]:
    """Evaluate every policy bundled for ``source_env`` on each of ``envs`` it is meant for
    (``episodes`` independent episodes, deterministic) and group them by row: ``rows[row][env]`` =
    ``{"mean", "std", "seeds", "per_seed", "frames", "paper"}`` (``paper``: the paper's figure for that row and
    env, from the bundle's metadata, or ``None``), mean ± std over seeds of each seed's mean return
    (the paper's layout: the spread is between initialisations). The ground-truth row has a cell only on
    the target its policy was trained on. Rows come in the order AIRL, oIRL by K, ground truth."""
    per: dict[str, dict[str, list[tuple[int, float]]]] = {}
    frames: dict[str, set[int]] = {}
    paper: dict[str, dict[str, float]] = {}
    for path, meta in bundled_paper_policies(source_env, directory):
        wanted = [env for env in dict.fromkeys(meta["evaluate_on"]) if env in envs]
        if not wanted:
            continue
        actor = load_paper_policy(path)
        for env in wanted:
            res = evaluate_on(env, actor, episodes, seed=seed)
            per.setdefault(meta["row"], {}).setdefault(env, []).append((meta["seed"], res["mean"], res.get("options")))
        frames.setdefault(meta["row"], set()).add(int(meta["frames"]))
        paper.setdefault(meta["row"], {}).update(meta.get("paper", {}))
    rows = {}
    for row in sorted(per, key=lambda r: (r == GROUND_TRUTH_ROW, r)):
        rows[row] = {}
        for env, seeds in per[row].items():
            mean, std = _mean_std([m for _, m, _ in seeds])
            rows[row][env] = {"mean": mean, "std": std, "seeds": [s for s, _, _ in seeds],
                              "per_seed": [m for _, m, _ in seeds], "episodes": episodes,
                              "frames": sorted(frames[row]), "paper": paper[row].get(env)}
            usage = [(s, opts) for s, _, opts in seeds if opts]
            if usage:
                rows[row][env]["options"] = usage
    return rows
