"""Intra-option policies π_ω(a|s): one action head per option, fused in one Linear layer.

Both write every option's distribution parameters (trailing option dim ``K``) and
build the distribution of a *given* option with :meth:`dist`, so stored
``(option, action)`` pairs are scored exactly, never under a re-sampled option.
"""
from __future__ import annotations

from typing import Sequence

import torch
from tensordict.nn import TensorDictModule
from tensordict.utils import NestedKey
from torch import distributions as D
from torch import nn
from torchrl.modules import IndependentNormal, TanhNormal

from torchrl_oirl.modules.option_heads import OptionHeadNetwork, _as_keys, check_num_options

__all__ = ["GaussianIntraOptionPolicy", "CategoricalIntraOptionPolicy", "gather_option"]


def gather_option(x: torch.Tensor, option: torch.Tensor, option_dim: int) -> torch.Tensor:
    """Select option ``option`` (int, shape ``batch``) along ``option_dim`` of ``x`` (``batch + [K] + rest``)."""
    index = option.long()
    for _ in range(x.ndim - index.ndim):
        index = index.unsqueeze(-1)
    shape = list(x.shape)
    shape[option_dim] = 1
    index = index.expand(shape)
    return x.gather(option_dim, index).squeeze(option_dim)


class _GaussianParams(nn.Module):
    def __init__(self, encoder, num_options, action_dim, state_dependent_scale, init_log_std):
        super().__init__()
        self.state_dependent_scale = state_dependent_scale
        per_option = 2 * action_dim if state_dependent_scale else action_dim
        self.head = OptionHeadNetwork(encoder, num_options, per_option)
        self.action_dim = action_dim
        if not state_dependent_scale:
            # state-independent log-std per option, as in PPO/PPOC's reference code
            self.log_std = nn.Parameter(torch.full((num_options, action_dim), float(init_log_std)))

    def forward(self, *inputs):
        out = self.head(*inputs)
        if self.state_dependent_scale:
            loc, log_std = out.chunk(2, -1)
        else:
            loc, log_std = out, self.log_std.expand_as(out)
        return loc, log_std.clamp(-20.0, 2.0).exp()


class GaussianIntraOptionPolicy(TensorDictModule):
    """Per-option Gaussian policies for continuous actions.

    ``distribution="tanh_normal"`` (default) squashes into the action bounds like
    TorchRL's ``TanhNormal`` actors; ``"normal"`` is an unbounded diagonal Gaussian
    (TorchRL's ``IndependentNormal``; the env clips). Writes ``"option_loc"`` and
    ``"option_scale"`` of shape ``[..., K, action_dim]``.

    Example:
        >>> from torchrl_oirl.modules import MLPEncoder, GaussianIntraOptionPolicy
        >>> pi = GaussianIntraOptionPolicy(MLPEncoder(3), num_options=2, action_dim=1, low=-2.0, high=2.0)
        >>> loc, scale = pi.params(torch.zeros(4, 3))
        >>> d = pi.dist(loc, scale, option=torch.tensor([0, 1, 1, 0]))
        >>> a = d.sample(); d.log_prob(a).shape
        torch.Size([4])
    """

    def __init__(
        self,
        encoder: nn.Module,
        num_options: int,
        action_dim: int,
        low: float | torch.Tensor = -1.0,
        high: float | torch.Tensor = 1.0,
        *,
        distribution: str = "tanh_normal",
        state_dependent_scale: bool = False,
        init_log_std: float = 0.0,
        in_keys: NestedKey | Sequence[NestedKey] = "observation",
        out_keys: Sequence[NestedKey] = ("option_loc", "option_scale"),
    ):
        check_num_options(num_options)
        if distribution not in ("tanh_normal", "normal"):
            raise ValueError(f"distribution must be 'tanh_normal' or 'normal', got {distribution!r}.")
        if action_dim < 1:
            raise ValueError(f"action_dim must be >= 1, got {action_dim}.")
        net = _GaussianParams(encoder, num_options, action_dim, state_dependent_scale, init_log_std)
        super().__init__(net, in_keys=_as_keys(in_keys), out_keys=list(out_keys))
        self.num_options = num_options
        self.action_dim = action_dim
        self.distribution = distribution
        low = torch.as_tensor(low, dtype=torch.float32).expand(action_dim).clone()
        high = torch.as_tensor(high, dtype=torch.float32).expand(action_dim).clone()
        if not torch.all(high > low):
            raise ValueError(f"Action bounds must satisfy high > low, got low={low}, high={high}.")
        self.register_buffer("low", low)
        self.register_buffer("high", high)

    def params(self, *inputs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Every option's ``(loc, scale)``, each ``[..., K, action_dim]``."""
        return self.module(*inputs)

    def dist(self, loc: torch.Tensor, scale: torch.Tensor, option: torch.Tensor) -> D.Distribution:
        """Distribution of option ``option`` (``batch``-shaped ints) from all options' parameters."""
        loc = gather_option(loc, option, -2)
        scale = gather_option(scale, option, -2)
        if self.distribution == "tanh_normal":
            return TanhNormal(loc, scale, low=self.low, high=self.high)
        return IndependentNormal(loc, scale)


class CategoricalIntraOptionPolicy(TensorDictModule):
    """Per-option categorical policies for discrete actions: writes ``"option_action_logits"``
    ``[..., K, n_actions]``; actions are int64 indices (TorchRL ``Categorical`` spec)."""

    def __init__(
        self,
        encoder: nn.Module,
        num_options: int,
        n_actions: int,
        *,
        in_keys: NestedKey | Sequence[NestedKey] = "observation",
        out_key: NestedKey = "option_action_logits",
    ):
        check_num_options(num_options)
        if n_actions < 2:
            raise ValueError(f"n_actions must be >= 2, got {n_actions}.")
        super().__init__(OptionHeadNetwork(encoder, num_options, n_actions), in_keys=_as_keys(in_keys), out_keys=[out_key])
        self.num_options = num_options
        self.n_actions = n_actions
        self.distribution = "categorical"

    def params(self, *inputs: torch.Tensor) -> tuple[torch.Tensor]:
        return (self.module(*inputs),)

    def dist(self, logits: torch.Tensor, option: torch.Tensor) -> D.Distribution:
        return _Categorical(logits=gather_option(logits, option, -2))


class _Categorical(D.Categorical):
    """``torch`` Categorical with TorchRL's ``deterministic_sample`` (the mode)."""

    @property
    def deterministic_sample(self) -> torch.Tensor:
        return self.probs.argmax(-1)
