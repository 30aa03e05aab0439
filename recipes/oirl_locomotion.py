"""Learning curves of AIRL vs oIRL on the MuJoCo locomotion benchmarks (the paper's Figure 4).

    python recipes/oirl_locomotion.py                              # bundled experts, small budget, 1 seed
    python recipes/oirl_locomotion.py --preset paper               # 500 iterations, 10 seeds
    python recipes/oirl_locomotion.py --envs HalfCheetah --expert my_cheetah.pt

For each env (Ant, HalfCheetah, Walker2d): demonstrations of its expert (cached) → for each
number of options K (1 = AIRL, 2, 4) and each seed, train oIRL from the demonstrations → the
ground-truth return during training, mean ± std over seeds, against the expert's return
(``learning_curves.png``), and the final deterministic return of each run in a table
(``results.json``, ``final_table.{txt,csv}``) under ``--run-dir``. Envs without a bundled
expert need ``--expert`` (one per env; train it with ``recipes/train_expert.py``).
Rerunning the same command resumes interrupted trainings from their checkpoints.
"""
from __future__ import annotations

import statistics
import time
from dataclasses import asdict, dataclass, field

import torch

from torchrl_oirl.cli import save_config
from torchrl_oirl.runs import git_commit
from torchrl_oirl.runs.config import OIRLTrainingConfig
from torchrl_oirl.runs.curves import mean_curve, plot_curve_panels
from torchrl_oirl.runs.entry import recipe_command, run_recipe
from torchrl_oirl.runs.experts import resolve_experts
from torchrl_oirl.runs.logs import log_plots
from torchrl_oirl.runs.methods import EXPERT_ROW, method_depth, method_name, method_run_dir
from torchrl_oirl.runs.oirl import evaluate_on, expert_demonstrations
from torchrl_oirl.runs.report import format_table, plot_option_usage, write_json, write_table_csv
from torchrl_oirl.runs.sweep import sweep_run_dir
from torchrl_oirl.runs.transfer import train_and_evaluate

CURVES = {
    "train/episode_return": "ground-truth return of the training episodes",
    "train/env_reward_mean": "ground-truth reward per step (training batches)",
    "eval/return_mean": "deterministic evaluation return",
}


@dataclass
class OIRLLocomotionConfig(OIRLTrainingConfig):
    """AIRL vs oIRL learning curves on the locomotion benchmarks (no transfer)."""

    envs: tuple[str, ...] = field(default=("Ant", "HalfCheetah", "Walker2d"), metadata={"help": "benchmark envs"})
    num_seeds: int = field(default=1, metadata={"help": "training seeds per method: seed, seed+1, ... (paper: 10)"})
    total_frames: int = field(default=61_440, metadata={"help": "environment steps per training run"})
    expert: tuple[str, ...] = field(default=(), metadata={
        "help": "one bundled expert name or .pt path per env (default: the bundled expert of each env)"})
    eval_every: int = field(default=5, metadata={
        "help": "iterations between deterministic evaluations (0 = at the end)"})
    curve: str = field(default="train/episode_return", metadata={
        "help": f"metric of the learning curves: {list(CURVES)}"})
    run_dir: str = field(default="runs/oirl_locomotion", metadata={"help": "where runs, checkpoints and results go"})

    def validate(self) -> None:
        super().validate()
        if not self.envs:
            raise ValueError("envs must name at least one env")
        if self.num_seeds < 1 or self.eval_every < 0:
            raise ValueError("num_seeds must be >= 1 and eval_every >= 0")
        if self.curve not in CURVES:
            raise ValueError(f"curve must be one of {list(CURVES)}, got {self.curve!r}")
        if self.expert and len(self.expert) != len(self.envs):
            raise ValueError(f"give one --expert per env ({len(self.envs)}), got {len(self.expert)}")


PRESETS = {
    # the paper: 500 iterations of 2048 steps, 10 seeds, the full recursive loss
    "paper": {"total_frames": 1_024_000, "num_seeds": 10, "lookahead_samples": 0, "eval_episodes": 10},
    # seconds: for tests and CI
    "smoke": {"total_frames": 2048, "num_demos": 2, "eval_episodes": 2, "lookahead_samples": 64, "options": (1, 2),
              "envs": ("HalfCheetah",), "eval_every": 1, "curve": "eval/return_mean"},
}


def _cell(mean: float, std: float) -> str:
    return f"{mean:.1f} ± {std:.1f}"


def run(cfg: OIRLLocomotionConfig) -> dict:
    torch.set_num_threads(cfg.threads)
    t0 = time.time()
    root = sweep_run_dir(cfg.run_dir)
    experts = resolve_experts(list(cfg.envs), cfg.expert)
    save_config(cfg, root / "config.json")
    seeds = [cfg.seed + i for i in range(cfg.num_seeds)]
    table: dict[str, dict[str, str]] = {}
    per_env: dict[str, dict] = {}
    panels: dict[str, dict[str, dict]] = {}
    references: dict[str, dict[str, float]] = {}
    traces: dict[str, list[int]] = {}
    for env, expert in zip(cfg.envs, experts):
        print(f"[{env}] expert demonstrations: {cfg.num_demos} trajectories of {expert!r}")
        demos, demo_meta, expert_actor, expert_meta = expert_demonstrations(env, expert, cfg.num_demos, cfg.seed)
        print(f"      {demo_meta['num_transitions']} transitions, expert return {demo_meta['expert_return_mean']:.1f}")
        record = {"expert": expert_meta, "demos": {k: demo_meta[k] for k in (
            "num_trajectories", "num_transitions", "expert_return_mean", "expert_return_std")}, "methods": {}}
        for k in cfg.options:
            depth = method_depth(cfg, k)
            name = method_name(k, depth)
            finals, histories = [], []
            for seed in seeds:
                print(f"[{env}] training {name}, seed {seed}, {cfg.total_frames} steps")
                out = train_and_evaluate(cfg, env_name=env, demos=demos, num_options=k, seed=seed,
                                         run_dir=method_run_dir(root / env, k, depth) / f"s{seed}", eval_envs=[env])
                finals.append(out["evals"][env]["mean"])
                histories.append(out["history"])
                if seed == seeds[0] and env == cfg.envs[-1]:
                    traces[name] = [t[:300] for t in out["evals"][env]["option_traces"]]
            mean, std = statistics.fmean(finals), statistics.pstdev(finals)
            table.setdefault(name, {})[env] = _cell(mean, std)
            curve = mean_curve(histories, cfg.curve)
            panels.setdefault(env, {})[name] = curve
            record["methods"][name] = {"final_return_per_seed": dict(zip(seeds, finals)), "mean": mean, "std": std,
                                       "curve": curve}
        res = evaluate_on(env, expert_actor, cfg.eval_episodes, cfg.seed + 1)
        table.setdefault(EXPERT_ROW, {})[env] = _cell(res["mean"], res["std"])
        record["expert_eval"] = {"mean": res["mean"], "std": res["std"], "episodes": res["episodes"]}
        references[env] = {"expert (demonstrations)": demo_meta["expert_return_mean"]}
        per_env[env] = record

    title = (f"Final deterministic return ({cfg.eval_episodes} episodes), mean ± std over {len(seeds)} seed(s) "
             f"({cfg.total_frames} training steps, AIRL depth {cfg.airl_depth}, oIRL depth {cfg.depth})")
    text = format_table(table, list(cfg.envs), title)
    print("\n" + text)
    write_table_csv(root / "final_table.csv", table, list(cfg.envs))
    (root / "final_table.txt").write_text(text + "\n")
    plots = [root / "learning_curves.png", root / "option_usage.png"]
    plot_curve_panels(plots[0], panels, CURVES[cfg.curve], f"AIRL vs oIRL, {len(seeds)} seed(s)", references)
    plot_option_usage(plots[1], traces, f"active option in evaluation episodes on {cfg.envs[-1]}")
    log_plots(plots, cfg.logger)
    result = {"config": asdict(cfg), "command": recipe_command(), "commit": git_commit(), "seconds": time.time() - t0,
              "seeds": seeds, "envs": per_env, "table": text}
    write_json(root / "results.json", result)
    print(f"\nresults: {root / 'results.json'} ({result['seconds']:.0f} s)")
    return result


def main(argv=None) -> dict:
    return run_recipe(OIRLLocomotionConfig, run, argv, presets=PRESETS)


if __name__ == "__main__":
    main()
