"""MiniGrid transfer mazes: layouts, reward rule, exact save/restore, TorchRL integration."""
from __future__ import annotations

import doctest
import pickle

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.envs import RewardSum, TransformedEnv
from torchrl.envs.utils import check_env_specs

from torchrl_oirl.envs import make_env, registered_envs
from torchrl_oirl.envs import minigrid_env, minigrid_registry, minigrid_layouts, minigrid_planning, minigrid_state
from torchrl_oirl.envs.minigrid_registry import make_minigrid_maze
from torchrl_oirl.envs.minigrid_layouts import FlowerMazeEnv, LavaCrossingEnv
from torchrl_oirl.envs.minigrid_planning import shortest_path

NAMES = ["FlowerMaze-R", "FlowerMaze-T", "LavaCrossing-M", "LavaCrossing-R"]
LEFT, RIGHT, FORWARD = 0, 1, 2


def _cell(mg, x, y):
    obj = mg.grid.get(x, y)
    return "empty" if obj is None else obj.type


def _layout(name, **params):
    """One reset minigrid env of a registered name."""
    return make_env(name, num_envs=1, **params).layouts[0]


def _step(env, td, actions):
    td = td.clone()
    td["action"] = torch.as_tensor(actions, dtype=torch.int64)
    return env.step(td)


def _run(env, actions):
    """Run an action sequence in a 1-env TorchRL env until done; return the next tds."""
    td, outs = env.reset(), []
    for a in actions:
        td["action"] = torch.tensor([a])
        td = env.step(td)
        outs.append(td["next"].clone())
        if outs[-1]["done"].item():
            break
        td = td["next"]
    return outs


def test_registered_names():
    assert registered_envs("minigrid") == NAMES


# ----------------------------------------------------------------------------- layouts


@pytest.mark.parametrize("size", [5, 6, 9])
@pytest.mark.parametrize("variant", ["M", "R"])
def test_lava_crossing_opening(variant, size):
    mg = _layout(f"LavaCrossing-{variant}", size=size)
    row = size // 2
    opening = size // 2 if variant == "M" else size - 2
    assert mg.opening_pos == (opening, row)
    for x in range(1, size - 1):
        assert _cell(mg, x, row) == ("empty" if x == opening else "lava"), (x, row)
    # Agent above the lava, goal below: every route goes through the opening.
    assert tuple(mg.agent_pos) == (1, 1) and mg.agent_dir == 0
    assert _cell(mg, size - 2, size - 2) == "goal" and mg.goal_pos == (size - 2, size - 2)
    lava = sum(_cell(mg, x, y) == "lava" for x in range(size) for y in range(size))
    assert lava == size - 3
    assert mg.max_steps == 4 * size**2


@pytest.mark.parametrize("size", [9, 11, 13])
def test_flower_maze_variants_differ_only_in_blockade(size):
    r, t = _layout("FlowerMaze-R", size=size), _layout("FlowerMaze-T", size=size)
    c = size // 2
    assert r.blockade_pos == (size - 2, c - 1) and t.blockade_pos == (c + 1, 1)
    assert _cell(r, *r.blockade_pos) == "lava" and _cell(t, *t.blockade_pos) == "lava"
    diff = np.argwhere((r.grid.encode() != t.grid.encode()).any(-1))
    assert {tuple(p) for p in diff} == {r.blockade_pos, t.blockade_pos}
    # Same start, goal (top-right corner) and limits.
    assert tuple(r.agent_pos) == tuple(t.agent_pos) == (c, c) and r.agent_dir == t.agent_dir == 3
    assert r.goal_pos == t.goal_pos == (size - 2, 1) and _cell(r, size - 2, 1) == "goal"
    assert r.max_steps == t.max_steps == 4 * size**2
    # The blocked tip is the petal's only link to the goal pocket.
    assert _cell(r, size - 2, c - 2) == "empty" and _cell(t, c + 2, 1) == "empty"


def test_flower_maze_wall_blockade():
    mg = _layout("FlowerMaze-T", blockade="wall")
    assert _cell(mg, *mg.blockade_pos) == "wall"
    assert shortest_path(mg) is not None


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("size", [None, "min"])
def test_every_layout_is_solvable(name, size):
    params = {} if size is None else {"size": 5 if name.startswith("Lava") else 9}
    mg = _layout(name, **params)
    path = shortest_path(mg)
    assert path is not None and 0 < len(path) < mg.max_steps


@pytest.mark.parametrize("train, test", [("LavaCrossing-M", "LavaCrossing-R"), ("FlowerMaze-R", "FlowerMaze-T")])
def test_transfer_route_must_change(train, test):
    """The optimal route of the training layout walks into lava on the transfer layout."""
    env = make_env(test, num_envs=1)
    outs = _run(env, shortest_path(_layout(train)))
    assert outs[-1]["terminated"].item() and outs[-1]["reward"].item() == 0.0
    assert _cell(env.layouts[0], *env.layouts[0].agent_pos) == "lava"


def test_flower_maze_shortest_lengths():
    assert len(shortest_path(_layout("FlowerMaze-R"))) == 11
    assert len(shortest_path(_layout("FlowerMaze-T"))) == 10


# ----------------------------------------------------------------------------- reward rule


@pytest.mark.parametrize("name", NAMES)
def test_reward_on_scripted_shortest_path(name):
    env = make_env(name, num_envs=1, seed=0)
    path = shortest_path(env.layouts[0])
    best = minigrid_planning.optimal_return(env.layouts[0])
    outs = _run(env, path)
    n, n_max = len(path), env.max_steps
    assert all(o["reward"].item() == 0.0 and not o["done"].item() for o in outs[:-1])
    assert outs[-1]["terminated"].item() and outs[-1]["done"].item() and not outs[-1]["truncated"].item()
    assert outs[-1]["reward"].item() == pytest.approx(1 - 0.9 * n / n_max, abs=1e-6)
    assert outs[-1]["step_count"].item() == n
    assert best == pytest.approx(1 - 0.9 * n / n_max)


def test_hand_coded_lava_crossing_path():
    """9x9, opening at (4, 4): east 3, turn south, down 6, turn east, east 3 = 14 actions."""
    path = [FORWARD] * 3 + [RIGHT] + [FORWARD] * 6 + [LEFT] + [FORWARD] * 3
    outs = _run(make_env("LavaCrossing-M"), path)
    assert outs[-1]["terminated"].item()
    assert outs[-1]["reward"].item() == pytest.approx(1 - 0.9 * 14 / 324, abs=1e-6)


def test_lava_terminates_with_zero():
    # From (1, 1) facing east: turn south, walk down into the lava row y=4 at x=1.
    outs = _run(make_env("LavaCrossing-M"), [RIGHT, FORWARD, FORWARD, FORWARD])
    assert [o["terminated"].item() for o in outs] == [False, False, False, True]
    assert all(o["reward"].item() == 0.0 for o in outs)


def test_truncation_at_max_steps():
    outs = _run(make_env("LavaCrossing-R", size=5, max_steps=3), [LEFT, LEFT, LEFT])
    assert [o["truncated"].item() for o in outs] == [False, False, True]
    assert outs[-1]["done"].item() and not outs[-1]["terminated"].item()


# ----------------------------------------------------------------------------- save / restore


def _random_walk(env, td, steps, gen):
    for _ in range(steps):
        td["action"] = torch.randint(0, 3, (env.num_envs,), generator=gen)
        td = env.step_and_maybe_reset(td)[1]
    return td


@pytest.mark.parametrize("name", NAMES)
def test_restore_is_exact(name):
    gen = torch.Generator().manual_seed(0)
    env = make_env(name, num_envs=4, seed=1)
    other = make_env(name, num_envs=4, seed=2)  # a different object restores the same states
    td = env.reset()
    for _ in range(3):
        td = _random_walk(env, td, int(torch.randint(1, 15, (1,), generator=gen)), gen)
        saved = td.clone()
        actions = torch.randint(0, 3, (4,), generator=gen)
        ref = _step(env, saved, actions)["next"]
        _random_walk(env, ref.clone(), 5, gen)  # move away before rewinding
        for target in (env, other):
            restored = target.reset(saved.clone(), set_state=True)
            for key in ("image", "direction", "sim_state", "step_count"):
                assert torch.equal(restored[key], saved[key]), key
            again = _step(target, restored, actions)["next"]
            for key in ("image", "direction", "reward", "terminated", "truncated", "done", "sim_state", "step_count"):
                assert torch.equal(again[key], ref[key]), key
        td = ref


def test_partial_restore_keeps_other_envs_apart():
    env = make_env("FlowerMaze-R", num_envs=3, seed=0)
    td = env.reset()
    saved = td.clone()  # all three at the start
    td = _step(env, td, [FORWARD, RIGHT, LEFT])["next"]
    moved = td.clone()
    assert not torch.equal(moved["sim_state"], saved["sim_state"])
    # Rewind only env 1; envs 0 and 2 keep their moved states. (TorchRL fills the
    # rows that are not reset from the input, so the request holds the current rows.)
    req = moved.clone().set("_reset", torch.tensor([[False], [True], [False]]))
    req["sim_state"][1] = saved["sim_state"][1]
    req["step_count"][1] = saved["step_count"][1]
    out = env.reset(req, set_state=True)
    assert torch.equal(out["sim_state"][1], saved["sim_state"][1])
    assert torch.equal(out["sim_state"][[0, 2]], moved["sim_state"][[0, 2]])
    assert torch.equal(out["image"][[0, 2]], moved["image"][[0, 2]])
    # Different per-env states survive a step independently.
    nxt = _step(env, out, [LEFT, LEFT, LEFT])["next"]
    assert nxt["step_count"].flatten().tolist() == [2, 1, 2]
    assert nxt["direction"].tolist() == [2, 2, 1]


def test_partial_reset_without_set_state():
    env = make_env("LavaCrossing-M", num_envs=2, seed=0)
    start = env.reset()
    td = _step(env, start, [FORWARD, FORWARD])["next"]
    out = env.reset(td.clone().set("_reset", torch.tensor([[True], [False]])))
    assert torch.equal(out["sim_state"][0], start["sim_state"][0])
    assert torch.equal(out["sim_state"][1], td["sim_state"][1])
    # set_state=False ignores any state in the tensordict.
    full = env.reset(td.clone())
    assert torch.equal(full["sim_state"], start["sim_state"])


def test_step_counter_restored_and_override():
    env = make_env("LavaCrossing-R", size=5, num_envs=2)
    td = _step(env, env.reset(), [LEFT, RIGHT])["next"]
    td = _step(env, td, [LEFT, RIGHT])["next"]
    saved = td.clone()
    env.reset()
    out = env.reset(saved.clone(), set_state=True)
    assert out["step_count"].flatten().tolist() == [2, 2]
    assert [mg.step_count for mg in env.layouts] == [2, 2]
    # "step_count" overrides the snapshot's count: one step before the limit truncates.
    near = saved.clone().set("step_count", torch.tensor([[env.max_steps - 1], [0]]))
    out = env.reset(near, set_state=True)
    assert out["sim_state"][:, -1].tolist() == [env.max_steps - 1, 0]
    nxt = _step(env, out, [LEFT, LEFT])["next"]
    assert nxt["truncated"].flatten().tolist() == [True, False]


def test_restore_through_transformed_env():
    env = TransformedEnv(make_env("FlowerMaze-T", num_envs=2, seed=0), RewardSum())
    td = env.reset()
    saved = td.clone()
    _step(env, td, [RIGHT, FORWARD])
    out = env.reset(saved.clone(), set_state=True)
    assert torch.equal(out["sim_state"], saved["sim_state"])


def test_restore_errors():
    env = make_env("LavaCrossing-M", num_envs=2)
    td = env.reset()
    with pytest.raises(KeyError, match="sim_state"):
        env.reset(td.exclude("sim_state"), set_state=True)
    bad = TensorDict({"sim_state": torch.zeros(2, 10, dtype=torch.int64)}, batch_size=[2])
    with pytest.raises(ValueError, match="shape"):
        env.reset(bad, set_state=True)
    with pytest.raises(ValueError, match="different layout size"):
        minigrid_state.restore_sim_state(env.layouts[0], np.zeros(10, dtype=np.int64))
    before = [(mg.agent_pos, mg.agent_dir, mg.step_count) for mg in env.layouts]
    with pytest.raises(ValueError, match=r"0\.\.2 .*\(0, 3\)"):
        _step(env, td, [3, 0])
    assert [(mg.agent_pos, mg.agent_dir, mg.step_count) for mg in env.layouts] == before


def test_seeding_is_deterministic():
    def rollout(seed):
        env = make_env("FlowerMaze-R", num_envs=2, seed=seed)
        torch.manual_seed(0)
        return env.rollout(20, break_when_any_done=False)

    a, b = rollout(3), rollout(3)
    assert torch.equal(a["next", "sim_state"], b["next", "sim_state"])
    assert torch.equal(a["next", "image"], b["next", "image"])


# ----------------------------------------------------------------------------- TorchRL


@pytest.mark.parametrize("name", NAMES)
def test_check_env_specs(name):
    env = make_env(name, num_envs=2, seed=0)
    check_env_specs(env, seed=0)
    assert tuple(env.state_keys) == ("sim_state", "step_count")
    spec = env.full_observation_spec
    assert spec["image"].shape == (2, 7, 7, 3) and spec["image"].dtype == torch.uint8
    assert spec["direction"].dtype == torch.int64 and spec["direction"].shape == (2,)
    assert env.full_action_spec["action"].n == 3 and env.full_action_spec["action"].shape == (2,)
    assert spec["sim_state"].shape == (2, env.sim_state_dim)


def test_collector_smoke_with_auto_reset():
    env = make_env("LavaCrossing-M", num_envs=2, size=5, max_steps=6, seed=0)
    collector = Collector(env, policy=None, frames_per_batch=40, total_frames=80)
    batches = list(collector)
    collector.shutdown()
    assert len(batches) == 2
    batch = batches[-1]
    assert batch.batch_size == (2, 20)
    done = batch["next", "done"].squeeze(-1)
    assert done.any()  # max_steps=6 forces auto-resets
    # After a done, the collector resets that env: its next root step count is 0.
    steps = batch["step_count"].squeeze(-1)
    b, t = torch.nonzero(done[:, :-1], as_tuple=True)
    assert (steps[b, t + 1] == 0).all()
    assert (batch["next", "step_count"].squeeze(-1) == steps + 1).all()


def test_env_pickles_with_its_state():
    """Multi-process collectors pickle envs: no lambdas inside, state survives."""
    env = make_env("LavaCrossing-R", num_envs=2, seed=0)
    nxt = _step(env, env.reset(), [FORWARD, RIGHT])["next"]
    copy = pickle.loads(pickle.dumps(env))
    assert torch.equal(copy.reset(nxt.clone(), set_state=True)["image"], nxt["image"])


def test_render_frames():
    env = make_env("FlowerMaze-R", num_envs=2, size=9)
    frames = env.render(tile_size=8)
    assert frames.shape == (2, 72, 72, 3) and frames.dtype == torch.uint8


# ----------------------------------------------------------------------------- errors


def test_bad_names_and_params():
    with pytest.raises(KeyError, match="LavaCrossing-M"):
        make_env("LavaCrossing-X")
    with pytest.raises(ValueError, match="too small.*5x5"):
        make_env("LavaCrossing-M", size=4)
    with pytest.raises(ValueError, match="too small.*9x9"):
        make_env("FlowerMaze-R", size=7)
    with pytest.raises(ValueError, match="must be odd"):
        make_env("FlowerMaze-T", size=10)
    with pytest.raises(TypeError, match="size must be an int"):
        make_env("LavaCrossing-R", size=9.0)
    with pytest.raises(ValueError, match="Unknown LavaCrossing variant 'X'"):
        make_env("LavaCrossing-M", variant="X")
    with pytest.raises(ValueError, match="Unknown FlowerMaze blockade 'fire'"):
        make_env("FlowerMaze-R", blockade="fire")
    with pytest.raises(ValueError, match=r"Unknown parameter\(s\) \['blockade'\] for LavaCrossing"):
        make_env("LavaCrossing-M", blockade="lava")
    with pytest.raises(ValueError, match="Unknown MiniGrid layout 'Maze'"):
        make_minigrid_maze(layout="Maze", variant="R")
    with pytest.raises(ValueError, match="max_steps"):
        LavaCrossingEnv("M", max_steps=0)
    with pytest.raises(ValueError, match="Unknown FlowerMaze variant 'M'"):
        FlowerMazeEnv("M")


def test_docstring_examples():
    for module in (minigrid_layouts, minigrid_planning, minigrid_state, minigrid_env, minigrid_registry):
        result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
        assert result.failed == 0, module.__name__
