"""What the discriminator wins with: AIRL's logit ``f − log π`` split into its two terms, on the expert's and on the
learner's transitions, at a run's checkpoint.

AIRL's ``D = exp f / (exp f + π(a|s))`` can tell the learner's transitions from the expert's through either term: a
reward ``f`` that ranks the expert's states higher, or the learner's own density ``π(a|s)`` of what it did — which
grows as its policy narrows (its entropy falls) or its tanh-squashed actions saturate near the box's edges, where the
density of a squashed Gaussian grows without bound. Which term carries the gap says what to fix: the reward's
shape, or the policy's entropy. This rebuilds a run with :func:`~torchrl_oirl.runs.oirl.build_oirl` (the settings it
trained with: those of ``benchmarks/survival_bias.py``), loads its latest checkpoint without training, and measures
on the 50 demonstrations and on a fresh rollout of the learner in its own training envs (``--steps`` per env):

    .venv/bin/python benchmarks/discriminator_terms.py --env AntMaze --fixed-horizon \\
        --run-dir runs/survival_bias/AntMaze-K1-d0-s0/fixed_horizon \\
        --out results/survival_bias/discriminator_terms_AntMaze_fixed_horizon_410k.json

Writes per side the mean of ``f``, ``log π``, the logit and ``D``, and the share of action entries within 1 % of the
learner's box's edges (±1, or ``±--action-bound``).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import torch
from _common import command_line, emit, git_head, set_threads
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_oirl.runs.oirl import build_oirl, expert_demonstrations


def terms(loss, td, log_pi: torch.Tensor, edge: float = 1.0) -> dict[str, float]:
    """Means of f (the executed option's), log π, the logit and D over the transitions ``td``, and the share of
    action entries within 1 % of ``edge`` (the learner's action bound) in size."""
    obs, next_obs = loss.actor.observations(td), loss.actor.observations(td, next_=True)
    f = loss.discriminator.f(obs, td.get("action"), next_obs, td.get(("next", "terminated")))
    option = td.get("option", None)
    f = f[..., 0] if option is None else f.gather(-1, option.long().unsqueeze(-1)).squeeze(-1)
    logit = f - log_pi
    saturated = (td.get("action").abs() > 0.99 * edge).double().mean()
    return {"f": float(f.mean()), "log_pi": float(log_pi.mean()), "logit": float(logit.mean()),
            "D": float(torch.sigmoid(logit).mean()), "saturated_action_share": float(saturated)}


@torch.no_grad()
def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="Ant")
    p.add_argument("--run-dir", type=Path, required=True, help="the run's directory (its checkpoints/latest.pt)")
    p.add_argument("--options", type=int, default=1)
    p.add_argument("--depth", type=int, default=0)
    p.add_argument("--frames", type=int, default=409_600, help="the run's budget (what it was built with)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--fixed-horizon", action="store_true", help="the run's learner envs had a fixed horizon")
    p.add_argument("--action-bound", type=float, default=None, help="the run's learner action bound, if it had one")
    p.add_argument("--loc-bound", type=float, default=None, help="the run's learner mean bound, if it had one")
    p.add_argument("--steps", type=int, default=500, help="rollout steps per learner env")
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    set_threads(1)
    if args.options != 1:
        raise SystemExit("--options must be 1: the expert's option is not observed, so this measures AIRL runs.")
    if not (args.run_dir / "checkpoints" / "latest.pt").is_file():
        raise SystemExit(f"No checkpoint under {args.run_dir}: pass the directory of a run that has one "
                         f"(its checkpoints/latest.pt).")
    demos, *_ = expert_demonstrations(args.env, args.env, 50, 0)
    run = build_oirl(env_name=args.env, demos=demos, num_options=args.options, depth=args.depth,
                     total_frames=args.frames, seed=args.seed, run_dir=args.run_dir, lookahead_samples=512,
                     eval_every=10, eval_episodes=10, progress=False, compile=True, fixed_horizon=args.fixed_horizon,
                     action_bound=args.action_bound, loc_bound=args.loc_bound)
    trainer = run["trainer"]
    trainer.resume()
    loss = trainer.batch_hooks[0].loss  # the RecursiveDiscriminatorLoss the run trained its discriminator with
    actor = loss.actor
    expert = demos.clone()
    expert_log_pi = actor.all_options_log_prob(expert, expert.get("action"))[..., 0]
    edge = 1.0 if args.action_bound is None else min(args.action_bound, 1.0)  # the learner's box: Ant's is ±1
    env = trainer.env_fn()
    env.set_seed(args.seed + 7)
    with set_exploration_type(ExplorationType.RANDOM):
        rollout = env.rollout(args.steps, actor, break_when_any_done=False).reshape(-1)
    env.close()
    out = {"command": command_line(), "commit": git_head(), "env": args.env, "run_dir": str(args.run_dir),
           "frames_done": trainer.frames, "fixed_horizon": args.fixed_horizon, "action_bound": args.action_bound,
           "loc_bound": args.loc_bound,
           "expert": terms(loss, expert, expert_log_pi, edge),
           "learner": terms(loss, rollout, rollout.get("action_log_prob"), edge)}
    emit(out, args.out)
    return out


if __name__ == "__main__":
    main()
