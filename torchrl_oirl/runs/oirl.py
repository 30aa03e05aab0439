"""One oIRL training run and its transfer evaluations, shared by all recipes."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Sequence

import torch
from torchrl.envs import EnvBase, RewardScaling

from torchrl_oirl.data import cached_demonstrations
from torchrl_oirl.envs import make_env
from torchrl_oirl.envs.learned_reward import LearnedRewardTransform
from torchrl_oirl.envs.option_carry import make_option_env
from torchrl_oirl.experts import expert_path, load_expert
from torchrl_oirl.experts.waypoint import WaypointPlanner, maze_task, progress_fn, success_fn
from torchrl_oirl.modules import ConvMLPEncoder, OptionAIRLDiscriminator, OptionPosterior
from torchrl_oirl.objectives import OIRLLoss, PPOCLoss, RecursiveDiscriminatorLoss
from torchrl_oirl.runs.option_settings import OptionSettings
from torchrl_oirl.runs.common import (
    build_policy,
    env_family,
    family_defaults,
    learner_env_params,
    make_collector_fn,
    make_training_env,
    trainer_config,
)
from torchrl_oirl.trainers import OnPolicyConfig, OnPolicyTrainer, evaluate_policy, seed_everything
from torchrl_oirl.trainers.option_stats import option_cell_counts, switch_proximity
from torchrl_oirl.trainers.oirl_hook import DiscriminatorHook
from torchrl_oirl.trainers.option_diversity import OptionDiversityHook

__all__ = ["expert_demonstrations", "make_discriminator", "make_option_posterior", "build_oirl", "train_oirl", "evaluate_on", "learned_reward_env",
           "learned_reward_level", "train_on_learned_reward", "default_cache_dir", "STANDARDIZE_STEPS"]


OPTION_TRACES_KEPT = 8
"""Episodes whose option trace an evaluation keeps for plots."""


def default_cache_dir() -> Path:
    import os

    return Path(os.environ.get("TORCHRL_OIRL_CACHE", Path.home() / ".cache" / "torchrl-oirl")) / "demos"


def expert_demonstrations(env_name: str, expert: str, num_trajectories: int, seed: int, cache_dir: Path | None = None,
                          successful_only: bool | None = None):
    """Demonstrations of ``expert`` (a bundled name or a .pt path) on ``env_name``, cached on disk.

    ``successful_only`` (default: on Ant-Maze / Ant-Push, sparse tasks whose waypoint experts sometimes turn over):
    the expert's successful episodes only (the env's own success, :func:`~torchrl_oirl.experts.waypoint.success_fn`),
    since a failed one would show the learner an Ant lying on its back as expert behaviour."""
    if successful_only is None:
        successful_only = maze_task(env_name) is not None
    env = make_training_env(env_name, 1, num_envs=min(num_trajectories, 10), seed=seed)
    actor, meta = load_expert(expert, env, env_name=env_name)
    path = expert_path(expert)
    import hashlib

    expert_id = hashlib.sha256(path.read_bytes()).hexdigest()[:10]
    demos, demo_meta = cached_demonstrations(cache_dir or default_cache_dir(), env=env, env_name=env_name,
                                             policy=actor, num_trajectories=num_trajectories, seed=seed,
                                             expert_id=expert_id,
                                             success=success_fn(env) if successful_only else None)
    return demos, demo_meta, actor, meta


def make_discriminator(env_name: str, env, num_options: int, actor, gamma: float = 0.99,
                       state_only: bool = True) -> OptionAIRLDiscriminator:
    """The paper's discriminator: MuJoCo 2×50 ReLU, MiniGrid 3×150 ReLU on the image encoder's features."""
    keys = list(actor.keys.observation_keys)
    if env_family(env_name) == "minigrid":
        return OptionAIRLDiscriminator(None, num_options, gamma=gamma, num_cells=(150, 150, 150),
                                       encoder_fn=lambda: ConvMLPEncoder(), observation_keys=keys,
                                       state_only=state_only, action_dim=3, discrete_actions=True)
    obs_dim = env.observation_spec[keys[0]].shape[-1]
    action_spec = env.action_spec
    discrete = not action_spec.dtype.is_floating_point
    return OptionAIRLDiscriminator(obs_dim, num_options, gamma=gamma, normalizer=actor.observation_normalizer,
                                   observation_keys=keys, state_only=state_only,
                                   action_dim=(action_spec.space.n if discrete else action_spec.shape[-1]),
                                   discrete_actions=discrete)


def make_option_posterior(env_name: str, env, num_options: int, actor) -> OptionPosterior:
    """q(ω|s) for the diversity bonus: the MiniGrid CNN trunk on images, the policy's normalised vector otherwise."""
    if env_family(env_name) == "minigrid":
        return OptionPosterior(None, num_options, encoder=ConvMLPEncoder())
    obs_dim = env.observation_spec[actor.keys.observation_keys[0]].shape[-1]
    return OptionPosterior(obs_dim, num_options, normalizer=actor.observation_normalizer)


def build_oirl(*, env_name: str, demos, num_options: int, depth: int, total_frames: int, seed: int,
               run_dir: str | Path, device: str = "cpu", logger: str = "csv", lookahead_samples: int | None = None,
               disc_steps: int = 1, options: OptionSettings = OptionSettings(), lookahead_weighting: str = "balanced",
               disc_lr: float = 1e-3, disc_replay: int = 0, eval_episodes: int = 10, eval_every: int = 10,
               progress: bool = True, collector: str = "single", num_workers: int = 2, num_envs: int | None = None,
               hparams: dict[str, Any] | None = None, env_fn: Callable[[], EnvBase] | None = None,
               eval_env_fn: Callable[[], EnvBase] | None = None,
               lookahead_env_fn: Callable[[int], EnvBase] | None = None,
               extra_batch_hooks: Sequence[Any] = (), config: OnPolicyConfig | None = None,
               compile: bool = False, fixed_horizon: bool = False,
               action_bound: float | None = None, loc_bound: float | None = None) -> dict[str, Any]:
    """The pieces of one oIRL run, wired and not yet trained: ``actor``, ``critic``, ``discriminator``,
    ``trainer`` (its ``train()`` runs the whole budget, its ``step(batch)`` one iteration) and ``arch``.

    ``config`` replaces the env family's trainer settings (the benchmarks' fixed PPO settings); ``compile``
    is :attr:`OnPolicyConfig.compile` of those settings; ``fixed_horizon``: the default collection and lookahead envs
    run each episode to its time limit (:func:`~torchrl_oirl.runs.common.learner_env_params`); ``action_bound``:
    the learner's Gaussian policies act within ``[−b, b]`` (:func:`~torchrl_oirl.modules.make_option_actor_critic`;
    ``None``: the env's box); ``loc_bound``: their mean stays inside ``(−b, b)`` (``None``: unbounded);
    ``disc_replay``: past batches the discriminator also trains against (:class:`DiscriminatorHook`'s
    ``replay_batches``; 0: this batch only, the paper); the other arguments are :func:`train_oirl`'s."""
    seed_everything(seed)  # before the networks: their initial weights come from torch's generator
    n_envs = num_envs or family_defaults(env_name).num_envs
    learner = learner_env_params(env_name, fixed_horizon)  # the learner's envs; evaluation keeps the env's own rule
    env_fn = env_fn or (lambda: make_training_env(env_name, num_options, num_envs=n_envs, **learner))
    eval_fn = eval_env_fn or (lambda: make_training_env(env_name, num_options, num_envs=min(eval_episodes, 10)))
    lookahead_env_fn = lookahead_env_fn or (lambda n: make_env(env_name, num_envs=n, **learner))
    env = env_fn()
    bound = {name: value for name, value in (("action_bound", action_bound), ("loc_bound", loc_bound))
             if value is not None}
    actor, critic, arch = build_policy(env, num_options, env_name, **options.policy_kwargs(), **bound)
    disc = make_discriminator(env_name, env, num_options, actor)
    d_loss = RecursiveDiscriminatorLoss(
        disc, actor, depth=depth, lookahead_samples=lookahead_samples, lookahead_weighting=lookahead_weighting,
        lookahead_env_fn=lookahead_env_fn if depth > 0 else None,
    )
    oirl = OIRLLoss(PPOCLoss(actor, critic, **options.loss_kwargs()), disc)
    hooks = [DiscriminatorHook(d_loss, oirl, demos, steps=disc_steps, lr=disc_lr, replay_batches=disc_replay)]
    if options.diversity_coeff > 0 and num_options > 1:  # after the discriminator's relabelling
        hooks.append(OptionDiversityHook(make_option_posterior(env_name, env, num_options, actor), actor,
                                         coeff=options.diversity_coeff, reward_key=oirl.tensor_keys.reward))
    env.close()
    if config is None:
        config = trainer_config(env_name, total_frames=total_frames, seed=seed, device=device, eval_every=eval_every,
                                eval_episodes=eval_episodes, progress=progress, termination_lr=options.termination_lr,
                                compile=compile)
    trainer = OnPolicyTrainer(
        env_fn=env_fn, eval_env_fn=eval_fn, actor=actor, critic=critic, loss=oirl, config=config,
        run_dir=run_dir, logger=logger, exp_name=Path(run_dir).name, batch_hooks=[*hooks, *extra_batch_hooks],
        collector_fn=make_collector_fn(collector, num_workers), hparams=hparams,
        eval_metrics=maze_eval_metrics if maze_task(env_name) is not None else None,
    )
    return {"actor": actor, "critic": critic, "discriminator": disc, "trainer": trainer, "arch": arch}


def maze_eval_metrics(env: EnvBase, finals: torch.Tensor) -> dict[str, float]:
    """What a trainer's evaluation on Ant-Maze / Ant-Push logs beside the return (``eval/success``,
    ``eval/progress``; :class:`~torchrl_oirl.trainers.OnPolicyTrainer`'s ``eval_metrics``): the share of the episodes
    that ended in the goal and the mean share of the expert's route covered at their ends, from their final
    ``sim_state`` — a learning curve that moves before the first goal is reached."""
    return {"success": float(success_fn(env)(finals).double().mean()), "progress": float(progress_fn(env)(finals).mean())}


def train_oirl(**kwargs) -> dict[str, Any]:
    """Train oIRL (AIRL when ``num_options == 1 and depth == 0``) from ``demos``; resumes from ``run_dir``.

    Takes :func:`build_oirl`'s arguments: ``options`` says how the policy over options is trained
    (:class:`OptionSettings`), ``lookahead_weighting`` how the recursive loss weighs its classes (see
    :class:`RecursiveDiscriminatorLoss`). ``env_fn``, ``eval_env_fn`` and ``lookahead_env_fn`` replace the
    registered ``env_name``'s envs (e.g. a generator on random bodies); ``extra_batch_hooks`` run after the
    discriminator's (and the diversity bonus's). Returns :func:`build_oirl`'s pieces and the ``history``."""
    run = build_oirl(**kwargs)
    run["history"] = run["trainer"].train()
    return run


def subtask_landmark(env_name: str) -> tuple[tuple[int, int], tuple[int, int]] | None:
    """``(cell, grid size)`` of the boundary between a maze's two sub-tasks (the layout's ``subtask_pos``:
    LavaCrossing's opening, FlowerMaze's open petal tip), ``None`` off the mazes."""
    from torchrl_oirl.envs.minigrid_registry import MINIGRID_LAYOUTS

    layout, _, variant = env_name.partition("-")
    if layout not in MINIGRID_LAYOUTS:
        return None
    maze = MINIGRID_LAYOUTS[layout](variant)
    return maze.subtask_pos, (maze.width, maze.height)


def _goal_test(env):
    """The env's own success test at a final ``sim_state`` (Ant-Maze / Ant-Push: the torso in the goal; AntGoal:
    every goal reached), else ``None``."""
    try:
        return success_fn(env)
    except TypeError:  # no success definition (every env but AntGoal / AntMaze / AntPush)
        return None


def evaluate_on(env_name: str, actor, episodes: int, seed: int, deterministic: bool = True) -> dict[str, float]:
    """Direct policy transfer: run ``actor`` on ``env_name`` with its ground-truth reward.

    ``success``: on the MiniGrid mazes the goal was reached (return > 0), on Ant-Maze / Ant-Push the
    episode ended with the torso in the goal (the env's own test, :func:`~torchrl_oirl.experts.waypoint.success_fn`;
    AntGoal: every goal of the episode reached). ``progress`` (Ant-Maze / Ant-Push): the mean share of the expert's
    route covered at the episodes' ends (:func:`~torchrl_oirl.experts.waypoint.progress_fn`; per episode in
    ``progress_episodes``) — where a success rate of 0 does not say whether the policy got anywhere, or where it
    stops.

    On the MiniGrid mazes with K > 1 also ``option_map``: steps per option on each cell
    (:func:`~torchrl_oirl.trainers.option_stats.option_cell_counts`) and whether switches fall within 2 cells
    of the sub-task boundary (:func:`subtask_landmark`, :func:`~torchrl_oirl.trainers.option_stats.switch_proximity`);
    on Ant-Maze / Ant-Push with K > 1 ``option_paths``: the torso's path and the option along it, for the
    first episodes (:func:`~torchrl_oirl.runs.option_maps.plot_option_paths`), and ``switch_proximity``: whether
    the switches of all episodes fall within half a cell of the planner's sub-goals
    (:meth:`~torchrl_oirl.experts.waypoint.WaypointPlanner.subgoals`: the route's turns, the push's end).

    A pure function of ``(actor, env_name, episodes, seed, deterministic)``: the env is seeded with ``seed``
    and so is the policy's sampling (option choices and terminations, which stay sampled in deterministic
    mode — :class:`~torchrl_oirl.modules.OptionActor`), in a forked RNG that leaves the caller's as it was."""
    env = make_training_env(env_name, actor.num_options, num_envs=min(episodes, 10), seed=seed)
    landmark = subtask_landmark(env_name) if actor.num_options > 1 else None
    judge = _goal_test(env)
    ant_paths = actor.num_options > 1 and maze_task(env_name) is not None
    planner = WaypointPlanner.for_env(env) if ant_paths else None  # its sub-goals: where options might switch
    trace_key = "sim_state" if landmark is not None else "observation" if ant_paths else None
    # the policy's own draws (options, terminations; with deterministic=False the actions) from a generator
    # seeded by ``seed`` too, not the caller's: the same (policy, env, seed) gives the same episodes
    # wherever it is evaluated, and the caller's random stream is left as it was
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        res = evaluate_policy(env, actor, episodes, deterministic=deterministic, return_options=True,
                              trace_key=trace_key, final_key="sim_state" if judge is not None else None)
    env.close()
    out = {"mean": float(res["returns"].mean()), "std": float(res["returns"].std(unbiased=False)),
           "episodes": episodes, "returns": res["returns"].tolist(),
           "option_traces": res["option_traces"][:OPTION_TRACES_KEPT]}
    if env_family(env_name) == "minigrid":  # reaching the goal pays 1 − 0.9·t/T > 0; lava and time-outs pay 0
        out["success"] = float((res["returns"] > 0).double().mean())
    if judge is not None:  # Ant-Maze / Ant-Push / AntGoal: the env's own goal test at each episode's last state
        out["success"] = float(judge(res["finals"]).reshape(-1).double().mean())
    if maze_task(env_name) is not None:  # how far along the expert's route the episodes end, success or not
        progress = progress_fn(env)(res["finals"]).reshape(-1)
        out["progress"], out["progress_episodes"] = float(progress.mean()), progress.tolist()
    if actor.num_options > 1:  # share per option, switches per episode, durations, mean β
        out["options"] = res["options"]
    if landmark is not None:
        from torchrl_oirl.envs.minigrid_state import agent_position

        cell, (width, height) = landmark
        positions = [agent_position(states) for states in res["key_traces"]]
        out["option_map"] = {
            "landmark": list(cell), "radius": 2,
            "switch_proximity": switch_proximity(res["option_traces"], positions, cell, radius=2),
            "cell_counts": option_cell_counts(res["option_traces"], positions, actor.num_options, width, height).tolist(),
        }
    if ant_paths:  # the torso's (x, y) (the maze observation's first two entries) with the option, every 5th step
        out["option_paths"] = [
            {"xy": obs[::5, :2].tolist(), "option": trace[::5]}
            for obs, trace in zip(res["key_traces"][:OPTION_TRACES_KEPT], res["option_traces"])]
        # do the switches fall at the route's turns and the push's end (within half a cell)?
        subgoals, radius = planner.subgoals(), planner.maze_scaling / 2
        out["switch_proximity"] = {
            "landmarks": subgoals.tolist(), "radius": radius,
            **switch_proximity(res["option_traces"], [obs[:, :2] for obs in res["key_traces"]], subgoals,
                               radius=radius, norm=2)}
    return out


STANDARDIZE_STEPS = 1000
"""Random-action steps on the target over which :func:`learned_reward_env` measures the learned reward's level."""


def learned_reward_env(target_env: str, discriminator, option_selector=None, *, num_envs: int | None = None,
                       fixed_horizon: bool = False, standardize: bool | tuple[float, float] = False) -> EnvBase:
    """``target_env`` (one option, the trainer's transforms) rewarded by the learned Σ_ω π_Ω(ω|s) g_ω(s)
    (:class:`~torchrl_oirl.envs.learned_reward.LearnedRewardTransform`; the plain mean over the heads without
    ``option_selector``), the env's own reward kept as ``"env_reward"``.

    ``fixed_horizon``: a body that ends its episode when it falls runs every episode to its time limit instead
    (:func:`~torchrl_oirl.runs.common.learner_env_params`). AIRL's state-only reward is recovered up to a
    constant, which changes nothing at a fixed horizon but everything when falling ends the episode: a reward
    that is negative everywhere (the gait table's are: ``benchmarks/learned_reward_level.py``) then pays the
    policy to fall at once.

    ``standardize``: the reward is shifted and scaled (TorchRL's ``RewardScaling``) to mean 0 and std 1 over
    :data:`STANDARDIZE_STEPS` random-action steps on the target (:func:`learned_reward_level`, seeded: the same
    figures on every call, so a resumed run trains on the same reward), or by a given ``(mean, std)``. The trainer's PPO settings (entropy bonus, unnormalised advantages)
    assume rewards of order one per step, the env's own; a learned reward of −8…−16 ± 2–4 per step gives returns of
    −10⁴ per episode, a critic that explains nothing, and advantages that swamp the entropy bonus, so the policy's
    scale collapses. At a fixed horizon an affine map with a positive scale leaves the best policy unchanged.

    Example:
        >>> from torchrl_oirl.modules import OptionAIRLDiscriminator
        >>> env = learned_reward_env("Ant", OptionAIRLDiscriminator(105, num_options=1), num_envs=2, fixed_horizon=True)
        >>> env.base_env.terminate_when_unhealthy, env.rollout(3)["next", "env_reward"].shape
        (False, torch.Size([2, 3, 1]))
    """
    n_envs = num_envs or family_defaults(target_env).num_envs
    base = make_env(target_env, num_envs=n_envs, **learner_env_params(target_env, fixed_horizon))
    reward = LearnedRewardTransform(discriminator, option_selector,
                                    mode="option_weighted" if option_selector is not None else "mean")
    env = make_option_env(base, 1)
    env.insert_transform(0, reward)  # learned reward first, so RewardSum sums it (no nested envs)
    if standardize is not False:
        loc, scale = (learned_reward_level(target_env, discriminator, option_selector, fixed_horizon=fixed_horizon)
                      if standardize is True else standardize)
        env.insert_transform(1, RewardScaling(loc, scale, standard_normal=True))  # before RewardSum, after g
    return env


def learned_reward_level(target_env: str, discriminator, option_selector=None, *, fixed_horizon: bool = False,
                         steps: int = STANDARDIZE_STEPS, seed: int = 0) -> tuple[float, float]:
    """``(mean, std)`` of the learned reward per step over ``steps`` random-action steps on ``target_env`` (4 envs,
    finished episodes restarting; seeded, in a forked RNG that leaves the caller's as it was)."""
    env = learned_reward_env(target_env, discriminator, option_selector, num_envs=4, fixed_horizon=fixed_horizon)
    env.set_seed(seed)
    with torch.random.fork_rng(devices=[]), torch.no_grad():
        torch.manual_seed(seed)
        g = env.rollout(-(-steps // 4), break_when_any_done=False)["next", "reward"].double()
    env.close()
    return float(g.mean()), float(g.std())


def train_on_learned_reward(*, target_env: str, discriminator, option_selector, total_frames: int, seed: int,
                            run_dir: str | Path, eval_episodes: int, progress: bool = True,
                            logger: str = "csv", fixed_horizon: bool = False,
                            standardize: bool = False) -> dict[str, float]:
    """Reward transfer: a fresh PPO policy on ``target_env`` trained on Σ_ω π_Ω(ω|s) g_ω(s)
    (:func:`learned_reward_env`, with ``fixed_horizon`` and ``standardize`` in the training envs only), evaluated
    on the target's ground-truth reward with its own rule: ``mean``, ``std``, ``episodes`` and, where the target has
    them (:func:`evaluate_on`), ``success`` and ``progress``."""
    discriminator = discriminator.eval()
    level = (learned_reward_level(target_env, discriminator, option_selector, fixed_horizon=fixed_horizon)
             if standardize else False)  # measured once (it is seeded: a resumed run gets the same figures)
    seed_everything(seed)  # before the policy's networks

    def env_fn():
        return learned_reward_env(target_env, discriminator, option_selector, fixed_horizon=fixed_horizon,
                                  standardize=level)

    spec_env = env_fn()  # for the policy's specs only: the trainer builds its own envs
    actor, critic, _ = build_policy(spec_env, 1, target_env)
    spec_env.close()
    trainer = OnPolicyTrainer(
        env_fn=env_fn, eval_env_fn=lambda: make_training_env(target_env, 1, num_envs=min(eval_episodes, 10)),
        actor=actor, critic=critic, loss=PPOCLoss(actor, critic),
        config=trainer_config(target_env, total_frames=total_frames, seed=seed, eval_every=0,
                              eval_episodes=eval_episodes, progress=progress),
        run_dir=run_dir, logger=logger, exp_name=Path(run_dir).name,
    )
    trainer.train()
    res = evaluate_on(target_env, actor, eval_episodes, seed)
    return {"mean": res["mean"], "std": res["std"], "episodes": eval_episodes,
            **{key: res[key] for key in ("success", "progress") if key in res}}
