"""Which expert each source env's demonstrations come from: the one given, else the bundled one."""
from __future__ import annotations

from typing import Sequence

from torchrl_oirl.experts import bundled_experts, expert_path

__all__ = ["MissingExpertError", "resolve_experts"]


class MissingExpertError(FileNotFoundError):
    """No expert for a source env: none bundled and none given (or the given file is missing)."""


def _training_command(env: str) -> str:
    """The command that writes ``experts/<env>.pt``: PPO on the env, or for Ant-Maze / Ant-Push the waypoint
    expert on a goal-reaching locomotion skill (SAC on ``<body>AntGoal``, then the planner)."""
    from torchrl_oirl.experts.waypoint import maze_task

    task = maze_task(env)
    if task is None:
        return f"python recipes/train_expert.py --env {env} --export experts/{env}.pt"
    body = env[: -len(task)] + "Ant"
    goal_env = env[: -len(task)] + "AntGoal"
    return (f"python recipes/train_expert_sac.py --env {goal_env} --goals-per-episode 1000 --healthy-reward 1.0 "
            f"--export skill.pt\n"
            f"  python recipes/train_goal_ant.py --body {body} --goal-policy skill.pt --evaluate-composed {task} "
            f"--export-composed experts/   # writes experts/{env}.pt\n"
            f"  (for the paper tables: benchmarks/paper_tables.py --tables hierarchical runs and bundles it)")


def resolve_experts(source_envs: Sequence[str], given: Sequence[str]) -> list[str]:
    """One expert (bundled name or ``.pt`` path) per source env: ``given`` in order, else the bundled one.

    Raises :class:`MissingExpertError` naming ``recipes/train_expert.py`` (Ant-Maze / Ant-Push:
    ``recipes/train_goal_ant.py``) when an env has no
    bundled expert and none was given, or a given file does not exist.
    """
    if given and len(given) != len(source_envs):
        raise MissingExpertError(
            f"--expert takes one expert per source env ({', '.join(source_envs)}), got {len(given)}: {list(given)}.")
    out = []
    for i, env in enumerate(source_envs):
        train = f"train one with\n  {_training_command(env)}\nthen pass it with --expert"
        if given:
            try:
                expert_path(given[i])
            except FileNotFoundError as err:
                raise MissingExpertError(f"{err}\nFor {env}, {train}.") from None
            out.append(given[i])
        elif env in bundled_experts():
            out.append(env)
        else:
            bundled = ", ".join(bundled_experts()) or "none"
            raise MissingExpertError(
                f"No expert for {env}: none is bundled with torchrl_oirl (bundled: {bundled}). First {train} "
                f"experts/{env}.pt" + (" (one --expert per source env, in order)." if len(source_envs) > 1 else "."))
    return out
