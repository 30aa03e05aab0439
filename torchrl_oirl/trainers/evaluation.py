"""Evaluation episodes with a deterministic (or stochastic) policy over options.

Unbiased by construction: ``num_episodes`` are split into per-env quotas before the run, each
env counts only its first ``quota`` episodes (each starting at a reset), and the run ends when
every env has filled its quota. Keeping "the first N episodes to finish" instead would
over-count short episodes (an Ant that falls at step 30 finishes before a healthy one does).
"""
from __future__ import annotations

from typing import NamedTuple

import torch
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

__all__ = ["evaluate_policy", "episode_quotas", "option_usage_stats"]


class _Episode(NamedTuple):
    """One finished evaluation episode."""

    ret: float
    length: int
    options: list[int]  # the option at each step (empty without ``return_options``)
    trace: list[torch.Tensor]  # ``trace_key``'s value at each step (empty without it)
    final: torch.Tensor | None  # ``td["next", final_key]`` at the last step


def episode_quotas(num_episodes: int, num_envs: int) -> list[int]:
    """Episodes each env runs so that they add up to ``num_episodes`` (the first ``num_episodes % num_envs``
    envs run one more)."""
    if num_episodes < 1:
        raise ValueError(f"num_episodes must be >= 1, got {num_episodes}.")
    base, extra = divmod(num_episodes, num_envs)
    return [base + (i < extra) for i in range(num_envs)]


def option_usage_stats(traces: list[list[int]], num_options: int,
                       betas: list[float] | None = None) -> dict[str, float | list[float]]:
    """What a reader needs to see whether options did anything, from per-episode option traces.

    Returns ``option_share`` (fraction of all steps per option), ``option_entropy`` (entropy of that
    share, nats; 0 = one option only), ``switches_per_episode``, ``option_duration`` (mean steps an
    option stays active) and ``termination_prob`` (mean β over the steps that could terminate,
    when ``betas`` are given).
    """
    counts = torch.zeros(num_options, dtype=torch.float64)
    switches = segments = steps = 0
    for trace in traces:
        if not trace:
            continue
        t = torch.as_tensor(trace, dtype=torch.long)
        counts += torch.bincount(t, minlength=num_options)[:num_options].double()
        changes = int((t[1:] != t[:-1]).sum())
        switches += changes
        segments += changes + 1
        steps += len(trace)
    share = counts / counts.sum().clamp_min(1)
    p = share[share > 0]
    out: dict[str, float | list[float]] = {
        "option_share": share.tolist(),
        "option_entropy": float(-(p * p.log()).sum()),
        "switches_per_episode": switches / max(len(traces), 1),
        "option_duration": steps / max(segments, 1),
    }
    if betas:
        out["termination_prob"] = float(sum(betas) / len(betas))
    return out


@torch.no_grad()
def evaluate_policy(
    env: EnvBase,
    policy,
    num_episodes: int,
    *,
    deterministic: bool = True,
    max_steps: int = 100_000,
    return_options: bool = False,
    trace_key=None,
    final_key=None,
) -> dict:
    """Run ``num_episodes`` complete, independent episodes on the (batched) ``env``.

    Env ``i`` runs its quota (:func:`episode_quotas`) of episodes, each from a reset, and what it
    runs beyond its quota is ignored, so the mean of ``returns`` is the plain mean over
    ``num_episodes`` episodes whatever their lengths. Episodes are ordered by env, then by time.

    Returns ``returns`` (float) and ``lengths`` (long), each ``[num_episodes]``. With
    ``return_options=True`` and a policy that writes options (an
    :class:`~torchrl_oirl.modules.OptionActor`) also ``option_traces`` (the option at every step of
    every episode, a list of lists) and the statistics of :func:`option_usage_stats` under ``options``.
    With ``trace_key`` (e.g. MiniGrid's ``"sim_state"``) also ``key_traces``: that entry of the root
    tensordict at every step of every episode, one ``[T, ...]`` tensor per episode (aligned with the
    option traces). With ``final_key`` also ``finals``: ``td["next", final_key]`` at each episode's last
    step (e.g. the simulator state an env's own success test reads), stacked ``[num_episodes, ...]``.

    Raises:
        RuntimeError: when ``max_steps`` batched steps end before every quota is filled (an env
            whose episodes never end, e.g. a truncation horizon above ``max_steps``).
    """
    n = env.batch_size.numel() if len(env.batch_size) else 1
    quota = torch.tensor(episode_quotas(num_episodes, n))
    keys = getattr(policy, "keys", None)
    option_key = getattr(keys, "option", "option")
    beta_key = getattr(keys, "termination_prob", "termination_prob")
    init_key = getattr(keys, "is_init", "is_init")
    finished = torch.zeros(n, dtype=torch.long)
    per_env: list[list[_Episode]] = [[] for _ in range(n)]
    ep_ret = torch.zeros(n, dtype=torch.float64)
    ep_len = torch.zeros(n, dtype=torch.long)
    traces: list[list[int]] = [[] for _ in range(n)]
    key_traces: list[list[torch.Tensor]] = [[] for _ in range(n)]
    betas: list[float] = []
    etype = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
    with set_exploration_type(etype):
        td = env.reset()
        for _ in range(max_steps):
            td = policy(td)
            counting = finished < quota
            if trace_key is not None:
                value = td.get(trace_key)
                value = value.reshape(n, *value.shape[len(env.batch_size):]).cpu()
                for i in counting.nonzero().flatten().tolist():
                    key_traces[i].append(value[i])
            if return_options and option_key in td.keys(True):
                options = td.get(option_key).reshape(n).tolist()
                for i in counting.nonzero().flatten().tolist():
                    traces[i].append(int(options[i]))
                beta = td.get(beta_key, None)
                init = td.get(init_key, None)
                if beta is not None:
                    can_end = counting if init is None else counting & ~init.reshape(n).cpu()
                    betas.extend(beta.reshape(n)[can_end].double().tolist())
            # TorchRL's step → reset-where-done; ``td_next`` is the root of the next step
            td, td_next = env.step_and_maybe_reset(td)
            nxt = td.get("next")
            ep_ret += nxt.get("reward").reshape(n).double().cpu()
            ep_len += 1
            done = nxt.get("done").reshape(n).cpu()
            ended = (done & counting).nonzero().flatten().tolist()
            if final_key is not None and ended:  # [n, ...] as the traces: an unbatched env's has no env dimension
                finals = nxt.get(final_key)
                finals = finals.reshape(n, *finals.shape[len(env.batch_size):]).cpu()
            for i in ended:
                final = finals[i] if final_key is not None else None
                per_env[i].append(_Episode(float(ep_ret[i]), int(ep_len[i]), traces[i], key_traces[i], final))
                finished[i] += 1
            for i in done.nonzero().flatten().tolist():
                traces[i] = []
                key_traces[i] = []
            ep_ret[done] = 0
            ep_len[done] = 0
            if bool((finished >= quota).all()):
                break
            td = td_next
        else:
            raise RuntimeError(
                f"evaluate_policy: {int(finished.sum())} of {num_episodes} episodes ended within max_steps="
                f"{max_steps} batched steps; raise max_steps above the env's episode horizon."
            )
    episodes = [ep for runs in per_env for ep in runs]
    out: dict = {
        "returns": torch.tensor([ep.ret for ep in episodes], dtype=torch.float32),
        "lengths": torch.tensor([ep.length for ep in episodes], dtype=torch.long),
    }
    if trace_key is not None:
        out["key_traces"] = [torch.stack(ep.trace) for ep in episodes]
    if final_key is not None:
        out["finals"] = torch.stack([ep.final for ep in episodes])
    if return_options:
        option_traces = [ep.options for ep in episodes]
        out["option_traces"] = option_traces
        num_options = int(getattr(policy, "num_options", 1))
        out["options"] = option_usage_stats(option_traces, num_options, betas)
    return out
