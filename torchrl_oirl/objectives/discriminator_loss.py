"""The recursive per-option AIRL discriminator loss (oIRL, Algorithm 1, lines 4–13)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey, unravel_key
from torch import distributions as D
from torch.nn.functional import softplus
from torchrl.envs import EnvBase

from torchrl_oirl.envs.lookahead import EnvLookahead
from torchrl_oirl.modules.discriminator import OptionAIRLDiscriminator
from torchrl_oirl.modules.intra_option import gather_option
from torchrl_oirl.modules.option_actor import OptionActor
from torchrl_oirl.objectives.common import OIRLLossModule

__all__ = ["RecursiveDiscriminatorLoss", "LOOKAHEAD_WEIGHTINGS"]

LOOKAHEAD_WEIGHTINGS = ("balanced", "paper")


class RecursiveDiscriminatorLoss(OIRLLossModule):
    """Per-option AIRL discriminator loss with the oIRL recursive lookahead.

    Per-step loss of option ω on a transition: ``l = −log D_ω`` for expert data and
    ``−log(1 − D_ω)`` for generated data, computed from ``logit = f_ω − log π_ω(a|s)``
    with ``softplus`` (BCE with logits). Expert demonstrations carry no option: each
    expert transition's per-option losses are weighted by π_Ω(ω|s) (``expert_weighting="soft"``,
    the paper's E_ω[·]) or assigned to argmax_ω π_Ω(ω|s) (``"hard"``).

    Recursion on a generated (s, a, s', ω) with s' not terminal (depth ``depth``)::

        L(s, a, s', ω) = l(s, a, s', ω) + γ [ β_ω(s') L(s', a'₁, s''₁, ω') + (1 − β_ω(s')) L(s', a'₂, s''₂, ω) ]
        ω' ~ π_Ω(·|s'),  a'₁ ~ π_ω'(·|s'),  a'₂ ~ π_ω(·|s')

    where s''₁, s''₂ come from real env steps from the stored simulator state of s'
    (:class:`~torchrl_oirl.envs.EnvLookahead`).

    **How the classes are weighed** (``lookahead_weighting``). The paper's loss (``"paper"``) is

        L_paper = E_expert[l_E] + E_roots[L(s, a, s', ω)]

    so every generated root carries mass 1 + γ + … (1 + γ at depth 1) against the expert's 1. At the
    game's fixed point (generator = expert) the optimal logit is then −log(1 + γ + …) (≈ −0.69 at
    γ = 0.99, depth 1) instead of 0: a constant per-step penalty in the learned reward, which pushes
    policies to end episodes early wherever they can. The default, ``"balanced"``, divides the
    generated side by its total lookahead mass W = Σ (root weight 1 + Σ_levels γ^d·branch weight):

        L_balanced = E_expert[l_E] + Σ_roots L(s, a, s', ω) / Σ_roots W(s, a, s', ω)

    i.e. the generated class is the mass-weighted mixture of root and lookahead transitions with total
    weight 1, as the expert's; its fixed point is logit 0 (tested at depth 1 and 2). At depth 0 both
    forms are plain AIRL.

    Each level is one batched env call; β, the sampled options
    and actions carry no gradient (the policy and the env get none); the recursion stops
    at terminal states. ``depth=0`` is plain per-option AIRL (with K = 1, AIRL itself).
    Expert transitions are not expanded (lookahead actions come from the policy, so they
    would be generated samples). Lookahead sampling is always stochastic.

    The input holds two flat transition batches: ``td["expert"]`` and ``td["generated"]``
    (balanced: the trainer samples as many expert transitions as it collected).

    Outputs: ``loss_discriminator`` and detached diagnostics ``expert_accuracy``,
    ``generated_accuracy``, ``expert_d``, ``generated_d`` (mean D), ``mean_logit``,
    ``lookahead_count`` (env steps taken), ``lookahead_mass`` (mean lookahead weight per expanded root,
    Σ γ^d·β-branch weights), ``expert_option_entropy`` (of the expert weights).

    Args:
        discriminator (OptionAIRLDiscriminator): g_ω and h.
        actor (OptionActor): the current policy over options (read only).

    Keyword Args:
        depth (int): recursion depth (0 = AIRL per option).
        gamma (float): the recursion discount (defaults to the discriminator's γ).
        lookahead_env_fn: ``fn(num_envs) -> env`` building a state-restoring env (needed if depth > 0).
        lookahead_samples (int, optional): expand only this many random generated transitions
            (the recursive part is averaged over them, so the estimate stays unbiased).
        expert_weighting (str): ``"soft"`` or ``"hard"``.
        lookahead_weighting (str): ``"balanced"`` (default: the generated class has total weight 1, as the
            expert's) or ``"paper"`` (the paper's literal sum; biases the reward by −log(1 + γ + …)).

    Example:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl_oirl.modules import (MLPEncoder, OptionSelector, TerminationHead,
        ...     GaussianIntraOptionPolicy, OptionActor, OptionAIRLDiscriminator)
        >>> from torchrl_oirl.objectives import RecursiveDiscriminatorLoss
        >>> K, obs_dim, act_dim, n = 2, 3, 1, 16
        >>> actor = OptionActor(OptionSelector(MLPEncoder(obs_dim), K), TerminationHead(MLPEncoder(obs_dim), K),
        ...                     GaussianIntraOptionPolicy(MLPEncoder(obs_dim), K, act_dim))
        >>> disc = OptionAIRLDiscriminator(obs_dim, K)
        >>> def transitions():
        ...     return TensorDict({"observation": torch.randn(n, obs_dim), "action": torch.rand(n, act_dim) * 1.8 - 0.9,
        ...                        "option": torch.randint(0, K, (n,)), "action_log_prob": torch.zeros(n),
        ...                        "next": {"observation": torch.randn(n, obs_dim),
        ...                                 "terminated": torch.zeros(n, 1, dtype=torch.bool)}}, [n])
        >>> loss = RecursiveDiscriminatorLoss(disc, actor, depth=0)
        >>> out = loss(TensorDict({"expert": transitions(), "generated": transitions()}, []))
        >>> out["loss_discriminator"].backward()
    """

    @dataclass
    class _AcceptedKeys:
        """Configurable keys; action, option and action_log_prob default to the actor's
        :class:`~torchrl_oirl.modules.OptionKeys`.

        Attributes:
            expert, generated: the two sub-tensordicts of the input.
            action, option, action_log_prob: per transition (option/log-prob on generated data).
            terminated: whether s' is terminal (``("next", "terminated")``).
        """

        expert: NestedKey = "expert"
        generated: NestedKey = "generated"
        action: NestedKey = "action"
        option: NestedKey = "option"
        action_log_prob: NestedKey = "action_log_prob"
        terminated: NestedKey = ("next", "terminated")

    tensor_keys: _AcceptedKeys
    default_keys = _AcceptedKeys

    def __init__(
        self,
        discriminator: OptionAIRLDiscriminator,
        actor: OptionActor,
        *,
        depth: int = 0,
        gamma: float | None = None,
        lookahead_env_fn: Callable[[int], EnvBase] | None = None,
        lookahead_samples: int | None = None,
        expert_weighting: str = "soft",
        lookahead_weighting: str = "balanced",
    ):
        super().__init__()
        if discriminator.num_options != actor.num_options:
            raise ValueError(
                f"discriminator has {discriminator.num_options} options but the actor has {actor.num_options}."
            )
        if not isinstance(depth, int) or depth < 0:
            raise ValueError(f"depth must be a non-negative integer, got {depth!r}.")
        if depth > 0 and lookahead_env_fn is None:
            raise ValueError("depth > 0 needs lookahead_env_fn, a function num_envs -> state-restoring env.")
        if expert_weighting not in ("soft", "hard"):
            raise ValueError(f"expert_weighting must be 'soft' or 'hard', got {expert_weighting!r}.")
        if lookahead_weighting not in LOOKAHEAD_WEIGHTINGS:
            raise ValueError(f"lookahead_weighting must be one of {LOOKAHEAD_WEIGHTINGS}, got {lookahead_weighting!r}.")
        if lookahead_samples is not None and lookahead_samples < 1:
            raise ValueError(f"lookahead_samples must be >= 1, got {lookahead_samples} (None expands every "
                             "generated transition).")
        self.discriminator = discriminator
        # read-only: referenced, not a submodule, so its parameters are not this loss's (an optimiser
        # over loss.parameters() trains the discriminator only); _apply still moves it with .to()
        self._reference("actor", actor)
        self.depth = depth
        self.gamma = discriminator.gamma if gamma is None else float(gamma)
        self.lookahead_samples = lookahead_samples
        self.expert_weighting = expert_weighting
        self.lookahead_weighting = lookahead_weighting
        self.lookahead = (
            EnvLookahead(lookahead_env_fn, actor.keys.observation_keys) if lookahead_env_fn is not None else None
        )
        # the actor's key names are the defaults (one key namespace)
        ak = actor.keys
        self.set_keys(action=ak.action, option=ak.option, action_log_prob=ak.action_log_prob)

    @property
    def actor(self) -> OptionActor:
        return self._referenced_module("actor")

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    @property
    def in_keys(self):
        return [self.tensor_keys.expert, self.tensor_keys.generated]

    @property
    def out_keys(self):
        return ["loss_discriminator", "expert_accuracy", "generated_accuracy", "expert_d", "generated_d",
                "mean_logit", "lookahead_count", "lookahead_mass", "expert_option_entropy"]

    # ------------------------------------------------------------------ pieces
    def _obs(self, td: TensorDictBase, next_: bool = False) -> list[torch.Tensor]:
        return self.actor.observations(td, next_=next_)

    def _get(self, td: TensorDictBase, key: NestedKey, what: str) -> torch.Tensor:
        value = td.get(key, None)
        if value is None:
            raise KeyError(f"RecursiveDiscriminatorLoss expected {key!r} in the {what} transitions.")
        return value

    def generated_keys(self) -> list[NestedKey]:
        """What :meth:`forward` reads of a generated transition: observations, action, option, action log-prob,
        the terminal flag, the next observations and, with a lookahead, the simulator state it restarts from —
        what a store of past transitions must keep (:class:`~torchrl_oirl.trainers.DiscriminatorHook`'s replay)."""
        k = self.tensor_keys
        obs = list(self.actor.keys.observation_keys)
        state = self.lookahead.state_keys_for() if self.depth > 0 else []
        return [*obs, k.action, k.option, k.action_log_prob, k.terminated,
                *(unravel_key(("next", key)) for key in (*obs, *state))]

    @torch.no_grad()
    def rescore(self, generated: TensorDictBase) -> TensorDictBase:
        """``generated`` with its action log-prob, log π_ω(a|s) of the executed option, recomputed under the
        current policy, in place: transitions an earlier policy collected (a replay of past batches) enter the
        logit ``f − log π`` with the policy the discriminator is now trained against, as AIRL's own code does."""
        k = self.tensor_keys
        action = self._get(generated, k.action, "generated")
        log_pi = self.actor.all_options_log_prob(generated, action)
        generated.set(k.action_log_prob, gather_option(log_pi, self._get(generated, k.option, "generated"), -1))
        return generated

    def expert_logits(self, expert: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-option logits ``[N, K]`` on expert transitions and their option weights (no grad)."""
        k = self.tensor_keys
        obs, next_obs = self._obs(expert), self._obs(expert, True)
        action = self._get(expert, k.action, "expert")
        with torch.no_grad():
            log_pi = self.actor.all_options_log_prob(expert, action)
            option_logits = self.actor.option_logits(*obs)
            if self.expert_weighting == "soft":
                weights = option_logits.softmax(-1)
            else:
                weights = torch.nn.functional.one_hot(option_logits.argmax(-1), self.actor.num_options).to(log_pi.dtype)
        f = self.discriminator.f(obs, action, next_obs, self._get(expert, k.terminated, "expert"))
        return self.discriminator.logits(f, log_pi), weights

    def generated_logits(self, generated: TensorDictBase) -> torch.Tensor:
        """Logit of the executed option on generated transitions: ``[N]``."""
        k = self.tensor_keys
        obs, next_obs = self._obs(generated), self._obs(generated, True)
        action = self._get(generated, k.action, "generated")
        f = self.discriminator.f(obs, action, next_obs, self._get(generated, k.terminated, "generated"))
        return self.discriminator.option_logit(
            f, self._get(generated, k.action_log_prob, "generated"), self._get(generated, k.option, "generated")
        )

    def lookahead_loss(self, generated: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor, int]:
        """γ-discounted, β-weighted generated losses of the lookahead levels and their total weight,
        each averaged over the expanded roots; returns ``(loss, mass, env_steps)``."""
        k = self.tensor_keys
        actor, disc, look = self.actor, self.discriminator, self.lookahead
        n = generated.shape[0]
        if self.lookahead_samples is not None and self.lookahead_samples < n:
            generated = generated[torch.randperm(n, device=generated.device)[: self.lookahead_samples]]
        n_roots = generated.shape[0]
        state_keys = look.state_keys_for()
        obs_keys = actor.keys.observation_keys
        nxt = generated.get("next")
        for key in state_keys:
            if key not in nxt.keys(True):
                raise KeyError(
                    f"Generated transitions lack ('next', {key!r}): collect with an env that records "
                    "its simulator state (torchrl_oirl.envs.make_env) to use depth > 0."
                )
        frontier = nxt.select(*obs_keys, *state_keys)
        frontier.set("option", generated.get(k.option))
        frontier.set("weight", torch.ones(n_roots, device=generated.device))
        alive = ~self._get(generated, k.terminated, "generated").reshape(n_roots)
        total = generated.get(k.action_log_prob).new_zeros(())
        mass = total.new_zeros(())
        steps = 0
        for _ in range(self.depth):
            frontier = frontier[alive]
            m = frontier.shape[0]
            if m == 0:
                break
            with torch.no_grad():
                obs = [frontier.get(key) for key in obs_keys]
                option = frontier.get("option")
                weight = frontier.get("weight")
                if actor.num_options == 1:
                    # one option: the "new option" branch is the same option, with weight 1
                    options, beta = option, torch.ones_like(weight)
                    branch_weight = weight * self.gamma
                    rep = 1
                else:
                    logits, betas = actor.option_heads(*obs)  # a shared π_Ω/β trunk runs once
                    beta = gather_option(betas, option, -1)
                    new_option = D.Categorical(logits=logits).sample()
                    options = torch.cat([new_option, option])
                    branch_weight = torch.cat([weight * self.gamma * beta, weight * self.gamma * (1 - beta)])
                    rep = 2
                branch = frontier.select(*obs_keys, *state_keys)
                if rep == 2:
                    branch = torch.cat([branch, branch], 0)
                branch_obs = [branch.get(key) for key in obs_keys]
                # a ~ π_ω(·|s') and its log-prob (stochastic whatever the exploration type)
                action, log_pi = actor.intra_option_policy.sample(actor.action_params(*branch_obs), options,
                                                                  explore=True)
                out = look.step(branch, action)
                steps += branch.shape[0]
            terminated = out.get("terminated")
            f = disc.f(branch_obs, action, [out.get(key) for key in obs_keys], terminated)
            logit = disc.option_logit(f, log_pi, options)
            total = total + (branch_weight * softplus(logit)).sum()
            mass = mass + branch_weight.sum()
            frontier = out.select(*obs_keys, *state_keys)
            frontier.set("option", options)
            frontier.set("weight", branch_weight)
            alive = ~terminated.reshape(-1) & (branch_weight > 0)
        return total / n_roots, mass / n_roots, steps

    # ------------------------------------------------------------------ loss
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        k = self.tensor_keys
        expert = tensordict.get(k.expert, None)
        generated = tensordict.get(k.generated, None)
        if expert is None or generated is None:
            raise KeyError(
                f"RecursiveDiscriminatorLoss expects sub-tensordicts {k.expert!r} and {k.generated!r}, "
                f"got keys {list(tensordict.keys())}."
            )
        expert, generated = expert.reshape(-1), generated.reshape(-1)
        logit_e, weights = self.expert_logits(expert)
        loss_e = (weights * softplus(-logit_e)).sum(-1)  # −Σ_ω π_Ω(ω|s) log D_ω
        logit_g = self.generated_logits(generated)
        loss_g = softplus(logit_g)  # −log(1 − D_ω)
        loss_generated = loss_g.mean()
        steps, mass = 0, loss_g.new_zeros(())
        if self.depth > 0:
            extra, mass, steps = self.lookahead_loss(generated)
            loss_generated = loss_generated + extra
            if self.lookahead_weighting == "balanced":
                # per root: its own weight 1 plus the lookahead's mean mass (see the class docstring)
                loss_generated = loss_generated / (1 + mass)
        loss = loss_e.mean() + loss_generated
        with torch.no_grad():
            ent = -(weights * weights.clamp_min(1e-12).log()).sum(-1).mean()
            out = {
                "loss_discriminator": loss,
                "expert_accuracy": (weights * (logit_e > 0).to(weights.dtype)).sum(-1).mean(),
                "generated_accuracy": (logit_g < 0).float().mean(),
                "expert_d": (weights * torch.sigmoid(logit_e)).sum(-1).mean(),
                "generated_d": torch.sigmoid(logit_g).mean(),
                "mean_logit": torch.cat([(weights * logit_e).sum(-1), logit_g]).mean(),
                "lookahead_count": torch.tensor(float(steps)),
                "lookahead_mass": mass.detach(),
                "expert_option_entropy": ent,
            }
        return TensorDict(out, batch_size=[])
