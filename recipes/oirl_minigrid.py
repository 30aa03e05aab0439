"""oIRL on the MiniGrid mazes, evaluated by direct policy transfer (the paper's Table 2).

    python recipes/oirl_minigrid.py                  # bundled experts, small budget
    python recipes/oirl_minigrid.py --preset paper   # the paper's scale
    python recipes/oirl_minigrid.py --tasks LavaCrossing --options 4 --deliberation-cost 0.05

Tasks: ``LavaCrossing`` (train on LavaCrossing-M, the opening in the middle → transfer to
LavaCrossing-R, the opening on the right) and ``FlowerMaze`` (train on FlowerMaze-R, the
right petal blocked → transfer to FlowerMaze-T, the top one blocked). For each task:
demonstrations of the bundled expert (cached) → for each number of options K (1 = AIRL, 2, 4)
train oIRL → run each policy on the target maze → the table (``results.json``,
``transfer_table.{txt,csv}``, PNG plots) under ``--run-dir``. Rerunning the same command
resumes interrupted trainings from their checkpoints.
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

TASKS = {
    "LavaCrossing": ("LavaCrossing-M", "LavaCrossing-R"),
    "FlowerMaze": ("FlowerMaze-R", "FlowerMaze-T"),
}
"""task → (source maze the expert and the learner train on, target maze)."""


@dataclass
class OIRLMiniGridConfig(OIRLTrainingConfig):
    """oIRL on the MiniGrid training mazes, direct policy transfer to the changed mazes."""

    tasks: tuple[str, ...] = field(default=("LavaCrossing", "FlowerMaze"),
                                   metadata={"help": f"transfer tasks, from {sorted(TASKS)}"})
    total_frames: int = field(default=100_352, metadata={"help": "environment steps per training run"})
    expert: tuple[str, ...] = field(default=(), metadata={
        "help": "one bundled expert name or .pt path per task (default: the bundled expert of each source maze)"})
    ground_truth_frames: int = field(default=0, metadata={
        "help": "if > 0: the ground-truth row, PPO trained this many steps on each target maze's own reward"})
    reward_transfer_frames: int = field(default=0, metadata={"help": "if > 0: also retrain PPO on the learned reward"})
    run_dir: str = field(default="runs/oirl_minigrid", metadata={"help": "where runs, checkpoints and results go"})

    def validate(self) -> None:
        super().validate()
        unknown = [t for t in self.tasks if t not in TASKS]
        if not self.tasks or unknown:
            raise ValueError(f"tasks must be among {sorted(TASKS)}, got {self.tasks}")
        if self.expert and len(self.expert) != len(self.tasks):
            raise ValueError(f"give one --expert per task ({len(self.tasks)}), got {len(self.expert)}")


PRESETS = {
    # the paper: 500 iterations of 2048 steps, 10 evaluation runs, the full recursive loss, PPO ground truth
    "paper": {"total_frames": 1_024_000, "eval_episodes": 10, "lookahead_samples": 0, "ground_truth_frames": 1_024_000},
    # seconds: for tests and CI
    "smoke": {"total_frames": 2048, "num_demos": 2, "eval_episodes": 2, "lookahead_samples": 64, "options": (1, 2)},
}


def run(cfg: OIRLMiniGridConfig) -> dict:
    torch.set_num_threads(cfg.threads)
    t0 = time.time()
    root = sweep_run_dir(cfg.run_dir)
    sources = [TASKS[t][0] for t in cfg.tasks]
    experts = resolve_experts(sources, cfg.expert)
    save_config(cfg, root / "config.json")
    results = [run_transfer_task(cfg, source_env=TASKS[task][0], targets=[TASKS[task][1]], expert=expert,
                                 root=root / task)
               for task, expert in zip(cfg.tasks, experts)]
    columns = [TASKS[t][1] for t in cfg.tasks]
    title = (f"Mean return over {cfg.eval_episodes} episodes, direct policy transfer "
             f"({cfg.total_frames} training steps, AIRL depth {cfg.airl_depth}, oIRL depth {cfg.depth}, seed {cfg.seed})")
    return write_transfer_report(root, cfg, results, columns=columns, title=title, digits=2, t0=t0)


def main(argv=None) -> dict:
    return run_recipe(OIRLMiniGridConfig, run, argv, presets=PRESETS)


if __name__ == "__main__":
    main()
