"""PPOC: PPO for a policy over options (Klissarov et al., 2017), the policy side of oIRL."""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey

from torchrl_oirl.modules.intra_option import gather_option
from torchrl_oirl.modules.option_actor import OptionActor
from torchrl_oirl.modules.option_heads import EpsilonGreedyOptionSelector, OptionCritic
from torchrl_oirl.objectives.value import OptionAwareGAE
from torchrl_oirl.objectives.common import OIRLLossModule

__all__ = ["PPOCLoss", "OPTION_LOSSES", "DELIBERATION_COST_MODES"]

OPTION_LOSSES = ("clipped", "pg")
DELIBERATION_COST_MODES = ("termination", "switch")


def _take(x: torch.Tensor, option: torch.Tensor, index: torch.Tensor | None) -> torch.Tensor:
    """``gather_option(x, option, -1)`` with a precomputed ``option.long().unsqueeze(-1)`` index."""
    if index is None:
        return gather_option(x, option, -1)
    return x.gather(-1, index).squeeze(-1)


class PPOCLoss(OIRLLossModule):
    """Clipped PPO over options with termination and policy-over-options gradients.

    Terms (each a ``loss_*`` entry; their sum is what to minimise):

    - ``loss_objective``: PPO's clipped surrogate on the intra-option policies, the
      ratio taken on the *stored* ``(option, action)`` (exact re-scoring);
    - ``loss_entropy``: ``−entropy_coeff · H(π_ω(·|s))`` of the stored option;
    - ``loss_critic``: ``critic_coeff · (Q(s, ω) − value_target)²`` (option-aware GAE returns);
    - ``loss_termination``: ``β_{ω_{t−1}}(s_t) · (Q(s_t, ω_{t−1}) − V_Ω(s_t) + ξ)`` with Q, V
      detached, masked at episode starts; ξ is the deliberation cost (paper: 0.1). Minimising
      it lowers β where the previous option is still good (advantage + ξ > 0);
    - ``loss_option``: the policy over options on the option advantage A_Ω = Q(s, ω) − V_Ω(s), over
      the steps where π_Ω chose the option (episode start or termination). ``option_loss="clipped"``
      (default) is PPO's clipped surrogate on the ratio π_Ω(ω|s) / π_Ω,old(ω|s) (stored
      ``option_log_prob``), with A_Ω standardised over those steps (``normalize_option_advantage``), as
      PPOC's reference implementations do. ``"pg"`` is the plain policy gradient ``−log π_Ω(ω|s)·A_Ω``
      on the raw return scale: reapplied over every epoch and minibatch of a batch it is not a trust
      region, and it collapses π_Ω onto one option within the first update (measured: HalfCheetah K=2,
      π_Ω entropy 7e-12 after 4,096 steps);
    - ``loss_option_entropy``: ``−option_entropy_coeff · H(π_Ω(·|s))``.

    Deliberation cost ξ (``deliberation_cost_mode``): ``"termination"`` (the paper) adds ξ to the
    termination advantage only; ``"switch"`` (PPOC's code) also charges ξ in the reward at every
    termination that was not an episode start, so a switch costs ξ in reward units in every return
    that crosses it.

    With K = 1 only the first three terms are non-zero and they equal TorchRL's
    ``ClipPPOLoss(..., loss_critic_type="l2", critic_coeff=critic_coeff)``.

    Diagnostics (detached): ``clip_fraction``, ``kl_approx``, ``entropy``,
    ``option_entropy``, ``termination_prob`` (mean β of the previous option, off episode
    starts), ``option_usage`` (fraction of steps in each option, ``[K]``),
    ``explained_variance``.

    Args:
        actor (OptionActor): the policy over options.
        critic (OptionCritic): Q(s, ω).

    Keyword Args:
        clip_epsilon (float): PPO clip, 0.2.
        entropy_coeff (float): 0.01 (paper).
        option_entropy_coeff (float): 0.01.
        critic_coeff (float): 0.5 (paper).
        deliberation_cost (float): ξ, 0.1 (paper).
        termination_coeff, option_coeff (float): weights of the termination and π_Ω terms.
        gamma, lmbda (float): for :meth:`compute_advantage` (option-aware GAE), 0.99 and 0.95.
        normalize_advantage (bool): standardise the advantage per minibatch (default ``False``).
        option_loss (str): ``"clipped"`` (default) or ``"pg"`` (see above).
        normalize_option_advantage (bool): standardise A_Ω over the minibatch's decision steps
            (default ``True``; used by ``option_loss="clipped"``).
        deliberation_cost_mode (str): ``"termination"`` (default, the paper) or ``"switch"``.

    Example:
        >>> import torch
        >>> from torchrl.envs import GymEnv
        >>> from torchrl.collectors import Collector
        >>> from torchrl_oirl.envs.option_carry import make_option_env
        >>> from torchrl_oirl.modules import make_option_actor_critic
        >>> from torchrl_oirl.objectives import PPOCLoss
        >>> env = make_option_env(GymEnv("Pendulum-v1"), num_options=2)
        >>> actor, critic = make_option_actor_critic(env, 2)
        >>> loss = PPOCLoss(actor, critic)
        >>> collector = Collector(env, actor, frames_per_batch=64, total_frames=64)
        >>> batch = next(iter(collector))
        >>> _ = loss.compute_advantage(batch)
        >>> out = loss(batch)
        >>> total = sum(v for k, v in out.items() if k.startswith("loss_"))
        >>> total.backward()
        >>> collector.shutdown()
    """

    @dataclass
    class _AcceptedKeys:
        """Configurable tensordict keys (``loss.set_keys(option="my_option")``); the actor-side ones default
        to the actor's :class:`~torchrl_oirl.modules.OptionKeys`.

        Attributes:
            advantage, value_target, value: written by :meth:`compute_advantage`.
            action, option, prev_option, is_init, option_terminated, action_log_prob, option_log_prob:
                written by the :class:`OptionActor` and ``InitTracker``.
            reward, done, terminated: the env's, under ``"next"``.
        """

        advantage: NestedKey = "advantage"
        value_target: NestedKey = "value_target"
        value: NestedKey = "state_value"
        action: NestedKey = "action"
        option: NestedKey = "option"
        prev_option: NestedKey = "prev_option"
        is_init: NestedKey = "is_init"
        option_terminated: NestedKey = "option_terminated"
        action_log_prob: NestedKey = "action_log_prob"
        option_log_prob: NestedKey = "option_log_prob"
        reward: NestedKey = ("next", "reward")
        done: NestedKey = ("next", "done")
        terminated: NestedKey = ("next", "terminated")

    tensor_keys: _AcceptedKeys
    default_keys = _AcceptedKeys

    def __init__(
        self,
        actor: OptionActor,
        critic: OptionCritic,
        *,
        clip_epsilon: float = 0.2,
        entropy_coeff: float = 0.01,
        option_entropy_coeff: float = 0.01,
        critic_coeff: float = 0.5,
        deliberation_cost: float = 0.1,
        termination_coeff: float = 1.0,
        option_coeff: float = 1.0,
        gamma: float = 0.99,
        lmbda: float = 0.95,
        normalize_advantage: bool = False,
        option_loss: str = "clipped",
        normalize_option_advantage: bool = True,
        deliberation_cost_mode: str = "termination",
    ):
        super().__init__()
        if option_loss not in OPTION_LOSSES:
            raise ValueError(f"option_loss must be one of {OPTION_LOSSES}, got {option_loss!r}.")
        if deliberation_cost_mode not in DELIBERATION_COST_MODES:
            raise ValueError(f"deliberation_cost_mode must be one of {DELIBERATION_COST_MODES}, "
                             f"got {deliberation_cost_mode!r}.")
        if critic.num_options != actor.num_options:
            raise ValueError(
                f"actor has {actor.num_options} options but critic has {critic.num_options}."
            )
        if not 0.0 < clip_epsilon < 1.0:
            raise ValueError(f"clip_epsilon must be in (0, 1), got {clip_epsilon}.")
        for name, value in (
            ("entropy_coeff", entropy_coeff),
            ("option_entropy_coeff", option_entropy_coeff),
            ("critic_coeff", critic_coeff),
            ("termination_coeff", termination_coeff),
            ("option_coeff", option_coeff),
        ):
            if value < 0:
                raise ValueError(f"{name} must be >= 0, got {value}.")
        self.actor_network = actor
        self.critic_network = critic
        self.num_options = actor.num_options
        self.clip_epsilon = float(clip_epsilon)
        # clip in log space, as ClipPPOLoss: log(1 - ε) ≤ log r ≤ log(1 + ε)
        self._log_clip_low = math.log1p(-self.clip_epsilon)
        self._log_clip_high = math.log1p(self.clip_epsilon)
        self.entropy_coeff = float(entropy_coeff)
        self.option_entropy_coeff = float(option_entropy_coeff)
        self.critic_coeff = float(critic_coeff)
        self.deliberation_cost = float(deliberation_cost)
        self.termination_coeff = float(termination_coeff)
        self.option_coeff = float(option_coeff)
        self.normalize_advantage = normalize_advantage
        self.option_loss = option_loss
        self.normalize_option_advantage = normalize_option_advantage
        self.deliberation_cost_mode = deliberation_cost_mode
        # an ε-greedy selector reads the critic's Q: no policy-over-options gradient (it would train Q)
        self._learned_selector = not isinstance(actor.selector, EpsilonGreedyOptionSelector)
        self.gamma = gamma
        self.lmbda = lmbda
        # the actor's key names are the defaults: an OptionActor built with renamed OptionKeys needs no
        # second set_keys here (set_keys also rebuilds the advantage estimator with them)
        ak = actor.keys
        self.set_keys(action=ak.action, option=ak.option, prev_option=ak.prev_option, is_init=ak.is_init,
                      option_terminated=ak.option_terminated, action_log_prob=ak.action_log_prob,
                      option_log_prob=ak.option_log_prob)

    # ------------------------------------------------------------------ keys
    def _make_gae(self) -> None:
        k = self.tensor_keys
        self._gae = OptionAwareGAE(
            self.actor_network,
            self.critic_network,
            self.gamma,
            self.lmbda,
            option_key=k.option,
            reward_key=k.reward,
            done_key=k.done,
            terminated_key=k.terminated,
            advantage_key=k.advantage,
            value_target_key=k.value_target,
            value_key=k.value,
            switch_cost=self.deliberation_cost if self.deliberation_cost_mode == "switch" else 0.0,
            option_terminated_key=k.option_terminated,
            is_init_key=k.is_init,
        )

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        # every key the estimator reads or writes comes from tensor_keys: rebuild it on any change
        self._make_gae()

    @property
    def in_keys(self):
        k = self.tensor_keys
        obs = list(self.actor_network.keys.observation_keys)
        keys = obs + [k.action, k.option, k.prev_option, k.is_init, k.option_terminated,
                      k.action_log_prob, k.advantage, k.value_target]
        if self.num_options > 1 and self.option_loss == "clipped":
            keys.append(k.option_log_prob)
        return keys

    @property
    def out_keys(self):
        keys = ["loss_objective", "loss_entropy", "loss_critic"]
        if self.num_options > 1:
            keys += ["loss_termination", "loss_option", "loss_option_entropy"]
        diag = ["option_clip_fraction"] if self.num_options > 1 and self.option_loss == "clipped" else []
        return keys + ["clip_fraction", "kl_approx", "entropy", "option_entropy",
                       "termination_prob", "option_usage", "explained_variance", *diag]

    # ------------------------------------------------------------------ advantage
    def compute_advantage(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Option-aware GAE on a ``[..., T]`` batch, in place (no gradients)."""
        return self._gae(tensordict)

    def _get(self, td: TensorDictBase, key: NestedKey) -> torch.Tensor:
        value = td.get(key, None)
        if value is None:
            hint = " (call loss.compute_advantage(batch) first)" if key in (
                self.tensor_keys.advantage, self.tensor_keys.value_target) else ""
            raise KeyError(f"PPOCLoss expected the key {key!r} in the input tensordict{hint}.")
        return value

    # ------------------------------------------------------------------ loss
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        k = self.tensor_keys
        actor, critic = self.actor_network, self.critic_network
        obs = actor.observations(tensordict)
        option = self._get(tensordict, k.option)
        action = self._get(tensordict, k.action)
        old_log_prob = self._get(tensordict, k.action_log_prob)
        advantage = self._get(tensordict, k.advantage).reshape(option.shape)
        target = self._get(tensordict, k.value_target).reshape(option.shape)
        if self.normalize_advantage and advantage.numel() > 1:
            advantage = (advantage - advantage.mean()) / advantage.std().clamp_min(1e-6)

        # intra-option PPO on the stored (option, action); log-prob and entropy in one pass over
        # the option's parameters (IntraOptionPolicy.log_prob_entropy)
        log_prob, entropy = actor.intra_option_policy.log_prob_entropy(actor.action_params(*obs), option, action)
        log_weight = log_prob - old_log_prob
        ratio = log_weight.exp()
        clipped = log_weight.clamp(self._log_clip_low, self._log_clip_high)
        gain = torch.minimum(ratio * advantage, clipped.exp() * advantage)
        out = {
            "loss_objective": -gain.mean(),
            "loss_entropy": -self.entropy_coeff * entropy.mean(),
        }

        q_all = critic.values(*obs)
        # gather indices built once and shared by every per-option selection below
        opt_index = option.long().unsqueeze(-1) if option.dim() == q_all.dim() - 1 else None
        q = q_all.select(-1, 0) if self.num_options == 1 else _take(q_all, option, opt_index)
        out["loss_critic"] = self.critic_coeff * (q - target.to(q.dtype)).pow(2).mean()

        with torch.no_grad():
            usage = torch.nn.functional.one_hot(option.reshape(-1).long(), self.num_options).float().mean(0)
            diag = {
                "clip_fraction": (clipped != log_weight).float().mean(),
                "kl_approx": ((ratio - 1) - log_weight).mean(),
                "entropy": entropy.mean(),
                "option_usage": usage,
                "explained_variance": 1 - (target - q).var() / target.var().clamp_min(1e-8),
            }

        if self.num_options > 1:
            logits, betas = actor.option_heads(*obs)  # one pass of a shared π_Ω/β trunk
            log_pi = logits.log_softmax(-1)
            pi_all = log_pi.exp()
            q_det = q_all.detach()
            v = (pi_all.detach() * q_det).sum(-1)
            # termination: β of the option that was active before s_t
            prev = self._get(tensordict, k.prev_option)
            prev_index = prev.long().unsqueeze(-1) if prev.dim() == q_all.dim() - 1 else None
            not_init = (~self._get(tensordict, k.is_init).reshape(prev.shape)).to(q.dtype)
            beta_prev = _take(betas, prev, prev_index)
            term_adv = _take(q_det, prev, prev_index) - v + self.deliberation_cost
            out["loss_termination"] = self.termination_coeff * (beta_prev * term_adv * not_init).mean()
            # policy over options: where it picked the option (Q(s, ω) of the executed ω is q, detached)
            decision = self._get(tensordict, k.option_terminated).reshape(option.shape).to(q.dtype)
            n_decisions = decision.sum().clamp_min(1.0)
            option_adv = q.detach() - v
            option_log_pi = _take(log_pi, option, opt_index)
            if not self._learned_selector:
                out["loss_option"] = q.new_zeros(())
            elif self.option_loss == "pg":
                out["loss_option"] = -self.option_coeff * (option_log_pi * option_adv * decision).sum() / n_decisions
            else:
                if self.normalize_option_advantage:
                    mean = (option_adv * decision).sum() / n_decisions
                    std = (((option_adv - mean) ** 2 * decision).sum() / n_decisions).sqrt()
                    option_adv = (option_adv - mean) / std.clamp_min(1e-6)
                option_log_ratio = option_log_pi - self._get(tensordict, k.option_log_prob).reshape(option.shape)
                option_clipped = option_log_ratio.clamp(self._log_clip_low, self._log_clip_high)
                option_gain = torch.minimum(option_log_ratio.exp() * option_adv, option_clipped.exp() * option_adv)
                out["loss_option"] = -self.option_coeff * (option_gain * decision).sum() / n_decisions
                with torch.no_grad():
                    diag["option_clip_fraction"] = ((option_clipped != option_log_ratio).to(q.dtype)
                                                    * decision).sum() / n_decisions
            option_entropy = -(pi_all * log_pi).sum(-1)
            coeff = self.option_entropy_coeff if self._learned_selector else 0.0
            out["loss_option_entropy"] = -coeff * option_entropy.mean()
            with torch.no_grad():
                diag["option_entropy"] = option_entropy.mean()
                diag["termination_prob"] = (beta_prev * not_init).sum() / not_init.sum().clamp_min(1.0)
        else:
            zero = q.new_zeros(())
            diag["option_entropy"] = zero
            diag["termination_prob"] = zero
        out.update(diag)
        return TensorDict(out, batch_size=[])
