"""Tests of the MuJoCo env family: geometry, rewards, termination, exact restore, TorchRL integration."""
import os

# Headless rendering needs EGL; only effective if mujoco is not imported yet.
os.environ.setdefault("MUJOCO_GL", "egl")

import math  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
import torch  # noqa: E402
from torchrl.collectors import Collector  # noqa: E402
from torchrl.envs import RewardScaling, SerialEnv, TransformedEnv  # noqa: E402
from torchrl.envs.utils import check_env_specs, step_mdp  # noqa: E402

from torchrl_oirl.envs import make_env, registered_envs  # noqa: E402
from torchrl_oirl.envs.ant_maze import AntMazeEnv, AntPushEnv  # noqa: E402
from torchrl_oirl.envs.locomotion import AntEnv, ant_spec  # noqa: E402
from torchrl_oirl.envs.morphology import (  # noqa: E402
    LEGS,
    ScaleLowerLegs,
    ShortenLeg,
    apply_morphology,
)
from torchrl_oirl.envs.mujoco_base import STATE_SIGNATURE, RenderingUnavailableError  # noqa: E402

RESTORABLE = ["Ant", "BigAnt", "AmputatedAnt", "HalfCheetah", "Walker2d", "AntMaze", "AntPush",
              "BigAntMaze", "AmputatedAntPush", "dmc-cheetah-run", "dmc-walker-walk"]
DENSITY = 5.0  # ant.xml's default geom density
RADIUS = 0.08  # ant.xml's capsule radius


# ----------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------
def _geom(model, name):
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)


def _capsule_length(model, name):
    return 2.0 * float(model.geom_size[_geom(model, name), 1])


def _capsule_mass(length):
    return DENSITY * (math.pi * RADIUS**2 * length + 4.0 / 3.0 * math.pi * RADIUS**3)


def _body_mass_of_geom(model, name):
    return float(model.body_mass[model.geom_bodyid[_geom(model, name)]])


def _advance(env, td, steps, gen):
    """``steps`` random steps from ``td``; returns the root td after the last one."""
    for _ in range(steps):
        action = torch.rand(env.action_spec.shape, generator=gen) * 2 - 1
        td = step_mdp(env.step(td.set("action", action)))
    return td


def _actions(env, n, seed):
    gen = torch.Generator().manual_seed(seed)
    return [torch.rand(env.action_spec.shape, generator=gen) * 2 - 1 for _ in range(n)]


def _hand_state(env, qpos=None, qvel=None):
    """A sim_state batch equal to the env's current one with qpos/qvel overwritten."""
    states = []
    for i in range(env.num_envs):
        data = mujoco.MjData(env.model)
        mujoco.mj_setState(env.model, data, env._state[i], STATE_SIGNATURE)
        if qpos is not None:
            data.qpos[:] = qpos
        if qvel is not None:
            data.qvel[:] = qvel
        s = np.empty(env.state_dim)
        mujoco.mj_getState(env.model, data, s, STATE_SIGNATURE)
        states.append(s)
    return torch.as_tensor(np.stack(states))


def _restore(env, sim_state, step_count=0):
    """Restore every env of ``env`` to ``sim_state``; returns the reset td."""
    td = env.reset()
    td["sim_state"] = sim_state
    td["step_count"] = torch.full((env.num_envs, 1), step_count, dtype=torch.int64)
    return env.reset(td, set_state=True)


def _reference_step(env, sim_state_row, action):
    """Step a separate MjData by hand from ``sim_state_row``; returns (data_before, data_after)."""
    before = mujoco.MjData(env.model)
    mujoco.mj_setState(env.model, before, sim_state_row, STATE_SIGNATURE)
    mujoco.mj_forward(env.model, before)
    after = mujoco.MjData(env.model)
    mujoco.mj_setState(env.model, after, sim_state_row, STATE_SIGNATURE)
    after.ctrl[:] = action
    mujoco.mj_step(env.model, after, env.frame_skip)
    mujoco.mj_forward(env.model, after)
    mujoco.mj_rnePostConstraint(env.model, after)
    return before, after


# ----------------------------------------------------------------------------
# morphology: compiled geometry
# ----------------------------------------------------------------------------
ANKLES = [leg.ankle_geom for leg in LEGS.values()]
THIGHS = [leg.thigh_geom for leg in LEGS.values()] + [leg.hip_geom for leg in LEGS.values()]


@pytest.fixture(scope="module")
def ant_model():
    return ant_spec().compile()


def test_bigant_doubles_every_ankle_only(ant_model):
    big = make_env("BigAnt").model
    for name in ANKLES:
        assert _capsule_length(ant_model, name) == pytest.approx(0.4 * math.sqrt(2), rel=1e-12)
        assert _capsule_length(big, name) == pytest.approx(2 * _capsule_length(ant_model, name),
                                                           rel=1e-12)
        assert _body_mass_of_geom(big, name) == pytest.approx(
            _capsule_mass(_capsule_length(big, name)), rel=1e-9)
    for name in THIGHS + ["torso_geom"]:
        gid = _geom(big, name)
        np.testing.assert_array_equal(big.geom_size[gid], ant_model.geom_size[gid])
        assert _body_mass_of_geom(big, name) == _body_mass_of_geom(ant_model, name)
    added = sum(_capsule_mass(_capsule_length(big, n)) - _capsule_mass(_capsule_length(ant_model, n))
                for n in ANKLES)
    assert big.body_mass.sum() == pytest.approx(ant_model.body_mass.sum() + added, rel=1e-9)
    # Same kinematic tree and actuators: no extra joints, same gear.
    assert (big.nq, big.nv, big.nbody, big.njnt, big.nu) == (
        ant_model.nq, ant_model.nv, ant_model.nbody, ant_model.njnt, ant_model.nu)
    np.testing.assert_array_equal(big.actuator_gear, ant_model.actuator_gear)


def test_amputated_ant_shortens_only_right_back_ankle(ant_model):
    amp = make_env("AmputatedAnt").model
    rb = LEGS["right_back"].ankle_geom
    assert rb == "fourth_ankle_geom"
    # The right-back leg's hip sits at (+0.2, -0.2) in the torso frame.
    hip_body = mujoco.mj_name2id(amp, mujoco.mjtObj.mjOBJ_BODY, "aux_4")
    np.testing.assert_allclose(amp.body_pos[hip_body][:2], [0.2, -0.2])
    assert _capsule_length(amp, rb) == pytest.approx(0.1 * math.sqrt(2), rel=1e-12)
    np.testing.assert_allclose(amp.geom_pos[_geom(amp, rb)], [0.05, -0.05, 0.0], atol=1e-15)
    assert _body_mass_of_geom(amp, rb) == pytest.approx(_capsule_mass(0.1 * math.sqrt(2)), rel=1e-9)
    assert _body_mass_of_geom(amp, rb) < _body_mass_of_geom(ant_model, rb)
    for name in ANKLES[:3] + THIGHS:
        gid = _geom(amp, name)
        np.testing.assert_array_equal(amp.geom_size[gid], ant_model.geom_size[gid])
        np.testing.assert_array_equal(amp.geom_pos[gid], ant_model.geom_pos[gid])


def test_transforms_compose_in_order(ant_model):
    spec = apply_morphology(ant_spec(), [ScaleLowerLegs(2.0), ShortenLeg("right_back", 0.5)])
    model = spec.compile()
    base = _capsule_length(ant_model, ANKLES[0])
    for name in ANKLES[:3]:
        assert _capsule_length(model, name) == pytest.approx(2 * base, rel=1e-12)
    assert _capsule_length(model, "fourth_ankle_geom") == pytest.approx(base, rel=1e-12)
    # A subset of legs, by name and by number; duplicates count once.
    model = apply_morphology(ant_spec(), ScaleLowerLegs(1.5, legs=["front_left", 2, 1])).compile()
    lengths = [_capsule_length(model, n) / base for n in ANKLES]
    np.testing.assert_allclose(lengths, [1.5, 1.5, 1.0, 1.0], rtol=1e-12)
    # Through make_env, with a custom healthy range.
    env = make_env("Ant", morphology=[ScaleLowerLegs(1.5)], healthy_z_range=(0.4, 1.5))
    assert env.healthy_z_range == (0.4, 1.5)
    assert _capsule_length(env.model, ANKLES[3]) == pytest.approx(1.5 * base, rel=1e-12)


def test_maze_variants_use_the_morphology(ant_model):
    for name, factor in (("BigAntMaze", 2.0), ("AmputatedAntPush", 0.25)):
        env = make_env(name)
        length = _capsule_length(env.model, "fourth_ankle_geom")
        assert length == pytest.approx(factor * _capsule_length(ant_model, "fourth_ankle_geom"))
    # Every Ant body shares the observation layout, so a policy transfers.
    for name in ("Ant", "BigAnt", "AmputatedAnt"):
        assert make_env(name).observation_spec["observation"].shape[-1] == 105
    assert make_env("BigAntPush").healthy_z_range == (0.6, 2.0)
    assert make_env("AmputatedAntMaze").healthy_z_range == (0.3, 1.0)


# ----------------------------------------------------------------------------
# rewards on hand-set states
# ----------------------------------------------------------------------------
def test_ant_reward_formula_by_hand():
    env = make_env("Ant", num_envs=1, seed=0)
    td = env.reset()
    for _ in range(20):  # settle on the ground: feet in contact
        td = step_mdp(env.step(td.set("action", torch.zeros(1, 8))))
    qvel = np.zeros(env.model.nv)
    qvel[0] = 1.3  # moving forward
    state = _hand_state(env, qvel=qvel)
    action = torch.tensor([[0.5, -0.3, 0.8, -1.0, 0.2, 0.0, -0.6, 0.9]])
    out = env.step(_restore(env, state).set("action", action))
    before, after = _reference_step(env, state[0].numpy(), action[0].numpy().astype(np.float64))
    a = action[0].double().numpy()
    forces = after.cfrc_ext[1:14]
    v_x = (after.qpos[0] - before.qpos[0]) / 0.05
    contact = 5e-4 * np.square(np.clip(forces, -1, 1)).sum()
    assert contact > 0
    expected = v_x - 0.005 * np.square(a).sum() - contact + 0.05
    assert out["next", "reward"].item() == pytest.approx(expected, rel=1e-6, abs=1e-6)
    obs = out["next", "observation"][0].double().numpy()
    np.testing.assert_allclose(obs[:13], after.qpos[2:], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(obs[13:27], after.qvel, rtol=1e-6, atol=1e-5)
    np.testing.assert_allclose(obs[27:], np.clip(forces, -1, 1).ravel(), rtol=1e-6, atol=1e-6)

    # The literal reading of the appendix: clip to [0, 1].
    env01 = AntEnv(num_envs=1, seed=0, contact_force_range=(0.0, 1.0))
    env01.reset()
    out01 = env01.step(_restore(env01, state).set("action", action))
    expected01 = v_x - 0.005 * np.square(a).sum() - 5e-4 * np.square(np.clip(forces, 0, 1)).sum() + 0.05
    assert out01["next", "reward"].item() == pytest.approx(expected01, rel=1e-6, abs=1e-6)


@pytest.mark.parametrize("name", ["HalfCheetah", "Walker2d"])
def test_planar_reward_formula_by_hand(name):
    env = make_env(name, num_envs=1, seed=0)
    env.reset()
    qvel = np.zeros(env.model.nv)
    qvel[0] = 2.0
    state = _hand_state(env, env.model.qpos0.copy(), qvel)
    action = torch.linspace(-0.9, 0.9, env.model.nu).unsqueeze(0)
    out = env.step(_restore(env, state).set("action", action))
    before, after = _reference_step(env, state[0].numpy(), action[0].double().numpy())
    v_x = (after.qpos[0] - before.qpos[0]) / env.dt
    assert v_x > 0.5
    expected = v_x - 0.005 * np.square(action.double().numpy()).sum()
    assert out["next", "reward"].item() == pytest.approx(expected, rel=1e-6, abs=1e-6)
    obs = out["next", "observation"][0].double().numpy()
    np.testing.assert_allclose(obs[: env.model.nq - 1], after.qpos[1:], rtol=1e-6, atol=1e-6)


# ----------------------------------------------------------------------------
# termination
# ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "name,low,high", [("Ant", 0.2, 1.0), ("BigAnt", 0.6, 2.0), ("AmputatedAnt", 0.3, 1.0)]
)
def test_ant_healthy_range(name, low, high):
    env = make_env(name, num_envs=1, seed=0)
    qpos = np.tile(env.model.qpos0, (5, 1))
    qpos[:, 2] = [low - 1e-3, low, (low + high) / 2, high, high + 1e-3]
    qvel = np.zeros((5, env.model.nv))
    np.testing.assert_array_equal(env.is_healthy(qpos, qvel), [False, True, True, True, False])
    qvel[2, 0] = np.nan
    assert not env.is_healthy(qpos, qvel)[2]
    # Integration: released in the air above / inside the range. In the air
    # there is no contact and hardly any motion, so the reward is the bonus,
    # paid only while healthy.
    env.reset()
    for z, done in ((high + 0.3, True), (high - 0.3, False)):
        q = env.model.qpos0.copy()
        q[2] = z
        state = _hand_state(env, q, np.zeros(env.model.nv))
        out = env.step(_restore(env, state).set("action", torch.zeros(1, 8)))["next"]
        assert out["terminated"].item() is done
        assert out["done"].item() is done
        assert out["truncated"].item() is False
        assert out["reward"].item() == pytest.approx(0.0 if done else 0.05, abs=0.02)


@pytest.mark.parametrize("name", ["Ant", "AntGoal"])
def test_ant_healthy_upright(name):
    """``healthy_upright=True``: on its back (torso z inside the height range) the Ant is unhealthy, the episode
    ends and the bonus is not paid; tilted up to sideways it is healthy; the default (the paper's rule) keeps
    the upside-down Ant healthy."""
    upright, default = (make_env(name, num_envs=1, seed=0, healthy_upright=h, healthy_reward=1.0) for h in (True, False))
    qpos = np.tile(upright.model.qpos0, (4, 1))
    qpos[:, 2] = 0.5
    # unit quaternions (w, x, y, z): upright, rolled 60°, rolled 90° (sideways), rolled 180° (on its back)
    for row, angle in enumerate((0.0, math.pi / 3, math.pi / 2, math.pi)):
        qpos[row, 3:7] = [math.cos(angle / 2), math.sin(angle / 2), 0.0, 0.0]
    qvel = np.zeros((4, upright.model.nv))
    np.testing.assert_array_equal(upright.is_healthy(qpos, qvel), [True, True, True, False])
    np.testing.assert_array_equal(default.is_healthy(qpos, qvel), [True, True, True, True])
    for env, done in ((upright, True), (default, False)):
        env.reset()
        state = _hand_state(env, qpos[3], np.zeros(env.model.nv))
        out = env.step(_restore(env, state).set("action", torch.zeros(1, 8)))["next"]
        assert out["terminated"].item() is done
        assert out["reward"].item() == pytest.approx(0.0 if done else 1.0, abs=0.3)
    with pytest.raises(TypeError, match="healthy_upright must be True or False"):
        make_env(name, healthy_upright=1)


def test_walker_termination_heights_and_angle():
    env = make_env("Walker2d", num_envs=1, seed=0)
    qvel = np.zeros((6, env.model.nv))
    qpos = np.tile(env.model.qpos0, (6, 1))
    qpos[:, 1] = [0.79, 0.81, 1.25, 1.99, 2.01, 1.25]
    qpos[:, 2] = [0.0, 0.0, 0.99, -0.99, 0.0, -1.01]
    np.testing.assert_array_equal(env.is_healthy(qpos, qvel), [False, True, True, True, False, False])
    env.reset()
    for z, angle, done in ((1.25, 1.2, True), (2.3, 0.0, True), (1.25, 0.3, False)):
        q = env.model.qpos0.copy()
        q[1], q[2] = z, angle
        state = _hand_state(env, q, np.zeros(env.model.nv))
        out = env.step(_restore(env, state).set("action", torch.zeros(1, 6)))
        assert out["next", "terminated"].item() is done


def test_halfcheetah_never_terminates():
    env = make_env("HalfCheetah", num_envs=2, seed=0)
    q = env.model.qpos0.copy()
    q[2] = math.pi  # upside down
    env.reset()
    td = _restore(env, _hand_state(env, q))
    rollout = env.rollout(30, auto_reset=False, tensordict=td)
    assert not rollout["next", "terminated"].any()


@pytest.mark.parametrize("at_goal_ends", [True, False])
def test_maze_goal_reward_and_termination(at_goal_ends):
    env = make_env("AntMaze", num_envs=2, seed=0, terminate_at_goal=at_goal_ends)
    assert env.max_episode_steps == 500
    np.testing.assert_array_equal(env.goal_center, [0.0, 6.0])
    env.reset()
    states = []
    for x, y in ((0.5, 5.5), (3.0, 0.0)):  # inside the goal cell / in the corridor
        q = env.model.qpos0.copy()
        q[:2] = x, y
        states.append(_hand_state(env, q, np.zeros(env.model.nv))[0])
    out = env.step(_restore(env, torch.stack(states)).set("action", torch.zeros(2, 8)))["next"]
    assert out["reward"].squeeze(-1).tolist() == [1.0, 0.0]  # paid in the goal either way
    assert out["terminated"].squeeze(-1).tolist() == [at_goal_ends, False]
    if at_goal_ends:
        with pytest.raises(TypeError, match="terminate_at_goal must be True or False"):
            make_env("AntMaze", num_envs=1, terminate_at_goal="no")
    np.testing.assert_allclose(out["observation"][:, :2].numpy(), [[0.5, 5.5], [3.0, 0.0]], atol=0.05)
    # Walls are there: the rollout's walls are static geoms of the world body.
    assert sum(env.model.geom_bodyid == 0) == 1 + sum(v == 1 for row in env.STRUCTURE for v in row)


def test_push_goal_block_and_observation():
    env = make_env("AntPush", num_envs=1, seed=0)
    np.testing.assert_allclose(env.goal_center, [0.0, 19.0])
    assert env.success_radius == 5.0
    assert env.observation_spec["observation"].shape[-1] == 109
    td = env.reset()
    np.testing.assert_allclose(td["observation"][0, -2:].numpy(), [0.0, 8.0])
    q = env.model.qpos0.copy()
    q[:2] = 3.0, 15.0  # distance 5 from the goal
    out = env.step(_restore(env, _hand_state(env, q)).set("action", torch.zeros(1, 8)))["next"]
    assert out["reward"].item() == (1.0 if np.hypot(*(out["observation"][0, :2].numpy()
                                                      - [0, 19])) <= 5 else 0.0)
    # Push the block: the Ant slides into it from below.
    q = env.model.qpos0.copy()
    q[1] = 2.6
    v = np.zeros(env.model.nv)
    v[1] = 3.0
    td = _restore(env, _hand_state(env, q, v))
    for _ in range(15):
        td = step_mdp(env.step(td.set("action", torch.zeros(1, 8))))
    assert td["observation"][0, -1].item() > 8.1


# ----------------------------------------------------------------------------
# exact restore
# ----------------------------------------------------------------------------
@pytest.mark.parametrize("name", RESTORABLE)
def test_restore_is_bit_exact(name):
    env = make_env(name, num_envs=3, seed=1)
    gen = torch.Generator().manual_seed(0)
    td = _advance(env, env.reset(), 7, gen)
    recorded = td["observation"].clone()
    snapshot = td.select(*env.state_keys).clone()
    actions = _actions(env, 6, seed=3)
    original = []
    for a in actions:
        out = env.step(td.set("action", a))
        original.append(out["next"].clone())
        td = step_mdp(out)
    # Wander off (with resets), then come back.
    _advance(env, env.reset(), 5, gen)
    restored = env.reset(snapshot.clone(), set_state=True)
    assert torch.equal(restored["sim_state"], snapshot["sim_state"])
    assert torch.equal(restored["step_count"], snapshot["step_count"])
    assert torch.equal(restored["observation"], recorded)
    td = restored
    for a, ref in zip(actions, original):
        out = env.step(td.set("action", a))
        for key in ("observation", "reward", "terminated", "truncated", "done", "sim_state",
                    "step_count"):
            assert torch.equal(out["next", key], ref[key]), key
        td = step_mdp(out)


def test_step_counter_restored_and_truncates():
    env = make_env("Ant", num_envs=2, seed=0, max_episode_steps=10, terminate_when_unhealthy=False)
    td = _advance(env, env.reset(), 3, torch.Generator().manual_seed(0))
    assert td["step_count"].squeeze(-1).tolist() == [3, 3]
    snapshot = td.select(*env.state_keys).clone()
    snapshot["step_count"] = torch.tensor([[9], [4]])
    out = env.step(env.reset(snapshot, set_state=True).set("action", torch.zeros(2, 8)))["next"]
    assert out["step_count"].squeeze(-1).tolist() == [10, 5]
    assert out["truncated"].squeeze(-1).tolist() == [True, False]
    assert out["done"].squeeze(-1).tolist() == [True, False]
    assert out["terminated"].squeeze(-1).tolist() == [False, False]


def test_partial_restore_keeps_other_envs_apart():
    env = make_env("Ant", num_envs=3, seed=0)
    gen = torch.Generator().manual_seed(0)
    td = _advance(env, env.reset(), 4, gen)
    snapshot = td.select(*env.state_keys).clone()
    action = _actions(env, 1, seed=5)[0]
    stepped = env.step(td.set("action", action))
    reference = stepped["next"].clone()
    td = _advance(env, step_mdp(stepped), 5, gen)
    before = td.select(*env.state_keys).clone()
    # As TorchRL expects, rows that are not reset hold the envs' current data.
    request = before.clone()
    request[0] = snapshot[0]
    request["_reset"] = torch.tensor([[True], [False], [False]])
    out = env.reset(request, set_state=True)
    current = env._output()  # what the env itself holds, not the merged reset td
    assert torch.equal(current["sim_state"][0], snapshot["sim_state"][0])
    assert torch.equal(current["sim_state"][1:], before["sim_state"][1:])
    assert current["step_count"].squeeze(-1).tolist() == [4, 10, 10]
    assert torch.equal(out["sim_state"], current["sim_state"])
    nxt = env.step(out.set("action", action))["next"]
    assert torch.equal(nxt["observation"][0], reference["observation"][0])
    assert torch.equal(nxt["sim_state"][0], reference["sim_state"][0])
    assert not torch.equal(nxt["sim_state"][1], reference["sim_state"][1])


def test_partial_reset_without_set_state():
    env = make_env("HalfCheetah", num_envs=3, seed=0)
    td = _advance(env, env.reset(), 3, torch.Generator().manual_seed(0))
    before = td.select(*env.state_keys).clone()
    out = env.reset(td.set("_reset", torch.tensor([[False], [True], [False]])))
    assert out["step_count"].squeeze(-1).tolist() == [3, 0, 3]
    assert torch.equal(out["sim_state"][[0, 2]], before["sim_state"][[0, 2]])
    assert not torch.equal(out["sim_state"][1], before["sim_state"][1])
    assert out["sim_state"][1, 0].item() == 0.0  # time restarts


def test_restore_errors_are_clear():
    env = make_env("Ant", num_envs=2, seed=0)
    td = env.reset()
    with pytest.raises(KeyError, match="step_count"):
        env.reset(td.exclude("step_count"), set_state=True)
    bad = td.clone()
    bad["sim_state"] = bad["sim_state"].float()
    with pytest.raises(TypeError, match="float64"):
        env.reset(bad, set_state=True)
    dmc = make_env("dmc-cheetah-run", num_envs=1)
    with pytest.raises(KeyError, match="sim_state"):
        dmc.reset(dmc.reset().exclude("sim_state"), set_state=True)


# ----------------------------------------------------------------------------
# seeding
# ----------------------------------------------------------------------------
def test_seeding_is_deterministic():
    a, b, c = (make_env("Ant", num_envs=2, seed=s) for s in (7, 7, 8))
    ra, rb, rc = a.reset(), b.reset(), c.reset()
    assert torch.equal(ra["sim_state"], rb["sim_state"])
    assert not torch.equal(ra["sim_state"], rc["sim_state"])
    assert not torch.equal(ra["sim_state"][0], ra["sim_state"][1])
    a.set_seed(3)
    c.set_seed(3)
    assert torch.equal(a.reset()["sim_state"], c.reset()["sim_state"])
    qpos = a.reset()["sim_state"][:, 1:16] - torch.as_tensor(a.model.qpos0)
    assert qpos.abs().max() <= 0.1


# ----------------------------------------------------------------------------
# TorchRL integration
# ----------------------------------------------------------------------------
@pytest.mark.parametrize("name", registered_envs("mujoco"))
def test_check_env_specs(name):
    env = make_env(name, num_envs=2, seed=0)
    check_env_specs(env, seed=0)
    td = env.reset()
    assert td["observation"].dtype == torch.float32
    assert td["step_count"].dtype == torch.int64
    assert env._supports_set_state
    assert tuple(env.state_keys) == ("sim_state", "step_count")
    assert td["sim_state"].dtype == torch.float64
    assert set(env.state_keys) <= set(env.state_spec.keys())


def test_collector_auto_resets():
    env = make_env("Ant", num_envs=2, seed=0, max_episode_steps=15)
    collector = Collector(env, policy=None, frames_per_batch=60, total_frames=120)
    batches = list(collector)
    collector.shutdown()
    assert len(batches) == 2
    data = torch.cat(batches, dim=1)
    assert data.batch_size == torch.Size([2, 60])
    counts = data["step_count"].squeeze(-1)
    nxt = data["next", "step_count"].squeeze(-1)
    assert counts.max() <= 14 and nxt.max() <= 15
    assert (counts == 0).sum() >= 4  # episodes restarted
    done = data["next", "done"].squeeze(-1)
    # Within an episode the counter increases by one; after done it restarts at 0.
    assert torch.all(nxt == counts + 1)
    assert torch.all(counts[:, 1:][done[:, :-1]] == 0)


def test_collector_with_dmc_backend():
    collector = Collector(make_env("dmc-walker-walk", num_envs=2, seed=0), policy=None,
                          frames_per_batch=20, total_frames=40)
    data = torch.cat(list(collector), dim=1)
    collector.shutdown()
    assert data["next", "observation"].shape == (2, 20, 24)
    assert torch.all(data["next", "step_count"] == data["step_count"] + 1)


def test_transformed_env_carries_state_keys():
    env = TransformedEnv(make_env("Walker2d", num_envs=2, seed=0), RewardScaling(0.0, 2.0))
    td = _advance(env, env.reset(), 3, torch.Generator().manual_seed(0))
    snapshot = td.select("sim_state", "step_count").clone()
    action = _actions(env, 1, seed=1)[0]
    ref = env.step(td.set("action", action))["next"].clone()
    env.rollout(4)
    restored = env.reset(snapshot, set_state=True)
    out = env.step(restored.set("action", action))["next"]
    assert torch.equal(out["observation"], ref["observation"])
    assert torch.equal(out["reward"], ref["reward"])


def test_serial_env_wrapping():
    env = SerialEnv(2, lambda: make_env("HalfCheetah", num_envs=1, seed=0))
    rollout = env.rollout(5)
    assert rollout["next", "sim_state"].shape[:3] == (2, 1, 5)
    env.close()


# ----------------------------------------------------------------------------
# errors
# ----------------------------------------------------------------------------
def test_bad_names_and_params():
    with pytest.raises(KeyError, match="Registered environments"):
        make_env("Antt")
    with pytest.raises(ValueError, match="scale"):
        ScaleLowerLegs(-1.0)
    with pytest.raises(ValueError, match="scale"):
        ScaleLowerLegs(float("nan"))
    with pytest.raises(ValueError, match="Unknown leg 'tail'"):
        ShortenLeg(leg="tail")
    with pytest.raises(ValueError, match="Unknown leg 7"):
        ScaleLowerLegs(2.0, legs=[7])
    for fraction in (0.0, 1.5, -0.2):
        with pytest.raises(ValueError, match="fraction"):
            ShortenLeg("right_back", fraction)
    ShortenLeg("right_back", 1.0)  # (0, 1] includes 1
    with pytest.raises(ValueError, match="healthy_z_range"):
        make_env("Ant", healthy_z_range=(1.0, 0.5))
    with pytest.raises(ValueError, match="healthy_z_range"):
        make_env("BigAnt", healthy_z_range=(0.5,))
    with pytest.raises(TypeError, match="morphology entries"):
        make_env("Ant", morphology=["big"])
    with pytest.raises(TypeError, match="Unknown parameter.*'Ant'"):
        make_env("Ant", helthy_z_range=(0.2, 1.0))
    with pytest.raises(ValueError, match="maze_scaling"):
        make_env("AntMaze", maze_scaling=-3)
    with pytest.raises(ValueError, match="frame_skip"):
        make_env("HalfCheetah", frame_skip=0)


# ----------------------------------------------------------------------------
# rendering
# ----------------------------------------------------------------------------
def test_render_rgb_array():
    env = make_env("Ant", num_envs=2, seed=0)
    env.reset()
    try:
        frames = env.render(height=48, width=64)
    except RenderingUnavailableError as err:
        pytest.skip(f"no OpenGL here: {err}")
    assert frames.shape == (2, 48, 64, 3) and frames.dtype == torch.uint8
    assert frames.float().std() > 0
    env.close()


def test_maze_renders_from_above():
    env = AntMazeEnv(num_envs=1, seed=0)
    env.reset()
    try:
        frame = env.render(height=32, width=32)
    except RenderingUnavailableError as err:
        pytest.skip(f"no OpenGL here: {err}")
    assert frame.shape == (1, 32, 32, 3)
    env.close()


def test_push_env_class_defaults():
    env = AntPushEnv(num_envs=1, seed=0)
    assert env.maze_scaling == 8.0 and env.max_episode_steps == 500
