"""Option modules: persistence, exact re-scoring, K=1 reduction, specs, bad input, the public option
interface (IntraOptionPolicy, SharedOptionTrunk) and the package's layering."""
import subprocess
import sys

import pytest
import torch
from torch import nn
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.collectors import Collector
from torchrl.envs import GymEnv, SerialEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import ProbabilisticActor, TanhNormal

from torchrl_oirl.envs.option_carry import make_option_env
from torchrl_oirl.modules import (
    CategoricalIntraOptionPolicy,
    EpsilonGreedyOptionSelector,
    GaussianIntraOptionPolicy,
    IntraOptionPolicy,
    MiniGridConvEncoder,
    MLPEncoder,
    OptionActor,
    OptionAIRLDiscriminator,
    OptionCritic,
    OptionKeys,
    OptionSelector,
    SharedOptionTrunk,
    TerminationHead,
    make_option_actor_critic,
)

OBS, ACT = 3, 2


def _actor(k, beta=None, distribution="tanh_normal"):
    actor = OptionActor(
        OptionSelector(MLPEncoder(OBS), k),
        TerminationHead(MLPEncoder(OBS), k) if k > 1 else None,
        GaussianIntraOptionPolicy(MLPEncoder(OBS), k, ACT, distribution=distribution),
    )
    if beta is not None:
        lin = actor.termination.module.head.linear
        torch.nn.init.zeros_(lin.weight)
        torch.nn.init.constant_(lin.bias, 30.0 if beta == 1 else -30.0)
    return actor


def _rollout(actor, n_envs=3, steps=60, k=4):
    env = make_option_env(SerialEnv(n_envs, lambda: GymEnv("Pendulum-v1")), k)
    env.set_seed(0)
    with set_exploration_type(ExplorationType.RANDOM):
        return env.rollout(steps, actor, break_when_any_done=False)


def test_beta_zero_keeps_option_within_episode():
    td = _rollout(_actor(4, beta=0), n_envs=3, steps=50)
    opts = td["option"]  # [n_envs, T]
    assert (opts == opts[:, :1]).all()
    assert td["option_terminated"][:, 0].all() and not td["option_terminated"][:, 1:].any()


def test_beta_one_resamples_every_step():
    td = _rollout(_actor(4, beta=1), n_envs=2, steps=200)
    assert td["option_terminated"].all()
    # with 4 options drawn at every step, the option changes often
    changes = (td["option"][:, 1:] != td["option"][:, :-1]).float().mean()
    assert changes > 0.5


def test_option_resampled_at_reset_and_envs_independent():
    actor = _actor(4, beta=0)
    env = make_option_env(SerialEnv(8, lambda: GymEnv("Pendulum-v1", max_episode_steps=20)), 4)
    env.set_seed(1)
    with set_exploration_type(ExplorationType.RANDOM):
        td = env.rollout(60, actor, break_when_any_done=False)
    init = td["is_init"].squeeze(-1)
    assert (td["option_terminated"] == init).all()  # β≡0: new options only at episode starts
    assert init[:, 20].all() and init[:, 40].all()
    # per-env options are drawn independently: not all envs share one option
    assert len(set(td["option"][:, 0].tolist())) > 1
    # the carried prev_option is the previous step's option inside an episode
    inside = ~init[:, 1:]
    assert (td["prev_option"][:, 1:][inside] == td["option"][:, :-1][inside]).all()


@pytest.mark.parametrize("distribution", ["tanh_normal", "normal"])
def test_exact_rescoring_gives_zero_log_ratio(distribution):
    actor = _actor(4, distribution=distribution)
    td = _rollout(actor, n_envs=2, steps=100)
    log_ratio = actor.log_prob(td) - td["action_log_prob"]
    assert log_ratio.abs().max() < 1e-5
    ev = actor.evaluate(td)
    assert (ev["action_log_prob"] - td["action_log_prob"]).abs().max() < 1e-5
    # option log-prob under the selector is exact too
    lp = ev["option_logits"].log_softmax(-1).gather(-1, td["option"].unsqueeze(-1)).squeeze(-1)
    assert (lp - td["option_log_prob"]).abs().max() < 1e-6


def test_k1_matches_plain_torchrl_actor():
    actor = _actor(1)
    intra = actor.intra_option_policy

    class Head(torch.nn.Module):
        def forward(self, obs):
            loc, scale = intra.params(obs)
            return loc[..., 0, :], scale[..., 0, :]

    plain = ProbabilisticActor(
        TensorDictModule(Head(), in_keys=["observation"], out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"],
        distribution_class=TanhNormal,
        distribution_kwargs={"low": intra.low, "high": intra.high},
        return_log_prob=True,
    )
    obs = torch.randn(16, OBS)
    td = TensorDict({"observation": obs, "prev_option": torch.zeros(16, dtype=torch.long),
                     "is_init": torch.zeros(16, 1, dtype=torch.bool)}, [16])
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        a1 = actor(td.clone())["action"]
        a2 = plain(td.clone())["action"]
    torch.testing.assert_close(a1, a2)
    d_plain = plain.get_dist(td)
    d_ours = actor.get_dist(actor(td.clone()))
    x = d_plain.sample()
    torch.testing.assert_close(d_ours.log_prob(x), d_plain.log_prob(x))
    with set_exploration_type(ExplorationType.RANDOM):
        out = actor(td.clone())
    assert (out["option"] == 0).all() and (out["option_log_prob"] == 0).all()


def test_option_critic_state_value():
    critic = OptionCritic(MLPEncoder(OBS), 3)
    q = torch.tensor([[1.0, 2.0, 3.0]])
    logits = torch.log(torch.tensor([[0.2, 0.3, 0.5]]))
    assert torch.allclose(critic.state_value(q, logits), torch.tensor([0.2 + 0.6 + 1.5]))


def test_epsilon_greedy_selector():
    critic = OptionCritic(MLPEncoder(OBS), 4)
    sel = EpsilonGreedyOptionSelector(critic, epsilon=0.2)
    obs = torch.randn(5, OBS)
    probs = sel.logits(obs).exp()
    greedy = critic.values(obs).argmax(-1)
    assert torch.allclose(probs.sum(-1), torch.ones(5))
    assert torch.allclose(probs.gather(-1, greedy[:, None]).squeeze(-1), torch.full((5,), 0.8 + 0.05))
    assert len(list(sel.parameters())) == 0  # parameters stay with the critic


def test_discrete_heads_and_minigrid_encoder():
    enc = MiniGridConvEncoder()
    pi = CategoricalIntraOptionPolicy(_Stack(enc), 2, n_actions=3, in_keys=["image", "direction"])
    image = torch.randint(0, 10, (6, 7, 7, 3), dtype=torch.uint8)
    direction = torch.randint(0, 4, (6,))
    (logits,) = pi.params(image, direction)
    assert logits.shape == (6, 2, 3)
    d = pi.dist(logits, torch.tensor([0, 1, 0, 1, 0, 1]))
    assert d.sample().shape == (6,)
    assert d.deterministic_sample.shape == (6,)


class _Stack(torch.nn.Module):
    def __init__(self, enc):
        super().__init__()
        self.enc = enc
        self.out_features = enc.out_features

    def forward(self, *x):
        return self.enc(*x)


def _assert_batch_matches_specs(batch, env, actor):
    spec = actor.output_spec(env.action_spec_unbatched)
    for key in spec.keys():
        leaf = spec[key]
        assert leaf.expand(*batch.shape, *leaf.shape).is_in(batch[key]), key
    for key, leaf in env.observation_spec_unbatched.items(True, True):
        assert leaf.expand(*batch.shape, *leaf.shape).is_in(batch["next", key]), key


def test_collector_batches_match_specs_mujoco():
    env = make_option_env(GymEnv("HalfCheetah-v5"), 2)
    actor, critic = make_option_actor_critic(env, 2)
    col = Collector(env, actor, frames_per_batch=64, total_frames=64)
    batch = next(iter(col))
    col.shutdown()
    _assert_batch_matches_specs(batch, env, actor)
    assert batch["action"].shape == (64, 6)


def test_bad_inputs_raise_clear_errors():
    with pytest.raises(ValueError, match="num_options"):
        OptionSelector(MLPEncoder(OBS), 0)
    with pytest.raises(ValueError, match="num_options"):
        TerminationHead(MLPEncoder(OBS), 1.5)
    actor = _actor(2)
    td = TensorDict({"observation": torch.randn(4, OBS + 1), "prev_option": torch.zeros(4, dtype=torch.long),
                     "is_init": torch.ones(4, 1, dtype=torch.bool)}, [4])
    with pytest.raises(ValueError, match="expects observations with 3 features"):
        actor(td)
    with pytest.raises(KeyError, match="observation"):
        actor(TensorDict({"obs": torch.randn(4, OBS)}, [4]))
    with pytest.raises(KeyError, match="prev_option"):
        actor(TensorDict({"observation": torch.randn(4, OBS), "is_init": torch.ones(4, 1, dtype=torch.bool)}, [4]))
    with pytest.raises(ValueError, match="Unknown option key"):
        OptionKeys().replace(optoin="x")
    with pytest.raises(ValueError, match="disagree on the number of options"):
        OptionActor(OptionSelector(MLPEncoder(OBS), 2), TerminationHead(MLPEncoder(OBS), 2),
                    GaussianIntraOptionPolicy(MLPEncoder(OBS), 3, ACT))
    with pytest.raises(ValueError, match="reads"):
        OptionActor(OptionSelector(MLPEncoder(OBS), 2, in_keys="obs"), TerminationHead(MLPEncoder(OBS), 2),
                    GaussianIntraOptionPolicy(MLPEncoder(OBS), 2, ACT))


def test_custom_keys():
    keys = OptionKeys(option="opt", prev_option="prev", action_log_prob="alp")
    actor = OptionActor(OptionSelector(MLPEncoder(OBS), 2), TerminationHead(MLPEncoder(OBS), 2),
                        GaussianIntraOptionPolicy(MLPEncoder(OBS), 2, ACT), keys=keys)
    env = make_option_env(GymEnv("Pendulum-v1"), 2, keys)
    with set_exploration_type(ExplorationType.RANDOM):
        td = env.rollout(10, actor)
    assert {"opt", "prev", "alp"} <= set(td.keys())
    assert "option" not in td.keys()
    assert (td["prev"][1:] == td["opt"][:-1]).all()


def test_collector_batches_match_specs_minigrid_and_batched_env():
    from torchrl_oirl.envs import make_env

    env = make_option_env(make_env("LavaCrossing-M", num_envs=4, seed=0), 3)
    actor, _ = make_option_actor_critic(env, 3)
    assert list(actor.keys.observation_keys) == ["image", "direction"]
    col = Collector(env, actor, frames_per_batch=64, total_frames=64)
    batch = next(iter(col))
    col.shutdown()
    assert batch.shape == (4, 16)
    _assert_batch_matches_specs(batch, env, actor)
    log_ratio = actor.log_prob(batch) - batch["action_log_prob"]
    assert log_ratio.abs().max() < 1e-5


def test_learned_reward_transform_replaces_reward():
    from torchrl.envs import TransformedEnv
    from torchrl.envs.utils import check_env_specs

    from torchrl_oirl.envs import make_env
    from torchrl_oirl.envs.learned_reward import LearnedRewardTransform
    from torchrl_oirl.modules import OptionAIRLDiscriminator

    disc = OptionAIRLDiscriminator(16, num_options=2)
    selector = OptionSelector(MLPEncoder(16), 2)
    env = TransformedEnv(make_env("GridWorld", num_envs=3, seed=0), LearnedRewardTransform(disc, selector))
    check_env_specs(env)
    td = env.rollout(5)
    obs = td["observation"]
    expected = (selector.logits(obs).softmax(-1) * disc.reward(obs)).sum(-1)
    torch.testing.assert_close(td["next", "reward"].squeeze(-1), expected.detach())
    base = make_env("GridWorld")
    assert torch.equal(td["next", "env_reward"].squeeze(-1), base.reward_table[td["sim_state"].squeeze(-1)])
    with pytest.raises(ValueError, match="option_selector"):
        LearnedRewardTransform(disc)


def test_deterministic_mode_samples_options_unless_greedy():
    actor = _actor(4)
    lin = actor.termination.module.head.linear
    torch.nn.init.zeros_(lin.weight)
    torch.nn.init.constant_(lin.bias, -0.85)  # β ≈ 0.3 everywhere
    env = make_option_env(SerialEnv(2, lambda: GymEnv("Pendulum-v1")), 4)
    env.set_seed(0)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        td = env.rollout(100, actor, break_when_any_done=False)
        assert td["option_terminated"][:, 1:].float().mean() > 0.1  # terminations still sampled
        actor.greedy_options = True
        td = env.rollout(100, actor, break_when_any_done=False)
        assert not td["option_terminated"][:, 1:].any()  # mode of β ≈ 0.3: never terminates


# ---------------------------------------------------------------------------- the public option interface
def _gaussian_actor(selector, termination, k=3):
    return OptionActor(selector, termination, GaussianIntraOptionPolicy(MLPEncoder(OBS), k, ACT))


def test_shared_option_trunk_runs_its_encoder_once_with_the_heads_values():
    trunk = SharedOptionTrunk(MLPEncoder(OBS), 3)
    obs = torch.randn(5, OBS)
    logits, betas = trunk(obs)
    assert torch.equal(logits, trunk.selector.logits(obs)) and torch.equal(betas, trunk.termination.probs(obs))
    actor = _gaussian_actor(trunk.selector, trunk.termination)
    assert actor.shared_trunk is trunk
    calls = []
    trunk.encoder.register_forward_hook(lambda *_: calls.append(1))
    out = actor.option_heads(obs)
    assert len(calls) == 1 and torch.equal(out[0], logits) and torch.equal(out[1], betas)
    # separate heads, even on one encoder instance, and a trunk's selector with another termination
    # head are evaluated head by head
    enc = MLPEncoder(OBS)
    assert _gaussian_actor(OptionSelector(enc, 3), TerminationHead(enc, 3)).shared_trunk is None
    mixed = _gaussian_actor(trunk.selector, TerminationHead(MLPEncoder(OBS), 3))
    assert mixed.shared_trunk is None
    torch.testing.assert_close(mixed.option_heads(obs)[0], logits)


def test_factory_trunk_keeps_state_dict_keys_and_termination_parameters():
    env = make_option_env(GymEnv("Pendulum-v1"), 2)
    actor, _ = make_option_actor_critic(env, 2)
    assert actor.shared_trunk is not None
    keys = set(actor.state_dict())
    # the names checkpoints and exported experts were written with
    assert {"selector.module.linear.weight", "selector.module.encoder.net.0.weight",
            "termination.module.head.linear.weight", "termination.module.head.encoder.net.0.weight"} <= keys
    assert not any("trunk" in key for key in keys)
    own = actor.termination_parameters()
    assert [id(p) for p in own] == [id(p) for p in actor.termination.module.head.linear.parameters()]
    # ε-greedy π_Ω reads the critic: a plain termination head on its own encoder, no trunk, still runs
    eps_actor, _ = make_option_actor_critic(env, 2, option_selection="epsilon_greedy")
    assert eps_actor.shared_trunk is None
    assert [id(p) for p in eps_actor.termination_parameters()] == [id(p) for p in eps_actor.termination.parameters()]
    with set_exploration_type(ExplorationType.RANDOM):
        td = env.rollout(5, eps_actor)
    assert (eps_actor.log_prob(td) - td["action_log_prob"]).abs().max() < 1e-5


class _DistOnly(IntraOptionPolicy):
    """A policy defining only ``dist``: every other method is IntraOptionPolicy's default."""

    def __init__(self, policy):
        super().__init__(policy.module, in_keys=policy.in_keys, out_keys=policy.out_keys)
        self.num_options, self.distribution = policy.num_options, policy.distribution
        self.action_event_dims = policy.action_event_dims
        self._policy = [policy]  # referenced: its parameters are this module's already

    def dist(self, *params_and_option):
        return self._policy[0].dist(*params_and_option)


@pytest.mark.parametrize("distribution", ["tanh_normal", "normal"])
def test_gaussian_fast_paths_equal_the_defaults_through_dist(distribution):
    fast = GaussianIntraOptionPolicy(MLPEncoder(OBS), 3, ACT, distribution=distribution)
    slow = _DistOnly(fast)
    option = torch.randint(0, 3, (64,))
    params = fast.params(torch.randn(64, OBS))
    for explore in (True, False):
        torch.manual_seed(0)
        a_fast, lp_fast = fast.sample(params, option, explore)
        torch.manual_seed(0)
        a_slow, lp_slow = slow.sample(params, option, explore)
        torch.testing.assert_close(a_fast, a_slow)
        torch.testing.assert_close(lp_fast, lp_slow)
    torch.testing.assert_close(fast.log_prob(params, option, a_fast), slow.log_prob(params, option, a_fast))
    torch.testing.assert_close(fast.all_options_log_prob(params, a_fast), slow.all_options_log_prob(params, a_fast))
    torch.manual_seed(1)
    lp_fast, h_fast = fast.log_prob_entropy(params, option, a_fast)
    torch.manual_seed(1)
    lp_slow, h_slow = slow.log_prob_entropy(params, option, a_fast)
    torch.testing.assert_close(lp_fast, lp_slow)
    # the TanhNormal entropy is a one-sample estimate from the same noise (the default scores it through tanh)
    torch.testing.assert_close(h_fast, h_slow, rtol=1e-4, atol=1e-4)


def test_loc_bound_keeps_the_gaussian_mean_inside_and_is_torchrls_tanh_loc():
    plain = GaussianIntraOptionPolicy(MLPEncoder(OBS), 2, ACT)
    bounded = GaussianIntraOptionPolicy(MLPEncoder(OBS), 2, ACT, loc_bound=3.0)
    bounded.load_state_dict(plain.state_dict())  # the same parameters: only the mean's bound differs
    with torch.no_grad():
        for p in plain.parameters():
            p.mul_(40.0)  # a head whose raw means reach far past the bound
        bounded.load_state_dict(plain.state_dict())
    x = torch.randn(32, OBS)
    (loc, scale), (loc_b, scale_b) = plain.params(x), bounded.params(x)
    assert loc.abs().max() > 3.0 and loc_b.abs().max() <= 3.0  # float32: tanh rounds to 1 far out
    torch.testing.assert_close(loc_b, 3.0 * torch.tanh(loc / 3.0))  # TorchRL's tanh_loc with upscale 3
    torch.testing.assert_close(scale_b, scale)
    # the fast paths still equal the distribution's
    slow, option = _DistOnly(bounded), torch.randint(0, 2, (32,))
    torch.manual_seed(0)
    a, lp = bounded.sample((loc_b, scale_b), option, True)
    torch.testing.assert_close(lp, slow.log_prob((loc_b, scale_b), option, a))
    for bad in (0.0, -1.0, float("inf"), True):
        with pytest.raises(ValueError, match="loc_bound must be a finite number > 0"):
            GaussianIntraOptionPolicy(MLPEncoder(OBS), 2, ACT, loc_bound=bad)


def test_categorical_all_options_log_prob_equals_the_default_and_a_dist_only_policy_acts():
    pi = CategoricalIntraOptionPolicy(MLPEncoder(OBS), 3, n_actions=4)
    params = pi.params(torch.randn(16, OBS))
    action = torch.randint(0, 4, (16,))
    torch.testing.assert_close(pi.all_options_log_prob(params, action),
                               IntraOptionPolicy.all_options_log_prob(pi, params, action))
    actor = OptionActor(OptionSelector(MLPEncoder(OBS), 3), TerminationHead(MLPEncoder(OBS), 3),
                        _DistOnly(GaussianIntraOptionPolicy(MLPEncoder(OBS), 3, ACT)))
    td = _rollout(actor, n_envs=2, steps=20, k=3)
    assert (actor.log_prob(td) - td["action_log_prob"]).abs().max() < 1e-5
    assert actor.all_options_log_prob(td).shape == (2, 20, 3)


def _hand_written_mlp(in_features, num_cells, out_features, activation):
    """The loops MLPEncoder and the discriminator used before torchrl's MLP (out_features None: no output layer)."""
    layers, last = [], in_features
    for width in num_cells:
        layers += [nn.Linear(last, width), activation()]
        last = width
    if out_features is not None:
        layers.append(nn.Linear(last, out_features))
    return nn.Sequential(*layers)


def test_torchrl_mlps_initialise_exactly_as_the_hand_written_loops():
    def same(a, b):
        sa, sb = a.state_dict(), b.state_dict()
        return list(sa) == list(sb) and all(torch.equal(sa[k], sb[k]) for k in sa)

    for cells in ((64, 64), (32,)):
        torch.manual_seed(0)
        enc = MLPEncoder(OBS, cells)
        after = torch.rand(1)
        torch.manual_seed(0)
        ref = _hand_written_mlp(OBS, cells, None, nn.Tanh)
        assert same(enc.net, ref) and torch.equal(after, torch.rand(1))
        x = torch.randn(7, OBS)
        assert torch.equal(enc(x), ref(x))
    torch.manual_seed(0)
    disc = OptionAIRLDiscriminator(OBS, 2)
    torch.manual_seed(0)
    g, h = _hand_written_mlp(OBS, (50, 50), 2, nn.ReLU), _hand_written_mlp(OBS, (50, 50), 1, nn.ReLU)
    assert same(disc.g, g) and same(disc.h, h)


# ---------------------------------------------------------------------------- the package's layering
def test_envs_import_nothing_above_them_and_exports_resolve():
    code = ("import sys, torchrl_oirl.envs; "
            "print(sorted(m for m in sys.modules if m.split('.')[:2] != ['torchrl_oirl', 'envs'] "
            "and m.startswith('torchrl_oirl.')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "['torchrl_oirl.keys']"
    from torchrl_oirl import envs, objectives, trainers
    from torchrl_oirl.envs.learned_reward import LearnedRewardTransform
    from torchrl_oirl.objectives.discriminator_loss import EnvLookahead
    from torchrl_oirl.trainers.oirl_hook import DiscriminatorHook

    assert envs.EnvLookahead is objectives.EnvLookahead is EnvLookahead
    assert envs.LearnedRewardTransform is LearnedRewardTransform and trainers.DiscriminatorHook is DiscriminatorHook
    for package in (envs, objectives, trainers):
        assert all(getattr(package, name) is not None for name in package.__all__)


def test_detached_termination_trains_the_trunk_by_pi_omega_alone():
    """PPOC's stop-gradient option features: β's loss reaches β's head only."""
    torch.manual_seed(0)
    for detach in (False, True):
        trunk = SharedOptionTrunk(MLPEncoder(3), num_options=2, detach_termination=detach)
        logits, betas = trunk(torch.randn(6, 3))
        betas.sum().backward()  # the termination loss alone
        trunk_grads = [p.grad for p in trunk.encoder.parameters()]
        head_grads = [p.grad for p in trunk.termination.parameters() if p.grad is not None]
        assert head_grads and all(g.abs().sum() > 0 for g in head_grads)
        if detach:
            assert all(g is None for g in trunk_grads)
        else:
            assert all(g is not None and g.abs().sum() > 0 for g in trunk_grads)


def test_an_action_bound_narrows_the_policys_box():
    """action_bound=b: the Gaussian policies act within [-b, b] ∩ the spec's box; a bound must be positive."""
    env = make_option_env(GymEnv("Pendulum-v1"), 2)  # torque in [-2, 2]
    actor, _ = make_option_actor_critic(env, 2, action_bound=0.5)
    assert actor.intra_option_policy.low.tolist() == [-0.5] and actor.intra_option_policy.high.tolist() == [0.5]
    wide, _ = make_option_actor_critic(env, 2, action_bound=3.0)  # wider than the box: the box
    assert wide.intra_option_policy.high.tolist() == [2.0]
    with set_exploration_type(ExplorationType.RANDOM):
        td = actor(env.reset())
    assert td["action"].abs().max() <= 0.5
    with pytest.raises(ValueError, match=r"action_bound must be a finite number > 0, got -1"):
        make_option_actor_critic(env, 2, action_bound=-1.0)
