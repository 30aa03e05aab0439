"""Tiny-budget end-to-end runs of every recipe (one 2048-step batch per training), resume, W&B offline.

The recipes run in-process (``main(argv)``) with ``--progress false``; everything is written
under pytest's tmp dirs and the demonstration cache is a tmp dir too (``TORCHRL_OIRL_CACHE``),
shared by the module so each expert's demonstrations are collected once. Episodes are cut to
``EPISODE`` steps here (the registry defaults ``max_episode_steps`` of the MuJoCo envs and
``max_steps`` of the MiniGrid mazes, for this module only): the recipes' code paths are the
same, but an evaluation episode of an untrained policy takes a fraction of the 1000 (MuJoCo),
500 (Ant mazes) or 4·size² (MiniGrid) steps of the real envs.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from helpers import load_recipe

from torchrl_oirl.envs.registry import _REGISTRY
from torchrl_oirl.experts import save_expert
from torchrl_oirl.runs import build_policy, make_training_env
from torchrl_oirl.runs.curves import mean_curve
from torchrl_oirl.trainers import load_checkpoint

pytestmark = pytest.mark.recipe

ROOT = Path(__file__).resolve().parents[1]
FAST = ["--progress", "false", "--num-demos", "1", "--eval-episodes", "1"]
EPISODE = 64


_recipe = load_recipe


@pytest.fixture(scope="module", autouse=True)
def _cache(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setenv("TORCHRL_OIRL_CACHE", str(tmp_path_factory.mktemp("cache")))
    mp.setenv("WANDB_MODE", "offline")
    mp.setenv("WANDB_SILENT", "true")
    mp.delenv("WANDB_SWEEP_ID", raising=False)
    for entry in _REGISTRY.values():
        if entry.family == "mujoco" and not entry.name.startswith("dmc-"):
            mp.setitem(entry.defaults, "max_episode_steps", EPISODE)
        elif entry.family == "minigrid":
            mp.setitem(entry.defaults, "max_steps", EPISODE)
    yield
    mp.undo()


@pytest.fixture(scope="module")
def ant_expert(tmp_path_factory):
    """An Ant 'expert' from train_expert.py with one 2048-step batch (the recipe's own export path)."""
    d = tmp_path_factory.mktemp("ant_expert")
    result = _recipe("train_expert").main(["--env", "Ant", "--total-frames", "2048", "--run-dir", str(d / "run"),
                                           "--eval-episodes", "1", "--eval-every", "0", "--export", str(d / "Ant.pt")])
    return d, result


def _check_common_outputs(root: Path, table_file: str = "transfer_table.txt"):
    result = json.loads((root / "results.json").read_text())
    assert result["command"].startswith("python ") and result["commit"] and result["config"]
    assert json.loads((root / "config.json").read_text()) == result["config"]
    text = (root / table_file).read_text()
    assert text.startswith(result["table"].strip())  # the table first, then the option-usage / reward-transfer ones
    if result.get("option_usage_table"):
        assert result["option_usage_table"] in text and "switches per episode" in text
    for png in root.glob("*.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    return result


def _check_training_run(run_dir: Path, frames: int = 2048):
    state = load_checkpoint(run_dir / "checkpoints" / "latest.pt")
    assert state["frames"] == frames
    csvs = {p.relative_to(run_dir).as_posix() for p in run_dir.rglob("*.csv")}
    assert any(c.endswith("train/loss_objective.csv") for c in csvs), csvs
    assert any(c.endswith("eval/return_mean.csv") for c in csvs)
    return state, csvs


def test_train_expert(ant_expert):
    d, result = ant_expert
    assert result["frames"] == 2048 and result["env"] == "Ant"
    meta = json.loads((d / "Ant.json").read_text())
    assert meta["command"].startswith("python ") and meta["seed"] == 0 and meta["commit"]
    assert meta["final_return_mean"] == pytest.approx(result["final_return_mean"])
    assert (d / "run" / "checkpoints" / "latest.pt").is_file() and (d / "run" / "results.json").is_file()
    assert (d / "Ant.pt").stat().st_size < 200_000


def test_oirl_ant(ant_expert, tmp_path, capsys):
    d, _ = ant_expert
    root = tmp_path / "ant"
    res = _recipe("oirl_ant").main(["--preset", "smoke", "--expert", str(d / "Ant.pt"), "--run-dir", str(root),
                                    "--options", "2", "--targets", "AmputatedAnt", *FAST])
    out = capsys.readouterr().out
    assert "oIRL (K=2, depth 1)" in out and "Expert (source policy)" in out and "AmputatedAnt" in out
    assert set(res["direct_transfer"]) == {"oIRL (K=2, depth 1)", "Expert (source policy)"}
    assert set(res["direct_transfer"]["oIRL (K=2, depth 1)"]) == {"Ant", "AmputatedAnt"}
    assert "switches per episode" in res["option_usage_table"] and "sub-goals" not in res["option_usage_table"]
    _check_common_outputs(root)
    _check_training_run(root / "K2-depth1")
    assert {p.name for p in root.glob("*.png")} >= {"transfer.png", "learning_curves.png", "option_usage.png"}


def test_oirl_locomotion(ant_expert, tmp_path, capsys):
    d, _ = ant_expert
    root = tmp_path / "loco"
    mod = _recipe("oirl_locomotion")
    res = mod.main(["--preset", "smoke", "--envs", "Ant", "--expert", str(d / "Ant.pt"), "--run-dir", str(root),
                    "--options", "1", *FAST])
    out = capsys.readouterr().out
    assert "AIRL (K=1, depth 0)" in out and "Final deterministic return" in out
    _check_common_outputs(root, "final_table.txt")
    _check_training_run(root / "Ant" / "K1-depth0" / "s0")
    method = res["envs"]["Ant"]["methods"]["AIRL (K=1, depth 0)"]
    assert set(method["final_return_per_seed"]) == {0}
    assert method["curve"]["runs"] == 1 and method["curve"]["frames"] == [2048.0]
    assert res["envs"]["Ant"]["expert_eval"]["episodes"] == 1
    assert (root / "learning_curves.png").is_file() and (root / "final_table.csv").is_file()


def test_mean_curve_over_seeds():
    h1 = [{"frames": 0, "r": 0.0}, {"frames": 10, "r": 1.0}, {"frames": 20, "x": 5}, {"frames": 30, "r": 3.0}]
    h2 = [{"frames": 5, "r": 2.0}, {"frames": 25, "r": 2.0}]
    c = mean_curve([h1, h2, [{"frames": 1}]], "r")
    assert c["runs"] == 2 and c["frames"] == [5.0, 10.0, 25.0]  # the frames inside the range both runs cover
    assert c["mean"] == pytest.approx([1.25, 1.5, 2.25]) and c["std"] == pytest.approx([0.75, 0.5, 0.25])
    assert mean_curve([[{"frames": 1}]], "r") == {"frames": [], "mean": [], "std": [], "runs": 0}


def test_oirl_ant_hierarchical(tmp_path, capsys):
    env = make_training_env("AntMaze", 1, num_envs=1)
    actor, _, arch = build_policy(env, 1, "AntMaze")  # an untrained 'expert' is enough for the plumbing
    expert = save_expert(tmp_path / "AntMaze.pt", actor, env_name="AntMaze", arch=arch, metadata={"seed": 0})
    root = tmp_path / "hier"
    res = _recipe("oirl_ant_hierarchical").main(["--preset", "smoke", "--tasks", "AntMaze", "--bodies", "Amputated",
                                                 "--expert", str(expert), "--run-dir", str(root), "--options", "2",
                                                 "--successful-demos", "false", *FAST])
    out = capsys.readouterr().out
    assert "AmputatedAntMaze" in out and "oIRL (K=2, depth 1)" in out
    assert (root / "option_paths.png").stat().st_size > 0  # the option along the torso's path, with the sub-goals
    # the usage table's share of switches at the sub-goals: an untrained Ant stays by the start, 6 m from them
    assert "at sub-goals (0.00 by chance)" in res["option_usage_table"]
    assert "(Ant-Maze / Ant-Push: and the share of switches at the sub-goals)" in res["option_usage_table"]
    row = "oIRL (K=2, depth 1)"
    assert res["direct_transfer"][row].keys() == {"AmputatedAntMaze"}  # the paper's columns: targets
    assert res["tasks"][0]["direct_transfer"][row].keys() == {"AntMaze", "AmputatedAntMaze"}
    _check_common_outputs(root)
    _check_training_run(root / "AntMaze" / "K2-depth1")


@pytest.mark.parametrize("recipe", ["oirl_ant_hierarchical", "oirl_locomotion"])
def test_missing_expert_names_the_training_command(recipe, tmp_path, capsys, monkeypatch):
    env = {"oirl_ant_hierarchical": ["--tasks", "AntPush"], "oirl_locomotion": ["--envs", "Walker2d"]}[recipe]
    # as if nothing were bundled, so the test does not depend on which experts ship
    monkeypatch.setattr("torchrl_oirl.runs.experts.bundled_experts", lambda: [])
    with pytest.raises(SystemExit) as err:
        _recipe(recipe).main(["--preset", "smoke", *env, "--run-dir", str(tmp_path / "r")])
    msg = str(err.value)
    how = {"oirl_ant_hierarchical": "recipes/train_goal_ant.py --body Ant --goal-policy skill.pt --evaluate-composed AntPush",
           "oirl_locomotion": "recipes/train_expert.py --env Walker2d"}[recipe]
    assert f"No expert for {env[1]}" in msg and how in msg
    assert not (tmp_path / "r").exists()  # fails before anything is written or trained
    with pytest.raises(SystemExit, match=how.split()[0]):
        _recipe(recipe).main(["--preset", "smoke", *env, "--expert", str(tmp_path / "nope.pt")])


@pytest.fixture(scope="module")
def minigrid_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("minigrid")
    res = _recipe("oirl_minigrid").main(["--preset", "smoke", "--options", "2", "--run-dir", str(root), *FAST])
    return root, res


def test_oirl_minigrid(minigrid_run):
    root, res = minigrid_run
    result = _check_common_outputs(root)
    lines = result["table"].splitlines()
    assert "LavaCrossing-R" in lines[1] and "FlowerMaze-T" in lines[1]  # the paper's two columns
    assert [t["source"] for t in result["tasks"]] == ["LavaCrossing-M", "FlowerMaze-R"]
    for task in ("LavaCrossing", "FlowerMaze"):
        _, csvs = _check_training_run(root / task / "K2-depth1")
        assert any(c.endswith("transfer/return_mean.csv") for c in csvs)
    # the bundled experts solve their training mazes (reward 1 - 0.9 n / max_steps), the table shows the transfer
    for task in result["tasks"]:
        assert task["direct_transfer"]["Expert (source policy)"][task["source"]]["mean"] > 0.5
    assert (root / "transfer_table.csv").read_text().splitlines()[0] == "method,LavaCrossing-R,FlowerMaze-T"


def test_resume_continues_from_checkpoint(minigrid_run):
    root, _ = minigrid_run
    run_dir = root / "LavaCrossing" / "K2-depth1"
    before = load_checkpoint(run_dir / "checkpoints" / "latest.pt")
    assert before["frames"] == 2048 and before["iteration"] == 1
    # the same command with a bigger budget: continues the checkpoint instead of starting over
    _recipe("oirl_minigrid").main(["--preset", "smoke", "--options", "2", "--run-dir", str(root), "--tasks",
                                   "LavaCrossing", "--total-frames", "4096", *FAST])
    after = load_checkpoint(run_dir / "checkpoints" / "latest.pt")
    assert after["frames"] == 4096 and after["iteration"] == 2 and after["run_id"] == before["run_id"]
    train = [h for h in after["history"] if "train/loss_objective" in h]
    assert [h["frames"] for h in train] == [2048.0, 4096.0]
    first = next(h for h in before["history"] if "train/loss_objective" in h)
    assert train[0] == first  # the first iteration is the old one, not retrained
    # the untouched task keeps its finished run
    assert load_checkpoint(root / "FlowerMaze" / "K2-depth1" / "checkpoints" / "latest.pt")["frames"] == 2048


def test_wandb_offline_writes_a_run_directory(tmp_path, monkeypatch):
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.delenv("WANDB_API_KEY", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))  # no netrc login either
    monkeypatch.setenv("WANDB_DIR", str(tmp_path / "wandb-dir"))
    root = tmp_path / "wb"
    # also the optional rows: each is one more trainer, i.e. one more W&B run in this process
    res = _recipe("oirl_minigrid").main(["--preset", "smoke", "--tasks", "LavaCrossing", "--options", "1",
                                         "--ground-truth-frames", "2048", "--reward-transfer-frames", "2048",
                                         "--logger", "wandb", "--run-dir", str(root), *FAST])
    assert "AIRL (K=1, depth 0)" in res["direct_transfer"]
    assert "LavaCrossing-R" in res["direct_transfer"]["Ground truth (PPO on target)"]
    assert "LavaCrossing-R" in res["tasks"][0]["reward_transfer"]["AIRL (K=1, depth 0)"]
    assert "Ground truth (PPO on target)" in res["table"] and "Reward transfer" in res["reward_transfer_table"]
    for sub in ("LavaCrossing/K1-depth0", "LavaCrossing/ground_truth/LavaCrossing-R",
                "LavaCrossing/reward_transfer/K1-LavaCrossing-R"):
        assert (root / sub / "checkpoints" / "latest.pt").is_file(), sub
    runs = list(tmp_path.rglob("offline-run-*"))
    assert runs, f"no offline W&B run under {tmp_path}"
    assert any(p.suffix == ".wandb" for r in runs for p in r.iterdir())
    try:
        import wandb

        if wandb.run is not None:
            wandb.run.finish()
    except Exception:
        pass


def test_oirl_ant_reward_transfer_at_a_fixed_horizon(ant_expert, tmp_path, capsys, monkeypatch):
    """The recipe's reward transfer: a fresh PPO policy on each target, on the learned reward standardised and at a
    fixed horizon (``--fixed-horizon true``), evaluated on the target's own reward."""
    import torchrl_oirl.runs.transfer as transfer

    calls = []
    real = transfer.train_on_learned_reward
    monkeypatch.setattr(transfer, "train_on_learned_reward", lambda **kw: calls.append(kw) or real(**kw))
    d, _ = ant_expert
    root = tmp_path / "ant_rt"
    res = _recipe("oirl_ant").main(["--preset", "smoke", "--expert", str(d / "Ant.pt"), "--run-dir", str(root),
                                    "--options", "1", "--targets", "AmputatedAnt", "--fixed-horizon", "true",
                                    "--reward-transfer-frames", "2048", *FAST])
    assert [(c["target_env"], c["fixed_horizon"], c["standardize"]) for c in calls] == [("AmputatedAnt", True, True)]
    cell = res["reward_transfer"]["AIRL (K=1, depth 0)"]["AmputatedAnt"]
    assert cell["episodes"] == 1 and math.isfinite(cell["mean"])
    assert "Reward transfer" in capsys.readouterr().out
