"""Demonstrations on disk: round trip, every validation failure, the cache (regenerates broken entries)."""
import json
import shutil

import pytest
import torch
from tensordict import MemoryMappedTensor

import torchrl_oirl
import torchrl_oirl.data.demos as demos_mod
from torchrl_oirl.data import DemoError, cached_demonstrations, collect_demonstrations, load_demonstrations, \
    save_demonstrations
from torchrl_oirl.runs import build_policy, make_training_env

ENV = "GridWorld"  # 20-step episodes, exact state restore: the cheapest registered env
PARAMS = {"max_steps": 20}
MAX_STEPS = 25  # rollout length per collection round (episodes end after 20 steps)


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCHRL_OIRL_CACHE", str(tmp_path / "cache"))


@pytest.fixture(scope="module")
def setup():
    torch.manual_seed(0)
    env = make_training_env(ENV, 1, num_envs=2, seed=0, **PARAMS)
    actor, _, _ = build_policy(env, 1, ENV)
    data, stats = collect_demonstrations(env, actor, 3, max_steps=MAX_STEPS)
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


def test_collect_keeps_every_complete_episode_of_a_round(setup):
    env, actor, _, _ = setup
    rounds = []
    rollout = env.rollout
    env.rollout = lambda *a, **kw: rounds.append(1) or rollout(*a, **kw)
    try:
        data, stats = collect_demonstrations(env, actor, 4, max_steps=2 * MAX_STEPS)
    finally:
        del env.rollout
    assert len(rounds) == 1  # 2 envs x (>= 2 complete 20-step episodes) in one 50-step round
    assert stats["num_trajectories"] == 4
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
    # without an env to check against, loading works too
    td2, _ = load_demonstrations(saved)
    assert torch.equal(td2["action"], data["action"])


def test_saving_twice_replaces_atomically(saved, setup):
    env, _, data, stats = setup
    save_demonstrations(saved, data[:20], env=env, env_name=ENV, env_params=PARAMS, info={"seed": 1})
    td, meta = _load(saved, setup)
    assert td.shape[0] == 20 == meta["num_transitions"]
    assert not saved.with_name(saved.name + ".tmp").exists()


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
        return real(env, policy, num_trajectories, max_steps=MAX_STEPS)

    monkeypatch.setattr(demos_mod, "collect_demonstrations", collect)
    return calls


def test_cache_is_not_regenerated(tmp_path, setup, counting_collect):
    env, actor, _, _ = setup
    kw = dict(env=env, env_name=ENV, policy=actor, num_trajectories=2, seed=3, expert_id="abc", env_params=PARAMS)
    td1, meta1 = cached_demonstrations(tmp_path / "c", **kw)
    assert counting_collect == [2]
    entry = tmp_path / "c" / f"{ENV}-abc-n2-s3"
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
    entry = tmp_path / "c" / f"{ENV}-abc-n2-s3"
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
