"""``benchmarks/goal_ant_checkpoint.py``: a SAC AntGoal checkpoint measured on AntGoal and composed on the mazes,
and where the composed expert turns upside down or is thrown too high (``--where-failures``)."""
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


def test_where_failures_records_the_flip_the_height_and_the_block():
    """Episode 0 starts on its back (z 0.5 m, rolled 180°), episode 1 in the air above the healthy range, episode 2
    upright: the flip of episode 0 and the end of episode 1 (too high) are recorded, at their first step, with their
    distance to the block's sides and the block not moved; episode 2 nowhere."""
    env = make_training_env("AntPush", 1, num_envs=3, seed=0, max_episode_steps=20)
    base = innermost_env(env)
    td = env.reset()
    assert base.model.jnt_qposadr[0] == 0 and base.model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE  # the torso
    state = td["sim_state"].clone()
    for row, (z, quat) in enumerate([(0.5, [0.0, 1.0, 0.0, 0.0]), (base.healthy_z_range[1] + 0.3, [1.0, 0.0, 0.0, 0.0])]):
        data = mujoco.MjData(base.model)
        mujoco.mj_setState(base.model, data, state[row].double().numpy(), STATE_SIGNATURE)
        data.qpos[2], data.qpos[3:7] = z, quat
        values = state[row].double().numpy().copy()
        mujoco.mj_getState(base.model, data, values, STATE_SIGNATURE)
        state[row] = torch.as_tensor(values, dtype=state.dtype)
    start = env.reset(td.set("sim_state", state), set_state=True)
    out = goal_ant_checkpoint.where_failures(env, _zero_actions(env), start=start)
    assert (out["episodes"], out["flipped"]) == (3, 1)
    (flip,), (high,) = out["flips"], out["too_high"]
    assert (flip["episode"], flip["step"], high["episode"], high["step"]) == (0, 1, 1, 1)
    assert high["z"] > base.healthy_z_range[1]
    half = base.model.geom("block_geom").size[:2]
    for rec in (flip, high):
        xy, block_xy = start["observation"][rec["episode"], :2], start["observation"][rec["episode"], -2:]
        gap = math.hypot(*(max(abs(float(a - b)) - h, 0.0) for a, b, h in zip(xy, block_xy, half)))
        assert rec["to_block"] == pytest.approx(gap, abs=0.05) and rec["block_moved"] == 0.0
    near = [int(r["to_block"] <= goal_ant_checkpoint.NEAR_BLOCK) for r in (flip, high)]
    assert out["near_block"] == {"flips": near[0], "too_high": near[1]}


def test_checkpoint_measured_with_failures(tmp_path):
    """A smoke SAC AntGoal run's checkpoint: the JSON has the AntGoal figures, the composed task's and where it failed."""
    run_dir = tmp_path / "sac"
    sac.main(["--preset", "smoke", "--env", "AntGoal", "--goals-per-episode", "1000", "--healthy-reward", "1.0",
              "--total-frames", "200", "--learning-starts", "100", "--eval-every", "0", "--final-episodes", "1",
              "--max-episode-steps", "20", "--snapshot-every", "200", "--run-dir", str(run_dir)])
    # a snapshot (an expert file of the same policy) measures like the checkpoint
    snap = goal_ant_checkpoint.main([str(run_dir / "snapshots" / "frames_200.pt"), "--healthy-reward", "1.0",
                                     "--episodes", "2", "--task-episodes", "2", "--tasks", "AntPush"])
    out_path = tmp_path / "m.json"
    out = goal_ant_checkpoint.main([str(run_dir / "checkpoints" / "latest.pt"), "--healthy-reward", "1.0",
                                    "--episodes", "2", "--task-episodes", "2", "--tasks", "AntPush", "--where-failures",
                                    "--out", str(out_path)])
    assert json.loads(out_path.read_text()) == json.loads(json.dumps(out))
    task = out["tasks"]["AntPush"]
    assert sum(task["endings"].values()) == task["episodes"] == 2
    failures = task["failures"]
    assert failures["episodes"] == 2 and failures["flipped"] == len(failures["flips"])
    assert set(failures["near_block"]) == {"flips", "too_high"}
    assert all(r["z"] > 1.0 for r in failures["too_high"])  # the Ant's healthy range ends at 1.0 m
    assert snap["frames"] == out["frames"] == 200
    assert (snap["success_rate"], snap["tasks"]["AntPush"]["endings"]) == (
        out["success_rate"], out["tasks"]["AntPush"]["endings"])
    # the composed task in wider corridors: the env and the planner take the scaling
    wide = goal_ant_checkpoint.main([str(run_dir / "checkpoints" / "latest.pt"), "--healthy-reward", "1.0",
                                     "--episodes", "2", "--task-episodes", "2", "--tasks", "AntMaze",
                                     "--maze-scaling", "4.5"])
    assert wide["tasks"]["AntMaze"]["maze_scaling"] == 4.5
    assert out["tasks"]["AntPush"]["maze_scaling"] == 8.0  # the task's own by default
    with pytest.raises(SystemExit):
        goal_ant_checkpoint.main([str(run_dir / "checkpoints" / "latest.pt"), "--maze-scaling", "0"])
