"""Where the bundled learned rewards sit: g_ω(s) per step on the states a policy visits, on every body.

AIRL recovers the state-only reward g only up to a constant. At a fixed horizon a constant changes nothing;
on a body whose episode ends when it falls, a reward below zero on every state pays the policy to fall at once
(the survival bias, ``benchmarks/survival_bias.py``). So before training PPO on a learned reward (the gait
table's reward transfer), measure its level: for each learned reward bundled under
``torchrl_oirl/paper_policies/<source>/rewards/``, the reward per step that
:func:`~torchrl_oirl.runs.oirl.learned_reward_env` gives along rollouts of uniformly random actions and of the
bundled source expert, on the source and each target body (the env's own rule; a finished episode restarts),
with the share of steps where it is positive.

    .venv/bin/python benchmarks/learned_reward_level.py --out results/survival_bias/learned_reward_level.json
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
from _common import ROOT, command_line, git_head, set_threads

from torchrl_oirl.experts import expert_path, load_expert
from torchrl_oirl.runs.oirl import learned_reward_env
from torchrl_oirl.runs.paper_policies import PAPER_POLICY_DIR, load_paper_reward, reward_path

BODIES = {"Ant": ("Ant", "BigAnt", "AmputatedAnt")}
"""Source env of the bundled rewards → the bodies each is measured on (the source first)."""


def reward_level(key: Path, bodies, *, steps: int, num_envs: int, seed: int) -> dict:
    """``{body: {policy: stats}}`` of one bundled reward: mean, std and share > 0 of g per step."""
    actor, disc = load_paper_reward(key)
    selector = actor.selector if actor.num_options > 1 else None
    out = {}
    for body in bodies:
        env = learned_reward_env(body, disc, selector, num_envs=num_envs)
        env.set_seed(seed)
        expert, _ = load_expert(expert_path(bodies[0]), env)
        out[body] = {}
        for name, policy in (("random actions", None), (f"{bodies[0]} expert", expert)):
            torch.manual_seed(seed)
            with torch.no_grad():
                g = env.rollout(steps, policy, break_when_any_done=False)["next", "reward"].flatten().double()
            out[body][name] = {"mean": float(g.mean()), "std": float(g.std()), "positive": float((g > 0).double().mean()),
                               "steps": g.numel()}
        env.close()
    return out


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--source", default="Ant", choices=list(BODIES))
    p.add_argument("--steps", type=int, default=250, help="steps per rollout (each of --num-envs envs)")
    p.add_argument("--num-envs", type=int, default=4)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--policies", type=Path, default=PAPER_POLICY_DIR)
    p.add_argument("--out", type=Path, default=ROOT / "results" / "survival_bias" / "learned_reward_level.json")
    args = p.parse_args(argv)
    set_threads(1)
    keys = [path for path in sorted((args.policies / args.source).glob("*.pt")) if reward_path(path).is_file()]
    if not keys:
        raise SystemExit(f"no learned reward bundled under {args.policies / args.source / 'rewards'}: the gait table's "
                         f"oIRL/AIRL runs bundle theirs when they finish (benchmarks/paper_tables.py).")
    result = {"command": command_line(), "commit": git_head(), "seed": args.seed, "steps": args.steps,
              "num_envs": args.num_envs, "rewards": {}}
    for key in keys:
        result["rewards"][key.stem] = level = reward_level(key, BODIES[args.source], steps=args.steps,
                                                           num_envs=args.num_envs, seed=args.seed)
        print(f"{key.stem}: " + "; ".join(f"{body} " + ", ".join(f"{pol} {s['mean']:.2f} ± {s['std']:.2f} "
                                                                 f"({100 * s['positive']:.0f} % > 0)"
                                                                 for pol, s in per.items())
                                          for body, per in level.items()), flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    return result


if __name__ == "__main__":
    main()
