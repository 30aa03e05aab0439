"""Why the gait table's learners fall: the survival bias of a signed adversarial reward under early termination.

AIRL's reward ``f − log π = log D − log(1 − D)`` is negative wherever the discriminator calls a state
"generated". On an env that ends the episode when the body falls (our Ant, the paper's shapechanger bodies),
PPO on a mostly negative per-step reward learns that ending the episode early pays (Kostrikov et al. 2019,
"Discriminator-Actor-Critic", §4.2; imitation trains on the fixed-horizon ``seals`` envs for this reason, and
AIRL's own Ant env never terminates). This benchmark trains the same run twice — the gait table's setting
(Ant terminates when unhealthy) and the same with a fixed horizon in the *learner's* envs
(``terminate_when_unhealthy=False``: a fallen Ant's episode runs to the 1000-step limit) — and evaluates both on
the standard, terminating Ant and target bodies. It records per arm the periodic deterministic evaluation
(return, length), the learned reward per step and the training episode lengths.

    .venv/bin/python benchmarks/survival_bias.py --frames 409600 --out results/survival_bias/airl_s0.json
    .venv/bin/python benchmarks/survival_bias.py --env AntMaze --frames 409600 --out results/survival_bias/airl_antmaze_s0.json

``--env AntMaze`` / ``AntPush``: the same on the hierarchical table's tasks (their episodes end when the Ant falls,
or at the goal), evaluated on the task and its BigAnt / AmputatedAnt versions, where the return is the success rate
(sparse reward 1 at the goal). There the fixed-horizon arm ends neither at a fall nor at the goal
(:func:`~torchrl_oirl.runs.common.learner_env_params`).

The demonstrations are the bundled expert's 50 (cached; on the mazes its successful episodes); every other setting
is the gait table's (:func:`torchrl_oirl.runs.oirl.train_oirl` with ``fixed_horizon`` in the fixed-horizon arm, 512
lookahead samples, evaluation every 10 iterations, compiled update).
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from _common import ROOT, command_line, git_head, set_threads
from paper_tables import record_cell

from torchrl_oirl.runs.common import learner_env_params
from torchrl_oirl.runs.curves import learning_curve
from torchrl_oirl.runs.oirl import evaluate_on, expert_demonstrations, train_oirl

ARMS = ("terminating", "fixed_horizon")  # the learner's envs: the env's own rule, or no end when the body falls
CURVES = {"eval_return": "eval/return_mean", "eval_length": "eval/length_mean",
          "learned_reward_per_step": "disc/learned_reward_mean", "train_episode_length": "train/episode_length"}
ENVS = ("Ant", "AntMaze", "AntPush")


def bodies(env: str) -> tuple[str, ...]:
    """``env`` and its BigAnt / AmputatedAnt versions (``"AntMaze"`` → ``("AntMaze", "BigAntMaze", ...)``)."""
    return (env, *(f"{prefix}{env}" for prefix in ("Big", "Amputated")))


def run_arm(arm: str, *, env: str, k: int, depth: int, frames: int, seed: int, run_dir: Path, episodes: int,
            action_bound: float | None = None, loc_bound: float | None = None) -> dict:
    demos, *_ = expert_demonstrations(env, env, 50, 0)
    t0 = time.time()
    out = train_oirl(env_name=env, demos=demos, num_options=k, depth=depth, total_frames=frames, seed=seed,
                     run_dir=run_dir / arm, lookahead_samples=512, eval_every=10, eval_episodes=10, progress=False,
                     compile=True, fixed_horizon=arm == "fixed_horizon", action_bound=action_bound,
                     loc_bound=loc_bound)
    final = {body: evaluate_on(body, out["actor"], episodes, seed=1000 + seed) for body in bodies(env)}
    return {"learner_env": learner_env_params(env, arm == "fixed_horizon"), "seconds": time.time() - t0,
            "curves": {name: learning_curve(out["history"], key) for name, key in CURVES.items()},
            "final": {body: record_cell(r) for body, r in final.items()}}  # the paper tables' cells


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="Ant", choices=list(ENVS), help="the source task (Ant: the gait table's)")
    p.add_argument("--arms", nargs="+", default=list(ARMS), choices=list(ARMS))
    p.add_argument("--action-bound", type=float, default=None, help=(
        "the learner's policies act within [-b, b] (default: the env's box); e.g. the demonstrations' range"))
    p.add_argument("--loc-bound", type=float, default=None, help=(
        "the learner's Gaussian mean stays inside (-b, b) (before the tanh; default: unbounded)"))
    p.add_argument("--options", type=int, default=1, help="K (1: AIRL)")
    p.add_argument("--depth", type=int, default=0)
    p.add_argument("--frames", type=int, default=409_600)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--episodes", type=int, default=20, help="final evaluation episodes per body")
    p.add_argument("--run-dir", type=Path, default=ROOT / "runs" / "survival_bias")
    p.add_argument("--out", type=Path, default=ROOT / "results" / "survival_bias" / "airl_s0.json")
    args = p.parse_args(argv)
    set_threads(1)
    result = {"command": command_line(), "commit": git_head(), "env": args.env, "seed": args.seed,
              "options": args.options, "depth": args.depth, "frames": args.frames, "action_bound": args.action_bound,
              "loc_bound": args.loc_bound, "arms": {}}
    name = f"K{args.options}-d{args.depth}-s{args.seed}"
    name = name if args.env == "Ant" else f"{args.env}-{name}"  # Ant: the directory the first runs used
    name += "" if args.action_bound is None else f"-bound{args.action_bound:g}"
    name += "" if args.loc_bound is None else f"-loc{args.loc_bound:g}"
    for arm in args.arms:
        result["arms"][arm] = run_arm(arm, env=args.env, k=args.options, depth=args.depth, frames=args.frames,
                                      seed=args.seed, run_dir=args.run_dir / name, episodes=args.episodes,
                                      action_bound=args.action_bound, loc_bound=args.loc_bound)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=1))  # after each arm: a stopped run keeps the first
        fin = result["arms"][arm]["final"]
        print(f"{arm}: " + ", ".join(f"{b} {v['return_mean']:.1f} ± {v['return_std']:.1f}" for b, v in fin.items()),
              flush=True)
    return result


if __name__ == "__main__":
    main()
