"""The transfer recipes' report: one or more :class:`~torchrl_oirl.runs.task.TransferTask` as the
paper's table (rows: methods, columns: the envs a recipe names), the option-usage,
reward-transfer and bundled paper-budget policies' tables, ``transfer_table.{txt,csv}``, PNG plots and ``results.json``."""
from __future__ import annotations

import time
from dataclasses import asdict
from pathlib import Path
from typing import Any, Sequence

from torchrl_oirl.experts.waypoint import WaypointPlanner
from torchrl_oirl.runs.common import git_commit
from torchrl_oirl.runs.curves import learning_curve
from torchrl_oirl.runs.entry import recipe_command
from torchrl_oirl.runs.logs import log_plots, log_table
from torchrl_oirl.runs.option_maps import plot_option_maps, plot_option_paths
from torchrl_oirl.runs.report import (
    format_table,
    plot_learning_curves,
    plot_option_usage,
    plot_transfer_bars,
    write_json,
    write_table_csv,
    write_text,
)
from torchrl_oirl.runs.task import TransferTask

__all__ = ["write_transfer_report", "option_usage_table", "paper_policy_table", "paper_policy_usage_table"]


def _cell(v: dict, digits: int) -> str:
    return f"{v['mean']:.{digits}f} ± {v['std']:.{digits}f}"


def _shows_subgoals(proximity: dict | None) -> bool:
    """Whether a usage cell names the share of switches at the sub-goals (Ant-Maze / Ant-Push, with switches)."""
    return bool(proximity and proximity["switches"])


def _usage_cell(stats: dict, proximity: dict | None = None) -> str:
    shares = "/".join(f"{100 * x:.0f}" for x in stats["option_share"])
    cell = f"{shares} % · {stats['switches_per_episode']:.1f} sw"
    if _shows_subgoals(proximity):  # switches at the sub-goals, against chance
        cell += f" · {proximity['near_fraction']:.2f} at sub-goals ({proximity['uniform_fraction']:.2f} by chance)"
    return cell


def paper_policy_table(tasks: Sequence[TransferTask], columns: Sequence[str], digits: int = 1) -> str:
    """The bundled paper-budget policies' table (:attr:`TransferTask.paper_policies`), or "" if none:
    mean ± std over seeds of each seed's mean return (the mean alone for one seed), the number of seeds and the
    paper's figure in brackets."""
    rows: dict[str, dict[str, str]] = {}
    frames, episodes = set(), set()
    for task in tasks:
        for row, cells in task.paper_policies.items():
            for env, v in cells.items():
                if env in columns:
                    n = len(v["seeds"])
                    cell = _cell(v, digits) if n > 1 else f"{v['mean']:.{digits}f}"
                    paper = f" [{v['paper']:g}]" if v.get("paper") is not None else ""
                    rows.setdefault(row, {})[env] = f"{cell} (n={n}){paper}"
                    frames.update(v["frames"])
                    episodes.add(v["episodes"])
    if not rows:
        return ""
    steps = " / ".join(f"{f:,}" for f in sorted(frames))
    return format_table(rows, columns, f"Paper-budget policies bundled in torchrl_oirl/paper_policies ({steps} training "
                                       f"steps), evaluated in this run: mean ± std over n seeds of each seed's mean "
                                       f"return over {'/'.join(map(str, sorted(episodes)))} episodes [the paper's figure]")


def paper_policy_usage_table(tasks: Sequence[TransferTask], columns: Sequence[str]) -> dict[str, dict[str, str]]:
    """``rows["<row>, seed <s>"][env]``: the option usage of each bundled K > 1 paper-budget policy in the
    episodes behind :func:`paper_policy_table` (one row per seed: options are not matched across seeds)."""
    rows: dict[str, dict[str, str]] = {}
    for task in tasks:
        for row, cells in task.paper_policies.items():
            for env, v in cells.items():
                if env in columns:
                    for seed, stats in v.get("options", ()):
                        rows.setdefault(f"{row}, seed {seed}", {})[env] = _usage_cell(stats)
    return rows


def option_usage_table(tasks: Sequence[TransferTask], columns: Sequence[str]) -> dict[str, dict[str, str]]:
    """``rows[method][env]``: share of steps per option and switches per episode of the evaluation
    episodes behind each cell of the transfer table (methods with K > 1 only); on Ant-Maze / Ant-Push also the
    share of the switches within half a cell of the planner's sub-goals, beside the share of all steps there."""
    rows: dict[str, dict[str, str]] = {}
    for task in tasks:
        for row, cells in task.values.items():
            for env, v in cells.items():
                if env in columns and "options" in v:
                    rows.setdefault(row, {})[env] = _usage_cell(v["options"], v.get("switch_proximity"))
    return rows


def write_transfer_report(root: str | Path, cfg, tasks: Sequence[TransferTask], *, columns: Sequence[str], title: str,
                          digits: int = 1, t0: float | None = None, curve_key: str = "train/env_reward_mean",
                          curve_label: str = "ground-truth reward per step (training batches)") -> dict[str, Any]:
    """Print and write the transfer table of ``tasks`` (``columns``: the envs shown, in order),
    ``transfer_table.{txt,csv}``, ``transfer.png`` (bars), ``learning_curves.png``,
    ``option_usage.png`` (on the MiniGrid mazes also ``option_maps.png``, on Ant-Maze / Ant-Push
    ``option_paths.png``) and ``results.json`` under ``root``; returns the
    results dict."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    table: dict[str, dict[str, str]] = {}
    values: dict[str, dict[str, tuple[float, float]]] = {}
    for task in tasks:
        for row, cells in task.values.items():
            for env, v in cells.items():
                if env in columns:
                    table.setdefault(row, {})[env] = _cell(v, digits)
                    values.setdefault(row, {})[env] = (v["mean"], v["std"])
    text = format_table(table, columns, title)
    merged: dict[str, dict[str, str]] = {}
    for task in tasks:
        for name, per in task.reward_transfer.items():
            merged.setdefault(name, {}).update({t: _cell(v, digits) for t, v in per.items()})
    rt_text = ""
    if merged:
        rt_cols = [c for c in columns if any(c in r for r in merged.values())]
        rt_text = format_table(merged, rt_cols, "Reward transfer: PPO on the target with the learned reward "
                                                "(ground-truth return)")
    usage = option_usage_table(tasks, columns)
    at_subgoals = any(_shows_subgoals(v.get("switch_proximity")) for task in tasks for cells in task.values.values()
                      for env, v in cells.items() if env in columns and "options" in v)
    usage_text = format_table(usage, columns, "Option usage in those episodes: % of steps per option, switches "
                                              "per episode" + (" (Ant-Maze / Ant-Push: and the share of switches "
                                                               "at the sub-goals)" if at_subgoals else "")
                              ) if usage else ""
    paper_text = paper_policy_table(tasks, columns, digits)
    paper_usage = paper_policy_usage_table(tasks, columns)
    paper_usage_text = format_table(paper_usage, columns, "Option usage of the paper-budget policies in those "
                                                          "episodes: % of steps per option, switches per episode"
                                    ) if paper_usage else ""
    body = "\n\n".join(t for t in (text, usage_text, rt_text, paper_text, paper_usage_text) if t)
    print("\n" + body)
    write_table_csv(root / "transfer_table.csv", table, columns)
    write_text(root / "transfer_table.txt", body + "\n")
    log_table(table, columns, cfg.logger)

    many = len(tasks) > 1
    curves = {(f"{name}, {task.source}" if many else name): learning_curve(hist, curve_key)
              for task in tasks for name, hist in task.histories.items()}
    traces = {(f"{name}, {task.targets[-1] if task.targets else task.source}" if many else name): tr
              for task in tasks for name, tr in task.traces.items()}
    sources = ", ".join(task.source for task in tasks)
    plots = [root / "transfer.png", root / "learning_curves.png", root / "option_usage.png"]
    plot_transfer_bars(plots[0], values, "Direct policy transfer")
    plot_learning_curves(plots[1], curves, curve_label, f"oIRL on {sources}")
    plot_option_usage(plots[2], traces, "active option in evaluation episodes (last target)")
    maps = {f"{row}, {env}": cell["option_map"] for task in tasks for row, cells in task.values.items()
            for env, cell in cells.items() if env in columns and cell.get("option_map")}
    if maps:  # the MiniGrid mazes: the option on the grid cells, with the sub-task boundary
        plots.append(root / "option_maps.png")
        plot_option_maps(plots[-1], maps, "option per cell in the evaluation episodes")
    paths = {f"{row}, {env}": cell["option_paths"] for task in tasks for row, cells in task.values.items()
             for env, cell in cells.items() if env in columns and cell.get("option_paths")}
    if paths:  # Ant-Maze / Ant-Push: the option along the torso's path
        plots.append(root / "option_paths.png")
        proximity = {f"{row}, {env}": cell["switch_proximity"] for task in tasks for row, cells in task.values.items()
                     for env, cell in cells.items() if env in columns and cell.get("switch_proximity")}
        walls = {f"{row}, {env}": WaypointPlanner(env).walls().tolist() for task in tasks
                 for row, cells in task.values.items() for env in cells if f"{row}, {env}" in paths}
        plot_option_paths(plots[-1], paths, "option along the torso's path in the evaluation episodes", proximity,
                          walls)
    log_plots(plots, cfg.logger)
    result = {
        "config": asdict(cfg), "command": recipe_command(), "commit": git_commit(),
        "seconds": time.time() - t0 if t0 is not None else None,
        "tasks": [task.record() for task in tasks],
        "direct_transfer": {row: {env: {"mean": m, "std": s} for env, (m, s) in cells.items()}
                            for row, cells in values.items()},
        "table": text, "option_usage_table": usage_text, "reward_transfer_table": rt_text,
        "paper_policy_table": paper_text, "paper_policy_option_usage_table": paper_usage_text,
    }
    if len(tasks) == 1:  # one task: its records at the top level too (the layout of oirl_ant's results.json)
        result.update({"expert": tasks[0].expert, "demos": tasks[0].demos, "reward_transfer": tasks[0].reward_transfer})
    write_json(root / "results.json", result)
    print(f"\nresults: {root / 'results.json'}" + (f" ({result['seconds']:.0f} s)" if t0 is not None else ""))
    return result
