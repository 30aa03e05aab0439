"""``benchmarks/discriminator_terms.py``: AIRL's logit split into f and log π, on transitions of a continuous policy."""
import sys
from pathlib import Path

import pytest
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
discriminator_terms = pytest.importorskip("discriminator_terms")

from torchrl_oirl.envs import make_env  # noqa: E402
from torchrl_oirl.modules import OptionAIRLDiscriminator, make_option_actor_critic  # noqa: E402
from torchrl_oirl.objectives import RecursiveDiscriminatorLoss  # noqa: E402
from torchrl_oirl.runs import make_training_env  # noqa: E402


def test_terms_are_f_log_pi_their_difference_and_its_sigmoid():
    torch.manual_seed(0)
    env = make_training_env("Ant", 1, num_envs=2, seed=0)
    actor, _ = make_option_actor_critic(env, 1)
    disc = OptionAIRLDiscriminator(env.observation_spec["observation"].shape[-1], 1)
    loss = RecursiveDiscriminatorLoss(disc, actor, depth=0, lookahead_env_fn=lambda n: make_env("Ant", num_envs=n))
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        td = env.rollout(4, actor).reshape(-1)
        td.set("action", td.get("action").clamp(-0.5, 0.5))
        td.get("action")[0, :4] = 1.0  # 4 of the 8 x 8 action entries at the box's edge
        log_pi = td.get("action_log_prob")
        out = discriminator_terms.terms(loss, td, log_pi)
        f = disc.f([td.get("observation")], td.get("action"), [td.get(("next", "observation"))],
                   td.get(("next", "terminated")))[..., 0]
    assert out["f"] == pytest.approx(float(f.mean()), rel=1e-5)
    assert out["log_pi"] == pytest.approx(float(log_pi.mean()), rel=1e-5)
    assert out["logit"] == pytest.approx(float((f - log_pi).mean()), rel=1e-5)
    assert out["D"] == pytest.approx(float(torch.sigmoid(f - log_pi).mean()), rel=1e-5)
    assert out["saturated_action_share"] == pytest.approx(4 / td.get("action").numel())


def test_a_run_directory_without_a_checkpoint_or_options_is_refused_before_any_work(tmp_path):
    with pytest.raises(SystemExit, match="No checkpoint under .*checkpoints/latest.pt"):
        discriminator_terms.main(["--env", "Ant", "--run-dir", str(tmp_path)])
    with pytest.raises(SystemExit, match="--options must be 1"):
        discriminator_terms.main(["--env", "Ant", "--run-dir", str(tmp_path), "--options", "2"])
