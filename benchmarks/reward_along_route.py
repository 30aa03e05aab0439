"""The learned reward along the expert's route: where on Ant-Maze / Ant-Push does a run's discriminator pay?

A learner whose episodes stop short of the goal (their route progress, ``results/RESULTS.md``) stops either because
its learned reward stops rising there — the reward's shape — or despite a reward that keeps rising — the policy's
search. This rebuilds an oIRL/AIRL run of the paper-table plan from its checkpoint (finished or in progress; nothing
is trained), bins states by their route progress (:meth:`~torchrl_oirl.experts.waypoint.WaypointPlanner.progress`:
0 at the start, 1 at the goal's centre) and reports per bin, on the expert's demonstrations (the 50 episodes the run
learns from) and on the learner's own deterministic evaluation episodes on its source: how many states fall there,
the mean of each head's disentangled reward ``g(s)``, of the potential ``h(s)``, and on the demonstrations of
``f = g + γh(s') − h(s)`` (the expert's transitions):

    .venv/bin/python benchmarks/reward_along_route.py \\
        --run hierarchical-AIRL-AntMaze-fixed_horizon-bound0.5-s0-f1024000 --run-dir runs/paper_tables \\
        --out results/hierarchical_diagnostics/reward_along_route_AIRL_AntMaze_s0.json

Without ``--run-dir`` a finished run is loaded from its bundled policy and learned reward
(``torchrl_oirl/paper_policies/<source>/``).

**Where or how?** ``g(s)`` reads the whole state: the torso's (x, y) — where on the route the Ant is — and the rest
(its posture and velocities — how it walks; on Ant-Push also the block). The same states are scored again with
only their torso moved to each bin's point on the route (:meth:`~torchrl_oirl.experts.waypoint.WaypointPlanner.point_at`),
a partial-dependence split of ``g``: ``g_by_position`` (per bin: the mean over all of a side's states with their torso
put there — what the position alone pays along the route) and ``g_by_rest`` (per bin: the mean over every position of
that bin's states — what the rest of those states pays); ``spread`` compares how far each varies along the route
(max − min over bins, per head) with the binned ``g`` itself. A reward that leads along the route rises in
``g_by_position``; one that pays for the expert's gait varies in ``g_by_rest``. On Ant-Push the rest holds the block's
(x, y) too: ``g_block_at_start`` (per bin: the mean ``g`` of that bin's states with the block put back where it starts)
says how much of it the pushed block pays.

**Does ``g`` follow where the learner is?** A discriminator trained to its optimum against a fixed policy pays
``log p_E(s) / p_π(s)`` (up to the shaping): more where the expert is more often than the learner. ``occupancy``
compares, per bin, the log ratio of the expert's share of states to the learner's — on its *sampled* episodes at its
training envs' rule (``fixed_horizon``), the states the discriminator was trained against, not the deterministic
evaluation's — with what the position alone pays (``g_by_position``) and with the binned ``g`` on the expert's states:
Spearman's rank correlation over the bins both sides visit, per head. High: the reward's shape along the route is
where the learner has not been (it moves as the learner does); near 0 or negative: it is not. Correlating over the
bins both visit leaves out the stretch only the expert reaches, past the learner's frontier, where the ratio is
highest; ``occupancy.smoothed`` adds one state to every bin of both sides first and correlates over every bin the
expert visits. ``learner_frontier_bin`` (the last bin with ≥ 1 % of the sampled learner's states) and
``g_by_position_lowest_bin`` (per head) say where the position part is lowest against how far the learner gets. ``learner_sampled``
holds those sampled states' binned ``g``, their position split and on Ant-Push ``g_block_at_start``, as the other sides.

Writes the JSON (``--out``) and a plot beside it (``.png``: ``g`` per head against route progress, both sides, with
``g_by_position``, and the learner's share of states per bin).
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

import torch
from _common import command_line, emit, git_head, set_threads
from paper_tables import add_learner_arguments, learner_run, load_learner, run_demonstrations

from torchrl_oirl.experts.waypoint import (MAZE_TORSO_XY, PUSH_BLOCK_XY, WaypointPlanner, maze_observation_parts,
                                          maze_task)
from torchrl_oirl.runs.common import learner_env_params, make_training_env
from torchrl_oirl.trainers import evaluate_policy


def binned(progress: torch.Tensor, values: dict[str, torch.Tensor], edges: torch.Tensor) -> dict[str, list]:
    """Per bin of ``edges`` (progress in [edges[i], edges[i+1]), the last bin closed): the state count and the mean of
    each ``values[name]`` (``[N]`` or ``[N, K]``; ``None`` where a bin is empty)."""
    index = torch.bucketize(progress.clamp(0.0, 1.0), edges[1:-1], right=True)
    out: dict[str, list] = {"count": [int((index == b).sum()) for b in range(len(edges) - 1)]}
    for name, v in values.items():
        out[name] = [v[index == b].double().mean(0).tolist() if bool((index == b).any()) else None
                     for b in range(len(edges) - 1)]
    return out


def route_progress(observation: torch.Tensor, task: str, planner: WaypointPlanner) -> torch.Tensor:
    torso, _, block = maze_observation_parts(observation, task)
    return planner.progress(torso.double(), None if block is None else block.double())


def position_split(score, observation: torch.Tensor, progress: torch.Tensor, planner: WaypointPlanner,
                   edges: torch.Tensor) -> dict[str, list]:
    """The partial-dependence split of ``score(observation)`` (``[N]`` or ``[N, K]``) over the bins of ``edges``: each
    state scored with its torso moved to every bin's midpoint on the route. ``g_by_position[b]``: the mean over all
    states with the torso at bin ``b``'s point; ``g_by_rest[b]``: the mean over all points of the states whose own
    ``progress`` falls in bin ``b`` (``None`` where none does)."""
    points = planner.point_at((edges[1:] + edges[:-1]) / 2)  # [B, 2]
    moved = []
    for point in points:
        obs = observation.clone()
        obs[..., MAZE_TORSO_XY] = point.to(obs.dtype)
        moved.append(score(obs).double())
    grid = torch.stack(moved, 1)  # [N, B(, K)]: state n with its torso at bin b's point
    return {"g_by_position": grid.mean(0).tolist(), "g_by_rest": binned(progress, {"g": grid.mean(1)}, edges)["g"]}


def block_at_start(observation: torch.Tensor, planner: WaypointPlanner) -> torch.Tensor:
    """Ant-Push observations (a copy) with the block back at its start cell, the rest of each state as it was."""
    obs = observation.clone()
    obs[..., PUSH_BLOCK_XY] = torch.as_tensor(planner.block_start, dtype=obs.dtype)
    return obs


def spread(values: list) -> list[float] | None:
    """max − min over the bins that have a value, per head (``None`` when no bin has one)."""
    present = torch.tensor([v for v in values if v is not None], dtype=torch.float64)
    if not len(present):
        return None
    present = present.reshape(len(present), -1)
    return (present.max(0).values - present.min(0).values).tolist()


def occupancy_log_ratio(expert_count: list[int], learner_count: list[int], pseudo_count: float = 0.0
                        ) -> list[float | None]:
    """Per bin ``log(expert's share of its states / learner's share of its)``; ``None`` where either side has none.

    With ``pseudo_count`` > 0 every bin's count is raised by it first (additive smoothing), so the bins only the
    expert visits count too — as the highest ratios, which is what they are — and only bins the expert never
    visits stay ``None``: without it the comparison leaves out exactly the stretch past the learner's frontier."""
    if pseudo_count < 0:
        raise ValueError(f"pseudo_count must be >= 0, got {pseudo_count}.")
    bins = len(expert_count)
    e_total, l_total = sum(expert_count) + pseudo_count * bins, sum(learner_count) + pseudo_count * bins
    return [math.log(((e + pseudo_count) / e_total) / ((n + pseudo_count) / l_total))
            if e and (n or pseudo_count) else None for e, n in zip(expert_count, learner_count)]


def frontier_bin(count: list[int], share: float = 0.01) -> int | None:
    """The last bin holding at least ``share`` of a side's states — how far along the route it gets as a rule
    (a few stray states further on do not move it); ``None`` for a side with no states."""
    total = sum(count)
    held = [b for b, n in enumerate(count) if total and n >= share * total]
    return held[-1] if held else None


def lowest_bin(values: list) -> list[int | None]:
    """Per head, the bin where ``values`` (per bin: a number or one per head; ``None`` for none) is lowest."""
    present = [(b, v if isinstance(v, list) else [v]) for b, v in enumerate(values) if v is not None]
    if not present:
        return [None]
    return [min(present, key=lambda bv: bv[1][k])[0] for k in range(len(present[0][1]))]


def ranks(x: torch.Tensor) -> torch.Tensor:
    """The ranks of ``x`` (0-based), ties given their mean rank — what Spearman's correlation correlates."""
    out = torch.empty_like(x)
    out[x.argsort()] = torch.arange(len(x), dtype=x.dtype)
    for value in x.unique():
        out[x == value] = out[x == value].mean()
    return out


def rank_correlation(ratio: list[float | None], values: list) -> list[float | None]:
    """Spearman's rank correlation of ``ratio`` with ``values`` (per bin: a number or one per head) over the bins
    where both are present, per head; ``None`` for a head with fewer than 3 such bins or no variation."""
    pairs = [(r, v if isinstance(v, list) else [v]) for r, v in zip(ratio, values) if r is not None and v is not None]
    if not pairs:
        return [None]
    heads = len(pairs[0][1])
    if len(pairs) < 3:
        return [None] * heads
    ratio_ranks = ranks(torch.tensor([r for r, _ in pairs], dtype=torch.float64))
    out = []
    for k in range(heads):
        head_ranks = ranks(torch.tensor([v[k] for _, v in pairs], dtype=torch.float64))
        rho = float(torch.corrcoef(torch.stack([ratio_ranks, head_ranks]))[0, 1])
        out.append(None if math.isnan(rho) else round(rho, 3))
    return out


def learner_episodes(run: dict, actor, episodes: int, *, seed: int, deterministic: bool, **env_params) -> dict:
    """``evaluate_policy``'s result (with the observations, ``key_traces``) for ``episodes`` of ``actor`` on the run's
    source (``env_params``: :func:`make_training_env`'s, e.g. the training envs' rule), env and policy seeded with
    ``seed`` in a forked RNG: the caller's random stream is left as it was."""
    env = make_training_env(run["source"], actor.num_options, num_envs=min(episodes, 10), seed=seed, **env_params)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        res = evaluate_policy(env, actor, episodes, deterministic=deterministic, trace_key="observation")
    env.close()
    return res


def plot(path: Path, edges: torch.Tensor, result: dict, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mids = ((edges[1:] + edges[:-1]) / 2).tolist()
    fig, (ax, share) = plt.subplots(2, 1, figsize=(7, 6), sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    for side, style in (("expert", "-"), ("learner", "--")):
        g = result[side]["g"]
        for k in range(result["num_options"]):
            pts = [(m, v[k]) for m, v in zip(mids, g) if v is not None]
            if pts:
                ax.plot(*zip(*pts), style, color=f"C{k}", marker="o", ms=3, label=f"g, head {k}, {side}'s states")
            if side == "expert":  # what the torso's position alone pays, over the expert's states
                ax.plot(mids, [v[k] for v in result[side]["g_by_position"]], ":", color=f"C{k}",
                        label=f"g by position alone, head {k}, expert's states")
        total = max(sum(result[side]["count"]), 1)
        share.plot(mids, [c / total for c in result[side]["count"]], style, label=side)
    sampled = result["learner_sampled"]["count"]  # the states the discriminator was trained against
    share.plot(mids, [c / max(sum(sampled), 1) for c in sampled], ":", label="learner, sampled (training envs)")
    ax.set_ylabel("mean g(s)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7)
    share.set_ylabel("share of states")
    share.set_xlabel("route progress (0 start, 1 goal's centre)")
    share.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


@torch.no_grad()
def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_learner_arguments(p, "an Ant-Maze / Ant-Push learner")
    p.add_argument("--bins", type=int, default=20)
    p.add_argument("--episodes", type=int, default=10, help="the learner's evaluation episodes on its source")
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    run, where = learner_run(args.run, args.run_dir, mazes_only=True)
    if args.bins < 1 or args.episodes < 1:
        raise SystemExit("--bins and --episodes must be positive.")
    set_threads(1)
    task = maze_task(run["source"])
    planner = WaypointPlanner(task)
    demos = run_demonstrations(run)
    learner = load_learner(run, where, demos)
    disc, actor = learner["discriminator"], learner["actor"]
    if list(disc.in_keys) != ["observation"]:
        raise SystemExit(f"The run's discriminator reads {disc.in_keys}; this measures discriminators of 'observation'.")
    edges = torch.linspace(0.0, 1.0, args.bins + 1, dtype=torch.float64)

    def side(states: torch.Tensor, with_block: bool, **values: torch.Tensor) -> dict:
        """One side's states binned by route progress: ``g`` (and ``values``) per bin, the position split and, on
        Ant-Push with ``with_block``, ``g`` with the block put back at its start."""
        progress = route_progress(states, task, planner)
        out = binned(progress, {"g": disc.reward(states), **values}, edges)
        out.update(position_split(disc.reward, states, progress, planner, edges))
        if with_block and task == "AntPush":
            out["g_block_at_start"] = binned(progress, {"g": disc.reward(block_at_start(states, planner))}, edges)["g"]
        return out

    obs, next_obs = demos.get("observation"), demos.get(("next", "observation"))
    expert = side(obs, True, h=disc.potential(obs),
                  f=disc.f(obs, demos.get("action"), next_obs, demos.get(("next", "terminated"))))

    # the record's evaluation: deterministic, its seed, the task's own rule
    res = learner_episodes(run, actor, args.episodes, seed=1000 + run["seed"], deterministic=True)
    states = torch.cat(res["key_traces"])
    own = side(states, False, h=disc.potential(states))
    final = torch.stack([route_progress(t[-1:], task, planner)[0] for t in res["key_traces"]])

    # the learner as the discriminator saw it: sampled actions, on the training envs' rule (fixed_horizon); on
    # Ant-Push, does it pay for where it left the block?
    res_sampled = learner_episodes(run, actor, args.episodes, seed=2000 + run["seed"], deterministic=False,
                                   **learner_env_params(run["source"], run.get("fixed_horizon", False)))
    sampled = side(torch.cat(res_sampled["key_traces"]), True)

    def occupancy(pseudo_count: float) -> dict:
        """The per-bin log ratio of the expert's share to the sampled learner's, and its rank correlations."""
        ratio = occupancy_log_ratio(expert["count"], sampled["count"], pseudo_count)
        return {"log_ratio": ratio, "vs_g_by_position": rank_correlation(ratio, expert["g_by_position"]),
                "vs_expert_g": rank_correlation(ratio, expert["g"]), "bins": sum(r is not None for r in ratio)}

    out = {"command": command_line(), "commit": git_head(), "run": args.run, "frames_done": learner["frames"],
           "loaded_from": learner["loaded_from"], "num_options": actor.num_options, "bin_edges": edges.tolist(),
           "expert": expert,
           "learner": {**own, "episodes": args.episodes, "return_mean": float(res["returns"].mean()),
                       "last_state_progress": [round(float(v), 3) for v in final]},
           "learner_sampled": {**sampled, "episodes": args.episodes, "fixed_horizon": run.get("fixed_horizon", False)},
           "occupancy": {**occupancy(0.0), "smoothed": {"pseudo_count": 1.0, **occupancy(1.0)},
                         "learner_frontier_bin": frontier_bin(sampled["count"]),
                         "g_by_position_lowest_bin": lowest_bin(expert["g_by_position"])},
           "spread": {side: {name: spread(part[name]) for name in ("g", "g_by_position", "g_by_rest")}
                      for side, part in (("expert", expert), ("learner", own), ("learner_sampled", sampled))}}
    emit(out, args.out)
    if args.out:
        plot(args.out.with_suffix(".png"), edges, out,
             f"{args.run}\nat {learner['frames']} steps: the learned reward along the route")
    return out


if __name__ == "__main__":
    main()
