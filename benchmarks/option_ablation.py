"""Which option mechanisms keep options alive without losing the task? (issue 13's ablation)

For every (env, K, mechanism, seed) of the plan: train oIRL (depth 1) from the bundled expert's
demonstrations with :func:`torchrl_oirl.runs.oirl.train_oirl` — the recipes' own code — then run the
policy for ``--eval-episodes`` deterministic episodes on the source env and record the return, the
success rate (MiniGrid: an episode that reaches the goal has return > 0) and the option usage
(share of steps per option, usage entropy, switches per episode, mean duration, mean β).

Mechanisms (:class:`~torchrl_oirl.runs.option_settings.OptionSettings`), each one change from
``CLIPPED_OPTIONS`` (the library's defaults when the ablation started) except ``paper``:

* ``paper``: the paper's PPOC as written (plain π_Ω policy gradient, ξ = 0.1 on the termination advantage);
* ``default``: ``CLIPPED_OPTIONS`` (clipped π_Ω surrogate, standardised option advantage, π_Ω entropy 0.01,
  β at the policy's step size);
* ``switch_cost``: ξ also charged in the reward at every switch (PPOC's code);
* ``option_entropy``: π_Ω entropy 0.1 (PPOC's code);
* ``no_cost``: ξ = 0;
* ``epsilon_greedy``: option-critic's ε-greedy (0.1) over Q(s, ω) instead of a learned π_Ω;
* ``termination_lr``: the termination head's own step size 1e-5 (PPOC's code: 5e-7), β on stop-gradient
  trunk features (its records at commit 00d6549, made while β's gradient still reached its trunk at the
  policy's step size, are kept under ``results/option_ablation/superseded``);
* ``diversity``: the mutual-information bonus 0.5·(log q(ω|s) − log p(ω)) (:class:`OptionDiversityHook`);
* ``slow_beta_high_entropy``: β frozen in practice (step size 1e-6 on stop-gradient features, so β ≈ its
  initial 0.5) and π_Ω held near uniform (entropy 1.0): options alive by construction — the question is
  whether the task survives it (the library's defaults since this ablation, ``OptionSettings()``);
* ``slow_beta_high_entropy_mi``: the same with the diversity bonus, which gives π_Ω a reason to prefer an
  option per state;
* ``slow_beta_high_entropy_low_beta``: the defaults with β starting at 0.05 instead of 0.5
  (``initial_termination_prob``; at its step size it stays there): options that last ~20 steps, the
  temporally extended actions that β ≈ 0.5 does not give.

Phase 1 (``usage``) asks whether options stay in use at all: the collapse it looks for happens within
the first ~10 iterations (measured on LavaCrossing-M: β of the active option 0.5 → 0.03 by 12k steps,
one option at 100 % from then on), so 100k steps per run are enough. Phase 2 (``task``) asks whether
they do so without losing the task, at a budget where AIRL solves the maze.

The plan screens, then confirms: every mechanism runs the usage phase on LavaCrossing-M (K=2, 3 seeds);
only the ones that kept both options in use there — the slow-β family — go on to the task phase on both
mazes (K=2 and K=4) and to Ant (K=4 and K=2, with the former defaults as the reference). The
library's defaults on the mazes at K=2 and K=4 are also the maze table's oIRL rows
(``benchmarks/paper_tables.py``, 5 seeds). Every finished run is one
small JSON record under ``--records`` (committed: a later session on a fresh machine resumes where
this one stopped); checkpoints of unfinished runs live under ``--run-dir`` (resumed on the same
machine). ``--workers 2`` runs two at a time (one per core), each in its own process.

    .venv/bin/python benchmarks/option_ablation.py --workers 2 --max-runs 8   # next 8 pending runs
    .venv/bin/python benchmarks/option_ablation.py --phases task --mechanisms default slow_beta_high_entropy_mi
    .venv/bin/python benchmarks/option_ablation.py --report                   # table + JSON + plot

The report marks itself partial until every run of the plan has a record.
"""
from __future__ import annotations

import argparse
import json
import statistics
import time
from dataclasses import asdict, replace
from pathlib import Path

from _common import ROOT, command_line, git_head, set_threads
from run_plan import append_manifest, load_records, pending_runs, run_workers, write_json_atomic

from torchrl_oirl.runs.oirl import evaluate_on, expert_demonstrations, train_oirl
from torchrl_oirl.runs.option_maps import plot_option_maps
from torchrl_oirl.runs.option_settings import CLIPPED_OPTIONS, PAPER_OPTIONS, OptionSettings

# each mechanism is one change from CLIPPED_OPTIONS (the library's defaults when the ablation started; the
# records of "default" are of those settings), except paper and the slow-β ones
MECHANISMS: dict[str, OptionSettings] = {
    "paper": PAPER_OPTIONS,
    "default": CLIPPED_OPTIONS,
    "switch_cost": replace(CLIPPED_OPTIONS, deliberation_cost_mode="switch"),
    "option_entropy": replace(CLIPPED_OPTIONS, option_entropy_coeff=0.1),
    "no_cost": replace(CLIPPED_OPTIONS, deliberation_cost=0.0),
    "epsilon_greedy": replace(CLIPPED_OPTIONS, option_selection="epsilon_greedy"),
    "termination_lr": replace(CLIPPED_OPTIONS, termination_lr=1e-5),
    "diversity": replace(CLIPPED_OPTIONS, diversity_coeff=0.5),
    # the library's defaults since this ablation
    "slow_beta_high_entropy": replace(CLIPPED_OPTIONS, termination_lr=1e-6, option_entropy_coeff=1.0),
    "slow_beta_high_entropy_mi": replace(CLIPPED_OPTIONS, termination_lr=1e-6, option_entropy_coeff=1.0,
                                         diversity_coeff=0.5),
    # the defaults with β starting (and, at its tiny step size, staying) near 0.05: temporally extended options
    "slow_beta_high_entropy_low_beta": replace(CLIPPED_OPTIONS, termination_lr=1e-6, option_entropy_coeff=1.0,
                                               initial_termination_prob=0.05),
}
SLOW_BETA = ("slow_beta_high_entropy", "slow_beta_high_entropy_mi", "slow_beta_high_entropy_low_beta")
# Screen, then confirm: every mechanism on the first maze's usage phase (the collapse shows within ~10
# iterations), then only the mechanisms that kept both options in use there (the slow-β family) on the
# other tasks, with the former defaults as the reference on Ant. (phase, env, K, frames, mechanisms), in
# the order they run.
TASKS = (("usage", "LavaCrossing-M", 2, 100_000, tuple(MECHANISMS)),
         ("usage", "Ant", 4, 200_000, ("default", "slow_beta_high_entropy", "slow_beta_high_entropy_low_beta")),
         ("task", "LavaCrossing-M", 2, 500_000, SLOW_BETA),
         ("task", "FlowerMaze-R", 2, 500_000, SLOW_BETA),
         ("usage", "Ant", 2, 200_000, ("slow_beta_high_entropy", "slow_beta_high_entropy_low_beta")),
         ("task", "LavaCrossing-M", 4, 500_000, ("slow_beta_high_entropy", "slow_beta_high_entropy_mi")),
         ("task", "FlowerMaze-R", 4, 500_000, ("slow_beta_high_entropy", "slow_beta_high_entropy_mi")))
TARGETS = "success >= 0.9 on the source maze with both K=2 options each >= 15 % of steps and >= 1 switch per " \
          "episode; on Ant K=4, >= 2 options each >= 10 % of steps"


def plan() -> list[dict]:
    """Every run, most informative first: task by task, seed by seed."""
    runs = []
    for phase, env, k, frames, mechanisms in TASKS:
        for seed in (0, 1, 2):
            for mech in mechanisms:
                runs.append({"phase": phase, "env": env, "K": k, "frames": frames, "mechanism": mech, "seed": seed})
    return runs


def run_key(run: dict) -> str:
    return f"{run['env']}-K{run['K']}-{run['mechanism']}-s{run['seed']}-f{run['frames']}"


def train_one(run: dict, records: Path, run_dir: Path, eval_episodes: int) -> dict:
    """Train and evaluate one run of the plan; writes its record atomically."""
    t0 = time.time()
    settings = MECHANISMS[run["mechanism"]]
    demos, demo_meta, _, _ = expert_demonstrations(run["env"], run["env"], 50, 0)
    out = train_oirl(env_name=run["env"], demos=demos, num_options=run["K"], depth=1, total_frames=run["frames"],
                     seed=run["seed"], run_dir=run_dir / run_key(run), logger="csv", lookahead_samples=512,
                     options=settings, eval_every=0, eval_episodes=min(eval_episodes, 10), progress=False)
    res = evaluate_on(run["env"], out["actor"], eval_episodes, seed=1000 + run["seed"])
    train_rows = [h for h in out["history"] if "train/loss_objective" in h]
    record = {**run, "settings": asdict(settings), "return_mean": res["mean"], "return_std": res["std"],
              "episodes": eval_episodes, "options": res.get("options"), "option_map": res.get("option_map"),
              "success": res.get("success"), "demo_return": demo_meta["expert_return_mean"],
              "final_iteration_options": {k: v for k, v in train_rows[-1].items() if k.startswith("options/")}
              if train_rows else {},
              # how fast a collapse happens: π_Ω's entropy, the smallest option's share and β per iteration
              "curves": {"frames": [h["frames"] for h in train_rows],
                         "option_entropy": [round(h["train/option_entropy"], 4) for h in train_rows],
                         "min_option_share": [round(min(h[f"options/share_{w}"] for w in range(run["K"])), 4)
                                              for h in train_rows],
                         "termination_prob": [round(h.get("options/termination_prob", float("nan")), 4)
                                              for h in train_rows]},
              "seconds": time.time() - t0, "commit": git_head(), "command": command_line()}
    write_json_atomic(records / f"{run_key(run)}.json", record)
    # results/MANIFEST for the default records directory
    append_manifest(records.parent.parent / "MANIFEST", {"benchmark": "option_ablation", "run": run_key(run), "seed": run["seed"],
                               "command": record["command"], "commit": record["commit"],
                               "wall_s": round(record["seconds"], 1), "status": "done"})
    return record


def run_pending(args) -> None:
    pending = pending_runs(plan(), args.records, run_key)
    for field, wanted in (("env", args.envs), ("phase", args.phases), ("mechanism", args.mechanisms)):
        if wanted:
            unknown = set(wanted) - {r[field] for r in plan()}
            if unknown:
                raise SystemExit(f"--{field}s: {sorted(unknown)} is not in the plan; known: "
                                 f"{sorted({r[field] for r in plan()})}")
            pending = [r for r in pending if r[field] in wanted]
    pending = pending[: args.max_runs] if args.max_runs else pending
    print(f"{len(pending)} pending run(s) to do now; {args.workers} at a time", flush=True)
    for env in sorted({r["env"] for r in pending}):
        expert_demonstrations(env, env, 50, 0)  # fill the demo cache once, before the workers share it
    run_workers(__file__, pending, run_key, workers=args.workers, log_dir=args.run_dir, cwd=ROOT,
                extra_args=["--records", str(args.records), "--run-dir", str(args.run_dir),
                            "--eval-episodes", str(args.eval_episodes)])


def report(args) -> dict:
    """Mean ± std over seeds per (env, K, mechanism), beside the targets; partial until the plan is done."""
    planned = {run_key(r) for r in plan()}
    # records of runs the plan no longer holds (none today) are not in the table
    records = [r for r in load_records(args.records) if run_key(r) in planned]
    groups: dict[tuple, list[dict]] = {}
    for r in records:
        groups.setdefault((r["env"], r["K"], r["frames"], r["mechanism"]), []).append(r)
    rows = []
    for (env, k, frames, mech), rs in sorted(groups.items()):
        succ = [r["success"] for r in rs if r.get("success") is not None]
        shares = [r["options"]["option_share"] for r in rs if r.get("options")]
        switches = [r["options"]["switches_per_episode"] for r in rs if r.get("options")]
        prox = [r["option_map"]["switch_proximity"] for r in rs if r.get("option_map")]
        near = [p["near_fraction"] for p in prox if p["switches"]]
        rows.append({
            "env": env, "K": k, "frames": frames, "mechanism": mech, "seeds": sorted(r["seed"] for r in rs),
            "return_mean": statistics.fmean(r["return_mean"] for r in rs),
            "return_std_over_seeds": statistics.pstdev([r["return_mean"] for r in rs]),
            "success_mean": statistics.fmean(succ) if succ else None,
            "min_option_share_mean": statistics.fmean(min(s) for s in shares) if shares else None,
            "options_in_use_10pct": statistics.fmean(sum(x >= 0.10 for x in s) for s in shares) if shares else None,
            "switches_per_episode_mean": statistics.fmean(switches) if switches else None,
            # item 4: switches within 2 cells of the sub-task boundary, against switching at random steps
            "switches_near_boundary": statistics.fmean(near) if near else None,
            "uniform_near_boundary": statistics.fmean(p["uniform_fraction"] for p in prox) if prox else None,
        })
    total = len(planned)
    result = {"partial": len(records) < total, "runs_done": len(records), "runs_planned": total,
              "targets": TARGETS, "rows": rows, "command": command_line(), "commit": git_head()}
    lines = ["| env | K | steps | mechanism | seeds | return | success | min option share | options ≥10 % | "
             "switches/ep | switches near boundary (random) |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    fmt = lambda v, d=2: "–" if v is None else f"{v:.{d}f}"  # noqa: E731
    for r in rows:
        lines.append(f"| {r['env']} | {r['K']} | {r['frames']} | {r['mechanism']} | {','.join(map(str, r['seeds']))} | "
                     f"{r['return_mean']:.3g} ± {r['return_std_over_seeds']:.2g} | {fmt(r['success_mean'])} | "
                     f"{fmt(r['min_option_share_mean'])} | {fmt(r['options_in_use_10pct'], 1)} | "
                     f"{fmt(r['switches_per_episode_mean'], 1)} | {fmt(r['switches_near_boundary'])} "
                     f"({fmt(r['uniform_near_boundary'])}) |")
    table = "\n".join(lines)
    status = f"PARTIAL: {len(records)} of {total} runs" if result["partial"] else f"complete: {total} runs"
    print(f"{status}\n{table}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(args.out, result | {"table": table})
    args.out.with_suffix(".md").write_text(f"# Option ablation ({status})\n\nTargets: {TARGETS}.\n\n{table}\n")
    plot(rows, args.out.with_suffix(".png"), status)
    # the option on the grid cells, per maze task: the lowest seed of each mechanism
    for env, k, frames in sorted({(r["env"], r["K"], r["frames"]) for r in records if r.get("option_map")}):
        first: dict[str, dict] = {}
        for r in sorted(records, key=lambda r: r["seed"]):
            if (r["env"], r["K"], r["frames"]) == (env, k, frames) and r.get("option_map"):
                first.setdefault(r["mechanism"], r)
        maps = {f"{m} (s{r['seed']})": r["option_map"] for m, r in sorted(first.items())}
        plot_option_maps(args.out.parent / f"option_map_{env}_K{k}_f{frames}.png", maps,
                         f"{env}, K={k}, {frames} steps: option per cell in 10 deterministic evaluation episodes")
    return result


def plot(rows: list[dict], path: Path, status: str) -> None:
    """Per task: the smallest option's share of steps and switches per episode, one bar per mechanism."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = sorted({(r["env"], r["K"], r["frames"]) for r in rows})
    if not tasks:
        return
    fig, axes = plt.subplots(len(tasks), 2, figsize=(10, 2.6 * len(tasks)), squeeze=False)
    for (env, k, frames), (ax_share, ax_sw) in zip(tasks, axes):
        rs = [r for r in rows if (r["env"], r["K"], r["frames"]) == (env, k, frames)]
        names = [r["mechanism"] for r in rs]
        ax_share.bar(names, [r["min_option_share_mean"] or 0 for r in rs])
        ax_share.axhline(0.15 if k == 2 else 0.10, color="k", ls="--", lw=0.8)
        ax_share.set_ylabel("smallest option's share")
        ax_sw.bar(names, [r["switches_per_episode_mean"] or 0 for r in rs])
        ax_sw.axhline(1.0, color="k", ls="--", lw=0.8)
        ax_sw.set_ylabel("switches / episode")
        for ax in (ax_share, ax_sw):
            ax.set_title(f"{env}, K={k}, {frames} steps", fontsize=9)
            ax.tick_params(axis="x", rotation=30, labelsize=8)
    fig.suptitle(f"Option ablation (mean over seeds; dashed: targets) — {status}")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--records", type=Path, default=ROOT / "results" / "option_ablation" / "records")
    p.add_argument("--run-dir", type=Path, default=ROOT / "runs" / "option_ablation")
    p.add_argument("--out", type=Path, default=ROOT / "results" / "option_ablation" / "option_ablation.json")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--max-runs", type=int, default=0, help="at most this many pending runs now (0: all)")
    p.add_argument("--envs", nargs="*", default=[], help="only these envs")
    p.add_argument("--phases", nargs="*", default=[], help="only these phases (usage, task)")
    p.add_argument("--mechanisms", nargs="*", default=[], help="only these mechanisms")
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--report", action="store_true", help="only write the table of the finished runs")
    p.add_argument("--one", default="", help=argparse.SUPPRESS)  # a worker: one run, given as JSON
    args = p.parse_args(argv)
    if args.one:
        set_threads(1)
        train_one(json.loads(args.one), args.records, args.run_dir, args.eval_episodes)
        return
    if args.report:
        report(args)
        return
    args.run_dir.mkdir(parents=True, exist_ok=True)
    run_pending(args)
    report(args)


if __name__ == "__main__":
    main()
