"""Train an expert with SAC on the ground-truth reward of a continuous-action env (CleanRL-style, TorchRL pieces).

    python recipes/train_expert_sac.py --env Ant --total-frames 1000000 --seed 0
    python recipes/train_expert_sac.py --env Ant --export runs/expert-sac-Ant-s0/Ant-sac.pt   # an expert file

SAC v2 (Haarnoja et al. 2018, "Soft Actor-Critic Algorithms and Applications"): twin Q networks with
Polyak-averaged targets, a tanh-squashed Gaussian actor, the entropy coefficient α tuned towards the
target entropy −dim(A); one gradient step per env step (``--utd``) after ``--learning-starts`` steps of
uniformly random actions. PPO plateaus in the tens on this repo's Ant reward; SAC is the expert recipe
that gets past 1000 there.

The exported file is an ordinary one-option expert: an :class:`~torchrl_oirl.modules.OptionActor` built by
``make_option_actor_critic(env, 1, num_cells=..., normalize_observations=False, distribution="tanh_normal",
state_dependent_scale=True)``, which ``load_expert``, ``collect_demonstrations`` and ``evaluate_policy``
use unchanged. SAC trains that very actor: the SAC policy (TorchRL's ``ProbabilisticActor`` with a
``TanhNormal``) reads ``(loc, scale)`` of option 0 from the option actor's intra-option Gaussian policy
(:class:`OptionZeroGaussian`), so both share one set of parameters, and the env is stepped by the
option actor itself (RANDOM exploration), i.e. by the policy that gets exported.

Checkpoints: ``<run_dir>/checkpoints/latest.pt`` every ``--checkpoint-every`` frames and at the end
(actor and its ``make_option_actor_critic`` keywords, Q networks and their targets, α, the optimiser, the
frame count, the learning curve, the RNG states); rerunning the same command resumes from it, and a finished run goes straight to the final
evaluation. The replay buffer is *not* saved (1M Ant transitions are ~0.9 GB): after a resume the buffer
refills for ``--learning-starts`` frames with the current policy (no updates meanwhile), so a resumed
run is not bit-identical to an uninterrupted one. ``--init-from <another run>/checkpoints/latest.pt`` starts a new
run from another run's networks instead of random ones: a skill fine-tuned on another body.

Outputs: ``<run_dir>/config.json``, ``curve.csv`` (frames, deterministic eval return), the CSV scalars
of the logger, ``results.json``, with ``--export`` the expert ``.pt`` + ``.json`` and with ``--snapshot-every``
the policy every so many frames as expert files under ``snapshots/``.
"""
from __future__ import annotations

import json
import math
import shlex
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator
from torchrl.objectives import SACLoss, SoftUpdate

from torchrl_oirl.cli import parse_config, save_config
from torchrl_oirl.data.demos import atomic_file
from torchrl_oirl.envs import innermost_env
from torchrl_oirl.experts import save_expert
from torchrl_oirl.modules import OptionActor, make_option_actor_critic
from torchrl_oirl.runs import family_defaults, git_commit, make_training_env
from torchrl_oirl.trainers import CheckpointError, evaluate_policy, load_checkpoint, save_checkpoint, seed_everything
from torchrl_oirl.trainers.checkpoint import capture_rng_state, env_rng_state, restore_rng_state, set_env_rng_state
from torchrl_oirl.trainers.logging import log_metrics, make_logger, rewrite_csv_logs
from torchrl_oirl.trainers.on_policy import EVAL_SEED_OFFSET

CHECKPOINT_FORMAT = 1
# the transition entries SAC reads (the option keys the option env adds are not stored)
STORED_KEYS = ("observation", "action", ("next", "observation"), ("next", "reward"), ("next", "done"),
               ("next", "terminated"))


@dataclass
class SACExpertConfig:
    """Expert training with SAC on the ground-truth reward (defaults: the SAC paper / CleanRL for MuJoCo)."""

    env: str = field(default="Ant", metadata={"help": "registered continuous-action env (torchrl_oirl.envs.registered_envs())"})
    total_frames: int = field(default=1_000_000, metadata={"help": "environment steps"})
    learning_starts: int = field(default=5000, metadata={"help": "uniformly random actions (and no updates) for this many "
                                                                 "steps; after a resume, steps that refill the buffer"})
    batch_size: int = field(default=256, metadata={"help": "transitions per gradient step"})
    buffer_size: int = field(default=1_000_000, metadata={"help": "replay buffer capacity (transitions)"})
    gamma: float = field(default=0.99, metadata={"help": "discount"})
    tau: float = field(default=0.005, metadata={"help": "Polyak factor of the target Q networks"})
    actor_lr: float = field(default=3e-4, metadata={"help": "Adam step size of the actor"})
    q_lr: float = field(default=3e-4, metadata={"help": "Adam step size of the Q networks"})
    alpha_lr: float = field(default=3e-4, metadata={"help": "Adam step size of log α (tuned towards entropy −dim(A))"})
    alpha_init: float = field(default=1.0, metadata={"help": "initial entropy coefficient α"})
    utd: float = field(default=1.0, metadata={"help": "gradient steps per env step (update-to-data ratio)"})
    num_envs: int = field(default=1, metadata={"help": "envs stepped in one batch (each step adds num_envs transitions)"})
    num_cells: tuple[int, ...] = field(default=(256, 256), metadata={"help": "hidden sizes of the actor (the expert's trunk)"})
    q_num_cells: tuple[int, ...] = field(default=(256, 256), metadata={"help": "hidden sizes of each Q network (ReLU)"})
    goals_per_episode: int = field(default=0, metadata={
        "help": "AntGoal envs: goals to reach per episode (0 = the env's own, 1). More teaches the skill to chain "
                "goals, which a waypoint expert needs (a one-goal skill reached 3 chained goals in 5 of 10 episodes)"})
    healthy_reward: float | None = field(default=None, metadata={
        "help": "bodies with a healthy bonus (Ant, AntGoal and their variants): the bonus per step alive; default the "
                "env's own (the paper's 0.05). Gymnasium's 1.0 makes ending the episode (torso out of its healthy "
                "height range) cost ~100 in value: the AntGoal skill of the waypoint experts trains with it. Needs "
                "--goals-per-episode > 1 on AntGoal (one goal: reaching it would end the episode and forgo the bonus)"})
    healthy_upright: bool = field(default=False, metadata={
        "help": "Ant bodies: healthy also needs the torso upright, so turning upside down ends the episode and its "
                "bonus. On its back an Ant stays inside its healthy height range, unable to right itself, and the "
                "AntGoal skill at 620k steps ended 16 of 40 composed Ant-Maze / Ant-Push episodes there "
                "(results/goal_ant/); default the paper's rule (height only)"})
    healthy_z_margin: float = field(default=0.0, metadata={
        "help": "Ant bodies: train with the top of the body's healthy torso-height range lowered by this many metres "
                "(the training and evaluation envs), so the skill keeps its torso that far below the height at which "
                "the composed Ant-Maze / Ant-Push end an episode: at 680k-900k steps the AntGoal skill's most common "
                "composed failure was its torso thrown just above 1.0 m at speed (results/goal_ant/); default 0"})
    ctrl_cost_weight: float | None = field(default=None, metadata={
        "help": "the weight of the control cost (weight·‖a‖²) of the envs that have one (Ant, AntGoal, HalfCheetah, ... "
                "and their variants); default the env's own (the paper's 0.005). A weight at which a saturated action "
                "costs the healthy bonus or more is refused: ending the episode would pay (at 0.5 with a bonus of 1.0 "
                "the AntGoal skill learned to end its episodes within 60k steps)"})
    action_bound: float | None = field(default=None, metadata={
        "help": "act within [-b, b] (inside the env's action box): a skill whose force is bounded below the body's. "
                "The AntGoal skill of the waypoint experts trains with 0.6: with its actions scaled by 0.5-0.6 after "
                "training, the 540k skill's composed Ant-Maze success rose from 0.2 to 0.8-0.9 (results/goal_ant/). A "
                "resumed run takes this bound, not its checkpoint's; default: the env's box"})
    max_episode_steps: int = field(default=0, metadata={"help": "episode horizon; 0 = the env's own (Ant: 1000). "
                                                                "Shorter only for quick checks"})
    eval_every: int = field(default=20_000, metadata={"help": "frames between deterministic evaluations (0 = none)"})
    eval_episodes: int = field(default=10, metadata={"help": "episodes per periodic evaluation"})
    final_episodes: int = field(default=100, metadata={"help": "deterministic episodes of the final evaluation"})
    log_every: int = field(default=5000, metadata={"help": "frames between logged/printed training scalars"})
    checkpoint_every: int = field(default=50_000, metadata={"help": "frames between checkpoints (one more at the end)"})
    snapshot_every: int = field(default=0, metadata={
        "help": "also write the policy as an expert file (.pt + .json, ~0.4 MB) every this many frames, "
                "<run_dir>/snapshots/frames_<N>.pt, to choose among afterwards (a SAC policy's quality swings "
                "between nearby checkpoints: the AntGoal skill's composed Ant-Maze success was 0.80 at 830k steps and "
                "0.30 at 900k; recipes/train_goal_ant.py --select-from); 0: none"})
    seed: int = field(default=0, metadata={"help": "seed of torch, numpy and the envs"})
    threads: int = field(default=1, metadata={"help": "torch threads"})
    logger: str = field(default="csv", metadata={"help": "csv | wandb | none"})
    run_dir: str = field(default="", metadata={"help": "run directory (default runs/expert-sac-<env>-s<seed>)"})
    export: str = field(default="", metadata={"help": "write the final policy as an expert file (.pt + .json)"})
    init_from: str = field(default="", metadata={
        "help": "start from the networks of this run's checkpoint (checkpoints/latest.pt of another SAC run with the "
                "same --num-cells / --q-num-cells and the same observation and action sizes): actor, Q networks and "
                "their targets, α — not its optimiser, frames or curve. Fine-tunes a skill on another body (the "
                "hierarchical table's ground truth on BigAnt / AmputatedAnt starts from the normal Ant's skill); the "
                "loaded policy, not uniform random actions, fills the replay buffer for --learning-starts frames. "
                "Ignored when this run resumes from its own checkpoint"})

    def validate(self) -> None:
        positive = ("total_frames", "batch_size", "buffer_size", "num_envs", "eval_episodes", "final_episodes",
                    "log_every", "checkpoint_every", "threads")
        for name in positive:
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}; pass --{name.replace('_', '-')} 1 "
                                 f"or more.")
        if not self.utd > 0:
            raise ValueError(f"utd (gradient steps per env step) must be > 0, got {self.utd}; pass e.g. --utd 1.")
        for name in ("learning_starts", "eval_every", "max_episode_steps", "goals_per_episode", "snapshot_every"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}; pass --{name.replace('_', '-')} 0 "
                                 f"or more.")
        if not 0.0 < self.gamma <= 1.0:
            raise ValueError(f"gamma must be in (0, 1], got {self.gamma}; the SAC default is --gamma 0.99.")
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f"tau must be in (0, 1], got {self.tau}; the SAC default is --tau 0.005.")
        for name in ("actor_lr", "q_lr", "alpha_lr", "alpha_init"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}.")
        if not self.num_cells or not self.q_num_cells or min(*self.num_cells, *self.q_num_cells) < 1:
            raise ValueError(f"num_cells and q_num_cells must be non-empty lists of positive sizes, got "
                             f"{self.num_cells} and {self.q_num_cells}; e.g. --num-cells 256 256.")
        if self.logger not in ("csv", "wandb", "none"):
            raise ValueError(f"logger must be csv, wandb or none, got {self.logger!r}")
        if self.goals_per_episode and not self.env.endswith("AntGoal"):
            raise ValueError(f"goals_per_episode applies to the AntGoal envs (AntGoal, BigAntGoal, ...), not "
                             f"{self.env!r}; leave it at 0.")
        if self.healthy_reward is not None:
            if not math.isfinite(self.healthy_reward):
                raise ValueError(f"healthy_reward must be a finite number, got {self.healthy_reward}.")
            # one goal per episode: reaching it ends the episode, forgoing up to healthy / (1 − γ) of bonus, which
            # must stay below AntGoal's success reward (10) or the skill is paid to avoid its goal
            if self.env.endswith("AntGoal") and self.goals_per_episode <= 1 and self.healthy_reward > 10 * (1 - self.gamma):
                raise ValueError(f"healthy_reward {self.healthy_reward} with one goal per episode pays the skill to "
                                 f"avoid its goal (reaching it ends the episode and the bonus); pass "
                                 f"--goals-per-episode 1000 (goals replaced when reached) or leave healthy_reward unset.")
        if not (math.isfinite(self.healthy_z_margin) and self.healthy_z_margin >= 0):
            raise ValueError(f"healthy_z_margin must be a finite number >= 0 (metres), got {self.healthy_z_margin}; "
                             f"e.g. --healthy-z-margin 0.1, or 0 for the body's own range.")
        if self.ctrl_cost_weight is not None and not (math.isfinite(self.ctrl_cost_weight) and self.ctrl_cost_weight >= 0):
            raise ValueError(f"ctrl_cost_weight must be a finite number >= 0, got {self.ctrl_cost_weight}; e.g. "
                             f"--ctrl-cost-weight 0.1, or leave it unset for the env's own.")
        if self.action_bound is not None and not (math.isfinite(self.action_bound) and self.action_bound > 0):
            raise ValueError(f"action_bound must be a finite number > 0, got {self.action_bound}; e.g. --action-bound "
                             f"0.6, or leave it unset for the env's action box.")
        if family_defaults(self.env).distribution == "categorical":  # an unknown env raises its own clear error
            raise ValueError(f"env {self.env!r} has a discrete action space. SAC needs a continuous action space; "
                             f"use recipes/train_expert.py (PPO).")


PRESETS = {
    "paper": {},  # the defaults are the SAC paper's MuJoCo settings at 1M steps
    "smoke": {"total_frames": 2000, "learning_starts": 500, "batch_size": 64, "buffer_size": 10_000,
              "max_episode_steps": 200, "eval_every": 1000, "eval_episodes": 2, "final_episodes": 2,
              "log_every": 500, "checkpoint_every": 1000, "num_cells": (64, 64), "q_num_cells": (64, 64)},
}


# ----------------------------------------------------------------------------- networks
class OptionZeroGaussian(nn.Module):
    """``(loc, scale)`` of option 0 of an intra-option Gaussian policy (``params`` gives ``[..., K=1, A]``):
    the SAC actor's network, with the option actor's own parameters."""

    def __init__(self, intra_option_policy):
        super().__init__()
        self.intra_option_policy = intra_option_policy

    def forward(self, *observations: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        loc, scale = self.intra_option_policy.params(*observations)
        return loc.select(-2, 0), scale.select(-2, 0)


def expert_arch(cfg: SACExpertConfig) -> dict:
    """The ``make_option_actor_critic`` keywords of the exported expert (stored in the file)."""
    arch = {"num_cells": tuple(cfg.num_cells), "normalize_observations": False, "distribution": "tanh_normal",
            "state_dependent_scale": True}
    return arch if cfg.action_bound is None else {**arch, "action_bound": cfg.action_bound}


def make_sac_actor(actor: OptionActor, action_spec) -> ProbabilisticActor:
    """TorchRL's SAC actor on top of ``actor``'s intra-option policy (one option): same parameters, and a
    ``TanhNormal`` on the policy's action bounds, i.e. the distribution the option actor samples from."""
    intra = actor.intra_option_policy
    if actor.num_options != 1 or getattr(intra, "distribution", None) != "tanh_normal":
        raise ValueError("The SAC actor wraps a one-option OptionActor with a tanh_normal intra-option policy; "
                         "build it with make_option_actor_critic(env, 1, **expert_arch(cfg)).")
    params = TensorDictModule(OptionZeroGaussian(intra), in_keys=list(actor.keys.observation_keys),
                              out_keys=["loc", "scale"])
    return ProbabilisticActor(params, in_keys=["loc", "scale"], spec=action_spec, distribution_class=TanhNormal,
                              distribution_kwargs={"low": intra.low, "high": intra.high}, return_log_prob=False)


def make_qvalue(obs_dim: int, act_dim: int, num_cells) -> ValueOperator:
    """Q(s, a): a ReLU MLP on ``[observation, action]`` writing ``"state_action_value"``."""
    net = MLP(in_features=obs_dim + act_dim, out_features=1, num_cells=list(num_cells), activation_class=nn.ReLU)
    return ValueOperator(net, in_keys=["observation", "action"])


_BOUNDS = ("intra_option_policy.low", "intra_option_policy.high")


def with_config_bounds(state: dict, actor: OptionActor) -> None:
    """Put ``actor``'s action bounds (this run's ``--action-bound``) into a checkpoint's actor and loss state, in
    place: the bounds are buffers, so loading the checkpoint would otherwise bring back the bounds it was trained
    with."""
    ours = {suffix: value for name, value in actor.state_dict().items() for suffix in _BOUNDS if name.endswith(suffix)}
    for part in ("actor", "loss"):
        for name in state[part]:
            for suffix in _BOUNDS:
                if name.endswith(suffix):
                    state[part][name] = ours[suffix].clone()


def with_healthy_z_margin(env, margin: float) -> None:
    """Lower the top of ``env``'s healthy torso-height range by ``margin`` (metres; 0 leaves it alone). Refuses an
    env without one, and a margin that leaves no healthy height, naming the range."""
    if not margin:
        return
    base = innermost_env(env)
    if not hasattr(base, "set_healthy_z_range"):
        raise ValueError(f"healthy_z_margin applies to the Ant bodies' envs (a healthy torso-height range); "
                         f"{type(base).__name__} has none. Leave it at 0.")
    low, high = base.healthy_z_range
    if high - margin <= low:
        raise ValueError(f"healthy_z_margin {margin:g} leaves no healthy height: the body's range is [{low:g}, "
                         f"{high:g}]; pass less than {high - low:g}.")
    base.set_healthy_z_range((low, high - margin))


def check_alive_pays(env, cfg: SACExpertConfig) -> None:
    """Refuse a ``--ctrl-cost-weight`` / ``--healthy-reward`` setting at which, on a body whose episode ends when
    it is unhealthy, a saturated action costs at least the healthy bonus (``ctrl_cost_weight · action_dim ≥
    healthy_reward``; the envs' own settings are left alone: the paper's Walker2d has no bonus at all). There a
    policy still acting at full force earns less than nothing per step and is paid to end its episodes: the AntGoal
    skill, 60k steps after its control cost went from 0.005 to 0.5 with a bonus of 1.0, ended 19 of 20 composed
    Ant-Maze episodes with the torso thrown too high, after 88 steps on average."""
    if cfg.ctrl_cost_weight is None and cfg.healthy_reward is None:
        return
    base = innermost_env(env)
    if not getattr(base, "terminate_when_unhealthy", False) or not hasattr(base, "ctrl_cost_weight"):
        return
    dim = base.action_spec.shape[-1]
    if base.ctrl_cost_weight * dim >= base.healthy_reward:
        raise ValueError(
            f"ctrl_cost_weight {base.ctrl_cost_weight:g} x {dim} actions >= healthy_reward {base.healthy_reward:g}: a "
            f"saturated action would cost more than staying alive pays, so ending the episode would pay. Keep "
            f"ctrl_cost_weight below healthy_reward / {dim} (= {base.healthy_reward / dim:g}), e.g. --ctrl-cost-weight "
            f"{base.healthy_reward / dim / 1.25:g}, or raise --healthy-reward.")


def init_from_checkpoint(path: Path, actor: OptionActor, loss: SACLoss, cfg: SACExpertConfig) -> dict:
    """Load the networks of another SAC run's checkpoint into ``actor`` and ``loss`` (this run's action bound
    kept); returns what the record says about it. Refuses a checkpoint of another kind or architecture, naming
    the difference (read only when a run starts: a resumed one has its own checkpoint)."""
    if not path.is_file():
        raise CheckpointError(f"--init-from {str(path)!r} is not a file; pass the checkpoints/latest.pt of a SAC run, "
                              f"or leave it unset to start from random weights.")
    state = load_checkpoint(path)
    theirs = {k: _plain(state.get("config", {}).get(k)) for k in ("num_cells", "q_num_cells")}
    ours = {k: _plain(getattr(cfg, k)) for k in theirs}
    if state.get("kind") != "sac-expert" or theirs != ours:
        raise CheckpointError(f"--init-from {path} is not a SAC checkpoint of this architecture (it has {theirs}, this "
                              f"run {ours}); pass the --num-cells / --q-num-cells it was trained with.")
    with_config_bounds(state, actor)
    try:
        loss.load_state_dict(state["loss"])
        actor.load_state_dict(state["actor"])
    except RuntimeError as err:  # another observation or action size
        raise CheckpointError(f"--init-from {path} (trained on {state['config']['env']}) does not fit {cfg.env}'s "
                              f"observation and action sizes: {err}") from None
    return {"path": str(path), "env": state["config"]["env"], "frames": state["frames"], "run_id": state["run_id"]}


def build_sac(env, cfg: SACExpertConfig):
    """``(actor, loss, target_updater, optimizer)``: the expert's :class:`OptionActor`, TorchRL's ``SACLoss``
    (v2: twin Q networks, no V network, auto-tuned α) on it, ``SoftUpdate`` and one Adam with three
    parameter groups (actor, Q networks, log α). Draws the initial weights from torch's generator."""
    actor, _ = make_option_actor_critic(env, 1, **expert_arch(cfg))
    action_spec = env.action_spec_unbatched
    act_dim = action_spec.shape[-1]
    obs_dim = env.observation_spec["observation"].shape[-1]
    # two independently initialised Q networks (a single one would be copied with resampled weights)
    qvalues = [make_qvalue(obs_dim, act_dim, cfg.q_num_cells) for _ in range(2)]
    loss = SACLoss(make_sac_actor(actor, action_spec), qvalues, num_qvalue_nets=2, loss_function="l2",
                   alpha_init=cfg.alpha_init, target_entropy=-float(act_dim))
    loss.make_value_estimator(gamma=cfg.gamma)
    updater = SoftUpdate(loss, tau=cfg.tau)
    groups = [{"params": list(loss.actor_network_params.values(True, True)), "lr": cfg.actor_lr},
              {"params": list(loss.qvalue_network_params.values(True, True)), "lr": cfg.q_lr},
              {"params": [loss.log_alpha], "lr": cfg.alpha_lr}]
    groups = [{**g, "params": [p for p in g["params"] if isinstance(p, nn.Parameter)]} for g in groups]
    try:  # fused Adam: one kernel for all parameters (fastest measured on CPU); older builds lack it
        optimizer = torch.optim.Adam(groups, fused=True)
    except (RuntimeError, TypeError):
        optimizer = torch.optim.Adam(groups, foreach=True)
    return actor, loss, updater, optimizer


def sac_update(loss: SACLoss, updater: SoftUpdate, optimizer: torch.optim.Optimizer, batch):
    """One SAC gradient step on ``batch``; returns the loss tensordict (detached).

    The three losses are summed for one backward pass: the actor loss sees detached Q parameters, the
    Q targets are computed without gradient and the α loss uses the detached log-probabilities, so
    each parameter group gets exactly its own loss's gradient."""
    out = loss(batch)
    (out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]).backward()
    optimizer.step()
    optimizer.zero_grad(set_to_none=True)
    updater.step()
    return out.detach()


def write_curve(path: Path, curve) -> None:
    with atomic_file(path) as tmp:
        tmp.write_text("frames,return_mean,return_std\n" + "".join(f"{int(f)},{m:.4f},{s:.4f}\n" for f, m, s in curve))


# ----------------------------------------------------------------------------- training
RESUME_FIELDS = ("env", "num_cells", "q_num_cells")  # a checkpoint resumes only a run that agrees on these


def _plain(value):
    return list(value) if isinstance(value, (tuple, list)) else value


def main(argv=None) -> dict:
    cfg = parse_config(SACExpertConfig, argv, presets=PRESETS)
    torch.set_num_threads(cfg.threads)
    run_dir = Path(cfg.run_dir or f"runs/expert-sac-{cfg.env}-s{cfg.seed}")
    env_params = {"max_episode_steps": cfg.max_episode_steps} if cfg.max_episode_steps else {}
    if cfg.goals_per_episode:
        env_params["goals_per_episode"] = cfg.goals_per_episode
    if cfg.healthy_reward is not None:  # an env without a healthy bonus refuses it, naming what it accepts
        env_params["healthy_reward"] = cfg.healthy_reward
    if cfg.ctrl_cost_weight is not None:
        env_params["ctrl_cost_weight"] = cfg.ctrl_cost_weight
    if cfg.healthy_upright:  # an env without the rule refuses it, naming what it accepts
        env_params["healthy_upright"] = True

    def make_env(num_envs: int, **kw):
        env = make_training_env(cfg.env, 1, num_envs=num_envs, **kw, **env_params)
        with_healthy_z_margin(env, cfg.healthy_z_margin)
        return env

    env = make_env(cfg.num_envs, seed=cfg.seed)
    check_alive_pays(env, cfg)
    eval_env = make_env(min(cfg.eval_episodes, 10))
    save_config(cfg, run_dir / "config.json")  # after the checks: a refused setting leaves a resumed run's config
    seed_everything(cfg.seed)  # before the networks: their initial weights come from torch's generator
    actor, loss, updater, optimizer = build_sac(env, cfg)
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(min(cfg.buffer_size, cfg.total_frames)),
                                    batch_size=cfg.batch_size)

    # ---- resume
    ckpt_path = run_dir / "checkpoints" / "latest.pt"
    frames, updates, curve, history, run_id, resumed, init = 0, 0, [], [], None, False, None
    # every config the run has trained under, with the frame it took over at: a resume may change what
    # RESUME_FIELDS leaves free (e.g. goals_per_episode, a curriculum), and the record keeps both
    configs = [{"from_frames": 0, **asdict(cfg)}]
    if ckpt_path.is_file():
        state = load_checkpoint(ckpt_path)
        theirs = {k: _plain(state.get("config", {}).get(k)) for k in RESUME_FIELDS}
        ours = {k: _plain(getattr(cfg, k)) for k in RESUME_FIELDS}
        if state.get("kind") != "sac-expert" or theirs != ours:
            raise CheckpointError(f"{ckpt_path} is not a checkpoint of this SAC run (it has {theirs}, this run "
                                  f"{ours}); pass another --run-dir or delete the checkpoint to start afresh.")
        with_config_bounds(state, actor)
        loss.load_state_dict(state["loss"])
        actor.load_state_dict(state["actor"])
        optimizer.load_state_dict(state["optimizer"])
        frames, updates, run_id = state["frames"], state["updates"], state["run_id"]
        configs = list(state.get("configs", [{"from_frames": 0, **state["config"]}]))
        # a field the checkpoint's config predates counts as its default
        if {**asdict(SACExpertConfig()), **{k: v for k, v in configs[-1].items() if k != "from_frames"}} != asdict(cfg):
            configs.append({"from_frames": frames, **asdict(cfg)})
        curve, history = [tuple(c) for c in state["curve"]], list(state["history"])
        restore_rng_state(state["rng"])
        if state.get("env_rng") is not None and cfg.num_envs == state["config"]["num_envs"]:
            set_env_rng_state(env, state["env_rng"])
        resumed = True
        init = state.get("init_from")
        print(f"[sac] resumed from {ckpt_path} at {frames} frames ({updates} updates); the replay buffer refills "
              f"for {cfg.learning_starts} frames with the current policy")
    elif cfg.init_from:
        init = init_from_checkpoint(Path(cfg.init_from), actor, loss, cfg)
        print(f"[sac] networks from {cfg.init_from} ({init['env']}, {init['frames']} frames); the replay buffer fills "
              f"for {cfg.learning_starts} frames with that policy")
    logger, run_id = make_logger(cfg.logger, run_dir, f"expert-sac-{cfg.env}", run_id=run_id, config=asdict(cfg))
    rewrite_csv_logs(logger, history)  # drop rows a killed run logged after its checkpoint

    def checkpoint() -> None:
        save_checkpoint({"format": CHECKPOINT_FORMAT, "kind": "sac-expert", "config": asdict(cfg),
                         "arch": expert_arch(cfg),  # what rebuilds the actor (benchmarks/goal_ant_checkpoint.py)
                         "configs": configs, "init_from": init,
                         "frames": frames, "updates": updates, "run_id": run_id, "curve": curve, "history": history,
                         "actor": actor.state_dict(), "loss": loss.state_dict(), "optimizer": optimizer.state_dict(),
                         "rng": capture_rng_state(), "env_rng": env_rng_state(env)}, ckpt_path)

    def evaluate(num_episodes: int, eval_env) -> dict:
        eval_env.set_seed(cfg.seed + EVAL_SEED_OFFSET)  # the same start states at every evaluation
        return evaluate_policy(eval_env, actor, num_episodes, deterministic=True)

    # ---- the SAC loop: act, store, learn (the env is stepped here, not by a torchrl Collector: with one
    # transition per iteration that measured 1.4 ms/step against 1.9 ms for Collector(frames_per_batch=1))
    train_start = frames + cfg.learning_starts  # the first update; before it the buffer fills
    # a resumed run refills with its policy, a fine-tuned one fills with the policy it starts from
    random_until = 0 if resumed or init else cfg.learning_starts
    due = 0.0  # gradient steps owed (utd may be fractional)
    window = {"t": time.perf_counter(), "frames": frames, "returns": [], "losses": None, "n": 0}
    start_time = time.perf_counter()
    td = env.reset()
    while frames < cfg.total_frames:
        with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
            if frames < random_until:
                td.set("action", env.action_spec.rand())
            else:
                td = actor(td)
        td, td_next = env.step_and_maybe_reset(td)
        buffer.extend(td.select(*STORED_KEYS))
        done = td.get(("next", "done")).reshape(-1)
        if done.any():
            window["returns"] += td.get(("next", "episode_reward")).reshape(-1)[done].tolist()
        td = td_next
        prev, frames = frames, frames + cfg.num_envs

        if frames >= train_start:
            due += cfg.num_envs * cfg.utd
            while due >= 1.0:
                out = sac_update(loss, updater, optimizer, buffer.sample())
                updates += 1
                due -= 1.0
                window["losses"] = out if window["losses"] is None else window["losses"] + out
                window["n"] += 1

        if frames // cfg.log_every > prev // cfg.log_every or frames >= cfg.total_frames:
            now = time.perf_counter()
            sps = (frames - window["frames"]) / max(now - window["t"], 1e-9)
            row = {"frames": frames, "train/steps_per_s": sps, "train/updates": updates}
            if window["returns"]:
                row["train/episode_return"] = sum(window["returns"]) / len(window["returns"])
            if window["n"]:
                row.update({f"train/{k}": float(v) / window["n"] for k, v in window["losses"].items()})
            log_metrics(logger, row, step=frames)
            history.append(row)
            phase = "learning" if window["n"] else ("random" if frames <= random_until else "refill")
            print(f"[sac] frames {frames:>9,d}  {phase:<8}  train return "
                  f"{row.get('train/episode_return', math.nan):8.1f}  alpha {row.get('train/alpha', math.nan):.4f}  "
                  f"{sps:6.1f} steps/s", flush=True)
            window.update(t=now, frames=frames, returns=[], losses=None, n=0)

        if cfg.eval_every and (frames // cfg.eval_every > prev // cfg.eval_every):
            result = evaluate(cfg.eval_episodes, eval_env)
            mean, std = float(result["returns"].mean()), float(result["returns"].std(unbiased=False))
            curve.append((frames, mean, std))
            row = {"frames": frames, "eval/return_mean": mean, "eval/return_std": std}
            log_metrics(logger, row, step=frames)
            history.append(row)
            write_curve(run_dir / "curve.csv", curve)
            elapsed = time.perf_counter() - start_time
            print(f"[sac] frames {frames:>9,d}  eval return {mean:8.1f} ± {std:6.1f}  "
                  f"({elapsed / 60:.1f} min this session)", flush=True)
            window["t"] = time.perf_counter()  # evaluation time is not training speed

        if frames // cfg.checkpoint_every > prev // cfg.checkpoint_every or frames >= cfg.total_frames:
            checkpoint()
        if cfg.snapshot_every and frames // cfg.snapshot_every > prev // cfg.snapshot_every:
            save_expert(run_dir / "snapshots" / f"frames_{frames}.pt", actor, env_name=cfg.env, arch=expert_arch(cfg),
                        metadata={"env": cfg.env, "seed": cfg.seed, "frames": frames, "algorithm": "sac",
                                  "run_id": run_id, "commit": git_commit()})

    # ---- final evaluation and export
    write_curve(run_dir / "curve.csv", curve)
    final_env = make_env(min(cfg.final_episodes, 10))
    final = evaluate(cfg.final_episodes, final_env)
    result = {
        "env": cfg.env, "seed": cfg.seed, "frames": frames, "algorithm": "sac",
        "final_return_mean": float(final["returns"].mean()), "final_return_std": float(final["returns"].std(unbiased=False)),
        "episodes": cfg.final_episodes, "final_length_mean": float(final["lengths"].float().mean()),
        "updates": updates, "command": "python " + " ".join(shlex.quote(a) for a in sys.argv),
        "commit": git_commit(),
        # the periodic deterministic evaluations: (frames, mean return), bundled with the expert
        "curve": [(float(f), m) for f, m, _ in curve],
    }
    for name in ("max_episode_steps", "goals_per_episode"):
        if getattr(cfg, name):
            result[name] = getattr(cfg, name)
    if len(configs) > 1:
        result["configs"] = configs
    if init:
        result["init_from"] = init
    with atomic_file(run_dir / "results.json") as tmp:
        tmp.write_text(json.dumps(result, indent=2))
    print(json.dumps(result, indent=2))
    if cfg.export:
        save_expert(cfg.export, actor, env_name=cfg.env, arch=expert_arch(cfg), metadata=result)
        print(f"expert written to {cfg.export}")
    return result


if __name__ == "__main__":
    main()
