"""``benchmarks/goal_ant_checkpoint.py``: a SAC AntGoal checkpoint measured on AntGoal and composed on the mazes,
and where the composed expert turns upside down (``--flips``)."""
import json
import math
import sys
from pathlib import Path

import mujoco
import pytest
import torch
from tensordict.nn import TensorDictModule

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT / "recipes"))
goal_ant_checkpoint = pytest.importorskip("goal_ant_checkpoint")
import train_expert_sac as sac  # noqa: E402

from torchrl_oirl.envs import innermost_env  # noqa: E402
from torchrl_oirl.envs.mujoco_base import STATE_SIGNATURE  # noqa: E402
from torchrl_oirl.runs import make_training_env  # noqa: E402


def _zero_actions(env):
    dim = env.action_spec.shape[-1]
    return TensorDictModule(lambda obs: torch.zeros(*obs.shape[:-1], dim), in_keys=["observation"], out_keys=["action"])


def test_where_flips_records_the_flip_and_the_block():
    """Episode 0 starts on its back (z 0.5 m, rolled 180°), episode 1 upright: only episode 0 is recorded, at its
    first step, with its distance to the block's sides and the block not moved."""
    env = make_training_env("AntPush", 1, num_envs=2, seed=0, max_episode_steps=20)
    base = innermost_env(env)
    td = env.reset()
    data = mujoco.MjData(base.model)
    mujoco.mj_setState(base.model, data, td["sim_state"][0].double().numpy(), STATE_SIGNATURE)
    assert base.model.jnt_qposadr[0] == 0 and base.model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE  # the torso
    data.qpos[2], data.qpos[3:7] = 0.5, [0.0, 1.0, 0.0, 0.0]
    state = td["sim_state"].clone()
    row = state[0].double().numpy().copy()
    mujoco.mj_getState(base.model, data, row, STATE_SIGNATURE)
    state[0] = torch.as_tensor(row, dtype=state.dtype)
    start = env.reset(td.set("sim_state", state), set_state=True)
    out = goal_ant_checkpoint.where_flips(env, _zero_actions(env), start=start)
    assert (out["episodes"], out["flipped"]) == (2, 1)
    (flip,) = out["flips"]
    assert (flip["episode"], flip["step"]) == (0, 1)
    xy = start["observation"][0, :2]
    block_xy = start["observation"][0, -2:]
    half = base.model.geom("block_geom").size[:2]
    gap = math.hypot(*(max(abs(float(a - b)) - h, 0.0) for a, b, h in zip(xy, block_xy, half)))
    assert flip["to_block"] == pytest.approx(gap, abs=0.05) and flip["block_moved"] == 0.0
    assert out["near_block"] == int(gap <= goal_ant_checkpoint.NEAR_BLOCK)


def test_checkpoint_measured_with_flips(tmp_path):
    """A smoke SAC AntGoal run's checkpoint: the JSON has the AntGoal figures, the composed task's and its flips."""
    run_dir = tmp_path / "sac"
    sac.main(["--preset", "smoke", "--env", "AntGoal", "--goals-per-episode", "1000", "--healthy-reward", "1.0",
              "--total-frames", "200", "--learning-starts", "100", "--eval-every", "0", "--final-episodes", "1",
              "--max-episode-steps", "20", "--run-dir", str(run_dir)])
    out_path = tmp_path / "m.json"
    out = goal_ant_checkpoint.main([str(run_dir / "checkpoints" / "latest.pt"), "--healthy-reward", "1.0",
                                    "--episodes", "2", "--task-episodes", "2", "--tasks", "AntPush", "--flips",
                                    "--out", str(out_path)])
    assert json.loads(out_path.read_text()) == json.loads(json.dumps(out))
    task = out["tasks"]["AntPush"]
    assert sum(task["endings"].values()) == task["episodes"] == 2
    flips = task["flips"]
    assert flips["episodes"] == 2 and flips["flipped"] == len(flips["flips"]) and "near_block" in flips
