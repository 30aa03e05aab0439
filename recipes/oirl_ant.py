"""oIRL on Ant, evaluated by direct policy transfer to BigAnt and Amputated Ant (the paper's Table 1).

    python recipes/oirl_ant.py                  # bundled expert, 60 iterations per method (~10 min on one core)
    python recipes/oirl_ant.py --preset paper   # the paper's scale (hours)

The method, top to bottom, every step reading the one config object (``OIRLTransferConfig``):

1. expert demonstrations of the bundled Ant expert (cached on disk);
2. for each number of options K (1 = AIRL, 2, 4), :func:`build` one run: the policy over options,
   the per-option AIRL discriminator, the recursive discriminator loss, ``OIRLLoss`` wrapping
   ``PPOCLoss``, the ``DiscriminatorHook`` and the trainer; then train it on Ant;
3. direct policy transfer: each policy, and the expert, on Ant, BigAnt and AmputatedAnt (with
   ``--ground-truth-frames`` / ``--reward-transfer-frames``: PPO on each target's own reward, and a
   fresh policy on the learned reward);
4. the paper-budget policies bundled for the source body (``torchrl_oirl/paper_policies``, the runs of
   ``benchmarks/paper_tables.py``'s gait table), evaluated on every body in this run;
5. the tables, printed and written (``results.json``, ``transfer_table.{txt,csv}``, PNG plots) under
   ``--run-dir``. Rerunning the same command resumes interrupted trainings from their checkpoints.

:func:`build` is the wiring of :func:`torchrl_oirl.runs.oirl.build_oirl` written out with the same
builders; ``build_oirl`` is that wiring as one function, which the other recipes (through
:func:`torchrl_oirl.runs.transfer.run_transfer_task`) and the benchmarks call.
``test/test_recipe_wiring.py`` checks that both build and train the same run.
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch

from torchrl_oirl.cli import save_config
from torchrl_oirl.envs import make_env
from torchrl_oirl.objectives import OIRLLoss, PPOCLoss, RecursiveDiscriminatorLoss
from torchrl_oirl.runs.common import (build_policy, family_defaults, learner_env_params, make_collector_fn,
                                     make_training_env, trainer_config)
from torchrl_oirl.runs.config import OIRLTrainingConfig
from torchrl_oirl.runs.entry import run_recipe
from torchrl_oirl.runs.experts import resolve_experts
from torchrl_oirl.runs.methods import method_depth, method_run_dir
from torchrl_oirl.runs.oirl import make_discriminator, make_option_posterior
from torchrl_oirl.runs.sweep import sweep_run_dir
from torchrl_oirl.runs.transfer import (add_expert_row, add_ground_truth_row, add_paper_policy_rows, add_reward_transfer,
                                       evaluate_transfer, start_transfer_task, transfer_methods)
from torchrl_oirl.runs.transfer_report import write_transfer_report
from torchrl_oirl.trainers import DiscriminatorHook, OnPolicyTrainer, OptionDiversityHook, seed_everything


@dataclass
class OIRLTransferConfig(OIRLTrainingConfig):
    """oIRL on a source body, direct policy transfer to target bodies."""

    source_env: str = field(default="Ant", metadata={"help": "env the expert and the learner train on"})
    targets: tuple[str, ...] = field(default=("BigAnt", "AmputatedAnt"), metadata={"help": "transfer envs"})
    total_frames: int = field(default=122_880, metadata={"help": "environment steps per training run (60 iterations: "
                                                                  "the learners' curves rise within it)"})
    expert: str = field(default="", metadata={"help": "bundled expert name or .pt path (default: the source env's)"})
    reward_transfer_frames: int = field(default=0, metadata={"help": "if > 0: also retrain PPO on the learned reward"})
    ground_truth_frames: int = field(default=0, metadata={"help": "if > 0: the ground-truth row is PPO trained on "
                                                                  "each target's reward (paper: 2M steps)"})
    run_dir: str = field(default="runs/oirl_ant", metadata={"help": "where runs, checkpoints and results go"})
    compile: bool = field(default=True, metadata={
        "help": "torch.compile the update's minibatch steps (the main job's default: ~1.8x faster updates on CPU "
                "after ~10-60 s of compilation; float rounding differs from eager)"})


PRESETS = {
    # the paper: 500 iterations of 2048 steps, 100 evaluation episodes, the full recursive loss
    "paper": {"total_frames": 1_024_000, "eval_episodes": 100, "lookahead_samples": 0,
              "reward_transfer_frames": 1_000_000, "ground_truth_frames": 2_000_000},
    # seconds: for tests and CI
    "smoke": {"total_frames": 2048, "num_demos": 2, "eval_episodes": 2, "lookahead_samples": 64, "options": (1, 2),
              "paper_policies": False, "compile": False},
}


def build(cfg: OIRLTransferConfig, k: int, demos, run_dir: Path):
    """One method's run with ``k`` options on ``cfg.source_env``, wired and not yet trained:
    ``(actor, discriminator, trainer)``. ``trainer.train()`` resumes from ``run_dir``'s checkpoint."""
    env_name, depth, opts = cfg.source_env, method_depth(cfg, k), cfg.option_settings()
    n_envs, n_eval = family_defaults(env_name).num_envs, min(cfg.eval_episodes, 10)
    seed_everything(cfg.seed)  # before the networks: their initial weights come from torch's generator
    # the generator's envs: the registered env + InitTracker, OptionCarry, RewardSum
    learner = learner_env_params(env_name, cfg.fixed_horizon)  # the learner's envs; evaluation keeps the env's own rule
    env_fn = lambda: make_training_env(env_name, k, num_envs=n_envs, **learner)  # noqa: E731
    env = env_fn()
    # the policy over options: π_Ω(ω|s), intra-option π_ω(a|s), terminations β_ω(s), and the critic
    actor, critic, _ = build_policy(env, k, env_name, **opts.policy_kwargs())
    # one AIRL reward head per option: f_ω(s, a, s') = g_ω(s) + γ h(s') − h(s)
    disc = make_discriminator(env_name, env, k, actor)
    # the discriminator's loss, looking `depth` steps ahead through real env.step calls from stored states
    d_loss = RecursiveDiscriminatorLoss(
        disc, actor, depth=depth, lookahead_samples=cfg.lookahead_samples or None,
        lookahead_weighting=cfg.lookahead_weighting,
        lookahead_env_fn=(lambda n: make_env(env_name, num_envs=n, **learner)) if depth > 0 else None)
    # the policy's loss: PPOC on the learned reward r_ω = f_ω − log π_ω(a|s) instead of the env's
    loss = OIRLLoss(PPOCLoss(actor, critic, **opts.loss_kwargs()), disc)
    # Algorithm 1, lines 4–13, on every batch: discriminator steps on (expert, batch), then relabel the batch
    hooks = [DiscriminatorHook(d_loss, loss, demos, steps=cfg.disc_steps, lr=cfg.disc_lr,
                               replay_batches=cfg.disc_replay)]
    if opts.diversity_coeff > 0 and k > 1:  # optional bonus that keeps options apart, after the relabelling
        hooks.append(OptionDiversityHook(make_option_posterior(env_name, env, k, actor), actor,
                                         coeff=opts.diversity_coeff, reward_key=loss.tensor_keys.reward))
    env.close()
    # collect → hooks → option-aware GAE → PPOC epochs → normaliser update; evaluations, logs, checkpoints
    trainer = OnPolicyTrainer(
        env_fn=env_fn, eval_env_fn=lambda: make_training_env(env_name, k, num_envs=n_eval), actor=actor,
        critic=critic, loss=loss, batch_hooks=hooks,
        config=trainer_config(env_name, total_frames=cfg.total_frames, seed=cfg.seed, device=cfg.device,
                              eval_every=10, eval_episodes=n_eval, progress=cfg.progress,
                              termination_lr=opts.termination_lr, compile=cfg.compile),
        run_dir=run_dir, logger=cfg.logger, exp_name=run_dir.name,
        collector_fn=make_collector_fn(cfg.collector, cfg.num_workers), hparams={**asdict(cfg), "num_options": k})
    return actor, disc, trainer


def run(cfg: OIRLTransferConfig) -> dict:
    torch.set_num_threads(cfg.threads)
    t0 = time.time()
    root = sweep_run_dir(cfg.run_dir)
    (expert,) = resolve_experts([cfg.source_env], (cfg.expert,) if cfg.expert else ())
    save_config(cfg, root / "config.json")

    # 1. expert demonstrations: flat (observation, action, next observation, terminated) transitions
    task, demos, expert_actor = start_transfer_task(cfg, source_env=cfg.source_env, targets=cfg.targets,
                                                    expert=expert)

    # 2. each method (K = 1: AIRL): build it, train it on the source body; 3. direct transfer to every body
    learned = {}
    for k, depth, name in transfer_methods(cfg, task):
        actor, disc, trainer = build(cfg, k, demos, method_run_dir(root, k, depth))
        history = trainer.train()
        evals = evaluate_transfer(cfg, actor, trainer, source_env=cfg.source_env, envs=task.envs, seed=cfg.seed)
        task.add_method(name, evals, history)
        learned[name] = actor, disc
    add_expert_row(cfg, task, expert_actor)  # the reference rows
    add_ground_truth_row(cfg, task, root)
    add_reward_transfer(cfg, task, learned, root)
    # 4. the paper-budget policies bundled for the source body, evaluated here on every body
    add_paper_policy_rows(cfg, task)

    # 5. the tables
    title = (f"Mean return over {cfg.eval_episodes} episodes, direct policy transfer "
             f"({cfg.total_frames} training steps, AIRL depth {cfg.airl_depth}, oIRL depth {cfg.depth}, seed {cfg.seed})")
    # learning curves: the ground-truth return of the training episodes that end in each iteration
    return write_transfer_report(root, cfg, [task], columns=task.envs, title=title, digits=1, t0=t0,
                                 curve_key="train/episode_return",
                                 curve_label="ground-truth return of the training episodes (per iteration)")


def main(argv=None) -> dict:
    return run_recipe(OIRLTransferConfig, run, argv, presets=PRESETS)


if __name__ == "__main__":
    main()
