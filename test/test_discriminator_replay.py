"""The discriminator's replay of past batches (DiscriminatorHook(replay_batches=n), AIRL's fusion)."""
import pytest
import torch
from tensordict import TensorDict
from torchrl.collectors import Collector

from torchrl_oirl.envs.gridworld import GridWorldEnv
from torchrl_oirl.envs.option_carry import make_option_env
from torchrl_oirl.modules import OptionAIRLDiscriminator, make_option_actor_critic
from torchrl_oirl.modules.intra_option import gather_option
from torchrl_oirl.objectives import OIRLLoss, PPOCLoss, RecursiveDiscriminatorLoss
from torchrl_oirl.trainers import OnPolicyConfig, OnPolicyTrainer
from torchrl_oirl.trainers.checkpoint import load_checkpoint
from torchrl_oirl.trainers.oirl_hook import DiscriminatorHook

K, N = 2, 32  # options, transitions per batch (4 envs x 8 steps)


def gridworld(n: int = 4) -> GridWorldEnv:
    return GridWorldEnv(num_envs=n, terminal_cells=(5,), seed=0)


def expert(n: int = 64) -> TensorDict:
    env = gridworld()
    cells, actions = torch.randint(0, 16, (n,)), torch.randint(0, 4, (n,))
    nxt = env.next_cell(cells, actions)
    one_hot = torch.nn.functional.one_hot
    return TensorDict({"observation": one_hot(cells, 16).float(), "action": actions,
                       "next": {"observation": one_hot(nxt, 16).float(),
                                "terminated": env.terminal[nxt].unsqueeze(-1)}}, [n])


def pieces(replay_batches: int, depth: int = 1):
    torch.manual_seed(0)
    env = make_option_env(gridworld(), K)
    actor, critic = make_option_actor_critic(env, K)
    disc = OptionAIRLDiscriminator(16, K, state_only=True)
    d_loss = RecursiveDiscriminatorLoss(disc, actor, depth=depth, lookahead_env_fn=gridworld)
    oirl = OIRLLoss(PPOCLoss(actor, critic), disc)
    hook = DiscriminatorHook(d_loss, oirl, expert(), replay_batches=replay_batches)
    return env, actor, critic, d_loss, oirl, hook


def batches(env, actor, count: int):
    return list(Collector(env, actor, frames_per_batch=N, total_frames=N * count))


def generated_sizes(d_loss) -> list[int]:
    """Records the size of the generated side of every call of ``d_loss``."""
    sizes = []
    d_loss.register_forward_pre_hook(lambda module, args: sizes.append(args[0]["generated"].shape[0]))
    return sizes


def test_without_replay_the_discriminator_sees_only_this_batch():
    env, actor, _, d_loss, _, hook = pieces(0)
    sizes = generated_sizes(d_loss)
    for batch in batches(env, actor, 3):
        metrics = hook(batch)
    assert sizes == [N, N, N] and not hook.replay and "disc/replay_transitions" not in metrics


def test_replay_adds_as_many_past_transitions_and_keeps_the_last_n_batches():
    env, actor, _, d_loss, _, hook = pieces(2)
    sizes = generated_sizes(d_loss)
    collected = batches(env, actor, 4)
    held = []
    for batch in collected:
        held.append(hook(batch)["disc/replay_transitions"])
    # the first batch has no past; then as many past transitions as this batch's, drawn before it joins
    assert sizes == [N, 2 * N, 2 * N, 2 * N]
    assert held == [N, 2 * N, 2 * N, 2 * N]  # capacity: two batches' transitions
    stored = torch.cat(list(hook.replay))
    last_two = torch.cat([b.reshape(-1) for b in collected[2:]])
    # FIFO: the first two batches are gone, the last two are what is held, oldest first
    for key in ("observation", "action", "option", ("next", "observation")):
        assert torch.equal(stored[key], last_two[key])
    # only what the loss reads of a transition is kept, the lookahead's restart state included
    assert set(stored.keys(True, True)) == set(map(lambda k: k if isinstance(k, str) else tuple(k),
                                                   d_loss.generated_keys()))
    assert any(isinstance(k, tuple) and k[0] == "next" and k[1] not in ("observation", "terminated")
               for k in stored.keys(True, True))


def test_replayed_transitions_are_rescored_under_the_current_policy():
    env, actor, _, d_loss, _, hook = pieces(1)
    batch = batches(env, actor, 1)[0].reshape(-1)
    stored = batch.get("action_log_prob").clone()
    with torch.no_grad():  # another policy than the one that collected the batch
        for p in actor.parameters():
            p.add_(0.5 * torch.randn_like(p))
    rescored = d_loss.rescore(batch.clone())
    want = gather_option(actor.all_options_log_prob(batch, batch["action"]), batch["option"], -1)
    torch.testing.assert_close(rescored["action_log_prob"], want)
    assert rescored["action_log_prob"].shape == stored.shape and not torch.allclose(rescored["action_log_prob"], stored)


def test_the_replay_resumes_from_a_checkpoint(tmp_path):
    def trainer(hook_replay: int, run_dir):
        env, actor, critic, _, oirl, hook = pieces(hook_replay)
        return OnPolicyTrainer(env_fn=lambda: make_option_env(gridworld(), K), actor=actor, critic=critic, loss=oirl,
                               batch_hooks=[hook], logger="none", run_dir=run_dir,
                               config=OnPolicyConfig(total_frames=3 * N, frames_per_batch=N, epochs=1, eval_every=0,
                                                     eval_episodes=2, progress=False)), hook

    first, hook = trainer(2, tmp_path)
    first.train()
    again, resumed = trainer(2, tmp_path)
    assert again.resume()
    assert len(resumed.replay) == len(hook.replay) == 2
    a, b = (torch.cat(list(h.replay)) for h in (hook, resumed))
    assert a.shape == b.shape == (2 * N,) and (a == b).all()
    # the checkpoint loads without unpickling objects (weights_only), replay included
    assert load_checkpoint(tmp_path / "checkpoints" / "latest.pt")["hooks"]["discriminator"]["replay_batches"] == 2
    with pytest.raises(Exception, match="replay_batches=2"):  # another setting: a clear error, not a silent mix
        trainer(0, tmp_path)[0].resume()


def test_bad_replay_batches_is_refused():
    with pytest.raises(ValueError, match="replay_batches must be an integer >= 0"):
        pieces(-1)
