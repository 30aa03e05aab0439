"""Waypoint experts for Ant-Maze and Ant-Push: train a goal-reaching Ant, steer it with a planner.

What the expert is. A roboticist does not learn Ant-Maze end to end from a sparse reward; they
compose a *locomotion skill* with a *planner*:

1. the locomotion skill is a PPO policy (``train_expert.py``'s trainer, one option) trained on
   ``AntGoal`` (:mod:`torchrl_oirl.envs.ant_goal`): the Ant in open space, a goal 1-5 m away in a
   random direction, the goal given in the torso's frame, a dense reward = speed toward the goal
   (Δdistance / dt) with the project's Ant control / contact / healthy terms, +10 and the end of the
   episode on reaching it (within 0.5 m); falling ends it too. This reward is as dense as the Ant's
   own forward reward: PPO gets a signal at every step, where the mazes' sparse reward gives it
   almost none;
2. the planner (:class:`~torchrl_oirl.experts.waypoint.WaypointPlanner`) knows the layouts of
   :mod:`torchrl_oirl.envs.ant_maze` and turns the current state into a waypoint by pure pursuit along
   a route of cell centres: Ant-Maze ``(0,0) → (6,0) → (6,6) → (0,6)`` (around the wall); Ant-Push
   ``(0,0) → (−8,0) → (−8,8) → (8,8)`` (left, up, then right through the block's cell, pushing it
   aside) until the block has moved 6 m, then ``(−8,8) → (0,8) → (0,19)`` (through its old cell to the goal);
3. :class:`~torchrl_oirl.experts.waypoint.WaypointExpert` is the composition, one TensorDict module on
   the ``AntMaze`` / ``AntPush`` envs: maze observation → (torso xy, block xy) → waypoint → the
   ``AntGoal`` observation of the same Ant with its goal at the waypoint → the locomotion policy's action.

The composition is the expert: its state-action trajectories on the normal Ant are the
demonstrations. The ground truth on another body is the same construction with a locomotion policy
trained on that body (``--body BigAnt`` / ``AmputatedAnt``: ``BigAntGoal``, then ``BigAntMaze``, ...).

How fast the skill must be: the mazes' 500 steps are 25 s of simulated time (dt 0.05 s), and the
routes a point follows are about 16 m (Ant-Maze) and 34 m (Ant-Push, the push included), so the
locomotion policy has to average about 0.7 m/s and 1.4 m/s along them (``success_length_mean`` in the
results says how fast it reaches AntGoal's goals).

Train the locomotion policy, then evaluate the composed experts (100 episodes each, the mazes' own
success: the torso in the goal within their 500 steps) and bundle everything::

    python recipes/train_goal_ant.py --body Ant --total-frames 10000000 --seed 0 \\
        --export torchrl_oirl/experts/AntGoal.pt \\
        --evaluate-composed AntMaze AntPush --composed-episodes 100 --export-composed torchrl_oirl/experts

Training variants: ``--goals-per-episode N`` (N > 1) replaces each reached goal by a new one, so
episodes end only by a fall or the horizon and the policy practises turning towards a new goal while
moving, as it must at the planner's waypoints; the episode then no longer ends at a goal, so a larger
``--healthy-reward`` (e.g. gymnasium's 1.0) rewards staying upright without discouraging reaching goals.
The final success rate on ``AntGoal`` is always measured with one goal per episode.

Rerunning the same command resumes the training (``<run_dir>/checkpoints/latest.pt``, default
``runs/goal-<body>-s<seed>``); once it is complete it only re-evaluates. ``--goal-policy X.pt`` skips
training and evaluates / bundles an exported locomotion policy; ``--select-from A.pt B.pt ...`` first chooses it
among several (e.g. a SAC run's snapshots) by their composed success on other start states, and ``--action-scales
1.0 0.9 0.8`` then the gain on its actions (a gentler gait of the same skill). Outputs: ``<run_dir>/results.json``
(returns, success rates, command, commit), ``--export``: the locomotion policy as an expert of
``<body>Goal`` (``.pt`` + ``.json``, :func:`~torchrl_oirl.experts.save_expert`), ``--export-composed DIR``:
``DIR/<body><Task>.pt`` + ``.json`` (:func:`~torchrl_oirl.experts.waypoint.save_waypoint_expert`; command,
seed, commit, success rate and episodes in the ``.json``). ``--preset smoke`` runs the whole pipeline
in seconds.
"""
from __future__ import annotations

import dataclasses
import json
import shlex
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch

from torchrl_oirl.cli import parse_config, save_config
from torchrl_oirl.data.demos import atomic_file
from torchrl_oirl.envs.ant_goal import GOAL_OBSERVATION_CLIP
from torchrl_oirl.experts import load_expert, save_expert
from torchrl_oirl.experts.store import expert_path
from torchrl_oirl.experts.waypoint import (
    TASKS,
    WaypointExpert,
    WaypointPlanner,
    body_prefix,
    check_action_scale,
    evaluate_success,
    save_waypoint_expert,
)
from torchrl_oirl.objectives import PPOCLoss
from torchrl_oirl.runs import build_policy, family_defaults, git_commit, make_training_env, trainer_config
from torchrl_oirl.trainers import OnPolicyTrainer, seed_everything
from torchrl_oirl.trainers.on_policy import EVAL_SEED_OFFSET

BODIES = ("Ant", "BigAnt", "AmputatedAnt")


@dataclass
class GoalAntConfig:
    """Goal-reaching Ant locomotion (PPO on <body>AntGoal) and the Ant-Maze / Ant-Push waypoint experts built on it."""

    body: str = field(default="Ant", metadata={"help": f"body of the Ant, from {list(BODIES)}"})
    total_frames: int = field(default=10_000_000, metadata={"help": "PPO environment steps on <body>AntGoal"})
    num_envs: int = field(default=0, metadata={"help": "envs per collector (0 = the MuJoCo default, 8)"})
    frames_per_batch: int = field(default=0, metadata={"help": "steps per PPO iteration (0 = the MuJoCo default, 2048)"})
    seed: int = field(default=0, metadata={"help": "seed of torch, numpy and the envs"})
    device: str = field(default="cpu", metadata={"help": "device of the networks"})
    logger: str = field(default="csv", metadata={"help": "csv | wandb | none"})
    run_dir: str = field(default="", metadata={"help": "run directory (default runs/goal-<body>-s<seed>)"})
    eval_every: int = field(default=10, metadata={"help": "iterations between evaluations on AntGoal (0: at the end)"})
    eval_episodes: int = field(default=10, metadata={"help": "episodes per periodic evaluation"})
    final_episodes: int = field(default=100, metadata={"help": "episodes of the final AntGoal evaluation (success rate)"})
    progress: bool = field(default=True, metadata={"help": "show a progress bar"})
    threads: int = field(default=1, metadata={"help": "torch threads"})
    goal_distance: tuple[float, ...] = field(default=(1.0, 5.0), metadata={
        "help": "AntGoal: goals are drawn this far (low high, metres) from the start"})
    goals_per_episode: int = field(default=1, metadata={
        "help": "AntGoal: goals per episode (>1: a reached goal is replaced by a new one)"})
    max_episode_steps: int = field(default=400, metadata={"help": "AntGoal episode horizon (steps of 0.05 s)"})
    success_reward: float = field(default=10.0, metadata={"help": "AntGoal: bonus on reaching a goal"})
    healthy_reward: float = field(default=0.05, metadata={"help": "AntGoal: the Ant's healthy bonus per step"})
    goal_policy: str = field(default="", metadata={
        "help": "skip training: evaluate / bundle this exported locomotion policy (.pt of --export) (default: train)"})
    export: str = field(default="", metadata={"help": "write the locomotion policy as an expert file (.pt + .json)"})
    evaluate_composed: tuple[str, ...] = field(default=(), metadata={
        "help": f"run the waypoint expert on these tasks, from {list(TASKS)} (with the chosen body)"})
    composed_episodes: int = field(default=100, metadata={"help": "episodes per composed-expert evaluation"})
    composed_max_steps: int = field(default=0, metadata={
        "help": "horizon of the Ant-Maze / Ant-Push episodes (0 = the env's, 500)"})
    select_from: tuple[str, ...] = field(default=(), metadata={
        "help": "candidate locomotion policies (exported expert files, e.g. a SAC run's snapshots/frames_<N>.pt; "
                "--goal-policy, if given, is one too): each composed with the planner is evaluated on "
                "--select-episodes episodes of every --evaluate-composed task, on start states of another seed than "
                "the final evaluation's; the one whose lowest task success is highest (the latest on a tie) is "
                "the goal policy evaluated and exported"})
    select_episodes: int = field(default=20, metadata={"help": "episodes per task of each --select-from candidate"})
    action_scales: tuple[float, ...] = field(default=(1.0,), metadata={
        "help": "gain(s) in (0, 1] on the composed expert's actions (WaypointExpert's action_scale: below 1 a gentler "
                "gait of the same skill). One: that gain. Several: candidates like --select-from's, compared on the "
                "same selection episodes: the goal policy (--goal-policy, or the one --select-from chose at the "
                "first gain) composed with each, the gain whose lowest task success is highest (the first listed on "
                "a tie) is the one evaluated and exported"})
    export_composed: str = field(default="", metadata={
        "help": "directory: write each evaluated composed expert there as <body><Task>.pt + .json"})

    def validate(self) -> None:
        body_prefix(self.body)  # unknown body → clear error
        if self.body not in BODIES:
            raise ValueError(f"body must be one of {list(BODIES)}, got {self.body!r}")
        for name in ("total_frames", "final_episodes", "eval_episodes", "composed_episodes", "max_episode_steps",
                     "goals_per_episode"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("num_envs", "frames_per_batch", "composed_max_steps", "eval_every"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if len(self.goal_distance) != 2 or not 0 <= self.goal_distance[0] <= self.goal_distance[1]:
            raise ValueError(f"goal_distance must be two numbers 0 <= low <= high, got {self.goal_distance}")
        if any(t not in TASKS for t in self.evaluate_composed):
            raise ValueError(f"evaluate_composed must be among {list(TASKS)}, got {self.evaluate_composed}")
        if self.select_episodes < 1:
            raise ValueError(f"select_episodes must be >= 1, got {self.select_episodes}")
        if self.select_from and not self.evaluate_composed:
            raise ValueError("select_from chooses a goal policy by its composed success: give --evaluate-composed too")
        if not self.action_scales:
            raise ValueError("action_scales needs at least one gain in (0, 1] (1.0: the skill's actions as they are)")
        for scale in self.action_scales:
            check_action_scale(scale)
        if len(set(self.action_scales)) != len(self.action_scales):
            raise ValueError(f"action_scales lists a gain twice: {self.action_scales}")
        if len(self.action_scales) > 1 and not (self.evaluate_composed and (self.goal_policy or self.select_from)):
            raise ValueError("several action_scales are chosen among by the composed success of an exported goal "
                             "policy: give --evaluate-composed and --goal-policy (or --select-from) too")
        missing = [c for c in self.select_from if not Path(c).is_file()]
        if missing:
            raise ValueError(f"select_from: no such file(s) {missing}; pass exported locomotion policies (.pt).")
        if self.export_composed and not self.evaluate_composed:
            raise ValueError("export_composed writes the evaluated composed experts: give --evaluate-composed too")
        if self.logger not in ("csv", "wandb", "none"):
            raise ValueError(f"logger must be csv, wandb or none, got {self.logger!r}")

    def goal_env(self) -> str:
        return f"{body_prefix(self.body)}AntGoal"

    def goal_env_params(self) -> dict:
        return {"goal_distance": tuple(self.goal_distance), "goals_per_episode": self.goals_per_episode,
                "max_episode_steps": self.max_episode_steps, "success_reward": self.success_reward,
                "healthy_reward": self.healthy_reward, "goal_observation_clip": GOAL_OBSERVATION_CLIP}


PRESETS = {
    # the run: the locomotion policy of the normal Ant, then both composed experts over 100 episodes
    "paper": {"total_frames": 10_000_000, "final_episodes": 100, "evaluate_composed": TASKS, "composed_episodes": 100},
    # seconds: the whole pipeline at a toy budget (for tests and CI)
    "smoke": {"total_frames": 512, "frames_per_batch": 256, "num_envs": 2, "eval_every": 0, "eval_episodes": 1,
              "final_episodes": 2, "max_episode_steps": 32, "evaluate_composed": TASKS, "composed_episodes": 2,
              "composed_max_steps": 8, "progress": False},
}


def _success_length(res: dict) -> float | None:
    """Mean length (steps) of the successful episodes: how fast the goal is reached (None: no success)."""
    ok = res["success"]
    return float(res["lengths"][ok].float().mean()) if bool(ok.any()) else None


def _command() -> str:
    return "python " + " ".join(shlex.quote(a) for a in sys.argv)


def train_locomotion(cfg: GoalAntConfig, run_dir: str) -> tuple[torch.nn.Module, dict, dict]:
    """PPO (one option) on ``cfg.goal_env()``; returns ``(actor, arch, result)`` (resumes from ``run_dir``)."""
    goal_env, params = cfg.goal_env(), cfg.goal_env_params()
    num_envs = cfg.num_envs or family_defaults(goal_env).num_envs
    env_fn = lambda: make_training_env(goal_env, 1, num_envs=num_envs, **params)  # noqa: E731
    eval_fn = lambda: make_training_env(goal_env, 1, num_envs=min(cfg.eval_episodes, 10), **params)  # noqa: E731
    seed_everything(cfg.seed)  # before the networks: their initial weights come from torch's generator
    actor, critic, arch = build_policy(env_fn(), 1, goal_env)
    config = trainer_config(goal_env, total_frames=cfg.total_frames, seed=cfg.seed, device=cfg.device,
                            eval_every=cfg.eval_every, eval_episodes=cfg.eval_episodes, progress=cfg.progress)
    if cfg.frames_per_batch:
        config = dataclasses.replace(config, frames_per_batch=cfg.frames_per_batch)
    trainer = OnPolicyTrainer(env_fn=env_fn, eval_env_fn=eval_fn, actor=actor, critic=critic,
                              loss=PPOCLoss(actor, critic), config=config, run_dir=run_dir, logger=cfg.logger,
                              exp_name=f"goal-{cfg.body}", hparams=asdict(cfg))
    history = trainer.train()
    actor.eval()
    # success = the one goal of an episode reached in time, whatever goals_per_episode training used
    final_env = make_training_env(goal_env, 1, num_envs=min(cfg.final_episodes, 10),
                                  seed=cfg.seed + EVAL_SEED_OFFSET, **{**params, "goals_per_episode": 1})
    final = evaluate_success(final_env, actor, cfg.final_episodes, deterministic=True)
    final_env.close()
    speeds = [h["time/steps_per_s"] for h in history if "time/steps_per_s" in h]
    result = {
        "env": goal_env, "env_params": params, "body": cfg.body, "seed": cfg.seed, "frames": trainer.frames,
        "final_return_mean": float(final["returns"].mean()),
        "final_return_std": float(final["returns"].std(unbiased=False)),
        "success_rate": final["success_rate"], "episode_length_mean": float(final["lengths"].float().mean()),
        "success_length_mean": _success_length(final),
        "episodes": cfg.final_episodes, "steps_per_s": speeds[-1] if speeds else None,
    }
    return actor, arch, result


def load_locomotion(cfg: GoalAntConfig) -> tuple[torch.nn.Module, dict, dict]:
    """The exported locomotion policy ``cfg.goal_policy``; returns ``(actor, arch, its metadata)``."""
    goal_env = cfg.goal_env()
    env = make_training_env(goal_env, 1, num_envs=1, **cfg.goal_env_params())
    actor, meta = load_expert(cfg.goal_policy, env, env_name=goal_env)
    arch = torch.load(expert_path(cfg.goal_policy), map_location="cpu", weights_only=True)["arch"]
    env.close()
    return actor, arch, dict(meta)


def evaluate_composed(cfg: GoalAntConfig, actor, arch: dict, locomotion: dict) -> dict[str, dict]:
    """Each task of ``cfg.evaluate_composed`` with the composed expert (its gain: ``cfg.action_scales[0]``); writes
    them under ``cfg.export_composed``."""
    prefix = body_prefix(cfg.body)
    out = {}
    for task in cfg.evaluate_composed:
        env_name = f"{prefix}{task}"
        params = {"max_episode_steps": cfg.composed_max_steps} if cfg.composed_max_steps else {}
        env = make_training_env(env_name, 1, num_envs=min(cfg.composed_episodes, 10),
                                seed=cfg.seed + EVAL_SEED_OFFSET, **params)
        planner = WaypointPlanner.for_env(env)
        clip = cfg.goal_env_params()["goal_observation_clip"]
        scale = cfg.action_scales[0]
        expert = WaypointExpert(planner, actor, goal_observation_clip=clip, action_scale=scale)
        res = evaluate_success(env, expert, cfg.composed_episodes, deterministic=True)
        env.close()
        row = {"success_rate": res["success_rate"], "episodes": cfg.composed_episodes,
               "return_mean": float(res["returns"].mean()), "length_mean": float(res["lengths"].float().mean()),
               "success_length_mean": _success_length(res), "progress_mean": res["progress_mean"],
               "progress_episodes": [round(float(v), 2) for v in res["progress"]],  # where each episode ended
               "env_params": params, "planner": planner.config(), "action_scale": scale}
        print(f"{env_name}: composed waypoint expert, success {row['success_rate']:.2f} over "
              f"{cfg.composed_episodes} episodes (mean length {row['length_mean']:.0f})")
        if cfg.export_composed:
            path = Path(cfg.export_composed) / f"{env_name}.pt"
            meta = {"seed": cfg.seed, "body": cfg.body, "success_rate": row["success_rate"],
                    "episodes": cfg.composed_episodes, "final_return_mean": row["return_mean"],
                    "episode_length_mean": row["length_mean"], "success_length_mean": row["success_length_mean"],
                    "eval_env_params": params,
                    "command": _command(), "commit": git_commit(), "locomotion": locomotion}
            save_waypoint_expert(path, actor, env_name=env_name, goal_env_name=cfg.goal_env(), arch=arch,
                                 planner=planner, goal_observation_clip=clip, action_scale=scale, metadata=meta)
            row["export"] = str(path)
            print(f"composed expert written to {path}")
        out[env_name] = row
    return out


SELECTION_SEED_OFFSET = 500
"""The candidates of ``--select-from`` are compared on composed envs seeded ``seed + SELECTION_SEED_OFFSET +
EVAL_SEED_OFFSET``, the final evaluation's are seeded ``seed + EVAL_SEED_OFFSET``: the chosen policy's reported
success is not measured on the start states it was chosen on."""


def select_goal_policy(cfg: GoalAntConfig) -> dict:
    """Each of ``cfg.select_from`` (and ``cfg.goal_policy``) composed with the first of ``cfg.action_scales`` and
    evaluated on ``cfg.select_episodes`` episodes per task at the selection seed, the best by its lowest task success
    chosen (the latest listed on a tie); then that policy composed with each other gain of ``cfg.action_scales`` on
    the same episodes, the best gain chosen (the first listed on a tie). Returns ``{"chosen", "action_scale",
    "episodes", "seed", "candidates": [{"goal_policy", "frames", "action_scale", "success": {env: rate}}]}``."""
    paths = [*cfg.select_from, *([cfg.goal_policy] if cfg.goal_policy and cfg.goal_policy not in cfg.select_from else [])]
    trial = dataclasses.replace(cfg, composed_episodes=cfg.select_episodes, seed=cfg.seed + SELECTION_SEED_OFFSET,
                                export_composed="")
    first, *others = cfg.action_scales

    def candidate(path: str, scale: float) -> dict:
        actor, arch, meta = load_locomotion(dataclasses.replace(trial, goal_policy=path))
        rows = evaluate_composed(dataclasses.replace(trial, action_scales=(scale,)), actor, arch, meta)
        return {"goal_policy": path, "frames": meta.get("frames"), "action_scale": scale,
                "success": {env: row["success_rate"] for env, row in rows.items()}}

    def worst(c: dict) -> float:
        return min(c["success"].values())

    candidates = [candidate(path, first) for path in paths]
    best = max(range(len(candidates)), key=lambda i: (worst(candidates[i]), i))
    chosen = candidates[best]
    print(f"selected {chosen['goal_policy']} (lowest task success {worst(chosen):.2f} over {cfg.select_episodes} "
          f"episodes per task) of {len(paths)} candidates")
    gains = [chosen] + [candidate(chosen["goal_policy"], scale) for scale in others]
    candidates += gains[1:]
    chosen = max(enumerate(gains), key=lambda ig: (worst(ig[1]), -ig[0]))[1]
    if others:
        print(f"selected the action scale {chosen['action_scale']:g} (lowest task success {worst(chosen):.2f}) of "
              f"{list(cfg.action_scales)}")
    return {"chosen": chosen["goal_policy"], "action_scale": chosen["action_scale"], "episodes": cfg.select_episodes,
            "seed": trial.seed, "candidates": candidates}


def main(argv=None) -> dict:
    cfg = parse_config(GoalAntConfig, argv, presets=PRESETS)
    torch.set_num_threads(cfg.threads)
    run_dir = cfg.run_dir or f"runs/goal-{cfg.body}-s{cfg.seed}"
    save_config(cfg, f"{run_dir}/config.json")
    selection = None
    if cfg.select_from or len(cfg.action_scales) > 1:
        selection = select_goal_policy(cfg)
        cfg = dataclasses.replace(cfg, goal_policy=selection["chosen"], action_scales=(selection["action_scale"],))
    if cfg.goal_policy:
        actor, arch, locomotion = load_locomotion(cfg)
        result = {"env": cfg.goal_env(), "body": cfg.body, "seed": cfg.seed, "goal_policy": cfg.goal_policy,
                  "locomotion": locomotion}
        if selection:
            result["selection"] = selection
    else:
        actor, arch, result = train_locomotion(cfg, run_dir)
        result.update(command=_command(), commit=git_commit())
        print(f"{cfg.goal_env()}: return {result['final_return_mean']:.1f}, success {result['success_rate']:.2f} "
              f"over {cfg.final_episodes} episodes")
        if cfg.export:
            save_expert(cfg.export, actor, env_name=cfg.goal_env(), arch=arch, metadata=result)
            print(f"locomotion policy written to {cfg.export}")
        locomotion = {k: result[k] for k in ("env", "frames", "success_rate", "final_return_mean", "command", "commit")}
    result["composed"] = evaluate_composed(cfg, actor, arch, locomotion)
    result.setdefault("command", _command())
    result.setdefault("commit", git_commit())
    path = Path(run_dir) / "results.json"
    with atomic_file(path) as tmp:
        tmp.write_text(json.dumps(result, indent=2, default=str))
    print(json.dumps(result, indent=2, default=str))
    return result


if __name__ == "__main__":
    main()
