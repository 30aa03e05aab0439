"""DeepMind Control Suite tasks through TorchRL's ``DMControlEnv``, with the library's key layout.

:func:`make_dmc_env` batches ``num_envs`` copies of a suite task with
``SerialEnv`` and flattens the task's observation dict into one float32
``"observation"`` (``CatTensors`` in the order of the suite's observation spec,
then ``DoubleToFloat``); a ``StepCounter`` adds ``"step_count"``. Episodes end
with the suite's own time limit (1000 steps, reported as ``truncated``).

Exact restore is **not** supported on this backend: ``DMControlEnv`` does not
expose the simulator state, so ``reset(td, set_state=True)`` raises
``NotImplementedError`` (TorchRL's check of ``_supports_set_state``), there is no
``"sim_state"`` key and ``state_keys`` is empty. Use the native MuJoCo envs
(``HalfCheetah``, ``Walker2d``) where a lookahead needs restores.

Example:
    >>> from torchrl_oirl.envs.dmc import make_dmc_env
    >>> env = make_dmc_env("cheetah", "run", num_envs=2, seed=0)
    >>> env.rollout(3)["next", "observation"].shape
    torch.Size([2, 3, 17])
"""
from __future__ import annotations

import warnings

import torch
from torchrl.envs import (
    CatTensors,
    Compose,
    DMControlEnv,
    DoubleToFloat,
    EnvBase,
    SerialEnv,
    StepCounter,
    TransformedEnv,
)

__all__ = ["make_dmc_env"]


def _make_single(domain: str, task: str, device) -> EnvBase:
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*settotalmass.*")
        return DMControlEnv(domain, task, device=device)


def make_dmc_env(
    domain: str,
    task: str,
    *,
    num_envs: int = 1,
    seed: int | None = None,
    device: str | torch.device | None = "cpu",
) -> EnvBase:
    """A batch ``[num_envs]`` of the suite task ``domain``-``task`` with a flat ``"observation"``.

    Raises:
        ValueError: the suite has no such domain/task (the message lists them).
    """
    from dm_control import suite

    if (domain, task) not in suite.ALL_TASKS:
        known = ", ".join(f"{d}-{t}" for d, t in suite.ALL_TASKS)
        raise ValueError(f"dm_control has no task {domain}-{task}; known tasks: {known}.")
    device = device if device is not None else "cpu"
    base = SerialEnv(num_envs, lambda: _make_single(domain, task, device), device=device)
    obs_keys = list(base.observation_spec.keys())
    env = TransformedEnv(
        base,
        Compose(
            CatTensors(in_keys=obs_keys, out_key="observation", del_keys=True, sort=False),
            DoubleToFloat(),
            StepCounter(),
        ),
    )
    if seed is not None:
        env.set_seed(seed)
    return env
