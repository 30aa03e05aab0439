"""Heads of a policy over options: option selector π_Ω, terminations β, option critic Q(s, ω).

Each head is a :class:`~tensordict.nn.TensorDictModule` (``encoder → Linear``) that
writes one tensor with a trailing option dimension ``K``. Passing the same encoder
instance to several heads shares the trunk between them.
"""
from __future__ import annotations

from typing import Sequence

import torch
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from tensordict.utils import NestedKey
from torch import nn

__all__ = [
    "OptionHeadNetwork",
    "OptionSelector",
    "EpsilonGreedyOptionSelector",
    "TerminationHead",
    "OptionCritic",
    "check_num_options",
]


def check_num_options(num_options) -> int:
    if isinstance(num_options, bool) or not isinstance(num_options, int) or num_options < 1:
        raise ValueError(f"num_options must be an integer >= 1, got {num_options!r}.")
    return num_options


def _as_keys(in_keys) -> list[NestedKey]:
    return [in_keys] if isinstance(in_keys, str) else list(in_keys)


class OptionHeadNetwork(nn.Module):
    """``encoder(*inputs) → Linear(out_features · K)``, reshaped to ``[..., K, out]``
    (or ``[..., K]`` when ``per_option_features`` is ``None``)."""

    def __init__(self, encoder: nn.Module, num_options: int, per_option_features: int | None = None):
        super().__init__()
        self.encoder = encoder
        self.num_options = check_num_options(num_options)
        self.per_option_features = per_option_features
        width = num_options * (per_option_features or 1)
        self.linear = nn.Linear(encoder.out_features, width)

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        out = self.linear(self.encoder(*inputs))
        if self.per_option_features is not None:
            out = out.unflatten(-1, (self.num_options, self.per_option_features))
        return out


class OptionSelector(TensorDictModule):
    """Softmax policy over options π_Ω(ω|s): writes ``"option_logits"`` ``[..., K]``.

    Example:
        >>> from tensordict import TensorDict
        >>> from torchrl_oirl.modules import MLPEncoder, OptionSelector
        >>> sel = OptionSelector(MLPEncoder(3), num_options=4)
        >>> sel(TensorDict({"observation": torch.zeros(2, 3)}, [2]))["option_logits"].shape
        torch.Size([2, 4])
    """

    def __init__(
        self,
        encoder: nn.Module,
        num_options: int,
        in_keys: NestedKey | Sequence[NestedKey] = "observation",
        out_key: NestedKey = "option_logits",
    ):
        network = OptionHeadNetwork(encoder, num_options)
        super().__init__(network, in_keys=_as_keys(in_keys), out_keys=[out_key])
        self.num_options = num_options

    def logits(self, *inputs: torch.Tensor) -> torch.Tensor:
        return self.module(*inputs)


class EpsilonGreedyOptionSelector(TensorDictModuleBase):
    """ε-greedy policy over options derived from an :class:`OptionCritic`, as in option-critic:
    π_Ω(ω|s) = ε/K + (1 − ε)·1[ω = argmax_ω' Q(s, ω')]. It has no parameters of its own
    (the critic is referenced, not registered, so its parameters are not listed twice).
    """

    def __init__(self, critic: "OptionCritic", epsilon: float = 0.05, out_key: NestedKey = "option_logits"):
        super().__init__()
        if not 0.0 <= epsilon <= 1.0:
            raise ValueError(f"epsilon must be in [0, 1], got {epsilon}.")
        self.in_keys = list(critic.in_keys)
        self.out_keys = [out_key]
        self.num_options = critic.num_options
        self.epsilon = float(epsilon)
        self._critic = [critic]

    def logits(self, *inputs: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            q = self._critic[0].module(*inputs)
        k = self.num_options
        greedy = nn.functional.one_hot(q.argmax(-1), k).to(q.dtype)
        probs = self.epsilon / k + (1.0 - self.epsilon) * greedy
        return probs.log()

    def forward(self, tensordict):
        tensordict.set(self.out_keys[0], self.logits(*(tensordict.get(k) for k in self.in_keys)))
        return tensordict


class TerminationHead(TensorDictModule):
    """Termination probabilities β_ω(s) ∈ (0, 1) of every option: writes ``"termination_probs"`` ``[..., K]``."""

    def __init__(
        self,
        encoder: nn.Module,
        num_options: int,
        in_keys: NestedKey | Sequence[NestedKey] = "observation",
        out_key: NestedKey = "termination_probs",
    ):
        network = _SigmoidHead(OptionHeadNetwork(encoder, num_options))
        super().__init__(network, in_keys=_as_keys(in_keys), out_keys=[out_key])
        self.num_options = num_options

    def probs(self, *inputs: torch.Tensor) -> torch.Tensor:
        return self.module(*inputs)


class _SigmoidHead(nn.Module):
    def __init__(self, head: OptionHeadNetwork):
        super().__init__()
        self.head = head

    def forward(self, *inputs):
        return torch.sigmoid(self.head(*inputs))


class OptionCritic(TensorDictModule):
    """Option values Q(s, ω): writes ``"option_values"`` ``[..., K]``.

    :meth:`state_value` gives V_Ω(s) = Σ_ω π_Ω(ω|s) Q(s, ω).

    Example:
        >>> from tensordict import TensorDict
        >>> from torchrl_oirl.modules import MLPEncoder, OptionCritic
        >>> critic = OptionCritic(MLPEncoder(3), num_options=2)
        >>> q = critic(TensorDict({"observation": torch.zeros(5, 3)}, [5]))["option_values"]
        >>> OptionCritic.state_value(q, torch.zeros(5, 2)).shape
        torch.Size([5])
    """

    def __init__(
        self,
        encoder: nn.Module,
        num_options: int,
        in_keys: NestedKey | Sequence[NestedKey] = "observation",
        out_key: NestedKey = "option_values",
    ):
        super().__init__(OptionHeadNetwork(encoder, num_options), in_keys=_as_keys(in_keys), out_keys=[out_key])
        self.num_options = num_options

    def values(self, *inputs: torch.Tensor) -> torch.Tensor:
        return self.module(*inputs)

    @staticmethod
    def state_value(option_values: torch.Tensor, option_logits: torch.Tensor) -> torch.Tensor:
        """V_Ω(s) = Σ_ω π_Ω(ω|s) Q(s, ω) from Q values and selector logits (both ``[..., K]``)."""
        return (option_logits.softmax(-1) * option_values).sum(-1)
