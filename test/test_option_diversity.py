"""The mutual-information bonus λ·(log q(ω|s) − log p(ω)) of OptionDiversityHook."""
import copy
import math

import pytest
import torch
from tensordict import TensorDict

from torchrl_oirl.modules import (
    GaussianIntraOptionPolicy,
    MLPEncoder,
    OptionActor,
    OptionPosterior,
    OptionSelector,
    TerminationHead,
)
from torchrl_oirl.runs.option_settings import OptionSettings
from torchrl_oirl.trainers import OptionDiversityHook

OBS = 3


def _actor(k: int) -> OptionActor:
    return OptionActor(OptionSelector(MLPEncoder(OBS), k), TerminationHead(MLPEncoder(OBS), k),
                       GaussianIntraOptionPolicy(MLPEncoder(OBS), k, 1))


def _batch(option: torch.Tensor, obs: torch.Tensor) -> TensorDict:
    shape = option.shape
    return TensorDict({"observation": obs, "option": option,
                       "next": {"reward": torch.ones(*shape, 1)}}, list(shape))


def _train(hook, make_batch, calls: int):
    for _ in range(calls):
        batch = make_batch()
        metrics = hook(batch)
    return batch, metrics


def test_collapsed_options_earn_no_bonus():
    torch.manual_seed(0)
    hook = OptionDiversityHook(OptionPosterior(OBS, 2), _actor(2), coeff=0.5, steps=20)
    n = 512
    batch, metrics = _train(hook, lambda: _batch(torch.zeros(n, dtype=torch.long), torch.randn(n, OBS)), 5)
    bonus = batch.get(("next", "reward")) - 1
    # q(0|s) → 1 and p(0) = (n + 1) / (n + 2): the bonus vanishes
    assert bonus.abs().max() < 0.02
    assert abs(metrics["diversity/mutual_information"]) < 0.04


def test_options_that_split_the_states_earn_log_k():
    """ω = [s₀ > 0]: a posterior that learns it reaches I(ω; s) = log 2, the bonus λ·log 2 per step."""
    torch.manual_seed(0)
    coeff, n = 0.5, 512

    def make_batch():
        obs = torch.randn(n, OBS)
        return _batch((obs[:, 0] > 0).long(), obs)

    batch, metrics = _train(OptionDiversityHook(OptionPosterior(OBS, 2), _actor(2), coeff=coeff, steps=20),
                            make_batch, 10)
    assert metrics["diversity/posterior_accuracy"] > 0.95
    assert metrics["diversity/mutual_information"] == pytest.approx(math.log(2), abs=0.1)
    assert metrics["diversity/bonus_mean"] == pytest.approx(coeff * math.log(2), abs=0.05)
    assert metrics["diversity/mutual_information_max"] == pytest.approx(math.log(2))


def test_a_rare_option_is_paid_more_where_it_is_used():
    """The anti-collapse force: −log p(ω) is large for an option used in few states."""
    torch.manual_seed(0)
    n = 1024

    def make_batch():
        obs = torch.randn(n, OBS)
        return _batch((obs[:, 0] > 1.6).long(), obs)  # option 1 in ~5 % of the states

    batch, _ = _train(OptionDiversityHook(OptionPosterior(OBS, 2), _actor(2), coeff=1.0, steps=30), make_batch, 10)
    bonus = (batch.get(("next", "reward")) - 1).squeeze(-1)
    rare = batch.get("option") == 1
    assert bonus[rare].mean() > 1.5  # ≈ −log 0.05 ≈ 3 where the classifier is right
    assert bonus[~rare].mean() < 0.1  # ≈ −log 0.95


def test_bonus_is_added_in_place_on_a_time_batch_and_only_the_posterior_learns():
    torch.manual_seed(0)
    actor = _actor(2)
    posterior = OptionPosterior(OBS, 2)
    before_actor = [p.detach().clone() for p in actor.parameters()]
    before_q = [p.detach().clone() for p in posterior.parameters()]
    hook = OptionDiversityHook(posterior, actor, coeff=0.1, reward_key=("next", "learned"))
    batch = TensorDict({"observation": torch.randn(4, 8, OBS), "option": torch.randint(0, 2, (4, 8)),
                        "next": {"learned": torch.zeros(4, 8, 1), "reward": torch.ones(4, 8, 1)}}, [4, 8])
    hook(batch)
    assert batch.get(("next", "learned")).shape == (4, 8, 1)
    assert batch.get(("next", "learned")).abs().sum() > 0
    assert torch.equal(batch.get(("next", "reward")), torch.ones(4, 8, 1))  # the other key untouched
    assert all(torch.equal(a, b) for a, b in zip(before_actor, actor.parameters()))
    assert any(not torch.equal(a, b) for a, b in zip(before_q, posterior.parameters()))


def test_state_dict_round_trip_continues_identically():
    torch.manual_seed(0)
    obs, option = torch.randn(64, OBS), torch.randint(0, 2, (64,))
    a = OptionDiversityHook(OptionPosterior(OBS, 2), _actor(2), coeff=0.2)
    a(_batch(option, obs))
    b = OptionDiversityHook(OptionPosterior(OBS, 2), _actor(2), coeff=0.2)
    b.load_state_dict(copy.deepcopy(a.state_dict()))  # as a checkpoint on disk: no shared tensors
    ba, bb = _batch(option, obs), _batch(option, obs)
    a(ba), b(bb)
    assert torch.equal(ba.get(("next", "reward")), bb.get(("next", "reward")))


def test_bad_inputs():
    with pytest.raises(ValueError, match="posterior has 3 options, the actor 2"):
        OptionDiversityHook(OptionPosterior(OBS, 3), _actor(2), coeff=0.1)
    with pytest.raises(ValueError, match="coeff must be > 0"):
        OptionDiversityHook(OptionPosterior(OBS, 2), _actor(2), coeff=0.0)
    with pytest.raises(ValueError, match="in_features >= 1 or an encoder"):
        OptionPosterior(None, 2)
    with pytest.raises(ValueError, match="diversity_coeff must be >= 0"):
        OptionSettings(diversity_coeff=-1.0)


def test_train_oirl_runs_the_hook_after_the_discriminator(tmp_path):
    from torchrl_oirl.data.demos import collect_demonstrations
    from torchrl_oirl.modules import make_option_actor_critic
    from torchrl_oirl.runs import make_training_env
    from torchrl_oirl.runs.oirl import train_oirl

    torch.manual_seed(0)
    expert, _ = make_option_actor_critic(make_training_env("GridWorld", 1, num_envs=4, seed=0), 1)
    demos, _ = collect_demonstrations(make_training_env("GridWorld", 1, num_envs=4, seed=0), expert, 8)
    out = train_oirl(env_name="GridWorld", demos=demos, num_options=2, depth=0, total_frames=512,
                     seed=1, run_dir=tmp_path / "run", eval_episodes=1, eval_every=0, progress=False,
                     options=OptionSettings(diversity_coeff=0.1))
    names = [h.name for h in out["trainer"].batch_hooks]
    assert names == ["discriminator", "option_diversity"]
    rows = [h for h in out["history"] if "diversity/bonus_mean" in h]
    assert rows and all(math.isfinite(r["diversity/mutual_information"]) for r in rows)
