"""oIRL on Ant, evaluated by direct policy transfer to BigAnt and Amputated Ant (the paper's Table 1).

    python recipes/oirl_ant.py                  # bundled expert, small budget (~15 min on 2 cores)
    python recipes/oirl_ant.py --preset paper   # the paper's scale (hours)

Steps: expert demonstrations (cached) → for each number of options K (1 = AIRL, 2, 4) train
oIRL with the recursive discriminator loss → run each policy on the target bodies → print
and write the table (``results.json``, ``transfer_table.csv``, PNG plots) under ``--run-dir``.
Rerunning the same command resumes interrupted trainings from their checkpoints.
"""
from __future__ import annotations

import json
import shlex
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch

from torchrl_oirl.cli import parse_config, save_config
from torchrl_oirl.runs import git_commit
from torchrl_oirl.runs.oirl import evaluate_on, expert_demonstrations, train_oirl, train_on_learned_reward
from torchrl_oirl.runs.report import (
    format_table,
    plot_learning_curves,
    plot_option_usage,
    plot_transfer_bars,
    write_json,
    write_table_csv,
)


@dataclass
class OIRLTransferConfig:
    """oIRL on a source body, direct policy transfer to target bodies."""

    source_env: str = field(default="Ant", metadata={"help": "env the expert and the learner train on"})
    targets: tuple[str, ...] = field(default=("BigAnt", "AmputatedAnt"), metadata={"help": "transfer envs"})
    options: tuple[int, ...] = field(default=(1, 2, 4), metadata={"help": "numbers of options (1 = AIRL)"})
    depth: int = field(default=1, metadata={"help": "recursion depth of the discriminator loss (0 = AIRL per option)"})
    total_frames: int = field(default=61_440, metadata={"help": "environment steps per training run"})
    expert: str = field(default="", metadata={"help": "bundled expert name or .pt path (default: the source env's)"})
    num_demos: int = field(default=50, metadata={"help": "expert trajectories (paper: 50)"})
    eval_episodes: int = field(default=10, metadata={"help": "episodes per transfer evaluation (paper: 100)"})
    lookahead_samples: int = field(default=512, metadata={"help": "transitions expanded by the lookahead (0 = all)"})
    disc_steps: int = field(default=1, metadata={"help": "discriminator updates per batch"})
    deliberation_cost: float = field(default=0.1, metadata={"help": "PPOC deliberation cost ξ"})
    reward_transfer_frames: int = field(default=0, metadata={"help": "if > 0: also retrain PPO on the learned reward"})
    seed: int = field(default=0, metadata={"help": "seed"})
    device: str = field(default="cpu", metadata={"help": "device of the networks"})
    logger: str = field(default="csv", metadata={"help": "csv | wandb | none"})
    collector: str = field(default="single", metadata={"help": "single | multisync | ray"})
    num_workers: int = field(default=2, metadata={"help": "collector workers for multisync/ray"})
    run_dir: str = field(default="runs/oirl_ant", metadata={"help": "where runs, checkpoints and results go"})
    threads: int = field(default=1, metadata={"help": "torch threads"})
    progress: bool = field(default=True, metadata={"help": "progress bars"})

    def validate(self) -> None:
        if not self.options or any(k < 1 for k in self.options):
            raise ValueError(f"options must be positive integers, got {self.options}")
        if self.depth < 0:
            raise ValueError(f"depth must be >= 0, got {self.depth}")
        if self.total_frames < 1 or self.num_demos < 1 or self.eval_episodes < 1:
            raise ValueError("total_frames, num_demos and eval_episodes must be >= 1")
        if self.logger not in ("csv", "wandb", "none"):
            raise ValueError(f"logger must be csv, wandb or none, got {self.logger!r}")
        if self.collector not in ("single", "multisync", "ray"):
            raise ValueError(f"collector must be single, multisync or ray, got {self.collector!r}")


PRESETS = {
    # the paper: 500 iterations of 2048 steps, 100 evaluation episodes, the full recursive loss
    "paper": {"total_frames": 1_024_000, "eval_episodes": 100, "lookahead_samples": 0,
              "reward_transfer_frames": 1_000_000},
    # seconds: for tests and CI
    "smoke": {"total_frames": 2048, "num_demos": 2, "eval_episodes": 2, "lookahead_samples": 64, "options": (1, 2)},
}


def run(cfg: OIRLTransferConfig) -> dict:
    torch.set_num_threads(cfg.threads)
    t0 = time.time()
    root = Path(cfg.run_dir)
    save_config(cfg, root / "config.json")
    expert = cfg.expert or cfg.source_env
    print(f"[1/3] expert demonstrations: {cfg.num_demos} trajectories of {expert!r} on {cfg.source_env}")
    demos, demo_meta, expert_actor, expert_meta = expert_demonstrations(cfg.source_env, expert, cfg.num_demos, cfg.seed)
    print(f"      {demo_meta['num_transitions']} transitions, expert return {demo_meta['expert_return_mean']:.1f}")

    methods, histories, traces = {}, {}, {}
    for k in cfg.options:
        name = "AIRL (K=1)" if k == 1 else f"oIRL (K={k})"
        print(f"[2/3] training {name}, depth {cfg.depth}, {cfg.total_frames} steps")
        out = train_oirl(env_name=cfg.source_env, demos=demos, num_options=k, depth=cfg.depth,
                         total_frames=cfg.total_frames, seed=cfg.seed, run_dir=root / f"K{k}", device=cfg.device,
                         logger=cfg.logger, lookahead_samples=cfg.lookahead_samples or None,
                         disc_steps=cfg.disc_steps, deliberation_cost=cfg.deliberation_cost,
                         eval_episodes=min(cfg.eval_episodes, 10), progress=cfg.progress, collector=cfg.collector,
                         num_workers=cfg.num_workers, hparams={**asdict(cfg), "num_options": k})
        methods[name] = out
        histories[name] = out["history"]

    print("[3/3] direct policy transfer")
    columns = [cfg.source_env, *cfg.targets]
    table, values = {}, {}
    for name, out in methods.items():
        table[name], values[name] = {}, {}
        for target in columns:
            res = evaluate_on(target, out["actor"], cfg.eval_episodes, cfg.seed + 1)
            table[name][target] = f"{res['mean']:.1f} ± {res['std']:.1f}"
            values[name][target] = (res["mean"], res["std"])
            if target == columns[-1]:
                traces[name] = res["option_trace"][:300]
    table["Expert (source policy)"], values["Expert (source policy)"] = {}, {}
    for target in columns:
        res = evaluate_on(target, expert_actor, cfg.eval_episodes, cfg.seed + 1)
        table["Expert (source policy)"][target] = f"{res['mean']:.1f} ± {res['std']:.1f}"
        values["Expert (source policy)"][target] = (res["mean"], res["std"])

    reward_transfer = {}
    if cfg.reward_transfer_frames > 0:
        for name, out in methods.items():
            for target in cfg.targets:
                res = train_on_learned_reward(target_env=target, discriminator=out["discriminator"],
                                              option_selector=out["actor"].selector if out["actor"].num_options > 1 else None,
                                              total_frames=cfg.reward_transfer_frames, seed=cfg.seed,
                                              run_dir=root / "reward_transfer" / f"{name.split()[0]}-{target}",
                                              eval_episodes=cfg.eval_episodes, progress=cfg.progress)
                reward_transfer.setdefault(name, {})[target] = res

    title = (f"Mean return over {cfg.eval_episodes} episodes, direct policy transfer "
             f"({cfg.total_frames} training steps, depth {cfg.depth}, seed {cfg.seed})")
    text = format_table(table, columns, title)
    print("\n" + text)
    write_table_csv(root / "transfer_table.csv", table, columns)
    (root / "transfer_table.txt").write_text(text + "\n")
    plot_transfer_bars(root / "transfer.png", values, "Direct policy transfer")
    plot_learning_curves(root / "learning_curves.png",
                         {n: [(h["frames"], h["train/env_reward_mean"]) for h in hist if "train/env_reward_mean" in h]
                          for n, hist in histories.items()},
                         "ground-truth reward per step (training batches)", f"oIRL on {cfg.source_env}")
    plot_option_usage(root / "option_usage.png", traces, f"active option over an episode on {columns[-1]}")
    result = {
        "config": asdict(cfg), "command": "python " + " ".join(shlex.quote(a) for a in sys.argv),
        "commit": git_commit(), "seconds": time.time() - t0, "expert": expert_meta, "demos": {
            k: demo_meta[k] for k in ("num_trajectories", "num_transitions", "expert_return_mean", "expert_return_std")},
        "direct_transfer": {n: {t: {"mean": m, "std": s} for t, (m, s) in v.items()} for n, v in values.items()},
        "reward_transfer": reward_transfer, "table": text,
    }
    write_json(root / "results.json", result)
    print(f"\nresults: {root / 'results.json'} ({result['seconds']:.0f} s)")
    return result


def main(argv=None) -> dict:
    return run(parse_config(OIRLTransferConfig, argv, presets=PRESETS))


if __name__ == "__main__":
    main()
