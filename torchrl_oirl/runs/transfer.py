"""The loop the transfer recipes share, and its report.

One *task* is a source env with an expert and the target envs a policy is transferred to.
:func:`run_transfer_task` does, for one task::

    expert demonstrations (cached)
    → for each number of options K (1 = AIRL): train oIRL on the source, then run the policy
      on the source and on every target (direct policy transfer), logging the returns
    → the expert itself on every env, optionally PPO trained on each target's ground-truth
      reward, optionally reward transfer (a fresh policy on the learned reward)

and :func:`write_transfer_report` turns one or more tasks into the paper's table (rows:
methods, columns: the envs the recipe names), ``transfer_table.{txt,csv}``, PNG plots and
``results.json``. Recipes pass their config object; it needs the fields in
:data:`TRAIN_FIELDS` (plus ``ground_truth_frames``/``reward_transfer_frames`` for the
optional rows).
"""
from __future__ import annotations

import math
import os
import shlex
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from torchrl_oirl.experts import bundled_experts, expert_path
from torchrl_oirl.objectives import PPOCLoss
from torchrl_oirl.objectives.discriminator_loss import LOOKAHEAD_WEIGHTINGS
from torchrl_oirl.runs.common import build_policy, family_defaults, git_commit, make_training_env, trainer_config
from torchrl_oirl.runs.curves import learning_curve
from torchrl_oirl.runs.option_settings import option_settings_from
from torchrl_oirl.runs.oirl import evaluate_on, expert_demonstrations, train_oirl, train_on_learned_reward
from torchrl_oirl.runs.report import (
    format_table,
    plot_learning_curves,
    plot_option_usage,
    plot_transfer_bars,
    write_json,
    write_table_csv,
    write_text,
)
from torchrl_oirl.trainers import OnPolicyTrainer, seed_everything

__all__ = ["OIRLTrainingConfig", "TRAIN_FIELDS", "MissingExpertError", "method_name", "method_depth",
           "method_run_dir", "EXPERT_ROW", "GROUND_TRUTH_ROW",
           "validate_training_fields", "resolve_experts", "train_and_evaluate", "train_ground_truth",
           "run_transfer_task", "run_recipe", "write_transfer_report", "log_metrics", "log_plots", "log_table", "recipe_command",
           "sweep_run_dir"]

TRAIN_FIELDS = ("options", "depth", "airl_depth", "total_frames", "num_demos", "eval_episodes", "lookahead_samples", "disc_steps",
                "deliberation_cost", "deliberation_cost_mode", "option_loss", "option_entropy_coeff",
                "option_selection", "epsilon", "termination_lr", "diversity_coeff", "normalize_option_advantage",
                "lookahead_weighting", "disc_lr", "seed", "device", "logger", "collector", "num_workers", "progress")
"""Config fields :func:`train_and_evaluate` and :func:`run_transfer_task` read."""

EXPERT_ROW = "Expert (source policy)"
GROUND_TRUTH_ROW = "Ground truth (PPO on target)"


@dataclass
class OIRLTrainingConfig:
    """The settings every oIRL recipe shares; each recipe's config adds its envs, budget and run dir."""

    options: tuple[int, ...] = field(default=(1, 2, 4), metadata={"help": "numbers of options (1 = AIRL)"})
    depth: int = field(default=1, metadata={"help": "recursion depth of the oIRL rows' discriminator loss (K > 1)"})
    airl_depth: int = field(default=0, metadata={"help": "recursion depth of the AIRL (K=1) row (the paper's "
                                                         "baseline is primitive AIRL: 0)"})
    num_demos: int = field(default=50, metadata={"help": "expert trajectories (paper: 50)"})
    eval_episodes: int = field(default=10, metadata={"help": "episodes per transfer evaluation (paper: 100 on "
                                                             "MuJoCo, 10 on MiniGrid)"})
    lookahead_samples: int = field(default=512, metadata={"help": "transitions expanded by the lookahead (0 = all)"})
    disc_steps: int = field(default=1, metadata={"help": "discriminator updates per batch"})
    deliberation_cost: float = field(default=0.1, metadata={"help": "PPOC deliberation cost ξ"})
    deliberation_cost_mode: str = field(default="termination", metadata={
        "help": "termination (the paper: ξ in the termination advantage) | switch (also charged in the reward "
                "at every switch, as PPOC's code)"})
    option_loss: str = field(default="clipped", metadata={
        "help": "π_Ω update: clipped (PPO surrogate on the stored option log-prob) | pg (the paper's plain "
                "policy gradient)"})
    option_entropy_coeff: float = field(default=0.01, metadata={"help": "π_Ω entropy bonus"})
    option_selection: str = field(default="softmax", metadata={"help": "softmax (learned π_Ω) | epsilon_greedy "
                                                                        "(over Q(s, ω))"})
    epsilon: float = field(default=0.1, metadata={"help": "ε of epsilon_greedy option selection"})
    termination_lr: float = field(default=0.0, metadata={"help": "termination head's step size (0 = the policy's); "
                                                                  "when set, β reads stop-gradient trunk features"})
    diversity_coeff: float = field(default=0.0, metadata={
        "help": "λ of the mutual-information bonus λ·(log q(ω|s) − log p(ω)) between options and states (0 = off)"})
    normalize_option_advantage: bool = field(default=True, metadata={
        "help": "standardise π_Ω's advantage Q(s,ω) − V(s) over the decision points (clipped update)"})
    lookahead_weighting: str = field(default="balanced", metadata={
        "help": "balanced (generated class weighs as much as the expert's) | paper (the literal sum, which "
                "biases the reward by -log(1+γ+…))"})
    disc_lr: float = field(default=1e-3, metadata={"help": "discriminator step size (paper: 1e-3)"})
    seed: int = field(default=0, metadata={"help": "seed"})
    device: str = field(default="cpu", metadata={"help": "device of the networks"})
    logger: str = field(default="csv", metadata={"help": "csv | wandb | none"})
    collector: str = field(default="single", metadata={"help": "single | multisync | ray"})
    num_workers: int = field(default=2, metadata={"help": "collector workers for multisync/ray"})
    threads: int = field(default=1, metadata={"help": "torch threads"})
    progress: bool = field(default=True, metadata={"help": "progress bars"})


class MissingExpertError(FileNotFoundError):
    """No expert for a source env: none bundled and none given (or the given file is missing)."""


def method_depth(cfg, num_options: int) -> int:
    """Recursion depth a method trains with: ``cfg.airl_depth`` for the AIRL row (K = 1; the paper's
    baseline is primitive AIRL, depth 0), ``cfg.depth`` for the oIRL rows."""
    return cfg.airl_depth if num_options == 1 else cfg.depth


def method_name(num_options: int, depth: int) -> str:
    """Row name of a method, saying its depth: ``AIRL (K=1, depth 0)`` or ``oIRL (K=k, depth d)``."""
    return f"AIRL (K=1, depth {depth})" if num_options == 1 else f"oIRL (K={num_options}, depth {depth})"


def method_run_dir(root: str | Path, num_options: int, depth: int) -> Path:
    """Where one method's training run lives (its depth is part of the name, so runs of different
    depths never resume each other)."""
    return Path(root) / f"K{num_options}-depth{depth}"


def validate_training_fields(cfg) -> None:
    """The checks every oIRL recipe config shares (raises ``ValueError``)."""
    if not cfg.options or any(k < 1 for k in cfg.options):
        raise ValueError(f"options must be positive integers, got {cfg.options}")
    if len(set(cfg.options)) != len(cfg.options):
        raise ValueError(f"options must be distinct, got {cfg.options}")
    if cfg.depth < 0 or cfg.airl_depth < 0:
        raise ValueError(f"depth and airl_depth must be >= 0, got {cfg.depth} and {cfg.airl_depth}")
    for name in ("total_frames", "num_demos", "eval_episodes", "disc_steps"):
        if getattr(cfg, name) < 1:
            raise ValueError(f"{name} must be >= 1, got {getattr(cfg, name)}")
    if cfg.lookahead_samples < 0:
        raise ValueError(f"lookahead_samples must be >= 0 (0 expands every generated transition), "
                         f"got {cfg.lookahead_samples}")
    for name in ("source_env", "env"):  # an env name first: a typo must not read as "no expert for it"
        if isinstance(getattr(cfg, name, None), str):
            family_defaults(getattr(cfg, name))
    for name in ("targets", "envs"):
        for env in getattr(cfg, name, ()) or ():
            family_defaults(env)
    option_settings_from(cfg)  # validates the option mechanisms' fields
    if cfg.lookahead_weighting not in LOOKAHEAD_WEIGHTINGS:
        raise ValueError(f"lookahead_weighting must be one of {LOOKAHEAD_WEIGHTINGS}, got {cfg.lookahead_weighting!r}")
    if not cfg.disc_lr > 0:
        raise ValueError(f"disc_lr must be > 0, got {cfg.disc_lr}")
    if cfg.logger not in ("csv", "wandb", "none"):
        raise ValueError(f"logger must be csv, wandb or none, got {cfg.logger!r}")
    if cfg.collector not in ("single", "multisync", "ray"):
        raise ValueError(f"collector must be single, multisync or ray, got {cfg.collector!r}")
    for name in ("ground_truth_frames", "reward_transfer_frames"):
        if getattr(cfg, name, 0) < 0:
            raise ValueError(f"{name} must be >= 0, got {getattr(cfg, name)}")


def resolve_experts(source_envs: Sequence[str], given: Sequence[str]) -> list[str]:
    """One expert (bundled name or ``.pt`` path) per source env: ``given`` in order, else the bundled one.

    Raises :class:`MissingExpertError` naming ``recipes/train_expert.py`` when an env has no
    bundled expert and none was given, or a given file does not exist.
    """
    if given and len(given) != len(source_envs):
        raise MissingExpertError(
            f"--expert takes one expert per source env ({', '.join(source_envs)}), got {len(given)}: {list(given)}.")
    out = []
    for i, env in enumerate(source_envs):
        train = (f"train one with\n  python recipes/train_expert.py --env {env} --export experts/{env}.pt\n"
                 f"then pass it with --expert")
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


def sweep_run_dir(run_dir: str | Path) -> Path:
    """``run_dir``, or ``run_dir/sweep-<id>/<run id>`` under a W&B sweep agent (``WANDB_SWEEP_ID``
    and ``WANDB_RUN_ID`` set), so that the runs of a sweep never resume each other's checkpoints
    (an agent retrying a run id resumes that run)."""
    sweep, run = os.environ.get("WANDB_SWEEP_ID"), os.environ.get("WANDB_RUN_ID")
    if sweep and run:
        return Path(run_dir) / f"sweep-{sweep}" / run
    return Path(run_dir)


def log_metrics(trainer: OnPolicyTrainer, metrics: dict[str, float]) -> None:
    """Log scalars through the trainer's logger (CSV or W&B) at its last step; never raises."""
    logger = getattr(trainer, "logger", None)
    if logger is None:
        return
    for k, v in metrics.items():
        if math.isfinite(v):
            try:
                logger.log_scalar(k, float(v), step=trainer.frames)
            except Exception as err:  # a logger failure must not lose a finished run
                print(f"      (could not log {k}: {type(err).__name__}: {err})")


def log_plots(paths: Sequence[Path], kind: str) -> None:
    """Send PNGs to the active W&B run when ``kind == "wandb"``; never raises."""
    if kind != "wandb":
        return
    try:
        import wandb

        if wandb.run is not None:
            wandb.run.log({f"plots/{Path(p).stem}": wandb.Image(str(p)) for p in paths if Path(p).is_file()})
    except Exception as err:
        print(f"(plots not sent to W&B: {type(err).__name__}: {err})")


def log_table(table: dict[str, dict[str, str]], columns: Sequence[str], kind: str) -> None:
    """Send the transfer table to the active W&B run as a ``wandb.Table`` when ``kind == "wandb"``; never raises."""
    if kind != "wandb":
        return
    try:
        import wandb

        if wandb.run is not None:
            rows = [[row, *(cells.get(c, "") for c in columns)] for row, cells in table.items()]
            wandb.run.log({"transfer_table": wandb.Table(columns=["method", *columns], data=rows)})
    except Exception as err:
        print(f"(table not sent to W&B: {type(err).__name__}: {err})")


def _stats(res: dict) -> dict[str, Any]:
    out = {"mean": res["mean"], "std": res["std"], "episodes": res["episodes"], "returns": res["returns"]}
    for key in ("success", "options"):
        if key in res:
            out[key] = res[key]
    return out


def train_and_evaluate(cfg, *, env_name: str, demos, num_options: int, seed: int, run_dir: str | Path,
                       eval_envs: Sequence[str], hparams: dict[str, Any] | None = None) -> dict[str, Any]:
    """Train oIRL with ``num_options`` on ``env_name`` (resuming from ``run_dir``), then run the
    deterministic policy on each of ``eval_envs``; logs ``final/<env>/return_{mean,std}`` and
    ``transfer/return_mean`` (the mean over the envs other than ``env_name``, if any).

    Returns :func:`~torchrl_oirl.runs.oirl.train_oirl`'s dict plus ``evals[env]`` (mean, std,
    episodes, returns, option_traces, and success on MiniGrid)."""
    out = train_oirl(env_name=env_name, demos=demos, num_options=num_options, depth=method_depth(cfg, num_options),
                     total_frames=cfg.total_frames, seed=seed, run_dir=run_dir, device=cfg.device, logger=cfg.logger,
                     lookahead_samples=cfg.lookahead_samples or None, disc_steps=cfg.disc_steps,
                     options=option_settings_from(cfg), lookahead_weighting=cfg.lookahead_weighting,
                     disc_lr=cfg.disc_lr, eval_episodes=min(cfg.eval_episodes, 10),
                     eval_every=getattr(cfg, "eval_every", 10), progress=cfg.progress, collector=cfg.collector,
                     num_workers=cfg.num_workers,
                     hparams={**asdict(cfg), **(hparams or {}), "num_options": num_options, "seed": seed})
    evals = {env: evaluate_on(env, out["actor"], cfg.eval_episodes, seed + 1) for env in eval_envs}
    metrics = {f"final/{env}/return_mean": r["mean"] for env, r in evals.items()}
    metrics.update({f"final/{env}/return_std": r["std"] for env, r in evals.items()})
    targets = [env for env in eval_envs if env != env_name]
    if targets:
        metrics["transfer/return_mean"] = sum(evals[t]["mean"] for t in targets) / len(targets)
    log_metrics(out["trainer"], metrics)
    print("      " + ", ".join(f"{env}: {r['mean']:.3g} ± {r['std']:.2g}" for env, r in evals.items()))
    out["evals"] = evals
    return out


def train_ground_truth(env_name: str, *, total_frames: int, seed: int, run_dir: str | Path, eval_episodes: int,
                       device: str = "cpu", logger: str = "csv", progress: bool = True) -> dict[str, float]:
    """The table's ground-truth row: PPO (one option) on ``env_name``'s own reward; resumes from ``run_dir``."""
    seed_everything(seed)  # before the networks: their initial weights come from torch's generator
    n_envs = family_defaults(env_name).num_envs
    env_fn = lambda: make_training_env(env_name, 1, num_envs=n_envs)  # noqa: E731
    actor, critic, _ = build_policy(env_fn(), 1, env_name)
    trainer = OnPolicyTrainer(
        env_fn=env_fn, eval_env_fn=lambda: make_training_env(env_name, 1, num_envs=min(eval_episodes, 10)),
        actor=actor, critic=critic, loss=PPOCLoss(actor, critic),
        config=trainer_config(env_name, total_frames=total_frames, seed=seed, device=device, eval_every=0,
                              eval_episodes=min(eval_episodes, 10), progress=progress),
        run_dir=run_dir, logger=logger, exp_name=Path(run_dir).name,
    )
    trainer.train()
    return _stats(evaluate_on(env_name, actor, eval_episodes, seed + 1))


def run_transfer_task(cfg, *, source_env: str, targets: Sequence[str], expert: str, root: str | Path) -> dict[str, Any]:
    """Train every K of ``cfg.options`` on ``source_env`` and evaluate on ``[source_env, *targets]``.

    Writes each training run under ``root/K<k>`` (rerunning resumes them). Returns a task
    record for :func:`write_transfer_report`: ``values[row][env] = {"mean", "std", "episodes"}``,
    ``histories``, option ``traces`` (on the last target), expert/demo metadata and the
    optional ``reward_transfer`` results.
    """
    root = Path(root)
    envs = [source_env, *targets]
    print(f"[{source_env}] expert demonstrations: {cfg.num_demos} trajectories of {expert!r}")
    demos, demo_meta, expert_actor, expert_meta = expert_demonstrations(source_env, expert, cfg.num_demos, cfg.seed)
    print(f"      {demo_meta['num_transitions']} transitions, expert return {demo_meta['expert_return_mean']:.3g}")
    values: dict[str, dict[str, dict]] = {}
    histories, traces, methods = {}, {}, {}
    for k in cfg.options:
        depth = method_depth(cfg, k)
        name = method_name(k, depth)
        print(f"[{source_env}] training {name}, {cfg.total_frames} steps; "
              f"then direct policy transfer to {', '.join(targets)}")
        out = train_and_evaluate(cfg, env_name=source_env, demos=demos, num_options=k, seed=cfg.seed,
                                 run_dir=method_run_dir(root, k, depth), eval_envs=envs,
                                 hparams={"source_env": source_env})
        values[name] = {env: _stats(r) for env, r in out["evals"].items()}
        traces[name] = [t[:300] for t in out["evals"][envs[-1]]["option_traces"]]
        histories[name] = out["history"]
        methods[name] = out
    print(f"[{source_env}] expert (source policy) on {', '.join(envs)}")
    values[EXPERT_ROW] = {env: _stats(evaluate_on(env, expert_actor, cfg.eval_episodes, cfg.seed + 1)) for env in envs}

    ground_truth_frames = getattr(cfg, "ground_truth_frames", 0)
    if ground_truth_frames > 0:
        values[GROUND_TRUTH_ROW] = {source_env: values[EXPERT_ROW][source_env]}
        for target in targets:
            print(f"[{source_env}] ground truth: PPO on {target}'s reward, {ground_truth_frames} steps")
            values[GROUND_TRUTH_ROW][target] = train_ground_truth(
                target, total_frames=ground_truth_frames, seed=cfg.seed, run_dir=root / "ground_truth" / target,
                eval_episodes=cfg.eval_episodes, device=cfg.device, logger=cfg.logger, progress=cfg.progress)

    reward_transfer: dict[str, dict[str, dict]] = {}
    reward_frames = getattr(cfg, "reward_transfer_frames", 0)
    if reward_frames > 0:
        for name, out in methods.items():
            actor = out["actor"]
            for target in targets:
                print(f"[{source_env}] reward transfer: PPO on {target} with {name}'s learned reward")
                reward_transfer.setdefault(name, {})[target] = train_on_learned_reward(
                    target_env=target, discriminator=out["discriminator"],
                    option_selector=actor.selector if actor.num_options > 1 else None, total_frames=reward_frames,
                    seed=cfg.seed, run_dir=root / "reward_transfer" / f"K{actor.num_options}-{target}",
                    eval_episodes=cfg.eval_episodes, progress=cfg.progress, logger=cfg.logger)
    return {
        "source": source_env, "targets": list(targets), "expert": expert_meta, "values": values,
        "histories": histories, "traces": traces, "reward_transfer": reward_transfer,
        "demos": {k: demo_meta[k] for k in ("num_trajectories", "num_transitions", "expert_return_mean",
                                              "expert_return_std")},
    }


def _cell(v: dict, digits: int) -> str:
    return f"{v['mean']:.{digits}f} ± {v['std']:.{digits}f}"


def _usage_cell(stats: dict) -> str:
    shares = "/".join(f"{100 * x:.0f}" for x in stats["option_share"])
    return f"{shares} % · {stats['switches_per_episode']:.1f} sw"


def option_usage_table(tasks: Sequence[dict], columns: Sequence[str]) -> dict[str, dict[str, str]]:
    """``rows[method][env]``: share of steps per option and switches per episode of the evaluation
    episodes behind each cell of the transfer table (methods with K > 1 only)."""
    rows: dict[str, dict[str, str]] = {}
    for task in tasks:
        for row, cells in task["values"].items():
            for env, v in cells.items():
                if env in columns and "options" in v:
                    rows.setdefault(row, {})[env] = _usage_cell(v["options"])
    return rows


def run_recipe(config_cls: type, run: Callable[[Any], dict], argv: Sequence[str] | None = None,
               presets: dict[str, dict] | None = None) -> dict:
    """A recipe's ``main``: parse ``argv`` into ``config_cls`` (with ``presets``), then ``run(cfg)``;
    a missing expert ends the program with its message instead of a traceback."""
    from torchrl_oirl.cli import parse_config

    cfg = parse_config(config_cls, argv, presets=presets)
    try:
        return run(cfg)
    except MissingExpertError as err:
        raise SystemExit(f"error: {err}") from None


def recipe_command() -> str:
    return "python " + " ".join(shlex.quote(a) for a in sys.argv)


def write_transfer_report(root: str | Path, cfg, tasks: Sequence[dict], *, columns: Sequence[str], title: str,
                          digits: int = 1, t0: float | None = None, curve_key: str = "train/env_reward_mean",
                          curve_label: str = "ground-truth reward per step (training batches)") -> dict[str, Any]:
    """Print and write the transfer table of ``tasks`` (``columns``: the envs shown, in order),
    ``transfer_table.{txt,csv}``, ``transfer.png`` (bars), ``learning_curves.png``,
    ``option_usage.png`` and ``results.json`` under ``root``; returns the results dict."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    table: dict[str, dict[str, str]] = {}
    values: dict[str, dict[str, tuple[float, float]]] = {}
    for task in tasks:
        for row, cells in task["values"].items():
            for env, v in cells.items():
                if env in columns:
                    table.setdefault(row, {})[env] = _cell(v, digits)
                    values.setdefault(row, {})[env] = (v["mean"], v["std"])
    text = format_table(table, columns, title)
    merged: dict[str, dict[str, str]] = {}
    for task in tasks:
        for name, per in task["reward_transfer"].items():
            merged.setdefault(name, {}).update({t: _cell(v, digits) for t, v in per.items()})
    rt_text = ""
    if merged:
        rt_cols = [c for c in columns if any(c in r for r in merged.values())]
        rt_text = format_table(merged, rt_cols, "Reward transfer: PPO on the target with the learned reward "
                                                "(ground-truth return)")
    usage = option_usage_table(tasks, columns)
    usage_text = format_table(usage, columns, "Option usage in those episodes: % of steps per option, switches "
                                              "per episode") if usage else ""
    body = "\n\n".join(t for t in (text, usage_text, rt_text) if t)
    print("\n" + body)
    write_table_csv(root / "transfer_table.csv", table, columns)
    write_text(root / "transfer_table.txt", body + "\n")
    log_table(table, columns, cfg.logger)

    many = len(tasks) > 1
    curves = {(f"{name}, {task['source']}" if many else name): learning_curve(hist, curve_key)
              for task in tasks for name, hist in task["histories"].items()}
    traces = {(f"{name}, {task['targets'][-1] if task['targets'] else task['source']}" if many else name): tr
              for task in tasks for name, tr in task["traces"].items()}
    sources = ", ".join(task["source"] for task in tasks)
    plots = [root / "transfer.png", root / "learning_curves.png", root / "option_usage.png"]
    plot_transfer_bars(plots[0], values, "Direct policy transfer")
    plot_learning_curves(plots[1], curves, curve_label, f"oIRL on {sources}")
    plot_option_usage(plots[2], traces, "active option in evaluation episodes (last target)")
    log_plots(plots, cfg.logger)
    result = {
        "config": asdict(cfg), "command": recipe_command(), "commit": git_commit(),
        "seconds": time.time() - t0 if t0 is not None else None,
        "tasks": [{k: task[k] for k in ("source", "targets", "expert", "demos", "reward_transfer")}
                  | {"direct_transfer": task["values"]} for task in tasks],
        "direct_transfer": {row: {env: {"mean": m, "std": s} for env, (m, s) in cells.items()}
                            for row, cells in values.items()},
        "table": text, "option_usage_table": usage_text, "reward_transfer_table": rt_text,
    }
    if len(tasks) == 1:  # one task: its records at the top level too (the layout of oirl_ant's results.json)
        result.update({k: tasks[0][k] for k in ("expert", "demos", "reward_transfer")})
    write_json(root / "results.json", result)
    print(f"\nresults: {root / 'results.json'}" + (f" ({result['seconds']:.0f} s)" if t0 is not None else ""))
    return result
