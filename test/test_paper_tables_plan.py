"""benchmarks/paper_tables.py's plan: every cell of every table has its runs, keys are unique, the report
marks what is missing as partial."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
paper_tables = pytest.importorskip("paper_tables")


def test_plan_covers_every_cell_once():
    runs = paper_tables.plan()
    keys = [paper_tables.run_key(r) for r in runs]
    assert len(keys) == len(set(keys))
    for table, spec in paper_tables.TABLES.items():
        rows = [r for r in runs if r["table"] == table and not paper_tables.is_reward_transfer(r)
                and not paper_tables.is_extension(r)]
        rt_rows = [r for r in runs if r["table"] == table and paper_tables.is_reward_transfer(r)]
        extensions = [r for r in runs if r["table"] == table and paper_tables.is_extension(r)]
        assert len(extensions) == sum(len(ext["seeds"]) for ext in spec.get("extensions", ()))
        rt_seeds = spec.get("reward_transfer", {}).get("seeds", ())
        for target in (t for ts in spec["tasks"].values() for t in ts):
            for method in paper_tables.METHODS:
                assert len([r for r in rows if r["method"] == method and target in r["targets"]]) == len(spec["seeds"])
                assert len([r for r in rt_rows if r["method"] == method and r["targets"] == [target]]) == len(rt_seeds)
            control = [r for r in rt_rows if r["method"] == "ground truth" and r["targets"] == [target]]
            assert len(control) == len(spec.get("reward_transfer", {}).get("ground_truth_seeds", ()))
            gt = [r for r in rows if r["method"] == "ground truth" and target in r["targets"]]
            assert len(gt) == len(spec["gt_seeds"]), (table, target)


def test_hierarchical_ground_truth_is_one_locomotion_run_per_body():
    gt = [r for r in paper_tables.plan() if r["table"] == "hierarchical" and r["method"] == "ground truth"]
    assert {r["body"]: r["targets"] for r in gt} == {
        "BigAnt": ["BigAntMaze", "BigAntPush"], "AmputatedAnt": ["AmputatedAntMaze", "AmputatedAntPush"]}
    # BigAnt's budget raised (its 300k skill did not compose), Amputated Ant's not
    assert [paper_tables.run_key(r) for r in gt] == ["hierarchical-ground_truth-BigAnt-s0-f1000000",
                                                      "hierarchical-ground_truth-AmputatedAnt-s0-f300000"]
    # each fine-tunes the demonstrators' skill: the table's expert run's
    assert all(r["init_from"] == "hierarchical-expert-Ant-s0-f1200000" for r in gt)


def test_a_ground_truth_skill_with_a_raised_budget_continues_from_the_earlier_run(tmp_path, capsys):
    big = next(r for r in paper_tables.plan() if r["method"] == "ground truth" and r.get("body") == "BigAnt")
    earlier = {**big, "frames": 300_000}
    records, run_dir, cache = tmp_path / "records", tmp_path / "runs", tmp_path / "cache"
    records.mkdir()
    old_key = paper_tables.run_key(earlier)
    cell = {"return_mean": 1.0, "return_std": 0.0, "episodes": 100, "success": 0.0}
    (records / f"{old_key}.json").write_text(json.dumps({**earlier, "evals": {t: cell for t in big["targets"]}}))
    (run_dir / old_key / "checkpoints").mkdir(parents=True)
    (run_dir / old_key / "checkpoints" / "latest.pt").write_bytes(b"BigAnt skill at 300k")
    # the finished shorter run's checkpoint stays in the run cache while the longer one is pending
    assert old_key in paper_tables.skills_to_continue(records)
    paper_tables.main(["--stash", "--records", str(records), "--run-dir", str(run_dir), "--run-cache", str(cache)])
    assert (cache / old_key / "checkpoints" / "latest.pt").read_bytes() == b"BigAnt skill at 300k"
    fresh = tmp_path / "fresh"
    assert paper_tables.continue_skill_runs([big], fresh, cache) == [f"{paper_tables.run_key(big)} from {old_key}"]
    assert (fresh / paper_tables.run_key(big) / "checkpoints" / "latest.pt").read_bytes() == b"BigAnt skill at 300k"
    # once the longer run has its own checkpoint, the shorter one's leaves the cache
    assert paper_tables.skills_to_continue(records, fresh) == set()
    paper_tables.main(["--stash", "--records", str(records), "--run-dir", str(fresh), "--run-cache", str(cache)])
    assert not (cache / old_key).exists() and (cache / paper_tables.run_key(big) / "checkpoints" / "latest.pt").is_file()
    # its record is kept as measured, named in the report, out of the table's ground-truth row
    amputated = next(r for r in paper_tables.plan() if r["method"] == "ground truth" and r.get("body") == "AmputatedAnt")
    (records / f"{paper_tables.run_key(amputated)}.json").write_text(json.dumps(
        {**amputated, "evals": {t: dict(cell, success=0.9) for t in amputated["targets"]}}))
    out = tmp_path / "RESULTS.md"
    paper_tables.main(["--report", "--records", str(records), "--out", str(out)])
    text = out.read_text()
    assert f"`{old_key}`, BigAntMaze 0.00, BigAntPush 0.00" in text
    assert "300000 for ground truth (BigAnt: 1000000)" in text
    gt_line = next(line for line in text.splitlines() if line.startswith("| ground truth | "))
    assert gt_line.count("– (n=0)") == 2 and gt_line.count("0.90 (n=1)") == 2  # BigAnt's cells wait for the 1M run


def test_hierarchical_ground_truth_is_the_experts_construction_on_the_target_body(tmp_path, monkeypatch):
    """SAC trains the goal-reaching skill on the target body's AntGoal (goals replaced when reached, as the Ant
    expert's), then train_goal_ant composes that very file with the planner; each command parses with its recipe."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "recipes"))
    from train_expert_sac import PRESETS as SAC_PRESETS, SACExpertConfig
    from train_goal_ant import PRESETS as GOAL_PRESETS, GoalAntConfig

    from torchrl_oirl.cli import parse_config

    gt = next(r for r in paper_tables.plan() if r["table"] == "hierarchical" and r.get("body") == "AmputatedAnt")
    calls = []

    def fake_run(cmd, check, cwd, **kwargs):
        calls.append(cmd[1:])
        if cmd[1].endswith("train_goal_ant.py"):
            out = Path(cmd[cmd.index("--run-dir") + 1])
            out.mkdir(parents=True)
            composed = {t: {"success_rate": 0.25 * i, "return_mean": 0.5, "episodes": 3} for i, t in enumerate(gt["targets"])}
            composed[gt["targets"][0]].update(progress_mean=0.4, progress_episodes=[0.2, 0.4, 0.6])  # a results
            # file from before the progress has none
            (out / "results.json").write_text(json.dumps({"composed": composed, "selection": {"chosen": "frames_280000"}}))

    monkeypatch.setattr(paper_tables.subprocess, "run", fake_run)
    skill = tmp_path / gt["init_from"] / "checkpoints" / "latest.pt"  # where prepare_pending puts it
    skill.parent.mkdir(parents=True)
    skill.write_bytes(b"the Ant's skill")
    snapshots = tmp_path / "gt" / "snapshots"  # what --snapshot-every leaves: the run's last 100k are candidates
    snapshots.mkdir(parents=True)
    for n in (180_000, 220_000, 280_000, 300_000, 40_000):
        (snapshots / f"frames_{n}.pt").write_bytes(b"")
    cells, selection = paper_tables.composed_waypoint_run(gt, tmp_path / "gt", 3)
    assert selection == {"chosen": "frames_280000"}  # what train_one records as the run's skill_selection
    assert cells == {"AmputatedAntMaze": {"success": 0.0, "return_mean": 0.5, "episodes": 3, "progress": 0.4,
                                          "progress_episodes": [0.2, 0.4, 0.6]},
                     "AmputatedAntPush": {"success": 0.25, "return_mean": 0.5, "episodes": 3}}
    (sac_script, *sac_argv), (goal_script, *goal_argv) = calls
    assert sac_script.endswith("train_expert_sac.py") and goal_script.endswith("train_goal_ant.py")
    sac = parse_config(SACExpertConfig, sac_argv, presets=SAC_PRESETS, quiet=True)
    assert (sac.env, sac.goals_per_episode, sac.total_frames, sac.seed) == ("AmputatedAntGoal", 1000, gt["frames"], gt["seed"])
    assert sac.healthy_reward == paper_tables.TABLES["hierarchical"]["skill_healthy_reward"] == 1.0
    assert sac.action_bound == paper_tables.TABLES["hierarchical"]["skill_action_bound"] == 0.6
    assert sac.healthy_upright is paper_tables.TABLES["hierarchical"]["skill_healthy_upright"] is True
    assert sac.healthy_z_margin == paper_tables.TABLES["hierarchical"]["skill_healthy_z_margin"] == 0.1
    assert sac.ctrl_cost_weight is None  # the env's own
    assert Path(sac.run_dir) == tmp_path / "gt"  # its checkpoints/latest.pt is what --stash carries to the next machine
    assert Path(sac.init_from) == skill
    goal = parse_config(GoalAntConfig, goal_argv, presets=GOAL_PRESETS, quiet=True)
    assert (goal.body, goal.goal_policy, goal.composed_episodes) == ("AmputatedAnt", sac.export, 3)
    assert set(goal.evaluate_composed) == {"AntMaze", "AntPush"}
    assert sac.snapshot_every == paper_tables.TABLES["hierarchical"]["skill_selection"]["every"]
    assert goal.select_from == tuple(str(snapshots / f"frames_{n}.pt") for n in (220_000, 280_000))  # + the final
    assert goal.select_episodes == 20
    assert goal.action_scales == paper_tables.TABLES["hierarchical"]["skill_action_scales"] == (1.0, 0.9, 0.8)


def test_report_is_partial_and_reads_records(tmp_path):
    records = tmp_path / "records"
    records.mkdir()
    run = next(r for r in paper_tables.plan() if r["table"] == "hierarchical" and r["method"] == "AIRL")
    evals = {env: {"return_mean": 0.5, "return_std": 0.5, "episodes": 100, "success": 0.25}
             for env in [run["source"], *run["targets"]]}
    (records / f"{paper_tables.run_key(run)}.json").write_text(json.dumps({**run, "evals": evals}))
    out = tmp_path / "RESULTS.md"
    paper_tables.main(["--report", "--records", str(records), "--out", str(out)])
    text = out.read_text()
    assert "## hierarchical table (success on the target, direct policy transfer) — PARTIAL: 1 of 21 runs" in text
    assert "hierarchical-expert-Ant-s0-f1200000` (SAC skill + planner on the Ant); not finished yet" in text
    assert "| AIRL | 0.25 (n=1) [0.28]" in text


def test_backfill_leaves_records_without_a_checkpoint_alone(tmp_path, capsys):
    records = tmp_path / "records"
    records.mkdir()
    run = next(r for r in paper_tables.plan() if r["table"] == "maze" and r["method"] == "AIRL")
    body = json.dumps({**run, "evals": {}})
    (records / f"{paper_tables.run_key(run)}.json").write_text(body)
    paper_tables.main(["--records", str(records), "--out", str(tmp_path / "R.md"), "--backfill-sampled", str(tmp_path)])
    assert "no checkpoint under" in capsys.readouterr().out
    assert (records / f"{paper_tables.run_key(run)}.json").read_text() == body
    assert paper_tables.samples_policy(run) and not paper_tables.samples_policy({"table": "gait"})


def test_a_table_without_its_expert_says_how_to_make_it(tmp_path, monkeypatch):
    monkeypatch.setattr("torchrl_oirl.runs.experts.bundled_experts", lambda: [])
    with pytest.raises(SystemExit, match=r"(?s)No expert for Ant:.*train_expert\.py --env Ant.*--tables"):
        paper_tables.main(["--tables", "gait", "--records", str(tmp_path / "records"),
                           "--run-dir", str(tmp_path / "runs"), "--out", str(tmp_path / "R.md")])
    assert not (tmp_path / "runs").exists()


def test_hierarchical_learners_train_at_a_fixed_horizon(tmp_path, monkeypatch):
    """The hierarchical table's oIRL/AIRL runs are fixed-horizon runs with their actions bounded (their own key), and
    train_policy hands both to train_oirl; the other tables' learners and the table's ground truth keep the env's
    rule and box."""
    runs = paper_tables.plan()
    hier = [r for r in runs if r["table"] == "hierarchical" and r["method"] in paper_tables.METHODS]
    assert len([r for r in hier if not paper_tables.is_extension(r)]) == 18 and all(r["fixed_horizon"] and r["action_bound"] == 0.5 for r in hier)
    assert paper_tables.run_key(hier[0]) == "hierarchical-AIRL-AntMaze-fixed_horizon-bound0.5-s0-f1024000"
    others = [r for r in runs if r not in hier and not paper_tables.is_reward_transfer(r)]
    assert not any(r.get("fixed_horizon") for r in others)
    assert paper_tables.run_key(next(r for r in others if r["table"] == "gait")) == "gait-AIRL-Ant-s0-f1024000"
    seen = {}

    def fake_train(**kwargs):
        seen.update(kwargs)
        raise RuntimeError("stop here")

    monkeypatch.setattr(paper_tables, "train_oirl", fake_train)
    monkeypatch.setattr(paper_tables, "expert_demonstrations", lambda *a, **k: ("demos", {}, None, {}))
    with pytest.raises(RuntimeError, match="stop here"):
        paper_tables.train_policy(hier[0], tmp_path)
    assert seen["fixed_horizon"] is True and seen["action_bound"] == 0.5 and seen["env_name"] == "AntMaze"
    with pytest.raises(RuntimeError, match="stop here"):
        paper_tables.train_policy(next(r for r in others if r["table"] == "gait"), tmp_path)
    assert seen["fixed_horizon"] is False and seen["action_bound"] is None


def test_hierarchical_runs_wait_for_the_plans_own_expert_run(monkeypatch):
    runs = [r for r in paper_tables.plan() if r["table"] == "hierarchical"]
    expert = paper_tables.expert_run("hierarchical")
    assert runs[0] == expert and paper_tables.run_key(expert) == "hierarchical-expert-Ant-s0-f1200000"
    assert expert["targets"] == ["AntMaze", "AntPush"] and sum(r["method"] == "expert" for r in runs) == 1
    monkeypatch.setattr(paper_tables, "bundled_experts", lambda: ["AntPush"])
    ready, reasons = paper_tables.held_back(runs)
    assert {r["method"] for r in ready} == {"expert", *paper_tables.METHODS}
    assert all(r["source"] == "AntPush" for r in ready if r["method"] in paper_tables.METHODS)
    on_maze = sum(r["method"] in paper_tables.METHODS and r["source"] == "AntMaze" for r in runs)  # extensions too
    assert on_maze == 9 + sum(paper_tables.is_extension(r) and r["source"] == "AntMaze" for r in runs)
    assert len(reasons) == 2 and f"{on_maze} run(s) on AntMaze wait" in reasons[0]
    assert "hierarchical-expert-Ant-s0-f1200000" in reasons[0] and "reaches 0.5" in reasons[0]
    # the ground truth fine-tunes the demonstrators' skill: it waits for both tasks' experts
    assert reasons[1] == ("hierarchical: 2 ground-truth run(s) wait for the run hierarchical-expert-Ant-s0-f1200000 "
                          "to bundle every task's expert (AntMaze, AntPush): they fine-tune its skill on their bodies")
    monkeypatch.setattr(paper_tables, "bundled_experts", lambda: ["AntMaze", "AntPush"])
    assert paper_tables.held_back(runs) == (runs, [])


def test_expert_run_bundles_only_the_experts_that_reach_the_floor(tmp_path, monkeypatch):
    experts, records = tmp_path / "experts", tmp_path / "results" / "paper_tables" / "records"
    monkeypatch.setattr(paper_tables, "EXPERT_DIR", experts)
    success = {"AntMaze": 0.63, "AntPush": 0.45}
    real_run = paper_tables.subprocess.run

    def fake_run(cmd, *args, **kwargs):
        if not cmd[1].endswith(".py"):  # git and the like: the real thing
            return real_run(cmd, *args, **kwargs)
        if cmd[1].endswith("train_goal_ant.py"):
            out = Path(cmd[cmd.index("--export-composed") + 1])
            out.mkdir(parents=True)
            for env, x in success.items():
                (out / f"{env}.pt").write_bytes(env.encode())
                (out / f"{env}.json").write_text(json.dumps({"success_rate": x}))
            composed = {env: {"success_rate": x, "return_mean": x, "episodes": 100} for env, x in success.items()}
            (Path(cmd[cmd.index("--run-dir") + 1]) / "results.json").write_text(json.dumps(
                {"composed": composed, "selection": selection}))

    selection = {"chosen": "b.pt", "action_scale": 0.9, "episodes": 20, "seed": 500, "candidates": [
        {"goal_policy": "a.pt", "frames": 1_120_000, "action_scale": 1.0, "success": {}},
        {"goal_policy": "b.pt", "frames": 1_160_000, "action_scale": 1.0, "success": {}},
        {"goal_policy": "b.pt", "frames": 1_160_000, "action_scale": 0.9, "success": {}}]}
    monkeypatch.setattr(paper_tables.subprocess, "run", fake_run)
    run = paper_tables.expert_run("hierarchical")
    record = paper_tables.train_one(run, records, tmp_path / "runs")
    assert record["skill_selection"] == selection  # which snapshot of the skill, and every candidate's figures
    assert record["bundled"] == ["AntMaze"] and record["evals"]["AntPush"]["success"] == 0.45
    assert sorted(p.name for p in experts.iterdir()) == ["AntMaze.json", "AntMaze.pt"]
    assert (experts / "AntMaze.pt").read_bytes() == b"AntMaze"
    out = tmp_path / "RESULTS.md"
    paper_tables.main(["--report", "--records", str(records), "--out", str(out)])
    assert ("(the skill at 1,160,000 steps, the best of 2 candidates — late snapshots and the final policy — by its "
            "lowest task success over 20 episodes at other start states, its actions scaled by 0.9 (the best of the "
            "gains 1 / 0.9)): success AntMaze 0.63, AntPush 0.45 over 100 episodes; bundled where ≥ 0.5 (the target "
            "is 0.9: not reached on AntMaze, AntPush; the demonstrations are their successful episodes): AntMaze"
            in out.read_text())


def test_unfinished_runs_move_through_the_run_cache(tmp_path, capsys):
    """--stash keeps the checkpoint of each unfinished run (not of finished ones) for a fresh machine, whose next
    invocation restores it into its run directory before the run starts; its own checkpoints win."""
    records, run_dir, cache, fresh = (tmp_path / d for d in ("records", "runs", "cache", "fresh"))
    records.mkdir()
    plan = paper_tables.plan()
    unfinished, finished = plan[0], plan[1]
    for run, payload in ((unfinished, b"unfinished"), (finished, b"finished")):
        ckpt = run_dir / paper_tables.run_key(run) / "checkpoints" / "latest.pt"
        ckpt.parent.mkdir(parents=True)
        ckpt.write_bytes(payload)
    (records / f"{paper_tables.run_key(finished)}.json").write_text("{}")
    paper_tables.main(["--stash", "--records", str(records), "--run-dir", str(run_dir), "--run-cache", str(cache)])
    assert f"stashed 1 run(s) to resume into {cache}: {paper_tables.run_key(unfinished)}" in capsys.readouterr().out
    assert sorted(p.relative_to(cache).as_posix() for p in cache.rglob("*.pt")) == [
        f"{paper_tables.run_key(unfinished)}/checkpoints/latest.pt"]
    from run_plan import restore_checkpoints

    assert restore_checkpoints(plan[:2], paper_tables.run_key, fresh, cache) == [paper_tables.run_key(unfinished)]
    assert (fresh / paper_tables.run_key(unfinished) / "checkpoints" / "latest.pt").read_bytes() == b"unfinished"
    assert restore_checkpoints(plan[:2], paper_tables.run_key, run_dir, cache) == []  # this machine's is kept
    # once the run has finished, the next stash drops its cached checkpoint
    (records / f"{paper_tables.run_key(unfinished)}.json").write_text("{}")
    paper_tables.main(["--stash", "--records", str(records), "--run-dir", str(run_dir), "--run-cache", str(cache)])
    assert not list(cache.rglob("*.pt"))


def test_locomotion_figure_draws_each_methods_curve_with_the_experts_level(tmp_path):
    records = tmp_path / "records"
    records.mkdir()
    runs = [r for r in paper_tables.plan() if r["table"] == "locomotion" and r["source"] == "HalfCheetah"
            and r["method"] == "oIRL-2"][:2]
    for i, run in enumerate(runs):
        options = {"option_share": [0.25, 0.75], "switches_per_episode": 2.0 + i}
        record = {**run, "evals": {"HalfCheetah": {"return_mean": 100.0 * (i + 1), "options": options}},
                  "curve_eval_return": [[20480, 10.0 * i], [40960, 50.0 + i]]}
        (records / f"{paper_tables.run_key(run)}.json").write_text(json.dumps(record))
    out = tmp_path / "RESULTS.md"
    paper_tables.main(["--report", "--records", str(records), "--out", str(out)])
    text = out.read_text()
    assert "## locomotion figure (imitation return per iteration) — PARTIAL: 2 of 18 runs" in text
    expert = json.loads((Path(paper_tables.ROOT) / "torchrl_oirl/experts/HalfCheetah.json").read_text())
    assert f"| HalfCheetah | – (n=0) | 150.00 ± 50.00 (n=2) | – (n=0) | {expert['final_return_mean']:.1f} |" in text
    assert (tmp_path / "locomotion.png").stat().st_size > 0
    assert "- oIRL-2 seed 1 on HalfCheetah: shares 25/75 %, 3.0 switches per episode" in text  # issue 14.5
    assert "oIRL-2,HalfCheetah,0,deterministic policy,100.0" in (tmp_path / "locomotion_per_seed.csv").read_text()


def test_each_tables_source_curves_are_drawn_once_a_run_has_one(tmp_path, monkeypatch):
    records = tmp_path / "records"
    records.mkdir()
    out = tmp_path / "RESULTS.md"
    paper_tables.main(["--report", "--records", str(records), "--out", str(out)])
    assert "maze curves" not in out.read_text() and not (tmp_path / "maze_curves.png").exists()
    drawn = {}
    monkeypatch.setattr(paper_tables, "plot_curve_panels", lambda path, panels, *a: drawn.update({path.name: (panels, a)}))
    run = next(r for r in paper_tables.plan() if r["table"] == "maze" and r["method"] == "oIRL-4")
    record = {**run, "evals": {}, "curve_eval_return": [[20480, 0.0], [40960, 0.9]]}
    (records / f"{paper_tables.run_key(run)}.json").write_text(json.dumps(record))
    paper_tables.main(["--report", "--records", str(records), "--out", str(out)])
    assert "![maze curves](maze_curves.png)" in out.read_text()
    panels, (_, _, refs) = drawn["maze_curves.png"]
    assert panels[run["source"]]["oIRL-4"]["mean"] == [0.0, 0.9] and panels[run["source"]]["AIRL"]["frames"] == []
    expert = json.loads((Path(paper_tables.ROOT) / f"torchrl_oirl/experts/{run['source']}.json").read_text())
    assert refs[run["source"]] == {"expert": expert["final_return_mean"]}
    assert "gait_curves.png" not in drawn  # no gait record has a curve here


def test_an_expert_run_below_the_floor_is_continued_by_a_longer_one(tmp_path, monkeypatch, capsys):
    """Its checkpoint stays in the run cache after it finished (not those of finished runs that bundled every
    expert), and raising the expert budget makes the longer run start from it, not from scratch."""
    records, run_dir, cache = (tmp_path / d for d in ("records", "runs", "cache"))
    records.mkdir()
    run = paper_tables.expert_run("hierarchical")
    key = paper_tables.run_key(run)
    (run_dir / key / "checkpoints").mkdir(parents=True)
    (run_dir / key / "checkpoints" / "latest.pt").write_bytes(b"skill at 1M")
    (records / f"{key}.json").write_text(json.dumps({**run, "evals": {}, "bundled": ["AntPush"]}))
    args = ["--records", str(records), "--run-dir", str(run_dir), "--run-cache", str(cache)]
    paper_tables.main(["--stash", *args])
    assert (cache / key / "checkpoints" / "latest.pt").read_bytes() == b"skill at 1M"
    assert paper_tables.unbundled_experts(records) == {key}

    longer = {**run, "frames": 2 * run["frames"]}
    fresh = tmp_path / "fresh"  # a fresh machine: only the cache
    assert paper_tables.continue_skill_runs([longer], fresh, cache) == [
        f"{paper_tables.run_key(longer)} from {key}"]
    assert (fresh / paper_tables.run_key(longer) / "checkpoints" / "latest.pt").read_bytes() == b"skill at 1M"
    assert paper_tables.continue_skill_runs([longer], fresh, cache) == []  # it has its own checkpoint now
    assert paper_tables.continue_skill_runs([run], tmp_path / "other", cache) == []  # its own cache restores it

    (records / f"{key}.json").write_text(json.dumps({**run, "evals": {}, "bundled": ["AntMaze", "AntPush"]}))
    paper_tables.main(["--stash", *args])  # every expert bundled: nothing left to continue ...
    assert paper_tables.unbundled_experts(records) == set()
    # ... but the ground-truth runs fine-tune its skill: it stays cached until they have finished, and a fresh
    # machine's driver puts it where they read it
    gt = [r for r in paper_tables.plan() if r.get("init_from") == key]
    assert len(gt) == 2 and paper_tables.skills_to_fine_tune(records) == {key}
    assert (cache / key / "checkpoints" / "latest.pt").read_bytes() == b"skill at 1M"
    monkeypatch.setattr(paper_tables, "bundled_experts", lambda: ["AntMaze", "AntPush"])
    monkeypatch.setattr(paper_tables, "resolve_experts", lambda *a: None)
    monkeypatch.setattr(paper_tables, "expert_demonstrations", lambda *a: None)
    pending = paper_tables.prepare_pending(paper_tables.argparse.Namespace(
        records=records, tables=["hierarchical"], expert_floor=None, policies=tmp_path / "policies", max_runs=0,
        workers=1, run_dir=fresh, run_cache=cache), quiet=True)
    assert [r for r in pending if r.get("init_from")] == gt
    assert (fresh / key / "checkpoints" / "latest.pt").read_bytes() == b"skill at 1M"
    for r in gt:
        (records / f"{paper_tables.run_key(r)}.json").write_text("{}")
    paper_tables.main(["--stash", *args])
    assert not (cache / key).exists() and paper_tables.skills_to_fine_tune(records) == set()


def test_runs_wait_for_an_expert_that_reaches_the_tables_floor(tmp_path, monkeypatch):
    """The gait table's oIRL/AIRL runs wait while the bundled Ant expert is below issue 14.1's 1,000; its
    ground-truth runs (PPO on the target) and the other tables' runs do not."""
    def fake_expert(name):
        (tmp_path / f"{name}.json").write_text(json.dumps({"final_return_mean": 39.1 if name == "Ant" else 0.9}))
        return tmp_path / f"{name}.pt"
    monkeypatch.setattr(paper_tables, "expert_path", fake_expert)
    monkeypatch.setattr(paper_tables, "bundled_experts", lambda: ["AntMaze", "AntPush"])  # not what this is about
    runs = [r for r in paper_tables.plan() if not paper_tables.is_reward_transfer(r)]  # those wait for rewards
    ready, reasons = paper_tables.held_back(runs)
    waiting = [r for r in runs if r not in ready]
    assert waiting and all(r["table"] == "gait" and r["method"] != "ground truth" for r in waiting)
    assert len(waiting) == 3 * len(paper_tables.METHODS)
    assert reasons == [f"gait: {len(waiting)} run(s) on Ant wait — its bundled expert returns 39.1 < 1000 (issue 14.1); "
                       "bundle a stronger one (recipes/train_expert_sac.py --env Ant --export "
                       "torchrl_oirl/experts/Ant.pt) or lower the bar with --expert-floor"]
    assert paper_tables.held_back(runs, floor=30.0) == (runs, [])


def test_reward_transfer_waits_for_its_source_runs_learned_reward(tmp_path):
    rt = [r for r in paper_tables.plan() if paper_tables.is_reward_transfer(r)]
    assert rt and {r["table"] for r in rt} == {"gait"}
    run = next(r for r in rt if r["method"] == "oIRL-2" and r["targets"] == ["BigAnt"] and r["seed"] == 0)
    src = paper_tables.source_run(run)
    assert paper_tables.run_key(src) == "gait-oIRL-2-Ant-s0-f1024000"
    assert paper_tables.run_key(run) == "gait-oIRL-2-reward-BigAnt-s0-f1000000"
    assert all(r["fixed_horizon"] for r in rt)  # a reward negative on every state must not pay PPO to fall
    ready, reasons = paper_tables.held_back([run], policies=tmp_path)
    assert ready == [] and "wait for gait-oIRL-2-Ant-s0-f1024000" in reasons[0]
    reward = tmp_path / "Ant" / "rewards" / "gait-oIRL-2-Ant-s0-f1024000.pt"
    reward.parent.mkdir(parents=True)
    reward.write_bytes(b"x")
    assert paper_tables.held_back([run], policies=tmp_path) == ([run], [])


def test_report_keeps_reward_transfer_out_of_the_direct_table(tmp_path):
    records = tmp_path / "records"
    records.mkdir()
    plan = paper_tables.plan()
    direct = next(r for r in plan if r["table"] == "gait" and r["method"] == "AIRL" and not paper_tables.is_reward_transfer(r))
    gt = next(r for r in plan if r["table"] == "gait" and r["method"] == "ground truth" and r["targets"] == ["BigAnt"])
    rt = next(r for r in plan if paper_tables.is_reward_transfer(r) and r["method"] == "AIRL" and r["targets"] == ["BigAnt"])
    cell = lambda v: {"return_mean": v, "return_std": 0.0, "episodes": 100}  # noqa: E731
    for run, evals in ((direct, {"Ant": cell(7.0), "BigAnt": cell(70.0), "AmputatedAnt": cell(20.0)}),
                       (gt, {"BigAnt": cell(200.0)}), (rt, {"BigAnt": cell(50.0)})):
        record = {**run, "evals": evals, "curve_eval_return": [[20480, 1.0]]}
        (records / f"{paper_tables.run_key(run)}.json").write_text(json.dumps(record))
    out = tmp_path / "RESULTS.md"
    paper_tables.main(["--report", "--records", str(records), "--out", str(out)])
    text = out.read_text()
    assert "| AIRL | 70.00 (n=1) [-11.6], 0.35 of GT |" in text  # the direct cell: the reward run is not in it
    assert "| AIRL | 50.00 (n=1), 0.25 of GT | – (n=0) |" in text
    assert "gait,AIRL,BigAnt,0,reward transfer,50.0" in (tmp_path / "gait_per_seed.csv").read_text()


def test_extension_rows_are_their_own_runs_and_rows_beside_the_papers(tmp_path):
    plan = paper_tables.plan()
    ext = next(r for r in plan if paper_tables.is_extension(r))
    paper_row = next(r for r in plan if r["table"] == ext["table"] and r["method"] == ext["method"]
                     and r["source"] == ext["source"] and r["seed"] == ext["seed"] and not paper_tables.is_extension(r))
    # its own key (never resumed as the paper's run), the setting reaches the discriminator, the paper's does not
    assert paper_tables.run_key(ext) == paper_tables.run_key(paper_row).replace(
        f"-s{ext['seed']}-", f"-replay{ext['disc_replay']}-s{ext['seed']}-")
    assert paper_tables.oirl_settings(ext)["disc_replay"] == ext["disc_replay"] > 0
    assert paper_tables.oirl_settings(paper_row)["disc_replay"] == 0
    records = tmp_path / "records"
    records.mkdir()
    cell = lambda s, p: {"return_mean": 1.0, "return_std": 0.0, "episodes": 100, "success": s, "progress": p}  # noqa: E731
    for run, (s, p) in ((ext, (0.5, 0.8)), (paper_row, (0.0, 0.6))):
        record = {**run, "evals": {env: cell(s, p) for env in (run["source"], *run["targets"])},
                  "curve_eval_return": [[20480, 1.0]]}
        (records / f"{paper_tables.run_key(run)}.json").write_text(json.dumps(record))
    out = tmp_path / "RESULTS.md"
    paper_tables.main(["--report", "--records", str(records), "--out", str(out)])
    text = out.read_text()
    target = ext["targets"][0]
    table = text[text.index("## hierarchical table"):]
    # the paper's AIRL row holds the paper's run only
    airl_line = next(line for line in table.splitlines() if line.startswith("| AIRL | "))
    assert "0.50" not in airl_line and "0.00 (n=1)" in airl_line
    name = paper_tables.extension_row(ext)
    assert f"| {name} (seeds {ext['seed']}) | 0.50 / 0.80 (n=1) |" in table
    assert f"| AIRL (seeds {ext['seed']}) | 0.00 / 0.60 (n=1) |" in table
    assert f'hierarchical,"{name}",{target},{ext["seed"]},extension,0.5' in (tmp_path / "hierarchical_per_seed.csv").read_text()


def test_hierarchical_records_keep_option_paths_compact_and_report_the_sub_goals(tmp_path):
    path = {"xy": [[0.123456, 0.0], [5.987654, 0.5], [6.01, 5.9]], "option": [0, 1, 1]}
    res = {"mean": 0.0, "std": 0.0, "episodes": 100, "success": 0.5, "progress": 0.625,
           "progress_episodes": [0.2, 0.8, 0.9312, 0.6], "returns": [0.0],
           "option_traces": [[0, 1]], "options": {"option_share": [0.25, 0.75], "switches_per_episode": 1.0},
           "option_paths": [path] * 5,
           "switch_proximity": {"landmarks": [[6.0, 0.0], [6.0, 6.0]], "radius": 1.5, "switches": 4,
                                "near_fraction": 0.75, "uniform_fraction": 0.2}}
    cell = paper_tables.record_cell(res)
    assert "option_traces" not in cell and "returns" not in cell  # the record stays kilobytes
    assert len(cell["option_paths"]) == paper_tables.PATH_EPISODES_KEPT
    assert cell["option_paths"][0]["xy"] == [[0.12, 0.0], [5.99, 0.5], [6.01, 5.9]]
    records = tmp_path / "records"
    records.mkdir()
    run = next(r for r in paper_tables.plan() if r["table"] == "hierarchical" and r["method"] == "oIRL-2")
    (records / f"{paper_tables.run_key(run)}.json").write_text(json.dumps(
        {**run, "evals": {env: cell for env in [run["source"], *run["targets"]]}}))
    out = tmp_path / "RESULTS.md"
    paper_tables.main(["--report", "--records", str(records), "--out", str(out)])
    text = out.read_text()
    assert (f"- oIRL-2 seed {run['seed']} on {run['source']}: shares 25/75 %, 1.0 switches per episode, 75 % of them "
            f"at the sub-goals (20 % of the steps are)") in text
    assert "![hierarchical option paths](hierarchical_option_paths.png)" in text
    assert (tmp_path / "hierarchical_option_paths.png").stat().st_size > 0
    assert cell["progress"] == 0.625 and "Route progress (deterministic policy)" in text
    assert cell["progress_episodes"] == [0.2, 0.8, 0.93, 0.6]
    assert f"- oIRL-2 seed {run['seed']}: {run['source']} 0.70 (0.30–0.90)" in text
    progress_row = next(line for line in text.splitlines() if line.startswith("| oIRL-2 | 0.62 (n=1)"))
    assert progress_row.count("0.62 (n=1)") == len(run["targets"]) + 1


def test_backfill_progress_adds_it_only_where_the_re_evaluation_reproduces_the_record(tmp_path, monkeypatch, capsys):
    records, run_dir = tmp_path / "records", tmp_path / "runs"
    records.mkdir()
    learners = [r for r in paper_tables.plan() if r["table"] == "hierarchical" and r["method"] in ("AIRL", "oIRL-2")
                and r["seed"] == 0 and r["source"] == "AntMaze" and not paper_tables.is_extension(r)]
    envs = [learners[0]["source"], *learners[0]["targets"]]
    recorded = {env: {"return_mean": 0.0, "return_std": 0.0, "episodes": 100, "success": 0.0} for env in envs}
    for run, success in zip(learners, (0.0, 0.1)):  # the second's re-evaluation will not match its record
        key = paper_tables.run_key(run)
        (records / f"{key}.json").write_text(json.dumps({**run, "evals": {e: dict(c, success=success) for e, c in recorded.items()}}))
        (run_dir / key / paper_tables.CHECKPOINT).parent.mkdir(parents=True)
        (run_dir / key / paper_tables.CHECKPOINT).write_bytes(b"")
    monkeypatch.setattr(paper_tables, "train_policy", lambda run, where: (None, [], {}, None))
    monkeypatch.setattr(paper_tables, "evaluate_run", lambda run, actor: {
        e: dict(c, progress=0.5, progress_episodes=[0.5] * 100) for e, c in recorded.items()})
    paper_tables.backfill_progress(records, [tmp_path / "elsewhere", run_dir])
    first, second = (json.loads((records / f"{paper_tables.run_key(r)}.json").read_text()) for r in learners)
    assert all(c["progress"] == 0.5 and len(c["progress_episodes"]) == 100 for c in first["evals"].values())
    assert "progress_commit" in first
    assert not any("progress" in c for c in second["evals"].values())
    assert "differs from the record" in capsys.readouterr().out


def test_the_expert_run_that_others_wait_for_goes_first():
    plan = paper_tables.plan()
    pending = [r for r in plan if r["table"] in ("gait", "hierarchical")]
    ordered = paper_tables.gating_first(pending)
    assert ordered[0] == paper_tables.expert_run("hierarchical")  # one worker on the longest serial chain
    rest = [r for r in pending if r["method"] != "expert"]
    assert ordered[1:] == rest and rest[0]["table"] == "gait"  # the other worker keeps the plan's order


def test_workers_take_runs_that_became_possible_while_others_ran(tmp_path):
    """run_workers asks ``more`` for new runs only once a run has finished, passes the keys started so far, and
    starts no key twice (a failed run is not retried by the same call)."""
    from run_plan import run_workers

    script = tmp_path / "one.py"
    script.write_text("import json, sys, pathlib\nrun = json.loads(sys.argv[2])\n"
                      f"pathlib.Path({str(tmp_path)!r}, run['k']).write_text('done')\nsys.exit(run.get('rc', 0))\n")
    calls = []

    def more(started):
        calls.append(sorted(started))
        return [{"k": "a"}, {"k": "b", "rc": 1}] if len(calls) == 1 else [{"k": "b"}, {"k": "c"}]

    done = run_workers(str(script), [{"k": "a"}], lambda r: r["k"], workers=1, log_dir=tmp_path / "logs",
                       poll_s=0.05, more=more)
    assert done == [("a", 0), ("b", 1), ("c", 0)]
    assert calls == [["a"], ["a", "b"], ["a", "b", "c"]]
    assert all((tmp_path / k).read_text() == "done" for k in "abc")


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, dead but not yet reaped by whoever adopted it, does not)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
@pytest.mark.parametrize("tied", [True, False])
def test_a_runs_child_stops_when_the_process_that_started_it_is_killed(tmp_path, tied):
    """A worker killed outright (SIGKILL: no handler of its own runs) takes its training process with it when it
    started it with ``stops_with_parent()``; without, the child lives on (what the test would miss otherwise)."""
    parent = tmp_path / "parent.py"
    parent.write_text(
        "import subprocess, sys, time\n"
        f"sys.path.insert(0, {str(Path(__file__).resolve().parents[1] / 'benchmarks')!r})\n"
        "from run_plan import stops_with_parent\n"
        "kw = stops_with_parent() if sys.argv[1] == 'tied' else {}\n"
        "child = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(120)'], **kw)\n"
        "print(child.pid, flush=True)\n"
        "time.sleep(120)\n")
    proc = subprocess.Popen([sys.executable, str(parent), "tied" if tied else "free"], stdout=subprocess.PIPE,
                            text=True)
    child = int(proc.stdout.readline())
    try:
        assert _alive(child)
        proc.kill()
        proc.wait()
        deadline = time.monotonic() + (10.0 if tied else 1.0)  # a tied child ends within milliseconds
        while _alive(child) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _alive(child) is not tied
    finally:
        proc.stdout.close()
        if _alive(child):
            os.kill(child, signal.SIGKILL)


def test_the_driver_replans_for_runs_released_while_it_runs(tmp_path, monkeypatch):
    """The driver hands run_workers a re-plan that leaves out what was started (and none with --max-runs)."""
    seen = {}
    monkeypatch.setattr(paper_tables, "run_workers", lambda *a, **kw: seen.update(kw, pending=a[1]))
    monkeypatch.setattr(paper_tables, "expert_demonstrations", lambda *a, **kw: None)
    monkeypatch.setattr(paper_tables, "report", lambda args: None)
    argv = ["--tables", "maze", "--records", str(tmp_path / "records"), "--run-dir", str(tmp_path / "runs"),
            "--run-cache", str(tmp_path / "cache")]
    paper_tables.main(argv)
    keys = [paper_tables.run_key(r) for r in seen["pending"]]
    assert len(keys) == 40 and seen["more"] is not None
    assert [paper_tables.run_key(r) for r in seen["more"](set(keys[1:]))] == keys[:1]
    assert seen["more"](set(keys)) == []
    paper_tables.main([*argv, "--max-runs", "3"])
    assert len(seen["pending"]) == 3 and seen["more"] is None


def test_reward_transfer_has_a_ground_truth_control_at_the_same_horizon(tmp_path, monkeypatch):
    """PPO on each target's own reward with the reward-transfer runs' horizon and budget: it waits for nothing,
    trains with fixed_horizon, is not bundled, and is reported in the reward-transfer table only."""
    spec = paper_tables.TABLES["gait"]["reward_transfer"]
    control = [r for r in paper_tables.plan() if paper_tables.is_reward_transfer(r) and r["method"] == "ground truth"]
    assert {(r["targets"][0], r["seed"]) for r in control} == {(t, s) for t in ("BigAnt", "AmputatedAnt")
                                                                for s in spec["ground_truth_seeds"]}
    run = next(r for r in control if r["targets"] == ["BigAnt"] and r["seed"] == 0)
    assert paper_tables.run_key(run) == "gait-ground_truth-reward-BigAnt-s0-f1000000"
    assert (run["frames"], run["fixed_horizon"]) == (spec["frames"], True)
    assert paper_tables.held_back([run], policies=tmp_path) == ([run], [])  # no learned reward to wait for
    trained = {}

    def fake_gt(env_name, **kw):
        trained.update(kw, env=env_name)
        return "actor"

    monkeypatch.setattr(paper_tables, "ground_truth_policy", fake_gt)
    monkeypatch.setattr(paper_tables, "evaluate_on", lambda env, actor, n, seed: {"mean": 300.0, "std": 1.0, "episodes": n})
    evals = paper_tables.reward_transfer(run, tmp_path / "run", tmp_path)
    assert evals == {"BigAnt": {"return_mean": 300.0, "return_std": 1.0, "episodes": 100}}
    assert (trained["env"], trained["fixed_horizon"], trained["total_frames"]) == ("BigAnt", True, spec["frames"])
    records = tmp_path / "records"
    records.mkdir()
    gt = next(r for r in paper_tables.plan() if r["table"] == "gait" and r["method"] == "ground truth"
              and not paper_tables.is_reward_transfer(r) and r["targets"] == ["BigAnt"])
    for r, v in ((gt, 100.0), (run, 300.0)):
        record = {**r, "evals": {"BigAnt": {"return_mean": v, "return_std": 0.0, "episodes": 100}}, "curve_eval_return": []}
        (records / f"{paper_tables.run_key(r)}.json").write_text(json.dumps(record))
    out = tmp_path / "RESULTS.md"
    paper_tables.main(["--report", "--records", str(records), "--out", str(out)])
    text = out.read_text()
    assert "| ground truth | 100.00 (n=1) [142.9], 1.00 of GT |" in text  # the direct table's ground truth: the control not in it
    assert "| PPO on the target's own reward, same horizon and budget (seeds 0, 1) | 300.00 (n=1), 3.00 of GT |" in text
    ckpt = tmp_path / "runs" / paper_tables.run_key(run) / paper_tables.CHECKPOINT
    ckpt.parent.mkdir(parents=True)
    ckpt.write_bytes(b"x")  # a finished run directory: still not one to bundle
    assert paper_tables.bundle_finished(records, tmp_path / "runs", tmp_path / "policies") == []
    # nor are the hierarchical table's composed runs (SAC skill + planner), finished with a checkpoint
    for composed in (r for r in paper_tables.plan() if r["table"] == "hierarchical" and "body" in r):
        (records / f"{paper_tables.run_key(composed)}.json").write_text(json.dumps({**composed, "evals": {}}))
        ckpt = tmp_path / "runs" / paper_tables.run_key(composed) / paper_tables.CHECKPOINT
        ckpt.parent.mkdir(parents=True)
        ckpt.write_bytes(b"x")
    assert paper_tables.bundle_finished(records, tmp_path / "runs", tmp_path / "policies") == []


def test_a_skill_runs_selection_snapshots_move_through_the_run_cache(tmp_path):
    """--stash carries the snapshots of an unfinished SAC skill run that its selection will choose among (the
    window before its budget, not earlier ones) into the run cache; a fresh machine's driver puts them back beside
    its checkpoint; once the run has finished they leave the cache."""
    records, run_dir, cache, fresh = (tmp_path / d for d in ("records", "runs", "cache", "fresh"))
    records.mkdir()
    run = paper_tables.expert_run("hierarchical")
    key, budget = paper_tables.run_key(run), run["frames"]
    last = paper_tables.TABLES["hierarchical"]["skill_selection"]["last"]
    (run_dir / key / "checkpoints").mkdir(parents=True)
    (run_dir / key / "checkpoints" / "latest.pt").write_bytes(b"skill")
    (run_dir / key / "snapshots").mkdir()
    early, in_window = budget - last - 20_000, (budget - last + 20_000, budget - 20_000)
    for n in (early, *in_window):
        for suffix in (".pt", ".json"):
            (run_dir / key / "snapshots" / f"frames_{n}{suffix}").write_text(f"{n}{suffix}")
    args = ["--records", str(records), "--run-dir", str(run_dir), "--run-cache", str(cache)]
    paper_tables.main(["--stash", *args])
    assert sorted(p.name for p in (cache / key / "snapshots").iterdir()) == sorted(
        f"frames_{n}{s}" for n in in_window for s in (".pt", ".json"))
    pending = paper_tables.prepare_pending(paper_tables.argparse.Namespace(
        records=records, tables=["hierarchical"], expert_floor=None, policies=tmp_path / "policies", max_runs=0,
        workers=1, run_dir=fresh, run_cache=cache), quiet=True)
    assert run in pending
    assert [n for n, _ in paper_tables.skill_snapshots(fresh / key)] == list(in_window)
    assert (fresh / key / "snapshots" / f"frames_{in_window[0]}.json").read_text() == f"{in_window[0]}.json"
    (records / f"{key}.json").write_text(json.dumps({**run, "evals": {}, "bundled": []}))  # finished
    paper_tables.main(["--stash", *args])
    assert not (cache / key / "snapshots").exists()
    assert (cache / key / "checkpoints" / "latest.pt").is_file()  # below the floor: kept for a longer run


def test_a_learners_record_keeps_its_progress_curve_and_the_report_draws_it(tmp_path, monkeypatch):
    records = tmp_path / "results" / "paper_tables" / "records"  # train_one's MANIFEST goes to results/
    run = next(r for r in paper_tables.plan() if r["table"] == "hierarchical" and r["method"] == "AIRL")
    curves = {"curve_eval_return": [[20480.0, 0.0]], "curve_eval_progress": [[20480.0, 0.1], [40960.0, 0.3]]}
    monkeypatch.setattr(paper_tables, "train_policy", lambda run, where: (None, curves, {}, None))
    cell = {"return_mean": 0.0, "return_std": 0.0, "episodes": 100, "success": 0.0, "progress": 0.3}
    monkeypatch.setattr(paper_tables, "evaluate_run", lambda run, actor: {e: cell for e in [run["source"], *run["targets"]]})
    monkeypatch.setattr(paper_tables, "bundle_policy", lambda *a, **k: None)
    record = paper_tables.train_one(run, records, tmp_path / "runs")
    assert record["curve_eval_progress"] == curves["curve_eval_progress"]
    assert record["curve_eval_return"] == curves["curve_eval_return"]
    assert (tmp_path / "results" / "MANIFEST").is_file()
    out = tmp_path / "results" / "RESULTS.md"
    paper_tables.main(["--report", "--records", str(records), "--out", str(out)])
    assert "![hierarchical progress curves](paper_tables/hierarchical_progress_curves.png)" in out.read_text()
    assert (records.parent / "hierarchical_progress_curves.png").stat().st_size > 0


def test_learner_run_names_the_runs_a_benchmark_takes_and_wants_their_checkpoint(tmp_path):
    with pytest.raises(SystemExit, match="is not an oIRL/AIRL run of the plan; those are: maze-AIRL"):
        paper_tables.learner_run("hierarchical-expert-Ant-s0-f1200000", tmp_path)
    with pytest.raises(SystemExit, match="not an oIRL/AIRL run of the plan on Ant-Maze / Ant-Push; those are: hier"):
        paper_tables.learner_run("gait-AIRL-Ant-s0-f1024000", tmp_path, mazes_only=True)
    key = "hierarchical-AIRL-AntMaze-fixed_horizon-bound0.5-s0-f1024000"
    with pytest.raises(SystemExit, match="No checkpoint at .*checkpoints/latest.pt: pass the --run-dir"):
        paper_tables.learner_run(key, tmp_path)
    (tmp_path / key / "checkpoints").mkdir(parents=True)
    (tmp_path / key / "checkpoints" / "latest.pt").write_bytes(b"")
    run, where = paper_tables.learner_run(key, tmp_path, mazes_only=True)
    assert paper_tables.run_key(run) == key and where == tmp_path / key
    # without a run directory: its bundled policy, with its learned reward beside it
    policies = tmp_path / "policies"
    missing = f"No bundled policy and learned reward of {key} .*AntMaze/{key}.pt.*pass --run-dir"
    with pytest.raises(SystemExit, match=missing):
        paper_tables.learner_run(key, policies=policies)
    (policies / "AntMaze" / "rewards").mkdir(parents=True)
    (policies / "AntMaze" / f"{key}.pt").write_bytes(b"")
    with pytest.raises(SystemExit, match="No bundled policy and learned reward"):  # the policy alone is not enough
        paper_tables.learner_run(key, policies=policies)
    (policies / "AntMaze" / "rewards" / f"{key}.pt").write_bytes(b"")
    assert paper_tables.learner_run(key, policies=policies) == (run, policies / "AntMaze" / f"{key}.pt")
