"""The option on the grid cells (evaluate_on's option_map on the MiniGrid mazes) and along the Ant's path (option_paths,
switch_proximity on Ant-Maze), their plots and their place in the transfer report."""
import torch

from torchrl_oirl.experts.waypoint import WaypointPlanner
from torchrl_oirl.modules import make_option_actor_critic
from torchrl_oirl.runs import make_training_env
from torchrl_oirl.runs.oirl import evaluate_on, subtask_landmark
from torchrl_oirl.runs.option_maps import plot_option_maps
from torchrl_oirl.runs.task import TransferTask, cell_stats
from torchrl_oirl.runs.transfer_report import option_usage_table


def test_option_map_counts_every_step_in_its_cell_and_plots(tmp_path):
    torch.manual_seed(0)
    actor, _ = make_option_actor_critic(make_training_env("LavaCrossing-M", 2, num_envs=2, seed=0), 2)
    res = evaluate_on("LavaCrossing-M", actor, 4, seed=0, deterministic=False)
    m = res["option_map"]
    counts = torch.tensor(m["cell_counts"])
    assert counts.shape == (2, 9, 9)
    assert int(counts.sum()) == sum(len(t) for t in res["option_traces"])  # 4 ≤ 8 kept traces: all of them
    assert int(counts[:, 1, 1].sum()) >= 4  # every episode starts in (1, 1)
    assert m["landmark"] == [4, 4] and m["switch_proximity"]["switches"] >= 0
    plot_option_maps(tmp_path / "map.png", {"random": m}, "t")
    assert (tmp_path / "map.png").stat().st_size > 0


def test_subtask_landmarks():
    assert subtask_landmark("LavaCrossing-R") == ((7, 4), (9, 9))
    assert subtask_landmark("FlowerMaze-R") == ((6, 1), (11, 11))
    assert subtask_landmark("FlowerMaze-T") == ((9, 4), (11, 11))
    assert subtask_landmark("Ant") is None


def test_ant_maze_success_and_option_paths(tmp_path):
    from torchrl_oirl.runs.option_maps import plot_option_paths

    torch.manual_seed(0)
    actor, _ = make_option_actor_critic(make_training_env("AntMaze", 2, num_envs=2, seed=0), 2)
    res = evaluate_on("AntMaze", actor, 2, seed=0, deterministic=False)
    assert res["success"] == 0.0  # a random Ant does not walk 18 m of U-maze
    assert 0.0 <= res["progress"] < 0.1  # nor far along it
    assert len(res["progress_episodes"]) == 2 and abs(sum(res["progress_episodes"]) / 2 - res["progress"]) < 1e-12
    assert "option_map" not in res and len(res["option_paths"]) == 2
    for path, trace in zip(res["option_paths"], res["option_traces"]):
        assert len(path["xy"]) == len(path["option"]) == -(-len(trace) // 5)
        assert abs(path["xy"][0][0]) < 0.5 and abs(path["xy"][0][1]) < 0.5  # the start cell is at the origin
    # switch proximity over every episode, against the planner's sub-goals (the U's two corners, 6 m away)
    prox = res["switch_proximity"]
    assert prox["landmarks"] == [[6.0, 0.0], [6.0, 6.0]] and prox["radius"] == 1.5
    assert prox["switches"] == sum(sum(a != b for a, b in zip(t[1:], t[:-1])) for t in res["option_traces"])
    assert prox["uniform_fraction"] == 0.0  # a random Ant stays by the start
    walls = WaypointPlanner("AntMaze").walls()
    assert len(walls) == 25 - 7 and bool((walls[:, 2:] > walls[:, :2]).all())  # the 5x5 U-maze: 7 free cells
    plot_option_paths(tmp_path / "paths.png", {"random": res["option_paths"]}, "t", {"random": prox},
                      {"random": walls.tolist()})
    assert (tmp_path / "paths.png").stat().st_size > 0
    # the transfer report keeps both and writes the sub-goal share into the option usage table
    cell = cell_stats(res)
    assert cell["option_paths"] == res["option_paths"] and cell["switch_proximity"] == prox
    task = TransferTask("AntMaze", ["AntMaze"], values={"oIRL": {"AntMaze": cell}})
    usage = option_usage_table([task], ["AntMaze"])["oIRL"]["AntMaze"]
    assert (f"{prox['near_fraction']:.2f} at sub-goals (0.00 by chance)" in usage) == (prox["switches"] > 0)
    single, _ = make_option_actor_critic(make_training_env("AntMaze", 1, num_envs=2, seed=0), 1)
    single_res = evaluate_on("AntMaze", single, 2, seed=0)
    assert "option_paths" not in single_res and "switch_proximity" not in single_res


def test_maze_eval_metrics_are_the_tasks_success_and_route_progress():
    import mujoco

    from torchrl_oirl.envs.mujoco_base import _state_offset
    from torchrl_oirl.runs.oirl import maze_eval_metrics

    env = make_training_env("AntMaze", 1, num_envs=2, seed=0)
    state = env.reset()["sim_state"].clone()
    at = _state_offset(env.base_env.model, mujoco.mjtState.mjSTATE_QPOS)
    state[0, at:at + 2] = torch.tensor([6.0, 3.0], dtype=torch.float64)  # half-way along the U
    state[1, at:at + 2] = torch.tensor([0.5, 6.0], dtype=torch.float64)  # in the goal cell
    out = maze_eval_metrics(env, state)
    assert out["success"] == 0.5 and abs(out["progress"] - (0.5 + 17.5 / 18) / 2) < 1e-9
