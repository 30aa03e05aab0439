"""Heads of a policy over options: option selector π_Ω, terminations β, option critic Q(s, ω).

Each head is a :class:`~tensordict.nn.TensorDictModule` (``encoder → Linear``) that
writes one tensor with a trailing option dimension ``K``. Passing the same encoder
instance to several heads shares its parameters between them; :class:`SharedOptionTrunk`
builds π_Ω and β on one trunk that an :class:`~torchrl_oirl.modules.OptionActor` evaluates once
for both.
"""
from __future__ import annotations

from typing import Sequence

import torch
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from tensordict.utils import NestedKey
from torch import nn

from torchrl_oirl.keys import as_key_list, check_num_options

__all__ = [
    "OptionHeadNetwork",
    "OptionSelector",
    "EpsilonGreedyOptionSelector",
    "TerminationHead",
    "SharedOptionTrunk",
    "OptionCritic",
]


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

    def from_features(self, features: torch.Tensor) -> torch.Tensor:
        """The head on already encoded ``features`` (``forward`` is ``from_features(encoder(*inputs))``)."""
        out = self.linear(features)
        if self.per_option_features is not None:
            out = out.unflatten(-1, (self.num_options, self.per_option_features))
        return out

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        return self.from_features(self.encoder(*inputs))


class _TrunkHead(TensorDictModule):
    """A per-option head on an encoder that a :class:`SharedOptionTrunk` may have built (π_Ω or β)."""

    def __init__(self, network: nn.Module, num_options: int, in_keys: NestedKey | Sequence[NestedKey],
                 out_key: NestedKey):
        super().__init__(network, in_keys=as_key_list(in_keys), out_keys=[out_key])
        self.num_options = num_options
        self._trunk: list[SharedOptionTrunk] = []  # set by the SharedOptionTrunk that built this head

    @property
    def shared_trunk(self) -> SharedOptionTrunk | None:
        """The :class:`SharedOptionTrunk` this head belongs to, or ``None`` for a stand-alone head."""
        return self._trunk[0] if self._trunk else None


class OptionSelector(_TrunkHead):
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
        super().__init__(OptionHeadNetwork(encoder, num_options), num_options, in_keys, out_key)

    def logits(self, *inputs: torch.Tensor) -> torch.Tensor:
        return self.module(*inputs)


class EpsilonGreedyOptionSelector(TensorDictModuleBase):
    """ε-greedy policy over options derived from an :class:`OptionCritic`, as in option-critic:
    π_Ω(ω|s) = ε/K + (1 − ε)·1[ω = argmax_ω' Q(s, ω')]. It has no parameters of its own
    (the critic is referenced, not registered, so its parameters are not listed twice).

    Example:
        >>> from torchrl_oirl.modules import MLPEncoder, OptionCritic
        >>> sel = EpsilonGreedyOptionSelector(OptionCritic(MLPEncoder(3), num_options=4), epsilon=0.2)
        >>> sel.logits(torch.zeros(2, 3)).exp().sort(-1).values
        tensor([[0.0500, 0.0500, 0.0500, 0.8500],
                [0.0500, 0.0500, 0.0500, 0.8500]])
    """

    shared_trunk = None  # π_Ω here is the critic's, never part of a SharedOptionTrunk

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


class TerminationHead(_TrunkHead):
    """Termination probabilities β_ω(s) ∈ (0, 1) of every option: writes ``"termination_probs"`` ``[..., K]``.

    Example:
        >>> from torchrl_oirl.modules import MLPEncoder
        >>> TerminationHead(MLPEncoder(3), num_options=4).probs(torch.zeros(2, 3)).shape
        torch.Size([2, 4])
    """

    def __init__(
        self,
        encoder: nn.Module,
        num_options: int,
        in_keys: NestedKey | Sequence[NestedKey] = "observation",
        out_key: NestedKey = "termination_probs",
    ):
        super().__init__(_SigmoidHead(OptionHeadNetwork(encoder, num_options)), num_options, in_keys, out_key)

    def probs(self, *inputs: torch.Tensor) -> torch.Tensor:
        return self.module(*inputs)


class _SigmoidHead(nn.Module):
    def __init__(self, head: OptionHeadNetwork):
        super().__init__()
        self.head = head

    def from_features(self, features: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.head.from_features(features))

    def forward(self, *inputs):
        return torch.sigmoid(self.head(*inputs))


class SharedOptionTrunk(nn.Module):
    """π_Ω and β on one trunk, the sharing made explicit (as TorchRL's ``ActorValueOperator`` does for an
    actor and a critic): ``forward(*inputs) -> (option_logits, termination_probs)`` runs the encoder once.

    Holds the encoder and the two heads built on it, :attr:`selector` (an :class:`OptionSelector`) and
    :attr:`termination` (a :class:`TerminationHead`); each is also a stand-alone TensorDict module. An
    :class:`~torchrl_oirl.modules.OptionActor` given both evaluates them through this trunk.

    ``detach_termination=True`` stops β's gradient at the trunk (PPOC's code: β reads stop-gradient
    features), so the trunk is trained by π_Ω alone and a separate, small termination step size
    really is the step size of everything β's loss moves.

    Example:
        >>> from torchrl_oirl.modules import GaussianIntraOptionPolicy, MLPEncoder, OptionActor
        >>> trunk = SharedOptionTrunk(MLPEncoder(3), num_options=4)
        >>> logits, betas = trunk(torch.zeros(2, 3))
        >>> logits.shape, betas.shape
        (torch.Size([2, 4]), torch.Size([2, 4]))
        >>> actor = OptionActor(trunk.selector, trunk.termination, GaussianIntraOptionPolicy(MLPEncoder(3), 4, 1))
        >>> actor.shared_trunk is trunk
        True
    """

    def __init__(
        self,
        encoder: nn.Module,
        num_options: int,
        in_keys: NestedKey | Sequence[NestedKey] = "observation",
        *,
        option_logits_key: NestedKey = "option_logits",
        termination_probs_key: NestedKey = "termination_probs",
        detach_termination: bool = False,
    ):
        super().__init__()
        self.num_options = check_num_options(num_options)
        self.encoder = encoder
        self.detach_termination = detach_termination
        # the selector's Linear is initialised before the termination's (the order of the random draws)
        self.selector = OptionSelector(encoder, num_options, in_keys, option_logits_key)
        self.termination = TerminationHead(encoder, num_options, in_keys, termination_probs_key)
        # back-references, not submodules (a module cycle would recurse forever in state_dict)
        self.selector._trunk.append(self)
        self.termination._trunk.append(self)

    def forward(self, *inputs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        features = self.encoder(*inputs)
        term_features = features.detach() if self.detach_termination else features
        return self.selector.module.from_features(features), self.termination.module.from_features(term_features)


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
        super().__init__(OptionHeadNetwork(encoder, num_options), in_keys=as_key_list(in_keys), out_keys=[out_key])
        self.num_options = num_options

    def values(self, *inputs: torch.Tensor) -> torch.Tensor:
        return self.module(*inputs)

    @staticmethod
    def state_value(option_values: torch.Tensor, option_logits: torch.Tensor) -> torch.Tensor:
        """V_Ω(s) = Σ_ω π_Ω(ω|s) Q(s, ω) from Q values and selector logits (both ``[..., K]``)."""
        return (option_logits.softmax(-1) * option_values).sum(-1)
