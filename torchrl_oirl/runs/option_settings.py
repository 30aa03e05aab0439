"""How the policy over options is trained: the mechanisms that keep options alive, in one typed object.

Each field maps onto :class:`~torchrl_oirl.objectives.PPOCLoss`,
:func:`~torchrl_oirl.modules.make_option_actor_critic` or the trainer; :data:`PAPER_OPTIONS` is the
paper's literal PPOC (plain policy gradient for π_Ω, ξ = 0.1 on the termination advantage only).

The defaults come from ``benchmarks/option_ablation.py`` (``results/option_ablation/``): β on
stop-gradient features at step size 1e-6 (so it stays near its initial 0.5, as in PPOC's code, whose β
step size is 5e-7) and π_Ω entropy 1.0. Every other mechanism tried let one option take all steps
within ~10k steps on LavaCrossing-M; with these, oIRL solved LavaCrossing-M and FlowerMaze-R on
every seed at 500k steps (K=2: 6 of 6, K=4: 6 of 6; the former defaults, :data:`CLIPPED_OPTIONS`: 0 of 1
on LavaCrossing-M), the smaller K=2 option taking ≥ 15 % of the steps in 2 of those 6 runs, and on Ant
(K=4, 200k steps) ≥ 2 options ≥ 10 % of the steps on 3 of 3 seeds (the former defaults: 1 of 3). With
β ≈ 0.5 the options last 2–11 steps: alive, not yet temporally extended (see
``initial_termination_prob``), and their switches are no more frequent at the mazes' sub-task
boundaries than chance.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from torchrl_oirl.modules.factory import OPTION_SELECTIONS, check_initial_termination_prob
from torchrl_oirl.objectives.ppoc import DELIBERATION_COST_MODES, OPTION_LOSSES

__all__ = ["OptionSettings", "PAPER_OPTIONS", "CLIPPED_OPTIONS", "option_settings_from"]


@dataclass(frozen=True)
class OptionSettings:
    """Attributes:
        option_loss: π_Ω's update, ``"clipped"`` (PPO surrogate on the stored option log-prob, standardised
            option advantage) or ``"pg"`` (the paper's plain policy gradient).
        normalize_option_advantage: standardise Q(s, ω) − V(s) over the batch's decision points for the
            ``"clipped"`` update (standardising turns a systematic but tiny Q difference into a unit-scale push
            that no entropy bonus of a fixed size resists).
        option_entropy_coeff: π_Ω's entropy bonus.
        deliberation_cost: ξ.
        deliberation_cost_mode: ``"termination"`` (the paper: ξ in the termination advantage) or ``"switch"``
            (PPOC's code: also charged in the reward at every switch).
        option_selection: ``"softmax"`` (learned π_Ω) or ``"epsilon_greedy"`` (over Q(s, ω)).
        epsilon: ε of ``"epsilon_greedy"``.
        termination_lr: the termination head's own Adam step size (``None``: the policy's); when set, β also
            reads stop-gradient trunk features (PPOC's code), so nothing β's loss moves learns faster.
        diversity_coeff: λ of the mutual-information bonus λ·(log q(ω|s) − log p(ω)) that keeps options
            distinguishable (:class:`~torchrl_oirl.trainers.OptionDiversityHook`); 0 = off.
        initial_termination_prob: β's initial level (its output bias at ``logit(p)``; ``None``: ≈ 0.5), so
            options start temporally extended; with a tiny ``termination_lr`` β stays near it.
    """

    option_loss: str = "clipped"
    normalize_option_advantage: bool = True
    option_entropy_coeff: float = 1.0
    deliberation_cost: float = 0.1
    deliberation_cost_mode: str = "termination"
    option_selection: str = "softmax"
    epsilon: float = 0.1
    termination_lr: float | None = 1e-6
    diversity_coeff: float = 0.0
    initial_termination_prob: float | None = None

    def __post_init__(self) -> None:
        for name, value, allowed in (("option_loss", self.option_loss, OPTION_LOSSES),
                                     ("deliberation_cost_mode", self.deliberation_cost_mode, DELIBERATION_COST_MODES),
                                     ("option_selection", self.option_selection, OPTION_SELECTIONS)):
            if value not in allowed:
                raise ValueError(f"{name} must be one of {allowed}, got {value!r}.")
        if self.option_entropy_coeff < 0 or self.deliberation_cost < 0 or self.diversity_coeff < 0:
            raise ValueError("option_entropy_coeff, deliberation_cost and diversity_coeff must be >= 0, got "
                             f"{self.option_entropy_coeff}, {self.deliberation_cost} and {self.diversity_coeff}.")
        if not 0.0 <= self.epsilon <= 1.0:
            raise ValueError(f"epsilon must be in [0, 1], got {self.epsilon}.")
        check_initial_termination_prob(self.initial_termination_prob)
        if self.termination_lr is not None and not self.termination_lr > 0:
            raise ValueError(f"termination_lr must be > 0 (or None for the policy's), got {self.termination_lr}.")

    def loss_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :class:`~torchrl_oirl.objectives.PPOCLoss`."""
        return {"option_loss": self.option_loss, "normalize_option_advantage": self.normalize_option_advantage,
                "option_entropy_coeff": self.option_entropy_coeff,
                "deliberation_cost": self.deliberation_cost, "deliberation_cost_mode": self.deliberation_cost_mode}

    def policy_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :func:`~torchrl_oirl.modules.make_option_actor_critic`."""
        return {"option_selection": self.option_selection, "epsilon": self.epsilon,
                "detach_termination": self.termination_lr is not None,
                "initial_termination_prob": self.initial_termination_prob}


PAPER_OPTIONS = OptionSettings(option_loss="pg", option_entropy_coeff=0.01, termination_lr=None)
"""The paper's PPOC as written: plain π_Ω policy gradient, π_Ω entropy 0.01, one step size for every head,
ξ = 0.1 on the termination advantage."""

CLIPPED_OPTIONS = OptionSettings(option_entropy_coeff=0.01, termination_lr=None)
"""The library's defaults before the option ablation (clipped π_Ω surrogate, π_Ω entropy 0.01, β at the
policy's step size): options collapse to one within ~10k steps on LavaCrossing-M."""


def option_settings_from(cfg) -> OptionSettings:
    """The :class:`OptionSettings` of a recipe config that declares (some of) its fields."""
    defaults = OptionSettings()
    given = {name: getattr(cfg, name) for name in defaults.__dataclass_fields__ if hasattr(cfg, name)}
    if given.get("termination_lr") == 0:
        given["termination_lr"] = None  # CLI spelling of "the policy's"
    if given.get("initial_termination_prob") == 0:
        given["initial_termination_prob"] = None  # CLI spelling of "the plain initialisation"
    return replace(defaults, **given)
