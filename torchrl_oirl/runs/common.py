"""Shared recipe plumbing: per-family defaults (the paper's two hyper-parameter tables), envs, policies."""
from __future__ import annotations

import functools

from dataclasses import dataclass
from typing import Any

from torchrl.envs import EnvBase

from torchrl_oirl.envs import make_env
from torchrl_oirl.envs.option_carry import make_option_env
from torchrl_oirl.envs.registry import _REGISTRY
from torchrl_oirl.modules import make_option_actor_critic
from torchrl_oirl.provenance import git_commit
from torchrl_oirl.trainers import OnPolicyConfig

__all__ = ["FamilyDefaults", "env_family", "family_defaults", "make_training_env", "build_policy", "policy_arch", "learner_env_params",
           "trainer_config", "git_commit", "make_collector_fn"]


@dataclass(frozen=True)
class FamilyDefaults:
    lr: float
    epochs: int
    minibatch_size: int | None  # None: 64 for K=1, 32 for K>1
    frames_per_batch: int
    num_envs: int
    normalize_observations: bool
    distribution: str


# MuJoCo: the paper's Table "Policy optimisation parameters for MuJoCo"; MiniGrid: its MiniGrid table.
_DEFAULTS = {
    "mujoco": FamilyDefaults(3e-4, 10, None, 2048, 8, True, "tanh_normal"),
    "minigrid": FamilyDefaults(7e-4, 4, 256, 2048, 8, False, "categorical"),
    "toy": FamilyDefaults(3e-3, 4, 64, 256, 4, False, "categorical"),
}


def env_family(env_name: str) -> str:
    if env_name not in _REGISTRY:
        make_env(env_name)  # raises the registry's clear error
    return _REGISTRY[env_name].family


def family_defaults(env_name: str) -> FamilyDefaults:
    return _DEFAULTS.get(env_family(env_name), _DEFAULTS["mujoco"])


def make_training_env(env_name: str, num_options: int, num_envs: int = 1, seed: int | None = None,
                      **params: Any) -> EnvBase:
    """``make_env`` + the option transforms (InitTracker, OptionCarry, RewardSum)."""
    return make_option_env(make_env(env_name, num_envs=num_envs, seed=seed, **params), num_options)


def learner_env_params(env_name: str, fixed_horizon: bool) -> dict[str, Any]:
    """``make_env`` parameters of the learner's own envs (collection and the recursive loss's lookahead).

    With ``fixed_horizon`` a body whose episode ends when it falls (the envs with ``terminate_when_unhealthy``:
    Ant, Walker2d and their variants) runs every episode to its time limit instead, as imitation's ``seals`` envs:
    a negative learned reward can then not be escaped by falling (the survival bias, ``results/survival_bias/``).
    On Ant-Maze / Ant-Push the goal does not end it either (``terminate_at_goal``): no early end of any kind, so the
    learned reward's sign makes no exit attractive, and the task's goal says nothing the demonstrations do not.
    Evaluation keeps each env's own rule. A MuJoCo env that never ends early (HalfCheetah) needs nothing; any other
    family is an error (its episodes end at a goal or a time limit, not at a fall)."""
    if not fixed_horizon:
        return {}
    if env_family(env_name) != "mujoco":
        raise ValueError(f"fixed_horizon applies to MuJoCo bodies that end an episode when they fall (Ant, Walker2d and "
                         f"their variants); {env_name!r} ({env_family(env_name)}) has no such rule: drop --fixed-horizon.")
    return {name: False for name in _early_ends(env_name)}


@functools.lru_cache(maxsize=None)
def _early_ends(env_name: str) -> tuple[str, ...]:
    """The switches of ``env_name``'s early ends: ``terminate_when_unhealthy`` where an episode ends when the body
    falls, ``terminate_at_goal`` where it ends at a goal (asked of a one-env copy, once per name)."""
    env = make_env(env_name, num_envs=1)
    try:
        return tuple(name for name in ("terminate_when_unhealthy", "terminate_at_goal") if hasattr(env, name))
    finally:
        env.close()


def policy_arch(env_name: str, **overrides) -> dict[str, Any]:
    """The :func:`make_option_actor_critic` keyword arguments of ``env_name``'s family (``overrides`` on top):
    what :func:`build_policy` builds, and what an exported policy records to be rebuilt."""
    d = family_defaults(env_name)
    arch: dict[str, Any] = {"num_cells": (64, 64), "normalize_observations": d.normalize_observations}
    if d.distribution != "categorical":
        arch["distribution"] = d.distribution
    arch.update(overrides)
    return arch


def build_policy(env: EnvBase, num_options: int, env_name: str, **overrides):
    """Actor and critic with the family's architecture; returns ``(actor, critic, arch)``."""
    arch = policy_arch(env_name, **overrides)
    actor, critic = make_option_actor_critic(env, num_options, **arch)
    return actor, critic, arch


def trainer_config(env_name: str, *, total_frames: int, seed: int, device: str = "cpu", eval_every: int = 10,
                   eval_episodes: int = 10, progress: bool = True, checkpoint_every: int = 10,
                   termination_lr: float | None = None, compile: bool = False) -> OnPolicyConfig:
    d = family_defaults(env_name)
    return OnPolicyConfig(total_frames=total_frames, frames_per_batch=d.frames_per_batch, epochs=d.epochs,
                          minibatch_size=d.minibatch_size, lr=d.lr, seed=seed, device=device,
                          eval_every=eval_every, eval_episodes=eval_episodes, progress=progress,
                          checkpoint_every=checkpoint_every, termination_lr=termination_lr, compile=compile)


def make_collector_fn(kind: str = "single", num_workers: int = 2):
    """``collector_fn`` for :class:`OnPolicyTrainer`: ``"single"`` (one process, the default),
    ``"multisync"`` (TorchRL ``MultiSyncCollector`` with ``num_workers`` worker processes) or
    ``"ray"`` (TorchRL's ``RayCollector`` with ``num_workers`` Ray actors, for several machines;
    needs ``pip install -e '.[ray]'``).

    Both worker kinds are synchronous: every batch holds ``frames_per_batch / num_workers`` steps of
    each worker (shape ``[num_workers, *env batch, time]``), all collected with the weights of the
    last update, which ``OnPolicyTrainer`` pushes to the workers after each optimisation phase
    (``update_policy_weights_()``; the normaliser's statistics are buffers and travel with them).
    Each worker seeds its envs and its torch generator with its own seed, drawn from the trainer's
    generator when the collector is built (so a run is reproducible from its seed): without it the
    workers step identical episodes (same env seed, and torch's fixed default seed in each new
    worker process).

    ``"ray"`` connects to the cluster Ray finds (``RAY_ADDRESS``, or the one ``ray start`` runs on
    this machine) or starts a local one, and shuts down only what it started. Weights reach the
    workers through Ray's object store (TorchRL's ``RayWeightUpdater``), so no other port is opened:
    TorchRL's default ``RayWeightSyncScheme`` opens a ``torch.distributed`` store on every interface
    and tells the workers the address ``socket.gethostbyname(hostname)``, which is a loopback
    address on many machines."""
    import os
    import warnings

    import torch
    from torchrl.collectors import MultiSyncCollector

    if kind == "single":
        return None
    if kind not in ("multisync", "ray"):
        raise ValueError(f"Unknown collector {kind!r}; choose 'single', 'multisync' or 'ray'.")
    if num_workers < 1:
        raise ValueError(f"num_workers must be >= 1, got {num_workers}.")

    def worker_env_fns(env_fn, total_frames):
        # total_frames is what is left of the run: a resumed collector gets seeds of its own
        seeds = [(int(s) + total_frames) % (2**31 - 1) for s in torch.randint(0, 2**31 - 1, (num_workers,))]
        head_pid = os.getpid()

        def worker_env_fn(seed):
            def make():
                env = env_fn()
                env.set_seed(seed)
                if os.getpid() != head_pid:  # the worker's own sampling stream, never the trainer's
                    torch.manual_seed(seed)
                return env
            return make

        return [worker_env_fn(s) for s in seeds]

    if kind == "multisync":
        def fn(env_fn, policy, frames_per_batch, total_frames, device):
            from torchrl.weight_update import SharedMemWeightSyncScheme

            # atomic: workers act with a private copy refreshed by update_policy_weights_()
            # after each optimisation phase, never with half-updated weights
            return MultiSyncCollector(worker_env_fns(env_fn, total_frames), policy, frames_per_batch=frames_per_batch,
                                      total_frames=total_frames, device=device,
                                      weight_sync_schemes={"policy": SharedMemWeightSyncScheme(atomic=True)})
        return fn

    def fn(env_fn, policy, frames_per_batch, total_frames, device):
        try:
            import ray  # torchrl imports without it, and fails later, less clearly
        except ImportError as err:
            raise ImportError("collector='ray' needs Ray: pip install -e '.[ray]'") from err
        from tensordict import TensorDict
        from torchrl.collectors import Collector
        from torchrl.collectors.distributed import RayCollector
        from torchrl.collectors.weight_update import RayWeightUpdater

        class RayWorker(Collector):
            """TorchRL's ``Collector``; Ray prefixes each line a worker logs with its actor's repr, which
            for ``Collector`` is the whole env and policy (~90 lines)."""

            def __repr__(self) -> str:
                return "RayWorker"

        if frames_per_batch % num_workers:
            raise ValueError(f"collector='ray' splits each batch evenly over its workers: frames_per_batch="
                             f"{frames_per_batch} is not a multiple of num_workers={num_workers}.")
        # one CPU per worker, a GPU share only when the policy runs on one (TorchRL's default asks for
        # 0.2 GPU whenever the learner has CUDA, and reserves 2 GiB per worker, which small nodes lack)
        resources = {"num_cpus": 1}
        if device is not None and torch.device(device).type == "cuda":
            resources["num_gpus"] = 0.2
        # the updater ray.put()s these (a view of the live weights and buffers) at each update_policy_weights_()
        updater = RayWeightUpdater(policy_weights=TensorDict.from_module(policy).data, remote_collectors=[])
        collector = RayCollector(worker_env_fns(env_fn, total_frames), policy, frames_per_batch=frames_per_batch,
                                 total_frames=total_frames, device=device, sync=True, weight_updater=updater,
                                 remote_configs=resources, collector_class=RayWorker)
        # its actors exist only now; the updater sends to every one of them, each update
        updater.remote_collectors = collector.remote_collectors
        updater._batches_since_weight_update = [0] * len(collector.remote_collectors)
        cpus = ray.cluster_resources().get("CPU", 0)
        if cpus < num_workers:
            warnings.warn(f"collector='ray' starts {num_workers} workers of 1 CPU each on a Ray cluster with {cpus:g} "
                          "CPUs: the run waits until Ray has them (add machines with `ray start --address=...`, "
                          "or lower --num-workers).", stacklevel=2)
        return collector
    return fn


