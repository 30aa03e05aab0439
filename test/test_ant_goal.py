"""AntGoal (torchrl_oirl.envs.ant_goal): the env contract, the goal-relative observation, the reward, success."""
from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
import torch
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import check_env_specs

from torchrl_oirl.envs import make_env
from torchrl_oirl.envs.ant_goal import GOAL_OBS_DIM, AntGoalEnv, egocentric_goal, torso_yaw
from torchrl_oirl.envs.morphology_transforms import AmputatedAnt, BigAnt
from torchrl_oirl.envs.mujoco_base import _state_offset

NAMES = ["AntGoal", "BigAntGoal", "AmputatedAntGoal"]


def _offsets(env):
    m = env.model
    return (_state_offset(m, mujoco.mjtState.mjSTATE_QPOS), _state_offset(m, mujoco.mjtState.mjSTATE_QVEL),
            env._goal_at)


def _restore(env, sim_state, step_count=None):
    n = env.num_envs
    td = env.reset()
    td["sim_state"] = sim_state.clone()
    td["step_count"] = torch.zeros(n, 1, dtype=torch.long) if step_count is None else step_count
    return env.reset(td, set_state=True)


def _state_with(env, base_row, *, xy=None, goal=None, vel=None, z=None):
    """A copy of ``base_row`` (a sim_state row) with the torso at ``xy``, the goal at ``goal``, the torso's
    planar velocity ``vel`` and height ``z``."""
    qpos_at, qvel_at, goal_at = _offsets(env)
    s = base_row.clone()
    if xy is not None:
        s[qpos_at:qpos_at + 2] = torch.as_tensor(xy, dtype=torch.float64)
    if z is not None:
        s[qpos_at + 2] = z
    if goal is not None:
        s[goal_at:goal_at + 2] = torch.as_tensor(goal, dtype=torch.float64)
    if vel is not None:
        s[qvel_at:qvel_at + 2] = torch.as_tensor(vel, dtype=torch.float64)
    return s


@pytest.mark.parametrize("name", NAMES)
def test_registered_and_contract(name):
    env = make_env(name, num_envs=2, seed=0)
    check_env_specs(env, seed=0)
    td = env.reset()
    assert td["observation"].shape == (2, GOAL_OBS_DIM) and td["observation"].dtype == torch.float32
    assert tuple(env.state_keys) == ("sim_state", "step_count") and td["sim_state"].dtype == torch.float64
    assert env.batch_size == torch.Size([2])


def test_bodies_match_the_transforms():
    for name, transform in (("BigAntGoal", BigAnt), ("AmputatedAntGoal", AmputatedAnt)):
        env = TransformedEnv(make_env("AntGoal", num_envs=2, seed=0), transform())
        ref = make_env(name, num_envs=2, seed=0)
        assert env.base_env.healthy_z_range == ref.healthy_z_range
        torch.manual_seed(0)
        a = env.rollout(5)
        torch.manual_seed(0)
        b = ref.rollout(5)
        assert torch.equal(a["next", "observation"], b["next", "observation"])
        assert torch.equal(a["next", "sim_state"], b["next", "sim_state"])


def test_goals_are_seeded_and_in_range():
    a, b, c = (make_env("AntGoal", num_envs=4, seed=s) for s in (3, 3, 4))
    ga, gb, gc = (e.reset()["sim_state"][:, e._goal_at:e._goal_at + 2] for e in (a, b, c))
    assert torch.equal(ga, gb) and not torch.equal(ga, gc)
    d = np.linalg.norm(a.goal_xy() - a.torso_xy(), axis=1)
    assert ((d >= 1.0 - 1e-9) & (d <= 5.0 + 1e-9)).all()
    assert len({tuple(g) for g in ga.tolist()}) == 4  # one goal per row


@pytest.mark.parametrize("goals_per_episode", [1, 3])
def test_exact_restore_with_the_goal(goals_per_episode):
    env = make_env("AntGoal", num_envs=2, seed=0, goals_per_episode=goals_per_episode, goal_distance=(0.6, 0.6),
                   success_radius=0.5)
    td = env.reset()
    gen = torch.Generator().manual_seed(0)
    for _ in range(3):
        td = env.step(td.set("action", torch.rand(2, 8, generator=gen) * 2 - 1))["next"]
    snapshot = td.select("sim_state", "step_count").clone()
    actions = [torch.rand(2, 8, generator=gen) * 2 - 1 for _ in range(6)]
    first = []
    for a in actions:
        out = env.step(td.clone().set("action", a))
        first.append(out["next"].clone())
        td = out["next"]
    env.reset()  # new goals: the restore must bring the old ones back
    td = env.reset(snapshot.clone(), set_state=True)
    for a, ref in zip(actions, first):
        out = env.step(td.clone().set("action", a))["next"]
        for key in ("observation", "reward", "terminated", "sim_state"):
            assert torch.equal(out[key], ref[key]), key
        td = out


def test_batch_and_loop_steppers_agree():
    envs = [make_env("AntGoal", num_envs=2, seed=1, stepper=s, goals_per_episode=2, goal_distance=(0.55, 0.55))
            for s in ("batch", "loop")]
    outs = []
    for env in envs:
        td = env.reset()
        gen = torch.Generator().manual_seed(1)
        rows = []
        for _ in range(8):
            td = env.step(td.set("action", torch.rand(2, 8, generator=gen) * 2 - 1))["next"]
            rows.append(td.clone())
        outs.append(rows)
    for a, b in zip(*outs):
        assert torch.equal(a["sim_state"], b["sim_state"]) and torch.equal(a["observation"], b["observation"])


def test_goal_observation_is_translation_invariant():
    env = make_env("AntGoal", num_envs=2, seed=0)
    base = env.reset()["sim_state"][0]
    qpos_at, _, goal_at = _offsets(env)
    xy = base[qpos_at:qpos_at + 2]
    goal = base[goal_at:goal_at + 2]
    shift = torch.tensor([13.0, -7.5], dtype=torch.float64)
    states = torch.stack([base, _state_with(env, base, xy=xy + shift, goal=goal + shift)])
    obs = _restore(env, states)["observation"]
    torch.testing.assert_close(obs[0], obs[1], atol=1e-5, rtol=0)
    # a step from both: still the same (the progress reward too)
    out = env.step(_restore(env, states).set("action", torch.zeros(2, 8)))["next"]
    torch.testing.assert_close(out["observation"][0], out["observation"][1], atol=1e-4, rtol=0)
    torch.testing.assert_close(out["reward"][0], out["reward"][1], atol=1e-4, rtol=0)
    # the goal part moves with the goal alone
    moved = _restore(env, torch.stack([base, _state_with(env, base, goal=goal + shift)]))["observation"]
    assert not torch.allclose(moved[0, 105:], moved[1, 105:])
    torch.testing.assert_close(moved[0, :105], moved[1, :105], atol=0, rtol=0)


def test_goal_observation_is_egocentric():
    env = make_env("AntGoal", num_envs=1, seed=0, reset_noise_scale=0.0)  # torso at the origin, yaw 0
    base = env.reset()["sim_state"][0]
    obs = _restore(env, _state_with(env, base, goal=(2.0, 1.0))[None])["observation"][0]
    torch.testing.assert_close(obs[105:], torch.tensor([2.0, 1.0]), atol=1e-6, rtol=0)
    far = _restore(env, _state_with(env, base, goal=(30.0, 40.0))[None])["observation"][0]
    torch.testing.assert_close(far[105:], torch.tensor([3.0, 4.0]), atol=1e-5, rtol=0)  # clipped to 5 m
    # turned by 90°: a goal on the world's +y axis is straight ahead
    qpos_at = _offsets(env)[0]
    turned = _state_with(env, base, goal=(0.0, 2.0))
    turned[qpos_at + 3:qpos_at + 7] = torch.tensor([math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)],
                                                   dtype=torch.float64)
    obs = _restore(env, turned[None])["observation"][0]
    torch.testing.assert_close(obs[105:], torch.tensor([2.0, 0.0]), atol=1e-6, rtol=0)
    # the helpers agree with the env
    quat = torch.tensor([[math.cos(0.3), 0, 0, math.sin(0.3)]], dtype=torch.float64)
    assert torso_yaw(quat).item() == pytest.approx(0.6)
    ego = egocentric_goal(quat, torch.zeros(1, 2, dtype=torch.float64), torch.tensor([[math.cos(0.6), math.sin(0.6)]],
                                                                                     dtype=torch.float64))
    torch.testing.assert_close(ego, torch.tensor([[1.0, 0.0]], dtype=torch.float64))


def test_reward_is_progress_toward_the_goal():
    env = make_env("AntGoal", num_envs=3, seed=0, reset_noise_scale=0.0)
    base = env.reset()["sim_state"][0]
    goal = (4.0, 0.0)
    states = torch.stack([_state_with(env, base, goal=goal, vel=(1.0, 0.0)),   # toward the goal
                          _state_with(env, base, goal=goal, vel=(-1.0, 0.0)),  # away from it
                          _state_with(env, base, goal=goal, vel=(0.0, 0.0))])
    out = env.step(_restore(env, states).set("action", torch.zeros(3, 8)))["next"]
    r = out["reward"].squeeze(-1)
    assert r[0] > 0.3 and r[1] < -0.3 and r[1] < r[2] < r[0]
    assert not out["terminated"].any()
    # the progress term is the speed toward the goal: Δd / dt
    qpos_at, _, _ = _offsets(env)
    d0 = np.linalg.norm(states[:, qpos_at:qpos_at + 2].numpy() - goal, axis=1)
    d1 = np.linalg.norm(out["sim_state"][:, qpos_at:qpos_at + 2].numpy() - goal, axis=1)
    healthy = 0.05
    # zero action: no control cost; contact cost is small but not zero
    assert np.allclose(r.numpy(), (d0 - d1) / env.dt + healthy, atol=0.05)


def test_success_terminates_pays_and_is_recorded():
    env = make_env("AntGoal", num_envs=3, seed=0, reset_noise_scale=0.0)
    base = env.reset()["sim_state"][0]
    states = torch.stack([_state_with(env, base, goal=(0.2, 0.0)),    # within 0.5 m: reached
                          _state_with(env, base, goal=(3.0, 0.0)),    # far
                          _state_with(env, base, goal=(0.2, 0.0), z=1.3)])  # within, but unhealthy
    out = env.step(_restore(env, states).set("action", torch.zeros(3, 8)))["next"]
    assert out["terminated"].squeeze(-1).tolist() == [True, False, True]
    assert out["reward"][0] > 9.0 and out["reward"][1] < 1.0 and out["reward"][2] < 1.0
    assert env.success(out["sim_state"]).tolist() == [True, False, False]


def test_several_goals_per_episode():
    env = make_env("AntGoal", num_envs=1, seed=0, reset_noise_scale=0.0, goals_per_episode=2)
    base = env.reset()["sim_state"][0]
    out = env.step(_restore(env, _state_with(env, base, goal=(0.2, 0.0))[None]).set("action", torch.zeros(1, 8)))
    nxt = out["next"]
    assert not nxt["terminated"].any() and nxt["reward"][0] > 9.0
    assert env.goals_reached().tolist() == [1] and not env.success(nxt["sim_state"]).any()
    new_goal = env.goal_xy()[0]
    assert np.linalg.norm(new_goal - env.torso_xy()[0]) >= 0.99  # a new goal, 1-5 m away
    torch.testing.assert_close(nxt["observation"][0, 105:].double().norm(),
                               torch.tensor(np.linalg.norm(new_goal - env.torso_xy()[0]), dtype=torch.float64),
                               atol=1e-3, rtol=0)
    # reach the second one: now the episode ends with success
    state = _state_with(env, nxt["sim_state"][0], goal=tuple(env.torso_xy()[0] + [0.1, 0.0]))
    td = nxt.clone().set("sim_state", state[None])
    out = env.step(env.reset(td, set_state=True).set("action", torch.zeros(1, 8)))["next"]
    assert out["terminated"].all() and env.success(out["sim_state"]).all()


def test_bad_parameters():
    for kwargs in ({"goal_distance": (3.0, 1.0)}, {"goal_distance": (-1.0, 2.0)}, {"goal_distance": 2.0},
                   {"success_radius": 0.0}, {"goals_per_episode": 0}, {"goal_observation_clip": -1.0},
                   {"success_reward": float("nan")}):
        with pytest.raises(ValueError):
            AntGoalEnv(num_envs=1, **kwargs)
    with pytest.raises(TypeError, match="accepted"):
        make_env("AntGoal", goal_radius=3.0)


def test_partial_reset_draws_goals_only_for_the_reset_rows():
    env = make_env("AntGoal", num_envs=3, seed=0)
    td = env.reset()
    before = env.goal_xy()
    td = env.step(td.set("action", torch.zeros(3, 8)))["next"]
    td["_reset"] = torch.tensor([[False], [True], [False]])
    out = env.reset(td)
    after = env.goal_xy()
    assert np.array_equal(before[[0, 2]], after[[0, 2]]) and not np.array_equal(before[1], after[1])
    assert out["step_count"].squeeze(-1).tolist() == [1, 0, 1]
    torch.testing.assert_close(out["observation"][1, 105:].double().norm(),
                               torch.tensor(np.linalg.norm(after[1] - env.torso_xy()[1]), dtype=torch.float64),
                               atol=1e-5, rtol=0)
