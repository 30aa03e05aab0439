"""Env steps per second on Ant with random actions: raw MuJoCo vs our TorchRL env vs gymnasium.

Rows:

* ``raw mujoco``: one ``MjData``, ``mj_step(nstep=5)`` in a Python loop (the floor
  for any single-process env, frame_skip 5 like all the others);
* ``raw mujoco + derived``: the same plus the ``mj_forward`` +
  ``mj_rnePostConstraint`` our Ant runs after each step (contact forces for the
  observation/reward);
* ``torchrl_oirl Ant``: ``env.step(td)`` of :class:`~torchrl_oirl.envs.locomotion.AntEnv`
  for ``num_envs`` 1, 8, 32 (steps/s counts every env), with each stepper (``"loop"``,
  ``"batch"`` on one thread);
* ``gymnasium Ant-v5``: ``env.step`` of ``gymnasium.make("Ant-v5")`` (auto-reset
  on termination).

``--compare-steppers`` instead times the env's two steppers side by side (``stepper="loop"``,
the Python loop of ``mj_step``, against ``stepper="batch"``, ``mujoco.batch.Batch``, on 1 and
on ``--threads`` threads), interleaved in turns of 10 steps, ``--repeats`` times, for collection
(``env.step``) and for the lookahead (``reset(set_state=True)`` + ``step`` from stored states),
and reports each repeat's ratio to the loop measured in the same repeat.

Usage::

    .venv/bin/python benchmarks/env_throughput.py --seconds 2
    .venv/bin/python benchmarks/env_throughput.py --compare-steppers --num-envs 8 --repeats 5 \\
        --env Ant --threads 2 --out /tmp/env_throughput_steppers.json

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
from torchrl_oirl.envs import make_env  # noqa: E402
from torchrl_oirl.envs.locomotion import gymnasium_asset  # noqa: E402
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


def _env(name: str, num_envs: int, seed: int, **params):
    if "Ant" in name:
        params.setdefault("terminate_when_unhealthy", False)  # keep stepping, no resets
    return make_env(name, num_envs=num_envs, seed=seed, **params)


def _ours_step(num_envs: int, stepper: str | None = None, sim_threads: int = 1, name: str = "Ant"):
    """A closure doing one ``env.step`` of all rows."""
    env = _env(name, num_envs, 0, stepper=stepper, sim_threads=sim_threads)
    nu = env.action_spec.shape[-1]
    td = env.reset()
    gen = torch.Generator().manual_seed(0)
    actions = [torch.rand(num_envs, nu, generator=gen) * 2 - 1 for _ in range(100)]
    i = 0

    def step():
        nonlocal i
        td.set("action", actions[i % 100])
        i += 1
        env.step(td)

    return step


def _lookahead_step(num_envs: int, stepper: str, sim_threads: int = 1, name: str = "Ant"):
    """A closure doing one lookahead level: restore stored states, step them once."""
    source = make_env(name, num_envs=num_envs, seed=1, stepper="loop")
    nu = source.action_spec.shape[-1]
    td = source.reset()
    gen = torch.Generator().manual_seed(1)
    states = []
    for _ in range(20):  # stored states from a short random trajectory
        td = source.step(td.set("action", torch.rand(num_envs, nu, generator=gen) * 2 - 1))["next"].clone()
        states.append(td.select("sim_state", "step_count"))
    actions = [torch.rand(num_envs, nu, generator=gen) * 2 - 1 for _ in range(20)]
    env = _env(name, num_envs, 0, stepper=stepper, sim_threads=sim_threads)
    i = 0

    def step():
        nonlocal i
        restored = env.reset(states[i % 20].clone(), set_state=True)
        env.step(restored.set("action", actions[i % 20]))
        i += 1

    return step


def bench_ours(seconds: float, num_envs: int, stepper: str | None = None, sim_threads: int = 1) -> float:
    return _timed(_ours_step(num_envs, stepper, sim_threads), seconds, batch=num_envs)


def _interleaved(steps: dict, seconds: float, batch: int, chunk: int = 10) -> dict:
    """Env steps/s of each closure, run in turns of ``chunk`` calls (rotating who goes first) for
    about ``seconds`` each, so that the host's load drifts alike over all of them."""
    for step in steps.values():
        for _ in range(20):
            step()
    spent = dict.fromkeys(steps, 0.0)
    calls, order = 0, list(steps)
    while min(spent.values()) < seconds:
        for key in order:
            start = time.perf_counter()
            for _ in range(chunk):
                steps[key]()
            spent[key] += time.perf_counter() - start
        calls += chunk
        order = order[1:] + order[:1]
    return {key: calls * batch / t for key, t in spent.items()}


def compare_steppers(seconds: float, num_envs: int, threads: int, repeats: int, name: str) -> list[dict]:
    """Loop vs batch stepper (1 and ``threads`` threads), interleaved in chunks of 10 steps."""
    configs = [("loop", 1), ("batch", 1)] + ([("batch", threads)] if threads != 1 else [])
    rows = []
    for task, make in (("env.step", _ours_step), ("lookahead reset(set_state)+step", _lookahead_step)):
        steps = {config: make(num_envs, *config, name=name) for config in configs}
        rates = {config: [] for config in configs}
        for _ in range(repeats):
            for config, rate in _interleaved(steps, seconds, num_envs).items():
                rates[config].append(rate)
        for (stepper, n_threads), values in rates.items():
            ratios = [v / loop for v, loop in zip(values, rates[("loop", 1)])]
            rows.append({"env": name, "task": task, "stepper": stepper, "sim_threads": n_threads,
                         "num_envs": num_envs, "env_steps_per_s": [round(v, 1) for v in values],
                         "ratio_to_loop_per_repeat": [round(r, 3) for r in ratios],
                         "ratio_to_loop_median": round(float(np.median(ratios)), 3)})
    return rows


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
    parser.add_argument("--compare-steppers", action="store_true",
                        help="time stepper='loop' vs 'batch' side by side (first --num-envs only)")
    parser.add_argument("--threads", type=int, default=2, help="sim_threads of the extra batch row")
    parser.add_argument("--repeats", type=int, default=5, help="interleaved repeats (--compare-steppers)")
    parser.add_argument("--env", default="Ant", help="make_env name (--compare-steppers)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    machine = {"platform": platform.platform(), "cpus": os.cpu_count(),
               "python": platform.python_version(), "mujoco": mujoco.__version__,
               "torch": torch.__version__, "gymnasium": gymnasium.__version__}
    if args.compare_steppers:
        rows = compare_steppers(args.seconds, args.num_envs[0], args.threads, args.repeats, args.env)
        print(f"{args.env}, random actions, frame_skip {FRAME_SKIP}, num_envs {args.num_envs[0]}, "
              f"{args.seconds:g} s per stepper and repeat, {args.repeats} interleaved repeats")
        print(f"{'task':<34} {'stepper':<8} {'threads':>7} {'median ratio':>12}  per repeat")
        for r in rows:
            print(f"{r['task']:<34} {r['stepper']:<8} {r['sim_threads']:>7} "
                  f"{r['ratio_to_loop_median']:>12.3f}  {r['ratio_to_loop_per_repeat']}")
        result = {"command": " ".join([os.path.relpath(sys.executable), *sys.argv]),
                  "git_rev": git_commit(mark_dirty=False), "machine": machine,
                  "load_average_at_end": os.getloadavg(),
                  "env": f"{args.env} (make_env), random actions",
                  "seconds_per_stepper_and_repeat": args.seconds, "repeats": args.repeats, "rows": rows}
        _write(result, args.out)
        return

    rows = [
        ("raw mujoco mj_step", 1, bench_raw(args.seconds, derived=False)),
        ("raw mujoco mj_step + mj_forward + rnePostConstraint", 1,
         bench_raw(args.seconds, derived=True)),
    ]
    rows += [("torchrl_oirl AntEnv env.step", n, bench_ours(args.seconds, n, stepper="loop"))
             for n in args.num_envs]
    rows += [("torchrl_oirl AntEnv env.step, stepper=batch", n, bench_ours(args.seconds, n, stepper="batch"))
             for n in args.num_envs]
    rows.append(("gymnasium Ant-v5 env.step", 1, bench_gymnasium(args.seconds)))

    raw = rows[0][2]
    print(f"Ant, random actions, frame_skip {FRAME_SKIP}, {args.seconds:g} s per row")
    print(f"{'backend':<55} {'num_envs':>8} {'env steps/s':>12} {'vs raw':>7}")
    for name, n, rate in rows:
        print(f"{name:<55} {n:>8} {rate:>12.0f} {rate / raw:>7.2f}")

    result = {
        "command": " ".join([os.path.relpath(sys.executable), *sys.argv]),
        "git_rev": git_commit(mark_dirty=False),
        "machine": machine,
        "env": "Ant (gymnasium ant.xml), random actions, frame_skip 5",
        "seconds_per_row": args.seconds,
        "rows": [{"backend": name, "num_envs": n, "env_steps_per_s": round(rate, 1),
                  "relative_to_raw": round(rate / raw, 3)} for name, n, rate in rows],
    }
    _write(result, args.out)


def _write(result: dict, out: str) -> None:
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    with open(out, "w") as f:
        json.dump(result, f, indent=2)
    print(f"wrote {os.path.normpath(out)}")


if __name__ == "__main__":
    main()
