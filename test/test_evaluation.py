"""Evaluation counts N independent episodes, whatever their lengths (issue 11.1)."""
import pytest
import torch
from helpers import FixedLengthEnv
from tensordict.nn import TensorDictModule

from torchrl_oirl.trainers.evaluation import episode_quotas, evaluate_policy, option_usage_stats


def _zero_policy():
    return TensorDictModule(lambda obs: torch.zeros_like(obs), in_keys=["observation"], out_keys=["action"])


@pytest.mark.parametrize("num_episodes", [4, 10, 13])
def test_mean_length_is_exact_when_half_the_envs_end_early(num_episodes):
    env = FixedLengthEnv([3, 50, 3, 50])
    res = evaluate_policy(env, _zero_policy(), num_episodes)
    quotas = episode_quotas(num_episodes, 4)
    expected = [length for length, q in zip([3, 50, 3, 50], quotas) for _ in range(q)]
    assert res["lengths"].tolist() == expected
    assert res["returns"].tolist() == [float(x) for x in expected]
    # the old "first N to finish" rule would have reported (mostly) 3-step episodes
    assert float(res["lengths"].float().mean()) == pytest.approx(sum(expected) / num_episodes)


def test_quotas_and_bad_inputs():
    assert episode_quotas(10, 4) == [3, 3, 2, 2]
    assert episode_quotas(2, 4) == [1, 1, 0, 0]
    with pytest.raises(ValueError, match="num_episodes must be >= 1"):
        evaluate_policy(FixedLengthEnv([3]), _zero_policy(), 0)
    with pytest.raises(RuntimeError, match="raise max_steps"):
        evaluate_policy(FixedLengthEnv([50]), _zero_policy(), 1, max_steps=10)


def test_option_usage_stats():
    stats = option_usage_stats([[0, 0, 1, 1], [1, 1, 1, 1]], 2, betas=[0.5, 0.1])
    assert stats["option_share"] == [0.25, 0.75]
    assert stats["switches_per_episode"] == 0.5
    assert stats["option_duration"] == pytest.approx(8 / 3)
    assert stats["termination_prob"] == pytest.approx(0.3)
    assert option_usage_stats([[2, 2, 2]], 4)["option_entropy"] == 0.0


def test_option_batch_stats_counts_switches_inside_episodes():
    from tensordict import TensorDict

    from torchrl_oirl.trainers.option_stats import option_batch_stats

    option = torch.tensor([[0, 0, 1, 1, 0, 0], [1, 1, 1, 1, 1, 1]])
    is_init = torch.zeros(2, 6, 1, dtype=torch.bool)
    is_init[0, 4] = True  # a new episode starts at t=4 in row 0: 1 → 0 there is not a switch
    batch = TensorDict({"option": option, "is_init": is_init, "termination_prob": torch.full((2, 6), 0.25)}, [2, 6])
    stats = option_batch_stats(batch, 2)
    assert stats["options/share_0"] == pytest.approx(4 / 12) and stats["options/share_1"] == pytest.approx(8 / 12)
    assert stats["options/switches_per_episode"] == pytest.approx(1 / 3)  # one switch, three episode segments
    assert stats["options/duration"] == pytest.approx(12 / 4)  # segments: [0 0] [1 1] [0 0] [1 ×6]
    assert stats["options/termination_prob"] == pytest.approx(0.25)
    assert option_batch_stats(batch, 1) == {}


def test_key_traces_follow_every_step_of_every_episode():
    """trace_key records the root's entry at each step: observation t = 0, 1, …, length − 1 per episode."""
    res = evaluate_policy(FixedLengthEnv([3, 5]), _zero_policy(), 4, trace_key="observation")
    assert [len(t) for t in res["key_traces"]] == res["lengths"].tolist() == [3, 3, 5, 5]
    for trace, length in zip(res["key_traces"], res["lengths"].tolist()):
        assert trace.reshape(-1).tolist() == list(range(length))


def test_switch_proximity_against_random_switching():
    from torchrl_oirl.trainers.option_stats import switch_proximity

    pos = [torch.tensor([[x, 0] for x in range(10)])]
    # one switch, at x = 5, beside a landmark at x = 5: near; uniform = 5 of the 9 steps t ≥ 1 (x = 3…7)
    out = switch_proximity([[0] * 5 + [1] * 5], pos, landmark=(5, 0), radius=2)
    assert out == {"switches": 1, "near_fraction": 1.0, "uniform_fraction": 5 / 9}
    far = switch_proximity([[0] + [1] * 9], pos, landmark=(5, 0), radius=2)
    assert far["near_fraction"] == 0.0
    with pytest.raises(ValueError, match="must align"):
        switch_proximity([[0, 1]], pos, landmark=(5, 0))


@pytest.mark.parametrize("deterministic", [True, False])
def test_evaluate_on_is_a_function_of_its_seed(deterministic):
    """Option choices and terminations stay sampled in deterministic mode: evaluate_on seeds them with its own
    ``seed`` in a forked generator, so a table cell does not depend on what ran before it, and the caller's
    random stream is untouched."""
    from torchrl_oirl.runs.common import build_policy, make_training_env
    from torchrl_oirl.runs.oirl import evaluate_on

    torch.manual_seed(0)
    actor, _, _ = build_policy(make_training_env("GridWorld", 2, num_envs=2, seed=0), 2, "GridWorld")
    for p in actor.parameters():
        p.data.normal_()
    runs = []
    for _ in range(3):
        before = torch.get_rng_state()
        runs.append(evaluate_on("GridWorld", actor, 4, seed=3, deterministic=deterministic))
        assert torch.equal(torch.get_rng_state(), before)
        torch.rand(5)  # the caller's stream moves on between evaluations
    assert runs[0]["returns"] == runs[1]["returns"] == runs[2]["returns"]
    assert runs[0]["option_traces"] == runs[2]["option_traces"]
    other = evaluate_on("GridWorld", actor, 4, seed=4, deterministic=deterministic)
    assert other["option_traces"] != runs[0]["option_traces"]  # the seed is what the draws come from
