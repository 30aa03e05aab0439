"""Breadth-first shortest paths in a MiniGrid layout, over (cell, heading).

Used to prove a layout solvable, to compute its optimal return and as a scripted
expert. The search uses the three navigation actions of
:class:`~torchrl_oirl.envs.minigrid_env.MiniGridMazeEnv` (0 turn left, 1 turn
right, 2 forward) and minigrid's own movement rule: ``forward`` enters an empty or
overlappable cell and otherwise does nothing; entering the goal succeeds, entering
lava fails (so lava is never entered).

Example:
    >>> from torchrl_oirl.envs.minigrid_layouts import LavaCrossingEnv
    >>> from torchrl_oirl.envs.minigrid_planning import shortest_path, optimal_return
    >>> env = LavaCrossingEnv("R", size=5)
    >>> _ = env.reset()
    >>> shortest_path(env)
    [2, 2, 1, 2, 2]
    >>> round(optimal_return(env), 3)
    0.955
"""
from __future__ import annotations

from collections import deque

from minigrid.core.constants import DIR_TO_VEC
from minigrid.minigrid_env import MiniGridEnv

__all__ = ["shortest_path", "optimal_return"]

LEFT, RIGHT, FORWARD = 0, 1, 2


def shortest_path(env: MiniGridEnv) -> list[int] | None:
    """Fewest actions from the env's current agent pose to the goal, or ``None``.

    Reads ``env.grid``, ``env.agent_pos`` and ``env.agent_dir`` without changing
    them (call ``env.reset()`` first). Ties are broken by action order
    (left, right, forward), so the result is deterministic.
    """
    start = (int(env.agent_pos[0]), int(env.agent_pos[1]), int(env.agent_dir))
    parent: dict[tuple, tuple | None] = {start: None}
    queue = deque([start])
    while queue:
        state = queue.popleft()
        x, y, d = state
        for action in (LEFT, RIGHT, FORWARD):
            if action == LEFT:
                nxt = (x, y, (d - 1) % 4)
            elif action == RIGHT:
                nxt = (x, y, (d + 1) % 4)
            else:
                dx, dy = DIR_TO_VEC[d]
                cell = env.grid.get(x + int(dx), y + int(dy))
                if cell is not None and cell.type == "goal":
                    return _unwind(parent, state) + [FORWARD]
                if cell is not None and (cell.type == "lava" or not cell.can_overlap()):
                    continue  # lava ends the episode; walls block
                nxt = (x + int(dx), y + int(dy), d)
            if nxt not in parent:
                parent[nxt] = (state, action)
                queue.append(nxt)
    return None


def _unwind(parent: dict, state: tuple) -> list[int]:
    actions = []
    while parent[state] is not None:
        state, action = parent[state]
        actions.append(action)
    return actions[::-1]


def optimal_return(env: MiniGridEnv) -> float:
    """Undiscounted return of :func:`shortest_path`: ``1 - 0.9 * n / max_steps`` (0 if unsolvable)."""
    path = shortest_path(env)
    if path is None or len(path) > env.max_steps:
        return 0.0
    return float(1 - 0.9 * len(path) / env.max_steps)

