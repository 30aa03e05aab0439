"""recipes/train_goal_ant.py at a toy budget: trains, exports a loadable locomotion expert and the composed
waypoint experts (with command, seed, commit, success rate), resumes, and evaluates an exported policy."""
from __future__ import annotations

import json

import pytest
import torch
from helpers import load_recipe

from torchrl_oirl.experts import load_expert
from torchrl_oirl.experts.waypoint import WaypointExpert, load_waypoint_expert
from torchrl_oirl.runs import make_training_env
from torchrl_oirl.trainers import load_checkpoint

pytestmark = pytest.mark.recipe


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("goal_ant")
    argv = ["--preset", "smoke", "--run-dir", str(d / "run"), "--export", str(d / "AntGoal.pt"),
            "--export-composed", str(d / "experts")]
    return d, argv, load_recipe("train_goal_ant").main(argv)


def test_trains_and_exports_a_loadable_locomotion_expert(smoke_run):
    d, _, result = smoke_run
    assert result["frames"] == 512 and result["env"] == "AntGoal" and result["episodes"] == 2
    assert 0.0 <= result["success_rate"] <= 1.0 and result["steps_per_s"] > 0
    state = load_checkpoint(d / "run" / "checkpoints" / "latest.pt")
    assert state["frames"] == 512
    meta = json.loads((d / "AntGoal.json").read_text())
    assert meta["command"].startswith("python ") and meta["seed"] == 0 and meta["commit"]
    assert meta["success_rate"] == result["success_rate"] and meta["env_params"]["max_episode_steps"] == 32
    env = make_training_env("AntGoal", 1, num_envs=2, seed=0)
    actor, loaded_meta = load_expert(d / "AntGoal.pt", env, env_name="AntGoal")
    assert loaded_meta["final_return_mean"] == pytest.approx(result["final_return_mean"])
    assert actor(env.reset())["action"].shape == (2, 8)
    assert json.loads((d / "run" / "results.json").read_text())["composed"].keys() == {"AntMaze", "AntPush"}


@pytest.mark.parametrize("task", ["AntMaze", "AntPush"])
def test_exports_the_composed_experts(smoke_run, task):
    d, _, result = smoke_run
    row = result["composed"][task]
    assert row["episodes"] == 2 and row["success_rate"] == 0.0 and row["length_mean"] == 8
    meta = json.loads((d / "experts" / f"{task}.json").read_text())
    for key in ("command", "seed", "commit", "success_rate", "episodes"):
        assert key in meta, key
    assert meta["env"] == task and meta["kind"] == "waypoint" and meta["goal_env"] == "AntGoal"
    assert meta["locomotion"]["frames"] == 512
    env = make_training_env(task, 1, num_envs=2, seed=0)
    expert, loaded = load_waypoint_expert(d / "experts" / f"{task}.pt", env, env_name=task)
    assert isinstance(expert, WaypointExpert) and loaded["success_rate"] == row["success_rate"]
    td = expert(env.reset())
    assert env.action_spec.is_in(td["action"])


def test_rerun_resumes_and_goal_policy_skips_training(smoke_run, tmp_path):
    d, argv, result = smoke_run
    recipe = load_recipe("train_goal_ant")
    again = recipe.main(argv[:-2] + ["--evaluate-composed", "AntMaze"])  # complete: only re-evaluates
    assert again["frames"] == 512 and again["success_rate"] == result["success_rate"]
    assert again["composed"]["AntMaze"]["success_rate"] == result["composed"]["AntMaze"]["success_rate"]
    out = recipe.main(["--preset", "smoke", "--run-dir", str(tmp_path / "eval"), "--goal-policy", str(d / "AntGoal.pt"),
                       "--evaluate-composed", "AntPush", "--export-composed", str(tmp_path / "experts")])
    assert "frames" not in out and out["locomotion"]["frames"] == 512
    assert not (tmp_path / "eval" / "checkpoints").exists()  # nothing trained
    assert (tmp_path / "experts" / "AntPush.pt").is_file()


def test_other_bodies(tmp_path):
    out = load_recipe("train_goal_ant").main(
        ["--preset", "smoke", "--body", "AmputatedAnt", "--total-frames", "256", "--run-dir", str(tmp_path / "run"),
         "--evaluate-composed", "AntMaze", "--export-composed", str(tmp_path)])
    assert out["env"] == "AmputatedAntGoal" and set(out["composed"]) == {"AmputatedAntMaze"}
    meta = json.loads((tmp_path / "AmputatedAntMaze.json").read_text())
    assert meta["goal_env"] == "AmputatedAntGoal" and meta["body"] == "AmputatedAnt"
    env = make_training_env("AmputatedAntMaze", 1, num_envs=1, seed=0)
    expert, _ = load_waypoint_expert(tmp_path / "AmputatedAntMaze.pt", env)
    with torch.no_grad():
        assert expert(env.reset())["action"].shape == (1, 8)


@pytest.mark.parametrize("argv,match", [(["--body", "TinyAnt"], "body"),
                                        (["--evaluate-composed", "AntFly"], "evaluate_composed"),
                                        (["--export-composed", "x"], "evaluate-composed"),
                                        (["--goal-distance", "3", "1"], "goal_distance")])
def test_bad_flags_are_usage_errors(argv, match, capsys):
    with pytest.raises(SystemExit):
        load_recipe("train_goal_ant").main(argv)
    assert match in capsys.readouterr().err
