"""Waypoint experts for Ant-Maze and Ant-Push: a goal-reaching Ant policy steered by a planner.

The expert is a composition, as a roboticist would build it::

    maze observation ──► torso (x, y), [block (x, y)] ──► WaypointPlanner ──► waypoint (x, y)
          │                                                                       │
          └──► the Ant's 105 entries ──► goal_observation_from_ant(·, torso, waypoint) ──► locomotion policy ──► action

* the **locomotion policy** is an :class:`~torchrl_oirl.modules.OptionActor` with one option trained on
  :class:`~torchrl_oirl.envs.ant_goal.AntGoalEnv`'s dense "move toward this point" reward, one per body
  (``AntGoal``, ``BigAntGoal``, ``AmputatedAntGoal``): SAC with goals replaced when reached
  (``recipes/train_expert_sac.py --goals-per-episode 1000 --healthy-reward 1.0``, what the paper-table plan runs) or PPO
  (``recipes/train_goal_ant.py``, which stalled at goal success 0.16–0.28 here); ``train_goal_ant.py
  --goal-policy`` composes either with the planner;
* the **planner** knows the layout of :mod:`torchrl_oirl.envs.ant_maze` and is a pure function of the
  current state (no memory, so the expert is a Markov policy and restored states replay exactly): it
  follows a route through the maze's cells with pure pursuit, the waypoint being the point
  ``lookahead`` metres further along the route than the torso's projection on it;
* :class:`WaypointExpert` glues them as one TensorDict module that runs on the ``AntMaze`` / ``AntPush``
  envs (``make_training_env(name, 1)``): it reads ``"observation"`` (and ``prev_option``/``is_init``,
  passed to the locomotion policy) and writes ``"action"`` and the policy's other outputs, so
  :func:`~torchrl_oirl.data.demos.collect_demonstrations` and
  :func:`~torchrl_oirl.trainers.evaluate_policy` take it as they take an ``OptionActor``.

Routes (world metres, default scalings; every point derives from the env's layout, so a
``maze_scaling`` override scales them):

* **Ant-Maze** (U-maze, scaling 3): the breadth-first route of cell centres from the start cell to
  the goal cell, ``(0, 0) → (6, 0) → (6, 6) → (0, 6)``: along the bottom corridor, around the end of
  the wall, back along the top corridor into the goal cell. Lookahead 2 m (2/3 of a cell).
* **Ant-Push** (scaling 8), two routes chosen by the block's x:
  while the block is not cleared (``block_x < block_x0 + clear_fraction·s``, 0.75·8 = 6 m), the approach
  and push ``(0, 0) → (−8, 0) → (−8, 8) → (8, 8)``: left, up to the block's row, then right through
  the block's cell, pushing it into the free cell on its right; once cleared,
  ``(−8, 8) → (0, 8) → (0, 19)``: through the block's old cell, up through the cell (0, 16) to the goal.
  Lookahead 3 m (3/8 of a cell).

The observation mapping (explicit, tested): the maze observation is ``[torso x, torso y, Ant(105)]``
(Ant-Push appends ``[block x, block y]``, see :data:`MAZE_TORSO_XY`, :data:`MAZE_ANT`,
:data:`PUSH_BLOCK_XY`); the locomotion policy sees ``[Ant(105), egocentric(waypoint − torso)]``, the
very observation ``AntGoal`` gives with its goal at the waypoint
(:func:`~torchrl_oirl.envs.ant_goal.goal_observation_from_ant`).

Files: :func:`save_waypoint_expert` writes ``<Env>.pt`` (the locomotion policy's weights and
architecture, the planner's settings, the metadata; loaded with ``weights_only=True``) and
``<Env>.json``; :func:`load_waypoint_expert` rebuilds the :class:`WaypointExpert`.

Example:
    >>> import torch
    >>> planner = WaypointPlanner("AntMaze")
    >>> planner.waypoint(torch.tensor([[0.0, 0.0], [6.0, 2.0], [3.0, 6.0]])).tolist()
    [[2.0, 0.0], [6.0, 4.0], [1.0, 6.0]]
"""
from __future__ import annotations

import json
from collections import deque
from pathlib import Path
from typing import Any, Callable

import mujoco
import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase

from torchrl_oirl.data.demos import atomic_file
from torchrl_oirl.envs.ant_goal import GOAL_OBSERVATION_CLIP, AntGoalEnv, goal_observation_from_ant
from torchrl_oirl.envs.ant_maze import AntMazeEnv, AntPushEnv
from torchrl_oirl.envs.locomotion import ANT_OBS_DIM, torso_up_z
from torchrl_oirl.envs.mujoco_base import MujocoBatchEnv, _state_offset
from torchrl_oirl.envs.unwrap import innermost_env
from torchrl_oirl.trainers.evaluation import evaluate_policy

__all__ = ["WaypointPlanner", "WaypointExpert", "pure_pursuit", "grid_route", "task_of", "maze_task", "body_prefix",
           "maze_observation_parts", "check_action_scale", "save_waypoint_expert", "load_waypoint_expert",
           "is_waypoint_expert", "evaluate_success", "success_fn", "ENDINGS", "MAZE_TORSO_XY", "MAZE_ANT",
           "PUSH_BLOCK_XY", "WAYPOINT_FORMAT", "TASKS", "route_arc", "route_point", "progress_fn"]

TASKS = ("AntMaze", "AntPush")
#: Torso (x, y) in an Ant-Maze / Ant-Push observation.
MAZE_TORSO_XY = slice(0, 2)
#: The 105-dim Ant observation (as in ``Ant`` / ``AntGoal``) inside a maze observation.
MAZE_ANT = slice(2, 2 + ANT_OBS_DIM)
#: Block (x, y) in an Ant-Push observation.
PUSH_BLOCK_XY = slice(2 + ANT_OBS_DIM, 4 + ANT_OBS_DIM)
#: Observation sizes of the two tasks (107, 109).
MAZE_OBS_DIM = {"AntMaze": 2 + ANT_OBS_DIM, "AntPush": 4 + ANT_OBS_DIM}
WAYPOINT_FORMAT = 1
_BODY_PREFIXES = ("Big", "Amputated")
_DEFAULT_LOOKAHEAD_CELLS = {"AntMaze": 2.0 / 3.0, "AntPush": 3.0 / 8.0}
_ENV_CLASSES = {"AntMaze": AntMazeEnv, "AntPush": AntPushEnv}


def maze_task(env_name: str) -> str | None:
    """``"AntMaze"`` / ``"AntPush"`` of a maze name with any body (``"BigAntPush"`` → ``"AntPush"``), ``None`` for
    any other env.

    Example:
        >>> maze_task("BigAntPush"), maze_task("Ant")
        ('AntPush', None)
    """
    name = env_name
    for prefix in _BODY_PREFIXES:
        if name.startswith(prefix + "Ant"):
            name = name[len(prefix):]
    return name if name in TASKS else None


def task_of(env_name: str) -> str:
    """``"AntMaze"`` / ``"AntPush"`` of a registered maze name with any body (``"BigAntPush"`` → ``"AntPush"``);
    raises ``ValueError`` for any other env (:func:`maze_task` returns ``None`` instead).

    Example:
        >>> task_of("AmputatedAntMaze"), task_of("AntPush")
        ('AntMaze', 'AntPush')
    """
    task = maze_task(env_name)
    if task is None:
        raise ValueError(f"{env_name!r} is not an Ant-Maze / Ant-Push env: expected one of {list(TASKS)}, "
                         f"optionally prefixed with a body ({', '.join(_BODY_PREFIXES)}).")
    return task


def body_prefix(body: str) -> str:
    """The registry's name prefix of a body: ``"Ant"`` → ``""``, ``"BigAnt"`` → ``"Big"``.

    Example:
        >>> [body_prefix(b) + "AntGoal" for b in ("Ant", "BigAnt", "AmputatedAnt")]
        ['AntGoal', 'BigAntGoal', 'AmputatedAntGoal']
    """
    if body == "Ant":
        return ""
    if body.endswith("Ant") and body[:-3] in _BODY_PREFIXES:
        return body[:-3]
    raise ValueError(f"Unknown body {body!r}: expected Ant, " + ", ".join(p + "Ant" for p in _BODY_PREFIXES) + ".")


# ---------------------------------------------------------------- routes


def _cells(structure, value) -> list[tuple[int, int]]:
    return [(i, j) for i, row in enumerate(structure) for j, v in enumerate(row) if v == value]


def grid_route(structure, start: tuple[int, int], goal: tuple[int, int],
               blocked: tuple[tuple[int, int], ...] = ()) -> list[tuple[int, int]]:
    """Shortest 4-connected route of cells ``(row, column)`` from ``start`` to ``goal`` through the cells
    of ``structure`` that are not walls (``1``) nor in ``blocked`` (breadth-first; ties broken in the order
    down, up, right, left of rows, then columns).

    Example:
        >>> from torchrl_oirl.envs.ant_maze import U_MAZE
        >>> grid_route(U_MAZE, (1, 1), (3, 1))
        [(1, 1), (1, 2), (1, 3), (2, 3), (3, 3), (3, 2), (3, 1)]
    """
    rows, cols = len(structure), len(structure[0])
    free = {(i, j) for i in range(rows) for j in range(cols) if structure[i][j] != 1} - set(blocked)
    if start not in free or goal not in free:
        raise ValueError(f"start {start} and goal {goal} must be free cells of the layout.")
    parent = {start: None}
    queue = deque([start])
    while queue:
        cell = queue.popleft()
        if cell == goal:
            break
        i, j = cell
        for nxt in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
            if nxt in free and nxt not in parent:
                parent[nxt] = cell
                queue.append(nxt)
    if goal not in parent:
        raise ValueError(f"no route from {start} to {goal} in the layout.")
    route, cell = [], goal
    while cell is not None:
        route.append(cell)
        cell = parent[cell]
    return route[::-1]


def _corners(points: list[np.ndarray]) -> list[np.ndarray]:
    """Drop the points in the middle of straight runs (keeps the route's corners and ends)."""
    out = [points[0]]
    for prev, cur, nxt in zip(points, points[1:], points[2:]):
        a, b = cur - prev, nxt - cur
        if abs(a[0] * b[1] - a[1] * b[0]) > 1e-9 or float(a @ b) < 0:
            out.append(cur)
    out.append(points[-1])
    return out


def route_arc(route: torch.Tensor, xy: torch.Tensor) -> torch.Tensor:
    """Arc length ``[...]`` (metres from the route's start) of each ``xy``'s (``[..., 2]``) projection on the
    polyline ``route`` (``[P, 2]``): the nearest point of the route (its first segment on ties).

    Example:
        >>> import torch
        >>> route = torch.tensor([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0]])
        >>> route_arc(route, torch.tensor([[1.0, 0.5], [5.0, 3.0], [-2.0, 0.0]])).tolist()
        [1.0, 7.0, 0.0]
    """
    route = route.to(xy.dtype).to(xy.device)
    a, b = route[:-1], route[1:]
    seg = b - a                                           # [S, 2]
    length = seg.norm(dim=-1)                             # [S]
    start = torch.cat([length.new_zeros(1), length.cumsum(0)])  # arc length at each point, [P]
    rel = xy.unsqueeze(-2) - a                            # [..., S, 2]
    t = ((rel * seg).sum(-1) / length.clamp_min(1e-12) ** 2).clamp(0.0, 1.0)
    dist = (rel - t.unsqueeze(-1) * seg).norm(dim=-1)     # [..., S]
    k = dist.argmin(-1, keepdim=True)                     # the nearest segment (first one on ties)
    arc = start[:-1].expand_as(t).gather(-1, k) + t.gather(-1, k) * length.expand_as(t).gather(-1, k)
    return arc.squeeze(-1)


def route_point(route: torch.Tensor, arc: torch.Tensor) -> torch.Tensor:
    """The point ``[..., 2]`` at arc length ``arc`` (``[...]``, metres from the start; clamped to the route's ends)
    along the polyline ``route`` (``[P, 2]``): the inverse of :func:`route_arc` on the route itself.

    Example:
        >>> import torch
        >>> route = torch.tensor([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0]])
        >>> route_point(route, torch.tensor([1.0, 6.0, 9.0, -1.0])).tolist()
        [[1.0, 0.0], [4.0, 2.0], [4.0, 4.0], [0.0, 0.0]]
    """
    route = route.to(arc.dtype).to(arc.device)
    a, seg = route[:-1], route[1:] - route[:-1]
    length = seg.norm(dim=-1)
    start = torch.cat([length.new_zeros(1), length.cumsum(0)])
    target = arc.clamp(0.0, float(start[-1])).unsqueeze(-1)  # [..., 1]
    j = (torch.searchsorted(start.contiguous(), target.contiguous(), right=True) - 1).clamp(0, len(seg) - 1)
    frac = ((target - start[j]) / length[j].clamp_min(1e-12)).clamp(0.0, 1.0)
    return a[j.squeeze(-1)] + frac * seg[j.squeeze(-1)]


def pure_pursuit(route: torch.Tensor, xy: torch.Tensor, lookahead: float) -> torch.Tensor:
    """The point ``lookahead`` metres along the polyline ``route`` (``[P, 2]``) beyond the projection of
    each ``xy`` (``[..., 2]``) on it (clamped at the route's end): ``[..., 2]``.

    Example:
        >>> import torch
        >>> route = torch.tensor([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0]])
        >>> pure_pursuit(route, torch.tensor([[1.0, 0.5], [3.5, 0.0], [4.0, 3.5]]), 1.0).tolist()
        [[2.0, 0.0], [4.0, 0.5], [4.0, 4.0]]
    """
    route = route.to(xy.dtype).to(xy.device)
    return route_point(route, route_arc(route, xy) + lookahead)


def _route_length(route: torch.Tensor) -> float:
    return float((route[1:] - route[:-1]).norm(dim=-1).sum())


class WaypointPlanner:
    """The current waypoint on Ant-Maze / Ant-Push from the torso's (and block's) position.

    Args:
        task: ``"AntMaze"`` or ``"AntPush"`` (a body-prefixed name such as ``"BigAntMaze"`` is accepted).
        maze_scaling: the env's cell size (``None``: the task's default, 3 or 8 m).
        lookahead: pure-pursuit distance in metres (``None``: 2/3 of a cell on Ant-Maze, 3/8 on Ant-Push,
            i.e. 2 m and 3 m).
        clear_fraction: Ant-Push only: the block counts as pushed out of the way once it has moved
            this many cells to the right (0.75: its left face is then 2 m right of the passage's axis).

    The routes are in :attr:`routes` (world metres); see the module docstring for what they are and why.

    Example:
        >>> import torch
        >>> push = WaypointPlanner("AntPush")
        >>> [r.tolist() for r in push.routes.values()]
        [[[0.0, 0.0], [-8.0, 0.0], [-8.0, 8.0], [8.0, 8.0]], [[-8.0, 8.0], [0.0, 8.0], [0.0, 19.0]]]
        >>> torso = torch.tensor([[0.0, 0.0], [-1.0, 8.0]])
        >>> push.waypoint(torso, block_xy=torch.tensor([[0.0, 8.0], [6.5, 8.0]])).tolist()  # push, then cleared
        [[-3.0, 0.0], [0.0, 10.0]]
    """

    def __init__(self, task: str, *, maze_scaling: float | None = None, lookahead: float | None = None,
                 clear_fraction: float = 0.75) -> None:
        self.task = task_of(task)
        cls = _ENV_CLASSES[self.task]
        s = float(cls.DEFAULT_SCALING if maze_scaling is None else maze_scaling)
        if not (np.isfinite(s) and s > 0):
            raise ValueError(f"maze_scaling must be a positive number, got {maze_scaling!r}.")
        self.maze_scaling = s
        self.lookahead = float(_DEFAULT_LOOKAHEAD_CELLS[self.task] * s if lookahead is None else lookahead)
        if not (np.isfinite(self.lookahead) and self.lookahead > 0):
            raise ValueError(f"lookahead must be a positive number of metres, got {lookahead!r}.")
        self.clear_fraction = float(clear_fraction)
        structure = cls.STRUCTURE
        (ri, rj), = _cells(structure, "r")

        def center(cell) -> np.ndarray:  # AntMazeEnv.cell_center
            return np.array([cell[1] - rj, cell[0] - ri], dtype=np.float64) * s

        if self.task == "AntMaze":
            (goal_cell,) = _cells(structure, "g")
            self.goal = center(goal_cell)
            route = [center(c) for c in grid_route(structure, (ri, rj), goal_cell)]
            self.routes = {"route": _as_route(_corners(route))}
            self.block_start = None
        else:
            (bi, bj), = _cells(structure, "B")
            left, right = (bi, bj - 1), (bi, bj + 1)
            for cell in (left, right):
                if structure[cell[0]][cell[1]] == 1:
                    raise ValueError(f"Ant-Push planner: the cell {cell} beside the block must be free.")
            self.goal = np.asarray(AntPushEnv.GOAL_CELLS, dtype=np.float64) * s
            self.block_start = center((bi, bj))
            goal_cell = (int(round(self.goal[1] / s)) + ri, int(round(self.goal[0] / s)) + rj)
            # 1. to the block's left side without touching it, 2. through its cell to the right (the push)
            approach = [center(c) for c in grid_route(structure, (ri, rj), left, blocked=((bi, bj),))]
            approach.append(center(right))
            # 3. once it is out of the way: from its left side through its old cell to the goal
            after = [center(c) for c in grid_route(structure, left, goal_cell, blocked=(right,))]
            after.append(self.goal)
            self.routes = {"approach": _as_route(_corners(approach)), "after": _as_route(_corners(after))}

    def config(self) -> dict[str, Any]:
        """Everything that rebuilds this planner (``WaypointPlanner(**config)``)."""
        return {"task": self.task, "maze_scaling": self.maze_scaling, "lookahead": self.lookahead,
                "clear_fraction": self.clear_fraction}

    @classmethod
    def for_env(cls, env: EnvBase, **kwargs) -> "WaypointPlanner":
        """The planner of a built Ant-Maze / Ant-Push env (its task and ``maze_scaling``)."""
        base = innermost_env(env)
        if not isinstance(base, AntMazeEnv):
            raise TypeError(f"WaypointPlanner.for_env needs an AntMazeEnv / AntPushEnv, got {type(base).__name__}.")
        task = "AntPush" if isinstance(base, AntPushEnv) else "AntMaze"
        return cls(task, maze_scaling=base.maze_scaling, **kwargs)

    def subgoals(self) -> torch.Tensor:
        """The sub-task boundaries ``[L, 2]`` (metres): every point where a route turns or a route ends or
        begins, but the start and the goal — on Ant-Maze the two corners of the U, on Ant-Push the two turns
        before the block, the end of the push and the turn after it. Options that carry sub-tasks should
        switch near these (:func:`~torchrl_oirl.trainers.option_stats.switch_proximity`).

        Example:
            >>> WaypointPlanner("AntMaze").subgoals().tolist()
            [[6.0, 0.0], [6.0, 6.0]]
            >>> WaypointPlanner("AntPush").subgoals().tolist()
            [[-8.0, 0.0], [-8.0, 8.0], [8.0, 8.0], [0.0, 8.0]]
        """
        ends = [torch.as_tensor(p, dtype=torch.float64) for p in (next(iter(self.routes.values()))[0], self.goal)]
        points: list[torch.Tensor] = []
        for route in self.routes.values():
            for point in route:
                if not any(torch.equal(point, q) for q in points + ends):
                    points.append(point)
        return torch.stack(points)

    def walls(self) -> torch.Tensor:
        """The maze's wall cells ``[W, 4]`` as ``(x_min, y_min, x_max, y_max)`` in world metres (for plots).

        Example:
            >>> WaypointPlanner("AntMaze").walls()[:2].tolist()  # the bottom row of the U-maze's frame
            [[-4.5, -4.5, -1.5, -1.5], [-1.5, -4.5, 1.5, -1.5]]
        """
        structure = _ENV_CLASSES[self.task].STRUCTURE
        (ri, rj), s = _cells(structure, "r")[0], self.maze_scaling
        return torch.tensor([[(j - rj - 0.5) * s, (i - ri - 0.5) * s, (j - rj + 0.5) * s, (i - ri + 0.5) * s]
                             for i, j in _cells(structure, 1)], dtype=torch.float64)

    def cleared(self, block_xy: torch.Tensor) -> torch.Tensor:
        """Ant-Push: bool ``[...]``, the block has been pushed out of the passage."""
        return block_xy[..., 0] >= float(self.block_start[0]) + self.clear_fraction * self.maze_scaling

    def waypoint(self, torso_xy: torch.Tensor, block_xy: torch.Tensor | None = None) -> torch.Tensor:
        """The waypoint ``[..., 2]`` for torsos at ``torso_xy`` (``[..., 2]``; Ant-Push also needs ``block_xy``)."""
        if self.task == "AntMaze":
            return pure_pursuit(self.routes["route"], torso_xy, self.lookahead)
        if block_xy is None:
            raise ValueError("The Ant-Push planner needs the block's position (block_xy).")
        push = pure_pursuit(self.routes["approach"], torso_xy, self.lookahead)
        after = pure_pursuit(self.routes["after"], torso_xy, self.lookahead)
        return torch.where(self.cleared(block_xy).unsqueeze(-1), after, push)

    def progress(self, torso_xy: torch.Tensor, block_xy: torch.Tensor | None = None) -> torch.Tensor:
        """The share ``[...]`` in [0, 1] of the expert's route covered by torsos at ``torso_xy`` (``[..., 2]``): the
        arc length of the torso's projection on the route over the route's length — 0 at the start, 1 at the goal's
        centre (an episode that succeeds ends as the torso enters the goal: ≈ 0.92 on Ant-Maze, ≈ 0.90 on Ant-Push).
        A learner that never reaches the goal shows here how far along the way it gets (and whether at all).

        Ant-Maze: the U's route (18 m at scaling 3). Ant-Push (needs ``block_xy``): until the block is cleared the
        approach and push (32 m), then the planner's route after it (19 m, from the block's left side through its
        old cell to the goal), as the planner follows them; the share jumps forward where the block counts as
        cleared (the push's last metres are not walked).

        Example:
            >>> import torch
            >>> WaypointPlanner("AntMaze").progress(torch.tensor([[0.0, 0.0], [6.0, 3.0], [0.0, 6.0]])).tolist()
            [0.0, 0.5, 1.0]
            >>> push = WaypointPlanner("AntPush")
            >>> push.progress(torch.tensor([[8.0, 8.0], [0.0, 19.0]]), torch.tensor([[0.0, 8.0], [16.0, 8.0]])).tolist()
            [0.627..., 1.0]
        """
        if self.task == "AntMaze":
            route = self.routes["route"]
            return route_arc(route, torso_xy) / _route_length(route)
        if block_xy is None:
            raise ValueError("The Ant-Push planner needs the block's position (block_xy).")
        approach, after = self.routes["approach"], self.routes["after"]
        first = _route_length(approach)
        total = first + _route_length(after)
        return torch.where(self.cleared(block_xy), (first + route_arc(after, torso_xy)) / total,
                           route_arc(approach, torso_xy) / total)

    def point_at(self, progress: torch.Tensor) -> torch.Tensor:
        """The torso position ``[..., 2]`` on the expert's route at route progress ``progress`` (``[...]``, clamped to
        [0, 1]): the inverse of :meth:`progress` on the route — on Ant-Push a share up to the approach's (32 of 51 m)
        lies on the approach and push, beyond it on the route after the block (where :meth:`progress` puts a torso
        once the block is cleared).

        Example:
            >>> import torch
            >>> WaypointPlanner("AntMaze").point_at(torch.tensor([0.0, 0.5, 1.0], dtype=torch.float64)).tolist()
            [[0.0, 0.0], [6.0, 3.0], [0.0, 6.0]]
        """
        progress = progress.clamp(0.0, 1.0)
        if self.task == "AntMaze":
            route = self.routes["route"]
            return route_point(route, progress * _route_length(route))
        approach, after = self.routes["approach"], self.routes["after"]
        first = _route_length(approach)
        arc = progress * (first + _route_length(after))
        return torch.where((arc <= first).unsqueeze(-1), route_point(approach, arc), route_point(after, arc - first))

    __call__ = waypoint

    def __repr__(self) -> str:
        return f"WaypointPlanner({', '.join(f'{k}={v!r}' for k, v in self.config().items())})"


def _as_route(points: list[np.ndarray]) -> torch.Tensor:
    return torch.as_tensor(np.stack(points), dtype=torch.float64) + 0.0  # + 0.0: no -0.0 in reprs


# ---------------------------------------------------------------- the composed expert


def maze_observation_parts(observation: torch.Tensor, task: str):
    """``(torso_xy, ant_obs, block_xy)`` of an Ant-Maze / Ant-Push observation (``block_xy`` is ``None``
    on Ant-Maze); checks the observation's size.

    Example:
        >>> import torch
        >>> xy, ant, block = maze_observation_parts(torch.arange(109.0), "AntPush")
        >>> xy.tolist(), ant.shape, block.tolist()
        ([0.0, 1.0], torch.Size([105]), [107.0, 108.0])
    """
    task = task_of(task)
    want = MAZE_OBS_DIM[task]
    if observation.shape[-1] != want:
        raise ValueError(f"A {task} observation has {want} entries ([torso x, y], the Ant's 105"
                         f"{', [block x, y]' if task == 'AntPush' else ''}), got {observation.shape[-1]}: run the "
                         f"expert on the {task} env it was built for.")
    block = observation[..., PUSH_BLOCK_XY] if task == "AntPush" else None
    return observation[..., MAZE_TORSO_XY], observation[..., MAZE_ANT], block


def check_action_scale(value) -> float:
    """``value`` as a float if it is a gain in (0, 1] (the actions stay inside the env's box), else a ``ValueError``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 < float(value) <= 1.0:
        raise ValueError(f"action_scale must be a number in (0, 1] (a gain on the skill's actions, which stay inside "
                         f"the env's action box), got {value!r}.")
    return float(value)


class WaypointExpert(TensorDictModuleBase):
    """The composed expert: :class:`WaypointPlanner` + goal-reaching locomotion policy, on Ant-Maze / Ant-Push.

    Args:
        planner: the task's :class:`WaypointPlanner`.
        locomotion: the goal-reaching policy (an :class:`~torchrl_oirl.modules.OptionActor` trained on
            ``AntGoal`` or a body variant; it reads ``"observation"``, 107 entries).
        goal_observation_clip: the ``AntGoal`` env's ``goal_observation_clip`` the policy was trained with.
        write_waypoint: also write the waypoint under ``"waypoint"`` (for plots; off by default so that
            demonstrations hold only what the env produces and the action).
        action_scale: the gain on the locomotion policy's actions, in (0, 1] (1: its actions as they are). A gain
            below 1 is a gentler gait of the same skill: it turns over and throws its torso up less often, and walks
            slower (``recipes/train_goal_ant.py --action-scales`` chooses it by composed success).

    Reads ``"observation"`` (the maze's), ``prev_option`` and ``is_init``; writes what the locomotion policy
    writes (``"action"``, ``"option"`` = 0, log-probabilities, ...). ``num_options`` and ``keys`` are the
    locomotion policy's, so the library's evaluation and demonstration code treat it as an expert actor.

    Example:
        >>> from torchrl_oirl.runs import build_policy, make_training_env
        >>> goal_env = make_training_env("AntGoal", 1, num_envs=2, seed=0)
        >>> policy, _, _ = build_policy(goal_env, 1, "AntGoal")   # untrained, for the example
        >>> maze = make_training_env("AntMaze", 1, num_envs=2, seed=0)
        >>> expert = WaypointExpert(WaypointPlanner("AntMaze"), policy)
        >>> td = expert(maze.reset())
        >>> td["action"].shape, bool(maze.action_spec.is_in(td["action"]))
        (torch.Size([2, 8]), True)
    """

    def __init__(self, planner: WaypointPlanner, locomotion, *, goal_observation_clip: float | None = GOAL_OBSERVATION_CLIP,
                 write_waypoint: bool = False, action_scale: float = 1.0) -> None:
        super().__init__()
        self.planner = planner
        self.locomotion = locomotion
        self.goal_observation_clip = goal_observation_clip
        self.write_waypoint = write_waypoint
        self.action_scale = check_action_scale(action_scale)
        self.keys = locomotion.keys
        self.num_options = locomotion.num_options
        if list(self.keys.observation_keys) != ["observation"]:
            raise ValueError(f"The locomotion policy must read 'observation', it reads {self.keys.observation_keys}.")
        self.in_keys = ["observation", self.keys.prev_option, self.keys.is_init]
        self.out_keys = list(locomotion.out_keys) + (["waypoint"] if write_waypoint else [])

    @property
    def observation_normalizer(self):
        return getattr(self.locomotion, "observation_normalizer", None)

    def goal_observation(self, observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(goal policy observation [..., 107], waypoint [..., 2])`` from a maze observation."""
        torso_xy, ant, block = maze_observation_parts(observation, self.planner.task)
        xy = torso_xy.double()
        waypoint = self.planner.waypoint(xy, None if block is None else block.double())
        goal_obs = goal_observation_from_ant(ant, xy, waypoint, self.goal_observation_clip)
        return goal_obs, waypoint.to(observation.dtype)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        keys = self.keys
        goal_obs, waypoint = self.goal_observation(tensordict.get("observation"))
        inner = TensorDict({"observation": goal_obs, keys.prev_option: tensordict.get(keys.prev_option),
                            keys.is_init: tensordict.get(keys.is_init)},
                           batch_size=tensordict.batch_size, device=tensordict.device)
        inner = self.locomotion(inner)
        for key in self.locomotion.out_keys:
            tensordict.set(key, inner.get(key))
        if self.action_scale != 1.0:
            # the log-probabilities stay the skill's: the gain is part of the expert, not of its policy's distribution
            tensordict.set("action", inner.get("action") * self.action_scale)
        if self.write_waypoint:
            tensordict.set("waypoint", waypoint)
        return tensordict


# ---------------------------------------------------------------- files


def save_waypoint_expert(path: str | Path, locomotion, *, env_name: str, goal_env_name: str, arch: dict[str, Any],
                         planner: WaypointPlanner, goal_observation_clip: float | None = GOAL_OBSERVATION_CLIP,
                         action_scale: float = 1.0, metadata: dict[str, Any] | None = None) -> Path:
    """Write the composed expert for ``env_name`` (e.g. ``"AntMaze"``) as ``path`` (.pt) and its ``.json``.

    The ``.pt`` holds plain data only (``weights_only`` loadable): ``kind="waypoint"``, the env, the
    planner's :meth:`~WaypointPlanner.config`, and under ``"locomotion"`` the goal env's name, the clip,
    the :func:`~torchrl_oirl.modules.make_option_actor_critic` arguments (``arch``) and the weights, and the
    expert's ``action_scale`` (:class:`WaypointExpert`). It has
    no top-level ``"actor"``: the plain :func:`~torchrl_oirl.experts.load_expert` refuses it instead of
    loading a goal policy as a maze policy. Files are replaced atomically."""
    path = Path(path)
    if task_of(env_name) != planner.task:
        raise ValueError(f"The planner is for {planner.task}, the expert for {env_name!r}.")
    action_scale = check_action_scale(action_scale)
    meta = json.loads(json.dumps({"env": env_name, "kind": "waypoint", "goal_env": goal_env_name,
                                  "planner": planner.config(), "action_scale": action_scale, **(metadata or {})},
                                 default=str))
    state = {k: v.detach().cpu().clone() for k, v in locomotion.state_dict().items()}
    blob = {"format": WAYPOINT_FORMAT, "kind": "waypoint", "env": env_name, "num_options": locomotion.num_options,
            "planner": planner.config(), "action_scale": action_scale,
            "locomotion": {"env": goal_env_name, "goal_observation_clip": goal_observation_clip, "arch": dict(arch),
                           "actor": state},
            "metadata": meta}
    with atomic_file(path) as tmp:
        torch.save(blob, tmp)
    with atomic_file(path.with_suffix(".json")) as tmp:
        tmp.write_text(json.dumps(meta, indent=2))
    return path


def is_waypoint_expert(path: str | Path) -> bool:
    """Whether ``path`` is a file written by :func:`save_waypoint_expert`."""
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception:
        return False
    return isinstance(blob, dict) and blob.get("kind") == "waypoint"


def load_waypoint_expert(path: str | Path, env: EnvBase | None = None, *,
                         env_name: str | None = None) -> tuple[WaypointExpert, dict]:
    """Rebuild the :class:`WaypointExpert` of ``path``; returns ``(expert, metadata)``.

    ``env`` (the maze env it will run on, optional) and ``env_name`` are checked against the file: the
    task, and the observation size. Fails clearly on a corrupt, unsafe or foreign file."""
    from torchrl_oirl.envs import make_env
    from torchrl_oirl.envs.option_carry import make_option_env
    from torchrl_oirl.modules import make_option_actor_critic

    path = Path(path)
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:
        raise ValueError(f"Waypoint expert {path} is corrupt or not safely loadable "
                         f"({type(err).__name__}: {err}).") from err
    if not isinstance(blob, dict) or blob.get("kind") != "waypoint" or blob.get("format") != WAYPOINT_FORMAT:
        raise ValueError(f"{path} is not a waypoint expert (format {WAYPOINT_FORMAT}, written by save_waypoint_expert).")
    loco = blob.get("locomotion")
    if not isinstance(loco, dict) or not {"env", "arch", "actor"} <= set(loco) or "planner" not in blob:
        raise ValueError(f"Waypoint expert {path} is incomplete (needs 'planner' and 'locomotion' with env, arch, actor).")
    if env_name is not None and blob["env"] != env_name:
        raise ValueError(f"Waypoint expert {path} is for {blob['env']!r}, not for {env_name!r}.")
    planner = WaypointPlanner(**blob["planner"])
    if env is not None:
        dim = env.observation_spec["observation"].shape[-1]
        if dim != MAZE_OBS_DIM[planner.task]:
            raise ValueError(f"Waypoint expert {path} drives {planner.task} (observations of "
                             f"{MAZE_OBS_DIM[planner.task]}), this env's observations have {dim}.")
    goal_env = make_option_env(make_env(loco["env"], num_envs=1), blob["num_options"])
    actor, _ = make_option_actor_critic(goal_env, blob["num_options"], **loco["arch"])
    goal_env.close()
    try:
        actor.load_state_dict(loco["actor"])
    except RuntimeError as err:
        raise ValueError(f"Waypoint expert {path}: the locomotion weights do not fit {loco['env']!r} ({err}).") from err
    actor.eval()
    try:
        scale = check_action_scale(blob.get("action_scale", 1.0))  # files written before the gain existed: 1
    except ValueError as err:
        raise ValueError(f"Waypoint expert {path}: {err}") from err
    clip = loco.get("goal_observation_clip", GOAL_OBSERVATION_CLIP)
    expert = WaypointExpert(planner, actor, goal_observation_clip=clip, action_scale=scale)
    return expert, dict(blob.get("metadata") or {})


# ---------------------------------------------------------------- success rates


def success_fn(env: EnvBase) -> Callable[[torch.Tensor], torch.Tensor]:
    """``f(sim_state) -> bool [...]``: the env's own success at a state (``("next", "sim_state")`` of an
    episode's last step): on Ant-Maze / Ant-Push the torso is in the goal (the env's ``at_goal``, what pays
    its reward and ends its episodes), on Ant-Goal every goal of the episode was reached."""
    base = innermost_env(env)
    if isinstance(base, AntGoalEnv):
        return base.success
    if isinstance(base, AntMazeEnv):
        at = _state_offset(base.model, mujoco.mjtState.mjSTATE_QPOS)
        nq = base.model.nq

        def at_goal(sim_state: torch.Tensor) -> torch.Tensor:
            qpos = sim_state[..., at:at + nq].detach().cpu().double().numpy().reshape(-1, nq)
            return torch.from_numpy(base.at_goal(qpos)).reshape(sim_state.shape[:-1])

        return at_goal
    raise TypeError(f"No success definition for {type(base).__name__} (AntGoal, AntMaze and AntPush have one).")


def progress_fn(env: EnvBase) -> Callable[[torch.Tensor], torch.Tensor]:
    """``f(sim_state) -> [...]``: the share of the expert's route covered at a state of an Ant-Maze / Ant-Push env
    (:meth:`WaypointPlanner.progress` of the env's planner, from the torso's and the block's positions)."""
    base = innermost_env(env)
    if not isinstance(base, AntMazeEnv):
        raise TypeError(f"No route for {type(base).__name__} (AntMaze and AntPush have one).")
    planner = WaypointPlanner.for_env(env)
    at = _state_offset(base.model, mujoco.mjtState.mjSTATE_QPOS)
    nq = base.model.nq

    def progress(sim_state: torch.Tensor) -> torch.Tensor:
        qpos = sim_state[..., at:at + nq].detach().cpu().double().numpy().reshape(-1, nq)
        torso = torch.from_numpy(base.torso_xy(qpos))
        block = torch.from_numpy(base.block_xy(qpos)) if isinstance(base, AntPushEnv) else None
        return planner.progress(torso, block).reshape(sim_state.shape[:-1])

    return progress


#: How an episode of :func:`evaluate_success` ended: at its goal; before the horizon otherwise, the torso below the
#: healthy range (fell) or above it (too high: a bounding or rearing gait lifts the Ant's torso past z = 1.0); at the
#: horizon upside down (the torso's z-axis pointing down); at the horizon.
ENDINGS = ("success", "fell", "too_high", "timed_out_upside_down", "timed_out")


def _root_qpos(base: MujocoBatchEnv, sim_state: torch.Tensor) -> torch.Tensor:
    """``[..., 7]`` the torso's free joint (``qpos[0:7]``: x, y, z, quaternion w, x, y, z) in ``sim_state``."""
    at = _state_offset(base.model, mujoco.mjtState.mjSTATE_QPOS)
    return sim_state[..., at:at + 7].double()


def _upside_down(base: MujocoBatchEnv, sim_state: torch.Tensor) -> torch.Tensor:
    """bool ``[...]``: the torso has its z-axis pointing down (:func:`~torchrl_oirl.envs.locomotion.torso_up_z`)."""
    return torso_up_z(_root_qpos(base, sim_state)[..., 3:7]) < 0


def _torso_z(base: MujocoBatchEnv, sim_state: torch.Tensor) -> torch.Tensor:
    """``[...]`` the torso's height (``qpos[2]``) in ``sim_state``."""
    return _root_qpos(base, sim_state)[..., 2]


@torch.no_grad()
def evaluate_success(env: EnvBase, policy, num_episodes: int, *, deterministic: bool = True,
                     max_steps: int = 100_000) -> dict[str, Any]:
    """Run ``num_episodes`` complete, independent episodes (per-env quotas, as
    :func:`~torchrl_oirl.trainers.evaluate_policy`) and judge each by the env's own success
    (:func:`success_fn`, at its last step).

    Returns ``returns``, ``lengths`` (tensors ``[num_episodes]``), ``success`` (bool tensor),
    ``success_rate`` (float) and ``endings`` (how many episodes ended each way of :data:`ENDINGS`: where a
    failing expert fails); on Ant-Maze / Ant-Push also ``progress`` (tensor: the share of the route covered at each
    episode's end, :func:`progress_fn`) and ``progress_mean``.
    """
    if not isinstance(base := innermost_env(env), MujocoBatchEnv):
        raise TypeError(f"evaluate_success needs one of the library's MuJoCo envs, got {type(base).__name__}.")
    judge = success_fn(env)
    res = evaluate_policy(env, policy, num_episodes, deterministic=deterministic, max_steps=max_steps,
                          final_key="sim_state")
    success = judge(res["finals"]).reshape(-1).bool()
    early = res["lengths"] < base.max_episode_steps
    flipped = _upside_down(base, res["finals"]).reshape(-1)
    # the env's own range (the random-body generator's per-row ranges are not told apart here)
    too_high = _torso_z(base, res["finals"]).reshape(-1) > base.healthy_z_range[1]
    masks = (success, ~success & early & ~too_high, ~success & early & too_high, ~success & ~early & flipped,
             ~success & ~early & ~flipped)
    out = {"returns": res["returns"], "lengths": res["lengths"],
           "success": success, "success_rate": float(success.double().mean()),
           "endings": {name: int(m.sum()) for name, m in zip(ENDINGS, masks)}}
    if isinstance(base, AntMazeEnv):
        out["progress"] = progress_fn(env)(res["finals"]).reshape(-1)
        out["progress_mean"] = float(out["progress"].mean())
    return out

