"""Env steps per second on Ant with random actions: raw MuJoCo vs our TorchRL env vs gymnasium.

Rows:

* ``raw mujoco``: one ``MjData``, ``mj_step(nstep=5)`` in a Python loop (the floor
  for any single-process env, frame_skip 5 like all the others);
* ``raw mujoco + derived``: the same plus the ``mj_forward`` +
  ``mj_rnePostConstraint`` our Ant runs after each step (contact forces for the
  observation/reward);
* ``torchrl_oirl Ant``: ``env.step(td)`` of :class:`~torchrl_oirl.envs.locomotion.AntEnv`
  for ``num_envs`` 1, 8, 32 (steps/s counts every env);
* ``gymnasium Ant-v5``: ``env.step`` of ``gymnasium.make("Ant-v5")`` (auto-reset
  on termination).

Usage::

    .venv/bin/python benchmarks/env_throughput.py --seconds 2

Writes ``results/env_throughput.json`` (command, git revision, machine, rows).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import gymnasium
import mujoco
import numpy as np
import torch

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
from torchrl_oirl.envs.locomotion import AntEnv, gymnasium_asset  # noqa: E402
from torchrl_oirl.provenance import git_commit  # noqa: E402

FRAME_SKIP = 5


def _timed(step, seconds: float, batch: int = 1) -> float:
    """Run ``step()`` for about ``seconds`` (after a short warm-up); env steps per second."""
    for _ in range(20):
        step()
    n, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds:
        for _ in range(10):
            step()
        n += 10
    return n * batch / elapsed


def bench_raw(seconds: float, derived: bool) -> float:
    model = mujoco.MjModel.from_xml_path(gymnasium_asset("ant.xml"))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(1000, model.nu))
    i = 0

    def step():
        nonlocal i
        data.ctrl[:] = actions[i % 1000]
        i += 1
        mujoco.mj_step(model, data, FRAME_SKIP)
        if derived:
            mujoco.mj_forward(model, data)
            mujoco.mj_rnePostConstraint(model, data)
        if data.qpos[2] < 0.2 or data.qpos[2] > 1.0:  # keep it on its feet
            mujoco.mj_resetData(model, data)

    return _timed(step, seconds)


def bench_ours(seconds: float, num_envs: int) -> float:
    env = AntEnv(num_envs=num_envs, seed=0, terminate_when_unhealthy=False)
    td = env.reset()
    gen = torch.Generator().manual_seed(0)
    actions = [torch.rand(num_envs, 8, generator=gen) * 2 - 1 for _ in range(100)]
    i = 0

    def step():
        nonlocal i
        td.set("action", actions[i % 100])
        i += 1
        env.step(td)

    return _timed(step, seconds, batch=num_envs)


def bench_gymnasium(seconds: float) -> float:
    env = gymnasium.make("Ant-v5")
    env.reset(seed=0)
    env.action_space.seed(0)

    def step():
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()

    return _timed(step, seconds)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="time per measurement")
    parser.add_argument("--num-envs", type=int, nargs="+", default=[1, 8, 32])
    parser.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "..",
                                                      "results", "env_throughput.json"))
    args = parser.parse_args()
    torch.set_num_threads(1)

    rows = [
        ("raw mujoco mj_step", 1, bench_raw(args.seconds, derived=False)),
        ("raw mujoco mj_step + mj_forward + rnePostConstraint", 1,
         bench_raw(args.seconds, derived=True)),
    ]
    rows += [("torchrl_oirl AntEnv env.step", n, bench_ours(args.seconds, n)) for n in args.num_envs]
    rows.append(("gymnasium Ant-v5 env.step", 1, bench_gymnasium(args.seconds)))

    raw = rows[0][2]
    print(f"Ant, random actions, frame_skip {FRAME_SKIP}, {args.seconds:g} s per row")
    print(f"{'backend':<55} {'num_envs':>8} {'env steps/s':>12} {'vs raw':>7}")
    for name, n, rate in rows:
        print(f"{name:<55} {n:>8} {rate:>12.0f} {rate / raw:>7.2f}")

    result = {
        "command": " ".join([os.path.relpath(sys.executable), *sys.argv]),
        "git_rev": git_commit(mark_dirty=False),
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                    "python": platform.python_version(), "mujoco": mujoco.__version__,
                    "torch": torch.__version__, "gymnasium": gymnasium.__version__},
        "env": "Ant (gymnasium ant.xml), random actions, frame_skip 5",
        "seconds_per_row": args.seconds,
        "rows": [{"backend": name, "num_envs": n, "env_steps_per_s": round(rate, 1),
                  "relative_to_raw": round(rate / raw, 3)} for name, n, rate in rows],
    }
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(result, f, indent=2)
    print(f"wrote {os.path.normpath(args.out)}")


if __name__ == "__main__":
    main()
