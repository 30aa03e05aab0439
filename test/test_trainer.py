"""On-policy trainer: smoke run, checkpoint round trip, resume, corrupt checkpoints, loggers."""
import json
from pathlib import Path

import pytest
import torch
from torchrl.envs import GymEnv

from torchrl_oirl.envs.option_carry import make_option_env
from torchrl_oirl.modules import make_option_actor_critic
from torchrl_oirl.objectives import PPOCLoss
from torchrl_oirl.trainers import CheckpointError, OnPolicyConfig, OnPolicyTrainer, load_checkpoint


def _trainer(tmp_path, k=2, total=1024, logger="csv", **cfg):
    env_fn = lambda: make_option_env(GymEnv("Pendulum-v1"), k)  # noqa: E731
    actor, critic = make_option_actor_critic(env_fn(), k)
    config = OnPolicyConfig(total_frames=total, frames_per_batch=256, epochs=2, minibatch_size=64,
                            eval_every=0, eval_episodes=1, checkpoint_every=1, progress=False, **cfg)
    return OnPolicyTrainer(env_fn=env_fn, actor=actor, critic=critic, loss=PPOCLoss(actor, critic),
                           config=config, run_dir=tmp_path, logger=logger, exp_name="t")


def test_smoke_run_logs_and_checkpoints(tmp_path):
    tr = _trainer(tmp_path, total=2048)
    history = tr.train()
    assert tr.frames == 2048 and tr.iteration == 8
    assert any("train/loss_objective" in h for h in history)
    assert "eval/return_mean" in history[-1]
    assert (tmp_path / "checkpoints" / "latest.pt").is_file()
    csvs = list((tmp_path / "t").rglob("*.csv"))
    assert any("loss_objective" in p.name for p in csvs)


def test_checkpoint_round_trip_and_resume(tmp_path):
    tr = _trainer(tmp_path, total=512)
    tr.train()
    state = load_checkpoint(tmp_path / "checkpoints" / "latest.pt")
    tr2 = _trainer(tmp_path, total=1024)
    assert tr2.resume()
    for (n, a), (_, b) in zip(tr.actor.state_dict().items(), tr2.actor.state_dict().items()):
        assert torch.equal(a, b), n
    opt1, opt2 = tr.optimizer.state_dict(), tr2.optimizer.state_dict()
    for i in opt1["state"]:
        assert torch.equal(opt1["state"][i]["exp_avg"], opt2["state"][i]["exp_avg"])
    assert tr2.frames == state["frames"] == 512 and tr2.iteration == 2
    run_id = tr2.run_id
    tr2.train()  # continues the same run up to 1024 frames
    assert tr2.frames == 1024 and tr2.iteration == 4 and tr2.run_id == run_id
    assert len([h for h in tr2.history if "train/loss_objective" in h]) == 4


def test_corrupt_or_mismatched_checkpoint_errors(tmp_path):
    tr = _trainer(tmp_path, total=256)
    tr.train()
    path = tmp_path / "checkpoints" / "latest.pt"
    good = path.read_bytes()
    path.write_bytes(good[: len(good) // 2])
    with pytest.raises(CheckpointError, match="corrupt"):
        _trainer(tmp_path).resume()
    path.write_bytes(good)
    with pytest.raises(CheckpointError, match="options"):
        _trainer(tmp_path, k=3).resume()


def test_checkpoint_refuses_arbitrary_pickles(tmp_path):
    import pickle

    class Evil:
        def __reduce__(self):
            return (print, ("pwned",))

    path = tmp_path / "checkpoints" / "latest.pt"
    path.parent.mkdir(parents=True)
    torch.save({"format": 1, "x": Evil()}, path, pickle_module=pickle)
    with pytest.raises(CheckpointError):
        load_checkpoint(path)


def test_bad_config_values():
    with pytest.raises(ValueError, match="frames_per_batch"):
        OnPolicyConfig(frames_per_batch=0).validate()
    with pytest.raises(ValueError, match="minibatch_size"):
        OnPolicyConfig(frames_per_batch=64, minibatch_size=128).validate()
    with pytest.raises(ValueError, match="lr"):
        OnPolicyConfig(lr=-1.0).validate()


def test_wandb_offline_writes_run_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.delenv("WANDB_API_KEY", raising=False)
    tr = _trainer(tmp_path, total=256, logger="wandb")
    tr.train()
    tr.logger.experiment.finish()
    runs = list((tmp_path / "wandb").glob("offline-run-*"))
    assert runs, list(tmp_path.rglob("*"))[:20]


def test_multisync_collector_scale_out(tmp_path):
    from torchrl_oirl.runs.common import make_collector_fn

    env_fn = lambda: make_option_env(GymEnv("Pendulum-v1"), 2)  # noqa: E731
    actor, critic = make_option_actor_critic(env_fn(), 2)
    config = OnPolicyConfig(total_frames=256, frames_per_batch=128, epochs=1, minibatch_size=128,
                            eval_every=0, eval_episodes=1, checkpoint_every=1, progress=False)
    tr = OnPolicyTrainer(env_fn=env_fn, actor=actor, critic=critic, loss=PPOCLoss(actor, critic), config=config,
                         run_dir=tmp_path, logger="none", collector_fn=make_collector_fn("multisync", 2))
    tr.train()
    assert tr.frames == 256
    with pytest.raises(ValueError, match="Unknown collector"):
        make_collector_fn("bogus")


@pytest.mark.parametrize("collector", ["single", "multisync"])
def test_ppo_ratio_is_one_on_the_first_minibatch(tmp_path, collector):
    """The stored log-probs and the PPO re-scoring see the same normaliser statistics: they move only
    after the update phase (and reach the worker processes with the weights)."""
    from torchrl_oirl.runs.common import make_collector_fn

    env_fn = lambda: make_option_env(GymEnv("Pendulum-v1"), 2)  # noqa: E731
    actor, critic = make_option_actor_critic(env_fn(), 2, normalize_observations=True)
    config = OnPolicyConfig(total_frames=384, frames_per_batch=128, epochs=1, minibatch_size=64,
                            eval_every=0, eval_episodes=1, checkpoint_every=10, progress=False)
    tr = OnPolicyTrainer(env_fn=env_fn, actor=actor, critic=critic, loss=PPOCLoss(actor, critic), config=config,
                         run_dir=tmp_path, logger="none", collector_fn=make_collector_fn(collector, 2))
    log_ratios, counts = [], []
    update = tr.update

    def spy(batch):
        flat = batch.reshape(-1)
        with torch.no_grad():  # what PPOCLoss takes the ratio of, before any optimiser step
            old = flat["action_log_prob"]
            # relative to the log-prob's size: re-scoring goes through atanh of the stored action, so
            # float32 rounds it by ~1 ulp (the old order, statistics moved before the update, gave 0.06-0.48)
            diff = (actor.evaluate(flat)["action_log_prob"] - old).abs() / (1 + old.abs())
            log_ratios.append(float(diff.max()))
        counts.append(float(actor.observation_normalizer.count))
        return update(batch)

    tr.update = spy
    tr.train()
    assert len(log_ratios) == 3
    assert max(log_ratios) <= 1e-6, log_ratios
    assert counts[0] < counts[1] < counts[2]  # the statistics do move, between iterations


def test_non_finite_batch_raises_naming_iteration_key_and_count(tmp_path):
    from torchrl_oirl.envs.gridworld import GridWorldEnv
    from torchrl_oirl.trainers import NonFiniteBatchError

    table = torch.zeros(16)
    table[5] = float("nan")
    env_fn = lambda: make_option_env(GridWorldEnv(num_envs=2, reward_table=table), 1)  # noqa: E731
    actor, critic = make_option_actor_critic(env_fn(), 1)
    config = OnPolicyConfig(total_frames=512, frames_per_batch=256, epochs=1, minibatch_size=64,
                            eval_every=0, eval_episodes=1, checkpoint_every=1, progress=False)
    tr = OnPolicyTrainer(env_fn=env_fn, actor=actor, critic=critic, loss=PPOCLoss(actor, critic), config=config,
                         run_dir=tmp_path, logger="none")
    with pytest.raises(NonFiniteBatchError, match=r"Iteration 1: .*\d+ non-finite .*\('next', 'reward'\).*check") as info:
        tr.train()
    assert isinstance(info.value, RuntimeError)
    assert not (tmp_path / "checkpoints" / "latest.pt").exists()  # nothing was trained on it or saved


def test_termination_lr_gets_its_own_param_group_and_options_are_logged(tmp_path):
    from torchrl_oirl.envs.gridworld import GridWorldEnv
    from torchrl_oirl.envs.option_carry import make_option_env
    from torchrl_oirl.modules import make_option_actor_critic
    from torchrl_oirl.objectives import PPOCLoss
    from torchrl_oirl.trainers import OnPolicyConfig, OnPolicyTrainer

    env_fn = lambda: make_option_env(GridWorldEnv(num_envs=4, seed=0), 2)  # noqa: E731
    actor, critic = make_option_actor_critic(env_fn(), 2)
    cfg = OnPolicyConfig(total_frames=64, frames_per_batch=32, epochs=1, eval_episodes=2, progress=False,
                         termination_lr=1e-6)
    trainer = OnPolicyTrainer(env_fn=env_fn, actor=actor, critic=critic, loss=PPOCLoss(actor, critic), config=cfg,
                              run_dir=tmp_path, logger="none")
    groups = trainer.optimizer.param_groups
    assert [g["lr"] for g in groups] == [cfg.lr, 1e-6]
    assert {id(p) for p in groups[1]["params"]} == {id(p) for p in actor.termination_parameters()}
    assert not {id(p) for p in actor.termination_parameters()} & {id(p) for p in actor.selector.parameters()}
    history = trainer.train()
    rows = [h for h in history if "train/loss_objective" in h]
    assert all(0 <= h["options/share_0"] <= 1 and "options/switches_per_episode" in h for h in rows)
    with pytest.raises(ValueError, match="termination_lr"):
        OnPolicyConfig(termination_lr=0.0).validate()


def test_eval_metrics_get_each_episodes_final_entry_and_are_logged_under_eval(tmp_path):
    seen = []

    def final_angle(env, finals):  # Pendulum's observation: cos θ, sin θ, θ̇
        seen.append(finals.shape)
        return {"final_cos": finals[:, 0].mean()}

    env_fn = lambda: make_option_env(GymEnv("Pendulum-v1"), 1)  # noqa: E731
    actor, critic = make_option_actor_critic(env_fn(), 1)
    config = OnPolicyConfig(total_frames=512, frames_per_batch=256, epochs=1, minibatch_size=64, eval_every=1,
                            eval_episodes=2, checkpoint_every=1, progress=False)
    tr = OnPolicyTrainer(env_fn=env_fn, actor=actor, critic=critic, loss=PPOCLoss(actor, critic), config=config,
                         run_dir=tmp_path, exp_name="t", eval_metrics=final_angle, eval_final_key="observation")
    history = tr.train()
    evals = [h for h in history if "eval/return_mean" in h]
    assert evals and all(-1.0 <= h["eval/final_cos"] <= 1.0 for h in evals)
    assert seen[0] == (2, 3) and len(seen) == len(evals)
    with pytest.raises(TypeError, match="eval_metrics must be a callable"):
        OnPolicyTrainer(env_fn=env_fn, actor=actor, critic=critic, loss=PPOCLoss(actor, critic), config=config,
                        run_dir=tmp_path, eval_metrics={"success": 1.0})
