"""Expert demonstrations on disk: memory-mapped tensors + a metadata record, validated on load.

Layout of a demo directory::

    demo_meta.json        env name and parameters, specs, expert return, seed, version,
                          and for every tensor: file, dtype, shape and sha256
    <key>.memmap          one raw memory-mapped file per tensor

Loading never unpickles anything: tensors are mapped from raw files with the dtype and
shape of the metadata (a whitelist of dtypes), after checking each file's size and
checksum, so a truncated, corrupt or tampered file is rejected, never silently used.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path
from typing import Any

import torch
from tensordict import MemoryMappedTensor, TensorDict, TensorDictBase
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

import torchrl_oirl

__all__ = ["DemoError", "collect_demonstrations", "save_demonstrations", "load_demonstrations",
           "cached_demonstrations", "DEMO_FORMAT"]

DEMO_FORMAT = 1
_DTYPES = {str(d): d for d in (torch.float32, torch.float64, torch.int64, torch.int32, torch.uint8, torch.bool)}


class DemoError(ValueError):
    """A demonstration file that is missing, corrupt, or does not match the env."""


def _spec_record(env: EnvBase) -> dict[str, Any]:
    obs = {}
    for key, leaf in env.observation_spec_unbatched.items(True, True):
        name = key if isinstance(key, str) else "/".join(key)
        obs[name] = {"shape": list(leaf.shape), "dtype": str(leaf.dtype)}
    act = env.action_spec_unbatched
    action = {"shape": list(act.shape), "dtype": str(act.dtype)}
    if act.dtype.is_floating_point:
        action["low"] = act.space.low.reshape(-1).tolist()
        action["high"] = act.space.high.reshape(-1).tolist()
    else:
        action["n"] = int(act.space.n)
    return {"observation": obs, "action": action}


@torch.no_grad()
def collect_demonstrations(
    env: EnvBase,
    policy,
    num_trajectories: int = 50,
    *,
    deterministic: bool = False,
    max_steps: int = 1000,
) -> tuple[TensorDict, dict[str, float]]:
    """Run ``policy`` on the batched ``env`` until ``num_trajectories`` complete episodes exist.

    Each round is one ``env.rollout(max_steps)`` of every env (with auto-reset); all complete
    episodes of a round are kept (each env's first, then each env's second, ...), the
    unfinished tail of each env is dropped.

    Returns flat transitions (observations, action, ``next`` observations, reward, done flags,
    simulator state and step counts, ``traj_id``) and return statistics. The expert acts
    stochastically by default (AIRL's demonstrations are samples of the expert policy).
    """
    if num_trajectories < 1:
        raise ValueError(f"num_trajectories must be >= 1, got {num_trajectories}.")
    n = env.batch_size[0] if len(env.batch_size) else 1
    episodes: list[TensorDictBase] = []
    etype = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
    keep = None
    with set_exploration_type(etype):
        while len(episodes) < num_trajectories:
            roll = env.rollout(max_steps, policy, break_when_any_done=False, auto_reset=True)
            roll = roll.reshape(n, -1) if roll.ndim == 1 else roll
            if keep is None:
                keep = [k for k in roll.keys(True, True) if not _is_policy_key(k)]
            done = roll.get(("next", "done")).squeeze(-1)
            # every complete episode of the round (auto-reset starts the next one on the step after
            # a done), taken episode index first across envs, so a round of short episodes is not
            # thrown away after each env's first one
            ends = [done[i].nonzero().flatten().tolist() for i in range(n)]
            for j in range(max(map(len, ends))):
                for i in range(n):
                    if j < len(ends[i]) and len(episodes) < num_trajectories:
                        start = ends[i][j - 1] + 1 if j else 0
                        episodes.append(roll[i, start: ends[i][j] + 1].select(*keep))
    returns = torch.stack([ep.get(("next", "reward")).sum() for ep in episodes])
    for i, ep in enumerate(episodes):
        ep.set("traj_id", torch.full(ep.shape, i, dtype=torch.long))
    data = torch.cat(episodes, 0)
    stats = {"expert_return_mean": float(returns.mean()), "expert_return_std": float(returns.std(unbiased=False)),
             "num_trajectories": len(episodes), "num_transitions": int(data.shape[0])}
    return data, stats


def _is_policy_key(key) -> bool:
    # what the policy writes is not part of a demonstration (options are the learner's business)
    name = key if isinstance(key, str) else key[-1]
    return name in ("option", "prev_option", "option_terminated", "option_log_prob", "termination_prob",
                    "action_log_prob", "is_init", "episode_reward") or (isinstance(key, tuple) and key[0] == "collector")


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def save_demonstrations(path: str | os.PathLike, data: TensorDictBase, *, env: EnvBase, env_name: str,
                        env_params: dict | None = None, info: dict | None = None) -> Path:
    """Write ``data`` memory-mapped under ``path`` with its metadata (atomically: a temp dir renamed)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    tensors = {}
    for key, value in data.items(True, True):
        name = key if isinstance(key, str) else "/".join(key)
        rel = name.replace("/", "__") + ".memmap"
        value = value.contiguous()
        mm = MemoryMappedTensor.from_tensor(value, filename=str(tmp / rel))
        del mm
        tensors[name] = {"file": rel, "dtype": str(value.dtype), "shape": list(value.shape),
                         "sha256": _sha256(tmp / rel)}
    reserved = {"format", "version", "env", "env_params", "specs", "num_transitions", "tensors"}
    info = dict(info or {})
    if info.get("num_transitions") == int(data.shape[0]):
        info.pop("num_transitions")  # collect_demonstrations' statistics repeat it; they agree
    clash = reserved & set(info)
    if clash:
        raise ValueError(f"info may not overwrite the reserved metadata fields {sorted(clash)}.")
    meta = {
        "format": DEMO_FORMAT,
        "version": torchrl_oirl.__version__,
        "env": env_name,
        "env_params": dict(env_params or {}),
        "specs": _spec_record(env),
        "num_transitions": int(data.shape[0]),
        "tensors": tensors,
        **info,
    }
    (tmp / "demo_meta.json").write_text(json.dumps(meta, indent=2, default=str))
    if path.exists():
        shutil.rmtree(path)
    os.replace(tmp, path)
    return path


def load_demonstrations(path: str | os.PathLike, *, env: EnvBase | None = None, env_name: str | None = None,
                        env_params: dict | None = None, verify: bool = True) -> tuple[TensorDict, dict]:
    """Map a demo directory back as a TensorDict and check it against the env being trained on.

    Raises :class:`DemoError` naming the problem: missing/corrupt metadata, a truncated or
    altered tensor file, another env or other env parameters, or specs that differ.
    """
    path = Path(path)
    meta_path = path / "demo_meta.json"
    if not meta_path.is_file():
        raise DemoError(f"{path} is not a demonstration directory (no demo_meta.json).")
    try:
        meta = json.loads(meta_path.read_text())
    except json.JSONDecodeError as err:
        raise DemoError(f"{meta_path} is corrupt: {err}") from err
    if not isinstance(meta, dict):
        raise DemoError(f"{meta_path} is corrupt: expected a JSON object, got {type(meta).__name__}.")
    if meta.get("format") != DEMO_FORMAT:
        raise DemoError(f"{path}: unsupported demo format {meta.get('format')!r} (expected {DEMO_FORMAT}).")
    missing = [k for k in ("env", "env_params", "specs", "num_transitions", "tensors") if k not in meta]
    if missing or not isinstance(meta.get("tensors"), dict) or not isinstance(meta.get("specs"), dict):
        raise DemoError(f"{meta_path} is corrupt: missing or malformed fields {missing or ['tensors/specs']}.")
    if env_name is not None and meta["env"] != env_name:
        raise DemoError(f"Demonstrations in {path} were recorded on {meta['env']!r}, but training is on {env_name!r}.")
    if env_params is not None and meta["env_params"] != json.loads(json.dumps(env_params, default=str)):
        raise DemoError(f"Demonstrations in {path} used env parameters {meta['env_params']}, training uses {env_params}.")
    if env is not None:
        want = _spec_record(env)
        if not isinstance(meta["specs"].get("observation"), dict) or "action" not in meta["specs"]:
            raise DemoError(f"{meta_path} is corrupt: malformed 'specs'.")
        for name, rec in meta["specs"]["observation"].items():
            if name in want["observation"] and want["observation"][name] != rec:
                raise DemoError(
                    f"Observation {name!r} in {path} is {rec}, but the env's is {want['observation'][name]}."
                )
        if meta["specs"]["action"] != want["action"]:
            raise DemoError(f"Actions in {path} are {meta['specs']['action']}, but the env's are {want['action']}.")
    n = meta["num_transitions"]
    out = {}
    for name, rec in meta["tensors"].items():
        file = path / rec["file"]
        if rec["dtype"] not in _DTYPES or "/" in rec["file"] or ".." in rec["file"]:
            raise DemoError(f"{path}: tensor {name!r} has an unsupported dtype or file name.")
        dtype = _DTYPES[rec["dtype"]]
        numel = 1
        for s in rec["shape"]:
            numel *= s
        expected = numel * torch.empty((), dtype=dtype).element_size()
        if not file.is_file() or file.stat().st_size != expected:
            raise DemoError(f"{path}: tensor file {rec['file']} is missing or truncated.")
        if verify and _sha256(file) != rec["sha256"]:
            raise DemoError(f"{path}: tensor file {rec['file']} is corrupt (checksum mismatch).")
        if not rec["shape"] or rec["shape"][0] != n:
            raise DemoError(f"{path}: tensor {name!r} has shape {rec['shape']}, but the file holds {n} transitions.")
        out[tuple(name.split("/")) if "/" in name else name] = MemoryMappedTensor.from_filename(
            str(file), dtype=dtype, shape=torch.Size(rec["shape"]))
    td = TensorDict({}, batch_size=[n])
    for key, value in out.items():
        td.set(key, value)
    return td, meta


def cached_demonstrations(cache_dir: str | os.PathLike, *, env: EnvBase, env_name: str, policy, num_trajectories: int,
                          seed: int, expert_id: str, env_params: dict | None = None) -> tuple[TensorDict, dict]:
    """Load demonstrations from ``cache_dir/<env>-<expert_id>-n<N>-s<seed>`` or collect and store them there."""
    path = Path(cache_dir) / f"{env_name}-{expert_id}-n{num_trajectories}-s{seed}"
    if (path / "demo_meta.json").is_file():
        try:
            return load_demonstrations(path, env=env, env_name=env_name, env_params=env_params)
        except DemoError:
            shutil.rmtree(path)  # a broken cache entry is regenerated, never used
    env.set_seed(seed)
    with torch.random.fork_rng():
        torch.manual_seed(seed)  # the expert's own sampling is seeded too: the cache key names the seed
        data, stats = collect_demonstrations(env, policy, num_trajectories)
    save_demonstrations(path, data, env=env, env_name=env_name, env_params=env_params,
                        info={**stats, "seed": seed, "expert": expert_id})
    return load_demonstrations(path, env=env, env_name=env_name, env_params=env_params)
