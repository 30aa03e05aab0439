"""The waypoint experts (torchrl_oirl.experts.waypoint): planner routes on the known layouts, the
maze → goal-policy observation mapping, the composed expert on AntMaze / AntPush, its files, success."""
from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch

from torchrl_oirl.data.demos import collect_demonstrations, load_demonstrations, save_demonstrations
from torchrl_oirl.envs import make_env
from torchrl_oirl.envs.ant_maze import PUSH_MAZE, U_MAZE
from torchrl_oirl.envs.mujoco_base import _state_offset
from torchrl_oirl.experts import load_expert
from torchrl_oirl.experts.waypoint import (
    WaypointExpert,
    WaypointPlanner,
    _upside_down,
    evaluate_success,
    grid_route,
    is_waypoint_expert,
    load_waypoint_expert,
    maze_observation_parts,
    progress_fn,
    pure_pursuit,
    route_arc,
    save_waypoint_expert,
    success_fn,
    task_of,
)
from torchrl_oirl.runs import build_policy, make_training_env


def _cell(planner, structure, xy):
    (ri, rj), = [(i, j) for i, row in enumerate(structure) for j, v in enumerate(row) if v == "r"]
    s = planner.maze_scaling
    return int(np.floor(xy[1] / s + 0.5)) + ri, int(np.floor(xy[0] / s + 0.5)) + rj


def _wall_clearance(planner, structure, xy, extra_boxes=()):
    """Distance from ``xy`` to the nearest wall box (and extra boxes: (cx, cy, half))."""
    (ri, rj), = [(i, j) for i, row in enumerate(structure) for j, v in enumerate(row) if v == "r"]
    s = planner.maze_scaling
    boxes = [((j - rj) * s, (i - ri) * s, s / 2) for i, row in enumerate(structure) for j, v in enumerate(row)
             if v == 1] + list(extra_boxes)
    best = np.inf
    for cx, cy, h in boxes:
        dx = max(abs(xy[0] - cx) - h, 0.0)
        dy = max(abs(xy[1] - cy) - h, 0.0)
        best = min(best, float(np.hypot(dx, dy)))
    return best


def _policy(env_name="AntGoal", seed=0):
    env = make_training_env(env_name, 1, num_envs=2, seed=seed)
    torch.manual_seed(seed)
    actor, _, arch = build_policy(env, 1, env_name)
    return actor, arch


# ---------------------------------------------------------------- routes


def test_routes_on_the_default_layouts():
    maze = WaypointPlanner("AntMaze")
    assert maze.routes["route"].tolist() == [[0.0, 0.0], [6.0, 0.0], [6.0, 6.0], [0.0, 6.0]]
    push = WaypointPlanner("AntPush")
    assert push.routes["approach"].tolist() == [[0.0, 0.0], [-8.0, 0.0], [-8.0, 8.0], [8.0, 8.0]]
    assert push.routes["after"].tolist() == [[-8.0, 8.0], [0.0, 8.0], [0.0, 19.0]]
    assert grid_route(PUSH_MAZE, (1, 2), (2, 1), blocked=((2, 2),)) == [(1, 2), (1, 1), (2, 1)]


@pytest.mark.parametrize("name,scaling", [("AntMaze", None), ("AntMaze", 2.0), ("AntPush", None), ("AntPush", 4.0)])
def test_planner_matches_the_env_layout(name, scaling):
    env = make_env(name, num_envs=1, **({"maze_scaling": scaling} if scaling else {}))
    planner = WaypointPlanner.for_env(env)
    assert planner.maze_scaling == env.maze_scaling
    np.testing.assert_allclose(planner.goal, env.goal_center)
    s = env.maze_scaling
    assert planner.lookahead == pytest.approx((2 / 3 if name == "AntMaze" else 3 / 8) * s)
    if name == "AntPush":
        np.testing.assert_allclose(planner.block_start, env._block_start)
    # every route point is at a free cell's centre (or the goal) of the env's own layout
    for route in planner.routes.values():
        for x, y in route.tolist():
            i, j = _cell(planner, env.STRUCTURE, (x, y))
            assert env.STRUCTURE[i][j] != 1
    assert task_of("BigAntPush") == "AntPush" and WaypointPlanner("AmputatedAntMaze").task == "AntMaze"


def test_maze_waypoints_go_around_the_wall():
    planner = WaypointPlanner("AntMaze")
    # start side of the wall (bottom corridor): head for the corner at (6, 0), not for the goal at (0, 6)
    for start in ([0.0, 0.0], [-0.5, 0.8], [2.0, -0.5]):
        w = planner.waypoint(torch.tensor([start], dtype=torch.float64))[0]
        assert w[0] > start[0] + 1.0 and abs(w[1]) < 1.0
    # in the right column: up; in the top corridor: left, into the goal cell
    assert planner.waypoint(torch.tensor([[6.0, 2.0]]))[0].tolist() == pytest.approx([6.0, 4.0])
    assert planner.waypoint(torch.tensor([[3.0, 6.0]]))[0].tolist() == pytest.approx([1.0, 6.0])
    assert planner.waypoint(torch.tensor([[0.5, 6.0]]))[0].tolist() == pytest.approx([0.0, 6.0])  # the end


def _follow(planner, structure, start, *, push=False, speed=0.1, steps=2000, radius=0.75):
    """A point moving at ``speed`` per step towards the planner's waypoint; on Ant-Push it shoves the block
    (a box of half size 0.495·s, sliding in x only) when it touches it. Returns the path, block xs, clearance."""
    p = np.array(start, dtype=np.float64)
    block = None if not push else planner.block_start.copy()
    half = 0.495 * planner.maze_scaling
    path, blocks, clearance = [p.copy()], [], np.inf
    for _ in range(steps):
        w = planner.waypoint(torch.tensor(p[None]), None if block is None else torch.tensor(block[None]))[0].numpy()
        d = w - p
        if np.linalg.norm(d) < 1e-9:
            break
        p = p + speed * d / max(np.linalg.norm(d), speed)
        if block is not None:
            dx, dy = p[0] - block[0], p[1] - block[1]
            if abs(dy) < half + radius and abs(dx) < half + radius:
                assert dx < 0 and abs(dy) < half, f"the follower hit the block from the side/top at {p}, block {block}"
                block[0] = p[0] + half + radius  # pushed right
            blocks.append(block[0])
        boxes = [] if block is None else [(block[0], block[1], half)]
        clearance = min(clearance, _wall_clearance(planner, structure, p, boxes if not push else []))
        path.append(p.copy())
    return np.array(path), np.array(blocks), clearance


def test_a_point_following_the_maze_waypoints_reaches_the_goal_through_the_corners():
    planner = WaypointPlanner("AntMaze")
    env = make_env("AntMaze", num_envs=1)
    path, _, clearance = _follow(planner, U_MAZE, [0.0, 0.0])
    cells = [_cell(planner, U_MAZE, xy) for xy in path]
    visited = [c for k, c in enumerate(cells) if k == 0 or c != cells[k - 1]]
    assert visited == grid_route(U_MAZE, (1, 1), (3, 1))  # (1,1) → corner (1,3) → (3,3) → goal cell (3,1)
    assert clearance > 0.75, clearance  # never within an Ant's reach of a wall
    qpos = np.zeros((1, env.model.nq))
    qpos[0, :2] = path[-1]
    assert env.at_goal(qpos).all()


def test_a_point_following_the_push_waypoints_pushes_the_block_then_reaches_the_goal():
    planner = WaypointPlanner("AntPush")
    env = make_env("AntPush", num_envs=1)
    path, blocks, clearance = _follow(planner, PUSH_MAZE, [0.0, 0.0], push=True)
    assert clearance > 0.75, clearance
    # order: left (−8, 0), up to (−8, 8), the push (block x from 0 to ≥ 6), then up to the goal
    t_left = np.argmax((path[:, 0] < -6.0) & (path[:, 1] < 2.0))
    t_up = np.argmax((path[:, 0] < -6.0) & (path[:, 1] > 6.0))
    t_cleared = np.argmax(blocks >= 6.0) + 1
    t_goal = np.argmax(np.linalg.norm(path - env.goal_center, axis=1) <= env.success_radius)
    assert 0 < t_left < t_up < t_cleared < t_goal, (t_left, t_up, t_cleared, t_goal)
    assert blocks[:t_up].max() == 0.0  # untouched until the Ant is beside it
    assert path[:t_cleared, 1].max() < 12.0  # never past the block's row before it is out of the way


def test_pure_pursuit_batches_and_clamps():
    route = torch.tensor([[0.0, 0.0], [2.0, 0.0]])
    out = pure_pursuit(route, torch.tensor([[[0.0, 1.0], [5.0, 0.0]], [[1.0, -3.0], [-4.0, 0.0]]]), 1.0)
    assert out.shape == (2, 2, 2)
    assert out.tolist() == [[[1.0, 0.0], [2.0, 0.0]], [[2.0, 0.0], [1.0, 0.0]]]


def test_route_arc_is_where_pure_pursuit_starts_from():
    route = torch.tensor([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0]], dtype=torch.float64)
    xy = torch.rand(3, 5, 2, dtype=torch.float64) * 6 - 1
    arc = route_arc(route, xy)
    assert arc.shape == (3, 5) and bool((arc >= 0).all()) and bool((arc <= 8).all())
    # the point 0 m ahead is the projection itself: its own arc is the same
    assert torch.allclose(route_arc(route, pure_pursuit(route, xy, 0.0)), arc)
    assert torch.allclose(route_arc(route, pure_pursuit(route, xy, 1.0)), (arc + 1.0).clamp(max=8.0))


def test_progress_runs_from_start_to_goal_along_the_route():
    maze = WaypointPlanner("AntMaze")
    xy = torch.tensor([[0.0, 0.0], [-1.0, 0.5], [6.0, 0.0], [6.0, 6.0], [3.0, 6.2], [0.0, 6.0]], dtype=torch.float64)
    assert torch.allclose(maze.progress(xy), torch.tensor([0.0, 0.0, 1 / 3, 2 / 3, 5 / 6, 1.0], dtype=torch.float64))
    # along a follower's path: from 0 to the goal, never back; small steps forward where it cuts a corner (its
    # projection moves on to the next leg), on Ant-Push one large one where the block counts as cleared
    for task, structure in (("AntMaze", U_MAZE), ("AntPush", PUSH_MAZE)):
        planner = WaypointPlanner(task)
        path, blocks, _ = _follow(planner, structure, [0.0, 0.0], push=task == "AntPush")
        if task == "AntPush":
            block_xy = torch.tensor(np.stack([blocks, np.full_like(blocks, 8.0)], axis=1))
            prog = planner.progress(torch.tensor(path[1:]), block_xy)
        else:
            prog = planner.progress(torch.tensor(path))
        assert float(prog[0]) < 0.01 and float(prog[-1]) > 0.95
        steps = prog.diff()
        assert float(steps.min()) > -1e-9
        if task == "AntPush":
            cleared = int(planner.cleared(block_xy).double().argmax())
            assert int(steps.argmax()) == cleared - 1 and 0.1 < float(steps.max()) < 0.4
            steps = torch.cat([steps[:cleared - 1], steps[cleared:]])
        assert float(steps.max()) < 0.1
    with pytest.raises(ValueError, match="block's position"):
        WaypointPlanner("AntPush").progress(torch.zeros(1, 2))


def test_point_at_is_the_inverse_of_progress_on_the_route():
    shares = torch.linspace(0.0, 1.0, 41, dtype=torch.float64)
    maze = WaypointPlanner("AntMaze")
    assert torch.allclose(maze.progress(maze.point_at(shares)), shares)
    assert maze.point_at(torch.tensor([-0.5, 1.5], dtype=torch.float64)).tolist() == [[0.0, 0.0], [0.0, 6.0]]
    push = WaypointPlanner("AntPush")
    xy = push.point_at(shares)
    # up to the approach's share (32 of 51 m) on the approach and push, the block still in place; beyond it on the
    # route after the block, which progress follows once the block is cleared
    on_after = shares > 32 / 51
    block = torch.where(on_after.unsqueeze(-1), torch.tensor([16.0, 8.0], dtype=torch.float64),
                        torch.tensor([0.0, 8.0], dtype=torch.float64))
    assert torch.allclose(push.progress(xy, block), shares)
    assert xy[0].tolist() == [0.0, 0.0] and xy[-1].tolist() == push.goal.tolist()


@pytest.mark.parametrize("task,torso,block_dx,expected", [("AntMaze", (6.0, 3.0), 0.0, 0.5),
                                                          ("AntPush", (8.0, 8.0), 0.0, 32 / 51),
                                                          ("AntPush", (0.0, 19.0), 16.0, 1.0)])
def test_progress_fn_reads_the_sim_state(task, torso, block_dx, expected):
    env = make_training_env(task, 1, num_envs=2, seed=0)
    base = env.base_env
    state = env.reset()["sim_state"].clone()
    at = _state_offset(base.model, mujoco.mjtState.mjSTATE_QPOS)
    state[1, at:at + 2] = torch.tensor(torso, dtype=torch.float64)
    if block_dx:
        state[1, at + int(base.model.jnt_qposadr[mujoco.mj_name2id(base.model, mujoco.mjtObj.mjOBJ_JOINT, "block_x")])] = block_dx
    out = progress_fn(env)(state)
    assert out.shape == (2,) and float(out[0]) < 0.01 and abs(float(out[1]) - expected) < 1e-9
    with pytest.raises(TypeError, match="No route for"):
        progress_fn(make_training_env("AntGoal", 1, num_envs=1, seed=0))


# ---------------------------------------------------------------- observation mapping


def _copy_ant_state(src_env, src_state, dst_env, dst_state, goal_xy):
    """``dst_state`` (an AntGoal sim_state) with the Ant's state of ``src_state`` (a maze sim_state: qpos, qvel,
    the controls, which the contact forces depend on, and the solver's warm start) and the goal at ``goal_xy``."""
    out = dst_state.clone()
    ctrl = torch.arange(src_env.model.nu)
    for kind, idx_src, idx_dst in ((mujoco.mjtState.mjSTATE_QPOS, src_env._ant_qpos, dst_env._ant_qpos),
                                   (mujoco.mjtState.mjSTATE_QVEL, src_env._ant_qvel, dst_env._ant_qvel),
                                   (mujoco.mjtState.mjSTATE_WARMSTART, src_env._ant_qvel, dst_env._ant_qvel),
                                   (mujoco.mjtState.mjSTATE_CTRL, ctrl, ctrl)):
        a, b = _state_offset(src_env.model, kind), _state_offset(dst_env.model, kind)
        out[:, b + torch.as_tensor(idx_dst)] = src_state[:, a + torch.as_tensor(idx_src)]
    out[:, dst_env._goal_at:dst_env._goal_at + 2] = goal_xy.double()
    return out


@pytest.mark.parametrize("task", ["AntMaze", "AntPush"])
def test_the_goal_policy_sees_what_antgoal_would_show(task):
    """The composed expert's observation for the locomotion policy, built from the maze's tensordict only,
    is AntGoal's observation of the same Ant with its goal at the waypoint."""
    maze = make_env(task, num_envs=3, seed=0)
    td = maze.reset()
    gen = torch.Generator().manual_seed(0)
    for _ in range(5):
        td = maze.step(td.set("action", torch.rand(3, 8, generator=gen) * 2 - 1))["next"]
    policy, _ = _policy()
    expert = WaypointExpert(WaypointPlanner.for_env(maze), policy)
    goal_obs, waypoint = expert.goal_observation(td["observation"])
    xy, ant, block = maze_observation_parts(td["observation"], task)
    torch.testing.assert_close(xy.double(), torch.as_tensor(maze.torso_xy()), atol=1e-6, rtol=0)
    if task == "AntPush":
        torch.testing.assert_close(block.double(), torch.as_tensor(maze.block_xy(maze._qpos)), atol=1e-6, rtol=0)
    goal_env = make_env("AntGoal", num_envs=3, seed=0)
    state = _copy_ant_state(maze, td["sim_state"], goal_env, goal_env.reset()["sim_state"], waypoint)
    reference = goal_env.reset(td.select("step_count").clone().set("sim_state", state), set_state=True)["observation"]
    torch.testing.assert_close(goal_obs, reference, atol=1e-4, rtol=0)
    torch.testing.assert_close(goal_obs[:, :105], td["observation"][:, 2:107], atol=0, rtol=0)


def test_maze_observation_parts_checks_the_size():
    with pytest.raises(ValueError, match="109 entries"):
        maze_observation_parts(torch.zeros(2, 107), "AntPush")


# ---------------------------------------------------------------- the composed expert


@pytest.mark.parametrize("task", ["AntMaze", "AntPush"])
def test_composed_expert_runs_and_collects_valid_demonstrations(task, tmp_path):
    policy, _ = _policy()
    env = make_training_env(task, 1, num_envs=2, seed=0, max_episode_steps=6)
    expert = WaypointExpert(WaypointPlanner(task), policy)
    td = env.reset()
    for _ in range(4):
        td = expert(td)
        assert env.action_spec.is_in(td["action"]) and torch.isfinite(td["action"]).all()
        assert (td["option"] == 0).all()
        td = env.step(td)["next"]
    data, stats = collect_demonstrations(env, expert, 2)
    assert stats["num_trajectories"] == 2 and data.shape[0] == 12
    assert "waypoint" not in data.keys() and "action_log_prob" not in data.keys()
    assert {"observation", "action", "sim_state"} <= set(data.keys())
    save_demonstrations(tmp_path / "demos", data, env=env, env_name=task, info=stats)
    loaded, meta = load_demonstrations(tmp_path / "demos", env=env, env_name=task)  # validated like the others
    assert torch.equal(loaded["action"], data["action"]) and meta["env"] == task
    # write_waypoint: the waypoint is there for plots
    with_wp = WaypointExpert(WaypointPlanner(task), policy, write_waypoint=True)(env.reset())
    assert with_wp["waypoint"].shape == (2, 2)


def test_composed_expert_file_round_trip(tmp_path):
    policy, arch = _policy()
    for p in policy.parameters():
        p.data.normal_(0, 0.3)
    planner = WaypointPlanner("AntPush", lookahead=2.5)
    path = save_waypoint_expert(tmp_path / "AntPush.pt", policy, env_name="AntPush", goal_env_name="AntGoal",
                                arch=arch, planner=planner, metadata={"seed": 0, "success_rate": 0.5})
    meta_json = path.with_suffix(".json").read_text()
    assert '"success_rate": 0.5' in meta_json and '"kind": "waypoint"' in meta_json
    assert is_waypoint_expert(path)
    env = make_training_env("AntPush", 1, num_envs=2, seed=0)
    loaded, meta = load_waypoint_expert(path, env, env_name="AntPush")
    assert meta["success_rate"] == 0.5 and loaded.planner.config() == planner.config()
    td = env.reset()
    a = WaypointExpert(planner, policy.eval())(td.clone())["action"]
    b = loaded(td.clone())["action"]
    assert torch.equal(a, b)
    with pytest.raises(ValueError, match="not for 'AntMaze'"):
        load_waypoint_expert(path, env_name="AntMaze")
    with pytest.raises(ValueError, match="observations"):
        load_waypoint_expert(path, make_training_env("AntMaze", 1, num_envs=1))
    # the experts' loader (demos, recipes) hands a composed expert file to load_waypoint_expert
    via_store, _ = load_expert(path, env, env_name="AntPush")
    assert isinstance(via_store, WaypointExpert) and torch.equal(via_store(td.clone())["action"], a)
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a file")
    assert not is_waypoint_expert(bad)
    with pytest.raises(ValueError, match="corrupt"):
        load_waypoint_expert(bad)
    assert loaded.action_scale == 1.0 and meta["action_scale"] == 1.0


def test_maze_demonstrations_are_the_experts_successful_episodes(tmp_path, monkeypatch):
    """expert_demonstrations on Ant-Maze / Ant-Push asks the cache for successful episodes only (the env's own
    success), in an entry of their own; elsewhere every episode counts."""
    import torchrl_oirl.runs.oirl as oirl

    policy, arch = _policy()
    path = save_waypoint_expert(tmp_path / "AntMaze.pt", policy, env_name="AntMaze", goal_env_name="AntGoal",
                                arch=arch, planner=WaypointPlanner("AntMaze"))
    seen = {}

    def fake_cache(cache_dir, *, env, success=None, **kw):
        seen[kw["env_name"]] = success
        return "demos", {}

    monkeypatch.setattr(oirl, "cached_demonstrations", fake_cache)
    oirl.expert_demonstrations("AntMaze", str(path), 2, 0, cache_dir=tmp_path / "c")
    oirl.expert_demonstrations("LavaCrossing-M", "LavaCrossing-M", 2, 0, cache_dir=tmp_path / "c")
    assert seen["LavaCrossing-M"] is None and callable(seen["AntMaze"])
    env = make_training_env("AntMaze", 1, num_envs=1, seed=0)
    state = env.reset()["sim_state"].clone()
    assert not seen["AntMaze"](state).item()
    at = _state_offset(env.base_env.model, mujoco.mjtState.mjSTATE_QPOS)
    state[0, at:at + 2] = torch.tensor((0.5, 6.2), dtype=torch.float64)  # the torso in the goal cell
    assert seen["AntMaze"](state).item()
    from torchrl_oirl.data.demos import demo_cache_entry

    assert demo_cache_entry("c", "AntMaze", "x", 50, 0, successful=True).name.endswith("-successful")


def test_the_composed_experts_gain_scales_its_actions_and_survives_its_file(tmp_path):
    policy, arch = _policy()
    for p in policy.parameters():
        p.data.normal_(0, 0.3)
    planner = WaypointPlanner("AntMaze")
    env = make_training_env("AntMaze", 1, num_envs=2, seed=0)
    td = env.reset()
    plain = WaypointExpert(planner, policy.eval())(td.clone())
    gentle = WaypointExpert(planner, policy, action_scale=0.8)(td.clone())
    assert torch.equal(gentle["action"], 0.8 * plain["action"]) and env.action_spec.is_in(gentle["action"])
    path = save_waypoint_expert(tmp_path / "AntMaze.pt", policy, env_name="AntMaze", goal_env_name="AntGoal",
                                arch=arch, planner=planner, action_scale=0.8)
    loaded, meta = load_waypoint_expert(path, env)
    assert loaded.action_scale == 0.8 and meta["action_scale"] == 0.8
    assert torch.equal(loaded(td.clone())["action"], gentle["action"])
    for bad in (0.0, 1.5, -0.3, True, "0.8"):
        with pytest.raises(ValueError, match=r"action_scale must be a number in \(0, 1\]"):
            WaypointExpert(planner, policy, action_scale=bad)
    blob = torch.load(path, weights_only=True)
    blob["action_scale"] = 2.0
    torch.save(blob, tmp_path / "tampered.pt")
    with pytest.raises(ValueError, match="tampered.pt: action_scale must be"):
        load_waypoint_expert(tmp_path / "tampered.pt")


# ---------------------------------------------------------------- success


@pytest.mark.parametrize("task,inside", [("AntMaze", (0.5, 6.2)), ("AntPush", (0.0, 16.0))])
def test_success_is_the_envs_own(task, inside):
    env = make_training_env(task, 1, num_envs=2, seed=0)
    base = env.base_env
    td = env.reset()
    judge = success_fn(env)
    assert not judge(td["sim_state"]).any()
    state = td["sim_state"].clone()
    at = _state_offset(base.model, mujoco.mjtState.mjSTATE_QPOS)
    state[1, at:at + 2] = torch.tensor(inside, dtype=torch.float64)
    assert judge(state).tolist() == [False, True]
    out = env.step(env.reset(td.clone().set("sim_state", state), set_state=True).set("action", torch.zeros(2, 8)))
    assert out["next", "reward"].squeeze(-1).tolist() == [0.0, 1.0]  # the env pays its goal reward there


def test_evaluate_success_counts_episodes():
    policy, _ = _policy()
    env = make_training_env("AntMaze", 1, num_envs=2, seed=0, max_episode_steps=5)
    res = evaluate_success(env, WaypointExpert(WaypointPlanner("AntMaze"), policy), 3)
    assert res["success"].shape == (3,) and res["success_rate"] == 0.0
    assert res["lengths"].tolist() == [5, 5, 5]
    assert res["endings"] == {"success": 0, "fell": 0, "too_high": 0, "timed_out_upside_down": 0, "timed_out": 3}
    assert res["progress"].shape == (3,) and 0.0 <= res["progress_mean"] < 0.05  # 5 steps from the start
    goal = make_training_env("AntGoal", 1, num_envs=2, seed=0, max_episode_steps=5)
    assert evaluate_success(goal, policy, 2)["success"].tolist() == [False, False]
    # the torso starts at z ≈ 0.75: above a (0.2, 0.5) healthy range the episode ends "too_high", below (0.9, 2) "fell"
    for z_range, ending in (((0.2, 0.5), "too_high"), ((0.9, 2.0), "fell")):
        env = make_training_env("AntGoal", 1, num_envs=2, seed=0, healthy_z_range=z_range)
        endings = evaluate_success(env, policy, 2)["endings"]
        assert endings[ending] == 2 and sum(endings.values()) == 2, (z_range, endings)


def test_an_upside_down_torso_is_told_from_an_upright_one():
    """evaluate_success's 'timed_out_upside_down' ending: the torso quaternion turned 180° about x (or y) points
    its z-axis down, a 60° tilt does not."""
    env = make_training_env("AntMaze", 1, num_envs=4, seed=0)
    base = env.base_env
    while getattr(base, "base_env", None) not in (None, base):
        base = base.base_env
    state = env.reset()["sim_state"].clone()
    at = _state_offset(base.model, mujoco.mjtState.mjSTATE_QPOS)
    c, s = np.cos(np.pi / 6), np.sin(np.pi / 6)  # half-angles: 60° about x
    for row, quat in enumerate([(1, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0), (c, s, 0, 0)]):
        state[row, at + 3:at + 7] = torch.tensor(quat, dtype=torch.float64)
    assert _upside_down(base, state).tolist() == [False, True, True, False]
