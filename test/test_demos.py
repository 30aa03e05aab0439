"""Demonstrations: unbiased collection, on disk (round trip, every validation failure), the cache
(regenerates broken entries)."""
import json
import shutil

import pytest
import torch
from tensordict import MemoryMappedTensor
from tensordict.nn import TensorDictModule
from torchrl.data import Unbounded
from helpers import FixedLengthEnv

import torchrl_oirl
import torchrl_oirl.data.demos as demos_mod
from torchrl_oirl.data.demos import demo_cache_entry
from torchrl_oirl.data import DemoError, cached_demonstrations, collect_demonstrations, load_demonstrations, \
    save_demonstrations
from torchrl_oirl.runs import build_policy, make_training_env

ENV = "GridWorld"  # 20-step episodes, exact state restore: the cheapest registered env
PARAMS = {"max_steps": 20}


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCHRL_OIRL_CACHE", str(tmp_path / "cache"))


@pytest.fixture(scope="module")
def setup():
    torch.manual_seed(0)
    env = make_training_env(ENV, 1, num_envs=2, seed=0, **PARAMS)
    actor, _, _ = build_policy(env, 1, ENV)
    data, stats = collect_demonstrations(env, actor, 3)
    return env, actor, data, stats


@pytest.fixture
def saved(tmp_path, setup):
    env, _, data, stats = setup
    path = save_demonstrations(tmp_path / "demo", data, env=env, env_name=ENV, env_params=PARAMS,
                               info={**stats, "seed": 0, "expert": "test"})
    return path


def _load(path, setup, **kw):
    env = setup[0]
    return load_demonstrations(path, **{"env": env, "env_name": ENV, "env_params": PARAMS, **kw})


def _edit_meta(path, fn):
    meta_path = path / "demo_meta.json"
    meta = json.loads(meta_path.read_text())
    fn(meta)
    meta_path.write_text(json.dumps(meta))


def _a_tensor_file(path):
    meta = json.loads((path / "demo_meta.json").read_text())
    rec = meta["tensors"]["observation"]
    return path / rec["file"]


def test_collect_keeps_what_lookahead_needs(setup):
    _, _, data, stats = setup
    assert stats["num_trajectories"] == 3 and stats["num_transitions"] == data.shape[0] == 60
    for key in ("observation", "action", ("next", "observation"), ("next", "done"), ("next", "terminated"),
                ("next", "truncated"), ("next", "reward"), "sim_state", "step_count", ("next", "sim_state"),
                "traj_id"):
        assert key in data.keys(True), key
    # what the policy writes is not part of a demonstration
    assert "option" not in data.keys() and "action_log_prob" not in data.keys()
    assert data["traj_id"].unique().tolist() == [0, 1, 2]
    assert data["next", "done"].sum() == 3  # every trajectory is complete, ending with done




_ZERO_POLICY = TensorDictModule(torch.zeros_like, in_keys=["observation"], out_keys=["action"])


@pytest.mark.parametrize("num", [4, 6, 8, 13])
def test_collect_has_no_length_bias(num):
    # half the envs end every episode at step 3, half at step 50: each env runs its quota (the ceil/floor
    # split of num over the 4 envs) and nothing more, so the mix of lengths is exactly that of the quotas;
    # "the first num episodes to finish" would have been (almost) all 3-step ones
    lengths = [3, 50, 3, 50]
    quotas = [num // 4 + (i < num % 4) for i in range(4)]
    data, stats = collect_demonstrations(FixedLengthEnv(lengths), _ZERO_POLICY, num)
    assert stats["num_trajectories"] == num
    got = [int((data["traj_id"] == t).sum()) for t in range(num)]
    # episode index first, then env: env i's j-th episode is there iff j < quota[i]
    assert got == [lengths[i] for j in range(max(quotas)) for i in range(4) if j < quotas[i]]
    assert sorted(got) == sorted(length for length, q in zip(lengths, quotas) for _ in range(q))
    assert stats["expert_return_mean"] == pytest.approx(sum(got) / num)  # reward 1 per step
    for t in range(num):
        ep = data[data["traj_id"] == t]
        assert ep["observation"][0].item() == 0  # starts at a reset
        assert ep["next", "done"][-1].item() and not ep["next", "done"][:-1].any()  # one complete episode


def test_collect_with_fewer_episodes_than_envs_and_too_few_steps():
    data, stats = collect_demonstrations(FixedLengthEnv([50, 3, 3, 3]), _ZERO_POLICY, 2)
    assert [int((data["traj_id"] == t).sum()) for t in range(2)] == [50, 3]  # envs 0 and 1, one each
    with pytest.raises(RuntimeError, match="raise max_steps"):
        collect_demonstrations(FixedLengthEnv([50]), _ZERO_POLICY, 1, max_steps=10)
    with pytest.raises(ValueError, match="num_trajectories .* must be an integer >= 1, got 0"):
        collect_demonstrations(FixedLengthEnv([3]), _ZERO_POLICY, 0)


class _EveryOtherSucceeds(FixedLengthEnv):
    """FixedLengthEnv whose "sim_state" is the env's episode index: odd episodes count as successes."""

    def __init__(self, lengths):
        super().__init__(lengths)
        n = len(lengths)
        self.episode = torch.full((n,), -1.0, dtype=torch.float64)
        self.observation_spec["sim_state"] = Unbounded(shape=(n, 1), dtype=torch.float64)

    def _reset(self, td=None, **kwargs):
        n = self.batch_size[0]
        mask = torch.ones(n, dtype=torch.bool) if td is None or "_reset" not in td.keys() else td["_reset"].reshape(n)
        self.episode[mask] += 1
        return super()._reset(td, **kwargs).set("sim_state", self.episode.unsqueeze(-1).clone())

    def _step(self, td):
        return super()._step(td).set("sim_state", self.episode.unsqueeze(-1).clone())


def _odd(sim_state):
    return sim_state[..., 0] % 2 == 1


def test_collect_keeps_only_successful_episodes_when_asked():
    # env 0's episodes last 3 steps, env 1's 5; only odd episodes succeed: each env runs twice its quota
    data, stats = collect_demonstrations(_EveryOtherSucceeds([3, 5]), _ZERO_POLICY, 4, success=_odd)
    assert stats["num_trajectories"] == 4 and stats["episodes_run"] == 8 and stats["success_rate"] == 0.5
    assert [int((data["traj_id"] == t).sum()) for t in range(4)] == [3, 5, 3, 5]  # episode index, then env
    for t in range(4):
        ep = data[data["traj_id"] == t]
        assert _odd(ep["next", "sim_state"][-1]) and ep["observation"][0].item() == 0  # a success, from a reset
        assert ep["next", "done"][-1].item() and not ep["next", "done"][:-1].any()
    plain, plain_stats = collect_demonstrations(_EveryOtherSucceeds([3, 5]), _ZERO_POLICY, 4)
    ends = plain["next", "done"].squeeze(-1)
    assert "episodes_run" not in plain_stats and _odd(plain["next", "sim_state"][ends]).tolist() == [False, False, True, True]
    never = lambda s: torch.zeros(s.shape[:-1], dtype=torch.bool)  # noqa: E731
    with pytest.raises(RuntimeError, match="episodes succeeded within max_steps=20 .* succeeds more often"):
        collect_demonstrations(_EveryOtherSucceeds([3]), _ZERO_POLICY, 1, max_steps=20, success=never)
    # an expert that (almost) never succeeds is told so after 10 x the episodes asked for, not after max_steps
    with pytest.raises(RuntimeError, match=r"succeeded in 0 of 20 episodes, short of 2 successful ones within 10 x"):
        collect_demonstrations(_EveryOtherSucceeds([3, 3]), _ZERO_POLICY, 2, success=never)


def test_collect_runs_each_env_to_its_quota(setup):
    env, actor, _, _ = setup  # 2 GridWorld envs, 20-step episodes
    data, stats = collect_demonstrations(env, actor, 4)
    assert stats["num_trajectories"] == 4 and data.shape[0] == 80
    for t in range(4):
        ep = data[data["traj_id"] == t]
        done = ep["next", "done"].squeeze(-1)
        assert done[-1] and not done[:-1].any()  # exactly one episode, complete
        assert ep["step_count"][0].item() == 0  # starts at a reset


def test_round_trip(saved, setup):
    _, _, data, stats = setup
    td, meta = _load(saved, setup)
    assert td.shape == data.shape
    for key in data.keys(True, True):
        assert torch.equal(td.get(key), data.get(key)), key
        assert td.get(key).dtype == data.get(key).dtype
    assert isinstance(td["observation"], MemoryMappedTensor)  # memory-mapped, not copied
    assert meta["env"] == ENV and meta["env_params"] == PARAMS
    assert meta["version"] == torchrl_oirl.__version__ and meta["seed"] == 0
    assert meta["expert_return_mean"] == pytest.approx(stats["expert_return_mean"])
    assert meta["specs"]["observation"]["observation"] == {"shape": [16], "dtype": "torch.float32"}
    assert meta["specs"]["action"] == {"shape": [], "dtype": "torch.int64", "n": 4}
    assert meta["body"] == {"class": "GridWorldEnv"}  # MuJoCo envs add their model's digest
    # without an env to check against, loading works too
    td2, _ = load_demonstrations(saved)
    assert torch.equal(td2["action"], data["action"])


def test_saving_twice_replaces_atomically(saved, setup):
    env, _, data, stats = setup
    save_demonstrations(saved, data[:20], env=env, env_name=ENV, env_params=PARAMS, info={"seed": 1})
    td, meta = _load(saved, setup)
    assert td.shape[0] == 20 == meta["num_transitions"]
    assert sorted(p.name for p in saved.parent.iterdir()) == ["demo"]  # no temporary copies left


def test_save_refuses_dtypes_it_cannot_load_back(tmp_path, setup):
    env, _, data, _ = setup
    bad = data.clone().set("observation", data["observation"].to(torch.bfloat16))
    with pytest.raises(ValueError, match="bfloat16.*convert it first"):
        save_demonstrations(tmp_path / "d", bad, env=env, env_name=ENV)
    assert not list(tmp_path.iterdir())  # refused before writing anything


def test_wrong_env_name(saved, setup):
    with pytest.raises(DemoError, match="recorded on 'GridWorld'.*'LavaCrossing-M'"):
        _load(saved, setup, env_name="LavaCrossing-M")


def test_wrong_env_params(saved, setup):
    with pytest.raises(DemoError, match="env parameters"):
        _load(saved, setup, env_params={"max_steps": 30})
    with pytest.raises(DemoError, match="env parameters"):
        _load(saved, setup, env_params={})


def test_mismatched_observation_spec(saved, setup):
    bigger = make_training_env(ENV, 1, num_envs=1, height=5, width=5, **PARAMS)  # 25 cells, not 16
    with pytest.raises(DemoError, match="Observation 'observation'"):
        load_demonstrations(saved, env=bigger, env_name=ENV)


def test_mismatched_action_spec(saved, setup):
    # a file recorded with another action space (here: 8-dim continuous actions)
    _edit_meta(saved, lambda m: m["specs"].__setitem__("action", {"shape": [8], "dtype": "torch.float32"}))
    with pytest.raises(DemoError, match="Actions"):
        _load(saved, setup)


def test_mismatched_number_of_discrete_actions(saved, setup):
    from torchrl.data import Categorical

    env = make_training_env(ENV, 1, num_envs=1, **PARAMS)
    env.base_env.action_spec = Categorical(3, shape=env.batch_size, dtype=torch.int64)
    with pytest.raises(DemoError, match="Actions"):
        load_demonstrations(saved, env=env, env_name=ENV)


def test_truncated_tensor_file(saved, setup):
    f = _a_tensor_file(saved)
    f.write_bytes(f.read_bytes()[:-4])
    with pytest.raises(DemoError, match="missing or truncated"):
        _load(saved, setup)


def test_missing_tensor_file(saved, setup):
    _a_tensor_file(saved).unlink()
    with pytest.raises(DemoError, match="missing or truncated"):
        _load(saved, setup)


def test_altered_bytes_checksum_mismatch(saved, setup):
    f = _a_tensor_file(saved)
    raw = bytearray(f.read_bytes())
    raw[5] ^= 0xFF  # same size, one byte flipped
    f.write_bytes(bytes(raw))
    with pytest.raises(DemoError, match="checksum mismatch"):
        _load(saved, setup)
    _load(saved, setup, verify=False)  # explicitly unverified loading maps it anyway


def test_missing_metadata(saved, setup):
    (saved / "demo_meta.json").unlink()
    with pytest.raises(DemoError, match="no demo_meta.json"):
        _load(saved, setup)
    with pytest.raises(DemoError, match="not a demonstration directory"):
        _load(saved.parent / "does-not-exist", setup)


def test_corrupt_metadata(saved, setup):
    (saved / "demo_meta.json").write_text('{"format": 1, "env": "GridWo')
    with pytest.raises(DemoError, match="corrupt"):
        _load(saved, setup)


def test_unsupported_format(saved, setup):
    _edit_meta(saved, lambda m: m.__setitem__("format", 99))
    with pytest.raises(DemoError, match="unsupported demo format"):
        _load(saved, setup)


@pytest.mark.parametrize("edit", ["drop_tensors", "drop_specs", "not_an_object", "wrong_num_transitions"])
def test_incomplete_metadata(saved, setup, edit):
    meta_path = saved / "demo_meta.json"
    meta = json.loads(meta_path.read_text())
    if edit == "not_an_object":
        meta = [meta]
    elif edit == "wrong_num_transitions":
        meta["num_transitions"] += 1
    else:
        del meta[edit.split("_", 1)[1]]
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(DemoError):
        _load(saved, setup)


def test_unsupported_dtype_in_metadata(saved, setup):
    # e.g. "object" would need unpickling: only a whitelist of plain dtypes is mapped
    _edit_meta(saved, lambda m: m["tensors"]["observation"].__setitem__("dtype", "object"))
    with pytest.raises(DemoError, match="unsupported dtype or file name"):
        _load(saved, setup)


@pytest.mark.parametrize("name", ["../outside.memmap", "/etc/passwd", "sub/dir.memmap", ".."])
def test_path_traversal_in_metadata(saved, setup, name):
    outside = saved.parent / "outside.memmap"
    shutil.copy(_a_tensor_file(saved), outside)  # a right-sized file outside the demo dir: still refused
    _edit_meta(saved, lambda m: m["tensors"]["observation"].__setitem__("file", name))
    with pytest.raises(DemoError, match="unsupported dtype or file name"):
        _load(saved, setup)


# ---------------------------------------------------------------- cache


@pytest.fixture
def counting_collect(monkeypatch):
    calls = []
    real = demos_mod.collect_demonstrations

    def collect(env, policy, num_trajectories=50, **kw):
        calls.append(num_trajectories)
        return real(env, policy, num_trajectories, **kw)

    monkeypatch.setattr(demos_mod, "collect_demonstrations", collect)
    return calls


def test_cache_is_not_regenerated(tmp_path, setup, counting_collect):
    env, actor, _, _ = setup
    kw = dict(env=env, env_name=ENV, policy=actor, num_trajectories=2, seed=3, expert_id="abc", env_params=PARAMS)
    td1, meta1 = cached_demonstrations(tmp_path / "c", **kw)
    assert counting_collect == [2]
    entry = demo_cache_entry(tmp_path / "c", ENV, "abc", 2, 3)
    assert (entry / "demo_meta.json").is_file()
    mtime = (entry / "demo_meta.json").stat().st_mtime_ns
    td2, meta2 = cached_demonstrations(tmp_path / "c", **kw)
    assert counting_collect == [2]  # loaded, not collected again
    assert (entry / "demo_meta.json").stat().st_mtime_ns == mtime
    assert meta2 == meta1 and torch.equal(td1["observation"], td2["observation"])
    # another seed or expert is another entry
    cached_demonstrations(tmp_path / "c", **{**kw, "seed": 4})
    assert counting_collect == [2, 2]


@pytest.mark.parametrize("damage", ["truncate", "flip", "meta"])
def test_broken_cache_entry_is_regenerated(tmp_path, setup, counting_collect, damage):
    env, actor, _, _ = setup
    kw = dict(env=env, env_name=ENV, policy=actor, num_trajectories=2, seed=3, expert_id="abc", env_params=PARAMS)
    cached_demonstrations(tmp_path / "c", **kw)
    entry = demo_cache_entry(tmp_path / "c", ENV, "abc", 2, 3)
    f = _a_tensor_file(entry)
    if damage == "truncate":
        f.write_bytes(f.read_bytes()[:10])
    elif damage == "flip":
        raw = bytearray(f.read_bytes())
        raw[0] ^= 1
        f.write_bytes(bytes(raw))
    else:
        (entry / "demo_meta.json").write_text("{not json")
    td, meta = cached_demonstrations(tmp_path / "c", **kw)
    assert counting_collect == [2, 2]  # regenerated, never used broken
    assert td.shape[0] == meta["num_transitions"] > 0
    load_demonstrations(entry, env=env, env_name=ENV, env_params=PARAMS)  # the new entry is valid


def test_bundled_expert_demonstrations_are_cached(tmp_path, monkeypatch, counting_collect):
    from torchrl_oirl.runs.oirl import expert_demonstrations

    demos1, meta1, actor, expert_meta = expert_demonstrations("LavaCrossing-M", "LavaCrossing-M", 2, seed=0,
                                                              cache_dir=tmp_path / "c")
    assert counting_collect == [2] and expert_meta["env"] == "LavaCrossing-M"
    assert meta1["expert_return_mean"] > 0.5  # the bundled expert solves its maze
    demos2, meta2, _, _ = expert_demonstrations("LavaCrossing-M", "LavaCrossing-M", 2, seed=0,
                                                cache_dir=tmp_path / "c")
    assert counting_collect == [2] and meta2 == meta1
    assert torch.equal(demos1["action"], demos2["action"])
