"""Expert demonstrations on disk: memory-mapped tensors + a metadata record, validated on load.

Layout of a demo directory::

    demo_meta.json        env name and parameters, specs, body (the MuJoCo model's digest:
                          Ant and BigAnt share their specs), expert return, seed, version,
                          and for every tensor: file, dtype, shape and sha256
    <key>.memmap          one raw memory-mapped file per tensor

Loading never unpickles anything: tensors are mapped from raw files with the dtype and
shape of the metadata (a whitelist of dtypes), after checking each file's size and
checksum, so a truncated, corrupt or tampered file is rejected, never silently used.

Writing is safe against concurrent writers (two runs started at once on one machine): every
writer fills a temporary name of its own (pid + random) and publishes it with one atomic
rename, and :func:`cached_demonstrations` fills a cache entry under an exclusive lock
(``<entry>.lock``, ``fcntl.flock``), so a second process waits and then loads the finished
entry instead of collecting it again. :func:`atomic_file` is the same for single files (the
experts' and results' writers use it).
"""
from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import re
import secrets
import shutil
import sys
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np
import torch
from tensordict import MemoryMappedTensor, TensorDict, TensorDictBase
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

import torchrl_oirl
from torchrl_oirl.envs.unwrap import innermost_env
from torchrl_oirl.trainers.evaluation import episode_quotas

try:  # POSIX; elsewhere concurrent cache fills fall back to "both write, the loser discards its copy"
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None

__all__ = ["DemoError", "collect_demonstrations", "save_demonstrations", "load_demonstrations",
           "cached_demonstrations", "atomic_file", "DEMO_FORMAT"]

DEMO_FORMAT = 1
_DTYPES = {str(d): d for d in (torch.float32, torch.float64, torch.int64, torch.int32, torch.uint8, torch.bool)}
_TENSOR_FIELDS = ("file", "dtype", "shape", "sha256")


DEMO_COLLECTION_VERSION = 2
"""Part of every cache key: a change to how demonstrations are collected never reuses older entries."""


class DemoError(ValueError):
    """A demonstration file that is missing, corrupt, or does not match the env."""


# ---------------------------------------------------------------- writes that a concurrent writer cannot break

# errors a rerun can fix, and how (anything else is raised as it is)
_WRITE_HINTS = {errno.ENOSPC: "free disk space", errno.EDQUOT: "free disk space (disk quota exceeded)",
                errno.EACCES: "make the directory writable or write elsewhere",
                errno.EPERM: "make the directory writable or write elsewhere",
                errno.EROFS: "write to a writable file system"}


def _private_name(path: Path, kind: str) -> Path:
    # unique to this writer (pid + random), hidden, and with the real extension (savefig reads it);
    # the pid tells a crashed writer's leftovers from a live writer's
    return path.with_name(f".{path.name}.{kind}-{os.getpid()}-{secrets.token_hex(4)}{path.suffix}")


def _write_failed(path: Path, err: OSError) -> OSError:
    return OSError(err.errno, f"Could not write {path} ({err.strerror or err}): nothing was replaced there (the "
                              f"write went to a temporary name, now removed); {_WRITE_HINTS[err.errno]} and run again.")


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike) -> Iterator[Path]:
    """Write one file as an atomic replacement: yields a temporary path next to ``path`` (unique to
    this writer, same extension) that is renamed over ``path`` when the block succeeds and removed
    when it fails. Readers see the old file or the new one, never a partial one; concurrent writers
    never write into each other's file (the last rename wins); a failed write (disk full) leaves
    ``path`` as it was and raises an ``OSError`` that says so.

    Example:
        >>> with atomic_file("results.json") as tmp:  # doctest: +SKIP
        ...     tmp.write_text("{}")
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _private_name(path, "tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException as err:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if isinstance(err, OSError) and err.errno in _WRITE_HINTS:
            raise _write_failed(path, err) from err
        raise


def _publish_dir(tmp: Path, path: Path, replace: bool) -> bool:
    """Rename the finished directory ``tmp`` to ``path`` in one step. An existing ``path`` is moved
    aside first (``replace``; a reader that mapped its files keeps them) or kept and ``tmp``
    discarded (another writer finished first). Returns whether ``tmp`` was published."""
    aside: list[Path] = []
    try:
        for _ in range(100):
            try:
                os.rename(tmp, path)  # atomic; refuses a non-empty target directory
                return True
            except OSError as err:
                if err.errno not in (errno.ENOTEMPTY, errno.EEXIST):
                    raise
            if not replace:
                shutil.rmtree(tmp, ignore_errors=True)
                return False
            old = _private_name(path, "old")
            with contextlib.suppress(FileNotFoundError):  # another writer moved it aside first: try again
                os.rename(path, old)
                aside.append(old)
        raise OSError(errno.EBUSY, f"Could not publish {path}: other writers kept replacing it; run again.")
    finally:
        for old in aside:
            shutil.rmtree(old, ignore_errors=True)


def _remove_dead_writers_leftovers(path: Path) -> None:
    """Delete the temporary copies of ``path`` that writers killed mid-write left behind (their pid is gone)."""
    pattern = re.compile(re.escape(f".{path.name}.") + r"(?:tmp|old)-(\d+)-[0-9a-f]{8}" + re.escape(path.suffix))
    for p in path.parent.glob(f".{path.name}.*"):
        m = pattern.fullmatch(p.name)
        if m is None or int(m.group(1)) == os.getpid():
            continue
        try:
            os.kill(int(m.group(1)), 0)  # signal 0: only asks whether the process exists
        except ProcessLookupError:
            if p.is_dir():
                shutil.rmtree(p, ignore_errors=True)
            else:
                p.unlink(missing_ok=True)
        except OSError:
            pass  # exists (another user's) or unknown: leave it


@contextlib.contextmanager
def _exclusive(path: Path) -> Iterator[None]:
    """Hold ``<path>.lock`` exclusively (``fcntl.flock``; released when the holder exits, even killed).
    The lock file stays: deleting it would let a waiting and a new process lock different files."""
    if fcntl is None:
        yield
        return
    with open(path.with_name(path.name + ".lock"), "a") as f:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            print(f"waiting for another process to finish {path} (lock {f.name}) ...", file=sys.stderr, flush=True)
            fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        yield


# ---------------------------------------------------------------- collection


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


# what tells MuJoCo bodies apart (geometry, masses, joints, actuators)
_BODY_FIELDS = ("body_mass", "body_pos", "body_quat", "body_inertia", "geom_type", "geom_size", "geom_pos",
                "jnt_type", "jnt_range", "actuator_gear", "actuator_ctrlrange")


def _body_record(env: EnvBase) -> dict[str, str]:
    """The simulated body, which the specs do not show (Ant and BigAnt have the same observation and
    action specs): the base env's class and, for MuJoCo envs, a digest of the compiled model
    (rounded to 1e-6, so recompiling the same model elsewhere gives the same digest)."""
    base = innermost_env(env)
    record = {"class": type(base).__name__}
    model = getattr(base, "model", None)
    if model is not None and all(hasattr(model, f) for f in _BODY_FIELDS):
        h = hashlib.sha256()
        for f in _BODY_FIELDS:
            h.update((np.round(np.asarray(getattr(model, f), dtype=np.float64), 6) + 0.0).tobytes())  # + 0.0: -0 → 0
        record["model"] = h.hexdigest()[:16]
    return record


MAX_FAILURE_RATIO = 10
"""With a success filter, :func:`collect_demonstrations` gives up after this many times the episodes asked for."""


@torch.no_grad()
def collect_demonstrations(
    env: EnvBase,
    policy,
    num_trajectories: int = 50,
    *,
    deterministic: bool = False,
    max_steps: int = 100_000,
    success: Callable[[torch.Tensor], torch.Tensor] | None = None,
) -> tuple[TensorDict, dict[str, float]]:
    """Run ``policy`` on the batched ``env`` for ``num_trajectories`` complete, independent episodes.

    Env ``i`` runs its quota of episodes (``num_trajectories`` split over the envs, the first
    ``num_trajectories % num_envs`` envs running one more), one after the other from a reset, and
    what it runs beyond its quota is ignored: every episode starts at a reset and counts once,
    whatever its length. (Keeping the first episodes to *finish*, or dropping each env's episode in
    progress at the end of a fixed-length rollout, would over-represent short episodes.) Episodes
    are ordered by episode index, then env.

    With ``success`` (``f(sim_state [..., D]) -> bool [...]``, e.g.
    :func:`~torchrl_oirl.experts.waypoint.success_fn`) only successful episodes are demonstrations: env ``i`` runs
    episodes until ``quota[i]`` of them succeeded (judged at their last step's ``("next", "sim_state")``) and keeps
    those — a sample of the expert's successes, for an expert that sometimes fails a sparse task.

    Returns flat transitions (observations, action, ``next`` observations, reward, done flags,
    simulator state and step counts, ``traj_id``) and return statistics (with ``success``, also
    ``episodes_run`` and ``success_rate``: how many episodes it took, and the share that succeeded). The expert acts
    stochastically by default (AIRL's demonstrations are samples of the expert policy).

    Raises:
        ValueError: ``num_trajectories < 1``.
        RuntimeError: ``max_steps`` batched steps end before every env has run its quota, or with ``success``
            :data:`MAX_FAILURE_RATIO` times ``num_trajectories`` episodes end first.
    """
    if not isinstance(num_trajectories, int) or num_trajectories < 1:
        raise ValueError(f"num_trajectories (the number of expert episodes) must be an integer >= 1, "
                         f"got {num_trajectories!r}.")
    n = env.batch_size.numel() if len(env.batch_size) else 1
    quota = episode_quotas(num_trajectories, n)
    wanted = torch.tensor(quota)
    kept_seen = torch.zeros(n, dtype=torch.long)  # episodes ended (with success: succeeded) per env
    ended_total, give_up = 0, MAX_FAILURE_RATIO * num_trajectories  # with success: episodes ended, and the limit
    steps: list[TensorDictBase] = []
    keep = None
    etype = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
    with set_exploration_type(etype):
        td = env.reset()
        for _ in range(max_steps):
            # TorchRL's step → reset-where-done, so each env's episodes follow each other from resets
            td, td_next = env.step_and_maybe_reset(policy(td))
            if keep is None:
                keep = [k for k in td.keys(True, True) if not _is_policy_key(k)]
            steps.append(td.select(*keep))
            ended = td.get(("next", "done")).reshape(n).cpu()
            if success is not None:
                ended_total += int(ended.sum())
                ended = ended & success(td.get(("next", "sim_state"))).reshape(n).cpu()
                if ended_total >= give_up and not bool((kept_seen + ended >= wanted).all()):
                    raise RuntimeError(
                        f"collect_demonstrations: the expert succeeded in {int(kept_seen.sum() + ended.sum())} of "
                        f"{ended_total} episodes, short of {num_trajectories} successful ones within "
                        f"{MAX_FAILURE_RATIO} x as many episodes: use an expert that succeeds more often, or keep "
                        f"every episode (no success filter).")
            kept_seen += ended
            if bool((kept_seen >= wanted).all()):
                break
            td = td_next
        else:
            what = "succeeded" if success is not None else "ended"
            raise RuntimeError(
                f"collect_demonstrations: {int(torch.minimum(kept_seen, wanted).sum())} of "
                f"{num_trajectories} episodes {what} within max_steps={max_steps} batched steps; raise max_steps "
                f"above the env's episode horizon{' (or use an expert that succeeds more often)' if success else ''}."
            )
    roll = torch.stack(steps, len(env.batch_size)).reshape(n, -1)  # [env, time]
    done = roll.get(("next", "done")).reshape(n, -1)
    bounds, episodes_run = [], 0  # per env: (start, end) of the episodes kept
    for i in range(n):
        ends = done[i].nonzero().flatten().tolist()
        starts = [0] + [e + 1 for e in ends[:-1]]
        if success is not None:
            won = success(roll[i].get(("next", "sim_state"))[ends]).reshape(-1).tolist()
            pairs = [(a, b) for a, b, w in zip(starts, ends, won) if w][: quota[i]]
        else:
            pairs = list(zip(starts, ends))[: quota[i]]
        bounds.append(pairs)
        episodes_run += ends.index(pairs[-1][1]) + 1 if pairs else 0
    episodes: list[TensorDictBase] = []
    for j in range(max(quota)):
        for i in range(n):
            if j < quota[i]:
                start, end = bounds[i][j]
                episodes.append(roll[i, start: end + 1])
    returns = torch.stack([ep.get(("next", "reward")).sum() for ep in episodes])
    for i, ep in enumerate(episodes):
        ep.set("traj_id", torch.full(ep.shape, i, dtype=torch.long))
    data = torch.cat(episodes, 0)
    stats = {"expert_return_mean": float(returns.mean()), "expert_return_std": float(returns.std(unbiased=False)),
             "num_trajectories": len(episodes), "num_transitions": int(data.shape[0])}
    if success is not None:
        stats.update(episodes_run=episodes_run, success_rate=len(episodes) / episodes_run)
    return data, stats


def _is_policy_key(key) -> bool:
    # what the policy writes is not part of a demonstration (options are the learner's business)
    name = key if isinstance(key, str) else key[-1]
    return name in ("option", "prev_option", "option_terminated", "option_log_prob", "termination_prob",
                    "action_log_prob", "is_init", "episode_reward") or (isinstance(key, tuple) and key[0] == "collector")


# ---------------------------------------------------------------- files


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def save_demonstrations(path: str | os.PathLike, data: TensorDictBase, *, env: EnvBase, env_name: str,
                        env_params: dict | None = None, info: dict | None = None, replace: bool = True) -> Path:
    """Write ``data`` under the directory ``path``: one raw file per tensor and ``demo_meta.json``.

    The directory is filled under a temporary name unique to this writer and renamed to ``path``
    in one step, so readers never see a partial directory and concurrent writers never mix their
    files. An existing ``path`` is replaced (``replace=True``) or kept and this copy discarded
    (``replace=False``: the cache's "first finished entry wins"). A failed write (disk full)
    leaves ``path`` as it was and raises an ``OSError`` that says so.
    """
    path = Path(path)
    reserved = {"format", "version", "env", "env_params", "specs", "body", "num_transitions", "tensors"}
    info = dict(info or {})
    if info.get("num_transitions") == int(data.shape[0]):
        info.pop("num_transitions")  # collect_demonstrations' statistics repeat it; they agree
    clash = reserved & set(info)
    if clash:
        raise ValueError(f"info may not overwrite the reserved metadata fields {sorted(clash)}; rename those entries.")
    for key, value in data.items(True, True):
        if str(value.dtype) not in _DTYPES:
            raise ValueError(f"Tensor {key!r} has dtype {value.dtype}, which demonstration files do not store "
                             f"(supported: {', '.join(_DTYPES)}); convert it first, e.g. with .float().")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _private_name(path, "tmp")
    try:
        tmp.mkdir()
        tensors = {}
        for key, value in data.items(True, True):
            name = key if isinstance(key, str) else "/".join(key)
            rel = name.replace("/", "__") + ".memmap"
            # plain writes, not a memory map: a full disk then raises ENOSPC instead of a SIGBUS,
            # and the checksum is of the very bytes written
            raw = memoryview(value.detach().cpu().contiguous().numpy()).cast("B")
            with open(tmp / rel, "wb") as f:
                f.write(raw)
            tensors[name] = {"file": rel, "dtype": str(value.dtype), "shape": list(value.shape),
                             "sha256": hashlib.sha256(raw).hexdigest()}
        meta = {
            "format": DEMO_FORMAT,
            "version": torchrl_oirl.__version__,
            "env": env_name,
            "env_params": dict(env_params or {}),
            "specs": _spec_record(env),
            "body": _body_record(env),
            "num_transitions": int(data.shape[0]),
            "tensors": tensors,
            **info,
        }
        (tmp / "demo_meta.json").write_text(json.dumps(meta, indent=2, default=str))
        _publish_dir(tmp, path, replace)
    except BaseException as err:
        shutil.rmtree(tmp, ignore_errors=True)
        if isinstance(err, OSError) and err.errno in _WRITE_HINTS:
            raise _write_failed(path, err) from err
        raise
    return path


_AGAIN = "collect the demonstrations again (a cache entry is collected again when deleted)"


def load_demonstrations(path: str | os.PathLike, *, env: EnvBase | None = None, env_name: str | None = None,
                        env_params: dict | None = None, verify: bool = True) -> tuple[TensorDict, dict]:
    """Map a demo directory back as a TensorDict and check it against the env being trained on.

    Raises :class:`DemoError` naming the problem and what to do: missing/corrupt metadata, a
    truncated or altered tensor file, another env, other env parameters, another body (e.g. Ant
    demonstrations for BigAnt, whose specs are the same), or specs that differ.
    """
    path = Path(path)
    meta_path = path / "demo_meta.json"
    if not meta_path.is_file():
        raise DemoError(f"{path} is not a demonstration directory (no demo_meta.json): pass a directory written by "
                        f"save_demonstrations or cached_demonstrations.")
    try:
        meta = json.loads(meta_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise DemoError(f"{meta_path} is corrupt ({err}): delete {path} and {_AGAIN}.") from err
    if not isinstance(meta, dict):
        raise DemoError(f"{meta_path} is corrupt (expected a JSON object, got {type(meta).__name__}): "
                        f"delete {path} and {_AGAIN}.")
    if meta.get("format") != DEMO_FORMAT:
        raise DemoError(f"{path}: unsupported demo format {meta.get('format')!r} (this version reads format "
                        f"{DEMO_FORMAT}): collect the demonstrations again with this version (a cache entry is "
                        f"collected again when deleted).")
    missing = [k for k in ("env", "env_params", "specs", "num_transitions", "tensors") if k not in meta]
    if (missing or not isinstance(meta.get("tensors"), dict) or not isinstance(meta.get("specs"), dict)
            or not isinstance(meta.get("num_transitions"), int)):
        raise DemoError(f"{meta_path} is corrupt (missing or malformed fields "
                        f"{missing or ['tensors/specs/num_transitions']}): delete {path} and {_AGAIN}.")
    recorded = meta["env"]
    if env_name is not None and recorded != env_name:
        raise DemoError(f"Demonstrations in {path} were recorded on {recorded!r}, but training is on {env_name!r}: "
                        f"use demonstrations recorded on {env_name!r} (cached_demonstrations(env_name={env_name!r}, "
                        f"...)) or train on {recorded!r}.")
    if env_params is not None and meta["env_params"] != json.loads(json.dumps(env_params, default=str)):
        raise DemoError(f"Demonstrations in {path} used env parameters {meta['env_params']}, training uses "
                        f"{env_params}: collect demonstrations with the training parameters, or train with theirs.")
    if env is not None:
        want = _spec_record(env)
        if not isinstance(meta["specs"].get("observation"), dict) or "action" not in meta["specs"]:
            raise DemoError(f"{meta_path} is corrupt (malformed 'specs'): delete {path} and {_AGAIN}.")
        other = f"these demonstrations were recorded on {recorded!r}; use demonstrations recorded on this env"
        for name, rec in meta["specs"]["observation"].items():
            if name in want["observation"] and want["observation"][name] != rec:
                raise DemoError(f"Observation {name!r} in {path} is {rec}, but the env's is "
                                f"{want['observation'][name]}: {other}.")
        if meta["specs"]["action"] != want["action"]:
            raise DemoError(f"Actions in {path} are {meta['specs']['action']}, but the env's are {want['action']}: "
                            f"{other}.")
        body = _body_record(env)
        if "body" in meta and meta["body"] != body:  # files from before bodies were recorded: not checked
            raise DemoError(f"Demonstrations in {path} were recorded on another body ({recorded!r}: {meta['body']}) "
                            f"than this env's ({body}); the specs agree, the dynamics do not (e.g. Ant "
                            f"demonstrations for BigAnt): {other}, or evaluate the trained policy on this body "
                            f"instead (direct transfer).")
        absent = [name for name in [*want["observation"], "action"]
                  if name not in meta["tensors"] and not _is_policy_key(tuple(name.split("/")))]
        if absent:
            raise DemoError(f"{path} holds no {absent}, which this env's demonstrations need: {other}.")
    n = meta["num_transitions"]
    out = {}
    for name, rec in meta["tensors"].items():
        if not isinstance(rec, dict) or not set(_TENSOR_FIELDS) <= set(rec) or not isinstance(rec["shape"], list) \
                or not all(isinstance(s, int) and s >= 0 for s in rec["shape"]):
            raise DemoError(f"{meta_path} is corrupt (malformed record of tensor {name!r}): delete {path} and "
                            f"{_AGAIN}.")
        if rec["dtype"] not in _DTYPES or not isinstance(rec["file"], str) or "/" in rec["file"] \
                or ".." in rec["file"]:
            raise DemoError(f"{path}: tensor {name!r} has an unsupported dtype or file name (only plain dtypes and "
                            f"files inside the directory are read): {_AGAIN}.")
        file = path / rec["file"]
        dtype = _DTYPES[rec["dtype"]]
        numel = 1
        for s in rec["shape"]:
            numel *= s
        expected = numel * torch.empty((), dtype=dtype).element_size()
        if not file.is_file() or file.stat().st_size != expected:
            raise DemoError(f"{path}: tensor file {rec['file']} is missing or truncated: delete {path} and {_AGAIN}.")
        if verify and _sha256(file) != rec["sha256"]:
            raise DemoError(f"{path}: tensor file {rec['file']} is corrupt (checksum mismatch): delete {path} and "
                            f"{_AGAIN}.")
        if not rec["shape"] or rec["shape"][0] != n:
            raise DemoError(f"{path}: tensor {name!r} has shape {rec['shape']}, but the file holds {n} transitions: "
                            f"delete {path} and {_AGAIN}.")
        out[tuple(name.split("/")) if "/" in name else name] = MemoryMappedTensor.from_filename(
            str(file), dtype=dtype, shape=torch.Size(rec["shape"]))
    td = TensorDict({}, batch_size=[n])
    for key, value in out.items():
        td.set(key, value)
    return td, meta


def demo_cache_entry(cache_dir: str | os.PathLike, env_name: str, expert_id: str, num_trajectories: int,
                     seed: int, successful: bool = False) -> Path:
    """The cache directory of one demonstration set; :data:`DEMO_COLLECTION_VERSION` is part of the name
    (v2: episodes split into per-env quotas; v1 kept the first to finish, biased towards short ones), and
    ``-successful`` where only successful episodes were kept."""
    return (Path(cache_dir) / f"{env_name}-{expert_id}-n{num_trajectories}-s{seed}-v{DEMO_COLLECTION_VERSION}"
                              f"{'-successful' if successful else ''}")


def cached_demonstrations(cache_dir: str | os.PathLike, *, env: EnvBase, env_name: str, policy, num_trajectories: int,
                          seed: int, expert_id: str, env_params: dict | None = None,
                          success: Callable[[torch.Tensor], torch.Tensor] | None = None) -> tuple[TensorDict, dict]:
    """Load demonstrations from ``cache_dir/<env>-<expert_id>-n<N>-s<seed>`` or collect and store them there
    (``success``: only successful episodes, :func:`collect_demonstrations`; an entry of its own).

    Safe for runs started at the same moment: the entry is checked and filled while holding
    ``<entry>.lock``, so the first process collects and the others wait, then load its finished
    entry (collected once, the same demonstrations for all). A broken entry is collected again,
    never used.
    """
    if not isinstance(num_trajectories, int) or num_trajectories < 1:
        raise ValueError(f"num_trajectories (the number of expert episodes) must be an integer >= 1, "
                         f"got {num_trajectories!r}.")
    path = demo_cache_entry(cache_dir, env_name, expert_id, num_trajectories, seed, successful=success is not None)
    path.parent.mkdir(parents=True, exist_ok=True)
    with _exclusive(path):
        if fcntl is not None:
            _remove_dead_writers_leftovers(path)
        if (path / "demo_meta.json").is_file():
            try:
                return load_demonstrations(path, env=env, env_name=env_name, env_params=env_params)
            except DemoError as err:
                print(f"broken demonstration cache entry, collecting it again: {err}", file=sys.stderr)
                shutil.rmtree(path, ignore_errors=True)  # a broken cache entry is regenerated, never used
        env.set_seed(seed)
        with torch.random.fork_rng():
            torch.manual_seed(seed)  # the expert's own sampling is seeded too: the cache key names the seed
            data, stats = collect_demonstrations(env, policy, num_trajectories, success=success)
        # replace=False: where no lock exists (no fcntl), a writer that finished first keeps its entry
        save_demonstrations(path, data, env=env, env_name=env_name, env_params=env_params,
                            info={**stats, "seed": seed, "expert": expert_id}, replace=False)
        return load_demonstrations(path, env=env, env_name=env_name, env_params=env_params)
