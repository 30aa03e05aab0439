"""``recipes/oirl_ant.py`` writes the oIRL wiring out piece by piece (its ``build``); ``build_oirl`` is the
same wiring as one function, which the other recipes (``runs/transfer.py``) and the benchmarks call.
These tests keep the two from drifting apart: for the same config both build the same networks
(same initial weights, same draws from torch's generator), the same loss, hook and trainer
settings, and, trained one iteration, end with the same weights."""
from __future__ import annotations

import dataclasses

import pytest
import torch
from helpers import load_recipe
from tensordict import TensorDict

from torchrl_oirl.runs.config import TRAIN_FIELDS, OIRLTrainingConfig
from torchrl_oirl.runs.methods import method_run_dir
from torchrl_oirl.runs.oirl import build_oirl
from torchrl_oirl.runs.transfer import oirl_kwargs

RECIPE = load_recipe("oirl_ant")

NON_DEFAULT = dict(disc_lr=5e-4, disc_steps=3, lookahead_samples=0, lookahead_weighting="paper", depth=2,
                   airl_depth=1, deliberation_cost=0.05, deliberation_cost_mode="switch", option_loss="pg",
                   option_entropy_coeff=0.02, normalize_option_advantage=False, termination_lr=1e-4,
                   diversity_coeff=0.1, seed=3, eval_episodes=3, collector="multisync", num_workers=3,
                   logger="none", progress=False, fixed_horizon=True)


def _settings(obj) -> dict:
    """An object's plain settings (numbers, strings, flags, tuples), not its tensors or submodules."""
    return {k: v for k, v in vars(obj).items() if isinstance(v, (bool, int, float, str, tuple, type(None)))}


def _state(module) -> dict[str, torch.Tensor]:
    return {k: v.clone() for k, v in module.state_dict().items()}


def _assert_same_state(a: dict, b: dict, what: str) -> None:
    assert a.keys() == b.keys(), what
    for k in a:
        assert a[k].dtype == b[k].dtype and torch.equal(a[k], b[k]), f"{what}: {k}"


def _both(cfg, k: int, demos, tmp_path):
    """The recipe's run and build_oirl's for the same config, each after the same torch generator state."""
    torch.manual_seed(123)
    actor, disc, trainer = RECIPE.build(cfg, k, demos, method_run_dir(tmp_path / "recipe", k, 0))
    rng_recipe = torch.get_rng_state()
    torch.manual_seed(123)
    ref = build_oirl(**oirl_kwargs(cfg, env_name=cfg.source_env, demos=demos, num_options=k, seed=cfg.seed,
                                   run_dir=method_run_dir(tmp_path / "build_oirl", k, 0),
                                   hparams={"source_env": cfg.source_env}))
    assert torch.equal(rng_recipe, torch.get_rng_state()), "the two wirings draw differently from torch's generator"
    assert ref["actor"] is ref["trainer"].actor and actor is trainer.actor and disc is trainer.loss.discriminator
    return trainer, ref["trainer"]


def _assert_same_wiring(t1, t2) -> None:
    for name in ("actor", "critic"):
        _assert_same_state(_state(getattr(t1, name)), _state(getattr(t2, name)), name)
    _assert_same_state(_state(t1.loss.discriminator), _state(t2.loss.discriminator), "discriminator")
    assert type(t1.loss) is type(t2.loss) and _settings(t1.loss) == _settings(t2.loss)
    assert _settings(t1.loss.ppoc_loss) == _settings(t2.loss.ppoc_loss)
    assert t1.config == t2.config and t1.hparams == t2.hparams and list(t1.hparams) == list(t2.hparams)
    assert (t1.exp_name, t1.logger_kind, t1.minibatch_size) == (t2.exp_name, t2.logger_kind, t2.minibatch_size)
    assert t1.collector_fn.__qualname__ == t2.collector_fn.__qualname__
    assert [type(h) for h in t1.batch_hooks] == [type(h) for h in t2.batch_hooks]
    for h1, h2 in zip(t1.batch_hooks, t2.batch_hooks):
        assert _settings(h1) == _settings(h2), type(h1).__name__
        assert h1.optimizer.defaults == h2.optimizer.defaults, type(h1).__name__
        loss1, loss2 = getattr(h1, "loss", None), getattr(h2, "loss", None)
        if loss1 is not None:  # the recursive discriminator loss
            assert _settings(loss1) == _settings(loss2)
            assert (loss1.lookahead is None) == (loss2.lookahead is None)
    groups = [[{k: v for k, v in g.items() if k != "params"} for g in t.optimizer.param_groups] for t in (t1, t2)]
    assert groups[0] == groups[1]


def _ends_when_unhealthy(env) -> bool:
    return getattr(env, "base_env", env).terminate_when_unhealthy


@pytest.mark.parametrize("wiring", ["recipe", "build_oirl"])
def test_fixed_horizon_reaches_the_learners_envs_only(wiring, tmp_path):
    """--fixed-horizon: the collection and lookahead envs run to the time limit; evaluation keeps the Ant's rule."""
    cfg = RECIPE.OIRLTransferConfig(fixed_horizon=True, logger="none")
    demos = TensorDict({"observation": torch.zeros(4, 1)}, [4])
    trainer = _both(cfg, 2, demos, tmp_path)[0 if wiring == "recipe" else 1]
    lookahead = trainer.batch_hooks[0].loss.lookahead
    assert not _ends_when_unhealthy(trainer.env_fn()) and not _ends_when_unhealthy(lookahead.env_fn(2))
    assert _ends_when_unhealthy(trainer.eval_env_fn())
    plain = _both(RECIPE.OIRLTransferConfig(logger="none"), 2, demos, tmp_path / "plain")[1]
    assert _ends_when_unhealthy(plain.env_fn()) and _ends_when_unhealthy(plain.batch_hooks[0].loss.lookahead.env_fn(2))


def test_fixed_horizon_is_refused_where_episodes_do_not_end_at_a_fall():
    from torchrl_oirl.runs.common import learner_env_params
    from torchrl_oirl.runs.config import validate_training_fields

    assert learner_env_params("Ant", True) == learner_env_params("Walker2d", True) == {"terminate_when_unhealthy": False}
    assert learner_env_params("HalfCheetah", True) == {} == learner_env_params("Ant", False)  # never ends early
    # the mazes end an episode at the goal too: a fixed horizon turns both off
    assert learner_env_params("AntPush", True) == learner_env_params("BigAntMaze", True) == {
        "terminate_when_unhealthy": False, "terminate_at_goal": False}
    with pytest.raises(ValueError, match=r"'LavaCrossing-M' \(minigrid\) has no such rule: drop --fixed-horizon"):
        validate_training_fields(RECIPE.OIRLTransferConfig(source_env="LavaCrossing-M", targets=(), fixed_horizon=True))


def test_train_fields_are_the_config_and_the_budget():
    assert set(TRAIN_FIELDS) == {f.name for f in dataclasses.fields(OIRLTrainingConfig)} | {"total_frames"}


@pytest.mark.parametrize("settings", ["defaults", "non_default"])
@pytest.mark.parametrize("k", [1, 2])
def test_recipe_build_is_build_oirl(settings, k, tmp_path):
    """Ant (the recipe's env): the same pieces, settings and initial weights."""
    cfg = RECIPE.OIRLTransferConfig(**(NON_DEFAULT if settings == "non_default" else {"logger": "none"}))
    demos = TensorDict({"observation": torch.zeros(4, 1)}, [4])  # the hook only checks it is a flat batch
    _assert_same_wiring(*_both(cfg, k, demos, tmp_path))


def test_recipe_build_trains_like_build_oirl(tmp_path):
    """GridWorld, K = 2, depth 1, one iteration: both runs end with the same weights and history."""
    from torchrl_oirl.data import collect_demonstrations
    from torchrl_oirl.runs import build_policy, make_training_env

    env = make_training_env("GridWorld", 1, num_envs=4, seed=0)
    torch.manual_seed(0)
    demos, _ = collect_demonstrations(env, build_policy(env, 1, "GridWorld")[0], num_trajectories=4)
    cfg = RECIPE.OIRLTransferConfig(source_env="GridWorld", targets=(), total_frames=256, eval_episodes=2,
                                    lookahead_samples=32, logger="none", progress=False, diversity_coeff=0.1)
    t1, t2 = _both(cfg, 2, demos, tmp_path)
    h1, h2 = t1.train(), t2.train()
    assert t1.frames == t2.frames == 256
    _assert_same_wiring(t1, t2)
    strip = lambda h: [{k: v for k, v in e.items() if not k.startswith("time/")} for e in h]  # noqa: E731
    assert strip(h1) == strip(h2)


def test_build_oirl_bounds_the_learners_actions(tmp_path):
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    demos = TensorDict({"observation": torch.zeros(4, 1)}, [4])
    run = build_oirl(env_name="Ant", demos=demos, num_options=1, depth=0, total_frames=2048, seed=0,
                     run_dir=tmp_path, logger="none", progress=False, action_bound=0.3, loc_bound=5.0)
    assert run["arch"]["action_bound"] == 0.3 and run["arch"]["loc_bound"] == 5.0
    assert run["actor"].intra_option_policy.module.loc_bound == 5.0
    env = run["trainer"].env_fn()
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        actions = env.rollout(20, run["actor"])["action"]
    assert actions.abs().max() <= 0.3 and actions.abs().max() > 0.2  # inside the bound, and using it
    plain = build_oirl(env_name="Ant", demos=demos, num_options=1, depth=0, total_frames=2048, seed=0,
                       run_dir=tmp_path / "plain", logger="none", progress=False)
    assert "action_bound" not in plain["arch"] or plain["arch"]["action_bound"] is None
