"""Exact full-state snapshots of a MiniGrid env as one flat int64 vector.

A snapshot holds everything minigrid's ``step`` reads, so restoring it and stepping
gives bit-identical results to stepping the original:

==========================  ===========================================================
slice                       content
==========================  ===========================================================
``[0 : 3*W*H]``             ``grid.encode()`` (``W x H x 3``: type, colour, state), raveled
``[3*W*H + 0 : +2]``        agent position ``x, y``
``[3*W*H + 2]``             agent heading (0 east, 1 south, 2 west, 3 north)
``[3*W*H + 3 : +6]``        carried object's ``encode()`` or ``0, 0, 0`` (nothing)
``[3*W*H + 6]``             step count
==========================  ===========================================================

so ``D = 3*W*H + 7`` (370 for a 9x9 grid). The mission string is constant per
layout and is not stored; objects inside boxes are lost, as in minigrid's own
``Grid.encode`` (none of our layouts has boxes).

Example:
    >>> from torchrl_oirl.envs.minigrid_layouts import LavaCrossingEnv
    >>> from torchrl_oirl.envs.minigrid_state import encode_sim_state, restore_sim_state
    >>> a, b = LavaCrossingEnv("M"), LavaCrossingEnv("M")
    >>> _ = a.reset(); _ = b.reset()
    >>> _ = a.step(2); _ = a.step(1)
    >>> _ = restore_sim_state(b, encode_sim_state(a))
    >>> (b.agent_pos, b.agent_dir, b.step_count) == (a.agent_pos, a.agent_dir, a.step_count)
    True
"""
from __future__ import annotations

import numpy as np
from minigrid.core.grid import Grid
from minigrid.core.world_object import WorldObj
from minigrid.minigrid_env import MiniGridEnv

__all__ = ["sim_state_dim", "encode_sim_state", "restore_sim_state", "STEP_COUNT_INDEX"]

_EXTRA = 7  # x, y, heading, 3 carried-object ints, step count
STEP_COUNT_INDEX = -1
"""Index of the step count inside a snapshot."""


def agent_position(sim_state):
    """The agent's ``(x, y)`` cell, ``[..., 2]``, read from snapshots ``[..., D]`` (any grid size).

    Example:
        >>> from torchrl_oirl.envs.minigrid_layouts import LavaCrossingEnv
        >>> env = LavaCrossingEnv("M"); _ = env.reset()
        >>> agent_position(encode_sim_state(env)).tolist()
        [1, 1]
    """
    n = sim_state.shape[-1] - _EXTRA  # the grid code, 3·W·H
    return sim_state[..., n : n + 2]


def sim_state_dim(width: int, height: int) -> int:
    """Length ``D`` of a snapshot for a ``width x height`` grid."""
    return 3 * width * height + _EXTRA


def encode_sim_state(
    env: MiniGridEnv, grid_code: np.ndarray | None = None, out: np.ndarray | None = None
) -> np.ndarray:
    """Snapshot ``env`` as an int64 vector of length :func:`sim_state_dim`.

    Args:
        env: a reset minigrid env.
        grid_code: ``env.grid.encode()`` if the caller already has it (it is the
            expensive part and does not change under navigation actions).
        out: optional int64 buffer of the right length to write into.
    """
    if grid_code is None:
        grid_code = env.grid.encode()
    n = grid_code.size
    if out is None:
        out = np.empty(n + _EXTRA, dtype=np.int64)
    out[:n] = grid_code.reshape(-1)
    out[n] = env.agent_pos[0]
    out[n + 1] = env.agent_pos[1]
    out[n + 2] = env.agent_dir
    out[n + 3 : n + 6] = env.carrying.encode() if env.carrying is not None else (0, 0, 0)
    out[n + 6] = env.step_count
    return out


def restore_sim_state(env: MiniGridEnv, state) -> np.ndarray:
    """Put ``env`` exactly into the snapshot ``state`` (any int array-like of length D).

    Returns the restored grid's encoding (so callers can cache it).

    Raises:
        ValueError: ``state`` has the wrong length for this env's grid, or an
            invalid heading / position.
    """
    state = np.asarray(state, dtype=np.int64).reshape(-1)
    width, height = env.width, env.height
    expected = sim_state_dim(width, height)
    if state.size != expected:
        raise ValueError(
            f"sim_state has {state.size} entries but a {width}x{height} grid needs {expected} "
            "(3*W*H grid codes + 7); was it taken from a different layout size?"
        )
    n = 3 * width * height
    x, y, heading = (int(v) for v in state[n : n + 3])
    if not (0 <= x < width and 0 <= y < height) or not 0 <= heading < 4:
        raise ValueError(f"sim_state holds an invalid agent pose (x={x}, y={y}, heading={heading}).")
    grid_code = state[:n].reshape(width, height, 3).astype(np.uint8)
    env.grid, _ = Grid.decode(grid_code)
    env.agent_pos = (x, y)
    env.agent_dir = heading
    carried = state[n + 3 : n + 6]
    env.carrying = WorldObj.decode(*(int(v) for v in carried)) if carried[0] != 0 else None
    if env.carrying is not None:
        env.carrying.cur_pos = np.array([-1, -1])  # minigrid's marker for "held"
    env.step_count = int(state[n + 6])
    return grid_code
