"""A replay-free on-policy trainer for PPOC and oIRL.

One iteration::

    collect frames_per_batch  →  batch hooks (e.g. discriminator step + reward relabel)
    →  option-aware GAE  →  `epochs` passes of shuffled minibatches
    →  observation-normaliser update  →  log  →  checkpoint

:meth:`OnPolicyTrainer.step` is one iteration on a collected batch (hooks → advantages → epochs →
normaliser update); :meth:`OnPolicyTrainer.train` collects, calls it, then evaluates, logs and
checkpoints. The oIRL recipe plugs its discriminator in as a batch hook.

Reproducibility: with the same config and seed a run is bit-identical on CPU, and a run killed
at any moment and rerun resumes bit-identically: checkpoints carry the weights, optimisers, hook
states, every RNG (torch, NumPy, Python, the training and evaluation envs' generators) and the
collector's position (its carried tensordict and the envs' simulator states).
"""
from __future__ import annotations

import math
import random
import time
import warnings
from dataclasses import asdict, dataclass
from itertools import chain
from pathlib import Path
from typing import Any, Callable, Protocol, Sequence

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.collectors import Collector
from torchrl.envs import EnvBase
from tqdm.auto import tqdm

from torchrl_oirl.trainers.checkpoint import (
    CheckpointError,
    capture_rng_state,
    env_rng_state,
    latest_checkpoint,
    leaf_envs,
    load_checkpoint,
    restore_rng_state,
    save_checkpoint,
    set_env_rng_state,
)
from torchrl_oirl.trainers.evaluation import evaluate_policy
from torchrl_oirl.trainers.option_stats import option_batch_stats
from torchrl_oirl.trainers.logging import log_metrics, make_logger, rewrite_csv_logs

__all__ = ["OnPolicyConfig", "OnPolicyTrainer", "BatchHook", "seed_everything", "NonFiniteBatchError",
           "check_finite_batch"]

# 2: + every RNG, the collector's position, the eval env's RNG, `completed`; 1 still loads (inexact resume)
CHECKPOINT_FORMAT = 2
_LOADABLE_FORMATS = (1, 2)
EVAL_SEED_OFFSET = 10_000
"""The evaluation env is seeded with ``seed + EVAL_SEED_OFFSET`` (distinct from the training envs)."""


_ENV_FIX = ("The env produced it: check its observations and reward (a diverging simulation, a division by "
            "zero, a reward scale that overflows float32); fix the env or clip/rescale with a transform.")


class NonFiniteBatchError(RuntimeError):
    """A batch holds NaN/inf in an observation or reward (from the env, or from a batch hook's
    relabelled reward); raised before it can reach the networks, the normaliser or a checkpoint."""


@dataclass
class OnPolicyConfig:
    """Settings of the on-policy loop; defaults are the paper's MuJoCo table.

    Attributes:
        total_frames: environment steps to train for.
        frames_per_batch: steps collected per iteration (2048).
        epochs: passes over each batch (10).
        minibatch_size: ``None`` picks the paper's 64 for K=1 and 32 for K>1.
        lr, adam_eps: Adam settings (3e-4, 1e-5).
        max_grad_norm: gradient clipping (0.5).
        checkpoint_every: iterations between checkpoints (the last one is always saved).
        eval_every: iterations between deterministic evaluations (0: only at the end).
        eval_episodes: episodes per evaluation.
        seed: seeds torch, numpy, random and the envs.
        progress: show a progress bar.
        device: where the networks and the loss run.
        termination_lr: the termination head's own Adam step size (``None``: ``lr``); PPOC's code trains
            β with 5e-7 so that the termination advantage cannot drive β to 0 within a few updates.
        compile: ``torch.compile`` the update's two per-minibatch pieces — the loss's forward (with its
            backward, by AOTAutograd) and the gradient clipping + Adam step. The same maths in fewer,
            fused kernels: on CPU with the paper's 2×64 networks a minibatch update is ~2× faster
            (``benchmarks/throughput.py``'s ``*_compiled`` rows), after a one-off compilation of
            ~10–60 s per process; results differ from eager ones by float rounding, so a run is
            reproducible with the same setting.
    """

    total_frames: int = 1_000_000
    frames_per_batch: int = 2048
    epochs: int = 10
    minibatch_size: int | None = None
    lr: float = 3e-4
    adam_eps: float = 1e-5
    max_grad_norm: float = 0.5
    checkpoint_every: int = 10
    eval_every: int = 10
    eval_episodes: int = 10
    seed: int = 0
    progress: bool = True
    device: str = "cpu"
    termination_lr: float | None = None
    compile: bool = False

    def validate(self) -> None:
        for name in ("total_frames", "frames_per_batch", "epochs", "checkpoint_every", "eval_episodes"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}.")
        if self.minibatch_size is not None and (self.minibatch_size < 1 or self.minibatch_size > self.frames_per_batch):
            raise ValueError(
                f"minibatch_size must be in [1, frames_per_batch={self.frames_per_batch}], got {self.minibatch_size}."
            )
        if self.eval_every < 0:
            raise ValueError(f"eval_every must be >= 0, got {self.eval_every}.")
        if not self.lr > 0 or not self.adam_eps > 0:
            raise ValueError(f"lr and adam_eps must be > 0, got lr={self.lr}, adam_eps={self.adam_eps}.")
        if not self.max_grad_norm > 0:
            raise ValueError(f"max_grad_norm must be > 0, got {self.max_grad_norm}.")
        if self.termination_lr is not None and not self.termination_lr > 0:
            raise ValueError(f"termination_lr must be > 0 (or None for lr), got {self.termination_lr}.")
        if not isinstance(self.compile, bool):
            raise ValueError(f"compile must be True or False, got {self.compile!r}.")


class BatchHook(Protocol):
    """Runs on every collected batch before advantages (e.g. train a discriminator, relabel rewards).

    Returns a dict of scalar metrics. Hooks with ``state_dict``/``load_state_dict`` are checkpointed
    under their ``name``.
    """

    name: str

    def __call__(self, batch: TensorDictBase) -> dict[str, float]: ...


def seed_everything(seed: int) -> None:
    """Seed Python's ``random``, NumPy's global generator and torch (every device). Call it before
    building networks: their initial weights are drawn from torch's generator."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def check_finite_batch(batch: TensorDictBase, keys: Sequence, *, iteration: int, source: str, fix: str) -> None:
    """Raise :class:`NonFiniteBatchError` naming the iteration, the key and the count when a
    floating-point entry of ``batch`` at one of ``keys`` is NaN or inf (missing keys are skipped)."""
    for key in keys:
        value = batch.get(key, None)
        if not isinstance(value, torch.Tensor) or not value.is_floating_point():
            continue
        bad = int((~torch.isfinite(value)).sum())
        if bad:
            raise NonFiniteBatchError(
                f"Iteration {iteration}: {source} has {bad} non-finite value(s) (NaN/inf) in {key!r} "
                f"(of {value.numel()}). {fix}"
            )


class OnPolicyTrainer:
    """Collect → (hooks) → advantages → minibatch epochs → log → checkpoint.

    Args:
        env_fn: builds the training env (already wrapped with ``make_option_env``).
        actor, critic: the :class:`~torchrl_oirl.modules.OptionActor` and its critic.
        loss: a :class:`~torchrl_oirl.objectives.PPOCLoss` (or ``OIRLLoss``) with
            ``compute_advantage``.
        config: :class:`OnPolicyConfig`.
        run_dir: where ``checkpoints/``, logs and results go.

    Keyword Args:
        logger: ``"csv"`` (default), ``"wandb"`` or ``"none"``.
        exp_name: name of the run (logger experiment name).
        eval_env_fn: builds the evaluation env (default: ``env_fn``).
        batch_hooks: :class:`BatchHook` objects run on each batch before advantages.
        collector_fn: ``collector_fn(env_fn, policy, frames_per_batch, total_frames, device)``
            returning a TorchRL collector (default: a single-process ``Collector``);
            use it for ``MultiSyncCollector`` workers or TorchRL's Ray collector.
        hparams: extra config stored with the run (printed by recipes, sent to W&B).
        eval_metrics: ``eval_metrics(eval_env, finals) -> {name: value}``, more figures of each evaluation, logged as
            ``eval/<name>``; ``finals`` is ``("next", eval_final_key)`` at every evaluation episode's last step
            (``[episodes, ...]``), e.g. the simulator state a task's own success test reads
            (:func:`~torchrl_oirl.runs.oirl.maze_eval_metrics`: success and route progress on Ant-Maze / Ant-Push).
        eval_final_key: the entry ``eval_metrics`` reads (``"sim_state"``).

    Example:
        >>> trainer = OnPolicyTrainer(env_fn=..., actor=actor, critic=critic, loss=PPOCLoss(actor, critic),
        ...                           config=OnPolicyConfig(total_frames=10_000), run_dir="runs/demo")  # doctest: +SKIP
        >>> history = trainer.train()  # doctest: +SKIP

        Or collect yourself and train on each batch with :meth:`step` (no logging or checkpoints):

        >>> for batch in Collector(env, actor, frames_per_batch=2048, total_frames=20_480):  # doctest: +SKIP
        ...     metrics = trainer.step(batch)
    """

    def __init__(
        self,
        *,
        env_fn: Callable[[], EnvBase],
        actor,
        critic,
        loss,
        config: OnPolicyConfig,
        run_dir: str | Path,
        logger: str = "csv",
        exp_name: str = "run",
        eval_env_fn: Callable[[], EnvBase] | None = None,
        batch_hooks: Sequence[BatchHook] = (),
        collector_fn: Callable[..., Any] | None = None,
        hparams: dict[str, Any] | None = None,
        eval_metrics: Callable[[EnvBase, torch.Tensor], dict[str, float]] | None = None,
        eval_final_key: str = "sim_state",
    ):
        config.validate()
        if eval_metrics is not None and not callable(eval_metrics):
            raise TypeError(f"eval_metrics must be a callable (eval_env, finals) -> dict, got {type(eval_metrics).__name__}.")
        self.eval_metrics = eval_metrics
        self.eval_final_key = eval_final_key
        self.config = config
        self.env_fn = env_fn
        self.eval_env_fn = eval_env_fn or env_fn
        self.device = torch.device(config.device)
        self.actor = actor.to(self.device)
        self.critic = critic.to(self.device)
        self.loss = loss.to(self.device)
        self.batch_hooks = list(batch_hooks)
        names = [h.name for h in self.batch_hooks]
        if len(set(names)) != len(names):
            raise ValueError(f"Batch hooks need distinct names, got {names}.")
        self.collector_fn = collector_fn or _default_collector
        self.run_dir = Path(run_dir)
        self.checkpoint_dir = self.run_dir / "checkpoints"
        self.logger_kind = logger
        self.exp_name = exp_name
        self.hparams = dict(hparams or {})
        self.minibatch_size = config.minibatch_size or (64 if actor.num_options == 1 else 32)
        # deduplicate parameters shared between actor and critic (shared trunk)
        params = list({id(p): p for p in chain(self.actor.parameters(), self.critic.parameters())}.values())
        groups = [{"params": params}]
        if config.termination_lr is not None:
            # the termination head's own parameters get their own step size (a second param group)
            own = {id(p) for p in self.actor.termination_parameters()}
            groups = [{"params": [p for p in params if id(p) not in own]},
                      {"params": [p for p in params if id(p) in own], "lr": config.termination_lr}]
            groups = [g for g in groups if g["params"]]
        self.optimizer = _make_adam(groups, lr=config.lr, eps=config.adam_eps)
        self._minibatch_fns: tuple[Callable, Callable] | None = None  # built on the first update
        self.frames = 0
        self.iteration = 0
        # the final evaluation of ``config.total_frames`` is done (a resume then has nothing to do)
        self.completed = False
        self.run_id: str | None = None
        self.history: list[dict[str, float]] = []
        self.logger = None
        # runtime state for an exact resume: read from the live collector / eval env at each save,
        # taken from the checkpoint on resume and applied once train() has built them
        self._collector = None
        self._eval_env = None
        self._collector_state: dict[str, Any] | None = None
        self._eval_env_rng: list | None = None
        self._pending_rng: dict[str, Any] | None = None

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        self._capture_runtime_state()
        return {
            "format": CHECKPOINT_FORMAT,
            "frames": self.frames,
            "iteration": self.iteration,
            "completed": self.completed,
            "num_options": self.actor.num_options,
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "hooks": {h.name: h.state_dict() for h in self.batch_hooks if hasattr(h, "state_dict")},
            "rng": capture_rng_state(),
            "collector": self._collector_state,
            "eval_env_rng": self._eval_env_rng,
            "run_id": self.run_id,
            "exp_name": self.exp_name,
            "config": asdict(self.config),
            "history": [dict(h) for h in self.history],
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Load weights, optimisers, hooks, counters and history now; the RNGs, the collector's
        position and the eval env's RNG are applied by :meth:`train` once it has built the
        collector and the eval env (building them draws from the generators)."""
        if state.get("format") not in _LOADABLE_FORMATS:
            raise CheckpointError(
                f"Unsupported checkpoint format {state.get('format')!r} (this version reads {_LOADABLE_FORMATS})."
            )
        if state["num_options"] != self.actor.num_options:
            raise CheckpointError(
                f"Checkpoint was trained with {state['num_options']} options, this run has {self.actor.num_options}: "
                f"run with {state['num_options']} options to resume it, or use another run dir (--run-dir)."
            )
        try:
            self.actor.load_state_dict(state["actor"])
            self.critic.load_state_dict(state["critic"])
            self.optimizer.load_state_dict(state["optimizer"])
            for hook in self.batch_hooks:
                if hasattr(hook, "load_state_dict"):
                    if hook.name not in state["hooks"]:
                        raise CheckpointError(f"Checkpoint has no state for batch hook {hook.name!r}.")
                    hook.load_state_dict(state["hooks"][hook.name])
        except (RuntimeError, KeyError, ValueError) as err:
            if isinstance(err, CheckpointError):
                raise
            raise CheckpointError(f"Checkpoint does not match this run's networks: {err}") from err
        self.frames = int(state["frames"])
        self.iteration = int(state["iteration"])
        self.completed = bool(state.get("completed", True))  # format 1 was only complete at its end
        self.run_id = state.get("run_id")
        self.history = [dict(h) for h in state.get("history", [])]
        self._pending_rng = state["rng"] if "rng" in state else {"torch": state["torch_rng"]}
        self._collector_state = state.get("collector")
        self._eval_env_rng = state.get("eval_env_rng")

    def save(self) -> Path:
        return save_checkpoint(self.state_dict(), self.checkpoint_dir / "latest.pt")

    def resume(self) -> bool:
        """Load ``run_dir/checkpoints/latest.pt`` if it exists; returns whether it did."""
        path = latest_checkpoint(self.checkpoint_dir)
        if path is None:
            return False
        self.load_state_dict(load_checkpoint(path, map_location=self.device))
        return True

    # ------------------------------------------------------------------ loop
    def _minibatch_steps(self) -> tuple[Callable, Callable]:
        """``(loss forward, clip + Adam step)`` of one minibatch, compiled once if ``config.compile``."""
        if self._minibatch_fns is None:
            params = [p for group in self.optimizer.param_groups for p in group["params"]]
            max_norm = float(self.config.max_grad_norm)
            # the inlined clipping needs one CPU device and one dtype (checked once, not per step)
            inline_clip = len({(p.device, p.dtype) for p in params}) == 1 and params[0].device.type == "cpu"
            optimizer = self.optimizer

            def clip_and_step() -> torch.Tensor:
                if inline_clip:
                    grad_norm = _clip_grad_norm(params, max_norm)
                else:
                    grad_norm = torch.nn.utils.clip_grad_norm_(params, max_norm)
                optimizer.step()
                return grad_norm

            loss_fn: Callable = self.loss
            if self.config.compile:
                loss_fn, clip_and_step = torch.compile(self.loss), torch.compile(clip_and_step)
            self._minibatch_fns = (loss_fn, clip_and_step)
        return self._minibatch_fns

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        """``epochs`` passes of shuffled minibatches over a flat batch with advantages."""
        cfg = self.config
        keys = [k for k in self.loss.in_keys if k in batch.keys(True)]
        flat = batch.select(*keys).reshape(-1).to(self.device)
        n = flat.shape[0]
        all_params = [p for group in self.optimizer.param_groups for p in group["params"]]
        loss_fn, clip_and_step = self._minibatch_steps()
        names: list[str] | None = None
        loss_names: list[str] = []
        rows: list[torch.Tensor] = []
        for _ in range(cfg.epochs):
            # one gather per epoch, then cheap contiguous slices
            for minibatch in flat[torch.randperm(n, device=flat.device)].split(self.minibatch_size):
                out = loss_fn(minibatch)
                if names is None:
                    names = list(out.keys())
                    loss_names = [k for k in names if k.startswith("loss_")]
                values = [out.get(k) for k in names]
                total = values[names.index(loss_names[0])]
                for k in loss_names[1:]:
                    total = total + out.get(k)
                for p in all_params:  # optimizer.zero_grad(set_to_none=True), without its per-call wrappers
                    p.grad = None
                total.backward()
                grad_norm = clip_and_step()
                # one flat row of detached figures per minibatch; averaged once at the end
                rows.append(torch.cat([v.detach().reshape(-1) for v in values]
                                      + [grad_norm.reshape(1)]))
        if not rows:
            return {}
        mean = torch.stack(rows).mean(0).tolist()
        metrics = {}
        i = 0
        for k in names + ["grad_norm"]:
            size = 1 if k == "grad_norm" else out.get(k).numel()
            if size == 1:
                metrics[f"train/{k}"] = float(mean[i])
            else:
                for j in range(size):
                    metrics[f"train/{k}_{j}"] = mean[i + j]
            i += size
        return metrics

    def step(self, batch: TensorDictBase) -> dict[str, float]:
        """One training iteration on an already collected ``batch`` (in place); returns its metrics.

        In order: count the batch (``frames``, ``iteration``: what checkpoints and :meth:`train`'s budget
        read, whichever loop drives the trainer), check it is finite
        (:class:`NonFiniteBatchError`), episode and option statistics, the batch hooks (e.g. the
        :class:`~torchrl_oirl.trainers.DiscriminatorHook`'s discriminator step and relabelling) and a
        finiteness check of their reward, ``loss.compute_advantage``, the ``epochs`` of :meth:`update`,
        then the observation normaliser's update. :meth:`train` calls it on every batch, and adds
        evaluation, logging and checkpoints; a loop of your own can call it instead::

            for batch in collector:
                metrics = trainer.step(batch)

        A loop that calls the pieces itself (hooks, ``compute_advantage``, :meth:`update`) must also
        update the normaliser *after* the epochs:
        ``actor.observation_normalizer.update(batch[actor.keys.observation_keys[0]])``. Without it
        ``normalize_observations=True`` is silently inert (the statistics never move); before the epochs
        it changes the policy between collection and scoring (PPO ratio ≠ 1 on the first minibatch).
        A collector with worker processes also needs ``collector.update_policy_weights_()`` after each
        step: the workers hold their own copy of the policy, normaliser included.
        """
        self.frames += batch.numel()
        self.iteration += 1
        self.completed = False
        self._check_collected(batch)
        metrics: dict[str, float] = {}
        metrics.update(_episode_stats(batch))
        metrics.update(option_batch_stats(batch, self.actor.num_options, self.actor.keys))
        for hook in self.batch_hooks:
            metrics.update(hook(batch))
        if self.batch_hooks:
            self._check_relabelled(batch)
        self.loss.compute_advantage(batch)
        metrics.update(self.update(batch))
        # after the update: the batch is collected and re-scored with the same statistics (PPO
        # ratio 1 on the first minibatch, up to float32 rounding); the next collection sees these
        self._update_normalizer(batch)
        return metrics

    def evaluate(self, env: EnvBase) -> dict[str, float]:
        self.actor.eval()
        res = evaluate_policy(env, self.actor, self.config.eval_episodes, deterministic=True,
                              final_key=self.eval_final_key if self.eval_metrics is not None else None)
        self.actor.train()
        out = {"eval/return_mean": float(res["returns"].mean()), "eval/return_std": float(res["returns"].std(unbiased=False)),
               "eval/length_mean": float(res["lengths"].float().mean())}
        if self.eval_metrics is not None:
            out.update({f"eval/{name}": float(value) for name, value in self.eval_metrics(env, res["finals"]).items()})
        return out

    def train(self, resume: bool = True) -> list[dict[str, float]]:
        """Run until ``config.total_frames``; resumes from the latest checkpoint when ``resume``."""
        cfg = self.config
        resumed = self.resume() if resume else False
        if not resumed:
            seed_everything(cfg.seed)
            self._pending_rng = self._collector_state = self._eval_env_rng = None
        self.logger, self.run_id = make_logger(
            self.logger_kind, self.run_dir, self.exp_name, run_id=self.run_id,
            config={**asdict(cfg), **self.hparams},
        )
        # the CSV files hold exactly the checkpoint's rows: what a killed run logged after it goes
        rewrite_csv_logs(self.logger, self.history)
        remaining = cfg.total_frames - self.frames
        if remaining <= 0 and self.completed:
            # what runs after train() (a recipe's final evaluation) sees the generators it saw then
            self._apply_pending_rng()
            return self.history
        eval_env = self._make_eval_env()
        collector = self._make_collector(remaining) if remaining > 0 else None
        self._apply_pending_rng()  # last: building the collector and the eval env draws from the generators
        self._collector, self._eval_env = collector, eval_env
        pbar = tqdm(total=cfg.total_frames, initial=self.frames, disable=not cfg.progress, unit="step", dynamic_ncols=True)
        t_start, frames_start = time.perf_counter(), self.frames
        last_eval: dict[str, float] = {}
        try:
            for batch in self._batches(collector):
                t_iter = time.perf_counter()
                metrics = self.step(batch)
                if not isinstance(collector, Collector):
                    # worker processes hold their own copy of the policy (normaliser buffers included)
                    collector.update_policy_weights_()
                if cfg.eval_every and self.iteration % cfg.eval_every == 0:
                    last_eval = self.evaluate(eval_env)
                    metrics.update(last_eval)
                elapsed = time.perf_counter() - t_start
                metrics["time/steps_per_s"] = (self.frames - frames_start) / max(elapsed, 1e-9)
                metrics["time/update_s"] = time.perf_counter() - t_iter
                metrics["frames"] = self.frames
                self._log(metrics)
                pbar.update(batch.numel())
                pbar.set_postfix(
                    ret=f"{metrics.get('train/episode_return', float('nan')):.1f}",
                    eval=f"{last_eval.get('eval/return_mean', float('nan')):.1f}",
                    sps=f"{metrics['time/steps_per_s']:.0f}",
                )
                if self.iteration % cfg.checkpoint_every == 0:
                    self.save()
                if self.frames >= cfg.total_frames:
                    break
            self._capture_runtime_state()  # before shutdown frees the collector's carried tensordict
        finally:
            self._collector = None
            if collector is not None:
                collector.shutdown()
            pbar.close()
        if not (cfg.eval_every and self.iteration % cfg.eval_every == 0):
            final = self.evaluate(eval_env)
            final["frames"] = self.frames
            self._log(final)
        self.completed = True
        self.save()
        self._eval_env = None
        eval_env.close()
        return self.history

    # ------------------------------------------------------------------ loop pieces
    def _update_normalizer(self, batch: TensorDictBase) -> None:
        normalizer = getattr(self.actor, "observation_normalizer", None)
        if normalizer is not None:
            # statistics move only here, from collected data (frozen in losses and lookahead)
            normalizer.update(batch.get(self.actor.keys.observation_keys[0]))

    def _batches(self, collector):
        """The collector's batches (none without a collector). A NaN/inf observation can break the
        policy inside the collector, before :meth:`_check_collected` sees the batch: then the error
        is reported as the :class:`NonFiniteBatchError` it is."""
        if collector is None:
            return
        failed = _FailedInput()
        # single process only: worker processes act with their own copy of the actor
        handle = self.actor.register_forward_hook(failed, always_call=True) if isinstance(collector, Collector) else None
        try:
            batches = iter(collector)
            while True:
                try:
                    batch = next(batches)
                except StopIteration:
                    return
                except Exception:
                    if failed.input is not None:
                        check_finite_batch(failed.input, self._finite_keys(), iteration=self.iteration + 1,
                                           source="the env's output the policy failed on while collecting",
                                           fix=_ENV_FIX)
                    raise
                yield batch
        finally:
            if handle is not None:
                handle.remove()

    def _finite_keys(self) -> list:
        obs = list(self.actor.keys.observation_keys)
        return obs + [("next", *((k,) if isinstance(k, str) else tuple(k))) for k in obs] + [("next", "reward")]

    def _check_collected(self, batch: TensorDictBase) -> None:
        check_finite_batch(batch, self._finite_keys(), iteration=self.iteration, source="the collected batch",
                           fix=_ENV_FIX)

    def _check_relabelled(self, batch: TensorDictBase) -> None:
        names = ", ".join(repr(h.name) for h in self.batch_hooks)
        check_finite_batch(
            batch, [("next", "reward")], iteration=self.iteration, source=f"the reward after batch hook(s) {names}",
            fix="The hook produced it (e.g. a diverged discriminator): lower its learning rate or check its inputs.",
        )

    def _make_eval_env(self) -> EnvBase:
        env = self.eval_env_fn()
        env.set_seed(self.config.seed + EVAL_SEED_OFFSET)
        if self._eval_env_rng is not None:
            set_env_rng_state(env, self._eval_env_rng)
        return env

    def _make_collector(self, remaining: int):
        cfg = self.config
        # round up to whole batches; the collector counts frames itself
        frames = math.ceil(remaining / cfg.frames_per_batch) * cfg.frames_per_batch
        # seed + frames: a resume that cannot restore the envs' position starts new episodes, not the first ones again
        collector = self.collector_fn(
            _seeded(self.env_fn, cfg.seed + self.frames), self.actor, cfg.frames_per_batch, frames, self.device
        )
        if self.frames > 0 and not _restore_collector_position(collector, self._collector_state):
            warnings.warn(
                f"Resuming {self.run_dir} at {self.frames} frames without the collector's position (the "
                "checkpoint has none, or this collector/env cannot restore it): the envs start new episodes, "
                "so the run will not be bit-identical to an uninterrupted one. Exact resume needs the "
                "single-process collector and envs with rng_state()/set_rng_state() and "
                "reset(td, set_state=True) (every torchrl_oirl env).",
                stacklevel=3,
            )
        return collector

    def _apply_pending_rng(self) -> None:
        if self._pending_rng is not None:
            restore_rng_state(self._pending_rng)
            self._pending_rng = None

    def _capture_runtime_state(self) -> None:
        """Read the collector's position and the eval env's RNG from the live objects, if any."""
        if self._collector is not None:
            self._collector_state = _collector_position(self._collector)
        if self._eval_env is not None:
            self._eval_env_rng = env_rng_state(self._eval_env)

    def _log(self, metrics: dict[str, float]) -> None:
        metrics = {k: float(v) for k, v in metrics.items()}
        self.history.append(metrics)
        log_metrics(self.logger, metrics, step=self.frames)


def _make_adam(groups: list[dict], *, lr: float, eps: float) -> torch.optim.Adam:
    """Adam over parameter ``groups`` with the fused kernel where every parameter allows it (one CPU/CUDA
    device, floating point): the same update rule as the foreach kernel, ~20 % cheaper per minibatch on
    64-row batches, where the optimiser step is per-op overhead rather than arithmetic."""
    params = [p for g in groups for p in g["params"]]
    fusable = (len({p.device for p in params}) == 1 and params[0].device.type in ("cpu", "cuda")
               and all(p.is_floating_point() for p in params))
    if fusable:
        return torch.optim.Adam(groups, lr=lr, eps=eps, fused=True)
    return torch.optim.Adam(groups, lr=lr, eps=eps, foreach=True)


@torch.no_grad()
def _clip_grad_norm(params: Sequence[torch.Tensor], max_norm: float) -> torch.Tensor:
    """``torch.nn.utils.clip_grad_norm_(params, max_norm)`` (L2, foreach) for parameters on one CPU
    device with one dtype, without its per-call grouping: the same kernels on the same gradients."""
    grads = [p.grad for p in params if p.grad is not None]
    if not grads:
        return torch.tensor(0.0)
    total_norm = torch.linalg.vector_norm(torch.stack(torch._foreach_norm(grads, 2.0)), 2.0)
    clip_coef = max_norm / (total_norm + 1e-6)
    torch._foreach_mul_(grads, torch.clamp(clip_coef, max=1.0))
    return total_norm


def _episode_stats(batch: TensorDictBase) -> dict[str, float]:
    """Mean return and length of the episodes that ended in this batch (``RewardSum``/``StepCounter`` keys)."""
    done = batch.get(("next", "done"), None)
    ep_ret = batch.get(("next", "episode_reward"), None)
    out: dict[str, float] = {}
    if done is None or ep_ret is None or not done.any():
        return out
    out["train/episode_return"] = float(ep_ret[done].mean())
    ep_len = batch.get(("next", "step_count"), None)
    if ep_len is not None:
        out["train/episode_length"] = float(ep_len[done].float().mean())
    return out


def _seeded(env_fn: Callable[[], EnvBase], seed: int) -> Callable[[], EnvBase]:
    def make() -> EnvBase:
        env = env_fn()
        env.set_seed(seed)
        return env

    return make


class _FailedInput:
    """A forward hook (``always_call=True``) keeping the input of an actor call that raised."""

    def __init__(self):
        self.input: TensorDictBase | None = None

    def __call__(self, module, args, result):
        if result is None and args and isinstance(args[0], TensorDictBase):
            self.input = args[0]


def _collector_position(collector) -> dict[str, Any] | None:
    """Where a single-process collector stands: its carried tensordict (sim_state, step_count,
    prev_option, is_init, episode_reward, trajectory ids...), its envs' generators and its
    trajectory counter. ``None`` when it cannot be restored (worker processes, envs without
    ``rng_state``/``set_state``)."""
    carrier = getattr(collector, "_carrier", None)  # TorchRL's Collector; its state_dict omits it
    env = getattr(collector, "env", None)
    if not isinstance(carrier, TensorDictBase) or env is None or not _supports_set_state(env):
        return None
    env_rng = env_rng_state(env)
    if env_rng is None:
        return None
    leaves = dict(carrier.items(True, True))
    if not all(isinstance(v, torch.Tensor) for v in leaves.values()):
        return None
    return {"carrier": carrier.clone().to_dict(), "env_rng": env_rng,
            "traj_pool": collector.state_dict().get("traj_pool")}


def _restore_collector_position(collector, position: dict[str, Any] | None) -> bool:
    """Put a freshly built collector where :func:`_collector_position` found the old one: the envs'
    simulator states through ``reset(td, set_state=True)``, their generators, then the carried
    tensordict itself (the option carry, init flags and running returns live only there)."""
    carrier = getattr(collector, "_carrier", None)
    env = getattr(collector, "env", None)
    if position is None or not isinstance(carrier, TensorDictBase) or env is None or not _supports_set_state(env):
        return False
    saved = TensorDict.from_dict(position["carrier"], batch_size=carrier.batch_size)
    state_keys = [k for k in env.state_spec.keys(True, True) if k in saved.keys(True, True)]
    td = saved.select(*state_keys).clone()
    # every env, explicitly: batched envs otherwise reset only those flagged done
    td.set("_reset", torch.ones(env.full_done_spec["done"].shape, dtype=torch.bool, device=td.device))
    env.reset(td, set_state=True)
    set_env_rng_state(env, position["env_rng"])
    carrier.update(saved)
    pool = position.get("traj_pool")
    if pool is not None and hasattr(collector, "_traj_pool"):
        collector._traj_pool.load_state_dict(pool)
    return True


def _supports_set_state(env) -> bool:
    leaves = leaf_envs(env)
    return leaves is not None and all(getattr(e, "_supports_set_state", False) for e in leaves)


def _default_collector(env_fn, policy, frames_per_batch, total_frames, device):
    return Collector(env_fn, policy, frames_per_batch=frames_per_batch, total_frames=total_frames, device=device)
