"""Evaluation episodes with a deterministic (or stochastic) policy over options."""
from __future__ import annotations

import torch
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

__all__ = ["evaluate_policy"]


@torch.no_grad()
def evaluate_policy(
    env: EnvBase,
    policy,
    num_episodes: int,
    *,
    deterministic: bool = True,
    max_steps: int = 100_000,
    return_options: bool = False,
) -> dict[str, torch.Tensor]:
    """Run ``num_episodes`` complete episodes on the (batched) ``env``.

    Returns per-episode ``returns`` and ``lengths`` (the first ``num_episodes`` that
    finish). With ``return_options=True`` also the option trace of env 0's first
    episode (for option-usage plots).
    """
    if num_episodes < 1:
        raise ValueError(f"num_episodes must be >= 1, got {num_episodes}.")
    n = env.batch_size.numel() if len(env.batch_size) else 1
    returns, lengths, trace = [], [], []
    etype = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
    with set_exploration_type(etype):
        td = env.reset()
        ep_ret = torch.zeros(n)
        ep_len = torch.zeros(n, dtype=torch.long)
        trace_open = return_options
        for _ in range(max_steps):
            td = policy(td)
            if trace_open and "option" in td.keys():
                trace.append(int(td["option"].reshape(-1)[0]))
            # TorchRL's step → reset-where-done; ``td_next`` is the root of the next step
            td, td_next = env.step_and_maybe_reset(td)
            nxt = td["next"]
            ep_ret += nxt["reward"].reshape(n).float().cpu()
            ep_len += 1
            done = nxt["done"].reshape(n).cpu()
            if done.any():
                for i in done.nonzero().flatten().tolist():
                    returns.append(float(ep_ret[i]))
                    lengths.append(int(ep_len[i]))
                    if i == 0:
                        trace_open = False
                ep_ret[done] = 0
                ep_len[done] = 0
                if len(returns) >= num_episodes:
                    break
            td = td_next
    out = {
        "returns": torch.tensor(returns[:num_episodes]),
        "lengths": torch.tensor(lengths[:num_episodes]),
    }
    if return_options:
        out["option_trace"] = torch.tensor(trace, dtype=torch.long)
    return out
