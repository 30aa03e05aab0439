"""A mutual-information bonus that makes options distinguishable by the states they visit.

Why: without it, a policy over options on a single task has no reason to use more than one option —
the option that is used more gets more data, improves faster and is chosen more (measured: every
PPOC mechanism of ``benchmarks/option_ablation.py`` collapses to one option on LavaCrossing-M within
~12k steps). The bonus is InfoGAIL's / DIAYN's variational lower bound on I(ω; s):

    b(s, ω) = λ · (log q(ω | s) − log p(ω))

with q the :class:`~torchrl_oirl.modules.OptionPosterior` trained on the batch's (s, ω) and p the
batch's option shares. A collapsed policy earns 0 (q = p = 1); options that split the state space
between them earn up to λ·log K per step, and a rarely used option earns −λ·log p(ω) (large) in the
states it owns — so the bonus both breaks the symmetry and resists collapse. With p the *empirical*
marginal (not DIAYN's fixed uniform prior, which a policy that chooses its options would exploit by
collapsing) this is the mutual information, not just the posterior's confidence.
"""
from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torch.nn.functional import cross_entropy

from torchrl_oirl.modules.option_actor import OptionActor
from torchrl_oirl.modules.option_posterior import OptionPosterior

__all__ = ["OptionDiversityHook"]


class OptionDiversityHook:
    """Train q(ω|s) on the batch, then add λ·(log q(ω|s) − log p(ω)) to the batch's reward.

    Runs as a batch hook of :class:`~torchrl_oirl.trainers.OnPolicyTrainer`, *after* the
    :class:`~torchrl_oirl.trainers.DiscriminatorHook` (which overwrites the reward with the learned one).

    Args:
        posterior: :class:`~torchrl_oirl.modules.OptionPosterior` with the actor's K.
        actor: the :class:`~torchrl_oirl.modules.OptionActor` (its keys say where observations and options are).

    Keyword Args:
        coeff: λ, in reward units (the learned reward's per-step scale is O(1)).
        reward_key: where the bonus is added (the learned reward, ``("next", "reward")``).
        lr: the posterior's Adam step size.
        steps: full-batch posterior updates per batch.
        clip: the per-step pointwise MI is clipped to ``[-clip, clip]`` (a never-predicted option would
            otherwise cost −∞).

    Example:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl_oirl.modules import (MLPEncoder, OptionSelector, TerminationHead,
        ...     GaussianIntraOptionPolicy, OptionActor, OptionPosterior)
        >>> K, n = 2, 32
        >>> actor = OptionActor(OptionSelector(MLPEncoder(3), K), TerminationHead(MLPEncoder(3), K),
        ...                     GaussianIntraOptionPolicy(MLPEncoder(3), K, 1))
        >>> hook = OptionDiversityHook(OptionPosterior(3, K), actor, coeff=0.1)
        >>> batch = TensorDict({"observation": torch.randn(n, 3), "option": torch.randint(0, K, (n,)),
        ...                     "next": {"reward": torch.zeros(n, 1)}}, [n])
        >>> metrics = hook(batch)
        >>> sorted(metrics)[:2]
        ['diversity/bonus_mean', 'diversity/mutual_information']
    """

    name = "option_diversity"

    def __init__(self, posterior: OptionPosterior, actor: OptionActor, *, coeff: float,
                 reward_key: NestedKey = ("next", "reward"), lr: float = 1e-3, steps: int = 5, clip: float = 5.0):
        if posterior.num_options != actor.num_options:
            raise ValueError(f"the posterior has {posterior.num_options} options, the actor {actor.num_options}.")
        if not coeff > 0:
            raise ValueError(f"coeff must be > 0 (leave the hook out for no bonus), got {coeff}.")
        if steps < 1 or not clip > 0:
            raise ValueError(f"steps must be >= 1 and clip > 0, got steps={steps}, clip={clip}.")
        self.posterior = posterior
        self.actor = actor
        self.coeff = coeff
        self.reward_key = reward_key
        self.steps = steps
        self.clip = clip
        self.optimizer = torch.optim.Adam(posterior.parameters(), lr=lr)

    def __call__(self, batch: TensorDictBase) -> dict[str, float]:
        flat = batch.reshape(-1)
        obs = self.actor.observations(flat)
        option = flat.get(self.actor.keys.option).reshape(-1).long()
        k = self.posterior.num_options
        for _ in range(self.steps):
            loss = cross_entropy(self.posterior(*obs), option)
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.optimizer.step()
        with torch.no_grad():
            log_q_all = self.posterior(*obs).log_softmax(-1)
            log_q = log_q_all.gather(-1, option.unsqueeze(-1)).squeeze(-1)
            # the batch's option marginal, add-one smoothed so an unused option's log p is finite
            counts = torch.bincount(option, minlength=k).to(log_q.dtype)
            log_p = ((counts + 1) / (counts.sum() + k)).log()[option]
            pointwise_mi = log_q - log_p
            bonus = self.coeff * pointwise_mi.clamp(-self.clip, self.clip)
            reward = batch.get(self.reward_key)
            batch.set(self.reward_key, reward + bonus.reshape(reward.shape).to(reward.dtype))
            accuracy = (log_q_all.argmax(-1) == option).float().mean()
        return {"diversity/posterior_loss": float(loss.detach()),
                "diversity/posterior_accuracy": float(accuracy),
                "diversity/mutual_information": float(pointwise_mi.mean()),
                "diversity/mutual_information_max": math.log(k),
                "diversity/bonus_mean": float(bonus.mean())}

    def state_dict(self) -> dict:
        return {"posterior": self.posterior.state_dict(), "optimizer": self.optimizer.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.posterior.load_state_dict(state["posterior"])
        self.optimizer.load_state_dict(state["optimizer"])
