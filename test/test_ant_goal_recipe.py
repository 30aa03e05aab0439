"""recipes/train_goal_ant.py at a toy budget: trains, exports a loadable locomotion expert and the composed
waypoint experts (with command, seed, commit, success rate), resumes, and evaluates an exported policy."""
from __future__ import annotations

import json

import pytest
import torch
from helpers import load_recipe
from torchrl.envs.utils import ExplorationType, set_exploration_type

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
    assert 0.0 <= row["progress_mean"] < 0.05  # 8 steps from the start
    assert len(row["progress_episodes"]) == 2 and sum(row["progress_episodes"]) / 2 == pytest.approx(
        row["progress_mean"], abs=0.01)  # each episode's, to the hundredth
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


def test_select_from_chooses_the_policy_whose_worst_task_is_best(smoke_run, tmp_path, monkeypatch):
    """--select-from: every candidate (and --goal-policy) is composed and evaluated at the selection seed, not the
    final evaluation's; the best lowest-task success wins (the latest on a tie), and only it is evaluated at the
    final seed and exported; the record lists every candidate's figures."""
    d, _, _ = smoke_run
    recipe = load_recipe("train_goal_ant")
    env = make_training_env("AntGoal", 1, num_envs=1)
    actor, _ = load_expert(d / "AntGoal.pt", env, env_name="AntGoal")
    arch = torch.load(d / "AntGoal.pt", map_location="cpu", weights_only=True)["arch"]
    from torchrl_oirl.experts import save_expert

    paths = [save_expert(tmp_path / f"frames_{n}.pt", actor, env_name="AntGoal", arch=arch, metadata={"frames": n})
             for n in (100, 200, 300)]
    # success per candidate (by its frames) and task at the selection seed: the worst tasks 0.5, 0.7, 0.7, 0.6
    table = {100: (0.9, 0.5), 200: (0.7, 0.8), 300: (0.7, 0.9), 512: (0.6, 1.0)}
    real, seen = recipe.evaluate_composed, []

    def fake(cfg, actor, arch, locomotion):
        seen.append((locomotion.get("frames"), cfg.seed, cfg.composed_episodes, cfg.export_composed))
        if cfg.seed != 500:  # the final evaluation: the real one
            return real(cfg, actor, arch, locomotion)
        return {f"{t}": {"success_rate": x} for t, x in zip(cfg.evaluate_composed, table[locomotion["frames"]])}

    monkeypatch.setattr(recipe, "evaluate_composed", fake)
    out = recipe.main(["--preset", "smoke", "--run-dir", str(tmp_path / "eval"), "--goal-policy", str(d / "AntGoal.pt"),
                       "--select-from", *map(str, paths), "--select-episodes", "3",
                       "--export-composed", str(tmp_path / "experts")])
    chosen = str(paths[2])  # 200 and 300 tie at 0.7: the later
    assert out["selection"]["chosen"] == chosen and out["goal_policy"] == chosen
    assert out["selection"]["seed"] == 500 and out["selection"]["episodes"] == 3
    assert [(c["frames"], c["success"]) for c in out["selection"]["candidates"]] == [
        (n, dict(zip(("AntMaze", "AntPush"), table[n]))) for n in (100, 200, 300, 512)]
    assert seen == [(n, 500, 3, "") for n in (100, 200, 300, 512)] + [(300, 0, 2, str(tmp_path / "experts"))]
    assert out["locomotion"]["frames"] == 300
    assert json.loads((tmp_path / "experts" / "AntMaze.json").read_text())["locomotion"]["frames"] == 300


def test_action_scales_choose_the_gain_of_the_chosen_policy(smoke_run, tmp_path, monkeypatch):
    """--action-scales: the policy is chosen at the first gain, then composed with each other gain on the same
    selection episodes; the gain with the best lowest-task success wins (the first listed on a tie), and the
    final evaluation and the exported experts use it (their actions are the skill's times the gain)."""
    d, _, _ = smoke_run
    recipe = load_recipe("train_goal_ant")
    table = {1.0: (0.5, 0.9), 0.9: (0.7, 0.8), 0.8: (0.9, 0.7), 0.7: (0.6, 0.6)}  # 0.9 and 0.8 tie at 0.7
    real, seen = recipe.evaluate_composed, []

    def fake(cfg, actor, arch, locomotion):
        seen.append((cfg.action_scales, cfg.seed))
        if cfg.seed != 500:
            return real(cfg, actor, arch, locomotion)
        return {t: {"success_rate": x} for t, x in zip(cfg.evaluate_composed, table[cfg.action_scales[0]])}

    monkeypatch.setattr(recipe, "evaluate_composed", fake)
    out = recipe.main(["--preset", "smoke", "--run-dir", str(tmp_path / "eval"), "--goal-policy", str(d / "AntGoal.pt"),
                       "--action-scales", "1.0", "0.9", "0.8", "0.7", "--export-composed", str(tmp_path / "experts")])
    assert out["selection"]["action_scale"] == 0.9 and out["selection"]["chosen"] == str(d / "AntGoal.pt")
    assert [c["action_scale"] for c in out["selection"]["candidates"]] == [1.0, 0.9, 0.8, 0.7]
    assert seen == [((s,), 500) for s in (1.0, 0.9, 0.8, 0.7)] + [((0.9,), 0)]
    assert {row["action_scale"] for row in out["composed"].values()} == {0.9}
    env = make_training_env("AntMaze", 1, num_envs=2, seed=0)
    expert, meta = load_waypoint_expert(tmp_path / "experts" / "AntMaze.pt", env)
    assert expert.action_scale == 0.9 and meta["action_scale"] == 0.9
    td = env.reset()
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        scaled = expert(td.clone())["action"]
        expert.action_scale = 1.0
        plain = expert(td.clone())["action"]
    torch.testing.assert_close(scaled, 0.9 * plain)


@pytest.mark.parametrize("argv,match", [(["--body", "TinyAnt"], "body"),
                                        (["--action-scales", "1.2"], "action_scale must be a number in (0, 1]"),
                                        (["--action-scales", "1.0", "0.8"], "several action_scales"),
                                        (["--action-scales", "0.8", "0.8", "--goal-policy", "a.pt",
                                          "--evaluate-composed", "AntMaze"], "lists a gain twice"),
                                        (["--evaluate-composed", "AntFly"], "evaluate_composed"),
                                        (["--export-composed", "x"], "evaluate-composed"),
                                        (["--goal-distance", "3", "1"], "goal_distance"),
                                        (["--select-from", "a.pt"], "select_from chooses a goal policy"),
                                        (["--preset", "smoke", "--select-from", "nope.pt"],
                                         "select_from: no such file(s) ['nope.pt']")])
def test_bad_flags_are_usage_errors(argv, match, capsys):
    with pytest.raises(SystemExit):
        load_recipe("train_goal_ant").main(argv)
    assert match in capsys.readouterr().err
