"""OIRLLoss refuses a discriminator and a PPOC loss that discount differently: the discriminator's
shaping f = g + γ·h(s') − h(s) recovers a reward only under the policy's own γ (its GAE's)."""
import pytest

from torchrl_oirl.envs import make_env, make_option_env
from torchrl_oirl.modules import OptionAIRLDiscriminator, make_option_actor_critic
from torchrl_oirl.objectives import OIRLLoss, PPOCLoss

K = 2


@pytest.fixture(scope="module")
def actor_critic():
    env = make_option_env(make_env("GridWorld"), K)
    return make_option_actor_critic(env, K), env.observation_spec["observation"].shape[-1]


def test_disagreeing_gammas_raise_naming_both_and_the_fix(actor_critic):
    (actor, critic), obs_dim = actor_critic
    disc = OptionAIRLDiscriminator(obs_dim, K, gamma=0.9)
    with pytest.raises(ValueError) as info:
        OIRLLoss(PPOCLoss(actor, critic, gamma=0.99), disc)
    msg = str(info.value)
    assert "discriminator's gamma (0.9" in msg and "PPOC loss's gamma (0.99" in msg
    assert "OptionAIRLDiscriminator(..., gamma=0.99)" in msg and "PPOCLoss(..., gamma=0.9)" in msg


@pytest.mark.parametrize("gamma", [0.9, 0.99, 1.0])
def test_agreeing_gammas_build(actor_critic, gamma):
    (actor, critic), obs_dim = actor_critic
    loss = OIRLLoss(PPOCLoss(actor, critic, gamma=gamma), OptionAIRLDiscriminator(obs_dim, K, gamma=gamma))
    assert loss.ppoc_loss.gamma == loss.discriminator.gamma == gamma


def test_the_defaults_agree(actor_critic):
    (actor, critic), obs_dim = actor_critic
    OIRLLoss(PPOCLoss(actor, critic), OptionAIRLDiscriminator(obs_dim, K))
