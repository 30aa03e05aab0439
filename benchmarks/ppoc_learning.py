"""Learning is shown, not assumed: TorchRL PPO vs our PPOC with K = 1, 2, 4 on the ground-truth reward.

For every env, method and seed: train for ``--frames`` environment steps, evaluate the
deterministic policy every ``--eval-every`` iterations (``--eval-episodes`` episodes) and once
more at the end; write the learning curves (CSV + PNG) and the final returns (JSON).

Methods:

* ``torchrl_ppo``: TorchRL's own PPO (``ClipPPOLoss`` + ``GAE`` + ``Collector`` + replay-buffer
  minibatches, as TorchRL's PPO example; see ``benchmarks/_common.py::TorchRLPPO``), on our env;
* ``K1``, ``K2``, ``K4``: :class:`~torchrl_oirl.objectives.PPOCLoss` in
  :class:`~torchrl_oirl.trainers.OnPolicyTrainer`, built as ``recipes/train_expert.py`` does,
  with the env family's paper defaults (MuJoCo: 2048 steps/batch, 10 epochs, minibatch 64 for
  K=1 and 32 for K>1, Adam 3e-4);
* ``K1_compiled``: ``K1`` with ``OnPolicyConfig.compile=True`` (the learning check of the compiled update:
  the same return within seed noise).

Final figures per method: ``final_return_mean`` = mean over seeds of each seed's mean return
over the final evaluation's episodes; ``final_return_std`` = standard deviation of the final
evaluation's episode returns pooled over seeds (with one seed this is the spread over its
episodes); ``seed_means`` lists the per-seed means. ``steps_per_s`` = training frames / wall-clock
seconds of the whole loop (collection + updates + periodic evaluations).

Defaults are the issue's budget (HalfCheetah, 500k steps, 2 seeds)::

    .venv/bin/python benchmarks/ppoc_learning.py
    .venv/bin/python benchmarks/ppoc_learning.py --envs Ant --seeds 0 --out results/ppoc_learning_ant.json
    .venv/bin/python benchmarks/ppoc_learning.py --envs LavaCrossing-M --seeds 0 --frames 200000 --out ...

Every finished (env, method, seed) run is stored under ``--run-cache`` (default
``runs/ppoc_learning/``) with its budget and commit, and reused by a later invocation with the
same budget: an interrupted benchmark resumes at run granularity, and the runs can be spread over
several processes (one per core) and merged by a final invocation with all envs and methods::

    .venv/bin/python benchmarks/ppoc_learning.py --methods torchrl_ppo K1 &   # core 1
    .venv/bin/python benchmarks/ppoc_learning.py --methods K2 K4 &            # core 2
    wait; .venv/bin/python benchmarks/ppoc_learning.py                        # merge -> results/

PPOC runs also checkpoint every 10 iterations under the cache and resume mid-run (their
evaluation records and wall-clock seconds travel in the checkpoint). The issue's whole budget
(HalfCheetah 2 seeds, Ant 1 seed, LavaCrossing-M 1 seed at 200k steps) in one file::

    .venv/bin/python benchmarks/ppoc_learning.py --envs HalfCheetah Ant LavaCrossing-M \
        --env-seeds Ant=0 LavaCrossing-M=0 --env-frames LavaCrossing-M=200000

A reduced budget (what fits on one core in ~25 minutes)::

    .venv/bin/python benchmarks/ppoc_learning.py --frames 100000 --seeds 0 --out results/ppoc_learning_reduced.json
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import statistics
import tempfile
import time
from pathlib import Path

import torch

from _common import (ROOT, MACHINE_NOTE, TorchRLPPO, build_ppoc_trainer, command_line, git_head, machine_state,
                     package_commit, set_threads)
from torchrl_oirl.runs.common import family_defaults
from torchrl_oirl.trainers import OnPolicyTrainer, evaluate_policy

METHODS = ("torchrl_ppo", "K1", "K2", "K4", "K1_compiled")
COMPILED = "_compiled"  # method suffix: the same PPOC run with OnPolicyConfig.compile=True


class _RecordingTrainer(OnPolicyTrainer):
    """The trainer, keeping every evaluation's per-episode returns (for pooled statistics) and the
    wall-clock seconds of the loop; both travel in its checkpoints, so a resumed run reports the
    whole run."""

    eval_records: list
    wall_before: float = 0.0
    t_start: float | None = None

    def evaluate(self, env):
        self.actor.eval()
        res = evaluate_policy(env, self.actor, self.config.eval_episodes, deterministic=True)
        self.actor.train()
        self.eval_records.append({"frames": self.frames, "returns": res["returns"].tolist()})
        return {"eval/return_mean": float(res["returns"].mean()),
                "eval/return_std": float(res["returns"].std(unbiased=False)),
                "eval/length_mean": float(res["lengths"].float().mean())}

    def wall_s(self) -> float:
        return self.wall_before + (time.perf_counter() - self.t_start if self.t_start is not None else 0.0)

    def state_dict(self):
        return {**super().state_dict(), "benchmark": {"eval_records": self.eval_records, "wall_s": self.wall_s()}}

    def load_state_dict(self, state):
        super().load_state_dict(state)
        self.eval_records = list(state["benchmark"]["eval_records"])
        self.wall_before = float(state["benchmark"]["wall_s"])
        self.resumed_at = self.frames


def run_ppoc(env_name: str, k: int, seed: int, args, tmp: str, compile: bool = False) -> dict:
    d = family_defaults(env_name)
    # with a run cache, a run checkpoints every 10 iterations and an interrupted run resumes
    # (named after the cache key, so a checkpoint of another budget is never resumed)
    key = _cache_key(env_name, f"K{k}{COMPILED if compile else ''}", seed, args)
    run_dir = (Path(args.run_cache) / "checkpoints" / "-".join(f"{name}={value}" for name, value in key.items())
               if args.run_cache else Path(tmp) / f"{env_name}-K{k}-s{seed}")
    trainer = build_ppoc_trainer(env_name, k, num_envs=args.num_envs or d.num_envs,
                                 frames_per_batch=d.frames_per_batch, epochs=d.epochs,
                                 minibatch_size=d.minibatch_size, seed=seed, run_dir=run_dir,
                                 total_frames=args.frames, lr=d.lr, eval_episodes=args.eval_episodes,
                                 eval_every=args.eval_every, trainer_cls=_RecordingTrainer, compile=compile)
    trainer.config.checkpoint_every = 10
    trainer.eval_records = []
    trainer.resumed_at = None
    trainer.t_start = time.perf_counter()
    history = trainer.train(resume=bool(args.run_cache))
    wall = trainer.wall_s()
    curve = []
    for h in history:
        if "eval/return_mean" in h:
            curve.append({"frames": int(h["frames"]), "eval_return_mean": h["eval/return_mean"],
                          "eval_return_std": h["eval/return_std"]})
    train_curve = [{"frames": int(h["frames"]), "train_episode_return": h["train/episode_return"]}
                   for h in history if "train/episode_return" in h]
    return {"frames": trainer.frames, "wall_s": wall, "curve": curve, "train_curve": train_curve,
            "final_returns": trainer.eval_records[-1]["returns"], "resumed_at_frames": trainer.resumed_at,
            "minibatch_size": trainer.minibatch_size, "epochs": d.epochs, "lr": d.lr}


def run_torchrl_ppo(env_name: str, seed: int, args) -> dict:
    d = family_defaults(env_name)
    ppo = TorchRLPPO(env_name, num_envs=args.num_envs or d.num_envs, frames_per_batch=d.frames_per_batch,
                     epochs=d.epochs, minibatch_size=64 if d.minibatch_size is None else d.minibatch_size,
                     lr=d.lr, seed=seed, total_frames=math.ceil(args.frames / d.frames_per_batch) * d.frames_per_batch)
    curve, train_curve, final = [], [], None
    n_iter = math.ceil(args.frames / d.frames_per_batch)
    t0 = time.perf_counter()

    def evaluate():
        env = ppo.eval_env(min(args.eval_episodes, 10), seed + 10_000)
        res = evaluate_policy(env, ppo.actor, args.eval_episodes, deterministic=True)
        env.close()
        return res["returns"]

    for it in range(1, n_iter + 1):
        batch = ppo.iteration()
        done = batch.get(("next", "done"))
        if done.any():
            train_curve.append({"frames": ppo.frames,
                                "train_episode_return": float(batch.get(("next", "episode_reward"))[done].mean())})
        if (args.eval_every and it % args.eval_every == 0) or it == n_iter:
            final = evaluate()
            curve.append({"frames": ppo.frames, "eval_return_mean": float(final.mean()),
                          "eval_return_std": float(final.std(unbiased=False))})
    wall = time.perf_counter() - t0
    ppo.shutdown()
    return {"frames": ppo.frames, "wall_s": wall, "curve": curve, "train_curve": train_curve,
            "final_returns": final.tolist(), "minibatch_size": ppo.buffer._batch_size, "epochs": d.epochs,
            "lr": d.lr}


def _cache_key(env_name: str, method: str, seed: int, args) -> dict:
    """What a cached run must match to be reused: the budget that shapes its curve."""
    return {"env": env_name, "method": method, "seed": seed, "frames": args.frames, "num_envs": args.num_envs,
            "eval_every": args.eval_every, "eval_episodes": args.eval_episodes, "threads": args.threads}


def load_cached_run(path: Path, key: dict) -> dict | None:
    if not path.exists():
        return None
    try:
        stored = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise SystemExit(f"corrupt cached run {path} ({err}); delete it to rerun that training") from err
    if stored.get("key") != key:
        print(f"    cached run {path} has another budget ({stored.get('key')}); rerunning", flush=True)
        return None
    return stored["run"]


def store_run(path: Path, key: dict, run: dict, meta: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps({"key": key, "command": meta["command"], "commit": meta["commit"],
                               "code": meta["code"], "run": run}) + "\n")
    tmp.replace(path)  # atomic: a killed process never leaves a half-written run behind


def parse_env_overrides(items: list[str], flag: str, example: str) -> dict[str, list[int]]:
    """``["Ant=0", "LavaCrossing-M=0,1"]`` → ``{"Ant": [0], "LavaCrossing-M": [0, 1]}``."""
    out = {}
    for item in items:
        env, sep, values = item.partition("=")
        try:
            if not sep or not env:
                raise ValueError
            out[env] = [int(v) for v in values.split(",")]
        except ValueError:
            raise SystemExit(f"{flag} expects ENV=INT[,INT...], e.g. {example}; got {item!r}") from None
    return out


def summarise(runs: dict[int, dict]) -> dict:
    seeds = sorted(runs)
    means = [statistics.fmean(runs[s]["final_returns"]) for s in seeds]
    pooled = [x for s in seeds for x in runs[s]["final_returns"]]
    frames = sum(runs[s]["frames"] for s in seeds)
    wall = sum(runs[s]["wall_s"] for s in seeds)
    return {"steps": runs[seeds[0]]["frames"], "seeds": seeds,
            "final_return_mean": statistics.fmean(means),
            "final_return_std": statistics.pstdev(pooled) if len(pooled) > 1 else 0.0,
            "seed_means": means, "final_episodes_per_seed": len(runs[seeds[0]]["final_returns"]),
            "commits": sorted({str(runs[s].get("commit")) for s in seeds}),
            "steps_per_s": frames / wall, "wall_s": wall,
            "minibatch_size": runs[seeds[0]]["minibatch_size"], "epochs": runs[seeds[0]]["epochs"],
            "lr": runs[seeds[0]]["lr"], "machine_state": {s: runs[s]["machine_state"] for s in seeds},
            # stochastic policy: mean return of the training episodes that ended in the last batch
            "final_train_episode_return_mean": statistics.fmean(
                runs[s]["train_curve"][-1]["train_episode_return"] for s in seeds if runs[s]["train_curve"])
            if any(runs[s]["train_curve"] for s in seeds) else None}


def write_outputs(out: Path, results: dict, curves: list[dict], meta: dict) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({**meta, **results}, indent=2) + "\n")
    csv_path = out.with_suffix(".csv")
    with csv_path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["env", "method", "seed", "kind", "frames", "return_mean", "return_std"])
        w.writeheader()
        for row in curves:
            w.writerow(row)
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:  # pragma: no cover
        return
    envs = sorted({r["env"] for r in curves})
    fig, axes = plt.subplots(1, len(envs), figsize=(6 * len(envs), 4), squeeze=False)
    for ax, env in zip(axes[0], envs):
        for method in METHODS:
            rows = [r for r in curves if r["env"] == env and r["method"] == method and r["kind"] == "eval"]
            if not rows:
                continue
            by_frame: dict[int, list[float]] = {}
            for r in rows:
                by_frame.setdefault(r["frames"], []).append(r["return_mean"])
            xs = sorted(by_frame)
            ys = [statistics.fmean(by_frame[x]) for x in xs]
            ax.plot(xs, ys, marker="o", ms=3, label=method)
        ax.set_title(f"{env}: deterministic evaluation return")
        ax.set_xlabel("environment steps")
        ax.set_ylabel("return (mean over episodes and seeds)")
        ax.legend()
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out.with_suffix(".png"), dpi=110)
    plt.close(fig)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", nargs="+", default=["HalfCheetah"])
    p.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    p.add_argument("--frames", type=int, default=500_000, help="environment steps per training run")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    p.add_argument("--env-seeds", nargs="*", default=[], metavar="ENV=S[,S]",
                   help="per-env seeds overriding --seeds, e.g. Ant=0 (the issue's budget: 1 seed for Ant)")
    p.add_argument("--env-frames", nargs="*", default=[], metavar="ENV=N",
                   help="per-env training steps overriding --frames, e.g. LavaCrossing-M=200000")
    p.add_argument("--run-cache", default=str(ROOT / "runs" / "ppoc_learning"),
                   help="directory of finished runs, reused when their budget matches ('' disables)")
    p.add_argument("--num-envs", type=int, default=0, help="collector envs (0 = family default, 8)")
    p.add_argument("--eval-every", type=int, default=10, help="iterations between evaluations")
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--budget-note", default="", help="free text stored in the JSON (e.g. a reduced budget)")
    p.add_argument("--out", default=str(ROOT / "results" / "ppoc_learning.json"))
    args = p.parse_args()
    env_seeds = parse_env_overrides(args.env_seeds, "--env-seeds", "Ant=0")
    env_frames = {e: v[0] for e, v in parse_env_overrides(args.env_frames, "--env-frames",
                                                          "LavaCrossing-M=200000").items()}
    for flag, table in (("--env-seeds", env_seeds), ("--env-frames", env_frames)):
        unknown = set(table) - set(args.envs)
        if unknown:
            raise SystemExit(f"{flag} names envs not in --envs: {sorted(unknown)}")
    set_threads(args.threads)
    out = Path(args.out)
    meta = {"command": command_line(), "commit": git_head(), "code": package_commit(), "threads": args.threads,
            "budget": {"frames_per_run": {e: env_frames.get(e, args.frames) for e in args.envs},
                       "seeds": {e: env_seeds.get(e, args.seeds) for e in args.envs},
                       "envs": args.envs,
                       "eval_every_iterations": args.eval_every, "eval_episodes": args.eval_episodes,
                       "note": args.budget_note or ("the issue's budget" if args.frames >= 500_000 else
                                                    "reduced budget")},
            "statistics": "final_return_mean: mean over seeds of the final deterministic evaluation's mean "
                          "episode return; final_return_std: std of those episodes pooled over seeds; "
                          "steps_per_s: frames / wall-clock of the whole loop incl. periodic evaluation",
            "machine_note": MACHINE_NOTE}
    results: dict = {}
    curves: list[dict] = []
    with tempfile.TemporaryDirectory() as tmp:
        for env_name in args.envs:
            results[env_name] = {}
            env_args = argparse.Namespace(**{**vars(args), "frames": env_frames.get(env_name, args.frames)})
            for method in args.methods:
                runs = {}
                for seed in env_seeds.get(env_name, args.seeds):
                    key = _cache_key(env_name, method, seed, env_args)
                    cache = Path(args.run_cache) / f"{env_name}-{method}-s{seed}.json" if args.run_cache else None
                    run = load_cached_run(cache, key) if cache else None
                    if run is not None:
                        print(f"[{time.strftime('%H:%M:%S')}] {env_name} {method} seed {seed}: cached ({cache})",
                              flush=True)
                    else:
                        torch.manual_seed(seed)
                        print(f"[{time.strftime('%H:%M:%S')}] {env_name} {method} seed {seed}: {env_args.frames} steps",
                              flush=True)
                        start = machine_state()
                        if method == "torchrl_ppo":
                            run = run_torchrl_ppo(env_name, seed, env_args)
                        else:
                            run = run_ppoc(env_name, int(method[1:].removesuffix(COMPILED)), seed, env_args, tmp,
                                           compile=method.endswith(COMPILED))
                        run["machine_state"] = {"start": start, "end": machine_state()}
                        run["commit"] = meta["code"]
                        if cache:
                            store_run(cache, key, run, meta)
                    runs[seed] = run
                    for c in run["curve"]:
                        curves.append({"env": env_name, "method": method, "seed": seed, "kind": "eval",
                                       "frames": c["frames"], "return_mean": c["eval_return_mean"],
                                       "return_std": c["eval_return_std"]})
                    for c in run["train_curve"]:
                        curves.append({"env": env_name, "method": method, "seed": seed, "kind": "train",
                                       "frames": c["frames"], "return_mean": c["train_episode_return"],
                                       "return_std": ""})
                    print(f"    final return {statistics.fmean(run['final_returns']):.1f}, "
                          f"{run['frames'] / run['wall_s']:.0f} steps/s, {run['wall_s']:.0f} s", flush=True)
                results[env_name][method] = summarise(runs)
                write_outputs(out, results, curves, meta)  # partial results survive an interrupted run
    write_outputs(out, results, curves, meta)
    for env_name, rows in results.items():
        print(f"\n{env_name}  ({env_frames.get(env_name, args.frames)} steps, "
              f"seeds {env_seeds.get(env_name, args.seeds)})")
        print(f"{'method':<12} {'final return':>20} {'steps/s':>9}")
        for method, r in rows.items():
            print(f"{method:<12} {r['final_return_mean']:>10.1f} ± {r['final_return_std']:<8.1f} "
                  f"{r['steps_per_s']:>9.0f}")
    print("\nMarkdown (README):\n")
    print(markdown_table(results))
    print(f"wrote {out} (+ .csv, .png)")


def markdown_table(results: dict) -> str:
    """Final returns per env and method, as the README shows them."""
    lines = ["| env | method | steps | seeds | final return (mean ± std) | per-seed means | steps/s |",
             "|---|---|---|---|---|---|---|"]
    for env_name, rows in results.items():
        for method, r in rows.items():
            seeds = ", ".join(f"{m:.3g}" if abs(m) < 10 else f"{m:.0f}" for m in r["seed_means"])
            digits = 3 if abs(r["final_return_mean"]) < 10 else 0
            lines.append(f"| {env_name} | `{method}` | {r['steps']} | {len(r['seeds'])} | "
                         f"{r['final_return_mean']:.{digits}f} ± {r['final_return_std']:.{digits}f} | {seeds} | "
                         f"{r['steps_per_s']:.0f} |")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
