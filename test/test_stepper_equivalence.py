"""The batch stepper (``mujoco.batch.Batch``) against the loop stepper: bit-identical results."""
import os

# Headless rendering needs EGL; only effective if mujoco is not imported yet (other files render).
os.environ.setdefault("MUJOCO_GL", "egl")

import pickle  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
import torch  # noqa: E402
from torchrl.envs.utils import step_mdp  # noqa: E402

from torchrl_oirl.envs import make_env  # noqa: E402
from torchrl_oirl.envs.lookahead import EnvLookahead  # noqa: E402
from torchrl_oirl.envs.mujoco_base import STATE_SIGNATURE, _mj_batch  # noqa: E402

pytestmark = pytest.mark.skipif(_mj_batch is None, reason="this mujoco has no mujoco.batch")

KEYS = ("observation", "reward", "done", "terminated", "truncated", "sim_state", "step_count")


def _actions(env, n, seed=0):
    gen = torch.Generator().manual_seed(seed)
    return [torch.rand(env.action_spec.shape, generator=gen) * 2 - 1 for _ in range(n)]


def _assert_same(a, b, where):
    for key in KEYS:
        if key in a.keys():
            assert torch.equal(a[key], b[key]), f"{where}: {key!r} differs"


@pytest.mark.parametrize("name", ["Ant", "HalfCheetah"])
@pytest.mark.parametrize("threads", [1, 2])
def test_batch_stepper_is_bitwise_the_loop(name, threads):
    """50 random steps (with terminations and partial resets) from the same start."""
    loop = make_env(name, num_envs=4, seed=0, stepper="loop")
    fast = make_env(name, num_envs=4, seed=0, stepper="batch", sim_threads=threads)
    assert fast.stepper == "batch" and loop.stepper == "loop"
    tds = [loop.reset(), fast.reset()]
    _assert_same(*tds, "reset")
    for t, action in enumerate(_actions(loop, 50)):
        outs = [env.step(td.set("action", action.clone())) for env, td in zip((loop, fast), tds)]
        _assert_same(outs[0]["next"], outs[1]["next"], f"step {t}")
        tds = [step_mdp(out) for out in outs]
        if t == 20:  # reset two rows mid-run
            reset = torch.tensor([True, False, True, False])
            tds = [env.reset(td.set("_reset", reset.reshape(4, 1))) for env, td in zip((loop, fast), tds)]
            _assert_same(*tds, "partial reset")
    np.testing.assert_array_equal(loop._state, fast._state)


def test_default_stepper_is_batch_and_make_env_passes_it():
    assert make_env("Ant", num_envs=1).stepper == "batch"
    assert make_env("HalfCheetah", num_envs=1, stepper="loop").stepper == "loop"


def test_restore_then_step_is_the_same_for_both_steppers():
    """The lookahead path: restore stored states, apply actions, step."""
    for name in ("Ant", "HalfCheetah"):
        source = make_env(name, num_envs=6, seed=1, stepper="loop")
        td = source.reset()
        for action in _actions(source, 7, seed=2):
            td = source.step(td.set("action", action))["next"].clone()
        states = td.select("sim_state", "step_count", "observation")
        action = _actions(source, 1, seed=3)[0]
        outs = []
        for stepper in ("loop", "batch"):
            look = EnvLookahead(lambda n, s=stepper: make_env(name, num_envs=n, stepper=s), ["observation"],
                                pad_to=4)
            outs.append(look.step(states, action))
            look.close()
        _assert_same(*outs, name)
        # and it is the transition the source env takes from there
        direct = source.step(td.set("action", action))["next"]
        for key in ("observation", "sim_state", "terminated"):
            assert torch.equal(outs[1][key], direct[key]), (name, key)


def test_rows_with_their_own_body_step_the_same():
    big = make_env("BigAnt").model
    envs = [make_env("Ant", num_envs=3, seed=4, stepper=s) for s in ("loop", "batch")]
    for env in envs:
        env.set_model(big, rows=[1])
    tds = [env.reset() for env in envs]
    for t, action in enumerate(_actions(envs[0], 20)):
        outs = [env.step(td.set("action", action.clone()))["next"] for env, td in zip(envs, tds)]
        _assert_same(*outs, f"step {t}")
        tds = [out.clone() for out in outs]
    for env in envs:  # back to one body: the batch must drop the per-row models
        env.set_model(env.model, rows=[1])
    tds = [env.reset() for env in envs]
    outs = [env.step(td.set("action", _actions(env, 1)[0]))["next"] for env, td in zip(envs, tds)]
    _assert_same(*outs, "after restoring the body")


def test_datas_and_pickling_follow_the_batch_state():
    env = make_env("HalfCheetah", num_envs=2, seed=0, stepper="batch")
    td = env.reset()
    for action in _actions(env, 3):
        td = env.step(td.set("action", action))["next"].clone()
    for i, data in enumerate(env.datas):  # MjData are brought up to the current state
        state = np.empty(env.state_dim)
        mujoco.mj_getState(env.model, data, state, STATE_SIGNATURE)
        np.testing.assert_array_equal(state, env._state[i])
    copy = pickle.loads(pickle.dumps(env))
    assert np.shares_memory(copy._qpos, copy._state) and copy._state is copy._batch.state
    action = _actions(env, 1, seed=9)[0]
    _assert_same(env.step(td.clone().set("action", action))["next"],
                 copy.step(td.clone().set("action", action))["next"], "after unpickling")


def test_bad_stepper_arguments_name_the_fix():
    with pytest.raises(ValueError, match=r"stepper must be one of \('batch', 'loop'\)"):
        make_env("Ant", stepper="rollout")
    with pytest.raises(ValueError, match="needs stepper='batch'"):
        make_env("Ant", stepper="loop", sim_threads=2)
    with pytest.raises(ValueError, match="sim_threads must be an integer >= 0"):
        make_env("Ant", sim_threads=-1)
