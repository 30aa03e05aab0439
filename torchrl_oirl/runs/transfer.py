"""The transfer loop the recipes share: train each method on a source env, run it on the targets.

One *task* is a source env with an expert and the target envs a policy is transferred to.
:func:`run_transfer_task` does, for one task::

    expert demonstrations (cached)
    → for each number of options K (1 = AIRL): train oIRL on the source (:func:`train_and_evaluate`,
      i.e. :func:`~torchrl_oirl.runs.oirl.train_oirl`), then run the policy on the source and on every
      target (direct policy transfer, :func:`evaluate_transfer`), logging the returns
    → the expert itself on every env (:func:`add_expert_row`), optionally PPO trained on each target's
      ground-truth reward (:func:`add_ground_truth_row`), optionally reward transfer, a fresh policy on
      the learned reward (:func:`add_reward_transfer`), and the paper-budget policies bundled for the
      source env (:func:`add_paper_policy_rows`)

and returns a :class:`~torchrl_oirl.runs.task.TransferTask`, which
:func:`~torchrl_oirl.runs.transfer_report.write_transfer_report` turns into the paper's table.
``recipes/oirl_ant.py`` is the same loop written out, with the training wired piece by piece.
Recipes pass their config object (an :class:`~torchrl_oirl.runs.config.OIRLTrainingConfig`); it needs
the fields in :data:`TRAIN_FIELDS` (plus ``ground_truth_frames``/``reward_transfer_frames`` for the
optional rows).

This module also re-exports the names it held before it was split: the config
(:mod:`~torchrl_oirl.runs.config`), expert resolution (:mod:`~torchrl_oirl.runs.experts`), sweep run
dirs (:mod:`~torchrl_oirl.runs.sweep`), logging (:mod:`~torchrl_oirl.runs.logs`), the recipe entry
(:mod:`~torchrl_oirl.runs.entry`), row names (:mod:`~torchrl_oirl.runs.methods`) and the report
(:mod:`~torchrl_oirl.runs.transfer_report`).
"""
from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any, Sequence

from torchrl_oirl.objectives import PPOCLoss
from torchrl_oirl.runs.common import build_policy, family_defaults, learner_env_params, make_training_env, trainer_config
from torchrl_oirl.runs.config import TRAIN_FIELDS, OIRLTrainingConfig, validate_training_fields
from torchrl_oirl.runs.entry import recipe_command, run_recipe
from torchrl_oirl.runs.experts import MissingExpertError, resolve_experts
from torchrl_oirl.runs.logs import log_metrics, log_plots, log_table
from torchrl_oirl.runs.methods import EXPERT_ROW, GROUND_TRUTH_ROW, method_depth, method_name, method_run_dir
from torchrl_oirl.runs.oirl import evaluate_on, expert_demonstrations, train_oirl, train_on_learned_reward
from torchrl_oirl.runs.option_settings import option_settings_from
from torchrl_oirl.runs.paper_policies import bundled_paper_policies, paper_policy_rows
from torchrl_oirl.runs.sweep import sweep_run_dir
from torchrl_oirl.runs.task import TransferTask, cell_stats
from torchrl_oirl.runs.transfer_report import option_usage_table, write_transfer_report
from torchrl_oirl.trainers import OnPolicyTrainer, seed_everything

__all__ = ["OIRLTrainingConfig", "TRAIN_FIELDS", "MissingExpertError", "method_name", "method_depth",
           "method_run_dir", "EXPERT_ROW", "GROUND_TRUTH_ROW",
           "validate_training_fields", "resolve_experts", "train_and_evaluate", "train_ground_truth", "ground_truth_policy",
           "run_transfer_task", "run_recipe", "write_transfer_report", "log_metrics", "log_plots", "log_table",
           "recipe_command", "sweep_run_dir", "option_usage_table", "TransferTask", "oirl_kwargs",
           "evaluate_transfer", "add_expert_row", "add_ground_truth_row", "add_reward_transfer", "add_paper_policy_rows",
           "start_transfer_task", "transfer_methods"]


def oirl_kwargs(cfg, *, env_name: str, demos, num_options: int, seed: int, run_dir: str | Path,
                hparams: dict[str, Any] | None = None) -> dict[str, Any]:
    """:func:`~torchrl_oirl.runs.oirl.build_oirl`'s (and ``train_oirl``'s) arguments from a recipe config:
    the one place a config is taken apart into them."""
    return dict(env_name=env_name, demos=demos, num_options=num_options, depth=method_depth(cfg, num_options),
                total_frames=cfg.total_frames, seed=seed, run_dir=run_dir, device=cfg.device, logger=cfg.logger,
                lookahead_samples=cfg.lookahead_samples or None, disc_steps=cfg.disc_steps,
                options=option_settings_from(cfg), lookahead_weighting=cfg.lookahead_weighting,
                disc_lr=cfg.disc_lr, disc_replay=cfg.disc_replay, eval_episodes=min(cfg.eval_episodes, 10),
                eval_every=getattr(cfg, "eval_every", 10), progress=cfg.progress, collector=cfg.collector,
                num_workers=cfg.num_workers, compile=cfg.compile, fixed_horizon=getattr(cfg, "fixed_horizon", False),
                hparams={**asdict(cfg), **(hparams or {}), "num_options": num_options, "seed": seed})


def evaluate_transfer(cfg, actor, trainer, *, source_env: str, envs: Sequence[str], seed: int) -> dict[str, dict]:
    """Direct policy transfer: the deterministic ``actor`` on each of ``envs`` (``cfg.eval_episodes``
    episodes, seed ``seed + 1``); logs ``final/<env>/return_{mean,std}`` and ``transfer/return_mean``
    (the mean over the envs other than ``source_env``, if any) through ``trainer``'s logger.

    Returns ``evals[env]``: :func:`~torchrl_oirl.runs.oirl.evaluate_on`'s results (mean, std,
    episodes, returns, option_traces, and success on MiniGrid)."""
    evals = {env: evaluate_on(env, actor, cfg.eval_episodes, seed + 1) for env in envs}
    metrics = {f"final/{env}/return_mean": r["mean"] for env, r in evals.items()}
    metrics.update({f"final/{env}/return_std": r["std"] for env, r in evals.items()})
    targets = [env for env in envs if env != source_env]
    if targets:
        metrics["transfer/return_mean"] = sum(evals[t]["mean"] for t in targets) / len(targets)
    log_metrics(trainer, metrics)
    print("      " + ", ".join(f"{env}: {r['mean']:.3g} ± {r['std']:.2g}" for env, r in evals.items()))
    return evals


def train_and_evaluate(cfg, *, env_name: str, demos, num_options: int, seed: int, run_dir: str | Path,
                       eval_envs: Sequence[str], hparams: dict[str, Any] | None = None) -> dict[str, Any]:
    """Train oIRL with ``num_options`` on ``env_name`` (resuming from ``run_dir``), then run the
    deterministic policy on each of ``eval_envs`` (:func:`evaluate_transfer`).

    Returns :func:`~torchrl_oirl.runs.oirl.train_oirl`'s dict plus ``evals[env]`` (mean, std,
    episodes, returns, option_traces, and success on MiniGrid)."""
    out = train_oirl(**oirl_kwargs(cfg, env_name=env_name, demos=demos, num_options=num_options, seed=seed,
                                   run_dir=run_dir, hparams=hparams))
    out["evals"] = evaluate_transfer(cfg, out["actor"], out["trainer"], source_env=env_name, envs=eval_envs,
                                     seed=seed)
    return out


def train_ground_truth(env_name: str, *, total_frames: int, seed: int, run_dir: str | Path, eval_episodes: int,
                       device: str = "cpu", logger: str = "csv", progress: bool = True) -> dict[str, float]:
    """The table's ground-truth row: PPO (one option) on ``env_name``'s own reward
    (:func:`ground_truth_policy`, resumes from ``run_dir``), evaluated over ``eval_episodes``."""
    actor = ground_truth_policy(env_name, total_frames=total_frames, seed=seed, run_dir=run_dir,
                                eval_episodes=eval_episodes, device=device, logger=logger, progress=progress)
    return cell_stats(evaluate_on(env_name, actor, eval_episodes, seed + 1))


def ground_truth_policy(env_name: str, *, total_frames: int, seed: int, run_dir: str | Path, eval_episodes: int = 10,
                        device: str = "cpu", logger: str = "csv", progress: bool = True, compile: bool = False,
                        fixed_horizon: bool = False):
    """PPO (one option) trained on ``env_name``'s own reward; resumes from ``run_dir`` (a finished run
    only loads its weights; ``compile``: :attr:`OnPolicyConfig.compile`; ``fixed_horizon``: the training envs run
    each episode to its time limit, as the reward-transfer runs' do — evaluation keeps the env's own rule).
    Returns the actor."""
    seed_everything(seed)  # before the networks: their initial weights come from torch's generator
    n_envs = family_defaults(env_name).num_envs
    train = learner_env_params(env_name, fixed_horizon)
    env_fn = lambda: make_training_env(env_name, 1, num_envs=n_envs, **train)  # noqa: E731
    spec_env = env_fn()  # for the policy's specs only: the trainer builds its own envs
    actor, critic, _ = build_policy(spec_env, 1, env_name)
    spec_env.close()
    trainer = OnPolicyTrainer(
        env_fn=env_fn, eval_env_fn=lambda: make_training_env(env_name, 1, num_envs=min(eval_episodes, 10)),
        actor=actor, critic=critic, loss=PPOCLoss(actor, critic),
        config=trainer_config(env_name, total_frames=total_frames, seed=seed, device=device, eval_every=0,
                              eval_episodes=min(eval_episodes, 10), progress=progress, compile=compile),
        run_dir=run_dir, logger=logger, exp_name=Path(run_dir).name,
    )
    trainer.train()
    return actor


def add_expert_row(cfg, task: TransferTask, expert_actor) -> None:
    """The expert (the source policy) on every env of ``task``: its :data:`EXPERT_ROW`."""
    print(f"[{task.source}] expert (source policy) on {', '.join(task.envs)}")
    task.add_row(EXPERT_ROW, {env: evaluate_on(env, expert_actor, cfg.eval_episodes, cfg.seed + 1)
                              for env in task.envs})


def add_ground_truth_row(cfg, task: TransferTask, root: str | Path) -> None:
    """If ``cfg.ground_truth_frames > 0``: the :data:`GROUND_TRUTH_ROW`, PPO trained on each target's
    own reward (under ``root/ground_truth/<target>``; the source's cell is the expert's)."""
    frames = getattr(cfg, "ground_truth_frames", 0)
    if frames <= 0:
        return
    row = task.values[GROUND_TRUTH_ROW] = {task.source: task.values[EXPERT_ROW][task.source]}
    for target in task.targets:
        print(f"[{task.source}] ground truth: PPO on {target}'s reward, {frames} steps")
        row[target] = train_ground_truth(
            target, total_frames=frames, seed=cfg.seed, run_dir=Path(root) / "ground_truth" / target,
            eval_episodes=cfg.eval_episodes, device=cfg.device, logger=cfg.logger, progress=cfg.progress)


def add_reward_transfer(cfg, task: TransferTask, learned: dict[str, tuple[Any, Any]], root: str | Path) -> None:
    """If ``cfg.reward_transfer_frames > 0``: for each method of ``learned`` (``name → (actor,
    discriminator)``) and target, a fresh PPO policy trained on the learned reward (under
    ``root/reward_transfer/K<k>-<target>``), evaluated on the target's ground-truth reward. With
    ``cfg.fixed_horizon`` its training envs run to the time limit and the learned reward is standardised
    (:func:`~torchrl_oirl.runs.oirl.learned_reward_env`)."""
    frames = getattr(cfg, "reward_transfer_frames", 0)
    if frames <= 0:
        return
    for name, (actor, discriminator) in learned.items():
        for target in task.targets:
            print(f"[{task.source}] reward transfer: PPO on {target} with {name}'s learned reward")
            task.reward_transfer.setdefault(name, {})[target] = train_on_learned_reward(
                target_env=target, discriminator=discriminator,
                option_selector=actor.selector if actor.num_options > 1 else None, total_frames=frames,
                seed=cfg.seed, run_dir=Path(root) / "reward_transfer" / f"K{actor.num_options}-{target}",
                eval_episodes=cfg.eval_episodes, progress=cfg.progress, logger=cfg.logger,
                # standardised where that leaves the best policy unchanged: at a fixed horizon
                fixed_horizon=getattr(cfg, "fixed_horizon", False), standardize=getattr(cfg, "fixed_horizon", False))


def add_paper_policy_rows(cfg, task: TransferTask) -> None:
    """If ``cfg.paper_policies``: every paper-budget policy bundled for ``task.source``
    (:mod:`~torchrl_oirl.runs.paper_policies`) on each env of ``task`` it is meant for, ``cfg.eval_episodes``
    episodes each, into ``task.paper_policies`` (mean ± std over the bundled seeds)."""
    if not getattr(cfg, "paper_policies", False):
        return
    found = bundled_paper_policies(task.source)
    if not found:
        return
    print(f"[{task.source}] the {len(found)} bundled paper-budget policies on {', '.join(task.envs)}")
    task.paper_policies = paper_policy_rows(task.source, task.envs, cfg.eval_episodes, cfg.seed + 1)


def start_transfer_task(cfg, *, source_env: str, targets: Sequence[str], expert: str):
    """The transfer loop's first step: ``cfg.num_demos`` demonstrations of ``expert`` on ``source_env``
    (cached, seed ``cfg.seed``; with ``cfg.successful_demos``, where the config has it, or by default on Ant-Maze /
    Ant-Push, its successful episodes only) and the :class:`~torchrl_oirl.runs.task.TransferTask` they open.
    Returns ``(task, demos, expert_actor)``."""
    print(f"[{source_env}] expert demonstrations: {cfg.num_demos} trajectories of {expert!r}")
    demos, demo_meta, expert_actor, expert_meta = expert_demonstrations(
        source_env, expert, cfg.num_demos, cfg.seed, successful_only=getattr(cfg, "successful_demos", None))
    print(f"      {demo_meta['num_transitions']} transitions, expert return {demo_meta['expert_return_mean']:.3g}")
    return TransferTask.from_demonstrations(source_env, targets, expert_meta, demo_meta), demos, expert_actor


def transfer_methods(cfg, task: TransferTask):
    """``(k, depth, name)`` for each number of options of ``cfg.options`` (K = 1: AIRL), announcing each run."""
    for k in cfg.options:
        depth = method_depth(cfg, k)
        name = method_name(k, depth)
        print(f"[{task.source}] training {name}, {cfg.total_frames} steps; "
              f"then direct policy transfer to {', '.join(task.targets)}")
        yield k, depth, name


def run_transfer_task(cfg, *, source_env: str, targets: Sequence[str], expert: str,
                      root: str | Path) -> TransferTask:
    """Train every K of ``cfg.options`` on ``source_env`` and evaluate on ``[source_env, *targets]``.

    Writes each training run under ``root/K<k>-depth<d>`` (rerunning resumes them). Returns the
    :class:`~torchrl_oirl.runs.task.TransferTask` for :func:`write_transfer_report`: ``values[row][env]``
    (mean, std, episodes, returns), ``histories``, option ``traces`` (on the last target),
    expert/demo metadata and the optional ``reward_transfer`` results.
    """
    root = Path(root)
    task, demos, expert_actor = start_transfer_task(cfg, source_env=source_env, targets=targets, expert=expert)
    learned = {}
    for k, depth, name in transfer_methods(cfg, task):
        out = train_and_evaluate(cfg, env_name=source_env, demos=demos, num_options=k, seed=cfg.seed,
                                 run_dir=method_run_dir(root, k, depth), eval_envs=task.envs,
                                 hparams={"source_env": source_env})
        task.add_method(name, out["evals"], out["history"])
        learned[name] = out["actor"], out["discriminator"]
    add_expert_row(cfg, task, expert_actor)
    add_ground_truth_row(cfg, task, root)
    add_reward_transfer(cfg, task, learned, root)
    add_paper_policy_rows(cfg, task)
    return task
