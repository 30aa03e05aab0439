"""``benchmarks/reward_along_route.py``: the learned reward binned by route progress on Ant-Maze / Ant-Push."""
import math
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


def test_position_split_separates_what_the_torso_position_pays_from_the_rest():
    planner = WaypointPlanner("AntMaze")
    edges = torch.linspace(0.0, 1.0, 4, dtype=torch.float64)  # 3 bins: midpoints 1/6, 1/2, 5/6 of the U
    obs = torch.zeros(4, 107, dtype=torch.float64)
    obs[:, 5] = torch.tensor([1.0, 2.0, 3.0, 10.0])  # "the rest": one entry of the Ant's own state
    progress = torch.tensor([0.1, 0.1, 0.5, 0.9], dtype=torch.float64)  # bins 0, 0, 1, 2
    obs[:, :2] = planner.point_at(progress)

    def score(o):  # pays the torso's y (0 on the first leg, 6 on the last) plus the Ant's entry, two heads
        return torch.stack([o[:, 1] + o[:, 5], 2 * o[:, 5]], -1)

    out = reward_along_route.position_split(score, obs, progress, planner, edges)
    ys = planner.point_at((edges[1:] + edges[:-1]) / 2)[:, 1]  # 0, 3, 6
    by_position = torch.tensor(out["g_by_position"], dtype=torch.float64)
    assert torch.allclose(by_position, torch.stack([ys + 4.0, torch.full_like(ys, 8.0)], -1))  # the rest's mean: 4
    by_rest = torch.tensor(out["g_by_rest"], dtype=torch.float64)  # per bin: the points' mean y (3) + its rest
    assert torch.allclose(by_rest, torch.tensor([[3.0 + 1.5, 3.0], [3.0 + 3.0, 6.0], [3.0 + 10.0, 20.0]],
                                                dtype=torch.float64))
    assert obs[:, 1].tolist() == planner.point_at(progress)[:, 1].tolist()  # the caller's states are left as they were
    assert reward_along_route.spread(out["g_by_position"]) == pytest.approx([6.0, 0.0])  # the torso's y: 0 to 6
    assert reward_along_route.spread([None, [1.0], [4.0]]) == [3.0] and reward_along_route.spread([None]) is None


def test_occupancy_log_ratio_compares_shares_and_skips_bins_one_side_never_visits():
    ratio = reward_along_route.occupancy_log_ratio([10, 30, 0, 60], [50, 25, 5, 20])  # shares .1/.3/0/.6, .5/.25/.05/.2
    assert ratio[0] == pytest.approx(math.log(0.1 / 0.5)) and ratio[3] == pytest.approx(math.log(0.6 / 0.2))
    assert ratio[2] is None and ratio[1] == pytest.approx(math.log(0.3 / 0.25))


def test_smoothed_occupancy_log_ratio_counts_the_bins_only_the_expert_visits():
    expert, learner = [10, 30, 0, 60], [50, 50, 0, 0]  # the learner never gets past bin 1; nobody is in bin 2
    ratio = reward_along_route.occupancy_log_ratio(expert, learner, pseudo_count=1.0)
    assert ratio[2] is None  # the expert never there: no ratio, smoothed or not
    assert ratio[0] == pytest.approx(math.log((11 / 104) / (51 / 104)))
    assert ratio[3] == pytest.approx(math.log((61 / 104) / (1 / 104)))  # only the expert's: the highest ratio
    assert ratio[3] > ratio[1] > ratio[0]
    assert reward_along_route.occupancy_log_ratio(expert, learner)[3] is None  # unsmoothed: left out
    with pytest.raises(ValueError, match="pseudo_count"):
        reward_along_route.occupancy_log_ratio(expert, learner, pseudo_count=-1.0)


def test_frontier_and_lowest_bin():
    assert reward_along_route.frontier_bin([50, 30, 19, 1, 0, 0]) == 3  # 1 of 100 states: at the 1 % bar, counts
    assert reward_along_route.frontier_bin([500, 300, 199, 1, 0]) == 2  # 1 of 1000 is a stray state, not the rule
    assert reward_along_route.frontier_bin([0, 0]) is None
    assert reward_along_route.lowest_bin([None, [2.0, 0.0], [1.0, 3.0], None]) == [2, 1]
    assert reward_along_route.lowest_bin([3.0, None, 1.0]) == [2] and reward_along_route.lowest_bin([None]) == [None]


def test_rank_correlation_per_head_over_the_bins_both_have():
    ratio = [-1.0, 0.0, None, 1.0, 2.0]
    g = [[0.0, 5.0], [1.0, 4.0], [9.0, 9.0], [2.0, 3.0], None]  # bin 2 has no ratio, bin 4 no g: 3 bins count
    assert reward_along_route.rank_correlation(ratio, g) == [1.0, -1.0]  # head 0 rises with the ratio, head 1 falls
    assert reward_along_route.rank_correlation(ratio, [1.0, 2.0, None, 0.5, 3.0]) == [0.4]  # plain numbers: one head
    assert reward_along_route.rank_correlation([1.0, 2.0, None], [[1.0], [2.0], [3.0]]) == [None]  # under 3 bins
    assert reward_along_route.rank_correlation([None], [None]) == [None]
    assert reward_along_route.rank_correlation([1.0, 2.0, 3.0], [5.0, 5.0, 5.0]) == [None]  # no variation
    ties = reward_along_route.ranks(torch.tensor([3.0, 1.0, 3.0, 2.0]))
    assert ties.tolist() == [2.5, 0.0, 2.5, 1.0]  # tied values share their mean rank, as Spearman's takes them


def test_block_at_start_moves_only_the_block_of_a_copy():
    planner = WaypointPlanner("AntPush")
    obs = torch.arange(2 * 109, dtype=torch.float64).reshape(2, 109)
    moved = reward_along_route.block_at_start(obs, planner)
    assert moved[:, -2:].tolist() == [planner.block_start.tolist()] * 2
    assert torch.equal(moved[:, :-2], obs[:, :-2]) and obs[0, -1] == 108.0  # the rest, and the caller's states, kept


def test_bad_arguments_are_refused_before_any_work(tmp_path):
    with pytest.raises(SystemExit, match="is not an oIRL/AIRL run of the plan on Ant-Maze / Ant-Push; those are: hier"):
        reward_along_route.main(["--run", "gait-AIRL-Ant-s0-f1024000", "--run-dir", str(tmp_path)])
    key = "hierarchical-AIRL-AntMaze-fixed_horizon-bound0.5-s0-f1024000"
    (tmp_path / key / "checkpoints").mkdir(parents=True)
    (tmp_path / key / "checkpoints" / "latest.pt").write_bytes(b"")
    with pytest.raises(SystemExit, match="--bins and --episodes must be positive"):
        reward_along_route.main(["--run", key, "--run-dir", str(tmp_path), "--bins", "0"])
