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

The demonstrations are the bundled Ant expert's 50 (cached); every other setting is the gait table's
(:func:`torchrl_oirl.runs.oirl.train_oirl`, 512 lookahead samples, evaluation every 10 iterations, compiled update).
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from _common import ROOT, command_line, git_head, set_threads

from torchrl_oirl.envs import make_env
from torchrl_oirl.runs.common import family_defaults, make_training_env
from torchrl_oirl.runs.curves import learning_curve
from torchrl_oirl.runs.oirl import evaluate_on, expert_demonstrations, train_oirl

ARMS = {"terminating": {}, "fixed_horizon": {"terminate_when_unhealthy": False}}  # the learner's env parameters
CURVES = {"eval_return": "eval/return_mean", "eval_length": "eval/length_mean",
          "learned_reward_per_step": "disc/learned_reward_mean", "train_episode_length": "train/episode_length"}


def run_arm(arm: str, *, k: int, depth: int, frames: int, seed: int, run_dir: Path, episodes: int) -> dict:
    params = ARMS[arm]
    n_envs = family_defaults("Ant").num_envs
    demos, *_ = expert_demonstrations("Ant", "Ant", 50, 0)
    t0 = time.time()
    out = train_oirl(env_name="Ant", demos=demos, num_options=k, depth=depth, total_frames=frames, seed=seed,
                     run_dir=run_dir / arm, lookahead_samples=512, eval_every=10, eval_episodes=10, progress=False,
                     compile=True, env_fn=lambda: make_training_env("Ant", k, num_envs=n_envs, **params),
                     lookahead_env_fn=lambda n: make_env("Ant", num_envs=n, **params))
    final = {body: evaluate_on(body, out["actor"], episodes, seed=1000 + seed) for body in ("Ant", "BigAnt", "AmputatedAnt")}
    return {"learner_env": params, "seconds": time.time() - t0,
            "curves": {name: learning_curve(out["history"], key) for name, key in CURVES.items()},
            "final": {body: {"return_mean": r["mean"], "return_std": r["std"], "episodes": episodes}
                      for body, r in final.items()}}


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--arms", nargs="+", default=list(ARMS), choices=list(ARMS))
    p.add_argument("--options", type=int, default=1, help="K (1: AIRL)")
    p.add_argument("--depth", type=int, default=0)
    p.add_argument("--frames", type=int, default=409_600)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--episodes", type=int, default=20, help="final evaluation episodes per body")
    p.add_argument("--run-dir", type=Path, default=ROOT / "runs" / "survival_bias")
    p.add_argument("--out", type=Path, default=ROOT / "results" / "survival_bias" / "airl_s0.json")
    args = p.parse_args(argv)
    set_threads(1)
    result = {"command": command_line(), "commit": git_head(), "seed": args.seed, "options": args.options,
              "depth": args.depth, "frames": args.frames, "arms": {}}
    for arm in args.arms:
        result["arms"][arm] = run_arm(arm, k=args.options, depth=args.depth, frames=args.frames, seed=args.seed,
                                      run_dir=args.run_dir / f"K{args.options}-d{args.depth}-s{args.seed}",
                                      episodes=args.episodes)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=1))  # after each arm: a stopped run keeps the first
        fin = result["arms"][arm]["final"]
        print(f"{arm}: " + ", ".join(f"{b} {v['return_mean']:.1f} ± {v['return_std']:.1f}" for b, v in fin.items()),
              flush=True)
    return result


if __name__ == "__main__":
    main()
