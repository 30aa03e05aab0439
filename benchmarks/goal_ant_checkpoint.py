"""Success of a goal-reaching Ant training run (PPO or SAC) at one of its checkpoints: on ``<body>AntGoal`` and, composed
with the waypoint planner, on Ant-Maze / Ant-Push — to read a long ``recipes/train_goal_ant.py`` run's progress
(its periodic evaluations log returns only) without stopping it.

    .venv/bin/python benchmarks/goal_ant_checkpoint.py runs/goal-Ant-s0/checkpoints/latest.pt \\
        --healthy-reward 1.0 --tasks AntMaze --out results/goal_ant/checkpoint.json

Deterministic policy; ``--episodes`` independent episodes on each env (the evaluation of
:func:`~torchrl_oirl.experts.waypoint.evaluate_success`); success on AntGoal = the one goal reached, or with
``--goals-per-episode n`` n goals in a row (what a waypoint expert asks of its skill: turn at each waypoint).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
from _common import command_line, git_head, set_threads

from torchrl_oirl.experts.waypoint import WaypointExpert, WaypointPlanner, body_prefix, evaluate_success
from torchrl_oirl.modules import make_option_actor_critic
from torchrl_oirl.runs import build_policy, make_training_env


class ScaledActions(WaypointExpert):
    """The composed expert with its actions multiplied by ``scale`` (1: the expert itself)."""

    def __init__(self, planner, locomotion, *, scale: float = 1.0) -> None:
        super().__init__(planner, locomotion)
        self.scale = scale

    def forward(self, tensordict):
        tensordict = super().forward(tensordict)
        if self.scale != 1.0:
            tensordict.set("action", tensordict.get("action") * self.scale)
        return tensordict


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("checkpoint", type=Path, help="a checkpoint of recipes/train_goal_ant.py (PPO) or of "
                                                 "recipes/train_expert_sac.py --env AntGoal")
    p.add_argument("--body", default="Ant")
    p.add_argument("--healthy-reward", type=float, default=0.05, help="the run's AntGoal healthy reward")
    p.add_argument("--tasks", nargs="*", default=["AntMaze"], help="composed tasks to evaluate (AntMaze, AntPush)")
    p.add_argument("--goals-per-episode", type=int, default=1, help=(
        "success on AntGoal = this many goals reached in a row, each drawn when the last is reached (a waypoint "
        "expert chains 3-6 of them)"))
    p.add_argument("--lookahead", type=float, default=None, help=(
        "the composed tasks' pure-pursuit distance in metres (default: WaypointPlanner's, 2 on Ant-Maze, 3 on Ant-Push)"))
    p.add_argument("--action-scale", type=float, default=1.0, help=(
        "multiply the composed expert's actions by this factor in (0, 1] on the tasks (a diagnostic: a gentler gait "
        "of the same skill)"))
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--task-episodes", type=int, default=20)
    p.add_argument("--seed", type=int, default=123)
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    if not 0.0 < args.action_scale <= 1.0:
        p.error(f"--action-scale must be in (0, 1] (the actions stay in the env's [-1, 1] box), got {args.action_scale}")
    set_threads(1)
    state = torch.load(args.checkpoint, map_location="cpu", weights_only=False)
    goal_env = f"{body_prefix(args.body)}AntGoal"
    env = make_training_env(goal_env, 1, num_envs=10, seed=args.seed, goals_per_episode=args.goals_per_episode,
                            healthy_reward=args.healthy_reward)
    if state.get("kind") == "sac-expert":  # recipes/train_expert_sac.py --env AntGoal: the arch it stored
        if "arch" not in state:
            raise SystemExit(f"{args.checkpoint} predates train_expert_sac.py's stored architecture ('arch'); "
                             "resume the run once (the same command) so that its next checkpoint has it.")
        actor, _ = make_option_actor_critic(env, 1, **state["arch"])
    else:  # recipes/train_goal_ant.py (PPO)
        actor, _, _ = build_policy(env, 1, goal_env)
    actor.load_state_dict(state["actor"])
    actor.eval()
    res = evaluate_success(env, actor, args.episodes, deterministic=True)
    out = {"checkpoint": str(args.checkpoint), "frames": state["frames"], "env": goal_env,
           "goals_per_episode": args.goals_per_episode,
           "success_rate": res["success_rate"], "length_mean": float(res["lengths"].float().mean()),
           "endings": res["endings"], "episodes": args.episodes, "tasks": {}, "commit": git_head(), "command": command_line()}
    for task in args.tasks:
        name = f"{body_prefix(args.body)}{task}"
        maze = make_training_env(name, 1, num_envs=10, seed=args.seed)
        planner = WaypointPlanner.for_env(maze, lookahead=args.lookahead)
        expert = ScaledActions(planner, actor, scale=args.action_scale)
        r = evaluate_success(maze, expert, args.task_episodes, deterministic=True)
        out["tasks"][name] = {"success_rate": r["success_rate"], "length_mean": float(r["lengths"].float().mean()),
                              "episodes": args.task_episodes, "endings": r["endings"], "lookahead": planner.lookahead,
                              "action_scale": args.action_scale}
    print(json.dumps(out, indent=1))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
