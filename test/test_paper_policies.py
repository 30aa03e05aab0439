"""Bundled paper-budget policies: bundled by the paper-table driver, read back and evaluated by the main job."""
from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest
import torch

from torchrl_oirl.runs.common import build_policy, make_training_env
from torchrl_oirl.runs.methods import GROUND_TRUTH_ROW
from torchrl_oirl.runs.oirl import evaluate_on
from torchrl_oirl.runs.paper_policies import (bundled_paper_policies, load_paper_policy, paper_policy_rows,
                                              save_paper_policy)
from torchrl_oirl.runs.task import TransferTask
from torchrl_oirl.runs.transfer import add_paper_policy_rows
from torchrl_oirl.runs.transfer_report import paper_policy_table, paper_policy_usage_table

ROOT = Path(__file__).resolve().parents[1]
ENV = "GridWorld"


def _paper_tables():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    spec = importlib.util.spec_from_file_location("paper_tables_for_policies", ROOT / "benchmarks" / "paper_tables.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _actor(k: int, seed: int):
    torch.manual_seed(seed)
    actor, _, arch = build_policy(make_training_env(ENV, k, num_envs=2, seed=0), k, ENV)
    for p in actor.parameters():  # off the init, so that seeds differ and a reload is checked for real
        p.data.normal_()
    return actor, arch


def _record():
    return {"evals": {}, "curve_eval_return": [], "seconds": 1.0, "compile": False, "commit": "abc", "command": "x"}


def test_driver_bundles_and_the_main_job_reads_back(tmp_path):
    paper_tables = _paper_tables()
    actors = {}
    for method, k in (("oIRL-2", 2), ("AIRL", 1)):
        for seed in (0, 1):
            run = {"table": "gait", "method": method, "source": ENV, "targets": [ENV], "seed": seed, "frames": 2048}
            actor, arch = _actor(k, 10 * k + seed)
            path = paper_tables.bundle_policy(run, actor, arch, _record(), tmp_path)
            assert path == tmp_path / ENV / f"{paper_tables.run_key(run)}.pt" and path.with_suffix(".json").is_file()
            actors[method, seed] = actor
    gt = {"table": "gait", "method": "ground truth", "source": ENV, "targets": [ENV], "seed": 0, "frames": 4096}
    paper_tables.bundle_policy(gt, _actor(1, 99)[0], _actor(1, 99)[1], _record(), tmp_path)
    maze = {"table": "maze", "method": "AIRL", "source": ENV, "targets": [ENV], "seed": 0, "frames": 2048}
    assert paper_tables.bundle_policy(maze, *_actor(1, 5), _record(), tmp_path) is None  # the maze table's do not ship

    assert len(bundled_paper_policies(ENV, tmp_path)) == 5
    rows = paper_policy_rows(ENV, [ENV], episodes=3, seed=7, directory=tmp_path)
    assert list(rows) == ["AIRL (K=1, depth 0)", "oIRL (K=2, depth 1)", GROUND_TRUTH_ROW]
    cell = rows["oIRL (K=2, depth 1)"][ENV]
    assert cell["seeds"] == [0, 1] and cell["frames"] == [2048] and cell["episodes"] == 3
    # each seed's figure is its own policy's, reloaded: the same episodes as the actor that was bundled
    expected = [evaluate_on(ENV, actors["oIRL-2", s], 3, seed=7)["mean"] for s in (0, 1)]
    assert cell["per_seed"] == pytest.approx(expected)
    assert cell["mean"] == pytest.approx(sum(expected) / 2)
    assert cell["std"] == pytest.approx(abs(expected[0] - expected[1]) / 2)
    assert rows[GROUND_TRUTH_ROW][ENV]["seeds"] == [0] and rows[GROUND_TRUTH_ROW][ENV]["std"] == 0.0
    assert cell["paper"] is None  # GridWorld is in no paper table
    assert paper_policy_rows(ENV, ["Ant"], episodes=1, seed=0, directory=tmp_path) == {}  # not meant for Ant


def test_main_job_prints_the_bundled_table(tmp_path, monkeypatch):
    import torchrl_oirl.runs.paper_policies as pp

    actor, arch = _actor(2, 3)
    save_paper_policy(tmp_path / ENV / "a.pt", actor, env_name=ENV, arch=arch, row="oIRL (K=2, depth 1)",
                      method="oIRL-2", seed=4, frames=1_024_000, evaluate_on=[ENV], metadata={})
    airl, airl_arch = _actor(1, 5)
    save_paper_policy(tmp_path / ENV / "b.pt", airl, env_name=ENV, arch=airl_arch, row="AIRL (K=1, depth 0)",
                      method="AIRL", seed=0, frames=1_024_000, evaluate_on=[ENV], metadata={"paper": {ENV: -11.6}})
    monkeypatch.setattr(pp, "PAPER_POLICY_DIR", tmp_path)
    task = TransferTask(ENV, [])

    class Cfg:
        paper_policies, eval_episodes, seed = False, 2, 0

    add_paper_policy_rows(Cfg, task)
    assert task.paper_policies == {}  # switched off: nothing evaluated
    Cfg.paper_policies = True
    add_paper_policy_rows(Cfg, task)
    assert task.paper_policies["oIRL (K=2, depth 1)"][ENV]["seeds"] == [4]
    assert task.paper_policies["AIRL (K=1, depth 0)"][ENV]["paper"] == -11.6
    text = paper_policy_table([task], [ENV])
    assert "1,024,000 training steps" in text and "over 2 episodes" in text
    mean = task.paper_policies["oIRL (K=2, depth 1)"][ENV]["mean"]
    cells = {line.split("|")[0].strip(): line.split("|")[1].strip() for line in text.splitlines()[-2:]}
    assert cells["oIRL (K=2, depth 1)"] == f"{mean:.1f} (n=1)"  # one seed: no spread shown
    assert cells["AIRL (K=1, depth 0)"].endswith("(n=1) [-11.6]")  # the paper's figure, from the bundle's metadata
    assert task.record()["paper_policies"] == task.paper_policies
    assert paper_policy_table([TransferTask(ENV, [])], [ENV]) == ""

    # issue 14.5: the K > 1 row's option usage, per seed, from the same episodes; none for K = 1
    usage = paper_policy_usage_table([task], [ENV])
    assert list(usage) == ["oIRL (K=2, depth 1), seed 4"]
    stats = evaluate_on(ENV, load_paper_policy(tmp_path / ENV / "a.pt"), 2, seed=Cfg.seed + 1)["options"]
    assert task.paper_policies["oIRL (K=2, depth 1)"][ENV]["options"] == [(4, stats)]
    shares = "/".join(f"{100 * x:.0f}" for x in stats["option_share"])
    assert usage["oIRL (K=2, depth 1), seed 4"][ENV] == f"{shares} % · {stats['switches_per_episode']:.1f} sw"
    assert "options" not in task.paper_policies["AIRL (K=1, depth 0)"][ENV]


def test_bad_bundle_names_the_file_and_the_fix(tmp_path):
    actor, arch = _actor(1, 0)
    path = save_paper_policy(tmp_path / ENV / "p.pt", actor, env_name=ENV, arch=arch, row="AIRL (K=1, depth 0)",
                             method="AIRL", seed=0, frames=1, evaluate_on=[ENV], metadata={})
    meta = json.loads(path.with_suffix(".json").read_text())
    del meta["evaluate_on"]
    path.with_suffix(".json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"lacks \['evaluate_on'\].*--bundle"):
        bundled_paper_policies(ENV, tmp_path)
    path.with_suffix(".json").write_text("{not json")
    with pytest.raises(ValueError, match="no readable metadata.*--bundle"):
        bundled_paper_policies(ENV, tmp_path)


def _bundled_learner(paper_tables, table: str, seed: int, frames: int, where: Path):
    """A K=2 learner of ``table`` on GridWorld with its discriminator off the init, bundled under ``where``:
    ``(run, actor, discriminator, env, path)``."""
    from torchrl_oirl.runs.oirl import make_discriminator

    actor, arch = _actor(2, seed)
    env = make_training_env(ENV, 2, num_envs=2, seed=0)
    disc = make_discriminator(ENV, env, 2, actor)
    for p in disc.parameters():
        p.data.normal_()
    run = {"table": table, "method": "oIRL-2", "source": ENV, "targets": [ENV], "seed": 0, "frames": frames}
    return run, actor, disc, env, paper_tables.bundle_policy(run, actor, arch, _record(), where, disc)


def test_learned_reward_is_bundled_beside_the_policy(tmp_path):
    from torchrl_oirl.runs.paper_policies import load_paper_reward, reward_path

    paper_tables = _paper_tables()
    run, actor, disc, env, path = _bundled_learner(paper_tables, "gait", 1, 2048, tmp_path)
    assert reward_path(path).is_file() and json.loads(path.with_suffix(".json").read_text())["reward"] is True
    assert len(bundled_paper_policies(ENV, tmp_path)) == 1  # the reward file is not read as a policy
    loaded_actor, loaded = load_paper_reward(path)
    td = env.reset()
    obs = td["observation"].float()
    for (n, a), (_, b) in zip(disc.state_dict().items(), loaded.state_dict().items()):
        assert torch.equal(a, b), n
    assert torch.equal(loaded.reward(obs), disc.reward(obs))  # g_ω(s): the reward a transfer retrains on
    assert loaded_actor.num_options == 2 and not loaded.training

    gt = {"table": "gait", "method": "ground truth", "source": ENV, "targets": [ENV], "seed": 0, "frames": 2048}
    gt_path = paper_tables.bundle_policy(gt, *_actor(1, 2), _record(), tmp_path)
    with pytest.raises(FileNotFoundError, match="no bundled learned reward.*--bundle"):
        load_paper_reward(gt_path)


def test_hierarchical_learners_bundle_what_the_diagnostics_load(tmp_path):
    """A finished hierarchical oIRL/AIRL run ships its policy and learned reward: ``paper_tables.load_learner`` (what
    reward_along_route.py / reward_retrain.py measure without --run-dir) gives them back as they were trained."""
    paper_tables = _paper_tables()
    run, actor, disc, env, path = _bundled_learner(paper_tables, "hierarchical", 3, 4096, tmp_path)
    assert path == tmp_path / ENV / f"{paper_tables.run_key(run)}.pt"
    learner = paper_tables.load_learner(run, path)
    assert learner["frames"] == 4096 and learner["loaded_from"] == f"bundle {path}"
    obs = env.reset()["observation"].float()
    assert torch.equal(learner["discriminator"].reward(obs), disc.reward(obs))
    for (n, a), (_, b) in zip(actor.state_dict().items(), learner["actor"].state_dict().items()):
        assert torch.equal(a, b), n


def test_learned_reward_env_pays_g_of_the_state_at_the_chosen_horizon():
    from torchrl_oirl.modules import OptionAIRLDiscriminator
    from torchrl_oirl.runs.oirl import learned_reward_env

    torch.manual_seed(0)
    disc = OptionAIRLDiscriminator(105, num_options=2).eval()
    terminating = learned_reward_env("Ant", disc, num_envs=2)
    fixed = learned_reward_env("Ant", disc, num_envs=2, fixed_horizon=True)
    assert terminating.base_env.terminate_when_unhealthy and not fixed.base_env.terminate_when_unhealthy
    td = fixed.rollout(3)
    with torch.no_grad():  # no selector: the plain mean of the heads' g_ω(s_t), s_t the state acted in
        expected = disc.reward([td["observation"]]).mean(-1, keepdim=True)
    assert torch.allclose(td["next", "reward"], expected, atol=1e-6)  # float32, batched differently
    assert not torch.equal(td["next", "reward"], td["next", "env_reward"])  # the env's own reward is kept beside it
    with pytest.raises(ValueError, match="drop --fixed-horizon"):
        learned_reward_env(ENV, OptionAIRLDiscriminator(4, num_options=1), fixed_horizon=True)


def test_learned_reward_level_measures_each_bundled_reward_on_each_body(tmp_path):
    import shutil

    sys.path.insert(0, str(ROOT / "benchmarks"))
    spec = importlib.util.spec_from_file_location("learned_reward_level", ROOT / "benchmarks" / "learned_reward_level.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    with pytest.raises(SystemExit, match="no learned reward bundled under"):
        bench.main(["--policies", str(tmp_path), "--out", str(tmp_path / "none.json")])
    key = "gait-AIRL-Ant-s0-f1024000"  # one bundled policy with its learned reward, copied
    (tmp_path / "Ant" / "rewards").mkdir(parents=True)
    src = ROOT / "torchrl_oirl" / "paper_policies" / "Ant"
    for rel in (f"{key}.pt", f"{key}.json", f"rewards/{key}.pt"):
        shutil.copyfile(src / rel, tmp_path / "Ant" / rel)
    out = bench.main(["--policies", str(tmp_path), "--steps", "4", "--num-envs", "2", "--out", str(tmp_path / "l.json")])
    level = out["rewards"][key]
    assert list(level) == ["Ant", "BigAnt", "AmputatedAnt"]
    for per in level.values():
        assert set(per) == {"random actions", "Ant expert"}
        assert all(s["steps"] == 8 and 0.0 <= s["positive"] <= 1.0 and s["std"] >= 0 for s in per.values())
    assert json.loads((tmp_path / "l.json").read_text())["rewards"] == out["rewards"]


def test_standardized_learned_reward_has_mean_zero_and_unit_std_on_random_steps():
    from torchrl_oirl.modules import OptionAIRLDiscriminator
    from torchrl_oirl.runs.oirl import STANDARDIZE_STEPS, learned_reward_env, learned_reward_level

    torch.manual_seed(0)
    disc = OptionAIRLDiscriminator(105, num_options=1).eval()
    mean, std = learned_reward_level("Ant", disc, fixed_horizon=True)
    assert learned_reward_level("Ant", disc, fixed_horizon=True) == (mean, std)  # seeded: a resume trains on the same
    env = learned_reward_env("Ant", disc, num_envs=4, fixed_horizon=True, standardize=True)
    env.set_seed(0)
    with torch.random.fork_rng(devices=[]), torch.no_grad():  # the very steps learned_reward_level measured
        torch.manual_seed(0)
        td = env.rollout(STANDARDIZE_STEPS // 4, break_when_any_done=False)
    r = td["next", "reward"].double()
    assert abs(float(r.mean())) < 1e-5 and abs(float(r.std()) - 1.0) < 1e-5
    raw = learned_reward_env("Ant", disc, num_envs=2, fixed_horizon=True, standardize=(mean, std))
    step = raw.rollout(2)
    g = disc.reward([step["observation"]]).mean(-1, keepdim=True).detach()
    assert torch.allclose(step["next", "reward"], (g - mean) / std, atol=1e-5)
