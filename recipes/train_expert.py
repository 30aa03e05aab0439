"""Train an expert with PPO (PPOC with one option) on the ground-truth reward of any registered env.

    python recipes/train_expert.py --env Ant --total-frames 2000000 --seed 0
    python recipes/train_expert.py --env Ant --export torchrl_oirl/experts/Ant.pt   # bundle it

Checkpoints go to ``<run_dir>/checkpoints/latest.pt``; rerunning the same command resumes.
"""
from __future__ import annotations

import json
import shlex
import sys
from dataclasses import asdict, dataclass, field

import torch

from torchrl_oirl.cli import parse_config, save_config
from torchrl_oirl.experts import save_expert
from torchrl_oirl.objectives import PPOCLoss
from torchrl_oirl.runs import build_policy, family_defaults, git_commit, make_training_env, trainer_config
from torchrl_oirl.runs.curves import learning_curve
from torchrl_oirl.trainers import OnPolicyTrainer, evaluate_policy, seed_everything
from torchrl_oirl.trainers.on_policy import EVAL_SEED_OFFSET


@dataclass
class ExpertConfig:
    """Expert training on the ground-truth reward (paper: PPO, 2M steps on the gait envs)."""

    env: str = field(default="Ant", metadata={"help": "registered env name (torchrl_oirl.envs.registered_envs())"})
    total_frames: int = field(default=2_000_000, metadata={"help": "environment steps"})
    num_options: int = field(default=1, metadata={"help": "1 = PPO; >1 trains a PPOC expert"})
    num_envs: int = field(default=0, metadata={"help": "envs per collector (0 = the family default)"})
    seed: int = field(default=0, metadata={"help": "seed of torch, numpy and the envs"})
    device: str = field(default="cpu", metadata={"help": "device of the networks"})
    logger: str = field(default="csv", metadata={"help": "csv | wandb | none"})
    run_dir: str = field(default="", metadata={"help": "run directory (default runs/expert-<env>-s<seed>)"})
    eval_every: int = field(default=10, metadata={"help": "iterations between evaluations"})
    eval_episodes: int = field(default=10, metadata={"help": "episodes per evaluation"})
    export: str = field(default="", metadata={"help": "write the final policy as an expert file (.pt + .json)"})
    threads: int = field(default=1, metadata={"help": "torch threads"})
    compile: bool = field(default=False, metadata={"help": "torch.compile the update's minibatch steps (~2x faster "
                                                           "updates on CPU after ~10-60 s of compilation)"})

    def validate(self) -> None:
        if self.total_frames < 1:
            raise ValueError(f"total_frames must be >= 1, got {self.total_frames}")
        if self.num_options < 1:
            raise ValueError(f"num_options must be >= 1, got {self.num_options}")
        if self.logger not in ("csv", "wandb", "none"):
            raise ValueError(f"logger must be csv, wandb or none, got {self.logger!r}")
        family_defaults(self.env)  # unknown env → clear error


def main(argv=None) -> dict:
    cfg = parse_config(ExpertConfig, argv)
    torch.set_num_threads(cfg.threads)
    run_dir = cfg.run_dir or f"runs/expert-{cfg.env}-s{cfg.seed}"
    save_config(cfg, f"{run_dir}/config.json")
    num_envs = cfg.num_envs or family_defaults(cfg.env).num_envs
    env_fn = lambda: make_training_env(cfg.env, cfg.num_options, num_envs=num_envs)  # noqa: E731
    eval_fn = lambda: make_training_env(cfg.env, cfg.num_options, num_envs=min(cfg.eval_episodes, 10))  # noqa: E731
    seed_everything(cfg.seed)  # before the networks: their initial weights come from torch's generator
    actor, critic, arch = build_policy(env_fn(), cfg.num_options, cfg.env)
    trainer = OnPolicyTrainer(
        env_fn=env_fn, eval_env_fn=eval_fn, actor=actor, critic=critic, loss=PPOCLoss(actor, critic),
        config=trainer_config(cfg.env, total_frames=cfg.total_frames, seed=cfg.seed, device=cfg.device,
                              eval_every=cfg.eval_every, eval_episodes=cfg.eval_episodes, compile=cfg.compile),
        run_dir=run_dir, logger=cfg.logger, exp_name=f"expert-{cfg.env}", hparams=asdict(cfg),
    )
    history = trainer.train()
    final_env = eval_fn()
    final_env.set_seed(cfg.seed + EVAL_SEED_OFFSET)  # an unseeded env would draw its starts from OS entropy
    final = evaluate_policy(final_env, actor, cfg.eval_episodes, deterministic=True)
    result = {
        "env": cfg.env, "seed": cfg.seed, "frames": trainer.frames,
        "final_return_mean": float(final["returns"].mean()), "final_return_std": float(final["returns"].std(unbiased=False)),
        "episodes": cfg.eval_episodes, "command": "python " + " ".join(shlex.quote(a) for a in sys.argv),
        "commit": git_commit(),
        # the periodic deterministic evaluations: (frames, mean return), bundled with the expert
        "curve": learning_curve(history, "eval/return_mean"),
    }
    (trainer.run_dir / "results.json").write_text(json.dumps(result, indent=2))
    print(json.dumps(result, indent=2))
    if cfg.export:
        save_expert(cfg.export, actor, env_name=cfg.env, arch=arch, metadata=result)
        print(f"expert written to {cfg.export}")
    return result


if __name__ == "__main__":
    main()
