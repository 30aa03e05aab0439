"""Whole-loop throughput, side by side: raw env, TorchRL PPO, Stable-Baselines3 PPO, imitation's AIRL, PPOC K=1/2/4, oIRL.

Every row is a *whole training loop* (collection + updates) with the paper's settings
(2048 steps per batch, 10 epochs, minibatch 64, 2×64 networks), on the same env and the same
thread budget, each in its own subprocess (clean peak RSS), timed for about ``--seconds``
after one warm-up iteration:

* ``raw_env``: our batched env (``make_env``) stepped with random actions (``step_and_maybe_reset``),
  the ceiling of this machine for that env;
* ``torchrl_ppo``: TorchRL's own PPO (``ClipPPOLoss`` + ``GAE`` + ``Collector`` + replay-buffer
  minibatches, as TorchRL's PPO example; ``_common.TorchRLPPO``) on our env;
* ``sb3_ppo``: Stable-Baselines3 PPO (``MlpPolicy`` 2×64, ``n_steps·n_envs = 2048``, batch 64,
  10 epochs) on the gymnasium env (``Ant-v5`` / ``HalfCheetah-v5`` / ``MiniGrid-LavaCrossingS9N1-v0``)
  with ``--num-envs`` envs in a ``DummyVecEnv``; ``sb3_ppo_1env`` is the same with one env;
* ``imitation_airl``: the ``imitation`` package's AIRL (``benchmarks/imitation_airl_row.py``): the SB3 PPO
  generator configured as ``sb3_ppo``, ``BasicShapedRewardNet``, ``demo_batch_size`` 2048, 4 discriminator
  updates per round, on gymnasium 0.29's ``Ant-v4`` (``use_contact_forces=True``) with ``--num-envs`` envs,
  random-policy stand-in demonstrations. imitation pins an older gymnasium and SB3, so this row runs in
  its own venv (``benchmarks/.venv-imitation``, or ``--imitation-python``), made once by
  ``bash benchmarks/setup_imitation_venv.sh``; without it the row is skipped with that message;
* ``ppoc_k1`` / ``ppoc_k2`` / ``ppoc_k4``: our ``PPOCLoss`` in ``OnPolicyTrainer``;
* ``oirl_k4_depth0`` / ``oirl_k4_depth1``: one full oIRL iteration (collect → discriminator step
  with ``RecursiveDiscriminatorLoss`` → relabel → PPOC epochs), built as ``train_oirl`` does,
  with stand-in demonstrations (a rollout of the policy itself), and the recipes' lookahead
  setting (``OIRLTrainingConfig.lookahead_samples``: 512 of the 2048 generated transitions
  expanded, an unbiased estimate of the recursive term; ``--lookahead-samples`` overrides it);
  ``oirl_k4_depth1_all_roots`` expands every generated transition (2 × 2048 env steps per
  iteration with K > 1: both termination branches of every root), 512 states per env call
  (``EnvLookahead.max_rows``); ``oirl_k4_depth1_all_roots_sim2`` is the same with the lookahead's env
  stepped on 2 simulator threads (``sim_threads=2``: both cores; not a like-for-like row);
* ``*_compiled``: the row with ``OnPolicyConfig.compile=True`` (the update's minibatch steps through
  ``torch.compile``; the compilation happens in the untimed warm-up iteration).

``phase_s_per_iter`` (seconds per iteration): ``collect``, ``hooks`` (batch checks + batch hooks),
``advantage``, ``update`` (epochs + normaliser update), ``total`` for our rows (``_common.IterationTimer``
around ``OnPolicyTrainer.step``); the oIRL rows split the hooks into ``discriminator``
(the ``DiscriminatorHook`` call less its lookahead: expert/generated logits, backward, Adam, relabel) and
``lookahead`` (``RecursiveDiscriminatorLoss.lookahead_loss``: option/action sampling, state restore + env
step, discriminator forward on the expanded states; its env part is ``lookahead_env_s_per_iter``), timed
by wrapping those methods of the package's own objects; ``imitation_airl`` reports ``collect`` (SB3's
``collect_rollouts``, incl. the learned-reward relabelling of every step), ``update`` (PPO's ``train``),
``discriminator`` (imitation's ``train_disc`` × 4) and ``other``; the ``sb3_ppo`` rows ``collect``
(``collect_rollouts``) and ``update`` (``train``).

Set-up (once): ``pip install -e .[bench]`` in the project venv (Stable-Baselines3 for the ``sb3_ppo``
rows) and ``bash benchmarks/setup_imitation_venv.sh`` (the ``imitation_airl`` row's venv).

Usage::

    .venv/bin/python benchmarks/throughput.py --env Ant --seconds 45
    .venv/bin/python benchmarks/throughput.py --rows imitation_airl sb3_ppo ppoc_k1 --seconds 5 --repeats 1 --out /tmp/t.json
    .venv/bin/python benchmarks/throughput.py --env HalfCheetah --out results/throughput_halfcheetah.json

Writes ``results/throughput.json`` and prints a table.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import (ROOT, MACHINE_NOTE, command_line, git_head, machine_state, package_commit, peak_rss_mb,
                     resolve_lookahead_samples, set_threads)

ROWS = ("raw_env", "torchrl_ppo", "sb3_ppo", "sb3_ppo_1env", "imitation_airl", "ppoc_k1", "ppoc_k2", "ppoc_k4",
        "oirl_k4_depth0", "oirl_k4_depth1", "oirl_k4_depth1_all_roots", "oirl_k4_depth1_all_roots_sim2",
        "ppoc_k1_compiled", "oirl_k4_depth0_compiled", "oirl_k4_depth1_all_roots_compiled",
        "oirl_k4_depth1_all_roots_sim2_compiled")
PACKAGE_ROWS = tuple(r for r in ROWS if r.startswith(("ppoc_", "oirl_")))
COMPILED = "_compiled"  # row suffix: the same row with OnPolicyConfig.compile=True
GYM_IDS = {"Ant": "Ant-v5", "HalfCheetah": "HalfCheetah-v5", "Walker2d": "Walker2d-v5",
           "LavaCrossing-M": "MiniGrid-LavaCrossingS9N1-v0"}
# rows that run in another interpreter (their own venv): name -> (script under benchmarks/, envs it supports)
EXTERNAL_ROWS = {"imitation_airl": ("imitation_airl_row.py", ("Ant", "HalfCheetah", "Walker2d"))}
IMITATION_SETUP = "bash benchmarks/setup_imitation_venv.sh"
DEFAULT_IMITATION_PYTHON = ROOT / "benchmarks" / ".venv-imitation" / "bin" / "python"


# ------------------------------------------------------------------------------------------- rows
def row_raw_env(args) -> dict:
    import torch
    from torchrl_oirl.envs import make_env

    env = make_env(args.env, num_envs=args.num_envs, seed=0)
    td = env.reset()
    n = args.num_envs

    def step():
        nonlocal td
        for _ in range(args.frames_per_batch // n):
            td.set("action", env.action_spec.rand())
            _, td = env.step_and_maybe_reset(td)

    from _common import time_callable

    with torch.no_grad():
        return time_callable(step, warmup=1, seconds=args.seconds, frames_per_call=args.frames_per_batch)


def row_torchrl_ppo(args) -> dict:
    from _common import TorchRLPPO, time_callable

    ppo = TorchRLPPO(args.env, num_envs=args.num_envs, frames_per_batch=args.frames_per_batch, epochs=args.epochs,
                     minibatch_size=args.minibatch_size)
    try:
        return time_callable(ppo.iteration, warmup=1, seconds=args.seconds, frames_per_call=args.frames_per_batch)
    finally:
        ppo.shutdown()


def row_sb3(args, n_envs: int) -> dict:
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    gym_id = GYM_IDS[args.env]
    wrapper = None
    if gym_id.startswith("MiniGrid"):
        import minigrid  # noqa: F401  (registers the ids)
        from minigrid.wrappers import ImgObsWrapper

        wrapper = ImgObsWrapper
    venv = make_vec_env(gym_id, n_envs=n_envs, seed=0, wrapper_class=wrapper)
    n_steps = args.frames_per_batch // n_envs

    class Timer(BaseCallback):
        def __init__(self):
            super().__init__()
            self.starts: list[float] = []
            self.cpu: list[float] = []
            self.new = False

        def _on_rollout_start(self) -> None:
            self.starts.append(time.perf_counter())
            self.cpu.append(time.process_time())
            self.new = True

        def _on_step(self) -> bool:
            if self.new:
                self.new = False
                s = self.starts
                if len(s) >= 4 and s[-1] - s[1] >= args.seconds:
                    return False
            return True

    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=args.minibatch_size, n_epochs=args.epochs,
                learning_rate=3e-4, gamma=0.99, gae_lambda=0.95, clip_range=0.2, max_grad_norm=0.5,
                policy_kwargs={"net_arch": {"pi": [64, 64], "vf": [64, 64]}}, device="cpu", seed=0, verbose=0)
    timer = Timer()
    # per-phase seconds: SB3's own collect_rollouts / train, timed on this instance (one call each per iteration)
    calls: dict[str, list[float]] = {"collect": [], "update": []}

    def timed(name, fn):
        def wrapper(*a, **k):
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                calls[name].append(time.perf_counter() - t0)

        return wrapper

    model.collect_rollouts = timed("collect", model.collect_rollouts)
    model.train = timed("update", model.train)
    model.learn(total_timesteps=10**9, callback=timer)
    s = timer.starts
    times = [b - a for a, b in zip(s[1:-1], s[2:])]  # first iteration = warm-up
    total = sum(times)
    cpu = timer.cpu[-1] - timer.cpu[1]
    n = len(times)
    phases = {k: sum(v[1:1 + n]) / n for k, v in calls.items()}  # iterations 1..n, as `times`
    phases["total"] = total / n
    return {"iterations": n, "frames": n * n_steps * n_envs, "seconds": total,
            "steps_per_s": n * n_steps * n_envs / total, "s_per_iter": total / n,
            "cpu_s_per_iter": cpu / n, "steps_per_cpu_s": n * n_steps * n_envs / cpu,
            "phase_s_per_iter": phases,
            "per_iter_s": [round(x, 4) for x in times], "gym_id": gym_id, "n_envs": n_envs}


def row_ppoc(args, k: int, compile: bool = False) -> dict:
    from _common import build_ppoc_trainer, time_iterations

    with tempfile.TemporaryDirectory() as tmp:
        trainer = build_ppoc_trainer(args.env, k, num_envs=args.num_envs, frames_per_batch=args.frames_per_batch,
                                     epochs=args.epochs, minibatch_size=args.minibatch_size, run_dir=tmp,
                                     compile=compile)
        return time_iterations(trainer, warmup=1, seconds=args.seconds)


class HookPhaseProbe:
    """Stands in for the trainer's ``DiscriminatorHook`` in ``trainer.batch_hooks``: calls it, and records
    per call its wall time and, inside it, the time of the discriminator loss's own lookahead
    (``RecursiveDiscriminatorLoss.lookahead_loss``) and of its env part (``EnvLookahead.step``).
    Only wraps the package's methods on these instances (nothing re-implemented)."""

    def __init__(self, hook):
        self.hook = hook
        self.calls: list[tuple[float, float, float]] = []  # (hook s, lookahead s, lookahead env s)
        self._look = self._env = 0.0
        loss = hook.loss
        if getattr(loss, "depth", 0) > 0:
            loss.lookahead_loss = self._timed(loss.lookahead_loss, "_look")
            if getattr(loss, "lookahead", None) is not None:
                loss.lookahead.step = self._timed(loss.lookahead.step, "_env")

    def _timed(self, fn, attr: str):
        def wrapper(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                setattr(self, attr, getattr(self, attr) + time.perf_counter() - t0)

        return wrapper

    def __call__(self, batch):
        self._look = self._env = 0.0
        t0 = time.perf_counter()
        out = self.hook(batch)
        self.calls.append((time.perf_counter() - t0, self._look, self._env))
        return out

    def __getattr__(self, item):  # name, state_dict, ... of the wrapped hook
        if item == "hook":
            raise AttributeError(item)
        return getattr(self.hook, item)

    def split(self, iterations: int) -> dict[str, float]:
        """Mean seconds per iteration over the last ``iterations`` calls (the timed ones; one call per
        iteration): ``discriminator`` (hook less lookahead), ``lookahead``, ``lookahead_env``."""
        calls = self.calls[-iterations:]
        n = len(calls)
        return {"discriminator": sum(c[0] - c[1] for c in calls) / n, "lookahead": sum(c[1] for c in calls) / n,
                "lookahead_env": sum(c[2] for c in calls) / n}


def row_oirl(args, depth: int, all_roots: bool = False, lookahead_sim_threads: int = 1, compile: bool = False) -> dict:
    from _common import build_oirl_trainer, time_iterations

    samples = resolve_lookahead_samples(args.lookahead_samples)
    with tempfile.TemporaryDirectory() as tmp:
        trainer, info = build_oirl_trainer(args.env, 4, depth, num_envs=args.num_envs,
                                           frames_per_batch=args.frames_per_batch, epochs=args.epochs,
                                           minibatch_size=args.minibatch_size, run_dir=tmp,
                                           lookahead_samples=None if all_roots else samples,
                                           lookahead_sim_threads=lookahead_sim_threads, compile=compile)
        (hook,) = trainer.batch_hooks  # the DiscriminatorHook build_oirl_trainer wired
        probe = HookPhaseProbe(hook)
        trainer.batch_hooks[0] = probe
        res = time_iterations(trainer, warmup=1, seconds=args.seconds)
        split = probe.split(res["iterations"])
        phases = res["phase_s_per_iter"]
        res["phase_s_per_iter"] = {"collect": phases["collect"], "discriminator": split["discriminator"],
                                   "lookahead": split["lookahead"], "advantage": phases["advantage"],
                                   "update": phases["update"], "hooks": phases["hooks"], "total": phases["total"]}
        res["lookahead_env_s_per_iter"] = split["lookahead_env"]
        res.update(info)
        return res


def run_row(args) -> dict:
    set_threads(args.threads)
    name = args.row.removesuffix(COMPILED)
    compile = args.row.endswith(COMPILED)
    before = machine_state()
    t0 = time.perf_counter()
    if name == "raw_env":
        res = row_raw_env(args)
    elif name == "torchrl_ppo":
        res = row_torchrl_ppo(args)
    elif name == "sb3_ppo":
        res = row_sb3(args, args.num_envs)
    elif name == "sb3_ppo_1env":
        res = row_sb3(args, 1)
    elif name.startswith("ppoc_k"):
        res = row_ppoc(args, int(name[len("ppoc_k"):]), compile=compile)
    elif name == "oirl_k4_depth1_all_roots":
        res = row_oirl(args, 1, all_roots=True, compile=compile)
    elif name == "oirl_k4_depth1_all_roots_sim2":
        res = row_oirl(args, 1, all_roots=True, lookahead_sim_threads=2, compile=compile)
    elif name.startswith("oirl_k4_depth"):
        res = row_oirl(args, int(name[len("oirl_k4_depth"):]), compile=compile)
    elif name in EXTERNAL_ROWS:
        raise ValueError(f"row {name!r} runs in its own venv: run it through the driver (--rows {name})")
    else:
        raise ValueError(f"unknown row {name!r}")
    res["peak_rss_mb"] = round(peak_rss_mb(), 1)
    res["row_wall_s"] = round(time.perf_counter() - t0, 1)
    res["machine_state"] = {"start": before, "end": machine_state()}
    return res


# ------------------------------------------------------------------------------------------- driver
def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="Ant", help="Ant, HalfCheetah or LavaCrossing-M")
    p.add_argument("--rows", nargs="+", default=list(ROWS), choices=ROWS)
    p.add_argument("--seconds", type=float, default=45.0, help="timed seconds per row (after one warm-up iteration)")
    p.add_argument("--threads", type=int, default=1, help="torch threads in every row")
    p.add_argument("--num-envs", type=int, default=8, help="envs per process in every row (sb3_ppo_1env: 1)")
    p.add_argument("--frames-per-batch", type=int, default=2048)
    p.add_argument("--epochs", type=int, default=10)
    p.add_argument("--minibatch-size", type=int, default=64)
    p.add_argument("--lookahead-samples", type=int, default=None,
                   help="generated transitions the oirl rows expand (default: the recipes' setting; 0 = all)")
    p.add_argument("--repeats", type=int, default=2, help="rounds over all rows (order alternates); median reported")
    p.add_argument("--imitation-python", default=os.environ.get("OIRL_IMITATION_PYTHON", str(DEFAULT_IMITATION_PYTHON)),
                   help="interpreter of the imitation_airl row's venv (default: $OIRL_IMITATION_PYTHON or "
                        f"benchmarks/.venv-imitation/bin/python; made by `{IMITATION_SETUP}`)")
    p.add_argument("--baseline-root", default="",
                   help="also run the package rows against this copy of the package (before/after, same run)")
    p.add_argument("--notes", default="", help="JSON file with a list of notes to store")
    p.add_argument("--label", default="", help="free text stored with the results (e.g. 'before optimisation')")
    p.add_argument("--out", default=str(ROOT / "results" / "throughput.json"))
    p.add_argument("--annotate", default="", metavar="JSON",
                   help="only add the targets block (from its rows and --recheck) and --notes to a result file")
    p.add_argument("--recheck", default="", metavar="JSON", help="with --annotate: a focused re-check result")
    p.add_argument("--row", help=argparse.SUPPRESS)
    p.add_argument("--row-out", help=argparse.SUPPRESS)
    args = p.parse_args()

    if args.annotate:
        annotate(args.annotate, args.recheck, args.notes)
        return
    if args.row:
        res = run_row(args)
        Path(args.row_out).write_text(json.dumps(res))
        return

    # jobs: (label, row, package root); with --baseline-root the package rows also run against that
    # snapshot (label "<row>@baseline"), interleaved in the same rounds, for before/after figures
    jobs = [(name, name, None) for name in args.rows]
    if args.baseline_root:
        jobs += [(f"{name}@baseline", name, args.baseline_root) for name in args.rows if name in PACKAGE_ROWS]
    runs: dict[str, list[dict]] = {label: [] for label, _, _ in jobs}
    env = dict(os.environ, OMP_NUM_THREADS=str(args.threads), MKL_NUM_THREADS=str(args.threads))
    passthrough = ["--env", args.env, "--seconds", str(args.seconds), "--threads", str(args.threads),
                   "--num-envs", str(args.num_envs), "--frames-per-batch", str(args.frames_per_batch),
                   "--epochs", str(args.epochs), "--minibatch-size", str(args.minibatch_size)]
    if args.lookahead_samples is not None:
        passthrough += ["--lookahead-samples", str(args.lookahead_samples)]
    with tempfile.TemporaryDirectory() as tmp:
        for rnd in range(args.repeats):
            # alternate the order between rounds so a drift in machine load does not favour a row
            order = list(jobs) if rnd % 2 == 0 else list(reversed(jobs))
            for name, row, root in order:
                if runs[name] and "error" in runs[name][-1]:
                    continue
                out = Path(tmp) / f"{name}-{rnd}.json"
                print(f"[{time.strftime('%H:%M:%S')}] round {rnd + 1}/{args.repeats} {name} ...", flush=True)
                if row in EXTERNAL_ROWS:
                    cmd, job_env, skip = external_row_command(row, args, out, env)
                    if skip:
                        runs[name].append({"error": skip, "skipped": True})
                        print(f"    skipped: {skip}", flush=True)
                        continue
                else:
                    job_env = dict(env, OIRL_PACKAGE_ROOT=root, PYTHONPATH=root) if root else env
                    cmd = [sys.executable, __file__, *passthrough, "--row", row, "--row-out", str(out)]
                state_before = machine_state()
                proc = subprocess.run(cmd, cwd=ROOT / "benchmarks", env=job_env, capture_output=True, text=True)
                if proc.returncode != 0 or not out.exists():
                    err = (proc.stderr or proc.stdout).strip().splitlines()
                    runs[name].append({"error": " | ".join(err[-3:]) if err else f"exit code {proc.returncode}"})
                    print(f"    failed: {runs[name][-1]['error']}", flush=True)
                    continue
                runs[name].append(json.loads(out.read_text()))
                # a row in another venv cannot import _common: record the machine's state around it here
                runs[name][-1].setdefault("machine_state", {"start": state_before, "end": machine_state()})
                r = runs[name][-1]
                print(f"    {r['steps_per_s']:.0f} steps/s, peak RSS {r['peak_rss_mb']:.0f} MB", flush=True)

    # per row: the median round (by steps/s); rounds are kept in the JSON
    results: dict[str, dict] = {}
    for name, rs in runs.items():
        ok = [r for r in rs if "error" not in r]
        if not ok:
            results[name] = rs[-1]
            continue
        ok_sorted = sorted(ok, key=lambda r: r["steps_per_s"])
        med = dict(ok_sorted[(len(ok_sorted) - 1) // 2])
        med["steps_per_s"] = statistics.median(r["steps_per_s"] for r in ok)
        med["rounds_steps_per_s"] = [round(r["steps_per_s"], 1) for r in ok]
        med["steps_per_cpu_s"] = statistics.median(r["steps_per_cpu_s"] for r in ok)
        med["rounds_steps_per_cpu_s"] = [round(r["steps_per_cpu_s"], 1) for r in ok]
        med["peak_rss_mb"] = max(r["peak_rss_mb"] for r in ok)
        results[name] = med

    def rate(name):
        r = results.get(name, {})
        return r.get("steps_per_s")

    sb3, trl = rate("sb3_ppo"), rate("torchrl_ppo")
    sb3_cpu = results.get("sb3_ppo", {}).get("steps_per_cpu_s")
    trl_cpu = results.get("torchrl_ppo", {}).get("steps_per_cpu_s")
    rows = []
    for name, _, _ in jobs:
        r = results[name]
        row = {"name": name, "steps_per_s": None, "ratio_vs_sb3_ppo": None, "ratio_vs_torchrl_ppo": None,
               "peak_rss_mb": None}
        if "error" in r:
            row["missing"] = r["error"]
            if r.get("skipped"):
                row["skipped"] = True
        else:
            sps = r["steps_per_s"]
            row.update(steps_per_s=round(sps, 1), peak_rss_mb=r["peak_rss_mb"],
                       ratio_vs_sb3_ppo=round(sps / sb3, 3) if sb3 else None,
                       ratio_vs_torchrl_ppo=round(sps / trl, 3) if trl else None,
                       s_per_iter=round(r["s_per_iter"], 3), iterations_timed=r["iterations"],
                       rounds_steps_per_s=r.get("rounds_steps_per_s"),
                       steps_per_cpu_s=round(r["steps_per_cpu_s"], 1),
                       cpu_ratio_vs_sb3_ppo=round(r["steps_per_cpu_s"] / sb3_cpu, 3) if sb3_cpu else None,
                       cpu_ratio_vs_torchrl_ppo=round(r["steps_per_cpu_s"] / trl_cpu, 3) if trl_cpu else None,
                       rounds_steps_per_cpu_s=r.get("rounds_steps_per_cpu_s"))
            if "phase_s_per_iter" in r:
                row["phase_s_per_iter"] = {k: round(v, 3) for k, v in r["phase_s_per_iter"].items()}
            if "lookahead_env_s_per_iter" in r:
                row["lookahead_env_s_per_iter"] = round(r["lookahead_env_s_per_iter"], 3)
            for extra in ("n_envs", "gym_id", "env_kwargs", "lookahead_samples", "minibatch_size", "demonstrations",
                          "imitation_settings", "versions", "machine_state"):
                if extra in r:
                    row[extra] = r[extra]
        rows.append(row)
    baseline_rows = [r for r in rows if r["name"].endswith("@baseline")]
    rows = [r for r in rows if not r["name"].endswith("@baseline")]
    if "sb3_ppo" in results and "error" in results["sb3_ppo"]:
        sb3_missing = results["sb3_ppo"]["error"]
    else:
        sb3_missing = None
    notes = json.loads(Path(args.notes).read_text()) if args.notes else []
    result = {
        "env": args.env,
        "threads": args.threads,
        "commit": git_head(), "code": package_commit(),
        "rows": rows,
        "baseline_rows": baseline_rows,
        "baseline_code": (f"package snapshot {args.baseline_root} ("
                          + ((Path(args.baseline_root) / "COMMIT").read_text().strip()
                             if (Path(args.baseline_root) / "COMMIT").exists() else "?") + ")")
        if args.baseline_root else None,
        "command": command_line(),
        "label": args.label,
        "settings": {"frames_per_batch": args.frames_per_batch, "epochs": args.epochs,
                     "minibatch_size": args.minibatch_size, "networks": "2x64 tanh (policy, critic, option heads)",
                     "num_envs_per_process": args.num_envs, "seconds_per_row": args.seconds,
                     "warmup_iterations": 1,
                     "lookahead_samples": args.lookahead_samples if args.lookahead_samples is not None
                     else f"{resolve_lookahead_samples(None)} (the recipes' OIRLTrainingConfig default); "
                          "oirl_k4_depth1_all_roots: all",
                     "repeats": args.repeats, "statistic": "median over rounds of each row's steps/s",
                     "cpu_columns": "steps_per_cpu_s = frames / process CPU seconds (time.process_time) of the "
                                    "same timed iterations: less sensitive to other jobs on the machine than "
                                    "wall-clock; cpu_ratio_* are ratios of these",
                     "each_row": "own subprocess; peak_rss_mb = ru_maxrss of that process",
                     "phase_s_per_iter": "seconds per timed iteration: collect / discriminator / lookahead / "
                                         "update (+ advantage, hooks = batch checks + batch hooks, total; update = "
                                         "epochs + normaliser update: OnPolicyTrainer.step's phases); "
                                         "discriminator = DiscriminatorHook call less lookahead, lookahead = "
                                         "RecursiveDiscriminatorLoss.lookahead_loss (its EnvLookahead.step part: "
                                         "lookahead_env_s_per_iter); imitation_airl: SB3 collect_rollouts / "
                                         "imitation train_disc x n_disc_updates_per_round / SB3 PPO train / other; sb3_ppo*: "
                                         "SB3 collect_rollouts / train",
                     "imitation_airl": "imitation's AIRL in its own venv (benchmarks/imitation_airl_row.py, "
                                       f"made by `{IMITATION_SETUP}`); gymnasium 0.29's v4 env, see its "
                                       "gym_id / env_kwargs / versions"},
        "sb3_missing": sb3_missing,
        "machine_note": MACHINE_NOTE,
        "notes": notes,
    }
    result["targets"] = targets_block(result)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    print(f"\n{args.env}, {args.threads} thread(s), {args.num_envs} envs/process, "
          f"{args.frames_per_batch} steps/batch, {args.epochs} epochs, minibatch {args.minibatch_size}")
    print(f"{'row':<24} {'steps/s':>9} {'vs sb3':>7} {'vs torchrl':>10} {'peak RSS MB':>12} "
          f"{'steps/cpu-s':>12} {'cpu vs sb3':>10}")
    for row in rows + baseline_rows:
        if row["steps_per_s"] is None:
            print(f"{row['name']:<24} {'missing':>9}  ({row.get('missing', '')[:160]})")
            continue
        f = lambda x: f"{x:.2f}" if x is not None else "-"  # noqa: E731
        print(f"{row['name']:<24} {row['steps_per_s']:>9.0f} {f(row['ratio_vs_sb3_ppo']):>7} "
              f"{f(row['ratio_vs_torchrl_ppo']):>10} {row['peak_rss_mb']:>12.0f} {row['steps_per_cpu_s']:>12.0f} "
              f"{f(row['cpu_ratio_vs_sb3_ppo']):>10}")
    print("\nMarkdown (README's Performance section):\n")
    print(markdown_table(rows))
    if any("phase_s_per_iter" in r for r in rows):
        print("\nPer-phase seconds per iteration:\n")
        print(phase_table(rows))
    print(f"wrote {args.out}")


# issue 12's targets, each measured side by side in one run (same env, threads, envs per process)
TARGETS = {"ppoc_k1_vs_sb3_ppo": 1.5, "oirl_k4_full_lookahead_vs_imitation_airl": 2.0,
           "full_lookahead_depth1_over_depth0_time": 1.25, "full_lookahead_peak_rss_mb": 1024}


def _per_round(rows: dict, num: str, den: str) -> list[float]:
    """steps/s of ``num`` over ``den``, round by round (the same host speed within a round)."""
    return [round(a / b, 3) for a, b in zip(rows[num]["rounds_steps_per_s"], rows[den]["rounds_steps_per_s"])]


def targets_block(result: dict, recheck: dict | None = None) -> dict:
    """Issue 12's targets, computed from the rows of a result (and of a focused K=1 re-check): each a median
    over rounds of per-round ratios, with its rounds."""
    rows = {r["name"]: r for r in result["rows"] if r.get("steps_per_s")}
    out: dict = {}

    def ratio_entry(num, den, target, *, lower_is_better=False):
        if num not in rows or den not in rows:
            return None
        per_round = _per_round(rows, num, den)
        if lower_is_better:  # a time ratio: iteration time is 1 / steps-per-second
            per_round = [round(1 / r, 3) for r in per_round]
        med = statistics.median(per_round)
        return {"target": f"{'<=' if lower_is_better else '>='} {target}", "measured": med, "per_round": per_round,
                "met": med <= target if lower_is_better else med >= target}

    def entries(suffix: str) -> dict:
        got: dict = {"ppoc_k1_vs_sb3_ppo": ratio_entry(f"ppoc_k1{suffix}", "sb3_ppo", TARGETS["ppoc_k1_vs_sb3_ppo"]),
                     "oirl_k4_full_lookahead_vs_imitation_airl": ratio_entry(
                         f"oirl_k4_depth1_all_roots{suffix}", "imitation_airl",
                         TARGETS["oirl_k4_full_lookahead_vs_imitation_airl"])}
        depth = ratio_entry(f"oirl_k4_depth1_all_roots{suffix}", f"oirl_k4_depth0{suffix}",
                            TARGETS["full_lookahead_depth1_over_depth0_time"], lower_is_better=True)
        if depth is not None:
            # the floor: the lookahead's env steps alone (restore + physics), added to the depth-0 iteration
            d0 = rows[f"oirl_k4_depth0{suffix}"].get("s_per_iter")
            env_s = rows[f"oirl_k4_depth1_all_roots{suffix}"].get("lookahead_env_s_per_iter")
            if d0 and env_s:
                depth["floor_from_lookahead_env_steps"] = round((d0 + env_s) / d0, 3)
        got["full_lookahead_depth1_over_depth0_time"] = depth
        if f"oirl_k4_depth1_all_roots{suffix}" in rows:
            rss = rows[f"oirl_k4_depth1_all_roots{suffix}"]["peak_rss_mb"]
            got["full_lookahead_peak_rss_mb"] = {
                "target": f"<= {TARGETS['full_lookahead_peak_rss_mb']}", "measured": rss,
                "met": rss <= TARGETS["full_lookahead_peak_rss_mb"],
                "what": "peak RSS of the whole oirl_k4_depth1_all_roots process (training included), an upper "
                        "bound on the lookahead's"}
        return got

    out.update(entries(""))
    if recheck is not None and out["ppoc_k1_vs_sb3_ppo"] is not None:
        rc = {r["name"]: r for r in recheck["rows"] if r.get("steps_per_s")}
        if "ppoc_k1" in rc and "sb3_ppo" in rc:
            per_round = _per_round(rc, "ppoc_k1", "sb3_ppo")
            out["ppoc_k1_vs_sb3_ppo"]["recheck"] = {"measured": statistics.median(per_round),
                                                    "commit": recheck.get("commit"), "per_round": per_round}
    # the same targets with OnPolicyConfig.compile=True (the *_compiled rows), where they were measured
    compiled = {k: v for k, v in entries(COMPILED).items() if v is not None}
    if compiled:
        out["with_compile"] = compiled
    for name, row in (("two_threads_full_lookahead_vs_imitation_airl", "oirl_k4_depth1_all_roots_sim2"),
                      ("two_threads_full_lookahead_vs_imitation_airl_with_compile",
                       "oirl_k4_depth1_all_roots_sim2_compiled")):
        if row in rows and "imitation_airl" in rows:
            out[name] = {"measured": statistics.median(_per_round(rows, row, "imitation_airl")),
                         "per_round": _per_round(rows, row, "imitation_airl"),
                         "note": "not a target: the lookahead's env on 2 simulator threads (both cores)"}
    return out


def annotate(path: str, recheck: str, notes: str) -> None:
    """Add the targets block (and notes) to a written result file."""
    result = json.loads(Path(path).read_text())
    result["targets"] = targets_block(result, json.loads(Path(recheck).read_text()) if recheck else None)
    if notes:
        result["notes"] = list(result.get("notes", [])) + json.loads(Path(notes).read_text())
    result["annotated_by"] = command_line()
    Path(path).write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result["targets"], indent=2))


def external_row_command(row: str, args, out: Path, env: dict) -> tuple[list[str], dict, str | None]:
    """Command and environment of a row that runs in its own venv, or a skip message."""
    script, envs = EXTERNAL_ROWS[row]
    python = Path(os.path.abspath(args.imitation_python))  # not resolve(): a venv's python is a symlink
    if not python.exists():
        shown = python.relative_to(ROOT) if python.is_relative_to(ROOT) else python
        return [], env, (f"no imitation venv at {shown}: create it with "
                         f"`{IMITATION_SETUP}` (or pass --imitation-python)")
    if args.env not in envs:
        return [], env, f"{row} supports --env {', '.join(envs)}, not {args.env}"
    # the other venv must not see this one's packages
    job_env = {k: v for k, v in env.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    cmd = [str(python), str(ROOT / "benchmarks" / script), "--env", args.env, "--seconds", str(args.seconds),
           "--threads", str(args.threads), "--num-envs", str(args.num_envs),
           "--frames-per-batch", str(args.frames_per_batch), "--epochs", str(args.epochs),
           "--minibatch-size", str(args.minibatch_size), "--row-out", str(out)]
    return cmd, job_env, None


def phase_table(rows: list[dict]) -> str:
    """Seconds per iteration by phase, for the rows that record phases (``other`` = the rest of ``total``)."""
    cols = ("collect", "discriminator", "lookahead", "update")
    lines = ["| row | collection | discriminator | lookahead | update | other | total s/iter |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        ph = r.get("phase_s_per_iter")
        if not ph:
            continue
        other = ph["total"] - sum(ph.get(c, 0.0) for c in cols)
        cells = [f"{ph[c]:.3f}" if c in ph else "-" for c in cols]
        lines.append(f"| `{r['name']}` | " + " | ".join(cells) + f" | {other:.3f} | {ph['total']:.3f} |")
    return "\n".join(lines)


def markdown_table(rows: list[dict]) -> str:
    """The README's performance table from the JSON rows."""
    f = lambda x, d=2: "-" if x is None else f"{x:.{d}f}"  # noqa: E731
    lines = ["| row | steps/s | steps/CPU-s | × SB3 PPO | × TorchRL PPO | peak RSS MB |", "|---|---|---|---|---|---|"]
    for r in rows:
        if r["steps_per_s"] is None:
            lines.append(f"| `{r['name']}` | missing | | | | |")
            continue
        lines.append(f"| `{r['name']}` | {r['steps_per_s']:.0f} | {r['steps_per_cpu_s']:.0f} | "
                     f"{f(r['ratio_vs_sb3_ppo'])} | {f(r['ratio_vs_torchrl_ppo'])} | {r['peak_rss_mb']:.0f} |")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
