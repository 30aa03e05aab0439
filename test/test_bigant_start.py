"""A longer-legged Ant starts with its feet where the Ant's are, instead of being thrown off the floor."""
import numpy as np
import pytest
import torch

from torchrl_oirl.envs import make_env
from torchrl_oirl.envs.locomotion import ant_spec
from torchrl_oirl.envs.morphology import ScaleLowerLegs, ShortenLeg, apply_morphology


def _zero_action_steps(env, steps: int) -> np.ndarray:
    """Steps each env survives under zero actions (``steps`` if it never ends)."""
    n = env.batch_size[0]
    td, alive = env.reset(), np.full(n, steps)
    for t in range(steps):
        td["action"] = torch.zeros(n, env.action_spec.shape[-1])
        td = env.step(td)
        done = td["next", "done"].reshape(-1).numpy()
        alive[(alive == steps) & done] = t + 1
        td = td["next"]
    return alive


def test_bigant_survives_standing_still():
    # before the lift: every zero-action BigAnt episode ended after 7–10 steps (torso thrown to z ≈ 3.5)
    alive = _zero_action_steps(make_env("BigAnt", num_envs=8, seed=0), 100)
    assert (alive == 100).sum() >= 6, alive


def test_lift_is_the_extra_reach_at_the_ankle_limit():
    base = np.asarray(ant_spec().body("torso").pos)
    big = apply_morphology(ant_spec(), [ScaleLowerLegs(2.0)])
    # lower leg 0.4·√2 longer, bent ≥ 30° by its joint range: 0.4·√2·sin 30° ≈ 0.283 higher
    assert np.asarray(big.body("torso").pos)[2] - base[2] == pytest.approx(0.4 * np.sqrt(2) * 0.5, abs=1e-9)
    short = apply_morphology(ant_spec(), [ShortenLeg("right_back", 0.25)])
    assert np.array_equal(np.asarray(short.body("torso").pos), base)  # shorter legs: no lift


def test_rows_with_their_own_body_start_from_its_qpos0():
    env = make_env("Ant", num_envs=2, seed=0)
    env.set_model(apply_morphology(ant_spec(), [ScaleLowerLegs(2.0)]).compile(), rows=[1])
    td = env.reset()
    z = td["observation"][:, 0]
    assert float(z[1] - z[0]) > 0.2  # the BigAnt row starts ≈ 0.28 higher

