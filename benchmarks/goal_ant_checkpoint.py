"""Success of a goal-reaching Ant training run (PPO or SAC) at one of its checkpoints: on ``<body>AntGoal`` and, composed
with the waypoint planner, on Ant-Maze / Ant-Push — to read a long ``recipes/train_goal_ant.py`` run's progress
(its periodic evaluations log returns only) without stopping it.

    .venv/bin/python benchmarks/goal_ant_checkpoint.py runs/goal-Ant-s0/checkpoints/latest.pt \\
        --healthy-reward 1.0 --tasks AntMaze --out results/goal_ant/checkpoint.json

Deterministic policy; ``--episodes`` independent episodes on each env (the evaluation of
:func:`~torchrl_oirl.experts.waypoint.evaluate_success`); success on AntGoal = the one goal reached, or with
``--goals-per-episode n`` n goals in a row (what a waypoint expert asks of its skill: turn at each waypoint).

``--where-failures`` adds, per task, where the composed expert turns upside down and where its torso is thrown too
high (:func:`where_failures`: a separate pass of one episode on each of ``--task-episodes`` envs), e.g. in the
corridors at speed or while pushing the block.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import torch
from _common import command_line, emit, git_head, set_threads
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from torchrl_oirl.envs import innermost_env
from torchrl_oirl.envs.ant_goal import QUAT_SLICE
from torchrl_oirl.envs.locomotion import torso_up_z
from torchrl_oirl.experts.waypoint import (MAZE_ANT, MAZE_TORSO_XY, PUSH_BLOCK_XY, WaypointExpert, WaypointPlanner,
                                           body_prefix, evaluate_success)
from torchrl_oirl.modules import make_option_actor_critic
from torchrl_oirl.runs import build_policy, make_training_env


#: A failure counts as "at the block" within this planar distance (m) of the block's sides.
NEAR_BLOCK = 1.5


@torch.no_grad()
def where_failures(env, expert, start=None) -> dict:
    """Run one deterministic episode on each of ``env``'s envs (from ``start``, a reset tensordict; default
    ``env.reset()``) and record where the composed expert fails: the step at which the torso first turns upside
    down (:func:`~torchrl_oirl.envs.locomotion.torso_up_z` below 0) before its episode ends (``"flips"``), and the
    last step of an episode ended with the torso above the healthy range (``"too_high"``); each with the torso's
    (x, y), height and planar speed, on Ant-Push also its planar distance to the block's sides and how far the block
    has moved. Returns ``{"episodes", "flipped", "flips": [...], "too_high": [...]}`` (on Ant-Push also
    ``"near_block"``: how many of each within :data:`NEAR_BLOCK` m of the block)."""
    n = env.batch_size[0]
    td = env.reset() if start is None else start
    base = innermost_env(env)
    push = hasattr(base, "block_xy")  # Ant-Push
    obs0 = td["observation"]
    if push:
        half = torch.as_tensor(base.model.geom("block_geom").size[:2], dtype=obs0.dtype)

    def place(i: int, t: int, obs: torch.Tensor) -> dict:
        xy, ant = obs[i, MAZE_TORSO_XY], obs[i, MAZE_ANT]
        # the Ant observation: [0] torso z, [13:15] the torso's (vx, vy) (AntEnv's layout)
        out = {"episode": i, "step": t + 1, "xy": [round(float(v), 2) for v in xy], "z": round(float(ant[0]), 3),
               "speed": round(float(ant[13:15].norm()), 2)}
        if push:
            block = obs[i, PUSH_BLOCK_XY]
            out["to_block"] = round(float(((xy - block).abs() - half).clamp(min=0).norm()), 2)
            out["block_moved"] = round(float((block - obs0[i, PUSH_BLOCK_XY]).norm()), 2)
        return out

    ended, flipped = torch.zeros(n, dtype=torch.bool), torch.zeros(n, dtype=torch.bool)
    flips, too_high = [], []
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        for t in range(100_000):
            td = env.step(expert(td))
            obs = td["next", "observation"]
            ant = obs[:, MAZE_ANT]
            new = ~ended & ~flipped & (torso_up_z(ant[:, QUAT_SLICE]) < 0)
            flips += [place(i, t, obs) for i in new.nonzero().flatten().tolist()]
            flipped |= new
            done = ~ended & td["next", "done"].reshape(-1)
            high = done & td["next", "terminated"].reshape(-1) & (ant[:, 0] > base.healthy_z_range[1])
            too_high += [place(i, t, obs) for i in high.nonzero().flatten().tolist()]
            ended |= done
            if ended.all():
                break
            td = step_mdp(td)
    out = {"episodes": n, "flipped": int(flipped.sum()), "flips": flips, "too_high": too_high}
    if push:
        out["near_block"] = {kind: sum(f["to_block"] <= NEAR_BLOCK for f in out[kind]) for kind in ("flips", "too_high")}
    return out


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("checkpoint", type=Path, help="a checkpoint of recipes/train_goal_ant.py (PPO) or of "
                                                 "recipes/train_expert_sac.py --env AntGoal, or an expert file of the "
                                                 "latter (--export, --snapshot-every)")
    p.add_argument("--body", default="Ant")
    p.add_argument("--healthy-reward", type=float, default=0.05, help="the run's AntGoal healthy reward")
    p.add_argument("--tasks", nargs="*", default=["AntMaze"], help="composed tasks to evaluate (AntMaze, AntPush)")
    p.add_argument("--goals-per-episode", type=int, default=1, help=(
        "success on AntGoal = this many goals reached in a row, each drawn when the last is reached (a waypoint "
        "expert chains 3-6 of them)"))
    p.add_argument("--lookahead", type=float, default=None, help=(
        "the composed tasks' pure-pursuit distance in metres (default: WaypointPlanner's, 2 on Ant-Maze, 3 on Ant-Push)"))
    p.add_argument("--action-scale", type=float, default=1.0, help=(
        "the composed expert's gain on its actions, in (0, 1] (WaypointExpert's action_scale: a gentler gait of the "
        "same skill)"))
    p.add_argument("--maze-scaling", type=float, default=None, help=(
        "the composed tasks' cell size in metres (default: each task's own, Ant-Maze 3, Ant-Push 8): wider corridors "
        "tell a gait that falls by itself from one that falls on the walls"))
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--task-episodes", type=int, default=20)
    p.add_argument("--seed", type=int, default=123)
    p.add_argument("--where-failures", action="store_true", help=(
        "also record where the composed experts turn upside down or throw their torso too high (a separate pass, one "
        "episode per env)"))
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    if args.maze_scaling is not None and not args.maze_scaling > 0:
        p.error(f"--maze-scaling must be > 0 (metres per cell), got {args.maze_scaling}")
    if not 0.0 < args.action_scale <= 1.0:
        p.error(f"--action-scale must be in (0, 1] (the actions stay in the env's [-1, 1] box), got {args.action_scale}")
    set_threads(1)
    state = torch.load(args.checkpoint, map_location="cpu", weights_only=False)
    goal_env = f"{body_prefix(args.body)}AntGoal"
    env = make_training_env(goal_env, 1, num_envs=10, seed=args.seed, goals_per_episode=args.goals_per_episode,
                            healthy_reward=args.healthy_reward)
    expert_file = "metadata" in state and "arch" in state  # train_expert_sac.py --export / --snapshot-every
    frames = state["metadata"].get("frames") if expert_file else state["frames"]
    if state.get("kind") == "sac-expert" or expert_file:  # recipes/train_expert_sac.py --env AntGoal: the arch it stored
        if "arch" not in state:
            raise SystemExit(f"{args.checkpoint} predates train_expert_sac.py's stored architecture ('arch'); "
                             "resume the run once (the same command) so that its next checkpoint has it.")
        actor, _ = make_option_actor_critic(env, 1, **state["arch"])
    else:  # recipes/train_goal_ant.py (PPO)
        actor, _, _ = build_policy(env, 1, goal_env)
    actor.load_state_dict(state["actor"])
    actor.eval()
    res = evaluate_success(env, actor, args.episodes, deterministic=True)
    out = {"checkpoint": str(args.checkpoint), "frames": frames, "env": goal_env,
           "goals_per_episode": args.goals_per_episode,
           "success_rate": res["success_rate"], "length_mean": float(res["lengths"].float().mean()),
           "endings": res["endings"], "episodes": args.episodes, "tasks": {}, "commit": git_head(), "command": command_line()}
    for task in args.tasks:
        name = f"{body_prefix(args.body)}{task}"
        scaling = {} if args.maze_scaling is None else {"maze_scaling": args.maze_scaling}
        maze = make_training_env(name, 1, num_envs=10, seed=args.seed, **scaling)
        planner = WaypointPlanner.for_env(maze, lookahead=args.lookahead)
        expert = WaypointExpert(planner, actor, action_scale=args.action_scale)
        r = evaluate_success(maze, expert, args.task_episodes, deterministic=True)
        out["tasks"][name] = {"success_rate": r["success_rate"], "length_mean": float(r["lengths"].float().mean()),
                              "episodes": args.task_episodes, "endings": r["endings"], "lookahead": planner.lookahead,
                              "action_scale": args.action_scale, "maze_scaling": planner.maze_scaling}
        if args.where_failures:
            one_each = make_training_env(name, 1, num_envs=args.task_episodes, seed=args.seed, **scaling)
            out["tasks"][name]["failures"] = where_failures(one_each, expert)
    emit(out, args.out)
    return out


if __name__ == "__main__":
    main()
