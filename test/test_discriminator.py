"""Per-option AIRL discriminator, the recursive loss with env lookahead, OIRLLoss, reward recovery."""
import math

import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torch.nn.functional import softplus

from torchrl_oirl.envs import EnvLookahead, make_env
from torchrl_oirl.envs.gridworld import GridWorldEnv, soft_optimal_policy
from torchrl_oirl.modules import (
    CategoricalIntraOptionPolicy,
    OptionActor,
    OptionAIRLDiscriminator,
    OptionCritic,
    OptionSelector,
    TerminationHead,
)
from torchrl_oirl.objectives import OIRLLoss, PPOCLoss, RecursiveDiscriminatorLoss

N_CELLS = 16


class OneHotIdentity(nn.Module):
    """Tabular 'encoder': one-hot cells in, the same features out."""

    out_features = N_CELLS

    def forward(self, x):
        return x


def tabular_actor(k, action_logits, option_logits=None, beta=0.5):
    """OptionActor on one-hot cells with given per-option action logits ``[K, n_cells, 4]``."""
    intra = CategoricalIntraOptionPolicy(OneHotIdentity(), k, 4)
    sel = OptionSelector(OneHotIdentity(), k)
    term = TerminationHead(OneHotIdentity(), k) if k > 1 else None
    with torch.no_grad():
        intra.module.linear.weight.copy_(action_logits.permute(0, 2, 1).reshape(k * 4, N_CELLS))
        intra.module.linear.bias.zero_()
        sel.module.linear.weight.zero_()
        sel.module.linear.bias.copy_(torch.zeros(k) if option_logits is None else option_logits)
        if term is not None:
            term.module.head.linear.weight.zero_()
            term.module.head.linear.bias.fill_(math.log(beta / (1 - beta)) if 0 < beta < 1 else (30.0 if beta == 1 else -30.0))
    return OptionActor(sel, term, intra)


def peaked_logits(k, actions_per_option):
    """Deterministic intra-option policies: option ω always takes actions_per_option[ω]."""
    logits = torch.full((k, N_CELLS, 4), -60.0)
    for w, a in enumerate(actions_per_option):
        logits[w, :, a] = 60.0
    return logits


def transitions(env, cells, actions, option=None, log_pi=None):
    cells, actions = torch.as_tensor(cells), torch.as_tensor(actions)
    nxt = env.next_cell(cells, actions)
    n = cells.shape[0]
    td = TensorDict(
        {
            "observation": nn.functional.one_hot(cells, N_CELLS).float(),
            "action": actions,
            "next": {
                "observation": nn.functional.one_hot(nxt, N_CELLS).float(),
                "terminated": env.terminal[nxt].unsqueeze(-1),
                "sim_state": nxt.unsqueeze(-1),
                "step_count": torch.ones(n, 1, dtype=torch.long),
            },
        },
        [n],
    )
    if option is not None:
        td["option"] = torch.as_tensor(option)
        td["action_log_prob"] = torch.zeros(n) if log_pi is None else log_pi
    return td


def gridworld_fn(**kw):
    return lambda n: GridWorldEnv(num_envs=n, **kw)


# ---------------------------------------------------------------------------- identities
def test_logit_and_reward_identities_are_stable():
    f = torch.tensor([-50.0, -10.0, 0.0, 10.0, 50.0]).repeat_interleave(3)
    log_pi = torch.tensor([-100.0, -5.0, 0.0]).repeat(5)
    logit = OptionAIRLDiscriminator.logits(f, log_pi)
    log_d, log_1md = -softplus(-logit), -softplus(logit)
    assert torch.isfinite(logit).all() and torch.isfinite(log_d).all() and torch.isfinite(log_1md).all()
    # r = log D − log(1 − D) = f − log π, exactly what logit is
    torch.testing.assert_close(log_d - log_1md, f - log_pi, rtol=0, atol=1e-4)
    # D = exp f / (exp f + π) in float64 where it is representable
    ok = (f - log_pi).abs() < 30
    d_ref = torch.exp(f.double()) / (torch.exp(f.double()) + torch.exp(log_pi.double()))
    torch.testing.assert_close(torch.sigmoid(logit.double())[ok], d_ref[ok])
    # the BCE losses are finite and have finite gradients at the extremes
    x = logit.clone().requires_grad_()
    (softplus(-x) + softplus(x)).sum().backward()
    assert torch.isfinite(x.grad).all()


def test_f_is_g_plus_shaping_with_terminal_potential_zero():
    disc = OptionAIRLDiscriminator(4, 3, gamma=0.9)
    s, s2 = torch.randn(5, 4), torch.randn(5, 4)
    term = torch.tensor([[False], [True], [False], [True], [False]])
    f = disc.f(s, None, s2, term)
    g, h, h2 = disc.reward(s), disc.potential(s), disc.potential(s2)
    expected = g + (0.9 * (~term).float().squeeze(-1) * h2 - h).unsqueeze(-1)
    torch.testing.assert_close(f, expected)


def test_bad_discriminator_config():
    with pytest.raises(ValueError, match="num_options"):
        OptionAIRLDiscriminator(4, 0)
    with pytest.raises(ValueError, match="action_dim"):
        OptionAIRLDiscriminator(4, 2, state_only=False)
    with pytest.raises(ValueError, match="observation_dim"):
        OptionAIRLDiscriminator(None, 2)


# ---------------------------------------------------------------------------- depth 0
def test_depth0_equals_hand_computed_per_option_airl():
    env = GridWorldEnv()
    k = 2
    action_logits = torch.randn(k, N_CELLS, 4)
    actor = tabular_actor(k, action_logits, option_logits=torch.tensor([0.0, 1.0]))
    disc = OptionAIRLDiscriminator(N_CELLS, k, gamma=0.9)
    exp = transitions(env, [0, 5, 10], [1, 3, 2])
    gen = transitions(env, [3, 7], [0, 1], option=[1, 0], log_pi=torch.tensor([-1.2, -0.3]))
    loss = RecursiveDiscriminatorLoss(disc, actor, depth=0)
    out = loss(TensorDict({"expert": exp, "generated": gen}, []))
    # by hand
    log_pi_all = action_logits.log_softmax(-1)  # [K, cells, 4]
    pi_omega = torch.tensor([0.0, 1.0]).softmax(-1)
    f_e = disc.f(exp["observation"], None, exp["next", "observation"], exp["next", "terminated"])
    lp_e = torch.stack([log_pi_all[w, torch.tensor([0, 5, 10]), torch.tensor([1, 3, 2])] for w in range(k)], -1)
    l_exp = (pi_omega * -torch.log(torch.sigmoid(f_e - lp_e))).sum(-1).mean()
    f_g = disc.f(gen["observation"], None, gen["next", "observation"], gen["next", "terminated"])
    logit_g = f_g[torch.arange(2), torch.tensor([1, 0])] - torch.tensor([-1.2, -0.3])
    l_gen = -torch.log(1 - torch.sigmoid(logit_g)).mean()
    torch.testing.assert_close(out["loss_discriminator"], l_exp + l_gen)
    assert out["lookahead_count"] == 0
    # hard assignment: argmax π_Ω = option 1
    hard = RecursiveDiscriminatorLoss(disc, actor, depth=0, expert_weighting="hard")
    out_h = hard(TensorDict({"expert": exp, "generated": gen}, []))
    l_exp_h = -torch.log(torch.sigmoid(f_e - lp_e))[:, 1].mean()
    torch.testing.assert_close(out_h["loss_discriminator"], l_exp_h + l_gen)


# ---------------------------------------------------------------------------- depth 1
def _depth1_setup(beta):
    env = GridWorldEnv()
    k = 2
    # option 0 always goes right (3), option 1 always goes down (1); π_Ω picks option 1
    actor = tabular_actor(k, peaked_logits(k, [3, 1]), option_logits=torch.tensor([-60.0, 60.0]), beta=beta)
    disc = OptionAIRLDiscriminator(N_CELLS, k, gamma=0.9)
    exp = transitions(env, [0, 1], [1, 1])
    gen = transitions(env, [0, 4], [3, 3], option=[0, 0])  # s' = 1 and 5
    return env, actor, disc, exp, gen


def _by_hand(env, disc, cells, action, option):
    cells = torch.as_tensor(cells)
    a = torch.full_like(cells, action)
    s2 = env.next_cell(cells, a)
    f = disc.f(nn.functional.one_hot(cells, N_CELLS).float(), None, nn.functional.one_hot(s2, N_CELLS).float(),
               env.terminal[s2].unsqueeze(-1))
    return softplus(f[:, option])  # log π = 0 for the peaked policies


@pytest.mark.parametrize("weighting", ["paper", "balanced"])
@pytest.mark.parametrize("beta", [0.3, 1.0, 0.0])
def test_depth1_equals_hand_computed_and_beta_selects_branches(beta, weighting):
    env, actor, disc, exp, gen = _depth1_setup(beta)
    d0 = RecursiveDiscriminatorLoss(disc, actor, depth=0)
    d1 = RecursiveDiscriminatorLoss(disc, actor, depth=1, lookahead_env_fn=gridworld_fn(),
                                    lookahead_weighting=weighting)
    td = TensorDict({"expert": exp, "generated": gen}, [])
    base = d0(td)["loss_discriminator"]
    root = _by_hand(env, disc, [0, 4], action=3, option=0).mean()  # the generated roots' own losses
    expert_part = base - root
    out = d1(td)
    s_prime = [1, 5]
    new_branch = _by_hand(env, disc, s_prime, action=1, option=1)   # ω' = 1 goes down
    same_branch = _by_hand(env, disc, s_prime, action=3, option=0)  # ω = 0 keeps going right
    lookahead = 0.9 * (beta * new_branch + (1 - beta) * same_branch).mean()
    if weighting == "paper":  # the paper's literal sum: the generated class weighs 1 + γ
        expected = base + lookahead
    else:  # balanced: the generated side is the mass-weighted mean, total weight 1 (mass 1 + γ per root)
        expected = expert_part + (root + lookahead) / (1 + 0.9)
    torch.testing.assert_close(out["loss_discriminator"], expected, rtol=1e-5, atol=1e-6)
    assert out["lookahead_count"] == 4
    torch.testing.assert_close(out["lookahead_mass"], torch.tensor(0.9))


def test_depth2_expands_both_levels():
    env, actor, disc, exp, gen = _depth1_setup(0.5)
    d2 = RecursiveDiscriminatorLoss(disc, actor, depth=2, lookahead_env_fn=gridworld_fn())
    out = d2(TensorDict({"expert": exp, "generated": gen}, []))
    assert out["lookahead_count"] == 4 + 8


def test_terminal_next_state_stops_recursion():
    env = GridWorldEnv(terminal_cells=(1, 5))
    k = 2
    actor = tabular_actor(k, peaked_logits(k, [3, 1]))
    disc = OptionAIRLDiscriminator(N_CELLS, k, gamma=0.9)
    gen = transitions(env, [0, 4], [3, 3], option=[0, 0])  # both s' terminal
    assert gen["next", "terminated"].all()
    td = TensorDict({"expert": transitions(env, [0, 1], [1, 1]), "generated": gen}, [])
    d0 = RecursiveDiscriminatorLoss(disc, actor, depth=0)(td)
    d1 = RecursiveDiscriminatorLoss(disc, actor, depth=3, lookahead_env_fn=gridworld_fn(terminal_cells=(1, 5)))(td)
    torch.testing.assert_close(d1["loss_discriminator"], d0["loss_discriminator"])
    assert d1["lookahead_count"] == 0


def test_lookahead_samples_subsamples_and_sampling_is_stochastic():
    env = GridWorldEnv()
    k = 2
    actor = tabular_actor(k, torch.zeros(k, N_CELLS, 4))  # uniform policies
    disc = OptionAIRLDiscriminator(N_CELLS, k)
    gen = transitions(env, torch.arange(16), torch.zeros(16, dtype=torch.long), option=torch.zeros(16, dtype=torch.long))
    td = TensorDict({"expert": transitions(env, [0, 1], [1, 1]), "generated": gen}, [])
    loss = RecursiveDiscriminatorLoss(disc, actor, depth=1, lookahead_env_fn=gridworld_fn(), lookahead_samples=4)
    values = {float(loss(td)["loss_discriminator"].detach()) for _ in range(5)}
    assert loss(td)["lookahead_count"] == 8
    assert len(values) > 1  # lookahead actions/options are sampled, even inside the loss


def test_gradients_reach_only_the_discriminator_and_envs_untouched():
    env, actor, disc, exp, gen = _depth1_setup(0.5)
    collector_env = GridWorldEnv(num_envs=2)
    collector_env.reset()
    before = collector_env._pos.clone()
    d1 = RecursiveDiscriminatorLoss(disc, actor, depth=1, lookahead_env_fn=gridworld_fn())
    out = d1(TensorDict({"expert": exp, "generated": gen}, []))
    out["loss_discriminator"].backward()
    assert all(p.grad is None for p in actor.parameters())
    assert all(p.grad is not None for p in disc.parameters())
    assert torch.equal(collector_env._pos, before)
    assert list(d1.parameters()) == list(disc.parameters())


def test_lookahead_exactness_gridworld():
    env = GridWorldEnv(num_envs=8, seed=3)
    td = env.reset()
    td["action"] = torch.randint(0, 4, (8,))
    td = env.step(td)
    stored = td["next"].clone()
    follow = torch.randint(0, 4, (8,))
    look = EnvLookahead(gridworld_fn(), ["observation"])
    out = look.step(stored, follow)
    orig = env.step(td["next"].clone().set("action", follow))["next"]
    assert torch.equal(out["observation"], orig["observation"])
    assert torch.equal(out["sim_state"], orig["sim_state"])


def _stored_states(n: int, seed: int):
    """``n`` GridWorld states one random step in (what a collector stores) and the actions to take from them."""
    env = GridWorldEnv(num_envs=n, seed=seed)
    td = env.reset()
    td["action"] = torch.randint(0, 4, (n,))
    return env.step(td)["next"].clone(), torch.randint(0, 4, (n,))


def test_lookahead_env_cache_is_bounded_and_results_unchanged():
    stored, follow = _stored_states(11, seed=4)
    closed = []

    def fn(n):
        e = GridWorldEnv(num_envs=n)
        e.close = lambda raise_if_closed=True, e=e: closed.append(e.batch_size[0])
        return e

    look = EnvLookahead(fn, ["observation"], pad_to=4, max_cached_envs=2)
    full = look.step(stored, follow)
    for n in (3, 7, 11, 3):  # padded sizes (12,) 4, 8, 12, 4: the least recently used is dropped
        out = look.step(stored[:n], follow[:n])
        assert torch.equal(out["sim_state"], full["sim_state"][:n])
        assert torch.equal(out["observation"], full["observation"][:n])
    assert sorted(look._envs) == [4, 12] and closed == [12, 4, 8]
    out = look.step(stored[:10], follow[:10])  # at most 1/8 larger: the built 12-env is reused
    assert torch.equal(out["sim_state"], full["sim_state"][:10])
    assert sorted(look._envs) == [4, 12] and closed == [12, 4, 8]
    look.close()
    assert not look._envs and sorted(closed) == [4, 4, 8, 12, 12]
    with pytest.raises(ValueError, match="max_cached_envs"):
        EnvLookahead(fn, ["observation"], max_cached_envs=0)


def test_lookahead_steps_a_large_batch_in_chunks_of_max_rows():
    stored, follow = _stored_states(23, seed=5)
    whole = EnvLookahead(gridworld_fn(), ["observation"], pad_to=4)
    chunked = EnvLookahead(gridworld_fn(), ["observation"], pad_to=4, max_rows=8)
    a, b = whole.step(stored, follow), chunked.step(stored, follow)
    assert b.batch_size == (23,) and chunked.steps_taken == 23
    for key in ("observation", "sim_state", "step_count", "terminated"):
        assert torch.equal(a[key], b[key]), key
    # 8 + 8 + 7 rows: one env of 8 serves every chunk (7 is padded to it), none as large as the batch
    assert sorted(chunked._envs) == [8] and sorted(whole._envs) == [24]
    with pytest.raises(ValueError, match="max_rows"):
        EnvLookahead(gridworld_fn(), ["observation"], max_rows=0)


def test_bad_loss_config_and_inputs():
    actor = tabular_actor(2, torch.zeros(2, N_CELLS, 4))
    disc = OptionAIRLDiscriminator(N_CELLS, 2)
    with pytest.raises(ValueError, match="lookahead_env_fn"):
        RecursiveDiscriminatorLoss(disc, actor, depth=1)
    with pytest.raises(ValueError, match="depth"):
        RecursiveDiscriminatorLoss(disc, actor, depth=-1)
    with pytest.raises(ValueError, match="options"):
        RecursiveDiscriminatorLoss(OptionAIRLDiscriminator(N_CELLS, 3), actor)
    loss = RecursiveDiscriminatorLoss(disc, actor)
    with pytest.raises(KeyError, match="expert"):
        loss(TensorDict({"generated": TensorDict({}, [])}, []))
    env = GridWorldEnv()
    gen = transitions(env, [0], [1])  # no option / log-prob
    with pytest.raises(KeyError, match="generated transitions"):
        loss(TensorDict({"expert": transitions(env, [0], [1]), "generated": gen}, []))
    # depth>0 on transitions without simulator state
    d1 = RecursiveDiscriminatorLoss(disc, actor, depth=1, lookahead_env_fn=gridworld_fn())
    gen = transitions(env, [0], [1], option=[0]).exclude(("next", "sim_state"))
    with pytest.raises(KeyError, match="sim_state"):
        d1(TensorDict({"expert": transitions(env, [0], [1]), "generated": gen}, []))
    loss.set_keys(generated="gen")
    assert loss.in_keys == ["expert", "gen"]


# ---------------------------------------------------------------------------- OIRLLoss
def test_oirl_relabel_writes_f_minus_log_pi_without_gradient():
    env = GridWorldEnv()
    k = 2
    actor = tabular_actor(k, torch.randn(k, N_CELLS, 4))
    critic = OptionCritic(OneHotIdentity(), k)
    disc = OptionAIRLDiscriminator(N_CELLS, k, gamma=0.9)
    oirl = OIRLLoss(PPOCLoss(actor, critic, gamma=0.9), disc)
    batch = transitions(env, [0, 5, 6], [1, 2, 3], option=[0, 1, 1], log_pi=torch.tensor([-1.0, -2.0, -0.5]))
    batch["next", "reward"] = torch.full((3, 1), 7.0)
    oirl.relabel(batch)
    f = disc.f(batch["observation"], None, batch["next", "observation"], batch["next", "terminated"])
    expected = f[torch.arange(3), torch.tensor([0, 1, 1])] - torch.tensor([-1.0, -2.0, -0.5])
    torch.testing.assert_close(batch["next", "reward"].squeeze(-1), expected.detach())
    assert (batch["next", "env_reward"] == 7.0).all()
    assert not batch["next", "reward"].requires_grad
    g = OIRLLoss(PPOCLoss(actor, critic, gamma=0.9), disc, reward_type="g").learned_reward(batch)
    torch.testing.assert_close(g.squeeze(-1), disc.reward(batch["observation"])[torch.arange(3), torch.tensor([0, 1, 1])].detach())
    with pytest.raises(ValueError, match="reward_type"):
        OIRLLoss(PPOCLoss(actor, critic, gamma=0.9), disc, reward_type="bogus")


# ---------------------------------------------------------------------------- Theorem 1
@pytest.mark.parametrize("k", [1, 2])
def test_reward_recovery_state_only(k):
    """At the game's fixed point (generator = the soft-optimal expert, every option's policy the
    expert's) the state-only heads recover the true reward up to a constant: g*_ω = r + c_ω."""
    torch.manual_seed(0)
    gamma = 0.9
    env = GridWorldEnv()
    log_pi = soft_optimal_policy(env, gamma)  # [cells, 4]
    actor = tabular_actor(k, log_pi.expand(k, N_CELLS, 4).clone())
    n = 3000
    g = torch.Generator().manual_seed(1)

    def sample():
        cells = torch.randint(0, N_CELLS, (n,), generator=g)
        actions = torch.multinomial(log_pi.exp()[cells], 1, generator=g).squeeze(-1)
        return cells, actions

    exp = transitions(env, *sample())
    cells, actions = sample()
    gen = transitions(env, cells, actions, option=torch.randint(0, k, (n,), generator=g), log_pi=log_pi[cells, actions])
    disc = OptionAIRLDiscriminator(N_CELLS, k, gamma=gamma, num_cells=(32, 32))
    loss = RecursiveDiscriminatorLoss(disc, actor, depth=0)
    opt = torch.optim.Adam(disc.parameters(), lr=1e-2)
    td = TensorDict({"expert": exp, "generated": gen}, [])
    for _ in range(250):
        out = loss(td)
        opt.zero_grad()
        out["loss_discriminator"].backward()
        opt.step()
    with torch.no_grad():
        learned = disc.reward(torch.eye(N_CELLS))  # [cells, K]
    for w in range(k):
        r, slope = pearson_and_slope(env.reward_table, learned[:, w])
        print(f"K={k} option {w}: Pearson r = {r:.3f}, slope {slope:.3f}")
        assert r >= 0.9, f"option {w}: Pearson r = {r:.3f}"
        assert 0.8 <= slope <= 1.25, f"option {w}: slope of g on r = {slope:.3f} (Theorem 1 allows g = r + c only)"


def pearson_and_slope(true_r: torch.Tensor, learned: torch.Tensor) -> tuple[float, float]:
    """Pearson r and the least-squares slope of ``learned`` on ``true_r`` (Pearson alone accepts g = 0.5·r)."""
    x, y = true_r - true_r.mean(), learned - learned.mean()
    return float((x * y).sum() / (x.norm() * y.norm())), float((x * y).sum() / (x * x).sum())


def stationary_cells(env: GridWorldEnv, pi: torch.Tensor) -> torch.Tensor:
    """Stationary cell distribution of ``pi`` when entering a terminal cell restarts in a uniform
    non-terminal cell: roots drawn from it make the lookahead's states follow the same
    distribution (as long on-policy rollouts do), so generated = expert is the game's fixed point."""
    cells = torch.arange(env.n_cells)
    restart = (~env.terminal).float() / (~env.terminal).sum()
    chain = torch.zeros(env.n_cells, env.n_cells)
    for a in range(4):
        nxt = env.next_cell(cells, torch.full_like(cells, a))
        chain[cells, nxt] += pi[:, a] * (~env.terminal[nxt]).float()
        chain += (pi[:, a] * env.terminal[nxt].float())[:, None] * restart
    mu = restart
    for _ in range(1000):
        mu = mu @ chain
    return mu


def fit_at_fixed_point(k, depth, weighting, terminal_cells=(), steps=300, n=3000):
    """Train a discriminator at the fixed point (generator = the soft-optimal expert, roots from its
    stationary distribution) with the recursive loss; returns the env, the learned g and the last output."""
    torch.manual_seed(0)
    gamma = 0.9
    env = GridWorldEnv(terminal_cells=terminal_cells)
    log_pi = soft_optimal_policy(env, gamma)
    actor = tabular_actor(k, log_pi.expand(k, N_CELLS, 4).clone())
    mu = stationary_cells(env, log_pi.exp())
    g = torch.Generator().manual_seed(1)

    def sample():
        cells = torch.multinomial(mu, n, replacement=True, generator=g)
        return cells, torch.multinomial(log_pi.exp()[cells], 1, generator=g).squeeze(-1)

    exp = transitions(env, *sample())
    cells, actions = sample()
    gen = transitions(env, cells, actions, option=torch.randint(0, k, (n,), generator=g), log_pi=log_pi[cells, actions])
    disc = OptionAIRLDiscriminator(N_CELLS, k, gamma=gamma, num_cells=(32, 32))
    loss = RecursiveDiscriminatorLoss(disc, actor, depth=depth, lookahead_weighting=weighting,
                                      lookahead_env_fn=gridworld_fn(terminal_cells=terminal_cells))
    opt = torch.optim.Adam(disc.parameters(), lr=1e-2)
    td = TensorDict({"expert": exp, "generated": gen}, [])
    for _ in range(steps):
        out = loss(td)
        opt.zero_grad()
        out["loss_discriminator"].backward()
        opt.step()
    with torch.no_grad():
        return env, disc.reward(torch.eye(N_CELLS)), out


@pytest.mark.parametrize("depth", [1, 2])
def test_balanced_recursive_loss_has_its_fixed_point_at_logit_zero(depth):
    """Generator = expert: D = 1/2 everywhere is optimal only if both classes weigh the same. The paper's
    literal sum weighs the generated class 1 + γ + … and shifts every logit by −log(1 + γ + …)."""
    _, _, out = fit_at_fixed_point(1, depth, "balanced")
    assert abs(float(out["mean_logit"])) <= 0.05, float(out["mean_logit"])
    if depth == 1:
        _, _, paper = fit_at_fixed_point(1, depth, "paper")
        assert float(paper["mean_logit"]) == pytest.approx(-math.log(1 + 0.9), abs=0.1)


@pytest.mark.parametrize("k", [1, 2])
def test_reward_recovery_depth1_with_terminal_cells(k):
    """Theorem 1 with the recursive loss: with terminal cells (potential 0 there) g*_ω = r exactly."""
    env, learned, _ = fit_at_fixed_point(k, 1, "balanced", terminal_cells=(5, 10))
    alive = ~env.terminal  # a terminal cell is never left, so its g is never trained
    for w in range(k):
        r, slope = pearson_and_slope(env.reward_table[alive], learned[alive, w])
        print(f"K={k} option {w}: Pearson r = {r:.3f}, slope {slope:.3f}")
        assert r >= 0.9 and 0.8 <= slope <= 1.25, f"option {w}: Pearson r = {r:.3f}, slope {slope:.3f}"
