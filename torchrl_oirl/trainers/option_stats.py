"""Is the policy over options using its options? Figures from one collected batch.

Logged by the trainer every iteration (``options/*``), so a collapse onto one option shows up in the
first iterations instead of in the final table.
"""
from __future__ import annotations

import torch
from tensordict import TensorDictBase

from torchrl_oirl.modules.keys import OptionKeys

__all__ = ["option_batch_stats", "switch_proximity", "option_cell_counts"]


@torch.no_grad()
def option_batch_stats(batch: TensorDictBase, num_options: int, keys: OptionKeys = OptionKeys()) -> dict[str, float]:
    """Option usage in a collector batch ``[..., T]`` (time last).

    Returns ``options/share_<ω>`` (fraction of steps in each option), ``options/usage_entropy``
    (entropy of those shares, nats: 0 = one option only, log K = uniform), ``options/switches_per_episode``
    (option changes within episodes per episode segment in the batch), ``options/duration`` (mean steps
    an option stays active, within the batch) and ``options/termination_prob`` (mean β of the previous
    option off episode starts). Empty for K = 1.
    """
    if num_options < 2:
        return {}
    option = batch.get(keys.option)
    t = option.shape[-1]
    option = option.reshape(-1, t)
    is_init = batch.get(keys.is_init).reshape(option.shape)
    counts = torch.bincount(option.reshape(-1), minlength=num_options)[:num_options].double()
    share = counts / counts.sum()
    p = share[share > 0]
    # a switch: the option differs from the previous step's inside an episode
    switches = int(((option[:, 1:] != option[:, :-1]) & ~is_init[:, 1:]).sum())
    episodes = option.shape[0] + int(is_init[:, 1:].sum())  # segments: one per row plus every new start
    out = {f"options/share_{w}": float(share[w]) for w in range(num_options)}
    out["options/usage_entropy"] = float(-(p * p.log()).sum())
    out["options/switches_per_episode"] = switches / episodes
    out["options/duration"] = option.numel() / (episodes + switches)
    beta = batch.get(keys.termination_prob, None)
    if beta is not None and bool((~is_init).any()):
        out["options/termination_prob"] = float(beta.reshape(option.shape)[~is_init].double().mean())
    return out


def switch_proximity(option_traces: list[list[int]], positions: list[torch.Tensor], landmark,
                     radius: float = 2, norm: int = 1) -> dict[str, float]:
    """Do options switch at a sub-task boundary? Switches within ``radius`` of a landmark.

    ``positions[e]`` is episode ``e``'s ``[T, 2]`` positions (grid cells, or the Ant's torso in metres),
    aligned with ``option_traces[e]`` (a switch at step t: the option at t differs from the one at t − 1, so
    it happens at the position of step t). ``landmark`` is one point ``(x, y)`` or several ``[[x, y], ...]``
    (near: within ``radius`` of any of them); ``norm`` the distance: 1 (Manhattan, grid cells) or 2 (Euclidean).
    Returns ``switches``, ``near_fraction`` (share of the switches near a landmark) and ``uniform_fraction``
    (the share of all steps t ≥ 1 near one: what switching at random steps would give); ``near_fraction`` is
    NaN without switches.

    Example:
        >>> pos = [torch.tensor([[0, 0], [1, 0], [2, 0], [3, 0]])]
        >>> switch_proximity([[0, 0, 1, 1]], pos, landmark=(2, 0), radius=0)
        {'switches': 1, 'near_fraction': 1.0, 'uniform_fraction': 0.3333333333333333}
        >>> switch_proximity([[0, 0, 0, 1]], pos, landmark=[(3.0, 0.0), (0.0, 0.5)], radius=0.5, norm=2)
        {'switches': 1, 'near_fraction': 1.0, 'uniform_fraction': 0.3333333333333333}
    """
    if norm not in (1, 2):
        raise ValueError(f"norm must be 1 (Manhattan) or 2 (Euclidean), got {norm!r}.")
    targets = torch.as_tensor(landmark, dtype=torch.float64).reshape(-1, 2)
    near_switch = switches = near_steps = steps = 0
    for trace, pos in zip(option_traces, positions):
        if len(trace) != len(pos):
            raise ValueError(f"an option trace of {len(trace)} steps against {len(pos)} positions: they must align.")
        if len(trace) < 2:
            continue
        option = torch.tensor(trace)
        gap = torch.as_tensor(pos[1:], dtype=torch.float64).reshape(-1, 1, 2) - targets  # [T-1, L, 2]
        dist = gap.abs().sum(-1) if norm == 1 else gap.norm(dim=-1)
        near = (dist <= radius).any(-1)
        switched = option[1:] != option[:-1]
        switches += int(switched.sum())
        near_switch += int((switched & near).sum())
        near_steps += int(near.sum())
        steps += len(trace) - 1
    return {"switches": switches, "near_fraction": near_switch / switches if switches else float("nan"),
            "uniform_fraction": near_steps / steps if steps else float("nan")}


def option_cell_counts(option_traces: list[list[int]], positions: list[torch.Tensor], num_options: int,
                       width: int, height: int) -> torch.Tensor:
    """Steps spent in each option on each grid cell, ``[num_options, height, width]`` (for the option map).

    Example:
        >>> option_cell_counts([[0, 1]], [torch.tensor([[0, 0], [1, 0]])], 2, width=2, height=1).tolist()
        [[[1, 0]], [[0, 1]]]
    """
    counts = torch.zeros(num_options, height, width, dtype=torch.long)
    for trace, pos in zip(option_traces, positions):
        pos = pos.long()
        counts.index_put_((torch.tensor(trace, dtype=torch.long), pos[:, 1], pos[:, 0]),
                          torch.ones(len(trace), dtype=torch.long), accumulate=True)
    return counts
