"""The settings every oIRL recipe shares, as one typed config object, and their checks.

A recipe's config subclasses :class:`OIRLTrainingConfig`, adds its envs, budget (``total_frames``)
and run dir, and is passed whole to the pieces that need it. A new setting is one field here
(its help, default and, if it needs one, its check in :meth:`OIRLTrainingConfig.validate`) plus its use.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields

from torchrl_oirl.objectives.discriminator_loss import LOOKAHEAD_WEIGHTINGS
from torchrl_oirl.runs.common import family_defaults, learner_env_params
from torchrl_oirl.runs.option_settings import OptionSettings, option_settings_from

__all__ = ["OIRLTrainingConfig", "TRAIN_FIELDS", "validate_training_fields"]


@dataclass
class OIRLTrainingConfig:
    """The settings every oIRL recipe shares; each recipe's config adds its envs, budget and run dir."""

    options: tuple[int, ...] = field(default=(1, 2, 4), metadata={"help": "numbers of options (1 = AIRL)"})
    depth: int = field(default=1, metadata={"help": "recursion depth of the oIRL rows' discriminator loss (K > 1)"})
    airl_depth: int = field(default=0, metadata={"help": "recursion depth of the AIRL (K=1) row (the paper's "
                                                         "baseline is primitive AIRL: 0)"})
    num_demos: int = field(default=50, metadata={"help": "expert trajectories (paper: 50)"})
    eval_episodes: int = field(default=10, metadata={"help": "episodes per transfer evaluation (paper: 100 on "
                                                             "MuJoCo, 10 on MiniGrid)"})
    lookahead_samples: int = field(default=512, metadata={"help": "transitions expanded by the lookahead (0 = all)"})
    disc_steps: int = field(default=1, metadata={"help": "discriminator updates per batch"})
    deliberation_cost: float = field(default=0.1, metadata={"help": "PPOC deliberation cost ξ"})
    deliberation_cost_mode: str = field(default="termination", metadata={
        "help": "termination (the paper: ξ in the termination advantage) | switch (also charged in the reward "
                "at every switch, as PPOC's code)"})
    option_loss: str = field(default="clipped", metadata={
        "help": "π_Ω update: clipped (PPO surrogate on the stored option log-prob) | pg (the paper's plain "
                "policy gradient)"})
    option_entropy_coeff: float = field(default=1.0, metadata={"help": "π_Ω entropy bonus (the paper's PPOC: 0.01; "
                                                                       "1.0 keeps both options sampled)"})
    option_selection: str = field(default="softmax", metadata={"help": "softmax (learned π_Ω) | epsilon_greedy "
                                                                        "(over Q(s, ω))"})
    epsilon: float = field(default=0.1, metadata={"help": "ε of epsilon_greedy option selection"})
    termination_lr: float = field(default=1e-6, metadata={"help": "termination head's step size (0 = the policy's); "
                                                                  "when set, β reads stop-gradient trunk features"})
    diversity_coeff: float = field(default=0.0, metadata={
        "help": "λ of the mutual-information bonus λ·(log q(ω|s) − log p(ω)) between options and states (0 = off)"})
    initial_termination_prob: float = field(default=0.0, metadata={
        "help": "β's initial level (options start temporally extended, ~1/p steps; 0 = the plain init, β ≈ 0.5)"})
    normalize_option_advantage: bool = field(default=True, metadata={
        "help": "standardise π_Ω's advantage Q(s,ω) − V(s) over the decision points (clipped update)"})
    lookahead_weighting: str = field(default="balanced", metadata={
        "help": "balanced (generated class weighs as much as the expert's) | paper (the literal sum, which "
                "biases the reward by -log(1+γ+…))"})
    disc_lr: float = field(default=1e-3, metadata={"help": "discriminator step size (paper: 1e-3)"})
    disc_replay: int = field(default=0, metadata={
        "help": "past batches the discriminator also trains against, as many of their transitions as this batch's "
                "(AIRL's code: fusion; 0 = this batch only, the paper)"})
    seed: int = field(default=0, metadata={"help": "seed"})
    device: str = field(default="cpu", metadata={"help": "device of the networks"})
    logger: str = field(default="csv", metadata={"help": "csv | wandb | none"})
    collector: str = field(default="single", metadata={"help": "single | multisync | ray"})
    num_workers: int = field(default=2, metadata={"help": "collector workers for multisync/ray"})
    threads: int = field(default=1, metadata={"help": "torch threads"})
    compile: bool = field(default=False, metadata={
        "help": "torch.compile the update's minibatch steps (~2x faster updates on CPU, after ~10-60 s of "
                "compilation; float rounding differs from eager)"})
    progress: bool = field(default=True, metadata={"help": "progress bars"})
    fixed_horizon: bool = field(default=False, metadata={
        "help": "the learner's own envs (collection, lookahead, and reward transfer's training on the targets) run "
                "every episode to its time limit instead of ending it when the body falls (imitation's seals "
                "setting: no survival bias, results/survival_bias/); evaluation keeps each env's own termination; "
                "reward transfer then also trains on the learned reward standardised over random-action steps on the "
                "target (at a fixed horizon that leaves its best policy unchanged). MuJoCo bodies only"})
    paper_policies: bool = field(default=True, metadata={
        "help": "also evaluate the paper-budget policies bundled for the source env (torchrl_oirl/paper_policies) "
                "and print their table beside this run's rows"})

    def validate(self) -> None:
        """:func:`validate_training_fields` (``ValueError``); a recipe's config extends it with its own checks."""
        validate_training_fields(self)

    def option_settings(self) -> OptionSettings:
        """How the policy over options is trained (:class:`~torchrl_oirl.runs.option_settings.OptionSettings`)."""
        return option_settings_from(self)


TRAIN_FIELDS = (*(f.name for f in fields(OIRLTrainingConfig)), "total_frames")
"""Config fields the shared pieces read: :class:`OIRLTrainingConfig`'s and the budget ``total_frames``,
which each recipe declares with its own default."""


def validate_training_fields(cfg) -> None:
    """The checks every oIRL recipe config shares (raises ``ValueError``)."""
    if not cfg.options or any(k < 1 for k in cfg.options):
        raise ValueError(f"options must be positive integers, got {cfg.options}")
    if len(set(cfg.options)) != len(cfg.options):
        raise ValueError(f"options must be distinct, got {cfg.options}")
    if cfg.depth < 0 or cfg.airl_depth < 0:
        raise ValueError(f"depth and airl_depth must be >= 0, got {cfg.depth} and {cfg.airl_depth}")
    if cfg.disc_replay < 0:
        raise ValueError(f"disc_replay must be >= 0 (0 trains the discriminator against this batch only), "
                         f"got {cfg.disc_replay}")
    for name in ("total_frames", "num_demos", "eval_episodes", "disc_steps"):
        if getattr(cfg, name) < 1:
            raise ValueError(f"{name} must be >= 1, got {getattr(cfg, name)}")
    if cfg.lookahead_samples < 0:
        raise ValueError(f"lookahead_samples must be >= 0 (0 expands every generated transition), "
                         f"got {cfg.lookahead_samples}")
    for name in ("source_env", "env"):  # an env name first: a typo must not read as "no expert for it"
        if isinstance(getattr(cfg, name, None), str):
            family_defaults(getattr(cfg, name))
    for name in ("targets", "envs"):
        for env in getattr(cfg, name, ()) or ():
            family_defaults(env)
    option_settings_from(cfg)  # validates the option mechanisms' fields
    if getattr(cfg, "fixed_horizon", False):
        for name in ("source_env", "env"):
            if isinstance(getattr(cfg, name, None), str):
                learner_env_params(getattr(cfg, name), True)
        for name in ("envs", "targets"):  # the targets: reward transfer trains on them
            for env in getattr(cfg, name, ()) or ():
                learner_env_params(env, True)
    if cfg.lookahead_weighting not in LOOKAHEAD_WEIGHTINGS:
        raise ValueError(f"lookahead_weighting must be one of {LOOKAHEAD_WEIGHTINGS}, got {cfg.lookahead_weighting!r}")
    if not cfg.disc_lr > 0:
        raise ValueError(f"disc_lr must be > 0, got {cfg.disc_lr}")
    if cfg.logger not in ("csv", "wandb", "none"):
        raise ValueError(f"logger must be csv, wandb or none, got {cfg.logger!r}")
    if cfg.collector not in ("single", "multisync", "ray"):
        raise ValueError(f"collector must be single, multisync or ray, got {cfg.collector!r}")
    for name in ("ground_truth_frames", "reward_transfer_frames"):
        if getattr(cfg, name, 0) < 0:
            raise ValueError(f"{name} must be >= 0, got {getattr(cfg, name)}")
