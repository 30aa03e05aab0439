"""Step stored simulator states forward in a separate batched env (the recursive loss's lookahead)."""
from __future__ import annotations

from collections import OrderedDict
from typing import Callable, Sequence

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.envs import EnvBase

__all__ = ["EnvLookahead"]


def _terminated_key(env: EnvBase) -> NestedKey:
    """The env's terminated flag (TorchRL names it ``"terminated"`` at the done spec's level)."""
    for key in env.done_keys:
        if (key if isinstance(key, str) else key[-1]) == "terminated":
            return key
    raise KeyError(f"The lookahead env declares no 'terminated' entry (done keys: {env.done_keys}); the recursion "
                   "needs it to stop at terminal states.")


class EnvLookahead:
    """Steps stored simulator states forward through a *separate* batched env.

    ``env_fn(num_envs)`` builds an env supporting ``reset(td, set_state=True)`` whose
    ``state_keys`` (e.g. ``("sim_state", "step_count")``) are what the collector stored.
    Each lookahead level is one batched ``reset(set_state=True)`` + one batched ``step``, never
    a Python loop per sample (for the MuJoCo envs the step is one ``mujoco.batch`` call over all rows,
    see ``MujocoBatchEnv``'s ``stepper``). A batch of more than ``max_rows`` states is stepped
    ``max_rows`` at a time through one env of that size: a MuJoCo env holds ~0.5 MB per row (Ant), so
    expanding a whole 2,048-transition batch at once would hold ~1 GB per cached env, and the physics
    costs the same per row either way. Batches are padded (repeated rows, dropped afterwards) to an env
    already built when one is at most 1/8 larger, otherwise to a new env of the next multiple of
    ``pad_to``; the ``max_cached_envs`` most recently used envs are kept. So the few sizes a run
    needs (one per recursion level, varying a little with terminations) are built once — building
    is costly (one ``MjData`` per row) — and memory stays bounded. The collector's envs are never
    touched.

    Example:
        >>> import torch
        >>> from torchrl_oirl.envs import make_env
        >>> look = EnvLookahead(lambda n: make_env("GridWorld", num_envs=n), ["observation"], pad_to=4)
        >>> states = make_env("GridWorld", num_envs=3, seed=0).reset()
        >>> nxt = look.step(states, torch.zeros(3, dtype=torch.long))
        >>> nxt.batch_size, sorted(nxt.keys())
        (torch.Size([3]), ['observation', 'sim_state', 'step_count', 'terminated'])
        >>> look.close()
    """

    def __init__(self, env_fn: Callable[[int], EnvBase], observation_keys: Sequence[NestedKey], pad_to: int = 64,
                 max_cached_envs: int = 4, max_rows: int = 512):
        if pad_to < 1 or max_cached_envs < 1:
            raise ValueError(f"pad_to and max_cached_envs must be >= 1, got {pad_to} and {max_cached_envs}.")
        if max_rows < 1:
            raise ValueError(f"max_rows (states stepped per env call) must be >= 1, got {max_rows}.")
        self.env_fn = env_fn
        self.max_rows = max_rows
        self.observation_keys = list(observation_keys)
        self.pad_to = pad_to
        self.max_cached_envs = max_cached_envs
        self._envs: OrderedDict[int, EnvBase] = OrderedDict()
        self.state_keys: list[NestedKey] | None = None
        self.steps_taken = 0

    def _padded(self, n: int) -> int:
        return -(-n // self.pad_to) * self.pad_to

    def _env(self, n: int) -> EnvBase:
        limit = self._padded(-(-9 * n // 8))
        fits = [s for s in self._envs if n <= s <= limit]
        size = min(fits) if fits else self._padded(n)
        if fits:
            self._envs.move_to_end(size)
        else:
            env = self.env_fn(size)
            if not getattr(env, "_supports_set_state", False):
                raise TypeError(
                    f"The lookahead env {type(env).__name__} cannot restore stored states "
                    "(reset(td, set_state=True)); use an env from torchrl_oirl.envs.make_env."
                )
            if tuple(env.batch_size) != (size,):
                raise ValueError(f"lookahead env_fn({size}) returned an env with batch size {tuple(env.batch_size)}.")
            keys = getattr(env, "state_keys", None)
            if not keys:
                raise AttributeError(f"The lookahead env {type(env).__name__} does not declare its state_keys.")
            self.state_keys = list(keys)
            self._envs[size] = env
            while len(self._envs) > self.max_cached_envs:
                _, evicted = self._envs.popitem(last=False)
                evicted.close(raise_if_closed=False)
        return self._envs[size]

    def close(self) -> None:
        for env in self._envs.values():
            env.close(raise_if_closed=False)
        self._envs.clear()

    def state_keys_for(self) -> list[NestedKey]:
        if self.state_keys is None:
            self._env(1)
        return self.state_keys

    @torch.no_grad()
    def step(self, states: TensorDictBase, action: torch.Tensor) -> TensorDictBase:
        """From ``states`` (batch ``[n]``, holding the state keys) take ``action``; returns the
        ``"next"`` tensordict — observations, state keys and ``"terminated"`` (the env's own
        terminated flag, whatever its key) — batch ``[n]``, on ``states``' device."""
        n = states.shape[0]
        if n <= self.max_rows:
            return self._step_rows(states, action)
        return torch.cat([self._step_rows(states[i:i + self.max_rows], action[i:i + self.max_rows])
                          for i in range(0, n, self.max_rows)], 0)

    def _step_rows(self, states: TensorDictBase, action: torch.Tensor) -> TensorDictBase:
        """:meth:`step` for at most ``max_rows`` states: one env call."""
        n = states.shape[0]
        env = self._env(n)
        size = env.batch_size[0]
        idx = torch.arange(size, device=states.device) % n  # pad by repeating rows; dropped below
        td = states.select(*self.state_keys).apply(lambda x: x[idx], batch_size=[size]).to(env.device)
        td = env.reset(td, set_state=True)
        td.set(env.action_key, action[idx].to(env.device, env.action_spec.dtype))
        nxt = env.step(td).get("next")
        self.steps_taken += n
        out = nxt.select(*self.observation_keys, *self.state_keys)
        out.set("terminated", nxt.get(_terminated_key(env)))
        return out.apply(lambda x: x[:n], batch_size=[n]).to(states.device)
