"""The paper's transfer tables, re-run with seeds and error bars, as a plan that survives interruption.

Tables (``../shared/paper/oirl.tex``):

* ``maze`` (``gridresults``): LavaCrossing-M → LavaCrossing-R and FlowerMaze-R → FlowerMaze-T,
  direct policy transfer, success rate; AIRL (K=1, depth 0), oIRL K=2 and K=4 (depth 1), ground
  truth = PPO trained on the target; 5 seeds, 10 evaluation episodes per seed.
* ``gait`` (``gaitResults``): Ant → BigAnt / Amputated Ant, return; the same rows, 3 seeds, the paper's
  500 iterations of 2,048 steps, 100 evaluation episodes; ground truth = PPO 2M steps on each target
  (2 seeds). It needs a strong Ant expert (issue 14.1): its oIRL/AIRL runs wait (the driver says so and runs
  the rest) until the bundled Ant expert returns ≥ 1,000 (``expert_floor``; ``--expert-floor`` lowers the bar).
  Beyond the paper, reward transfer (PPO 1M steps on each target with a source run's learned reward, at a fixed
  horizon, seeds 0–1) and its control (PPO on each target's own reward with the same horizon and budget).
* ``locomotion`` (the locomotion figure): imitation return per iteration on HalfCheetah and Walker2d (AIRL,
  oIRL-2, oIRL-4, 3 seeds, 500 iterations of 2,048 steps; Ant's curves are the gait table's source runs), mean ±
  std bands with the expert's return, ``results/paper_tables/locomotion.png``.
* ``hierarchical`` (``complexResults``): Ant-Maze and Ant-Push with the normal Ant → the same tasks with
  BigAnt / Amputated Ant, success rate; the same rows, 3 seeds, 500 iterations, 100 evaluation episodes.
  Demonstrations: the bundled waypoint experts (``AntMaze`` / ``AntPush``, :mod:`torchrl_oirl.experts.waypoint`),
  themselves the table's first run (issue 17.1: the SAC skill on ``AntGoal`` composed with the planner, bundled as
  ``torchrl_oirl/experts/<task>.pt`` once its success over 100 episodes reaches 0.9 on the task; the oIRL/AIRL
  runs wait for it, the driver says so);
  ground truth: the same construction with the goal-reaching locomotion skill trained on the target body
  (SAC on ``<body>AntGoal`` with goals replaced when reached, ``recipes/train_expert_sac.py``: the demonstrators'
  skill fine-tuned for 300k steps on the body, ``--init-from`` their expert run's final checkpoint — so these runs
  wait for it — composed with the planner by ``recipes/train_goal_ant.py --goal-policy``; one run per body
  covering both tasks).

Every run trains with the recipes' own code (:func:`torchrl_oirl.runs.oirl.train_oirl`,
:func:`torchrl_oirl.runs.transfer.ground_truth_policy`, ``recipes/train_expert_sac.py`` and
``recipes/train_goal_ant.py``) and evaluates the final
deterministic policy (on the deterministic MiniGrid mazes also the sampled one) on the source and the target(s) (:func:`torchrl_oirl.runs.oirl.evaluate_on`, N independent
episodes), recording return, success (MiniGrid: return > 0; Ant-Maze / Ant-Push: the env's goal test), option
usage and the learning curve
(evaluation on the source every 10 iterations, which is where the budget's plateau is read).
The MuJoCo tables' runs train with ``OnPolicyConfig.compile`` (the update through ``torch.compile``, ~1.8×
faster on CPU; the same maths to float rounding); the maze table, begun before it existed, stays eager
(each record says which). Each finished run is one JSON record under ``results/paper_tables/records/`` (committed); a line
per run goes to ``results/MANIFEST``. ``--report`` writes ``results/RESULTS.md`` (each table in the
paper's layout, mean ± std over seeds beside the paper's figures and as a fraction of ground
truth), per-seed CSVs and marks every table partial until all its runs are in; the hand-written
``results/paper_tables/discussion.md`` (where we match or miss the paper, and why) is appended to it.

A run that a working stint cannot finish resumes on a fresh machine from the run cache
(``results/run_cache/paper_tables/<run>/checkpoints/latest.pt``, committed; ~1–3 MB per run): at the end of
a stint ``--stash`` copies the last checkpoint of every unfinished run there (and drops those of runs
that have finished); the next invocation copies them back before it starts the runs.
Runs that wait when the command starts (a table's learners for its bundled expert, reward transfer for its
source run's learned reward) start in the same invocation once that has finished: the driver re-plans whenever
a run finishes (:func:`prepare_pending`); ``--max-runs`` does only the runs pending at the start.

    .venv/bin/python benchmarks/paper_tables.py --workers 2 --max-runs 6   # the next 6 pending runs
    .venv/bin/python benchmarks/paper_tables.py --stash                    # end of a stint: then commit
    .venv/bin/python benchmarks/paper_tables.py --report
"""
from __future__ import annotations

import argparse
import csv
import json
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

from _common import ROOT, command_line, git_head, set_threads
from run_plan import (CHECKPOINT, append_manifest, load_records, pending_runs, remove_empty_dirs, restore_checkpoints,
                      run_workers, stash_checkpoints, stops_with_parent, write_json_atomic)

from torchrl_oirl.data.demos import atomic_file
from torchrl_oirl.experts.store import EXPERT_DIR, bundled_experts, expert_path
from torchrl_oirl.experts.waypoint import WaypointPlanner, body_prefix, maze_task, task_of
from torchrl_oirl.runs.common import policy_arch
from torchrl_oirl.runs.curves import learning_curve, mean_curve, plot_curve_panels
from torchrl_oirl.runs.experts import MissingExpertError, resolve_experts
from torchrl_oirl.runs.methods import GROUND_TRUTH_ROW, method_name
from torchrl_oirl.runs.oirl import (build_oirl, evaluate_on, expert_demonstrations, train_oirl,
                                   train_on_learned_reward)
from torchrl_oirl.runs.option_maps import plot_option_paths
from torchrl_oirl.runs.paper_policies import PAPER_POLICY_DIR, load_paper_reward, reward_path, save_paper_policy
from torchrl_oirl.runs.transfer import ground_truth_policy

METHODS = {"AIRL": (1, 0), "oIRL-2": (2, 1), "oIRL-4": (4, 1)}  # name: (K, depth)
TABLES = {
    "maze": {"tasks": {"LavaCrossing-M": ["LavaCrossing-R"], "FlowerMaze-R": ["FlowerMaze-T"]},
             "seeds": (0, 1, 2, 3, 4), "gt_seeds": (0, 1, 2, 3, 4), "frames": 500_000, "gt_frames": 500_000,
             "eval_episodes": 10, "metric": "success",
             # gridresults: AIRL / oIRL-2 / oIRL-4 / ground truth, success rate on the target maze
             "paper": {"LavaCrossing-R": (0.64, 0.67, 0.81, 1.00), "FlowerMaze-T": (0.11, 0.20, 0.23, 1.00)}},
    "gait": {"tasks": {"Ant": ["BigAnt", "AmputatedAnt"]}, "seeds": (0, 1, 2), "gt_seeds": (0, 1),
             "frames": 1_024_000, "gt_frames": 2_000_000, "eval_episodes": 100, "metric": "return", "compile": True,
             # imitating a weak expert measures nothing: these runs wait until the bundled Ant expert reaches
             # issue 14.1's target (the SAC one returns 1462.6, the former PPO one 39.1; --expert-floor changes the bar)
             "expert_floor": {"Ant": 1000.0},
             # beyond the paper: reward transfer, a fresh PPO policy on each target trained on the learned reward
             # of a finished source run (its bundled rewards/<run>.pt), evaluated on the target's own reward (and
             # rule). It trains at a fixed horizon: the state-only reward is recovered up to a constant, and the
             # bundled ones are below zero on every state measured (benchmarks/learned_reward_level.py), so on a
             # body whose episode ends when it falls they would pay PPO to fall at once. And on the reward
             # standardised (mean 0, std 1 over random-action steps on the target): the PPO settings assume rewards
             # of order one; at -12 +- 3 per step the first two runs' policy scale collapsed (one update went NaN)
             # with, as its control, PPO on each target's own reward at the same fixed horizon and budget (seeds
             # ground_truth_seeds): the ground truth above trains where falling ends the episode, so beside it
             # alone a reward-transfer figure would mix the learned reward's effect with the horizon's
             "reward_transfer": {"seeds": (0, 1), "frames": 1_000_000, "fixed_horizon": True, "standardize": True,
                                 "ground_truth_seeds": (0, 1)},
             # gaitResults: AIRL / oIRL-2 / oIRL-4 / ground truth, return on the target body
             "paper": {"BigAnt": (-11.6, 4.7, -1.7, 142.9), "AmputatedAnt": (134.3, 122.6, 167.1, 335.4)}},
    # (the plan runs the tables in this order — issue 14's before issue 17's hierarchical table, whose expert run
    # gating_first starts at once on a worker of its own)
    # the locomotion figure (imitation return per iteration, no transfer): HalfCheetah and Walker2d here, Ant's
    # curves are the gait table's source runs
    "locomotion": {"tasks": {"HalfCheetah": [], "Walker2d": []}, "seeds": (0, 1, 2), "gt_seeds": (),
                   "frames": 1_024_000, "gt_frames": 0, "eval_episodes": 10, "metric": "return", "paper": {},
                   "compile": True,
                   "figure": {"HalfCheetah": "locomotion", "Walker2d": "locomotion", "Ant": "gait"}},
    # the demonstrations come from the bundled waypoint experts (AntMaze.pt / AntPush.pt, issue 17);
    # ground truth = the same construction with the locomotion skill trained on the target body (SAC on
    # <body>AntGoal, the Ant expert's route: PPO reached goal-success 0.16-0.28 in 1-3M steps, results/goal_ant/):
    # one run per body gives that body's cells of both tasks. It fine-tunes the demonstrators' skill (their expert
    # run's final SAC checkpoint, train_expert_sac.py --init-from) for gt_frames on the target body: from scratch
    # the normal Ant's skill took 1M steps (~9 h a body here); the shortened or lengthened legs keep the
    # observation and action sizes, and a stronger reference is what ground truth is for
    "hierarchical": {"tasks": {"AntMaze": ["BigAntMaze", "AmputatedAntMaze"], "AntPush": ["BigAntPush", "AmputatedAntPush"]},
                     "seeds": (0, 1, 2), "gt_seeds": (0,), "gt_bodies": ("BigAnt", "AmputatedAnt"),
                     # the demonstrators are a run of the plan: the same construction on the normal Ant, bundled
                     # as torchrl_oirl/experts/<task>.pt where its composed success over 100 episodes reaches the
                     # floor. Issue 17.1's target is 0.9 (the report holds them to it); the floor is lower because
                     # after 1.2M SAC steps and every lever below the skill still turns over now and then, which
                     # Ant-Push's ~450-step route pays for most (the chosen expert: Ant-Maze 0.93, Ant-Push 0.86
                     # over 100 episodes; results/goal_ant/). So the table runs on the best demonstrators reached,
                     # provided at least half their episodes succeed; their demonstrations are their successful
                     # episodes only (runs.oirl.expert_demonstrations), and the ground truth is the same
                     # construction on each target body, held to no floor
                     "expert": {"body": "Ant", "seed": 0, "frames": 1_200_000, "floor": 0.5, "target": 0.9},
                     # the SAC skill's healthy bonus (gymnasium's, not the paper's 0.05): the composed experts failed
                     # by ending episodes with the torso above the Ant's healthy range (results/goal_ant/), which this
                     # makes cost ~100 in value; the Ant's skill switched to it at 380k steps (its record's configs)
                     "skill_healthy_reward": 1.0,
                     # and a bound on its force: the policy acts within [-0.6, 0.6] (train_expert_sac.py
                     # --action-bound). The composed experts still ended most episodes too high or upside down, and
                     # the 540k skill with its actions scaled by 0.5 / 0.6 after training reached Ant-Maze 0.90 / 0.80
                     # (Ant-Push 0.00, out of time / 0.30) on 20 episodes (results/goal_ant/action_scale_*.json): a
                     # gentler gait, which the bound makes the skill learn to be fast in. Tried first and discarded
                     # (their steps too): a control cost of 0.5 from 620k (a saturated action then cost more than the
                     # bonus and the skill learned to end its episodes), then 0.1 (680k: no better, composed success
                     # falling since 540k). The skill resumed from its 540k checkpoint with the bound (its configs).
                     "skill_action_bound": 0.6,
                     # and upside down is unhealthy (train_expert_sac.py --healthy-upright): at 620k, 30k steps
                     # into the bound, the skill's most common failure was lying on its back until the time limit
                     # (AntGoal 4, Ant-Maze 7, Ant-Push 9 of 20 episodes each; results/goal_ant/), which the
                     # height rule does not end and the bonus kept paying for. The Ant's skill switched to it at
                     # its 640k checkpoint (its configs).
                     "skill_healthy_upright": True,
                     # and its torso kept 0.1 m below the top of the body's healthy range (train_expert_sac.py
                     # --healthy-z-margin), which the composed tasks end an episode above: at 900k steps its
                     # composed success had fallen to Ant-Maze 0.30 / Ant-Push 0.30 of 20 (0.80 / 0.75 at 830k),
                     # 7 of 20 episodes of each ending with the torso just above 1.0 m (1.00-1.05) at speed, and
                     # the 830k skill with its actions scaled by 0.8 after training reached 0.90 / 0.80 with 0 / 2
                     # too high (results/goal_ant/). The Ant's skill switched to it at its 920k checkpoint
                     # (its configs), and trains on to 1.2M for it
                     "skill_healthy_z_margin": 0.1,
                     # the skill evaluated and bundled is the best of its snapshots (every 20k steps) over its run's
                     # last 100k steps and its final policy, by the lowest composed task success on 20 episodes per
                     # task at other start states than the final evaluation's (train_goal_ant.py --select-from):
                     # SAC's policy swings between nearby checkpoints — the Ant's composed Ant-Maze / Ant-Push
                     # success was 0.80 / 0.75 at 830k steps and 0.30 / 0.30 at 900k (20 episodes each)
                     "skill_selection": {"every": 20_000, "last": 100_000, "episodes": 20},
                     # then the gain on the chosen skill's actions in the composed expert (train_goal_ant.py
                     # --action-scales, on the same selection episodes; 1 first: it wins ties): a gain below 1 is a
                     # gentler gait of the same skill — the 830k skill's actions scaled by 0.8 / 0.9 reached
                     # Ant-Maze 0.90 / 0.85 and Ant-Push 0.80 / 0.65 of 20 (0.80 / 0.75 unscaled), the 540k skill's
                     # by 0.5 / 0.6 Ant-Maze 0.90 / 0.80 (0.45 unscaled; results/goal_ant/), while Ant-Push's
                     # 34 m route in 25 s needs its speed: a gain too low runs out of time there
                     "skill_action_scales": (1.0, 0.9, 0.8),
                     "gt_skill_from_expert": True,
                     # the oIRL/AIRL learners train at a fixed horizon (train_oirl(fixed_horizon=True): in their
                     # own envs neither a fall nor the goal ends an episode, as imitation's seals envs, AIRL's own
                     # Ant and HIRO's Ant-Push; evaluation keeps the tasks' rules). Under the tasks' rules the
                     # AIRL learner on Ant-Maze ended its episodes within 8 steps by 676k of its 1M steps (its
                     # discriminator's reward -10.6 per step; results/survival_bias/): the gait table's survival
                     # bias, which on a task judged by reaching a goal leaves nothing to measure
                     "learner_fixed_horizon": True,
                     # and act within ±0.5, the range of their demonstrations (the skill bounded to ±0.6, its
                     # actions scaled by 0.8: |a| ≤ 0.48). Unbounded, the AIRL learner on Ant-Maze at the fixed
                     # horizon drifted to the box's edges (62 % of its action entries at ±1 by 410k steps, policy
                     # entropy −475 by 740k, then NaN) where the expert never acts, its discriminator won through
                     # log π (D on its transitions 0.002–0.07), its reward −18 per step; bounded, the same run kept
                     # D at 0.80 / 0.20 and every evaluation episode upright to its 500 steps (results/survival_bias/:
                     # benchmarks/survival_bias.py --env AntMaze --action-bound 0.5, discriminator_terms.py). A mean
                     # bounded before the tanh instead (--loc-bound 5) collapsed as the unbounded one did
                     "learner_action_bound": 0.5,
                     "frames": 1_024_000, "gt_frames": 300_000, "eval_episodes": 100, "metric": "success",
                     # and BigAnt's ground truth trains on to 1M steps: after 300k its skill composed with the planner
                     # reached 0.00 on both tasks (12 of 20 BigAntMaze episodes fell, its BigAntGoal return 97-381
                     # without a trend; results/goal_ant/), no reference. The longer run continues from the 300k
                     # run's checkpoint (continue_skill_runs); that record stays, out of the table. Amputated Ant's
                     # 300k composed 0.93 / 0.88 (the paper's 0.98 / 0.86)
                     "gt_frames_by_body": {"BigAnt": 1_000_000},
                     "compile": True,
                     # beyond the paper, labelled rows of their own (never in the paper's rows): the learners
                     # reach no goal, and the learned reward's shape tracks where the learner's own states are
                     # (results/hierarchical_diagnostics/: a discriminator against the current policy only, the
                     # question this row asks; its answer is in the same README). AIRL's reference code trains
                     # its discriminator against a replay of past policies' paths (fusion=True in its Ant scripts:
                     # as many old paths as new per fit, from a buffer of 100), which the paper does not mention;
                     # here the last 10 batches' transitions (DiscriminatorHook(replay_batches=10), ~Fu's buffer
                     # of 10 iterations' halves)
                     "extensions": ({"method": "AIRL", "source": "AntMaze", "seeds": (0, 1, 2), "disc_replay": 10},),
                     # complexResults: AIRL / oIRL-2 / oIRL-4 / ground truth, success rate on the target
                     "paper": {"BigAntMaze": (0.28, 0.62, 0.55, 0.96), "AmputatedAntMaze": (0.14, 0.29, 0.31, 0.98),
                               "BigAntPush": (0.02, 0.46, 0.55, 0.90), "AmputatedAntPush": (0.17, 0.34, 0.41, 0.86)}},
}
ROW_NAMES = ("AIRL", "oIRL-2", "oIRL-4", "ground truth")
BUNDLED_TABLES = ("gait", "hierarchical")
"""The tables whose oIRL/AIRL runs (and the gait table's PPO ground truth) ship their final policy and learned reward
with the package (:func:`bundle_policy`): ``recipes/oirl_ant.py`` evaluates the gait table's, and
``recipes/oirl_ant_hierarchical.py`` the hierarchical learners', which also let the diagnostics
(``reward_along_route.py``, ``reward_retrain.py``) and reviewers measure a finished run on any machine."""


def _learner(table: str, method: str, source: str, seed: int, **extra) -> dict:
    """An oIRL/AIRL run of ``table`` on ``source`` (its targets, budget and, where the table sets them, fixed horizon
    and action bound), with ``extra`` (an extension's setting) after them."""
    spec = TABLES[table]
    return {"table": table, "method": method, "source": source, "targets": spec["tasks"][source], "seed": seed,
            "frames": spec["frames"], **({"fixed_horizon": True} if spec.get("learner_fixed_horizon") else {}),
            **({"action_bound": spec["learner_action_bound"]} if spec.get("learner_action_bound") else {}), **extra}


def plan() -> list[dict]:
    """Every run, the maze table first; within a table seed by seed, so early records cover every row."""
    runs = []
    for table, spec in TABLES.items():
        if "expert" in spec:  # first: the table's oIRL/AIRL runs wait for what it bundles
            runs.append(expert_run(table))
        for i in range(max(len(spec["seeds"]), len(spec["gt_seeds"]))):
            for source, targets in spec["tasks"].items():
                if i < len(spec["seeds"]):
                    runs += [_learner(table, method, source, spec["seeds"][i]) for method in METHODS]
                if i < len(spec["gt_seeds"]) and "gt_bodies" not in spec:
                    for target in targets:
                        runs.append({"table": table, "method": "ground truth", "source": source, "targets": [target],
                                     "seed": spec["gt_seeds"][i], "frames": spec["gt_frames"]})
            if i < len(spec["gt_seeds"]):
                for body in spec.get("gt_bodies", ()):  # one locomotion policy per body, every task's cell
                    runs.append({"table": table, "method": "ground truth", "body": body, "source": body,
                                 "targets": [t for ts in spec["tasks"].values() for t in ts if t.startswith(body)],
                                 "seed": spec["gt_seeds"][i],
                                 "frames": spec.get("gt_frames_by_body", {}).get(body, spec["gt_frames"]),
                                 **({"init_from": run_key(expert_run(table))} if spec.get("gt_skill_from_expert")
                                    else {})})
        for ext in spec.get("extensions", ()):  # beyond the paper: after its rows
            runs += [_learner(table, ext["method"], ext["source"], seed, disc_replay=ext["disc_replay"])
                     for seed in ext["seeds"]]
        rt = spec.get("reward_transfer")
        for seed in (rt["seeds"] if rt else ()):  # after the source runs they start from
            for source, targets in spec["tasks"].items():
                for method in METHODS:
                    for target in targets:
                        runs.append({"table": table, "method": method, "transfer": "reward", "source": source,
                                     "targets": [target], "seed": seed, "frames": rt["frames"],
                                     "source_frames": spec["frames"], "fixed_horizon": rt["fixed_horizon"],
                                     "standardize": rt["standardize"]})
        for seed in (rt.get("ground_truth_seeds", ()) if rt else ()):  # the control: the target's own reward
            for source, targets in spec["tasks"].items():
                for target in targets:
                    runs.append({"table": table, "method": "ground truth", "transfer": "reward", "source": source,
                                 "targets": [target], "seed": seed, "frames": rt["frames"],
                                 "fixed_horizon": rt["fixed_horizon"]})
    return runs


def expert_run(table: str) -> dict:
    """The run that builds ``table``'s demonstrators: the composed waypoint expert on its ``expert`` body,
    evaluated on every source task of the table."""
    ex = TABLES[table]["expert"]
    return {"table": table, "method": "expert", "body": ex["body"], "source": ex["body"],
            "targets": list(TABLES[table]["tasks"]), "seed": ex["seed"], "frames": ex["frames"]}


def gating_first(runs: list[dict]) -> list[dict]:
    """``runs`` with those that other runs wait for first (a table's expert run: its oIRL/AIRL runs are held back
    until it bundles the experts), the rest in the plan's order. The plan lists the tables one after the other, so
    without this the hierarchical expert — the longest serial chain of the plan — would wait for every table before
    it; first, it takes one worker while the other works through the tables."""
    return sorted(runs, key=lambda r: r["method"] != "expert")  # stable: the plan's order otherwise


def unbundled_experts(records: Path) -> set[str]:
    """Keys of the finished expert runs that did not bundle every task's expert (below the floor): their
    checkpoints stay in the run cache, for a run with a larger budget to continue from."""
    out = set()
    for table in TABLES:
        if "expert" in TABLES[table]:
            key = run_key(expert_run(table))
            path = records / f"{key}.json"
            if path.is_file() and set(json.loads(path.read_text()).get("bundled", [])) != set(TABLES[table]["tasks"]):
                out.add(key)
    return out


def skills_to_fine_tune(records: Path) -> set[str]:
    """Keys of the runs whose final SAC checkpoint an unfinished ground-truth run fine-tunes (``init_from``):
    their checkpoints stay in the run cache after they finish."""
    return {r["init_from"] for r in pending_runs(plan(), records, run_key) if r.get("init_from")}


def _budget_prefix(key: str) -> str:
    """A run key up to its budget (``"<table>-<method>-<body>-s<seed>-f"``): the runs of one skill at any budget."""
    return key[: key.rindex("-f") + 2]


def skills_to_continue(records: Path, run_dir: Path | None = None) -> set[str]:
    """Keys of the finished skill runs (an expert or ground-truth SAC run, ``"body"``) that a pending run of the same
    skill with a larger budget continues from (:func:`continue_skill_runs`): their checkpoints stay in the run cache
    until that run has a checkpoint of its own (under ``run_dir``, when given)."""
    pending = [run_key(r) for r in pending_runs(plan(), records, run_key) if "body" in r
               and not (run_dir is not None and (run_dir / run_key(r) / CHECKPOINT).is_file())]
    out = set()
    for path in records.glob("*.json"):  # a shorter budget is no longer in the plan: only its record is left
        key = path.stem
        if "-f" in key and any(_budget_prefix(p) == _budget_prefix(key)
                               and int(p[len(_budget_prefix(p)):]) > int(key[len(_budget_prefix(key)):]) for p in pending):
            out.add(key)
    return out


def continue_skill_runs(runs: list[dict], run_dir: Path, cache: Path) -> list[str]:
    """A skill run (the expert's or a ground truth's SAC skill, ``"body"``) with a larger budget than an earlier one
    of the same table, method, body and seed (its ``frames`` raised: the expert's because the earlier one stayed below
    the floor, BigAnt's ground truth because its skill did not compose) starts from that run's checkpoint — under
    ``run_dir`` or in the run cache, the largest budget first — instead of from scratch: SAC resumes it and trains
    on to the new budget. Returns ``"<new> from <earlier>"`` per run continued."""
    out = []
    for run in runs:
        if "body" not in run:
            continue
        key = run_key(run)
        if any((d / key / CHECKPOINT).is_file() for d in (run_dir, cache)):
            continue
        prefix = _budget_prefix(key)
        earlier = {}  # budget: checkpoint of an earlier run of this skill
        for d in (cache, run_dir):  # run_dir last: this machine's checkpoint wins over the cached one
            for path in d.glob(f"{prefix}*/{CHECKPOINT.as_posix()}"):
                budget = path.parents[1].name[len(prefix):]
                if budget.isdigit() and int(budget) < run["frames"]:
                    earlier[int(budget)] = path
        if earlier:
            src = earlier[max(earlier)]
            dst = run_dir / key / CHECKPOINT
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, dst)
            out.append(f"{key} from {src.parents[1].name}")
    return out


def is_reward_transfer(run: dict) -> bool:
    """A reward-transfer run (PPO on a target with a source run's learned reward; method ``"ground truth"``: its
    control, PPO on the target's own reward with the same horizon and budget), not a direct-transfer one."""
    return run.get("transfer") == "reward"


def is_extension(run: dict) -> bool:
    """A run beyond the paper's method (a table's ``extensions``: the discriminator against a replay of past
    batches), reported in rows of its own, never in the paper's."""
    return bool(run.get("disc_replay"))


def extension_row(run: dict, method: str | None = None) -> str:
    """The row name of an extension run: its method (``method``: another name of it, e.g. the bundle's
    ``AIRL (K=1, depth 0)``) and what it changes, e.g. ``AIRL, discriminator replay 10``."""
    return f"{method or run['method']}, discriminator replay {run['disc_replay']}"


def source_run(run: dict) -> dict:
    """The finished oIRL/AIRL run whose learned reward the reward-transfer ``run`` trains on."""
    spec = TABLES[run["table"]]
    return {"table": run["table"], "method": run["method"], "source": run["source"],
            "targets": spec["tasks"][run["source"]], "seed": run["seed"], "frames": run["source_frames"]}


def held_back(runs: list[dict], floor: float | None = None,
              policies: Path = PAPER_POLICY_DIR) -> tuple[list[dict], list[str]]:
    """Split ``runs`` into those to do now and the reasons the rest wait: an oIRL/AIRL run of a table with an
    ``expert_floor`` waits while its source's bundled expert returns less (``floor`` overrides the tables'); a
    reward-transfer run waits for its source run's bundled learned reward (under ``policies``)."""
    ready, reasons = [], {}
    for run in runs:
        if is_reward_transfer(run) and run["method"] == "ground truth":  # the control needs no source run
            ready.append(run)
            continue
        if is_reward_transfer(run):
            src = run_key(source_run(run))
            if reward_path(policies / run["source"] / f"{src}.pt").is_file():
                ready.append(run)
            else:
                count = reasons.get(("reward", src), (0,))[0] + 1
                reasons[("reward", src)] = (count, f"{run['table']}: {{n}} reward-transfer run(s) wait for {src} "
                                                   f"(its learned reward is bundled when it finishes)")
            continue
        if run.get("init_from") and not set(TABLES[run["table"]]["tasks"]) <= set(bundled_experts()):
            key = (run["table"], "init_from")  # a ground-truth skill fine-tunes the demonstrators' skill
            count = reasons.get(key, (0,))[0] + 1
            reasons[key] = (count, f"{run['table']}: {{n}} ground-truth run(s) wait for the run {run['init_from']} to "
                                   f"bundle every task's expert ({', '.join(TABLES[run['table']]['tasks'])}): they "
                                   f"fine-tune its skill on their bodies")
            continue
        if run["method"] in METHODS and "expert" in TABLES[run["table"]] and run["source"] not in bundled_experts():
            key = (run["table"], run["source"], "waypoint")
            count = reasons.get(key, (0,))[0] + 1
            floor_ = TABLES[run["table"]]["expert"]["floor"]
            reasons[key] = (count, f"{run['table']}: {{n}} run(s) on {run['source']} wait for its bundled expert "
                                   f"(torchrl_oirl/experts/{run['source']}.pt): the run {run_key(expert_run(run['table']))} "
                                   f"bundles it once its composed success on {run['source']} reaches {floor_:g} (its "
                                   f"record says what it reached; below that, raise TABLES[{run['table']!r}]['expert']"
                                   f"['frames']: the longer run continues from its checkpoint)")
            continue
        spec_floor = TABLES[run["table"]].get("expert_floor", {}).get(run["source"])
        need = spec_floor if floor is None or spec_floor is None else floor
        if need is None or run["method"] == "ground truth":
            ready.append(run)
            continue
        meta = json.loads(expert_path(run["source"]).with_suffix(".json").read_text())
        got = meta.get("final_return_mean", float("-inf"))
        if got >= need:
            ready.append(run)
            continue
        key = (run["table"], run["source"])
        count = reasons.get(key, (0,))[0] + 1
        reasons[key] = (count, f"{run['table']}: {{n}} run(s) on {run['source']} wait — its bundled expert returns "
                                f"{got:.1f} < {need:g} (issue 14.1); bundle a stronger one (recipes/train_expert_sac.py "
                                f"--env {run['source']} --export torchrl_oirl/experts/{run['source']}.pt) or lower the "
                                f"bar with --expert-floor")
    return ready, [text.format(n=n) for n, text in reasons.values()]


def run_key(run: dict) -> str:
    if is_reward_transfer(run):
        return (f"{run['table']}-{run['method'].replace(' ', '_')}-reward-{run['targets'][0]}-s{run['seed']}"
                f"-f{run['frames']}")
    where = run.get("body") or (run["targets"][0] if run["method"] == "ground truth" else run["source"])
    horizon = "-fixed_horizon" if run.get("fixed_horizon") else ""  # not the same run as one under the env's rule
    horizon += f"-bound{run['action_bound']:g}" if run.get("action_bound") else ""  # nor as an unbounded learner
    horizon += f"-replay{run['disc_replay']}" if run.get("disc_replay") else ""  # nor as the paper's discriminator
    return f"{run['table']}-{run['method'].replace(' ', '_')}-{where}{horizon}-s{run['seed']}-f{run['frames']}"


PATH_EPISODES_KEPT = 2
"""Episodes of the option along the torso's path a record keeps (Ant-Maze / Ant-Push, K > 1), for the plot."""


def record_cell(res: dict) -> dict:
    """A record's evaluation cell from :func:`~torchrl_oirl.runs.oirl.evaluate_on`'s result: return mean, std and
    episodes, and where the evaluation has them success, route progress (with each episode's), option usage."""
    out = {"return_mean": res["mean"], "return_std": res["std"], "episodes": res["episodes"]}
    for key in ("success", "progress", "options", "switch_proximity"):  # success: the mazes and the Ant tasks,
        # progress: Ant-Maze / Ant-Push (evaluate_on)
        if key in res:
            out[key] = res[key]
    if "progress_episodes" in res:  # where each episode ended along the route, to the hundredth
        out["progress_episodes"] = [round(v, 2) for v in res["progress_episodes"]]
    if "option_paths" in res:  # a few episodes, to the centimetre: records stay kilobytes
        out["option_paths"] = [{"xy": [[round(v, 2) for v in xy] for xy in ep["xy"]], "option": ep["option"]}
                               for ep in res["option_paths"][:PATH_EPISODES_KEPT]]
    return out


def composed_waypoint_run(run: dict, where: Path, episodes: int) -> tuple[dict, dict | None]:
    """The waypoint expert's construction on ``run["body"]`` — the hierarchical table's demonstrators (the normal
    Ant, :func:`expert_run`) and its ground truth (each target body): SAC (``recipes/train_expert_sac.py``) trains
    the goal-reaching locomotion skill on ``<body>AntGoal`` with goals replaced when reached and the table's
    ``skill_healthy_reward``, ``skill_action_bound``, ``skill_healthy_upright`` and ``skill_healthy_z_margin`` (resuming from
    ``where``), then ``recipes/train_goal_ant.py --goal-policy`` steers it with the waypoint planner on each of
    ``run["targets"]`` and measures the composed expert's success over ``episodes`` episodes (the experts are
    written to ``where/composed/<env>.pt``). A run with ``init_from`` (ground truth, the table's
    ``gt_skill_from_expert``) starts its skill from that run's final SAC checkpoint under ``where``'s parent
    (:func:`prepare_pending` puts it there). Returns ``({env: cell}, selection)`` — ``selection``: which snapshot
    of the skill was composed and every candidate's figures (``None`` without candidates); the skill's own AntGoal
    figures are in ``where/results.json``. The skill composed is the best of its snapshots over the last
    ``skill_selection["last"]`` steps and its final policy (:func:`skill_snapshots`, ``train_goal_ant.py
    --select-from``), composed with the best of the table's ``skill_action_scales`` (``--action-scales``)."""
    body, tasks = run["body"], sorted({task_of(t) for t in run["targets"]})
    goal_env = f"{body_prefix(body)}AntGoal"
    skill = where / f"{goal_env}-sac.pt"
    selection = TABLES[run["table"]]["skill_selection"]
    subprocess.run([sys.executable, str(ROOT / "recipes" / "train_expert_sac.py"), "--env", goal_env,
                    "--goals-per-episode", "1000", "--healthy-reward", str(TABLES[run["table"]]["skill_healthy_reward"]),
                    "--action-bound", str(TABLES[run["table"]]["skill_action_bound"]),
                    "--healthy-upright", str(TABLES[run["table"]]["skill_healthy_upright"]).lower(),
                    "--healthy-z-margin", str(TABLES[run["table"]]["skill_healthy_z_margin"]),
                    "--total-frames", str(run["frames"]), "--seed", str(run["seed"]),
                    "--checkpoint-every", "10000", "--final-episodes", str(episodes), "--run-dir", str(where),
                    "--export", str(skill), "--snapshot-every", str(selection["every"]),
                    *(["--init-from", str(where.parent / run["init_from"] / CHECKPOINT)] if run.get("init_from") else [])],
                   check=True, cwd=ROOT, **stops_with_parent())
    candidates = [p for n, p in skill_snapshots(where) if in_selection_window(run, n)]
    composed_dir = where / "composed"
    subprocess.run([sys.executable, str(ROOT / "recipes" / "train_goal_ant.py"), "--body", body,
                    "--goal-policy", str(skill), "--seed", str(run["seed"]), "--run-dir", str(composed_dir),
                    *(["--select-from", *map(str, candidates)] if candidates else []),
                    "--select-episodes", str(selection["episodes"]),
                    "--action-scales", *map(str, TABLES[run["table"]]["skill_action_scales"]),
                    "--progress", "false", "--evaluate-composed", *tasks, "--composed-episodes", str(episodes),
                    "--export-composed", str(composed_dir)], check=True, cwd=ROOT, **stops_with_parent())
    results = json.loads((composed_dir / "results.json").read_text())
    composed = results["composed"]
    return {env: {"success": composed[env]["success_rate"], "return_mean": composed[env]["return_mean"],
                  "episodes": composed[env]["episodes"],
                  **({"progress": composed[env]["progress_mean"]} if "progress_mean" in composed[env] else {}),
                  **({"progress_episodes": composed[env]["progress_episodes"]}
                     if "progress_episodes" in composed[env] else {})}  # the learners' cells have them too
            for env in run["targets"]}, results.get("selection")


def skill_snapshots(where: Path) -> list[tuple[int, Path]]:
    """``(frames, path)`` of the SAC skill's snapshots under ``where/snapshots`` (``--snapshot-every``), in order."""
    found = [(p.stem.removeprefix("frames_"), p) for p in (where / "snapshots").glob("frames_*.pt")]
    return sorted((int(n), p) for n, p in found if n.isdigit())


def in_selection_window(run: dict, frames: int) -> bool:
    """Whether a snapshot at ``frames`` of the SAC skill ``run`` is a candidate of its selection (the table's
    ``skill_selection["last"]`` steps before its budget; the final policy is the last candidate)."""
    return run["frames"] - TABLES[run["table"]]["skill_selection"]["last"] < frames < run["frames"]


def carry_skill_snapshots(runs: list[dict], src_dir: Path, dst_dir: Path) -> list[str]:
    """Copy the selection-window snapshots (``.pt`` + ``.json``) of each SAC skill run among ``runs`` from
    ``src_dir/<run>/snapshots`` to ``dst_dir/<run>/snapshots`` where missing: ``--stash`` carries them into the run
    cache beside the run's checkpoint (~0.4 MB each, 5 a run), the driver back into a fresh machine's run
    directory, so that its selection has every candidate. Returns the files copied."""
    copied = []
    for run in runs:
        if "body" not in run:
            continue
        for frames, path in skill_snapshots(src_dir / run_key(run)):
            if not in_selection_window(run, frames):
                continue
            for file in (path, path.with_suffix(".json")):
                dst = dst_dir / run_key(run) / "snapshots" / file.name
                if file.is_file() and not dst.is_file():
                    dst.parent.mkdir(parents=True, exist_ok=True)
                    shutil.copyfile(file, dst)
                    copied.append(str(dst))
    return copied


def drop_skill_snapshots(finished: list[dict], cache: Path) -> None:
    """Remove the cached snapshots of the ``finished`` runs (their selection is done), and their run's cache
    directory once nothing else is in it."""
    for run in finished:
        where = cache / run_key(run)
        if (where / "snapshots").is_dir():
            shutil.rmtree(where / "snapshots")
            remove_empty_dirs(where / "checkpoints", where)


def bundle_waypoint_experts(run: dict, where: Path, evals: dict, experts: Path | None = None) -> list[str]:
    """The expert run's composed experts whose success reaches the table's floor, copied (``.pt`` + ``.json``)
    into ``experts`` (default: the package's bundled experts, which the oIRL/AIRL runs' demonstrations come
    from). Returns the envs bundled."""
    experts = Path(experts or EXPERT_DIR)
    floor = TABLES[run["table"]]["expert"]["floor"]
    bundled = []
    for env, cell in evals.items():
        if cell["success"] >= floor:
            for suffix in (".json", ".pt"):  # the .pt last: a bundled expert always has its metadata
                with atomic_file(experts / f"{env}{suffix}") as tmp:
                    shutil.copyfile(where / "composed" / f"{env}{suffix}", tmp)
            bundled.append(env)
    return bundled


def train_policy(run: dict, where: Path):
    """Train (or resume; a finished run only loads) the policy of an oIRL/AIRL or PPO ground-truth run.
    Returns ``(actor, curves, arch, discriminator)`` (``curves``: the record's learning curves, ``curve_eval_return``
    and on Ant-Maze / Ant-Push ``curve_eval_progress``, see :data:`CURVES`; ``arch``: what rebuilds the actor, for
    :func:`bundle_policy`; ``discriminator``: the learned reward, ``None`` for ground truth)."""
    episodes = TABLES[run["table"]]["eval_episodes"]
    compile = TABLES[run["table"]].get("compile", False)  # the MuJoCo tables' long runs: the faster update
    if run["method"] == "ground truth":
        actor = ground_truth_policy(run["targets"][0], total_frames=run["frames"], seed=run["seed"], run_dir=where,
                                    eval_episodes=min(episodes, 10), progress=False, compile=compile)
        return actor, {"curve_eval_return": []}, policy_arch(run["targets"][0]), None
    out = train_oirl(**oirl_settings(run), demos=run_demonstrations(run), run_dir=where)
    curves = {name: learning_curve(out["history"], key) for name, key in CURVES.items()}
    curves = {name: c for name, c in curves.items() if c or name == "curve_eval_return"}
    return out["actor"], curves, out["arch"], out["discriminator"]


CURVES = {"curve_eval_return": "eval/return_mean", "curve_eval_progress": "eval/progress"}
"""A record's learning curves and the trainer's metric each follows (``eval/progress``: Ant-Maze / Ant-Push's route
progress, :func:`~torchrl_oirl.runs.oirl.maze_eval_metrics`; a run resumed from before it existed has it from there)."""


def run_demonstrations(run: dict):
    """The demonstrations an oIRL/AIRL run of the plan learns from: 50 of its source's bundled expert, seed 0
    (cached on disk)."""
    return expert_demonstrations(run["source"], run["source"], 50, 0)[0]


def add_learner_arguments(parser: argparse.ArgumentParser, what: str) -> None:
    """``--run`` (``what``: the runs the benchmark takes) and ``--run-dir`` for a benchmark that measures one run of
    the plan, as :func:`learner_run` reads them."""
    parser.add_argument("--run", required=True, help=f"the run's key in the paper-table plan ({what})")
    parser.add_argument("--run-dir", type=Path, default=None, help=(
        "the directory of the plan's runs (<run>/checkpoints/; finished or in progress); without it the run's bundled "
        "policy and learned reward"))


def learner_run(key: str, run_dir: Path | None = None, *, mazes_only: bool = False,
                policies: Path = PAPER_POLICY_DIR) -> tuple[dict, Path]:
    """``(run, where it lies)`` for a benchmark's ``--run KEY [--run-dir DIR]``: an oIRL/AIRL run of the plan (on
    Ant-Maze / Ant-Push with ``mazes_only``) and its directory under ``run_dir`` with a checkpoint (finished or in
    progress), or without ``run_dir`` its bundled policy (a finished run of :data:`BUNDLED_TABLES`, with its learned
    reward beside it); a clear ``SystemExit`` naming the fix otherwise. :func:`load_learner` loads either."""
    def fits(r: dict) -> bool:
        return r["method"] in METHODS and "transfer" not in r and (not mazes_only or maze_task(r["source"]) is not None)

    runs = {run_key(r): r for r in plan()}
    if key not in runs or not fits(runs[key]):
        where = " on Ant-Maze / Ant-Push" if mazes_only else ""
        raise SystemExit(f"--run {key!r} is not an oIRL/AIRL run of the plan{where}; those are: "
                         + ", ".join(k for k, r in runs.items() if fits(r)))
    if run_dir is None:
        bundled = policies / runs[key]["source"] / f"{key}.pt"
        if not (bundled.is_file() and reward_path(bundled).is_file()):
            raise SystemExit(f"No bundled policy and learned reward of {key} ({bundled} and {reward_path(bundled)}; "
                             f"finished runs of the {' and '.join(BUNDLED_TABLES)} tables bundle them): pass "
                             f"--run-dir with the directory that holds the run's checkpoint.")
        return runs[key], bundled
    where = run_dir / key
    if not (where / CHECKPOINT).is_file():
        raise SystemExit(f"No checkpoint at {where / CHECKPOINT}: pass the --run-dir that holds the run's directory.")
    return runs[key], where


def load_learner(run: dict, where: Path, demos=None) -> dict:
    """What a benchmark measures of the run :func:`learner_run` found at ``where``, nothing trained: ``actor``,
    ``discriminator`` (eval mode), ``frames`` (the checkpoint's; a bundled run's budget) and ``loaded_from``
    (``"checkpoint <dir>"`` or ``"bundle <file>"``). A checkpoint rebuilds the run with its demonstrations:
    ``demos`` when the caller has them already (:func:`run_demonstrations`), else read here."""
    if where.suffix == ".pt":
        actor, disc = load_paper_reward(where)
        return {"actor": actor, "discriminator": disc, "frames": int(json.loads(where.with_suffix(".json").read_text())
                                                                     ["frames"]), "loaded_from": f"bundle {where}"}
    built = build_oirl(**oirl_settings(run), demos=run_demonstrations(run) if demos is None else demos, run_dir=where)
    built["trainer"].resume()  # the checkpoint's networks, frames and normaliser; nothing trained
    return {"actor": built["actor"], "discriminator": built["discriminator"].eval(), "frames": built["trainer"].frames,
            "loaded_from": f"checkpoint {where}"}


def oirl_settings(run: dict) -> dict:
    """:func:`~torchrl_oirl.runs.oirl.build_oirl`'s arguments for an oIRL/AIRL run of the plan, but ``demos`` and
    ``run_dir`` (what the run trains with; a benchmark that rebuilds a run from its checkpoint takes them too)."""
    k, depth = METHODS[run["method"]]
    spec = TABLES[run["table"]]
    return {"env_name": run["source"], "num_options": k, "depth": depth, "total_frames": run["frames"],
            "seed": run["seed"], "lookahead_samples": 512, "eval_every": 10,
            "eval_episodes": min(spec["eval_episodes"], 10), "progress": False, "compile": spec.get("compile", False),
            "fixed_horizon": run.get("fixed_horizon", False), "action_bound": run.get("action_bound"),
            "disc_replay": run.get("disc_replay", 0)}


def bundle_policy(run: dict, actor, arch: dict, record: dict, policies: Path, discriminator=None) -> Path | None:
    """A finished run of a table in :data:`BUNDLED_TABLES`: its final policy as
    ``policies/<source>/<run>.pt`` (+ ``.json`` with its record's evaluation), which ``recipes/oirl_ant.py``
    evaluates beside its own rows, and an oIRL/AIRL run's learned reward under ``rewards/``
    (:mod:`torchrl_oirl.runs.paper_policies`). Other tables: ``None``."""
    if run["table"] not in BUNDLED_TABLES:
        return None
    gt = run["method"] == "ground truth"
    row = GROUND_TRUTH_ROW if gt else method_name(*METHODS[run["method"]])
    if is_extension(run):  # a row of its own, without the paper's figure
        row = extension_row(run, row)
    trained_on = run["targets"][0] if gt else run["source"]
    paper = {} if is_extension(run) else TABLES[run["table"]]["paper"]  # the paper's figure of this row, beside ours
    meta = {"run": run_key(run), "table": run["table"], "source": run["source"], "trained_on": trained_on,
            "paper": {t: paper[t][ROW_NAMES.index(run["method"])] for t in run["targets"] if t in paper},
            **{k: record[k] for k in ("evals", "curve_eval_return", "seconds", "compile", "commit", "command")}}
    return save_paper_policy(policies / run["source"] / f"{run_key(run)}.pt", actor, env_name=trained_on, arch=arch,
                             row=row, method=run["method"], seed=run["seed"], frames=run["frames"],
                             evaluate_on=run["targets"] if gt else [run["source"], *run["targets"]], metadata=meta,
                             discriminator=discriminator)


def bundle_finished(records: Path, run_dir: Path, policies: Path) -> list[str]:
    """Bundle every finished run of :data:`BUNDLED_TABLES` that has a record and its final checkpoint under
    ``run_dir`` but no bundled policy yet, or an oIRL/AIRL one without its learned reward (runs finished before
    bundling existed): the checkpoint is loaded, not retrained. Returns the keys bundled."""
    done = []
    for run in plan():
        key = run_key(run)
        bundled = policies / run["source"] / f"{key}.pt"
        complete = bundled.is_file() and (run["method"] == "ground truth" or reward_path(bundled).is_file())
        if (run["table"] not in BUNDLED_TABLES or is_reward_transfer(run) or "body" in run
                or not (records / f"{key}.json").is_file() or complete):
            # reward-transfer policies are not bundled; the hierarchical expert and ground truth ("body": SAC skill +
            # planner) bundle their composed experts themselves (bundle_waypoint_experts)
            continue
        if not (run_dir / key / CHECKPOINT).is_file():
            print(f"cannot bundle {key}: no checkpoint under {run_dir / key} (its run directory is gone; rerun it "
                  f"after moving its record away)")
            continue
        actor, _, arch, disc = train_policy(run, run_dir / key)
        record = json.loads((records / f"{key}.json").read_text())
        bundle_policy(run, actor, arch, record, policies, disc)
        done.append(key)
        print(f"bundled {key}")
    return done


def evaluate_run(run: dict, actor, *, deterministic: bool = True) -> dict:
    """The run's policy on its source (oIRL/AIRL) and targets, ``eval_episodes`` independent episodes each."""
    envs = run["targets"] if run["method"] == "ground truth" else [run["source"], *run["targets"]]
    episodes = TABLES[run["table"]]["eval_episodes"]
    return {env: record_cell(evaluate_on(env, actor, episodes, seed=1000 + run["seed"], deterministic=deterministic))
            for env in envs}


def samples_policy(run: dict) -> bool:
    """The MiniGrid mazes are deterministic (fixed start, layout, goal): a deterministic policy runs the same
    episode every time, so the maze table also evaluates the sampled (stochastic) policy, as MiniGrid's
    reference scripts do (rl-starter-files evaluate without ``--argmax``)."""
    return run["table"] == "maze"


def reward_transfer(run: dict, where: Path, policies: Path) -> dict:
    """PPO (one option) on the run's target, rewarded by the source run's bundled learned reward (the K > 1 heads
    weighed by its option selector, :func:`~torchrl_oirl.runs.oirl.train_on_learned_reward`; resumes from
    ``where``; the training envs at a fixed horizon if ``run["fixed_horizon"]``, the reward standardised if
    ``run["standardize"]``), evaluated on the target's own reward and rule over the table's episodes. Its control
    (method ``"ground truth"``): PPO on the target's own reward, with the same horizon and budget."""
    target = run["targets"][0]
    if run["method"] == "ground truth":
        spec = TABLES[run["table"]]
        actor = ground_truth_policy(target, total_frames=run["frames"], seed=run["seed"], run_dir=where,
                                    eval_episodes=min(spec["eval_episodes"], 10), progress=False,
                                    compile=spec.get("compile", False), fixed_horizon=run["fixed_horizon"])
        res = evaluate_on(target, actor, spec["eval_episodes"], run["seed"])  # as train_on_learned_reward evaluates
    else:
        actor, disc = load_paper_reward(policies / run["source"] / f"{run_key(source_run(run))}.pt")
        res = train_on_learned_reward(target_env=target, discriminator=disc,
                                      option_selector=actor.selector if actor.num_options > 1 else None,
                                      total_frames=run["frames"], seed=run["seed"], run_dir=where,
                                      eval_episodes=TABLES[run["table"]]["eval_episodes"], progress=False,
                                      fixed_horizon=run["fixed_horizon"], standardize=run["standardize"])
    return {target: {"return_mean": res["mean"], "return_std": res["std"], "episodes": res["episodes"]}}


def train_one(run: dict, records: Path, run_dir: Path, policies: Path = PAPER_POLICY_DIR) -> dict:
    t0 = time.time()
    where = run_dir / run_key(run)
    extra, actor = {}, None
    if is_reward_transfer(run):
        evals = reward_transfer(run, where, policies)
        curves = {"curve_eval_return": []}
    elif "body" in run:  # the hierarchical table's expert and ground truth: SAC skill + planner
        evals, selection = composed_waypoint_run(run, where, TABLES[run["table"]]["eval_episodes"])
        curves = {"curve_eval_return": []}
        if selection:  # which snapshot of the skill was chosen, and every candidate's figures
            extra["skill_selection"] = selection
        if run["method"] == "expert":
            extra["bundled"] = bundle_waypoint_experts(run, where, evals)
    else:
        actor, curves, arch, disc = train_policy(run, where)
        evals = evaluate_run(run, actor)
        if samples_policy(run):
            extra["evals_sampled"] = evaluate_run(run, actor, deterministic=False)
    record = {**run, "evals": evals, **extra, **curves, "seconds": time.time() - t0,
              "compile": TABLES[run["table"]].get("compile", False),
              "commit": git_head(), "command": command_line()}
    if actor is not None:  # before the record: a record means "finished", so its bundle must exist by then
        bundle_policy(run, actor, arch, record, policies, disc)
    write_json_atomic(records / f"{run_key(run)}.json", record)
    # results/MANIFEST for the default records directory
    append_manifest(records.parent.parent / "MANIFEST", {"benchmark": "paper_tables", "run": run_key(run), "seed": run["seed"],
                               "command": record["command"], "commit": record["commit"],
                               "wall_s": round(record["seconds"], 1), "status": "done"})
    return record


def _mean_std(values: list[float]) -> str:
    if not values:
        return "–"
    return f"{statistics.fmean(values):.2f} ± {statistics.pstdev(values):.2f}" if len(values) > 1 else f"{values[0]:.2f}"


def _metric_key(spec: dict) -> str:
    """The entry of an evaluation cell that a table reports."""
    return "success" if spec["metric"] == "success" else "return_mean"


def _ground_truth_means(rows: list[dict], targets: list[str], evals: str, key: str) -> dict[str, float]:
    """Mean over seeds of the ground-truth rows' ``rows[i][evals][target][key]``, per target that has one."""
    return {t: statistics.fmean(v) for t in targets if (v := [
        r[evals][t][key] for r in rows if r["method"] == "ground truth" and t in r[evals]])}


def _table_lines(rows: list[dict], spec: dict, targets: list[str], evals: str, per_seed: list, what: str) -> list[str]:
    """One table in the paper's layout (rows: methods, columns: targets) from ``rows[i][evals]``; appends the
    per-seed values to ``per_seed``."""
    key = _metric_key(spec)
    lines = ["| method | " + " | ".join(targets) + " |", "|---|" + "---|" * len(targets)]
    gt_means = _ground_truth_means(rows, targets, evals, key)
    for i, row in enumerate(ROW_NAMES):
        cells = []
        for target in targets:
            hits = [r for r in rows if r["method"] == row and target in r[evals]]
            vals = [r[evals][target][key] for r in hits]
            per_seed += [[r["table"], row, target, r["seed"], what, r[evals][target][key]] for r in hits]
            frac = f", {statistics.fmean(vals) / gt_means[target]:.2f} of GT" if vals and gt_means.get(target) else ""
            cells.append(f"{_mean_std(vals)} (n={len(vals)}) [{spec['paper'][target][i]}]{frac}")
        lines.append(f"| {row} | " + " | ".join(cells) + " |")
    return lines + [""]


def _reward_transfer_lines(rt_rows: list[dict], rows: list[dict], spec: dict, targets: list[str],
                           per_seed: list) -> list[str]:
    """Beyond the paper: the reward-transfer table (PPO on each target with a source run's learned reward),
    mean ± std over seeds beside the fraction of the ground truth (``rows``: the table's direct-transfer records)."""
    rt = spec["reward_transfer"]
    horizon = (", at a fixed horizon (its training episodes run to the time limit when the body falls)"
               if rt.get("fixed_horizon") else "")
    if rt.get("standardize"):
        horizon += " and standardised (mean 0, std 1 over random-action steps on the target)"
    lines = [f"Beyond the paper, reward transfer: PPO ({rt['frames']} steps, seeds {', '.join(map(str, rt['seeds']))}) "
             f"on each target trained on a source run's learned reward{horizon}; return on the target's own reward "
             f"({spec['eval_episodes']} episodes):", "", "| method | " + " | ".join(targets) + " |",
             "|---|" + "---|" * len(targets)]
    gt_means = _ground_truth_means(rows, targets, "evals", "return_mean")

    def cells(method: str, what: str) -> str:  # one row's cells; appends its per-seed values
        out = []
        for target in targets:
            hits = [r for r in rt_rows if r["method"] == method and target in r["evals"]]
            vals = [r["evals"][target]["return_mean"] for r in hits]
            per_seed.extend([r["table"], method, target, r["seed"], what, v] for r, v in zip(hits, vals))
            frac = f", {statistics.fmean(vals) / gt_means[target]:.2f} of GT" if vals and gt_means.get(target) else ""
            out.append(f"{_mean_std(vals)} (n={len(vals)}){frac}")
        return " | ".join(out)

    lines += [f"| {method} | {cells(method, 'reward transfer')} |" for method in METHODS]
    if rt.get("ground_truth_seeds"):  # the control: how much of a row's figure the horizon alone gives
        lines.append(f"| PPO on the target's own reward, same horizon and budget (seeds "
                     f"{', '.join(map(str, rt['ground_truth_seeds']))}) | "
                     f"{cells('ground truth', 'reward transfer control')} |")
    return lines + [""]


def _extension_lines(ext_rows: list[dict], rows: list[dict], spec: dict, per_seed: list) -> list[str]:
    """Beyond the paper: each planned extension (a row of its own) on its source and targets, success and route
    progress (deterministic policy), beside the paper's row it changes over the same seeds (``rows``: the table's
    paper rows)."""
    key = _metric_key(spec)
    lines = ["Beyond the paper (rows of their own, not the paper's method): the discriminator also trained against a "
             "replay of the last batches' transitions (AIRL's code: `fusion`; `DiscriminatorHook(replay_batches=n)`), "
             f"{spec['metric']} / route progress, deterministic policy, beside the paper's row on the same seeds:", ""]
    for ext in spec["extensions"]:
        envs = [ext["source"], *spec["tasks"][ext["source"]]]
        lines += ["| row (seeds) | " + " | ".join(envs) + " |", "|---|" + "---|" * len(envs)]
        name = extension_row(ext)
        mine = [r for r in ext_rows if extension_row(r) == name and r["source"] == ext["source"]]
        seeds = sorted(r["seed"] for r in mine) or list(ext["seeds"])
        base = [r for r in rows if r["method"] == ext["method"] and r["source"] == ext["source"] and r["seed"] in seeds]
        for label, hits, what in ((name, mine, "extension"), (ext["method"], base, "deterministic policy")):
            cells = []
            for env in envs:
                vals = [(r["evals"][env][key], r["evals"][env].get("progress")) for r in hits if env in r["evals"]]
                if what == "extension":
                    per_seed += [[r["table"], name, env, r["seed"], what, r["evals"][env][key]]
                                 for r in hits if env in r["evals"]]
                progress = [p for _, p in vals if p is not None]
                cells.append(f"{_mean_std([v for v, _ in vals])} / {_mean_std(progress)} (n={len(vals)})")
            lines.append(f"| {label} (seeds {', '.join(str(r['seed']) for r in hits) or '–'}) | "
                         + " | ".join(cells) + " |")
        lines.append("")
    return lines


def _finished_checkpoint(key: str, run_dirs: list[Path]) -> Path | None:
    """The first of ``run_dirs`` that holds run ``key``'s checkpoint: that run's directory (``None``, with a message,
    when none does) — what the backfills load a finished run from."""
    where = next((d / key for d in run_dirs if (d / key / CHECKPOINT).is_file()), None)
    if where is None:
        print(f"{key}: no checkpoint under {', '.join(map(str, run_dirs))}; left as it is")
    return where


def backfill_sampled(records: Path, run_dirs: list[Path]) -> None:
    """Add the sampled-policy evaluation to finished records that lack it (written before it existed),
    from the run's finished checkpoint in one of ``run_dirs`` (the policy is loaded, not retrained)."""
    for path in sorted(records.glob("*.json")):
        record = json.loads(path.read_text())
        if "evals_sampled" in record or not samples_policy(record) or "body" in record:
            continue
        if (where := _finished_checkpoint(path.stem, run_dirs)) is None:
            continue
        run = {k: record[k] for k in ("table", "method", "source", "targets", "seed", "frames")}
        actor = train_policy(run, where)[0]
        record["evals_sampled"] = evaluate_run(run, actor, deterministic=False)
        record["evals_sampled_commit"] = git_head()
        record["evals_sampled_command"] = command_line()
        write_json_atomic(path, record)
        print(f"{path.stem}: sampled " + ", ".join(f"{env} {e.get('success', e['return_mean']):.2f}"
                                                 for env, e in record["evals_sampled"].items()))


def backfill_progress(records: Path, run_dirs: list[Path]) -> None:
    """Add the route progress (:func:`~torchrl_oirl.runs.oirl.evaluate_on`'s ``progress`` and ``progress_episodes``,
    as :func:`record_cell` keeps them) to the finished Ant-Maze / Ant-Push learner records that lack it (written before it
    existed), from the run's finished checkpoint in one of ``run_dirs`` (loaded, not retrained). The evaluation is
    the record's own (same episodes and seeds), so its success and return must come out as recorded; a record whose
    do not is left as it is, with a message."""
    runs = {run_key(r): r for r in plan()}
    for path in sorted(records.glob("*.json")):
        record = json.loads(path.read_text())
        run = runs.get(path.stem)
        if (run is None or "body" in run or run["method"] == "ground truth" or maze_task(run["source"]) is None
                or all("progress_episodes" in cell for cell in record["evals"].values())):
            continue
        if (where := _finished_checkpoint(path.stem, run_dirs)) is None:
            continue
        evals = evaluate_run(run, train_policy(run, where)[0])
        changed = [env for env, cell in evals.items() if (cell.get("success"), cell["return_mean"]) !=
                   (record["evals"][env].get("success"), record["evals"][env]["return_mean"])]
        if changed:
            print(f"{path.stem}: the re-evaluation differs from the record on {', '.join(changed)}; left as it is")
            continue
        for env, cell in evals.items():
            record["evals"][env].update(progress=cell["progress"], progress_episodes=cell["progress_episodes"])
        record["progress_commit"], record["progress_command"] = git_head(), command_line()
        write_json_atomic(path, record)
        print(f"{path.stem}: progress " + ", ".join(f"{env} {c['progress']:.3f}" for env, c in evals.items()))


def _progress_lines(rows: list[dict], envs: list[str]) -> list[str]:
    """Ant-Maze / Ant-Push: how far along the expert's route the episodes end (0: the start, 1: the goal), mean ±
    std over seeds — what a success rate of 0 leaves unsaid."""
    if not any("progress" in cell for r in rows for cell in r["evals"].values()):
        return []
    lines = ["Route progress (deterministic policy): the share of the expert's route covered at the episodes' end "
             "(0 at the start, 1 at the goal's centre; a successful episode ends on entering the goal, at ≈ 0.9; "
             "`WaypointPlanner.progress`), mean over episodes, then mean ± std over seeds:", "", "| method | " + " | ".join(envs) + " |", "|---|" + "---|" * len(envs)]
    for row in ROW_NAMES:  # the ground truth's on its targets
        cells = []
        for env in envs:
            vals = [r["evals"][env]["progress"] for r in rows if r["method"] == row and "progress" in r["evals"].get(env, {})]
            cells.append(f"{_mean_std(vals)} (n={len(vals)})")
        lines.append(f"| {row} | " + " | ".join(cells) + " |")
    lines += ["", "Where the episodes end along the route (per run: median, quartiles):", ""]
    for r in rows:
        ends = [f"{env} {statistics.median(v):.2f} ({q[0]:.2f}–{q[2]:.2f})" for env in envs
                if len(v := r["evals"].get(env, {}).get("progress_episodes", [])) > 1
                for q in [statistics.quantiles(v, n=4)]]
        if ends:
            lines.append(f"- {r['method']} seed {r['seed']}: " + ", ".join(ends))
    return lines + [""]


def _link(png: Path, args) -> str:
    """``png`` as RESULTS.md links it: relative to the report's folder where it lies under it."""
    return (png.relative_to(args.out.parent) if png.is_relative_to(args.out.parent) else png).as_posix()


def _mean_curves(rows: list[dict], curve: str = "curve_eval_return") -> dict[str, dict]:
    """Per method, mean ± std over seeds of the rows' evaluation curves on their source (``rows[i][curve]``)."""
    return {m: mean_curve([[{"frames": f, "r": v} for f, v in r.get(curve, ())]
                           for r in rows if r["method"] == m], "r") for m in METHODS}


def _expert_level(env: str) -> float | None:
    """The bundled expert's own final evaluation (its .json), not a rollout: the report runs no policy."""
    try:
        return json.loads(expert_path(env).with_suffix(".json").read_text())["final_return_mean"]
    except FileNotFoundError:
        return None


def _source_curves_lines(table: str, spec: dict, rows: list[dict], args) -> list[str]:
    """The oIRL/AIRL runs' learning curves on each source env (where a table's budget and plateau are read),
    drawn to ``<records>/../<table>_curves.png``; no lines when no run has a curve yet."""
    panels = {src: _mean_curves([r for r in rows if r["source"] == src and r["method"] in METHODS])
              for src in spec["tasks"]}
    if not any(c["frames"] for methods in panels.values() for c in methods.values()):
        return []
    refs = {src: {"expert": level} for src in panels if (level := _expert_level(src)) is not None}
    png = args.records.parent / f"{table}_curves.png"
    plot_curve_panels(png, panels, "return (deterministic evaluation)",
                      f"{table} table, on the source env", refs)
    lines = [f"Learning curves on the source (deterministic evaluation every 10 iterations, 10 episodes; mean ± std "
             f"over the finished seeds, the bundled expert's return dashed): ![{table} curves]({_link(png, args)})", ""]
    progress = {src: _mean_curves([r for r in rows if r["source"] == src and r["method"] in METHODS],
                                  "curve_eval_progress") for src in spec["tasks"]}
    if any(c["frames"] for methods in progress.values() for c in methods.values()):
        png = args.records.parent / f"{table}_progress_curves.png"
        plot_curve_panels(png, progress, "route progress at the episodes' end", f"{table} table, on the source env", {})
        lines += [f"Route progress on the source during training (the same evaluations; runs resumed from before it "
                  f"was logged have it from there): ![{table} progress curves]({_link(png, args)})", ""]
    return lines


def _subgoal_note(cell: dict) -> str:
    """Ant-Maze / Ant-Push: the share of the switches within half a cell of the planner's sub-goals, and of all
    steps (what switching at random steps would give); "" elsewhere or without switches."""
    prox = cell.get("switch_proximity")
    if not prox or not prox["switches"]:
        return ""
    return (f", {100 * prox['near_fraction']:.0f} % of them at the sub-goals ({100 * prox['uniform_fraction']:.0f} % "
            f"of the steps are)")


def _usage_lines(rows: list[dict]) -> list[str]:
    """Each oIRL run's option usage on every env it was evaluated on (issue 14.5), as a list; none: no lines."""
    usage = [f"- {r['method']} seed {r['seed']} on {env}: shares "
             f"{'/'.join(f'{100 * x:.0f}' for x in e['options']['option_share'])} %, "
             f"{e['options']['switches_per_episode']:.1f} switches per episode" + _subgoal_note(e)
             for r in rows for env, e in r["evals"].items() if e.get("options")]
    return ["Option usage (deterministic evaluation episodes):", "", *usage, ""] if usage else []


def _option_paths_lines(table: str, rows: list[dict], args) -> list[str]:
    """The option along the torso's path (Ant-Maze / Ant-Push), the lowest seed of each K > 1 method on each env,
    drawn to ``<records>/../<table>_option_paths.png`` with the sub-goals; no lines when no record has paths."""
    paths, proximity, walls, drawn = {}, {}, {}, set()
    for r in sorted(rows, key=lambda r: r["seed"]):
        for env, e in r["evals"].items():
            if e.get("option_paths") and (r["method"], env) not in drawn:
                drawn.add((r["method"], env))
                name = f"{r['method']} s{r['seed']}, {env}"
                paths[name], proximity[name] = e["option_paths"], e.get("switch_proximity")
                walls[name] = WaypointPlanner(env).walls().tolist()
    if not paths:
        return []
    png = args.records.parent / f"{table}_option_paths.png"
    plot_option_paths(png, paths, "option along the torso's path (deterministic evaluation)",
                      {k: v for k, v in proximity.items() if v}, walls)
    return [f"The option along the torso's path, the sub-goals circled (half a cell): ![{table} option paths]"
            f"({_link(png, args)})", ""]


def _figure_section(table: str, spec: dict, records: list[dict], args, finished: int, planned: int) -> list[str]:
    """The locomotion figure: per env, each method's evaluation return against steps (mean ± std over seeds)
    with the expert's level, drawn to ``<records>/../<table>.png``; and the final returns as a table."""
    state = "complete" if finished == planned else f"PARTIAL: {finished} of {planned} runs"
    panels, refs, finals, per_seed, own = {}, {}, [], [], []
    for env, source_table in spec["figure"].items():
        rows = [r for r in records if r["table"] == source_table and r["source"] == env and r["method"] in METHODS
                and not is_reward_transfer(r)]
        panels[env] = _mean_curves(rows)
        level = _expert_level(env)
        refs[env] = {"expert": level} if level is not None else {}
        finals.append(f"| {env} | " + " | ".join(
            _mean_std([r["evals"][env]["return_mean"] for r in rows if r["method"] == m]) + f" (n={sum(r['method'] == m for r in rows)})"
            for m in METHODS) + (f" | {level:.1f} |" if level is not None else " | – |"))
        per_seed += [[table, r["method"], env, r["seed"], "deterministic policy", r["evals"][env]["return_mean"]]
                     for r in rows]
        own += [r for r in rows if source_table == table]  # Ant's usage is in its own table's section
    png = args.records.parent / f"{table}.png"
    plot_curve_panels(png, panels, "return (deterministic evaluation)",
                      f"Imitation return per iteration, mean ± std over seeds — {state}", refs)
    with open(args.records.parent / f"{table}_per_seed.csv", "w", newline="") as f:
        csv.writer(f).writerows([["table", "method", "env", "seed", "policy", "return"], *per_seed])
    return [f"## {table} figure (imitation return per iteration) — {state}", "",
            f"Budget: {spec['frames']} steps per run, evaluated every 10 iterations ({spec['eval_episodes']} "
            f"deterministic episodes); Ant: the gait table's source runs. ![{table}]({_link(png, args)})", "",
            "Final return on the training env (deterministic policy; the bundled expert's final evaluation "
            "beside it):", "",
            "| env | " + " | ".join(METHODS) + " | expert |", "|---|" + "---|" * (len(METHODS) + 1), *finals, "",
            *_usage_lines(own)]


def _expert_line(table: str, spec: dict, records: list[dict]) -> str:
    """What the table's demonstrators (its expert run, among ``records``) reached, and whether they are bundled."""
    key, floor = run_key(expert_run(table)), spec["expert"]["floor"]
    found = [r for r in records if run_key(r) == key]
    if not found:
        return (f"Demonstrators: the composed waypoint experts of run `{key}` (SAC skill + planner on the "
                f"{spec['expert']['body']}); not finished yet — the oIRL/AIRL runs wait for them.")
    rec = found[0]
    cells = ", ".join(f"{env} {e['success']:.2f}" for env, e in rec["evals"].items())
    episodes = "/".join(sorted({str(e["episodes"]) for e in rec["evals"].values()}))
    chosen = ""
    if rec.get("skill_selection"):  # which of the skill's snapshots, chosen on other start states
        sel = rec["skill_selection"]
        frames = next(c["frames"] for c in sel["candidates"] if c["goal_policy"] == sel["chosen"])
        at = f"{frames:,} steps" if isinstance(frames, int) else "its final steps"
        policies = len({c["goal_policy"] for c in sel["candidates"]})
        gains = sorted({c.get("action_scale", 1.0) for c in sel["candidates"]}, reverse=True)
        gain = (f", its actions scaled by {sel.get('action_scale', 1.0):g} (the best of the gains "
                f"{' / '.join(f'{g:g}' for g in gains)})" if len(gains) > 1 else "")
        chosen = (f" (the skill at {at}, the best of {policies} candidates — late "
                  f"snapshots and the final policy — by its lowest task success over {sel['episodes']} episodes at "
                  f"other start states{gain})")
    target = spec["expert"].get("target")
    missed = [env for env, e in rec["evals"].items() if target is not None and e["success"] < target]
    aim = (f" (the target is {target:g}{': not reached on ' + ', '.join(missed) if missed else ', reached'}; the "
           f"demonstrations are their successful episodes)" if target is not None and target != floor else "")
    return (f"Demonstrators: the composed waypoint experts of run `{key}` (SAC skill + planner on the "
            f"{spec['expert']['body']}){chosen}: success {cells} over {episodes} episodes; bundled where ≥ "
            f"{floor:g}{aim}: {', '.join(rec.get('bundled', [])) or 'none'}.")


def report(args) -> None:
    """RESULTS.md: each table in the paper's layout (rows: methods, columns: targets), partial until complete."""
    planned = {run_key(r) for r in plan()}
    everything = load_records(args.records)
    records = [r for r in everything if run_key(r) in planned]
    superseded = [r for r in everything if run_key(r) not in planned]  # a budget since raised: kept, not tabled
    done = {run_key(r) for r in records}
    lines = ["# Results: the paper's tables, re-run", "",
             "Produced by `benchmarks/paper_tables.py --report` from the run records in `results/paper_tables/records/` "
             "(every run's command, commit, seed and wall time: `results/MANIFEST`). Cells: mean ± std over seeds "
             "(n = seeds finished), the paper's figure in brackets, then the fraction of our ground truth.", ""]
    for table, spec in TABLES.items():
        runs = [r for r in plan() if r["table"] == table and not is_extension(r)]  # the paper's (extensions: own rows)
        finished = [r for r in runs if run_key(r) in done]
        if "figure" in spec:
            lines += _figure_section(table, spec, records, args, len(finished), len(runs))
            continue
        metric = spec["metric"]
        key = _metric_key(spec)
        targets = [t for ts in spec["tasks"].values() for t in ts]
        state = "complete" if len(finished) == len(runs) else f"PARTIAL: {len(finished)} of {len(runs)} runs"
        horizon = (" (trained at a fixed horizon: in the learners' own envs neither a fall nor the goal ends an "
                   "episode; evaluated under the tasks' rules)" if spec.get("learner_fixed_horizon") else "")
        if spec.get("learner_action_bound"):
            horizon += f", the learners acting within ±{spec['learner_action_bound']:g} (their demonstrations' range)"
        lines += [f"## {table} table ({metric} on the target, direct policy transfer) — {state}", "",
                  f"Budget: {spec['frames']} steps per oIRL/AIRL run{horizon}, {spec['gt_frames']} for ground truth"
                  + "".join(f" ({body}: {frames})" for body, frames in spec.get("gt_frames_by_body", {}).items())
                  + f"; {spec['eval_episodes']} evaluation episodes per seed.", ""]
        old = [r for r in superseded if r["table"] == table]
        if old:
            lines += ["Records of runs whose budget the plan has since raised (kept as measured, not in the table): "
                      + "; ".join(f"`{run_key(r)}`" + "".join(f", {env} {c[key]:.2f}" for env, c in r["evals"].items()
                                                               if key in c) for r in old), ""]
        if "expert" in spec:
            lines += [_expert_line(table, spec, records), ""]
        rows = [r for r in records if r["table"] == table and not is_reward_transfer(r) and not is_extension(r)]
        per_seed = []
        for evals, what in (("evals", "deterministic policy"), ("evals_sampled", "sampled (stochastic) policy")):
            if not any(evals in r for r in rows):
                continue
            lines += [f"{what.capitalize()}, on the targets:", ""]
            lines += _table_lines([r for r in rows if evals in r], spec, targets, evals, per_seed, what)
            sources = list(spec["tasks"])
            lines += [f"The same policies on the source env ({what}, {metric}):", "",
                      "| method | " + " | ".join(sources) + " |", "|---|" + "---|" * len(sources)]
            for row in ROW_NAMES[:-1]:
                cells = [_mean_std([r[evals][src][key] for r in rows if r["method"] == row and src in r.get(evals, {})])
                         for src in sources]
                lines.append(f"| {row} | " + " | ".join(cells) + " |")
            lines.append("")
        lines += _progress_lines(rows, [env for src, ts in spec["tasks"].items() for env in (src, *ts)])
        if spec.get("extensions"):
            lines += _extension_lines([r for r in records if r["table"] == table and is_extension(r)], rows, spec,
                                      per_seed)
        if spec.get("reward_transfer"):
            lines += _reward_transfer_lines([r for r in records if r["table"] == table and is_reward_transfer(r)],
                                            rows, spec, targets, per_seed)
        lines += _usage_lines(rows)
        lines += _option_paths_lines(table, rows, args)
        lines += _source_curves_lines(table, spec, rows, args)
        csv_path = args.records.parent / f"{table}_per_seed.csv"
        with open(csv_path, "w", newline="") as f:
            csv.writer(f).writerows([["table", "method", "target", "seed", "policy", metric], *per_seed])
    discussion = args.records.parent / "discussion.md"  # hand-written: where we match or miss the paper, and why
    if discussion.is_file():
        lines += ["## Discussion", "", discussion.read_text().strip()]
    text = "\n".join(lines) + "\n"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


def prepare_pending(args, started: set[str] = frozenset(), *, quiet: bool = False) -> list[dict]:
    """The plan's runs to start now (pending, of ``args.tables``, not held back, not in ``started``; the gating
    expert run first), with what they need in place: the demonstrations of their sources cached and their
    checkpoints restored from the run cache (or an earlier budget's). The driver calls it when it starts and again
    whenever a run finishes, so runs that waited for it (the learners of a table whose expert was just bundled,
    reward transfer from a source run just finished) start in the same invocation. ``quiet`` (the re-plans while
    others run): no reasons for the runs still waiting, and the count only when there are runs to add."""
    pending = [r for r in pending_runs(plan(), args.records, run_key)
               if r["table"] in args.tables and run_key(r) not in started]
    pending, waiting = held_back(pending, args.expert_floor, args.policies)
    for reason in () if quiet else waiting:
        print(reason, flush=True)
    pending = gating_first(pending)
    pending = pending[: args.max_runs] if args.max_runs else pending
    if not quiet or pending:
        print(f"{len(pending)} pending run(s) to do now; {args.workers} at a time", flush=True)
    def learns_from_demos(r: dict) -> bool:  # an oIRL/AIRL run on its source's demonstrations
        return r["method"] in METHODS and not is_reward_transfer(r)

    sources = sorted({r["source"] for r in pending if learns_from_demos(r)})
    for source in list(sources):  # each needs its bundled expert (Ant-Maze / Ant-Push: a waypoint expert)
        try:
            resolve_experts([source], ())
        except MissingExpertError as err:
            if not quiet:
                raise SystemExit(f"{err}\nOr leave that table out (--tables).") from None
            print(f"{err}\nThe runs on {source} wait for it.", flush=True)  # runs are under way: go on with the others
            pending = [r for r in pending if r["source"] != source or not learns_from_demos(r)]
            sources.remove(source)
    for source in sources:
        expert_demonstrations(source, source, 50, 0)  # fill the demo cache before the workers share it
    for line in continue_skill_runs(pending, args.run_dir, args.run_cache):
        print(f"continuing {line}", flush=True)
    # the skills the ground-truth runs fine-tune: their expert run's final checkpoint, from the run cache
    restore_checkpoints([r for r in pending if r.get("init_from")], lambda r: r["init_from"], args.run_dir,
                        args.run_cache)
    carry_skill_snapshots(pending, args.run_cache, args.run_dir)
    restored = restore_checkpoints(pending, run_key, args.run_dir, args.run_cache)
    if restored:
        print(f"resuming {len(restored)} run(s) from {args.run_cache}: {', '.join(restored)}", flush=True)
    return pending


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--records", type=Path, default=ROOT / "results" / "paper_tables" / "records")
    p.add_argument("--run-dir", type=Path, default=ROOT / "runs" / "paper_tables")
    p.add_argument("--run-cache", type=Path, default=ROOT / "results" / "run_cache" / "paper_tables",
                   help="committed checkpoints of unfinished runs: restored into --run-dir before runs start")
    p.add_argument("--stash", action="store_true", help=(
        "only copy the checkpoint of every unfinished run under --run-dir into --run-cache (and drop those of "
        "finished runs), to commit at the end of a working stint"))
    p.add_argument("--out", type=Path, default=ROOT / "results" / "RESULTS.md")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--max-runs", type=int, default=0, help="at most this many pending runs now (0: all)")
    p.add_argument("--tables", nargs="*", default=list(TABLES), choices=list(TABLES))
    p.add_argument("--expert-floor", type=float, default=None, help=(
        "run a table's oIRL/AIRL runs once their source's bundled expert returns at least this "
        "(default: each table's own floor, the gait table's Ant 1000 — issue 14.1's target)"))
    p.add_argument("--report", action="store_true", help="only write RESULTS.md from the finished runs")
    p.add_argument("--backfill-sampled", nargs="+", type=Path, default=None, metavar="RUN_DIR", help=(
        "only add the sampled-policy evaluation to the maze records that lack it, from the finished "
        "checkpoints under these run directories (the default --run-dir is not searched unless given)"))
    p.add_argument("--backfill-progress", nargs="+", type=Path, default=None, metavar="RUN_DIR", help=(
        "only add the route progress to the Ant-Maze / Ant-Push learner records that lack it, from the finished "
        "checkpoints under these run directories (the default --run-dir is not searched unless given)"))
    p.add_argument("--policies", type=Path, default=PAPER_POLICY_DIR, help=(
        "where the finished gait and hierarchical runs' policies are bundled (<source>/<run>.pt + .json; default: the "
        "package's torchrl_oirl/paper_policies, which recipes/oirl_ant.py and oirl_ant_hierarchical.py evaluate)"))
    p.add_argument("--bundle", action="store_true", help=(
        "only bundle the finished runs of the gait and hierarchical tables that have no bundled policy yet, from their "
        "checkpoints under --run-dir"))
    p.add_argument("--one", default="", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.backfill_sampled:
        set_threads(1)
        backfill_sampled(args.records, args.backfill_sampled)
        report(args)
        return
    if args.backfill_progress:
        set_threads(1)
        backfill_progress(args.records, args.backfill_progress)
        report(args)
        return
    if args.one:
        set_threads(1)
        train_one(json.loads(args.one), args.records, args.run_dir, args.policies)
        return
    if args.bundle:
        set_threads(1)
        print(f"bundled {len(bundle_finished(args.records, args.run_dir, args.policies))} run(s) into {args.policies}")
        return
    if args.stash:
        keep = (unbundled_experts(args.records) | skills_to_fine_tune(args.records)
                | skills_to_continue(args.records, args.run_dir))
        # the plan's runs, and the finished runs of budgets since raised (no longer in the plan): stashed while a
        # longer run continues from them (keep), else their cached checkpoints dropped like any finished run's
        runs = plan()
        planned = {run_key(r) for r in runs}
        earlier = [json.loads(p.read_text()) for p in sorted(args.records.glob("*.json")) if p.stem not in planned]
        stashed = stash_checkpoints(runs + earlier, args.records, run_key, args.run_dir, args.run_cache,
                                    keep=keep.__contains__)
        pending = pending_runs(runs, args.records, run_key)
        carry_skill_snapshots(pending, args.run_dir, args.run_cache)
        drop_skill_snapshots([r for r in runs if r not in pending], args.run_cache)
        print(f"stashed {len(stashed)} run(s) to resume into {args.run_cache}: {', '.join(stashed) or '-'}")
        return
    if not args.report:
        pending = prepare_pending(args)
        more = None if args.max_runs else (lambda started: prepare_pending(args, started, quiet=True))
        run_workers(__file__, pending, run_key, workers=args.workers, log_dir=args.run_dir, cwd=ROOT,
                    extra_args=["--records", str(args.records), "--run-dir", str(args.run_dir),
                                "--policies", str(args.policies)], more=more)
    report(args)


if __name__ == "__main__":
    main()
