"""initial_termination_prob: β starts near p (temporally extended options), nothing else of the init changes."""
import pytest
import torch

from torchrl_oirl.modules import make_option_actor_critic
from torchrl_oirl.runs import make_training_env
from torchrl_oirl.runs.option_settings import OptionSettings


def _actor(**kwargs):
    torch.manual_seed(0)
    return make_option_actor_critic(make_training_env("Ant", 4, num_envs=2, seed=0), 4, **kwargs)


def test_beta_starts_near_p_and_only_the_bias_differs():
    plain, plain_critic = _actor(detach_termination=True)
    low, low_critic = _actor(detach_termination=True, initial_termination_prob=0.05)
    obs = torch.randn(256, 105)
    with torch.no_grad():
        beta, beta_plain = low.termination.probs(obs), plain.termination.probs(obs)
    assert 0.03 < float(beta.mean()) < 0.08 and float(beta_plain.mean()) > 0.3
    a, b = plain.state_dict(), low.state_dict()
    differ = [k for k in a if not torch.equal(a[k], b[k])]
    assert differ and all(k.startswith("termination.") and k.endswith("linear.bias") for k in differ)
    assert all(torch.equal(x, y) for x, y in zip(plain_critic.state_dict().values(), low_critic.state_dict().values()))


def test_one_option_ignores_it_and_bad_values_are_refused():
    env = make_training_env("Ant", 1, num_envs=2, seed=0)
    actor, _ = make_option_actor_critic(env, 1, initial_termination_prob=0.05)
    assert actor.termination is None
    with pytest.raises(ValueError, match=r"initial_termination_prob must be in \(0, 1\)"):
        _actor(initial_termination_prob=1.0)
    with pytest.raises(ValueError, match=r"initial_termination_prob must be in \(0, 1\)"):
        OptionSettings(initial_termination_prob=0.0)
    assert OptionSettings(initial_termination_prob=0.05).policy_kwargs()["initial_termination_prob"] == 0.05
