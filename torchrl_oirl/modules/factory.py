"""Build a policy over options and its option critic from an env's specs."""
from __future__ import annotations

import math

from typing import Sequence

import torch
from torch import nn
from torchrl.data import Categorical, OneHot
from torchrl.envs import EnvBase

from torchrl_oirl.keys import OptionKeys, check_num_options
from torchrl_oirl.modules.encoders import MiniGridConvEncoder, MLPEncoder
from torchrl_oirl.modules.intra_option import CategoricalIntraOptionPolicy, GaussianIntraOptionPolicy
from torchrl_oirl.modules.normalization import ObservationNormalizer
from torchrl_oirl.modules.option_actor import OptionActor
from torchrl_oirl.modules.option_heads import (
    EpsilonGreedyOptionSelector,
    OptionCritic,
    OptionSelector,
    SharedOptionTrunk,
    TerminationHead,
)

__all__ = ["make_option_actor_critic", "ConvMLPEncoder", "observation_keys_for", "OPTION_SELECTIONS",
           "check_initial_termination_prob"]

OPTION_SELECTIONS = ("softmax", "epsilon_greedy")


def check_initial_termination_prob(p: float | None) -> float | None:
    """``p`` if it is ``None`` or in (0, 1) (β's initial level, see :func:`make_option_actor_critic`); else ``ValueError``."""
    if p is not None and not 0.0 < p < 1.0:
        raise ValueError(f"initial_termination_prob must be in (0, 1) (or None), got {p!r}.")
    return p


class ConstantEncoder(nn.Module):
    """A single constant feature: the selector of a one-option policy needs no trunk."""

    out_features = 1

    def forward(self, *inputs):
        x = inputs[0]
        batch = x.shape[: x.ndim - (3 if x.ndim >= 4 and x.dtype == torch.uint8 else 1)]
        return torch.ones(*batch, 1, device=x.device)


class ConvMLPEncoder(nn.Module):
    """MiniGrid CNN followed by one tanh layer (the paper's conv → FC trunk)."""

    def __init__(self, image_shape=(7, 7, 3), hidden: int = 64):
        super().__init__()
        self.conv = MiniGridConvEncoder(image_shape)
        self.fc = nn.Sequential(nn.Linear(self.conv.out_features, hidden), nn.Tanh())
        self.out_features = hidden

    def forward(self, image, direction):
        return self.fc(self.conv(image, direction))


def observation_keys_for(env: EnvBase) -> tuple[str, ...]:
    """``("image", "direction")`` for MiniGrid-style envs, else ``("observation",)``."""
    spec = env.observation_spec
    if "image" in spec.keys() and "direction" in spec.keys():
        return ("image", "direction")
    if "observation" in spec.keys():
        return ("observation",)
    raise KeyError(
        f"Cannot infer the observation key(s) of this env (observation spec keys: {list(spec.keys())}); "
        "pass keys=OptionKeys(observation=...) explicitly."
    )


def make_option_actor_critic(
    env: EnvBase,
    num_options: int,
    *,
    num_cells: Sequence[int] = (64, 64),
    share_trunk: bool = False,
    distribution: str = "tanh_normal",
    keys: OptionKeys | None = None,
    normalize_observations: bool = False,
    option_selection: str = "softmax",
    epsilon: float = 0.1,
    detach_termination: bool = False,
    initial_termination_prob: float | None = None,
    state_dependent_scale: bool = False,
    action_bound: float | None = None,
    loc_bound: float | None = None,
) -> tuple[OptionActor, OptionCritic]:
    """An :class:`OptionActor` and :class:`OptionCritic` sized from ``env``'s specs.

    Trunks: with ``share_trunk=False`` (default) the intra-option policies, the
    option machinery (π_Ω and β, one :class:`SharedOptionTrunk`) and the critic each get their own
    ``num_cells`` tanh MLP (or MiniGrid CNN); with ``share_trunk=True`` all heads share one.
    ``normalize_observations=True`` puts one shared :class:`ObservationNormalizer` in front of
    every vector trunk (``actor.observation_normalizer``); the trainer updates it from each
    collected batch and it is frozen everywhere else.

    ``option_selection``: ``"softmax"`` (default, a learned π_Ω trained by PPOC) or
    ``"epsilon_greedy"`` (option-critic's ε-greedy over the critic's Q(s, ω), ``epsilon``; no π_Ω
    parameters, so no policy-over-options gradient).

    ``detach_termination=True``: β's gradient stops at the option trunk (see :class:`SharedOptionTrunk`).

    ``initial_termination_prob``: β's output bias starts at ``logit(p)`` instead of 0 (β ≈ 0.5), so options
    start temporally extended (expected duration ≈ 1/p steps); the weights keep their seeded initialisation,
    so the random draws do not change. ``None``: the plain initialisation. Ignored with one option (no β).

    ``state_dependent_scale=True``: the Gaussian policies' scale is a head output, not a per-option
    parameter (SAC needs a state-dependent scale; see ``recipes/train_expert_sac.py``).

    ``action_bound=b``: the Gaussian policies act within ``[−b, b]`` (intersected with the action spec's box), a
    policy whose force is bounded below the body's (the waypoint experts' skill, ``recipes/train_expert_sac.py
    --action-bound``); ``None``: the spec's box.

    ``loc_bound=b``: the Gaussian policies' mean stays inside ``(−b, b)`` (:class:`GaussianIntraOptionPolicy`; with a
    TanhNormal, before the squashing); ``None``: unbounded.

    Example:
        >>> from torchrl.envs import GymEnv
        >>> actor, critic = make_option_actor_critic(GymEnv("Pendulum-v1"), 4)
        >>> actor.shared_trunk is not None, actor.num_options, critic.num_options
        (True, 4, 4)
    """
    check_num_options(num_options)
    if option_selection not in OPTION_SELECTIONS:
        raise ValueError(f"option_selection must be one of {OPTION_SELECTIONS}, got {option_selection!r}.")
    check_initial_termination_prob(initial_termination_prob)
    if keys is None:
        keys = OptionKeys(observation=observation_keys_for(env))
    obs_keys = list(keys.observation_keys)
    spec = env.observation_spec

    def encoder() -> nn.Module:
        if obs_keys == ["image", "direction"]:
            return ConvMLPEncoder(tuple(spec["image"].shape[-3:]), hidden=num_cells[-1])
        if len(obs_keys) != 1:
            raise ValueError(f"Vector encoders read one observation key, got {obs_keys}.")
        obs_spec = spec[obs_keys[0]]
        return MLPEncoder(obs_spec.shape[-1], num_cells, normalizer=normalizer)

    normalizer = None
    if normalize_observations and obs_keys != ["image", "direction"]:
        normalizer = ObservationNormalizer(spec[obs_keys[0]].shape[-1])
    shared = encoder() if share_trunk else None
    actor_trunk = shared or encoder()
    option_trunk = shared or (encoder() if num_options > 1 else ConstantEncoder())
    critic_trunk = shared or encoder()

    action_spec = env.full_action_spec[keys.action] if keys.action in env.full_action_spec.keys(True) else env.action_spec
    if isinstance(action_spec, OneHot):
        raise ValueError("One-hot action specs are not supported; use a Categorical (index) action spec.")
    if isinstance(action_spec, Categorical):
        intra = CategoricalIntraOptionPolicy(actor_trunk, num_options, action_spec.space.n, in_keys=obs_keys)
    else:
        low, high = action_spec.space.low, action_spec.space.high
        act_dim = action_spec.shape[-1]
        if action_bound is not None:
            if not (math.isfinite(action_bound) and action_bound > 0):
                raise ValueError(f"action_bound must be a finite number > 0, got {action_bound!r} (None: the action "
                                 f"spec's box).")
            low, high = low.clamp(min=-action_bound), high.clamp(max=action_bound)
        intra = GaussianIntraOptionPolicy(
            actor_trunk,
            num_options,
            act_dim,
            low=low.reshape(-1, act_dim)[0],
            high=high.reshape(-1, act_dim)[0],
            distribution=distribution,
            state_dependent_scale=state_dependent_scale,
            loc_bound=loc_bound,
            in_keys=obs_keys,
        )
    critic = OptionCritic(critic_trunk, num_options, in_keys=obs_keys)
    # heads built in this order (selector, then termination): their initial weights follow the seed
    if num_options == 1:
        selector, termination = OptionSelector(option_trunk, num_options, in_keys=obs_keys), None
    elif option_selection == "epsilon_greedy":
        selector = EpsilonGreedyOptionSelector(critic, epsilon)
        termination = TerminationHead(option_trunk, num_options, in_keys=obs_keys)
    else:
        trunk = SharedOptionTrunk(option_trunk, num_options, in_keys=obs_keys, detach_termination=detach_termination)
        selector, termination = trunk.selector, trunk.termination
    if initial_termination_prob is not None and termination is not None:  # one option has no β
        with torch.no_grad():
            termination.module.head.linear.bias.fill_(math.log(initial_termination_prob / (1 - initial_termination_prob)))
    actor = OptionActor(selector, termination, intra, keys=keys)
    actor.observation_normalizer = normalizer
    return actor, critic
