"""OnPolicyTrainer.step: the iteration train() runs, callable on batches collected by a loop of one's own."""
import pytest
import torch
from torch._dynamo.utils import counters
from torchrl.collectors import Collector

from torchrl_oirl.envs import make_env, make_option_env
from torchrl_oirl.modules import make_option_actor_critic
from torchrl_oirl.objectives import PPOCLoss
from torchrl_oirl.trainers import NonFiniteBatchError, OnPolicyConfig, OnPolicyTrainer, seed_everything

K, BATCH = 2, 128


def _trainer(tmp_path, total=2 * BATCH):
    seed_everything(0)
    env_fn = lambda: make_option_env(make_env("GridWorld", num_envs=4), K)  # noqa: E731
    actor, critic = make_option_actor_critic(env_fn(), K, normalize_observations=True)
    config = OnPolicyConfig(total_frames=total, frames_per_batch=BATCH, epochs=2, minibatch_size=64, eval_every=0,
                            eval_episodes=1, progress=False)
    return OnPolicyTrainer(env_fn=env_fn, actor=actor, critic=critic, loss=PPOCLoss(actor, critic), config=config,
                           run_dir=tmp_path, logger="none"), env_fn


def test_step_trains_counts_and_updates_the_normaliser(tmp_path):
    trainer, env_fn = _trainer(tmp_path)
    norm = trainer.actor.observation_normalizer
    collector = Collector(env_fn(), trainer.actor, frames_per_batch=BATCH, total_frames=2 * BATCH)
    before = [p.detach().clone() for p in trainer.actor.parameters()]
    rows = [trainer.step(batch) for batch in collector]
    collector.shutdown()
    assert trainer.frames == 2 * BATCH and trainer.iteration == 2
    assert float(norm.count) == pytest.approx(2 * BATCH, abs=1e-3)  # after each update, as train() does
    assert any(not torch.equal(a, b.detach()) for a, b in zip(before, trainer.actor.parameters()))
    # the same metrics as a row of train()'s history, less what train() adds (evaluation, timing, frames)
    trained, _ = _trainer(tmp_path / "train")
    history = trained.train(resume=False)
    added = {"frames"} | {k for k in history[0] if k.startswith(("time/", "eval/"))}
    assert set(rows[0]) == set(history[0]) - added


def test_step_refuses_a_non_finite_batch(tmp_path):
    trainer, env_fn = _trainer(tmp_path)
    collector = Collector(env_fn(), trainer.actor, frames_per_batch=BATCH, total_frames=BATCH)
    batch = next(iter(collector))
    collector.shutdown()
    batch["next", "reward"][0, 0] = float("nan")
    with pytest.raises(NonFiniteBatchError, match="Iteration 1"):
        trainer.step(batch)


def test_compiled_update_is_the_eager_update(tmp_path):
    """config.compile runs the same minibatch maths (loss forward/backward, clipping, Adam) through torch.compile:
    after a whole update (2 epochs × 2 minibatches, options K=2) parameters and metrics match eager to rounding."""
    trainers = {}
    for mode in (False, True):
        trainer, env_fn = _trainer(tmp_path / str(mode))
        trainer.config.compile = mode
        trainers[mode] = trainer
    collector = Collector(env_fn(), trainers[False].actor, frames_per_batch=BATCH, total_frames=BATCH)
    batch = next(iter(collector))
    collector.shutdown()
    metrics, graphs = {}, {}
    for mode, trainer in trainers.items():
        b = batch.clone()
        trainer.loss.compute_advantage(b)
        torch.manual_seed(1)  # the same minibatch order
        before = counters["stats"]["unique_graphs"]
        metrics[mode] = trainer.update(b)
        graphs[mode] = counters["stats"]["unique_graphs"] - before
    assert graphs[False] == 0 and graphs[True] > 0  # compiled means compiled
    assert metrics[True].keys() == metrics[False].keys()
    for k, v in metrics[False].items():
        assert metrics[True][k] == pytest.approx(v, rel=1e-4, abs=1e-5), k
    for a, b in zip(trainers[False].actor.parameters(), trainers[True].actor.parameters()):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)
    assert any(not torch.equal(a, b) for a, b in zip(_trainer(tmp_path / "fresh")[0].actor.parameters(),
                                                      trainers[True].actor.parameters()))  # it did train
    with pytest.raises(ValueError, match="compile must be True or False"):
        OnPolicyConfig(compile="yes").validate()
