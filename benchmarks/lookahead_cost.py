"""Cost of the recursive lookahead: one full oIRL iteration at depth 0 vs depth 1, side by side.

One iteration = collect ``frames_per_batch`` steps → discriminator step with
``RecursiveDiscriminatorLoss`` (full batch, lookahead through real env steps from the stored
simulator states at depth 1) → relabel with the learned reward → option-aware GAE →
PPOC epochs. Both depths are built exactly as :func:`torchrl_oirl.runs.oirl.train_oirl` builds
them (same env, policy, discriminator, hook and trainer), in the same process, with the same
seed, and their timed iterations alternate (depth 0, depth 1, depth 1, depth 0, ...) so that a
change in machine load hits both alike; the expert data is a stand-in (a rollout of the policy
itself: only its size matters for timing).

Usage::

    .venv/bin/python benchmarks/lookahead_cost.py --env Ant --iterations 3 --warmup 1

Writes ``results/lookahead_cost.json``.
"""
from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from _common import (ROOT, MACHINE_NOTE, IterationTimer, build_oirl_trainer, command_line, git_head, machine_state,
                     package_commit, peak_rss_mb, resolve_lookahead_samples, set_threads)


DETAIL_KEYS = ("phase_s_per_iter", "per_iter_s", "steps_per_s", "lookahead_env_steps_per_iter", "cpu_s_per_iter",
               "machine_state")


def build(args, depth: int, run_dir: str):
    return build_oirl_trainer(
        args.env, args.options, depth, num_envs=args.num_envs, frames_per_batch=args.frames_per_batch,
        epochs=args.epochs, minibatch_size=args.minibatch_size, seed=args.seed, run_dir=run_dir,
        lookahead_samples=resolve_lookahead_samples(args.lookahead_samples), disc_steps=args.disc_steps,
    )


def measure(args, tmp: str) -> dict[int, dict]:
    """Both depths built side by side; warm-up, then timed iterations alternating depth 0 / depth 1
    (so a change in machine load hits both alike)."""
    built = {d: build(args, d, f"{tmp}/d{d}") for d in (0, 1)}
    timers = {d: IterationTimer(built[d][0], max_iterations=args.warmup + args.iterations) for d in built}
    start = machine_state()
    try:
        for _ in range(args.warmup):
            for d in timers:
                timers[d].step(record=False)
        for i in range(args.iterations):
            for d in ((0, 1) if i % 2 == 0 else (1, 0)):
                rec = timers[d].step()
                print(f"  depth {d} iteration {i + 1}: {rec['total']:.3f} s "
                      f"(collect {rec['collect']:.3f}, discriminator+relabel {rec['hooks']:.3f}, "
                      f"update {rec['update']:.3f})", flush=True)
    finally:
        for t in timers.values():
            t.close()
    end = machine_state()
    rows = {}
    for d, (trainer, info) in built.items():
        res = timers[d].summary()
        res.update(info)
        look = trainer.batch_hooks[0].loss.lookahead
        res["lookahead_env_steps_per_iter"] = look.steps_taken / (args.warmup + args.iterations) if look else 0
        res["machine_state"] = {"start": start, "end": end}
        rows[d] = res
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="Ant")
    p.add_argument("--options", type=int, default=4)
    p.add_argument("--num-envs", type=int, default=8, help="collector envs (train_oirl's MuJoCo default: 8)")
    p.add_argument("--frames-per-batch", type=int, default=2048)
    p.add_argument("--epochs", type=int, default=10)
    p.add_argument("--minibatch-size", type=int, default=None,
                   help="default None = train_oirl's (paper table: 32 for K>1)")
    p.add_argument("--lookahead-samples", type=int, default=None, help="expanded transitions (default: the recipes' setting, 512; 0 = all)")
    p.add_argument("--disc-steps", type=int, default=1)
    p.add_argument("--iterations", type=int, default=3)
    p.add_argument("--warmup", type=int, default=1)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--before-json", default="", help="a JSON of this script from earlier code, stored as 'before'")
    p.add_argument("--out", default=str(ROOT / "results" / "lookahead_cost.json"))
    args = p.parse_args()
    set_threads(args.threads)

    with tempfile.TemporaryDirectory() as tmp:
        rows = measure(args, tmp)
    for depth, r in rows.items():
        print(f"depth {depth}: {r['s_per_iter']:.3f} s/iter ({r['steps_per_s']:.0f} steps/s), phases "
              + ", ".join(f"{k} {v:.3f}" for k, v in r["phase_s_per_iter"].items()), flush=True)
    d0, d1 = rows[0]["s_per_iter"], rows[1]["s_per_iter"]
    result = {
        "env": args.env,
        "options": args.options,
        "depth0_s_per_iter": round(d0, 4),
        "depth1_s_per_iter": round(d1, 4),
        "ratio": round(d1 / d0, 4),
        "depth0_cpu_s_per_iter": round(rows[0]["cpu_s_per_iter"], 4),
        "depth1_cpu_s_per_iter": round(rows[1]["cpu_s_per_iter"], 4),
        "ratio_cpu": round(rows[1]["cpu_s_per_iter"] / rows[0]["cpu_s_per_iter"], 4),
        "commit": git_head(), "code": package_commit(),
        "command": command_line(),
        "threads": args.threads,
        "lookahead_samples": resolve_lookahead_samples(args.lookahead_samples) or "all",
        "num_envs": args.num_envs,
        "frames_per_batch": args.frames_per_batch,
        "epochs": args.epochs,
        "minibatch_size": rows[0]["minibatch_size"],
        "disc_steps": args.disc_steps,
        "iterations_timed": args.iterations,
        "warmup_iterations": args.warmup,
        "target_ratio": 1.5,
        "target_met": d1 / d0 <= 1.5,
        "demonstrations": rows[0]["demonstrations"],
        "details": {f"depth{d}": {k: rows[d][k] for k in DETAIL_KEYS} for d in rows},
        "peak_rss_mb_process": round(peak_rss_mb(), 1),
        "machine_note": MACHINE_NOTE,
    }
    if args.before_json:
        before = json.loads(Path(args.before_json).read_text())
        result["before"] = {k: before.get(k) for k in ("code", "depth0_s_per_iter", "depth1_s_per_iter", "ratio",
                                                       "depth0_cpu_s_per_iter", "depth1_cpu_s_per_iter",
                                                       "ratio_cpu", "command", "details")}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: result[k] for k in ("env", "options", "depth0_s_per_iter", "depth1_s_per_iter", "ratio")}))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
