"""The generator side of oIRL: relabel a rollout with the learned per-option reward, then PPOC."""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey

from torchrl_oirl.modules.discriminator import OptionAIRLDiscriminator
from torchrl_oirl.modules.intra_option import gather_option
from torchrl_oirl.objectives.ppoc import PPOCLoss
from torchrl_oirl.objectives.common import OIRLLossModule

__all__ = ["OIRLLoss"]

_SHARED_KEYS = ("reward", "action", "option", "action_log_prob", "terminated")
"""Keys :class:`OIRLLoss` and its :class:`PPOCLoss` both read; ``OIRLLoss.set_keys`` forwards them."""


def _check_gamma_agreement(discriminator: OptionAIRLDiscriminator, ppoc_loss: PPOCLoss) -> None:
    """The discriminator's shaping f = g + γ·h(s') − h(s) recovers a reward only under the discount
    the policy is trained with: its γ must be the PPOC loss's (the option-aware GAE's)."""
    disc_gamma, ppoc_gamma = float(discriminator.gamma), float(ppoc_loss.gamma)
    if not math.isclose(disc_gamma, ppoc_gamma, rel_tol=1e-9, abs_tol=1e-12):
        raise ValueError(
            f"OIRLLoss: the discriminator's gamma ({disc_gamma}, the discount of its shaping term "
            f"f = g + gamma*h(s') - h(s)) differs from the PPOC loss's gamma ({ppoc_gamma}, the discount of its "
            f"option-aware GAE): the learned reward is only a shaped reward under the policy's own discount. "
            f"Build both with one value, e.g. OptionAIRLDiscriminator(..., gamma={ppoc_gamma}) or "
            f"PPOCLoss(..., gamma={disc_gamma})."
        )


class OIRLLoss(OIRLLossModule):
    """PPOC on the learned reward r_ω = log D_ω − log(1 − D_ω) = f_ω(s, a, s') − log π_ω(a|s).

    :meth:`relabel` writes the learned reward of the executed option into
    ``("next", "reward")`` (the env's reward is kept as ``("next", "env_reward")``), with no
    gradient into the discriminator; :meth:`forward` and :meth:`compute_advantage` are the
    wrapped :class:`PPOCLoss`'s (re-used, not copied). With K = 1 this is AIRL + PPO.

    ``reward_type``: ``"airl"`` (f − log π, default), ``"f"`` (the shaped f alone) or
    ``"g"`` (the disentangled g_ω(s) alone).

    The discriminator's ``gamma`` (inside f) and the PPOC loss's ``gamma`` (its GAE) must agree: a
    ``ValueError`` names both otherwise.

    Composing both losses in your own loop (one oIRL iteration)::

        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.collectors import Collector
        >>> from torchrl_oirl.envs import make_env
        >>> from torchrl_oirl.envs.option_carry import make_option_env
        >>> from torchrl_oirl.modules import make_option_actor_critic, OptionAIRLDiscriminator
        >>> from torchrl_oirl.objectives import OIRLLoss, PPOCLoss, RecursiveDiscriminatorLoss
        >>> K = 2
        >>> env = make_option_env(make_env("GridWorld"), K)
        >>> actor, critic = make_option_actor_critic(env, K)
        >>> disc = OptionAIRLDiscriminator(env.observation_spec["observation"].shape[-1], K)
        >>> d_loss = RecursiveDiscriminatorLoss(disc, actor, depth=1,
        ...                                     lookahead_env_fn=lambda n: make_env("GridWorld", num_envs=n))
        >>> oirl = OIRLLoss(PPOCLoss(actor, critic), disc)
        >>> d_opt = torch.optim.Adam(disc.parameters(), lr=1e-3)
        >>> opt = torch.optim.Adam(list(actor.parameters()) + list(critic.parameters()), lr=3e-4)
        >>> collector = Collector(env, actor, frames_per_batch=64, total_frames=64)
        >>> batch = next(iter(collector)).reshape(-1)
        >>> expert = batch.clone()  # stand-in: load real demonstrations with torchrl_oirl.data
        >>> d_out = d_loss(TensorDict({"expert": expert, "generated": batch}, []))
        >>> d_opt.zero_grad(); d_out["loss_discriminator"].backward(); d_opt.step()
        >>> _ = oirl.relabel(batch)
        >>> _ = oirl.compute_advantage(batch)
        >>> out = oirl(batch)
        >>> opt.zero_grad(); sum(v for k, v in out.items() if k.startswith("loss_")).backward(); opt.step()
        >>> collector.shutdown()
    """

    @dataclass
    class _AcceptedKeys:
        """Configurable keys; the ones shared with the PPOC loss (reward, action, option, action_log_prob,
        terminated) default to the PPOC loss's and :meth:`set_keys` forwards them to it.

        Attributes:
            reward: where the learned reward is written (``("next", "reward")``) and what the PPOC loss's
                advantage estimator reads.
            env_reward: where the env's reward is kept (``("next", "env_reward")``).
            action, option, action_log_prob: the executed option and action.
            terminated: whether s' is terminal.
        """

        reward: NestedKey = ("next", "reward")
        env_reward: NestedKey = ("next", "env_reward")
        action: NestedKey = "action"
        option: NestedKey = "option"
        action_log_prob: NestedKey = "action_log_prob"
        terminated: NestedKey = ("next", "terminated")

    tensor_keys: _AcceptedKeys
    default_keys = _AcceptedKeys

    def __init__(self, ppoc_loss: PPOCLoss, discriminator: OptionAIRLDiscriminator, *, reward_type: str = "airl"):
        super().__init__()
        if reward_type not in ("airl", "f", "g"):
            raise ValueError(f"reward_type must be 'airl', 'f' or 'g', got {reward_type!r}.")
        if discriminator.num_options != ppoc_loss.num_options:
            raise ValueError(
                f"discriminator has {discriminator.num_options} options, the PPOC loss {ppoc_loss.num_options}."
            )
        _check_gamma_agreement(discriminator, ppoc_loss)
        self.ppoc_loss = ppoc_loss
        # read-only here (trained by RecursiveDiscriminatorLoss): referenced, not a submodule, so its
        # parameters are not this loss's; _apply still moves it with .to()/.double()
        self._reference("discriminator", discriminator)
        self.reward_type = reward_type
        # one key namespace: the keys this loss shares with its PPOC loss start as the PPOC loss's
        ppoc_keys = ppoc_loss.tensor_keys
        self.set_keys(**{name: getattr(ppoc_keys, name) for name in _SHARED_KEYS})

    @property
    def discriminator(self) -> OptionAIRLDiscriminator:
        return self._referenced_module("discriminator")

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        # set_keys(reward=("next", "learned")) must reach the PPOC loss and its advantage estimator,
        # or the advantages would silently be computed on the env's reward
        shared = {k: v for k, v in kwargs.items() if k in _SHARED_KEYS}
        if shared:
            self.ppoc_loss.set_keys(**shared)

    @property
    def in_keys(self):
        return self.ppoc_loss.in_keys

    @property
    def out_keys(self):
        return self.ppoc_loss.out_keys

    @property
    def num_options(self) -> int:
        return self.ppoc_loss.num_options

    @torch.no_grad()
    def learned_reward(self, tensordict: TensorDictBase) -> torch.Tensor:
        """r_ω of the executed option for every transition (shape of ``("next", "reward")``)."""
        k = self.tensor_keys
        actor = self.ppoc_loss.actor_network
        obs, next_obs = actor.observations(tensordict), actor.observations(tensordict, next_=True)
        action, option = tensordict.get(k.action), tensordict.get(k.option)
        disc = self.discriminator
        if self.reward_type == "g":
            r = gather_option(disc.reward(obs, action), option, -1)
        else:
            f = gather_option(disc.f(obs, action, next_obs, tensordict.get(k.terminated)), option, -1)
            r = f - tensordict.get(k.action_log_prob) if self.reward_type == "airl" else f
        return r.unsqueeze(-1)

    @torch.no_grad()
    def relabel(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Write the learned reward under ``reward``, in place, keeping the env's under ``env_reward``.

        With the default keys the env's reward sits under ``reward`` and is first copied to ``env_reward``;
        with ``set_keys(reward=("next", "learned"), env_reward=("next", "reward"))`` it stays where it is."""
        k = self.tensor_keys
        env_reward = tensordict.get(k.env_reward, None)
        if env_reward is None:
            env_reward = tensordict.get(k.reward, None)
            if env_reward is None:
                raise KeyError(
                    f"OIRLLoss.relabel found the env's reward under neither {k.env_reward!r} nor {k.reward!r}; "
                    "point set_keys(env_reward=...) at the key your env writes its reward to.")
            tensordict.set(k.env_reward, env_reward.clone())
        tensordict.set(k.reward, self.learned_reward(tensordict).to(env_reward.dtype).reshape(env_reward.shape))
        return tensordict

    def compute_advantage(self, tensordict: TensorDictBase) -> TensorDictBase:
        return self.ppoc_loss.compute_advantage(tensordict)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        return self.ppoc_loss(tensordict)
