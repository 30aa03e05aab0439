"""oIRL on Ant-Maze and Ant-Push, direct policy transfer to BigAnt and Amputated Ant (the paper's Table 3).

    python recipes/train_expert_sac.py --env AntGoal --goals-per-episode 1000 --export skill.pt  # the skill
    python recipes/train_goal_ant.py --body Ant --goal-policy skill.pt \
        --evaluate-composed AntMaze AntPush --export-composed experts/      # the experts (see below)
    python recipes/oirl_ant_hierarchical.py --expert experts/AntMaze.pt experts/AntPush.pt
    python recipes/oirl_ant_hierarchical.py --preset paper --expert experts/AntMaze.pt experts/AntPush.pt

The experts are waypoint experts (:mod:`torchrl_oirl.experts.waypoint`): a goal-reaching Ant locomotion
policy (trained on ``AntGoal``'s dense "move toward this point" reward: SAC, ``recipes/train_expert_sac.py``,
or PPO, ``recipes/train_goal_ant.py``, which stalled at goal-success 0.16-0.28, ``results/goal_ant/``) steered
by a planner over the known maze / push layout, instead of the paper's 20M-step PPO on the sparse task
reward. Bundled ones (``torchrl_oirl/experts/AntMaze.pt``, ``AntPush.pt``) are used when ``--expert`` is
not given; their ``.json`` holds the command, seed, commit and success rate over 100 episodes (0.93 on Ant-Maze,
0.86 on Ant-Push, ``results/goal_ant/README.md``). For each task: demonstrations (the expert's successful episodes,
cached; ``--successful-demos false`` keeps every episode) → for each number of options K (1 = AIRL, 2, 4) train
oIRL on the task with the normal Ant → run each policy on the same task with each target body
(``BigAntMaze``, ``AmputatedAntMaze``, ...) → the table (``results.json``,
``transfer_table.{txt,csv}``, PNG plots, ``option_paths.png``: the option along the Ant's path) under
``--run-dir``. Rerunning resumes. The paper-table runs with seeds: ``benchmarks/paper_tables.py --tables
hierarchical``; their finished oIRL/AIRL policies are bundled (``torchrl_oirl/paper_policies/AntMaze/``, ``AntPush/``)
and this recipe evaluates them beside its own rows (``--paper-policies false`` skips them).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import torch

from torchrl_oirl.cli import save_config
from torchrl_oirl.runs.config import OIRLTrainingConfig
from torchrl_oirl.runs.entry import run_recipe
from torchrl_oirl.runs.experts import resolve_experts
from torchrl_oirl.runs.sweep import sweep_run_dir
from torchrl_oirl.runs.transfer import run_transfer_task
from torchrl_oirl.runs.transfer_report import write_transfer_report

TASKS = ("AntMaze", "AntPush")
BODIES = ("Big", "Amputated")


@dataclass
class OIRLAntHierarchicalConfig(OIRLTrainingConfig):
    """oIRL on the hierarchical Ant tasks with the normal body, direct policy transfer to other bodies."""

    tasks: tuple[str, ...] = field(default=TASKS, metadata={"help": f"source tasks (normal Ant), from {list(TASKS)}"})
    bodies: tuple[str, ...] = field(default=BODIES, metadata={
        "help": f"target bodies, from {list(BODIES)}: each task is evaluated as <body><task>"})
    total_frames: int = field(default=61_440, metadata={"help": "environment steps per training run"})
    expert: tuple[str, ...] = field(default=(), metadata={
        "help": "one expert .pt per task, in the order of --tasks (default: the bundled waypoint experts; "
                "recipes/train_goal_ant.py --export-composed writes them)"})
    successful_demos: bool = field(default=True, metadata={
        "help": "the demonstrations are the expert's successful episodes only (false: every episode, e.g. to try the "
                "pipeline with an expert that never reaches the goal)"})
    ground_truth_frames: int = field(default=0, metadata={
        "help": "if > 0: the ground-truth row, PPO trained this many steps on each target's own reward"})
    reward_transfer_frames: int = field(default=0, metadata={"help": "if > 0: also retrain PPO on the learned reward"})
    run_dir: str = field(default="runs/oirl_ant_hierarchical",
                         metadata={"help": "where runs, checkpoints and results go"})

    def validate(self) -> None:
        super().validate()
        if not self.tasks or any(t not in TASKS for t in self.tasks):
            raise ValueError(f"tasks must be among {list(TASKS)}, got {self.tasks}")
        if not self.bodies or any(b not in BODIES for b in self.bodies):
            raise ValueError(f"bodies must be among {list(BODIES)}, got {self.bodies}")
        if self.expert and len(self.expert) != len(self.tasks):
            raise ValueError(f"give one --expert per task ({len(self.tasks)}), got {len(self.expert)}")


PRESETS = {
    # the paper: 500 iterations of 2048 steps, 100 evaluation episodes, the full recursive loss
    "paper": {"total_frames": 1_024_000, "eval_episodes": 100, "lookahead_samples": 0},
    # seconds: for tests and CI
    "smoke": {"total_frames": 2048, "num_demos": 2, "eval_episodes": 2, "lookahead_samples": 64, "options": (1, 2),
              "paper_policies": False},
}


def run(cfg: OIRLAntHierarchicalConfig) -> dict:
    torch.set_num_threads(cfg.threads)
    t0 = time.time()
    root = sweep_run_dir(cfg.run_dir)
    experts = resolve_experts(list(cfg.tasks), cfg.expert)
    save_config(cfg, root / "config.json")
    results = [run_transfer_task(cfg, source_env=task, targets=[f"{body}{task}" for body in cfg.bodies],
                                 expert=expert, root=root / task)
               for task, expert in zip(cfg.tasks, experts)]
    columns = [f"{body}{task}" for task in cfg.tasks for body in cfg.bodies]
    title = (f"Mean return (goal reached = 1) over {cfg.eval_episodes} episodes, direct policy transfer "
             f"({cfg.total_frames} training steps, AIRL depth {cfg.airl_depth}, oIRL depth {cfg.depth}, seed {cfg.seed})")
    return write_transfer_report(root, cfg, results, columns=columns, title=title, digits=2, t0=t0)


def main(argv=None) -> dict:
    return run_recipe(OIRLAntHierarchicalConfig, run, argv, presets=PRESETS)


if __name__ == "__main__":
    main()
