"""Intra-option policies π_ω(a|s): one action head per option, fused in one Linear layer.

Every policy is an :class:`IntraOptionPolicy`: it writes every option's distribution parameters
(trailing option dim ``K``) and builds the distribution of a *given* option with
:meth:`~IntraOptionPolicy.dist`, so stored ``(option, action)`` pairs are scored exactly, never under a
re-sampled option. Scoring, sampling and entropy go through :meth:`~IntraOptionPolicy.log_prob`,
:meth:`~IntraOptionPolicy.log_prob_entropy`, :meth:`~IntraOptionPolicy.sample` and
:meth:`~IntraOptionPolicy.all_options_log_prob`, which default to ``dist`` and which the Gaussian
policy overrides with direct formulas (same values, no distribution objects).
"""
from __future__ import annotations

import math
from typing import Sequence

import torch
from tensordict.nn import TensorDictModule
from tensordict.utils import NestedKey
from torch import distributions as D
from torch import nn
from torch.distributions.utils import _standard_normal
from torch.nn.functional import softplus
from torchrl.modules import IndependentNormal, TanhNormal

from torchrl_oirl.keys import as_key_list, check_num_options
from torchrl_oirl.modules.option_heads import OptionHeadNetwork

__all__ = ["IntraOptionPolicy", "GaussianIntraOptionPolicy", "CategoricalIntraOptionPolicy", "gather_option"]


def gather_option(x: torch.Tensor, option: torch.Tensor, option_dim: int) -> torch.Tensor:
    """Select option ``option`` (int, shape ``batch``) along ``option_dim`` of ``x`` (``batch + [K] + rest``)."""
    index = option.long()
    for _ in range(x.ndim - index.ndim):
        index = index.unsqueeze(-1)
    shape = list(x.shape)
    shape[option_dim] = 1
    index = index.expand(shape)
    return x.gather(option_dim, index).squeeze(option_dim)


def _select_option(x: torch.Tensor, option: torch.Tensor, option_dim: int, num_options: int) -> torch.Tensor:
    """:func:`gather_option`, with the single-option case as a plain view (same values and gradients)."""
    if num_options == 1:
        return x.select(option_dim, 0)
    return gather_option(x, option, option_dim)


def _select_pair(loc: torch.Tensor, scale: torch.Tensor, option: torch.Tensor, num_options: int):
    """``(_select_option(loc, ...), _select_option(scale, ...))`` along dim −2 with one shared index."""
    if num_options == 1:
        return loc.select(-2, 0), scale.select(-2, 0)
    if loc.shape != scale.shape or option.dim() != loc.dim() - 2:
        return gather_option(loc, option, -2), gather_option(scale, option, -2)
    shape = list(loc.shape)
    shape[-2] = 1
    index = option.long().unsqueeze(-1).unsqueeze(-1).expand(shape)
    return loc.gather(-2, index).squeeze(-2), scale.gather(-2, index).squeeze(-2)


def _entropy(dist: D.Distribution) -> torch.Tensor:
    """Analytic entropy where the distribution has one (Normal, Categorical); otherwise (TanhNormal)
    a one-sample reparameterised estimate (as TorchRL's PPO)."""
    try:
        return dist.entropy()
    except NotImplementedError:
        x = dist.rsample()
        return -dist.log_prob(x)


class IntraOptionPolicy(TensorDictModule):
    """Base of the intra-option policies: ``module(*inputs)`` gives every option's distribution parameters.

    A subclass sets ``num_options`` and defines :meth:`dist`; every other method is defined through
    ``dist`` and may be overridden with faster formulas that give the same values (as
    :class:`GaussianIntraOptionPolicy` does). Below, ``params`` is the tuple :meth:`params` returns and
    ``option`` holds one option index per sample.
    """

    num_options: int
    distribution: str = "custom"  # the family's name ("tanh_normal", "normal", "categorical")
    action_event_dims: int = 1  # trailing dims of one action: 1 for a vector, 0 for an index

    def params(self, *inputs: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """Every option's distribution parameters, each ``[..., K, ...]``."""
        out = self.module(*inputs)
        return out if isinstance(out, tuple) else (out,)

    def dist(self, *params_and_option: torch.Tensor) -> D.Distribution:
        """``dist(*params, option)``: the action distribution of option ``option`` (``batch``-shaped ints)."""
        raise NotImplementedError(f"{type(self).__name__} must define dist(*params, option).")

    def log_prob(self, params: tuple[torch.Tensor, ...], option: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """log π_ω(action|s) of option ``option``."""
        return self.dist(*params, option).log_prob(action)

    def log_prob_entropy(self, params: tuple[torch.Tensor, ...], option: torch.Tensor,
                         action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(log π_ω(action|s), H(π_ω(·|s)))`` of option ``option``; H is analytic where the distribution
        has one, else the one-sample reparameterised estimate ``−log π(ã)``, ``ã ~ π_ω`` (as TorchRL's PPO)."""
        dist = self.dist(*params, option)
        return dist.log_prob(action), _entropy(dist)

    @torch.no_grad()
    def sample(self, params: tuple[torch.Tensor, ...], option: torch.Tensor,
               explore: bool) -> tuple[torch.Tensor, torch.Tensor]:
        """``(action, log π_ω(action|s))``: a sample (``explore``) or the distribution's deterministic
        sample, and its log-prob; no gradient."""
        dist = self.dist(*params, option)
        action = dist.sample() if explore else dist.deterministic_sample
        return action, dist.log_prob(action)

    def all_options_log_prob(self, params: tuple[torch.Tensor, ...], action: torch.Tensor) -> torch.Tensor:
        """log π_ω(action|s) for every option ω: ``[..., K]``."""
        batch = action.shape[: action.ndim - self.action_event_dims]
        cols = []
        for w in range(self.num_options):
            opt = torch.full(batch, w, dtype=torch.long, device=action.device)
            cols.append(self.dist(*params, opt).log_prob(action))
        return torch.stack(cols, -1)


# ----------------------------------------------------------------------------- fast Gaussian scoring
# The hot paths (acting, PPO re-scoring, entropy) compute the Normal / TanhNormal quantities with
# the very tensor operations torch.distributions and TorchRL's TanhNormal execute (so the values are
# the same), without building distribution objects (TanhNormal's constructor, its transforms and
# their custom autograd functions cost more than the arithmetic on minibatches of 64).
_LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))
_LOG_2 = math.log(2.0)


def _normal_log_prob(x: torch.Tensor, loc: torch.Tensor, scale: torch.Tensor,
                     two_var: torch.Tensor | None = None, log_scale: torch.Tensor | None = None) -> torch.Tensor:
    """``torch.distributions.Normal(loc, scale).log_prob(x)``, operation for operation
    (``two_var = 2 * scale**2`` and ``log_scale = scale.log()`` may be passed in to share them)."""
    if two_var is None:
        two_var = 2 * (scale**2)
    if log_scale is None:
        log_scale = scale.log()
    return -((x - loc) ** 2) / two_var - log_scale - _LOG_SQRT_2PI


def _tanh_ladj(x: torch.Tensor) -> torch.Tensor:
    """``TanhTransform.log_abs_det_jacobian(x, tanh(x))``."""
    return 2.0 * (_LOG_2 - x - softplus(-2.0 * x))


def _tanh_lim(dtype: torch.dtype) -> float:
    # TorchRL's SafeTanhTransform clamps to ±(1 − resolution) in both directions
    return 1.0 - torch.finfo(dtype).resolution


def _tanh_normal_log_prob_pre(x: torch.Tensor, loc: torch.Tensor, scale: torch.Tensor,
                              two_var: torch.Tensor | None = None,
                              log_scale: torch.Tensor | None = None) -> torch.Tensor:
    """log-density of ``tanh(x)`` under TanhNormal(loc, scale) on [−1, 1] given the pre-image ``x``
    (TransformedDistribution.log_prob's accumulation order)."""
    return (0.0 - _tanh_ladj(x).sum(-1)) + _normal_log_prob(x, loc, scale, two_var, log_scale).sum(-1)


class _GaussianParams(nn.Module):
    def __init__(self, encoder, num_options, action_dim, state_dependent_scale, init_log_std, loc_bound=None):
        super().__init__()
        self.state_dependent_scale = state_dependent_scale
        self.loc_bound = loc_bound
        per_option = 2 * action_dim if state_dependent_scale else action_dim
        self.head = OptionHeadNetwork(encoder, num_options, per_option)
        self.action_dim = action_dim
        if not state_dependent_scale:
            # state-independent log-std per option, as in PPO/PPOC's reference code
            self.log_std = nn.Parameter(torch.full((num_options, action_dim), float(init_log_std)))

    def _bounded(self, loc: torch.Tensor) -> torch.Tensor:
        # TorchRL's TanhNormal(tanh_loc=True, upscale=b): the pre-tanh mean stays inside (-b, b)
        return loc if self.loc_bound is None else self.loc_bound * (loc / self.loc_bound).tanh()

    def forward(self, *inputs):
        out = self.head(*inputs)
        if self.state_dependent_scale:
            loc, log_std = out.chunk(2, -1)
        else:
            # clamp/exp the [K, A] parameter, then broadcast (same values as on the expanded tensor)
            return self._bounded(out), self.log_std.clamp(-20.0, 2.0).exp().expand_as(out)
        return self._bounded(loc), log_std.clamp(-20.0, 2.0).exp()


class GaussianIntraOptionPolicy(IntraOptionPolicy):
    """Per-option Gaussian policies for continuous actions.

    ``distribution="tanh_normal"`` (default) squashes into the action bounds like
    TorchRL's ``TanhNormal`` actors; ``"normal"`` is an unbounded diagonal Gaussian
    (TorchRL's ``IndependentNormal``; the env clips). Writes ``"option_loc"`` and
    ``"option_scale"`` of shape ``[..., K, action_dim]``.

    ``loc_bound=b``: the mean is ``b · tanh(m / b)`` of the head's output ``m`` (TorchRL's
    ``TanhNormal(tanh_loc=True, upscale=b)``), so a TanhNormal's pre-tanh mean stays inside ``(−b, b)``.
    Unbounded, it can drift far past ``atanh`` of the largest action below 1 that float32 holds (7.25): the
    actions then saturate and are scored at that clamped pre-image, where the density is tiny — a log-probability
    that AIRL's reward ``f − log π`` pays as a bonus (``benchmarks/discriminator_terms.py``). ``None``: unbounded.

    Example:
        >>> from torchrl_oirl.modules import MLPEncoder, GaussianIntraOptionPolicy
        >>> pi = GaussianIntraOptionPolicy(MLPEncoder(3), num_options=2, action_dim=1, low=-2.0, high=2.0)
        >>> loc, scale = pi.params(torch.zeros(4, 3))
        >>> option = torch.tensor([0, 1, 1, 0])
        >>> d = pi.dist(loc, scale, option=option)
        >>> a = d.sample(); d.log_prob(a).shape
        torch.Size([4])
        >>> torch.allclose(pi.log_prob((loc, scale), option, a), d.log_prob(a))
        True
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
        loc_bound: float | None = None,
        in_keys: NestedKey | Sequence[NestedKey] = "observation",
        out_keys: Sequence[NestedKey] = ("option_loc", "option_scale"),
    ):
        check_num_options(num_options)
        if distribution not in ("tanh_normal", "normal"):
            raise ValueError(f"distribution must be 'tanh_normal' or 'normal', got {distribution!r}.")
        if action_dim < 1:
            raise ValueError(f"action_dim must be >= 1, got {action_dim}.")
        if loc_bound is not None and not (isinstance(loc_bound, (int, float)) and not isinstance(loc_bound, bool)
                                          and math.isfinite(loc_bound) and loc_bound > 0):
            raise ValueError(f"loc_bound must be a finite number > 0 (None: an unbounded mean), got {loc_bound!r}.")
        net = _GaussianParams(encoder, num_options, action_dim, state_dependent_scale, init_log_std,
                              None if loc_bound is None else float(loc_bound))
        super().__init__(net, in_keys=as_key_list(in_keys), out_keys=list(out_keys))
        self.num_options = num_options
        self.action_dim = action_dim
        self.distribution = distribution
        low = torch.as_tensor(low, dtype=torch.float32).expand(action_dim).clone()
        high = torch.as_tensor(high, dtype=torch.float32).expand(action_dim).clone()
        if not torch.all(high > low):
            raise ValueError(f"Action bounds must satisfy high > low, got low={low}, high={high}.")
        self.register_buffer("low", low)
        self.register_buffer("high", high)
        self._fast()  # caches whether the bounds are [-1, 1] (what a compiled update reads)

    def params(self, *inputs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Every option's ``(loc, scale)``, each ``[..., K, action_dim]``."""
        return self.module(*inputs)

    def dist(self, loc: torch.Tensor, scale: torch.Tensor, option: torch.Tensor) -> D.Distribution:
        """Distribution of option ``option`` (``batch``-shaped ints) from all options' parameters."""
        loc, scale = _select_pair(loc, scale, option, self.num_options)
        if self.distribution == "tanh_normal":
            return TanhNormal(loc, scale, low=self.low, high=self.high)
        return IndependentNormal(loc, scale)

    # -------------------------------------------------------------- fast paths (same values as dist())
    def _fast(self) -> bool:
        """Whether the direct formulas apply: a plain Normal, or a TanhNormal on exactly [−1, 1]
        (other bounds add TorchRL's affine transform: those go through :meth:`dist`)."""
        if self.distribution == "normal":
            return True
        if torch.compiler.is_compiling():
            # torch.compile cannot trace the data-pointer check below: the value cached by the last eager
            # call (at the latest the collection before the update; the bounds are buffers) stands
            return self._unit_bounds
        key = (self.low.data_ptr(), self.low._version, self.high.data_ptr(), self.high._version)
        if getattr(self, "_unit_bounds_key", None) != key:
            self._unit_bounds = bool((self.low == -1.0).all()) and bool((self.high == 1.0).all())
            self._unit_bounds_key = key
        return self._unit_bounds

    def log_prob(self, params: tuple[torch.Tensor, torch.Tensor], option: torch.Tensor,
                 action: torch.Tensor) -> torch.Tensor:
        """``self.dist(*params, option).log_prob(action)``."""
        if not self._fast():
            return super().log_prob(params, option, action)
        loc, scale = _select_pair(*params, option, self.num_options)
        if self.distribution == "normal":
            return _normal_log_prob(action, loc, scale).sum(-1)
        lim = _tanh_lim(action.dtype)
        x = action.clamp(-lim, lim).atanh()  # SafeTanhTransform's inverse
        return _tanh_normal_log_prob_pre(x, loc, scale)

    def log_prob_entropy(self, params: tuple[torch.Tensor, torch.Tensor], option: torch.Tensor,
                         action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(log π_ω(action|s), H)`` of option ``option``, H as :meth:`IntraOptionPolicy.log_prob_entropy`:
        analytic for the Normal; for the TanhNormal the one-sample reparameterised estimate
        ``−log π(ã)`` with ``ã = tanh(loc + ε·scale)``, scored at its exact pre-image (TorchRL's
        ``TanhNormal.rsample_and_log_prob``), so there is no tanh → atanh round trip."""
        if not self._fast():
            return super().log_prob_entropy(params, option, action)
        loc, scale = _select_pair(*params, option, self.num_options)
        log_scale = scale.log()  # shared by the log-prob and the entropy
        if self.distribution == "normal":
            entropy = (0.5 + 0.5 * math.log(2 * math.pi) + log_scale).sum(-1)
            return _normal_log_prob(action, loc, scale, log_scale=log_scale).sum(-1), entropy
        two_var = 2 * (scale**2)
        lim = _tanh_lim(action.dtype)
        x = action.clamp(-lim, lim).atanh()
        log_prob = _tanh_normal_log_prob_pre(x, loc, scale, two_var, log_scale)
        eps = _standard_normal(loc.shape, dtype=loc.dtype, device=loc.device)
        x_new = loc + eps * scale
        entropy = -_tanh_normal_log_prob_pre(x_new, loc, scale, two_var, log_scale)
        return log_prob, entropy

    def sample(self, params: tuple[torch.Tensor, torch.Tensor], option: torch.Tensor,
               explore: bool) -> tuple[torch.Tensor, torch.Tensor]:
        """``(action, log π_ω(action|s))`` as ``dist.sample()`` (or ``deterministic_sample``) then
        ``dist.log_prob(action)`` would give; no gradient."""
        if not self._fast():
            return super().sample(params, option, explore)
        with torch.no_grad():
            loc, scale = _select_pair(*params, option, self.num_options)
            x = torch.normal(loc, scale) if explore else loc
            if self.distribution == "normal":
                return x, _normal_log_prob(x, loc, scale).sum(-1)
            lim = _tanh_lim(x.dtype)
            action = x.tanh().clamp(-lim, lim)  # SafeTanhTransform
            pre = action.clamp(-lim, lim).atanh()  # scored from the action, as dist.log_prob(action)
            return action, _tanh_normal_log_prob_pre(pre, loc, scale)

    def all_options_log_prob(self, params: tuple[torch.Tensor, torch.Tensor], action: torch.Tensor) -> torch.Tensor:
        """``log π_ω(action|s)`` for every option at once: ``[..., K]`` (one pass, not K)."""
        if not self._fast():
            return super().all_options_log_prob(params, action)
        loc, scale = params
        a = action.unsqueeze(-2)  # [..., 1, A] against [..., K, A]
        if self.distribution == "normal":
            return _normal_log_prob(a, loc, scale).sum(-1)
        lim = _tanh_lim(action.dtype)
        x = a.clamp(-lim, lim).atanh().expand_as(loc)
        return _tanh_normal_log_prob_pre(x, loc, scale)


class CategoricalIntraOptionPolicy(IntraOptionPolicy):
    """Per-option categorical policies for discrete actions: writes ``"option_action_logits"``
    ``[..., K, n_actions]``; actions are int64 indices (TorchRL ``Categorical`` spec).

    Example:
        >>> from torchrl_oirl.modules import MLPEncoder, CategoricalIntraOptionPolicy
        >>> pi = CategoricalIntraOptionPolicy(MLPEncoder(3), num_options=2, n_actions=5)
        >>> params = pi.params(torch.zeros(4, 3))
        >>> action, log_prob = pi.sample(params, torch.tensor([0, 1, 1, 0]), explore=True)
        >>> torch.equal(pi.all_options_log_prob(params, action)[:, 1], pi.log_prob(params, torch.ones(4, dtype=torch.long), action))
        True
    """

    action_event_dims = 0  # an action is one index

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
        super().__init__(OptionHeadNetwork(encoder, num_options, n_actions), in_keys=as_key_list(in_keys), out_keys=[out_key])
        self.num_options = num_options
        self.n_actions = n_actions
        self.distribution = "categorical"

    def params(self, *inputs: torch.Tensor) -> tuple[torch.Tensor]:
        """Every option's action logits: ``([..., K, n_actions],)``."""
        return (self.module(*inputs),)

    def dist(self, logits: torch.Tensor, option: torch.Tensor) -> D.Distribution:
        return _Categorical(logits=_select_option(logits, option, -2, self.num_options))

    # log_prob, log_prob_entropy and sample are IntraOptionPolicy's: a Categorical is cheap to build
    def all_options_log_prob(self, params: tuple[torch.Tensor], action: torch.Tensor) -> torch.Tensor:
        """``log π_ω(action|s)`` for every option at once: ``[..., K]``."""
        (logits,) = params
        log_p = logits - logits.logsumexp(-1, keepdim=True)  # torch Categorical's normalisation, [..., K, n]
        index = action.long().unsqueeze(-1).unsqueeze(-1).expand(*log_p.shape[:-1], 1)
        return log_p.gather(-1, index).squeeze(-1)


class _Categorical(D.Categorical):
    """``torch`` Categorical with TorchRL's ``deterministic_sample`` (the mode)."""

    @property
    def deterministic_sample(self) -> torch.Tensor:
        return self.probs.argmax(-1)
