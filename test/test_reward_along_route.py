"""``benchmarks/reward_along_route.py``: the learned reward binned by route progress on Ant-Maze / Ant-Push."""
import sys
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
reward_along_route = pytest.importorskip("reward_along_route")

from torchrl_oirl.experts.waypoint import WaypointPlanner  # noqa: E402


def test_binned_counts_and_means_per_bin_with_empty_bins_none():
    edges = torch.linspace(0.0, 1.0, 5, dtype=torch.float64)
    progress = torch.tensor([0.0, 0.05, 0.5, 1.0, 1.2], dtype=torch.float64)  # 1.2: clamped into the last bin
    g = torch.tensor([[1.0, 10.0], [3.0, 30.0], [5.0, 50.0], [7.0, 70.0], [9.0, 90.0]])
    out = reward_along_route.binned(progress, {"g": g, "h": g[:, 0]}, edges)
    assert out["count"] == [2, 0, 1, 2]
    assert out["g"] == [[2.0, 20.0], None, [5.0, 50.0], [8.0, 80.0]]
    assert out["h"] == [2.0, None, 5.0, 8.0]


def test_route_progress_reads_the_torso_and_the_block_from_observations():
    maze = torch.zeros(2, 107)
    maze[1, :2] = torch.tensor([6.0, 3.0])
    assert reward_along_route.route_progress(maze, "AntMaze", WaypointPlanner("AntMaze")).tolist() == [0.0, 0.5]
    push = torch.zeros(1, 109)
    push[0, :2], push[0, -2:] = torch.tensor([0.0, 19.0]), torch.tensor([16.0, 8.0])  # the block pushed aside
    assert reward_along_route.route_progress(push, "AntPush", WaypointPlanner("AntPush")).tolist() == [1.0]


def test_bad_arguments_are_refused_before_any_work(tmp_path):
    with pytest.raises(SystemExit, match="is not an oIRL/AIRL run of the plan on Ant-Maze / Ant-Push; those are: hier"):
        reward_along_route.main(["--run", "gait-AIRL-Ant-s0-f1024000", "--run-dir", str(tmp_path)])
    key = "hierarchical-AIRL-AntMaze-fixed_horizon-bound0.5-s0-f1024000"
    (tmp_path / key / "checkpoints").mkdir(parents=True)
    (tmp_path / key / "checkpoints" / "latest.pt").write_bytes(b"")
    with pytest.raises(SystemExit, match="--bins and --episodes must be positive"):
        reward_along_route.main(["--run", key, "--run-dir", str(tmp_path), "--bins", "0"])
