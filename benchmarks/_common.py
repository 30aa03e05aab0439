"""Helpers shared by the benchmarks: build the training pieces the way the recipes do, time iterations.

Everything here reuses the package's own builders (``make_training_env``, ``build_policy``, and for oIRL
``torchrl_oirl.runs.oirl.build_oirl``, the wiring ``train_oirl`` trains), so a benchmark measures the code a
user runs.

The timed loop (:func:`time_iterations`, :class:`IterationTimer`) collects a batch and calls the
trainer's own :meth:`OnPolicyTrainer.step` on it (batch checks → batch hooks → option-aware GAE →
epochs → normaliser update), the iteration :meth:`OnPolicyTrainer.train` runs, without its logging,
evaluation and checkpointing, which are not part of an iteration's cost. ``OIRL_PACKAGE_ROOT`` must
therefore hold a package that has ``OnPolicyTrainer.step`` and ``torchrl_oirl.provenance``.
"""
from __future__ import annotations

import os
import resource
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
# OIRL_PACKAGE_ROOT points the benchmarks at another copy of the package (e.g. a snapshot of an
# earlier commit, for before/after figures measured under the same machine conditions)
PACKAGE_ROOT = Path(os.environ.get("OIRL_PACKAGE_ROOT", ROOT))
if str(PACKAGE_ROOT) not in sys.path:
    sys.path.insert(0, str(PACKAGE_ROOT))

import torch  # noqa: E402
from tensordict import TensorDictBase  # noqa: E402
from torchrl.envs.utils import ExplorationType, set_exploration_type  # noqa: E402

from torchrl_oirl.envs import make_env  # noqa: E402
from torchrl_oirl.objectives import PPOCLoss  # noqa: E402
from torchrl_oirl.provenance import git_commit  # noqa: E402
from torchrl_oirl.runs.common import build_policy, make_training_env  # noqa: E402
from torchrl_oirl.runs.oirl import build_oirl  # noqa: E402
from torchrl_oirl.trainers import OnPolicyConfig, OnPolicyTrainer, seed_everything  # noqa: E402
from torchrl_oirl.trainers.on_policy import _seeded  # noqa: E402

__all__ = ["ROOT", "PACKAGE_ROOT", "package_commit", "machine_state", "git_head", "peak_rss_mb", "set_threads",
           "command_line", "resolve_lookahead_samples", "stand_in_demos", "build_ppoc_trainer", "build_oirl_trainer", "time_iterations",
           "time_callable", "IterationTimer", "TorchRLPPO", "MACHINE_NOTE"]

MACHINE_NOTE = ("2-core machine shared with other sessions' jobs (expert trainings, test runs) that came and went "
                "during this session: figures are measured on at most one free core, often less; machine_state "
                "records the load around each measurement. Compare rows of the same run, not figures across runs.")


def machine_state() -> dict[str, Any]:
    """1-minute load average and the other processes with ≥ 20 % CPU (``ps`` %CPU, i.e. averaged
    over each process's lifetime): this machine is shared, so every figure carries this record."""
    state: dict[str, Any] = {"loadavg_1m": round(os.getloadavg()[0], 2), "cpus": os.cpu_count()}
    try:
        ps = subprocess.run(["ps", "-eo", "pid,pcpu,args", "--sort=-pcpu"], capture_output=True, text=True,
                            check=True).stdout.splitlines()[1:]
        me = {os.getpid(), os.getppid()}
        busy = []
        for line in ps:
            pid, pcpu, args = line.split(None, 2)
            if float(pcpu) >= 20 and int(pid) not in me:
                busy.append(f"{float(pcpu):.0f}% {args[:90]}")
        state["other_busy_processes"] = busy[:6]
    except (OSError, subprocess.CalledProcessError, ValueError):
        pass
    return state


def git_head() -> str:
    """The checkout's commit (``git rev-parse HEAD``; uncommitted edits are not marked here: see
    :func:`package_commit`)."""
    return git_commit(ROOT, mark_dirty=False)


def package_commit() -> str:
    """The commit of the package being measured: ``git_head()`` for this checkout, or the
    ``COMMIT`` file of a snapshot given by ``OIRL_PACKAGE_ROOT``."""
    if PACKAGE_ROOT != ROOT:
        marker = PACKAGE_ROOT / "COMMIT"
        return f"snapshot of {marker.read_text().strip()}" if marker.exists() else f"snapshot at {PACKAGE_ROOT}"
    try:
        dirty = subprocess.run(["git", "diff", "--quiet", "HEAD", "--", "torchrl_oirl"], cwd=ROOT,
                               capture_output=True).returncode == 1
    except OSError:
        dirty = False
    return git_head() + (" + uncommitted changes under torchrl_oirl/" if dirty else "")


def peak_rss_mb() -> float:
    """Peak resident set size of this process in MiB (Linux reports ``ru_maxrss`` in KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def set_threads(n: int) -> None:
    torch.set_num_threads(n)
    os.environ.setdefault("OMP_NUM_THREADS", str(n))


def emit(result: dict, out: Path | None) -> None:
    """Print a benchmark's JSON result and, with ``out``, write it there (its folder made)."""
    import json

    print(json.dumps(result, indent=1))
    if out:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(result, indent=1))


def command_line() -> str:
    """The command, written to be run from the repository root."""
    import shlex

    script = os.path.relpath(os.path.abspath(sys.argv[0]), ROOT)
    args = [os.path.relpath(os.path.abspath(a), ROOT) if os.path.exists(a) and os.sep in a else a for a in sys.argv[1:]]
    return " ".join(shlex.quote(x) for x in [os.path.relpath(sys.executable, ROOT), script, *args])


def resolve_lookahead_samples(value: int | None) -> int | None:
    """``--lookahead-samples`` of the oIRL benchmarks: ``None`` → the recipes' setting
    (``OIRLTrainingConfig.lookahead_samples``), ``0`` → ``None`` (expand every transition)."""
    if value is None:
        from torchrl_oirl.runs.transfer import OIRLTrainingConfig

        value = OIRLTrainingConfig().lookahead_samples
    return value or None


def _config(total_frames: int, frames_per_batch: int, epochs: int, minibatch_size: int | None, seed: int,
            lr: float = 3e-4, compile: bool = False) -> OnPolicyConfig:
    return OnPolicyConfig(total_frames=total_frames, frames_per_batch=frames_per_batch, epochs=epochs,
                          minibatch_size=minibatch_size, lr=lr, seed=seed, progress=False, eval_every=0,
                          checkpoint_every=10**9, compile=compile)


@torch.no_grad()
def stand_in_demos(env_name: str, actor, num_envs: int, frames: int, seed: int = 1) -> TensorDictBase:
    """Stand-in expert transitions: a stochastic rollout of ``actor`` itself (flat, policy keys removed).

    Only the *cost* of the discriminator step depends on the demonstrations (their size and keys),
    not their quality, so a rollout of the current policy is a faithful stand-in for timing.
    """
    env = make_training_env(env_name, actor.num_options, num_envs=num_envs, seed=seed)
    with set_exploration_type(ExplorationType.RANDOM):
        roll = env.rollout(max(1, frames // num_envs), actor, break_when_any_done=False)
    env.close()
    keys = list(actor.keys.observation_keys)
    keep = keys + ["action"] + [("next", k) for k in keys] + [("next", "terminated"), ("next", "done"),
                                                              ("next", "reward")]
    return roll.select(*keep).reshape(-1).clone()


def build_ppoc_trainer(env_name: str, num_options: int, *, num_envs: int, frames_per_batch: int = 2048,
                       epochs: int = 10, minibatch_size: int | None = 64, seed: int = 0, run_dir: str | Path,
                       total_frames: int = 10**9, lr: float = 3e-4, eval_episodes: int = 10,
                       eval_every: int = 0, logger: str = "none",
                       trainer_cls: type = OnPolicyTrainer, compile: bool = False) -> OnPolicyTrainer:
    """PPOC (PPO when ``num_options == 1``) as ``recipes/train_expert.py`` builds it (``compile``:
    :attr:`OnPolicyConfig.compile`)."""
    seed_everything(seed)
    env_fn = lambda: make_training_env(env_name, num_options, num_envs=num_envs)  # noqa: E731
    eval_fn = lambda: make_training_env(env_name, num_options, num_envs=min(eval_episodes, 10))  # noqa: E731
    actor, critic, _ = build_policy(env_fn(), num_options, env_name)
    cfg = _config(total_frames, frames_per_batch, epochs, minibatch_size, seed, lr, compile)
    cfg.eval_every, cfg.eval_episodes = eval_every, eval_episodes
    return trainer_cls(env_fn=env_fn, eval_env_fn=eval_fn, actor=actor, critic=critic,
                       loss=PPOCLoss(actor, critic), config=cfg, run_dir=run_dir, logger=logger,
                       exp_name=Path(run_dir).name)


def build_oirl_trainer(env_name: str, num_options: int, depth: int, *, num_envs: int, frames_per_batch: int = 2048,
                       epochs: int = 10, minibatch_size: int | None = None, seed: int = 0, run_dir: str | Path,
                       lookahead_samples: int | None = None, disc_steps: int = 1, demo_frames: int = 2048,
                       total_frames: int = 10**9, lookahead_sim_threads: int = 1,
                       compile: bool = False) -> tuple[OnPolicyTrainer, dict[str, Any]]:
    """One oIRL run built by the package's own :func:`torchrl_oirl.runs.oirl.build_oirl` (what
    ``train_oirl`` trains), with the benchmark's fixed PPO settings and stand-in demonstrations
    (:func:`stand_in_demos`, a rollout of the same initial policy). ``lookahead_sim_threads`` > 1 steps the
    lookahead's MuJoCo env on that many threads; ``compile``: :attr:`OnPolicyConfig.compile`."""
    seed_everything(seed)  # build_oirl re-seeds: this policy is the one it builds
    env = make_training_env(env_name, num_options, num_envs=num_envs)
    initial_actor, _, _ = build_policy(env, num_options, env_name)
    env.close()
    demos = stand_in_demos(env_name, initial_actor, num_envs, demo_frames)
    run = build_oirl(env_name=env_name, demos=demos, num_options=num_options, depth=depth, total_frames=total_frames,
                     seed=seed, run_dir=run_dir, logger="none", lookahead_samples=lookahead_samples,
                     disc_steps=disc_steps, num_envs=num_envs, eval_every=0, progress=False,
                     lookahead_env_fn=(lambda n: make_env(env_name, num_envs=n, sim_threads=lookahead_sim_threads))
                     if lookahead_sim_threads != 1 else None,
                     config=_config(total_frames, frames_per_batch, epochs, minibatch_size, seed, compile=compile))
    trainer = run["trainer"]
    info = {"demonstrations": f"stand-in: {demos.shape[0]} transitions of a stochastic rollout of the "
                              "(untrained) policy itself, not a trained expert",
            "lookahead_samples": lookahead_samples, "disc_steps": disc_steps,
            "lookahead_sim_threads": lookahead_sim_threads, "compile": compile,
            "minibatch_size": trainer.minibatch_size}
    return trainer, info


class IterationTimer:
    """Runs the trainer's own iteration, :meth:`OnPolicyTrainer.step`, one collected batch at a time (so
    two trainers can be interleaved under the same machine load) and records per-phase seconds.

    Phases: ``collect`` (the collector's next batch), ``hooks`` (batch checks and statistics, the batch
    hooks and the relabel check: the part of ``step`` before ``loss.compute_advantage``), ``advantage``
    (``loss.compute_advantage``), ``update`` (``trainer.update``'s epochs and the normaliser update: the
    rest of ``step``), ``total``. ``compute_advantage`` and ``update`` are timed by wrapping those
    methods of the trainer's own objects (nothing re-implemented); :meth:`close` unwraps them."""

    PHASES = ("collect", "hooks", "advantage", "update", "total")

    def __init__(self, trainer: OnPolicyTrainer, max_iterations: int = 1000):
        if not hasattr(trainer, "step"):
            raise RuntimeError(f"The package at {PACKAGE_ROOT} has no OnPolicyTrainer.step, which the benchmarks "
                               "time: point OIRL_PACKAGE_ROOT at a snapshot of a commit that has it.")
        self.trainer = trainer
        cfg = trainer.config
        # seeded as OnPolicyTrainer.train seeds a fresh run's collector
        self.collector = trainer.collector_fn(_seeded(trainer.env_fn, cfg.seed), trainer.actor, cfg.frames_per_batch,
                                              max_iterations * cfg.frames_per_batch, trainer.device)
        self._it = iter(self.collector)
        self._spans: dict[str, tuple[float, float]] = {}
        self._wrapped = [(trainer.loss, "compute_advantage", "advantage"), (trainer, "update", "update")]
        for owner, method, phase in self._wrapped:
            object.__setattr__(owner, method, self._timed(getattr(owner, method), phase))
        self.records: list[dict[str, float]] = []

    def _timed(self, fn, phase: str):
        def wrapper(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self._spans[phase] = (t0, time.perf_counter())

        return wrapper

    def step(self, record: bool = True) -> dict[str, float]:
        c0 = time.process_time()
        t0 = time.perf_counter()
        batch = next(self._it)
        t1 = time.perf_counter()
        self._spans.clear()
        self.trainer.step(batch)
        t4 = time.perf_counter()
        (t2, _), (u0, _) = self._spans["advantage"], self._spans["update"]
        rec = dict(zip(self.PHASES, (t1 - t0, t2 - t1, u0 - t2, t4 - u0, t4 - t0)), frames=batch.numel(),
                   cpu=time.process_time() - c0)
        if record:
            self.records.append(rec)
        return rec

    def summary(self) -> dict[str, Any]:
        recs = self.records
        total = sum(r["total"] for r in recs)
        cpu = sum(r["cpu"] for r in recs)
        frames = sum(r["frames"] for r in recs)
        return {"iterations": len(recs), "frames": frames, "seconds": total, "steps_per_s": frames / total,
                "s_per_iter": total / len(recs), "cpu_s_per_iter": cpu / len(recs), "steps_per_cpu_s": frames / cpu,
                "phase_s_per_iter": {k: sum(r[k] for r in recs) / len(recs) for k in self.PHASES},
                "per_iter_s": [round(r["total"], 4) for r in recs]}

    def close(self) -> None:
        for owner, method, _ in self._wrapped:
            owner.__dict__.pop(method, None)  # back to the class's method
        self.collector.shutdown()


def time_iterations(trainer: OnPolicyTrainer, *, warmup: int = 1, iterations: int | None = None,
                    seconds: float | None = None, max_iterations: int = 1000) -> dict[str, Any]:
    """Run the trainer's iteration (:meth:`OnPolicyTrainer.step` on collected batches); time ``iterations``
    (or as many as fit in ``seconds``, at least 2) after ``warmup`` untimed ones. Returns per-phase
    seconds per iteration."""
    timer = IterationTimer(trainer, max_iterations=warmup + (iterations or max_iterations))
    try:
        for _ in range(warmup):
            timer.step(record=False)
        t_start = time.perf_counter()
        while True:
            timer.step()
            n = len(timer.records)
            if iterations is not None and n >= iterations:
                break
            if iterations is None and n >= 2 and time.perf_counter() - t_start >= seconds:
                break
            if n >= max_iterations:
                break
    finally:
        timer.close()
    return timer.summary()


# ---------------------------------------------------------------------------------------------- TorchRL PPO
class TorchRLPPO:
    """TorchRL's own PPO, wired the way TorchRL's ``sota-implementations/ppo/ppo_mujoco.py`` does it.

    ``Collector`` → per epoch: ``GAE`` over the batch, extend a ``TensorDictReplayBuffer``
    (``LazyTensorStorage`` + ``SamplerWithoutReplacement``), ``ClipPPOLoss`` on its minibatches,
    separate Adam optimisers for actor and critic. Networks: 2×64 tanh MLPs, actor
    ``TanhNormal`` with a state-independent scale (``AddStateIndependentNormalScale``),
    orthogonal init as in the example. Observations: ``VecNormV2`` + clip ±10 in the env (the
    example's ``VecNorm``; image observations are not normalised). Loss settings are the
    example's config (``clip 0.2, critic l2 × 0.25, entropy 0, normalised advantages``); the example's
    lr/clip annealing is left out; gradients are clipped at 0.5 norm (as PPOC and SB3 do).
    Runs on our env (``make_env(env_name)``), so rows compare the same simulator.
    """

    def __init__(self, env_name: str, *, num_envs: int = 8, frames_per_batch: int = 2048, epochs: int = 10,
                 minibatch_size: int = 64, lr: float = 3e-4, seed: int = 0, total_frames: int = 10**9,
                 max_grad_norm: float = 0.5):
        from tensordict.nn import AddStateIndependentNormalScale, TensorDictModule
        from torch import nn
        from torchrl.collectors import Collector
        from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
        from torchrl.data.replay_buffers.samplers import SamplerWithoutReplacement
        from torchrl.envs import ClipTransform, Compose, RewardSum, TransformedEnv, VecNormV2
        from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator
        from torchrl.objectives import ClipPPOLoss
        from torchrl.objectives.value import GAE

        from torchrl_oirl.modules.factory import ConvMLPEncoder, observation_keys_for

        seed_everything(seed)
        self.env_name, self.num_envs, self.seed = env_name, num_envs, seed
        self.epochs, self.max_grad_norm = epochs, max_grad_norm
        base = make_env(env_name, num_envs=num_envs, seed=seed)
        obs_keys = list(observation_keys_for(base))
        self.obs_keys = obs_keys
        self.image = obs_keys == ["image", "direction"]
        if self.image:
            self._norm_transforms = None
            env = TransformedEnv(base, Compose(RewardSum()))
        else:
            self.vecnorm = VecNormV2(in_keys=["observation"], decay=0.99999, eps=1e-2, reduce_batch_dims=True)
            env = TransformedEnv(base, Compose(self.vecnorm, ClipTransform(in_keys=["observation"], low=-10, high=10),
                                               RewardSum()))
        self.env = env
        action_spec = base.action_spec_unbatched

        def init(module, last_gain):
            linears = [m for m in module.modules() if isinstance(m, nn.Linear)]
            for i, layer in enumerate(linears):
                nn.init.orthogonal_(layer.weight, last_gain if i == len(linears) - 1 else 1.0)
                layer.bias.data.zero_()
            return module

        if self.image:
            n_actions = action_spec.space.n
            actor_net = init(nn.Sequential(ConvMLPEncoder(tuple(base.observation_spec["image"].shape[-3:])),
                                           nn.Linear(64, n_actions)), 0.01)
            critic_net = init(nn.Sequential(ConvMLPEncoder(tuple(base.observation_spec["image"].shape[-3:])),
                                            nn.Linear(64, 1)), 1.0)

            class _Multi(nn.Module):
                def __init__(self, seq):
                    super().__init__()
                    self.seq = seq

                def forward(self, image, direction):
                    return self.seq[1](self.seq[0](image, direction))

            actor = ProbabilisticActor(TensorDictModule(_Multi(actor_net), in_keys=obs_keys, out_keys=["logits"]),
                                       in_keys=["logits"], spec=base.full_action_spec_unbatched,
                                       distribution_class=torch.distributions.Categorical, return_log_prob=True,
                                       default_interaction_type=ExplorationType.RANDOM)
            critic = ValueOperator(_Multi(critic_net), in_keys=obs_keys)
        else:
            obs_dim = base.observation_spec["observation"].shape[-1]
            act_dim = action_spec.shape[-1]
            policy_mlp = init(MLP(in_features=obs_dim, out_features=act_dim, num_cells=[64, 64],
                                  activation_class=nn.Tanh), 1.0)
            policy_mlp = nn.Sequential(policy_mlp, AddStateIndependentNormalScale(act_dim, scale_lb=1e-8))
            actor = ProbabilisticActor(
                TensorDictModule(policy_mlp, in_keys=["observation"], out_keys=["loc", "scale"]),
                in_keys=["loc", "scale"], spec=base.full_action_spec_unbatched, distribution_class=TanhNormal,
                distribution_kwargs={"low": action_spec.space.low, "high": action_spec.space.high,
                                     "tanh_loc": False},
                return_log_prob=True, default_interaction_type=ExplorationType.RANDOM)
            critic = ValueOperator(init(MLP(in_features=obs_dim, out_features=1, num_cells=[64, 64],
                                            activation_class=nn.Tanh), 0.01), in_keys=["observation"])
        self.actor, self.critic = actor, critic
        self.collector = Collector(env, actor, frames_per_batch=frames_per_batch, total_frames=total_frames)
        self.buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(frames_per_batch),
                                             sampler=SamplerWithoutReplacement(), batch_size=minibatch_size)
        self.adv = GAE(gamma=0.99, lmbda=0.95, value_network=critic, average_gae=False)
        self.loss = ClipPPOLoss(actor, critic, clip_epsilon=0.2, loss_critic_type="l2", entropy_coeff=0.0,
                                critic_coeff=0.25, normalize_advantage=True)
        self.actor_optim = torch.optim.Adam(actor.parameters(), lr=lr, eps=1e-5)
        self.critic_optim = torch.optim.Adam(critic.parameters(), lr=lr, eps=1e-5)
        self._iter = iter(self.collector)
        self.frames = 0

    def iteration(self) -> TensorDictBase:
        """Collect one batch and run the PPO epochs on it; returns the batch."""
        data = next(self._iter)
        self.frames += data.numel()
        params = list(self.actor.parameters()) + list(self.critic.parameters())
        for _ in range(self.epochs):
            with torch.no_grad():
                data = self.adv(data)
            self.buffer.extend(data.reshape(-1))
            for batch in self.buffer:
                loss = self.loss(batch)
                total = loss["loss_critic"] + loss["loss_objective"] + loss["loss_entropy"]
                self.actor_optim.zero_grad(set_to_none=True)
                self.critic_optim.zero_grad(set_to_none=True)
                total.backward()
                torch.nn.utils.clip_grad_norm_(params, self.max_grad_norm)
                self.actor_optim.step()
                self.critic_optim.step()
        return data

    def eval_env(self, num_envs: int, seed: int):
        """An evaluation env with the training normalisation statistics, frozen."""
        from torchrl.envs import ClipTransform, Compose, RewardSum, TransformedEnv

        base = make_env(self.env_name, num_envs=num_envs, seed=seed)
        if self.image:
            return TransformedEnv(base, RewardSum())
        return TransformedEnv(base, Compose(self.vecnorm.frozen_copy(),
                                            ClipTransform(in_keys=["observation"], low=-10, high=10), RewardSum()))

    def shutdown(self) -> None:
        self.collector.shutdown()


def time_callable(step, *, warmup: int = 1, iterations: int | None = None, seconds: float | None = None,
                  frames_per_call: int) -> dict[str, Any]:
    """Time ``step()`` (one whole training iteration) like :func:`time_iterations`."""
    for _ in range(warmup):
        step()
    times, cpus = [], []
    t_start = time.perf_counter()
    while True:
        c0 = time.process_time()
        t0 = time.perf_counter()
        step()
        times.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
        if iterations is not None and len(times) >= iterations:
            break
        if iterations is None and len(times) >= 2 and time.perf_counter() - t_start >= seconds:
            break
    total = sum(times)
    return {"iterations": len(times), "frames": len(times) * frames_per_call, "seconds": total,
            "steps_per_s": len(times) * frames_per_call / total, "s_per_iter": total / len(times),
            "cpu_s_per_iter": sum(cpus) / len(cpus), "steps_per_cpu_s": len(times) * frames_per_call / sum(cpus),
            "per_iter_s": [round(x, 4) for x in times]}
