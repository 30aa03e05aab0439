"""A plan of independent training runs that survives interruption (shared by the long benchmarks).

Each run of a plan is a dict with a stable ``key``; a finished run is one small JSON record
``records/<key>.json`` (written atomically, committed to git), so a later invocation — on this
machine or a fresh one — runs only what has no record yet. Unfinished runs resume from their own
checkpoints under the run directory (same machine), or on a fresh machine from the run cache: a
committed directory holding the last checkpoint of each unfinished run (:func:`stash_checkpoints` at
the end of a working stint, :func:`restore_checkpoints` before the next one starts). Runs execute in
worker processes, ``workers`` at a time (one per core), each re-invoking the benchmark script with
``--one <run as JSON>``; a ``MANIFEST`` line per finished run records its command, commit, seed,
wall time and status.
"""
from __future__ import annotations

import ctypes
import functools
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable, Sequence

__all__ = ["write_json_atomic", "pending_runs", "run_workers", "append_manifest", "load_records",
           "stash_checkpoints", "restore_checkpoints", "remove_empty_dirs", "stops_with_parent"]

CHECKPOINT = Path("checkpoints") / "latest.pt"  # a run's checkpoint, relative to its run directory


def _stop_with(prctl, parent: int) -> None:
    # prctl(PR_SET_PDEATHSIG = 1, SIGTERM): the kernel sends it when the process that forked this one exits
    if prctl(1, signal.SIGTERM, 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")
    if os.getppid() != parent:  # the parent died before the prctl took hold: nothing would signal this one
        os._exit(1)


def stops_with_parent() -> dict:
    """``subprocess`` keyword arguments that make a run's child process stop (SIGTERM) when the process that started
    it exits, however it exits (Linux: ``prctl(PR_SET_PDEATHSIG)``; elsewhere none). A plan's driver starts its
    workers so, and a worker its training processes: stopping either stops everything under it, instead of leaving
    a training process on a run directory that the next driver would train on too. The checkpoints they write are
    atomic, so what is lost is at most the steps since the last one."""
    if not sys.platform.startswith("linux"):
        return {}
    # looked up here, in the parent: between fork and exec the child only calls it (no dlopen, no lock to take)
    prctl = ctypes.CDLL(None, use_errno=True).prctl
    return {"preexec_fn": functools.partial(_stop_with, prctl, os.getpid())}


def write_json_atomic(path: Path, obj) -> None:
    """Write ``obj`` as JSON under a name unique to this process, then rename it into place."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(obj, indent=1, default=str))
    os.replace(tmp, path)


def load_records(records: Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted(records.glob("*.json"))]


def pending_runs(plan: Sequence[dict], records: Path, key: Callable[[dict], str]) -> list[dict]:
    """The runs of ``plan`` (in order) that have no record yet."""
    return [run for run in plan if not (records / f"{key(run)}.json").is_file()]


def stash_checkpoints(plan: Sequence[dict], records: Path, key: Callable[[dict], str], run_dir: Path,
                      cache: Path, keep: Callable[[str], bool] | None = None) -> list[str]:
    """Copy the checkpoint of every unfinished run of ``plan`` (no record yet, a checkpoint under
    ``run_dir/<key>``) into ``cache/<key>`` (atomically), and drop the cached checkpoints of runs that
    have finished since — except those of finished runs for which ``keep(key)`` is true (a longer run
    continues from them), which are stashed like unfinished ones. Returns the keys stashed."""
    stashed = []
    for run in plan:
        k = key(run)
        cached = cache / k / CHECKPOINT
        if (records / f"{k}.json").is_file() and not (keep and keep(k)):
            if cached.is_file():
                cached.unlink()
                remove_empty_dirs(cached.parent, cached.parent.parent)
            continue
        src = run_dir / k / CHECKPOINT
        if src.is_file():
            cached.parent.mkdir(parents=True, exist_ok=True)
            tmp = cached.with_name(f".{cached.name}.{os.getpid()}.tmp")
            shutil.copyfile(src, tmp)
            os.replace(tmp, cached)
            stashed.append(k)
    return stashed


def remove_empty_dirs(*dirs: Path) -> None:
    """Remove each of ``dirs`` (in order, innermost first) that exists and is empty."""
    for d in dirs:
        if d.is_dir() and not any(d.iterdir()):
            d.rmdir()


def restore_checkpoints(runs: Sequence[dict], key: Callable[[dict], str], run_dir: Path, cache: Path) -> list[str]:
    """For each of ``runs`` with no checkpoint under ``run_dir/<key>`` but one in ``cache/<key>``, copy the
    cached one in, so that the run resumes from it. A checkpoint already under ``run_dir`` (this machine's,
    at least as recent) is left alone. Returns the keys restored."""
    restored = []
    for run in runs:
        k = key(run)
        dst, cached = run_dir / k / CHECKPOINT, cache / k / CHECKPOINT
        if cached.is_file() and not dst.is_file():
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(cached, dst)
            restored.append(k)
    return restored


def append_manifest(manifest: Path, line: dict) -> None:
    """One JSON line per finished run (appends are atomic for lines this short)."""
    manifest.parent.mkdir(parents=True, exist_ok=True)
    with open(manifest, "a") as f:
        f.write(json.dumps(line, default=str) + "\n")


def run_workers(script: str, runs: Sequence[dict], key: Callable[[dict], str], *, workers: int, log_dir: Path,
                extra_args: Sequence[str] = (), cwd: Path | None = None, poll_s: float = 5.0,
                more: Callable[[set[str]], Sequence[dict]] | None = None) -> list[tuple[str, int]]:
    """Run each of ``runs`` as ``python script --one <run> *extra_args`` in its own process, ``workers`` at a
    time; returns ``(key, exit code)`` per run. A failing run does not stop the others.

    ``more(started)``: called when a worker is free, the queue is empty and a run has finished since the last
    call, with the keys started so far; the runs it returns join the queue (runs that became possible while
    others ran: those that waited for a run that has just finished). Runs whose key was started already are
    skipped, so a failed run is not retried by the same call."""
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}.")
    log_dir.mkdir(parents=True, exist_ok=True)
    queue, active, done, started = list(runs), [], [], set()
    finished_since = False  # re-plan only when a finished run may have made new runs possible
    while True:
        if more is not None and finished_since and not queue and len(active) < workers:
            queue, finished_since = list(more(set(started))), False  # the loop below skips started keys
        if not (queue or active):
            return done
        while queue and len(active) < workers:
            run = queue.pop(0)
            if key(run) in started:
                continue
            started.add(key(run))
            cmd = [sys.executable, script, "--one", json.dumps(run), *extra_args]
            log = open(log_dir / f"{key(run)}.log", "a")
            active.append((subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=cwd, **stops_with_parent()),
                           run, log))
            print(f"started  {key(run)}", flush=True)
        time.sleep(poll_s)
        for item in list(active):
            proc, run, log = item
            if proc.poll() is not None:
                active.remove(item)
                log.close()
                done.append((key(run), proc.returncode))
                finished_since = True
                print(f"finished {key(run)} (exit {proc.returncode})", flush=True)
