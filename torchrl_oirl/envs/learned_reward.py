"""Replace an env's reward by a learned, disentangled one, so any TorchRL pipeline can train on it."""
from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Unbounded
from torchrl.envs import Transform

from torchrl_oirl.modules.discriminator import OptionAIRLDiscriminator

__all__ = ["LearnedRewardTransform"]


class LearnedRewardTransform(Transform):
    """Reward ``r(s_t)`` from a trained :class:`OptionAIRLDiscriminator` instead of the env's.

    ``mode="option_weighted"`` (default): Σ_ω π_Ω(ω|s) g_ω(s), needs ``option_selector``
    (the policy over options that was trained with the discriminator);
    ``mode="mean"``: the plain mean over options of g_ω(s) (no selector needed);
    ``mode="option"``: g_ω(s) of the option in ``option_key`` (for option-aware learners).
    The env's own reward is kept as ``"env_reward"`` for evaluation. No gradient flows.

    Example:
        >>> from torchrl.envs import TransformedEnv
        >>> from torchrl_oirl.envs import make_env
        >>> disc = OptionAIRLDiscriminator(16, num_options=2)
        >>> env = TransformedEnv(make_env("GridWorld"), LearnedRewardTransform(disc, mode="mean"))
        >>> td = env.rollout(3)
        >>> sorted(td["next"].keys())[:3]
        ['done', 'env_reward', 'observation']
    """

    def __init__(self, discriminator: OptionAIRLDiscriminator, option_selector=None, *, mode: str = "option_weighted",
                 observation_keys=None, option_key="option", reward_key="reward", env_reward_key="env_reward"):
        if mode not in ("option_weighted", "mean", "option"):
            raise ValueError(f"mode must be 'option_weighted', 'mean' or 'option', got {mode!r}.")
        if mode == "option_weighted" and option_selector is None and discriminator.num_options > 1:
            raise ValueError("mode='option_weighted' needs the option_selector (π_Ω) trained with the discriminator.")
        obs_keys = list(observation_keys or discriminator.in_keys)
        super().__init__(in_keys=obs_keys, out_keys=[reward_key])
        self.discriminator = discriminator
        self._selector = [option_selector]
        self.mode = mode
        self.option_key = option_key
        self.reward_key = reward_key
        self.env_reward_key = env_reward_key

    @torch.no_grad()
    def learned_reward(self, tensordict: TensorDictBase) -> torch.Tensor:
        obs = [tensordict.get(k) for k in self.in_keys]
        g = self.discriminator.reward(obs)
        if self.mode == "mean" or g.shape[-1] == 1:
            return g.mean(-1)
        if self.mode == "option":
            return g.gather(-1, tensordict.get(self.option_key).long().unsqueeze(-1)).squeeze(-1)
        return (self._selector[0].logits(*obs).softmax(-1) * g).sum(-1)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        env_reward = next_tensordict.get(self.reward_key)
        next_tensordict.set(self.env_reward_key, env_reward)
        r = self.learned_reward(tensordict).reshape(env_reward.shape).to(env_reward.dtype)
        next_tensordict.set(self.reward_key, r)
        return next_tensordict

    def _reset(self, tensordict, tensordict_reset):
        # declared as an observation, so it exists (zero) at reset too
        tensordict_reset.set(self.env_reward_key, torch.zeros(*tensordict_reset.batch_size, 1,
                                                              device=tensordict_reset.device))
        return tensordict_reset

    def transform_observation_spec(self, observation_spec):
        reward_spec = self.parent.full_reward_spec[self.reward_key] if self.parent is not None else None
        shape = reward_spec.shape if reward_spec is not None else observation_spec.shape + (1,)
        observation_spec[self.env_reward_key] = Unbounded(shape=shape, dtype=torch.float32,
                                                          device=observation_spec.device)
        return observation_spec
