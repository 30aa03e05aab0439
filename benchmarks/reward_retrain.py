"""Reward or search? A fresh PPO policy trained on a run's learned reward, on the run's own source env.

A learner that stalls short of the goal (``results/hierarchical_diagnostics/``) stalls either because its learned
reward does not lead there or because its policy, trained on a reward that kept changing under it, did not find the
way. This freezes a run's discriminator at a checkpoint (finished or in progress; the run is not trained) and trains a
new one-option PPO policy on its disentangled reward ``g`` on the run's source env — the library's reward transfer
(:func:`~torchrl_oirl.runs.oirl.train_on_learned_reward`, as the gait table's reward-transfer rows: the training
envs at a fixed horizon, the reward standardised) with the target being the source — then evaluates it on the env's
own reward and rule (success and, on Ant-Maze / Ant-Push, route progress, over ``--episodes``, seeded by ``--seed``):

    .venv/bin/python benchmarks/reward_retrain.py --run hierarchical-AIRL-AntMaze-fixed_horizon-bound0.5-s0-f1024000 \\
        --run-dir runs/paper_tables --frames 1000000 \\
        --out results/hierarchical_diagnostics/reward_retrain_AIRL_AntMaze_s0.json

Without ``--run-dir`` a finished run is loaded from its bundled policy and learned reward. Resumes from
``--work-dir`` (default ``runs/reward_retrain/<run>-f<frames>-s<seed>``). A policy that gets further than the run's
own says the reward leads on and the run's search stalled; one that stalls where it did says the reward does not lead
on from there.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

from _common import ROOT, command_line, emit, git_head, set_threads
from paper_tables import add_learner_arguments, learner_run, load_learner

from torchrl_oirl.runs.oirl import train_on_learned_reward


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_learner_arguments(p, "an oIRL/AIRL run")
    p.add_argument("--frames", type=int, default=1_000_000, help="PPO's budget")
    p.add_argument("--seed", type=int, default=0, help="PPO's seed")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--work-dir", type=Path, default=None, help="PPO's run directory (resumed from)")
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    run, where = learner_run(args.run, args.run_dir)
    if args.frames < 1 or args.episodes < 1:
        raise SystemExit("--frames and --episodes must be positive.")
    set_threads(1)
    learner = load_learner(run, where)
    actor = learner["actor"]
    work = args.work_dir or ROOT / "runs" / "reward_retrain" / f"{args.run}-f{args.frames}-s{args.seed}"
    t0 = time.time()
    res = train_on_learned_reward(target_env=run["source"], discriminator=learner["discriminator"],
                                  option_selector=actor.selector if actor.num_options > 1 else None,
                                  total_frames=args.frames, seed=args.seed, run_dir=work,
                                  eval_episodes=args.episodes, progress=False, fixed_horizon=True, standardize=True)
    out = {"command": command_line(), "commit": git_head(), "run": args.run,
           "reward_from_frames": learner["frames"], "loaded_from": learner["loaded_from"], "ppo_frames": args.frames,
           "ppo_seed": args.seed,
           "env": run["source"], "fixed_horizon": True, "standardize": True, "seconds": round(time.time() - t0, 1),
           "result": res}
    emit(out, args.out)
    return out


if __name__ == "__main__":
    main()
