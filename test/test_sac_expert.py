"""recipes/train_expert_sac.py: the SAC actor is the exported OptionActor (same distribution, same parameters),
one update trains what it should, a toy run exports a loadable expert and resumes from its checkpoint, and
bad settings fail with messages that name the fix."""
from __future__ import annotations

import json

import pytest
import torch
from helpers import load_recipe
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_oirl.experts import load_expert
from torchrl_oirl.modules import make_option_actor_critic
from torchrl_oirl.runs import make_training_env
from torchrl_oirl.trainers import CheckpointError, evaluate_policy
from torchrl_oirl.trainers.on_policy import EVAL_SEED_OFFSET

sac = load_recipe("train_expert_sac")

ENV = "HalfCheetah"  # the smallest continuous env (17-dim observations, 6-dim actions)
HORIZON = 100  # episodes cut from 1000 steps to keep the runs short
TOY = ["--env", ENV, "--learning-starts", "200", "--batch-size", "32", "--eval-every", "300", "--eval-episodes", "2",
       "--final-episodes", "2", "--buffer-size", "1000", "--max-episode-steps", str(HORIZON), "--log-every", "100",
       "--checkpoint-every", "300", "--num-cells", "32", "32", "--q-num-cells", "32", "32", "--seed", "1"]


def _small_config(**kw) -> "sac.SACExpertConfig":
    return sac.SACExpertConfig(env=ENV, num_cells=(32, 32), q_num_cells=(32, 32), **kw)


# ---------------------------------------------------------------- the SAC actor is the option actor
def test_torchrl_tanh_normal_agrees_with_the_option_policy():
    env = make_training_env(ENV, 1, num_envs=8, seed=0)
    actor, loss, _, _ = sac.build_sac(env, _small_config())
    sac_actor = sac.make_sac_actor(actor, env.action_spec_unbatched)
    # the SAC actor holds the option actor's parameters, not copies
    assert {id(p) for p in actor.intra_option_policy.parameters()} == {id(p) for p in sac_actor.parameters()}
    assert {id(p) for p in actor.intra_option_policy.parameters()} <= {
        id(p) for p in loss.actor_network_params.values(True, True)}
    for p in actor.intra_option_policy.parameters():  # off the init: larger locs and scales
        p.data.normal_(0, 0.3)
    td = env.reset()
    td["observation"] = td["observation"] + torch.randn_like(td["observation"])
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        a_option = actor(td.clone())["action"]
        a_sac = sac_actor(td.clone())["action"]
    torch.testing.assert_close(a_sac, a_option, atol=1e-6, rtol=0)
    loc, scale = actor.intra_option_policy.params(td["observation"])
    out = sac_actor(td.clone())
    torch.testing.assert_close(out["loc"], loc[..., 0, :], atol=0, rtol=0)
    torch.testing.assert_close(out["scale"], scale[..., 0, :], atol=0, rtol=0)
    with set_exploration_type(ExplorationType.RANDOM):
        sampled = actor(td.clone())  # the option actor's own sample and log-prob
        dist = sac_actor.get_dist(td.clone())
        torch.testing.assert_close(dist.log_prob(sampled["action"]), sampled["action_log_prob"], atol=1e-4, rtol=1e-5)
        a, _ = dist.rsample_and_log_prob()  # and the other way round: TorchRL's sample scored by the policy
        option = torch.zeros(a.shape[:-1], dtype=torch.long)
        torch.testing.assert_close(actor.intra_option_policy.log_prob((loc, scale), option, a), dist.log_prob(a),
                                   atol=1e-4, rtol=1e-5)


# ---------------------------------------------------------------- one update
def test_one_update_trains_actor_q_and_alpha_and_polyak_averages_the_target():
    env = make_training_env(ENV, 1, num_envs=4, seed=0, max_episode_steps=16)
    cfg = _small_config(tau=0.05)
    actor, loss, updater, optimizer = sac.build_sac(env, cfg)
    batch = env.rollout(16, break_when_any_done=False).reshape(-1).select(*sac.STORED_KEYS)  # random actions
    intra = {k: v.clone() for k, v in actor.intra_option_policy.named_parameters()}
    selector = {k: v.clone() for k, v in actor.selector.named_parameters()}
    q = loss.qvalue_network_params.detach().clone()
    target = loss.target_qvalue_network_params.detach().clone()
    log_alpha = loss.log_alpha.detach().clone()
    assert q.shape == (2,) and not torch.equal(q.flatten_keys()["module.0.weight"][0],
                                               q.flatten_keys()["module.0.weight"][1])  # two distinct Q nets
    out = sac.sac_update(loss, updater, optimizer, batch)
    assert set(out.keys()) >= {"loss_actor", "loss_qvalue", "loss_alpha", "alpha", "entropy"}
    for k, p in actor.intra_option_policy.named_parameters():
        assert not torch.equal(p, intra[k]), f"actor parameter {k} was not updated"
    for k, p in actor.selector.named_parameters():  # one option: π_Ω is not part of SAC
        assert torch.equal(p, selector[k]), k
    q_new = loss.qvalue_network_params.detach()
    for k, v in q_new.items(True, True):
        assert not torch.equal(v, q.get(k)), f"Q parameter {k} was not updated"
    # the target moved only by Polyak averaging towards the updated Q networks
    expected = target.apply(lambda t, s: (1 - cfg.tau) * t + cfg.tau * s, q_new)
    for k, v in loss.target_qvalue_network_params.items(True, True):
        torch.testing.assert_close(v.detach(), expected.get(k), atol=1e-6, rtol=1e-5)
        assert not torch.equal(v.detach(), target.get(k))
    assert not torch.equal(loss.log_alpha.detach(), log_alpha)


# ---------------------------------------------------------------- a toy run: export, load, resume
@pytest.fixture(scope="module")
def toy_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("sac") / "run"
    export = run_dir / "HalfCheetah-sac.pt"
    result = sac.main([*TOY, "--total-frames", "600", "--run-dir", str(run_dir), "--export", str(export),
                       "--logger", "csv"])
    return run_dir, export, result, json.loads((run_dir / "results.json").read_text())


def test_toy_run_exports_a_loadable_expert(toy_run):
    run_dir, export, result, saved = toy_run
    assert saved == json.loads(json.dumps(result))
    assert result["algorithm"] == "sac" and result["frames"] == 600 and result["episodes"] == 2
    assert [f for f, _ in result["curve"]] == [300.0, 600.0]
    assert result["updates"] == 600 - 200 + 1  # one per env step from the learning_starts-th on
    assert (run_dir / "curve.csv").read_text().splitlines()[0] == "frames,return_mean,return_std"
    assert (run_dir / "checkpoints" / "latest.pt").is_file()
    assert (run_dir / "expert-sac-HalfCheetah" / "scalars" / "eval" / "return_mean.csv").is_file()
    # the expert file rebuilds the trained actor: same episodes as the recipe's final evaluation
    env = make_training_env(ENV, 1, num_envs=2, max_episode_steps=HORIZON)
    expert, meta = load_expert(export, env, env_name=ENV)
    assert meta["algorithm"] == "sac" and meta["commit"] and meta["command"].startswith("python ")
    assert expert.intra_option_policy.module.state_dependent_scale
    env.set_seed(1 + EVAL_SEED_OFFSET)
    returns = evaluate_policy(env, expert, 2, deterministic=True)["returns"]
    assert returns.shape == (2,)
    assert float(returns.mean()) == pytest.approx(result["final_return_mean"], abs=1e-4)


def test_rerun_resumes_from_the_checkpoint(toy_run):
    run_dir, _, first, _ = toy_run
    second = sac.main([*TOY, "--total-frames", "900", "--run-dir", str(run_dir), "--logger", "csv"])
    assert second["frames"] == 900
    assert second["curve"][:2] == first["curve"] and [f for f, _ in second["curve"]] == [300.0, 600.0, 900.0]
    # continued: the refill phase (learning_starts frames, no updates), then one update per step
    assert second["updates"] == first["updates"] + (900 - 600 - 200 + 1)
    rows = (run_dir / "expert-sac-HalfCheetah" / "scalars" / "eval" / "return_mean.csv").read_text().splitlines()
    assert len(rows) == 3  # each evaluation logged once
    # the same command again: nothing left to train, straight to the final evaluation
    third = sac.main([*TOY, "--total-frames", "900", "--run-dir", str(run_dir), "--logger", "none"])
    assert third["frames"] == 900 and third["updates"] == second["updates"]
    assert third["final_return_mean"] == pytest.approx(second["final_return_mean"], abs=1e-5)
    # the checkpoint names the actor's architecture: what rebuilds it without the recipe's config
    state = torch.load(run_dir / "checkpoints" / "latest.pt", map_location="cpu", weights_only=False)
    env = make_training_env(ENV, 1, num_envs=1, max_episode_steps=HORIZON)
    rebuilt, _ = make_option_actor_critic(env, 1, **state["arch"])
    rebuilt.load_state_dict(state["actor"])
    # a resume under other free settings (a curriculum) keeps the record of each and where it took over
    fourth = sac.main([*TOY, "--total-frames", "1200", "--run-dir", str(run_dir), "--logger", "none",
                       "--learning-starts", "100"])
    assert [(c["from_frames"], c["learning_starts"], c["total_frames"]) for c in fourth["configs"]] == [
        (0, 200, 600), (600, 200, 900), (900, 100, 1200)]
    # a checkpoint of another architecture is refused, not silently mixed
    with pytest.raises(CheckpointError, match="not a checkpoint of this SAC run"):
        sac.main([*TOY, "--total-frames", "1200", "--run-dir", str(run_dir), "--num-cells", "16", "16",
                  "--logger", "none"])


# ---------------------------------------------------------------- bad inputs
@pytest.mark.parametrize("kw, message", [
    ({"batch_size": 0}, r"batch_size must be >= 1, got 0; pass --batch-size 1"),
    ({"utd": 0.0}, r"utd \(gradient steps per env step\) must be > 0, got 0.0; pass e.g. --utd 1"),
    ({"utd": -1.0}, r"utd .* must be > 0"),
    ({"learning_starts": -1}, r"learning_starts must be >= 0, got -1; pass --learning-starts 0"),
    ({"tau": 0.0}, r"tau must be in \(0, 1\]"),
    ({"num_cells": ()}, r"num_cells and q_num_cells must be non-empty"),
    ({"env": "Antt"}, r"Unknown environment 'Antt': did you mean 'Ant'\?"),
    ({"env": "GridWorld"}, r"SAC needs a continuous action space; use recipes/train_expert.py \(PPO\)"),
    ({"env": "LavaCrossing-M"}, r"'LavaCrossing-M' has a discrete action space"),
    ({"goals_per_episode": 3}, r"goals_per_episode applies to the AntGoal envs .* not 'Ant'; leave it at 0"),
    ({"env": "AntGoal", "goals_per_episode": -1}, r"goals_per_episode must be >= 0, got -1"),
    ({"env": "AntGoal", "healthy_reward": 1.0}, r"pays the skill to avoid its goal.*--goals-per-episode 1000"),
    ({"healthy_reward": float("nan")}, r"healthy_reward must be a finite number"),
    ({"ctrl_cost_weight": -0.5}, r"ctrl_cost_weight must be a finite number >= 0, got -0.5; e.g. --ctrl-cost-weight 0.1"),
    ({"ctrl_cost_weight": float("inf")}, r"ctrl_cost_weight must be a finite number >= 0"),
    ({"action_bound": 0.0}, r"action_bound must be a finite number > 0, got 0.0; e.g. --action-bound 0.6"),
    ({"action_bound": float("nan")}, r"action_bound must be a finite number > 0"),
    ({"healthy_z_margin": -0.1}, r"healthy_z_margin must be a finite number >= 0 \(metres\), got -0.1"),
])
def test_bad_settings_name_the_field_and_the_fix(kw, message):
    cfg = sac.SACExpertConfig(**kw)
    with pytest.raises(ValueError, match=message):
        cfg.validate()


def test_bad_settings_on_the_command_line_are_usage_errors(capsys):
    with pytest.raises(SystemExit) as err:
        sac.main(["--env", "GridWorld"])
    assert err.value.code == 2
    assert "SAC needs a continuous action space; use recipes/train_expert.py (PPO)" in capsys.readouterr().err


def test_healthy_reward_reaches_the_env(tmp_path):
    ok = sac.SACExpertConfig(env="AntGoal", goals_per_episode=1000, healthy_reward=1.0)
    ok.validate()  # goals replaced when reached: the bonus no longer competes with reaching them
    with pytest.raises(TypeError, match=r"Unknown parameter\(s\) \['healthy_reward'\] for environment 'HalfCheetah'"):
        sac.main(["--preset", "smoke", "--env", "HalfCheetah", "--healthy-reward", "1", "--run-dir", str(tmp_path)])


@pytest.mark.parametrize("flag,value,attr,set_to,default", [
    ("--ctrl-cost-weight", "0.1", "ctrl_cost_weight", 0.1, 0.005),
    ("--healthy-upright", "true", "healthy_upright", True, False),
    ("--healthy-z-margin", "0.1", "healthy_z_range", (0.2, 0.9), (0.2, 1.0))])
def test_env_setting_reaches_the_env(tmp_path, monkeypatch, flag, value, attr, set_to, default):
    """--ctrl-cost-weight / --healthy-upright / --healthy-z-margin set the env's control cost / upright rule /
    healthy heights (the training, evaluation and final evaluation envs); unset, the env keeps its own (the
    paper's)."""
    built = []
    real = sac.with_healthy_z_margin

    def spy(env, margin):  # called on every env the recipe builds, after it is built
        real(env, margin)
        value = getattr(env.base_env, attr)
        built.append(tuple(round(v, 6) for v in value) if isinstance(value, tuple) else value)

    monkeypatch.setattr(sac, "with_healthy_z_margin", spy)
    sac.main(["--preset", "smoke", "--env", "AntGoal", "--goals-per-episode", "1000", flag, value,
              "--healthy-reward", "1.0", "--total-frames", "200", "--learning-starts", "100", "--eval-every", "0",
              "--final-episodes", "1", "--max-episode-steps", "20", "--run-dir", str(tmp_path / "a")])
    assert built and set(built) == {set_to}
    built.clear()
    sac.main(["--preset", "smoke", "--env", "AntGoal", "--total-frames", "200", "--learning-starts", "100",
              "--eval-every", "0", "--final-episodes", "1", "--max-episode-steps", "20", "--run-dir", str(tmp_path / "b")])
    assert built and set(built) == {default}


@pytest.mark.parametrize("argv", [["--ctrl-cost-weight", "0.5", "--healthy-reward", "1.0"],  # 0.5 x 8 = 4 >= 1
                                  ["--ctrl-cost-weight", "0.00625"]])  # x 8 = 0.05, the Ant's own bonus
def test_a_control_cost_that_makes_ending_the_episode_pay_is_refused(tmp_path, argv):
    """A saturated action costing the healthy bonus or more pays the policy to end its episodes (the AntGoal skill
    learned to, at 0.5 with a bonus of 1.0): refused, naming the bound, before the run directory's config is
    touched."""
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "config.json").write_text("{}")
    with pytest.raises(ValueError, match=r"saturated action would cost more than staying alive pays.*Keep "
                                         r"ctrl_cost_weight below healthy_reward / 8"):
        sac.main(["--preset", "smoke", "--env", "AntGoal", "--goals-per-episode", "1000", *argv,
                  "--run-dir", str(run_dir)])
    assert (run_dir / "config.json").read_text() == "{}"


def test_presets_parse():
    smoke = sac.parse_config(sac.SACExpertConfig, ["--preset", "smoke"], presets=sac.PRESETS, quiet=True)
    assert smoke.total_frames < 10_000 and smoke.max_episode_steps > 0
    paper = sac.parse_config(sac.SACExpertConfig, ["--preset", "paper"], presets=sac.PRESETS, quiet=True)
    assert (paper.total_frames, paper.batch_size, paper.gamma, paper.tau, paper.learning_starts) == (
        1_000_000, 256, 0.99, 0.005, 5000)


def test_a_sac_goal_policy_drives_the_waypoint_expert(tmp_path):
    """A SAC-trained AntGoal policy (state-dependent scale) is a locomotion skill like a PPO one: saved in a
    waypoint expert, it loads back and acts identically."""
    from torchrl_oirl.experts.waypoint import WaypointExpert, WaypointPlanner, save_waypoint_expert

    env = make_training_env("AntGoal", 1, num_envs=2, seed=0)
    cfg = sac.SACExpertConfig(env="AntGoal", num_cells=(32, 32), q_num_cells=(32, 32))
    actor, _, _, _ = sac.build_sac(env, cfg)
    maze = make_training_env("AntMaze", 1, num_envs=2, seed=0)
    planner = WaypointPlanner.for_env(maze)
    path = save_waypoint_expert(tmp_path / "AntMaze.pt", actor, env_name="AntMaze", goal_env_name="AntGoal",
                                arch=sac.expert_arch(cfg), planner=planner)
    loaded, _ = load_expert(path, maze, env_name="AntMaze")
    td = maze.reset()
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        torch.testing.assert_close(loaded(td.clone())["action"], WaypointExpert(planner, actor)(td.clone())["action"])


def test_an_action_bound_holds_from_the_start_and_over_a_resume(tmp_path):
    """--action-bound b: the policy acts within [-b, b] (its exported expert too), and a run resumed with another
    bound acts within the new one (the bounds are buffers: the checkpoint's must not come back)."""
    from torchrl_oirl.experts.store import load_expert
    from torchrl_oirl.runs import make_training_env

    run = tmp_path / "run"
    common = ["--preset", "smoke", "--env", "AntGoal", "--goals-per-episode", "1000", "--learning-starts", "100",
              "--eval-every", "0", "--final-episodes", "1", "--max-episode-steps", "20", "--run-dir", str(run)]
    sac.main([*common, "--total-frames", "200", "--export", str(tmp_path / "a.pt")])
    env = make_training_env("AntGoal", 1, num_envs=4, seed=0)
    unbounded, _ = load_expert(tmp_path / "a.pt", env)
    assert unbounded.intra_option_policy.high.tolist() == [1.0] * 8
    sac.main([*common, "--total-frames", "400", "--action-bound", "0.6", "--export", str(tmp_path / "b.pt")])
    state = torch.load(run / "checkpoints" / "latest.pt", map_location="cpu", weights_only=False)
    assert state["frames"] == 400 and state["configs"][-1]["action_bound"] == 0.6
    bounds = [v for k, v in {**state["actor"], **state["loss"]}.items() if k.endswith("intra_option_policy.high")]
    assert len(bounds) == 2 and all(torch.allclose(b, torch.full((8,), 0.6)) for b in bounds)
    bounded, _ = load_expert(tmp_path / "b.pt", env)
    td = env.reset()
    for _ in range(5):
        td = bounded(td)
        assert td["action"].abs().max() <= 0.6 + 1e-6
        td = env.step(td)["next"]


def test_init_from_fine_tunes_another_runs_networks_on_another_body(tmp_path, capsys):
    """--init-from: a run on BigAntGoal starts from an AntGoal run's networks (actor, Q networks, targets, α; not
    its frames, optimiser or curve), fills its buffer with that policy (updates from learning_starts on, no random
    phase) and keeps this run's action bound; its record and checkpoint say where it started, a resume keeps that,
    and a checkpoint that does not fit is refused with the reason."""
    common = ["--preset", "smoke", "--goals-per-episode", "1000", "--learning-starts", "100", "--eval-every", "0",
              "--final-episodes", "1", "--max-episode-steps", "20"]
    sac.main([*common, "--env", "AntGoal", "--total-frames", "200", "--run-dir", str(tmp_path / "ant")])
    source = tmp_path / "ant" / "checkpoints" / "latest.pt"
    src = torch.load(source, map_location="cpu", weights_only=False)
    run = tmp_path / "big"
    args = [*common, "--env", "BigAntGoal", "--total-frames", "300", "--learning-starts", "1000", "--action-bound",
            "0.6", "--init-from", str(source), "--run-dir", str(run)]
    # learning_starts beyond the budget: no update, so the networks are the source's, bounds aside
    capsys.readouterr()
    first = sac.main(args)
    phases = [line.split()[3] for line in capsys.readouterr().out.splitlines() if line.startswith("[sac] frames")]
    assert phases == ["refill"]  # the loaded policy fills the buffer: no uniform-random phase
    state = torch.load(run / "checkpoints" / "latest.pt", map_location="cpu", weights_only=False)
    for name, value in src["loss"].items():
        if not name.endswith(sac._BOUNDS):
            torch.testing.assert_close(state["loss"][name], value, msg=name)
    assert [k for k, v in state["actor"].items() if k.endswith("intra_option_policy.high")
            and torch.allclose(v, torch.full((8,), 0.6))]
    assert first["updates"] == 0 and first["frames"] == 300 and first["curve"] == []
    assert first["init_from"] == {"path": str(source), "env": "AntGoal", "frames": 200, "run_id": src["run_id"]}
    assert state["init_from"] == first["init_from"]
    # updates start at learning_starts as usual
    second = sac.main([*args[:-2], "--run-dir", str(tmp_path / "big2"), "--learning-starts", "100"])
    assert second["updates"] == 300 - 100 + 1
    # a resume keeps the record of where the run started
    third = sac.main([*args, "--total-frames", "400"])
    assert third["init_from"] == first["init_from"] and third["frames"] == 400
    # another architecture, or not a file, is refused with the fix
    with pytest.raises(CheckpointError, match=r"not a SAC checkpoint of this architecture.*--num-cells"):
        sac.main([*args[:-2], "--run-dir", str(tmp_path / "c"), "--num-cells", "16", "16"])
    with pytest.raises(CheckpointError, match=r"trained on AntGoal\) does not fit HalfCheetah"):
        sac.main(["--preset", "smoke", "--env", "HalfCheetah", "--init-from", str(source), "--run-dir",
                  str(tmp_path / "d")])
    with pytest.raises(CheckpointError, match=r"--init-from 'nope.pt' is not a file"):
        sac.main([*args[:-4], "--init-from", "nope.pt", "--run-dir", str(tmp_path / "e")])
    # ... but a resumed run reads its own checkpoint, not the one it started from
    third_again = sac.main([*args[:-4], "--init-from", "nope.pt", "--run-dir", str(run), "--total-frames", "400"])
    assert third_again["init_from"] == first["init_from"]


def test_a_healthy_z_margin_needs_a_height_range_and_room_in_it(tmp_path):
    """--healthy-z-margin on an env without a torso-height range, or one that leaves no healthy height, is refused
    with the reason; on BigAntGoal it lowers BigAnt's own range."""
    from torchrl_oirl.runs import make_training_env

    with pytest.raises(ValueError, match=r"healthy_z_margin 0.8 leaves no healthy height: the body's range is "
                                         r"\[0.2, 1\]; pass less than 0.8"):
        sac.with_healthy_z_margin(make_training_env("AntGoal", 1, num_envs=1), 0.8)
    with pytest.raises(ValueError, match=r"healthy_z_margin applies to the Ant bodies' envs.*Leave it at 0"):
        sac.main(["--preset", "smoke", "--env", "HalfCheetah", "--healthy-z-margin", "0.1", "--run-dir",
                  str(tmp_path)])
    env = make_training_env("BigAntGoal", 1, num_envs=1)
    low, high = env.base_env.healthy_z_range
    sac.with_healthy_z_margin(env, 0.1)
    assert env.base_env.healthy_z_range == pytest.approx((low, high - 0.1))


def test_snapshots_are_loadable_experts_of_the_policy_at_their_frames(tmp_path):
    """--snapshot-every N: the policy every N frames as an expert file under snapshots/ (frames in its metadata),
    the last one the very policy the run exports."""
    from torchrl_oirl.experts.store import load_expert
    from torchrl_oirl.runs import make_training_env

    run = tmp_path / "run"
    sac.main(["--preset", "smoke", "--env", "AntGoal", "--goals-per-episode", "1000", "--learning-starts", "100",
              "--eval-every", "0", "--final-episodes", "1", "--max-episode-steps", "20", "--total-frames", "300",
              "--snapshot-every", "100", "--run-dir", str(run), "--export", str(tmp_path / "final.pt")])
    assert sorted(p.name for p in (run / "snapshots").glob("*.pt")) == [f"frames_{n}.pt" for n in (100, 200, 300)]
    env = make_training_env("AntGoal", 1, num_envs=2, seed=0)
    first, meta = load_expert(run / "snapshots" / "frames_100.pt", env)
    last, _ = load_expert(run / "snapshots" / "frames_300.pt", env)
    final, _ = load_expert(tmp_path / "final.pt", env)
    assert meta["frames"] == 100 and meta["env"] == "AntGoal" and meta["algorithm"] == "sac"
    for name, value in final.state_dict().items():
        torch.testing.assert_close(last.state_dict()[name], value)
    assert any(not torch.equal(first.state_dict()[k], v) for k, v in final.state_dict().items())
