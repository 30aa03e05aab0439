"""Ant-Maze (rllab's U-maze) and Ant-Push (HIRO), built on :class:`~torchrl_oirl.envs.locomotion.AntEnv`.

The maze is added to the Ant's ``MjSpec`` (walls as static boxes of the world
body, the goal as a site, Ant-Push's block as a body with x/y slide joints), so
any morphology works: ``AntMazeEnv(morphology=BIG_ANT, healthy_z_range=(0.6, 2.0))``.

Layouts (row ``i`` is +y, column ``j`` is +x, a cell is ``maze_scaling`` metres,
the Ant starts at the origin, in cell ``r``)::

    Ant-Maze (Florensa et al. 2017)      Ant-Push (Nachum et al. 2018)
    1 1 1 1 1                           1 1 1 1 1
    1 r 0 0 1                           1 0 r 1 1
    1 1 1 0 1                           1 0 B 0 1
    1 g 0 0 1                           1 1 0 1 1
    1 1 1 1 1                           1 1 1 1 1

* Ant-Maze: scaling 3.0 (rllab's; pass ``maze_scaling`` to shrink it if it is too
  hard to learn), the goal is the whole ``g`` cell (x ∈ [−1.5, 1.5],
  y ∈ [4.5, 7.5] at scaling 3).
* Ant-Push: scaling 8, goal (0, 19) with success within distance 5 (both scale
  with ``maze_scaling``: (0, 2.375·s), 0.625·s). The block ``B`` (mass 2e-4, as
  in HIRO) must be pushed right to open the way down to the goal.

Reward: sparse, ``goal_reward`` (1) on reaching the goal, 0 elsewhere; reaching
it terminates the episode, as does an unhealthy torso (same rule as
:class:`~torchrl_oirl.envs.locomotion.AntEnv`; ``terminate_at_goal=False`` and
``terminate_when_unhealthy=False`` turn either off). Episodes truncate after 500 steps.

Observation: torso (x, y), then the 105-dim Ant layout of
:class:`~torchrl_oirl.envs.locomotion.AntEnv` (107 dims); Ant-Push appends the
block's (x, y) (109 dims).

Example:
    >>> from torchrl_oirl.envs.ant_maze import AntMazeEnv
    >>> env = AntMazeEnv(num_envs=2, seed=0)
    >>> env.observation_spec["observation"].shape
    torch.Size([2, 107])
    >>> env.goal_center.tolist()
    [0.0, 6.0]
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

from torchrl_oirl.envs.locomotion import AntEnv

__all__ = ["AntMazeEnv", "AntPushEnv", "U_MAZE", "PUSH_MAZE"]

U_MAZE = (
    (1, 1, 1, 1, 1),
    (1, "r", 0, 0, 1),
    (1, 1, 1, 0, 1),
    (1, "g", 0, 0, 1),
    (1, 1, 1, 1, 1),
)
PUSH_MAZE = (
    (1, 1, 1, 1, 1),
    (1, 0, "r", 1, 1),
    (1, 0, "B", 0, 1),
    (1, 1, 0, 1, 1),
    (1, 1, 1, 1, 1),
)

_WALL_RGBA = (0.4, 0.4, 0.4, 1.0)
_BLOCK_RGBA = (0.9, 0.1, 0.1, 1.0)
_GOAL_RGBA = (0.1, 0.9, 0.1, 0.4)


def _cells(structure, value):
    return [(i, j) for i, row in enumerate(structure) for j, v in enumerate(row) if v == value]


class AntMazeEnv(AntEnv):
    """Ant in rllab's U-maze with a sparse goal reward (see the module docstring).

    Args:
        maze_scaling: cell size in metres (3.0).
        maze_height: wall height in cells (2.0 → 6 m at scaling 3, as rllab).
        goal_reward: reward for reaching the goal.
        terminate_at_goal: end the episode on reaching the goal (False: it runs to its time limit, paid
            ``goal_reward`` at every step with the torso in the goal — a fixed horizon, as HIRO's Ant envs and
            imitation's ``seals`` envs, for a learner whose learned reward's sign must not decide where it stops).
        max_episode_steps: truncation horizon (500).
        **ant_kwargs: :class:`~torchrl_oirl.envs.locomotion.AntEnv` arguments
            (``morphology``, ``healthy_z_range``, ``seed``, ...).

    Example:
        >>> from torchrl_oirl.envs.ant_maze import AntMazeEnv
        >>> AntMazeEnv(num_envs=1, seed=0, maze_scaling=2.0).goal_center.tolist()
        [0.0, 4.0]
    """

    STRUCTURE = U_MAZE
    DEFAULT_SCALING = 3.0
    DEFAULT_HEIGHT = 2.0

    def __init__(
        self,
        *,
        maze_scaling: float | None = None,
        maze_height: float | None = None,
        goal_reward: float = 1.0,
        terminate_at_goal: bool = True,
        max_episode_steps: int = 500,
        camera: str | int = "top",
        **ant_kwargs,
    ) -> None:
        if not isinstance(terminate_at_goal, bool):
            raise TypeError(f"terminate_at_goal must be True or False, got {terminate_at_goal!r}.")
        self.terminate_at_goal = terminate_at_goal
        scaling = self.DEFAULT_SCALING if maze_scaling is None else maze_scaling
        height = self.DEFAULT_HEIGHT if maze_height is None else maze_height
        for name, value in (("maze_scaling", scaling), ("maze_height", height)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}.")
        self.maze_scaling = float(scaling)
        self.maze_height = float(height)
        self.goal_reward = float(goal_reward)
        (ri, rj), = _cells(self.STRUCTURE, "r")
        self._origin = np.array([rj, ri], dtype=np.float64) * self.maze_scaling
        super().__init__(max_episode_steps=max_episode_steps, camera=camera, **ant_kwargs)

    # -- layout --------------------------------------------------------
    def cell_center(self, i: int, j: int) -> np.ndarray:
        """World (x, y) of the centre of cell (row ``i``, column ``j``)."""
        return np.array([j, i], dtype=np.float64) * self.maze_scaling - self._origin

    @property
    def goal_center(self) -> np.ndarray:
        """World (x, y) of the goal."""
        (gi, gj), = _cells(self.STRUCTURE, "g")
        return self.cell_center(gi, gj)

    def _edit_spec(self, spec: mujoco.MjSpec) -> None:
        s, h = self.maze_scaling, self.maze_height * self.maze_scaling
        world = spec.worldbody
        for i, j in _cells(self.STRUCTURE, 1):
            x, y = self.cell_center(i, j)
            # conaffinity=1: the Ant's geoms (contype 1, conaffinity 0) collide with it.
            world.add_geom(
                name=f"wall_{i}_{j}", type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[s / 2, s / 2, h / 2], pos=[x, y, h / 2],
                contype=1, conaffinity=1, rgba=_WALL_RGBA,
            )
        self._add_task_objects(spec)
        rows, cols = len(self.STRUCTURE), len(self.STRUCTURE[0])
        center = self.cell_center((rows - 1) / 2, (cols - 1) / 2)
        # A top-down camera that sees the whole maze (fovy 45°).
        altitude = 1.3 * max(rows, cols) * s / (2 * math.tan(math.radians(22.5)))
        world.add_camera(name="top", pos=[center[0], center[1], altitude],
                         xyaxes=[1, 0, 0, 0, 1, 0], fovy=45)
        spec.visual.global_.offwidth = max(spec.visual.global_.offwidth, 640)

    def _add_task_objects(self, spec: mujoco.MjSpec) -> None:
        s = self.maze_scaling
        x, y = self.goal_center
        spec.worldbody.add_site(name="goal", type=mujoco.mjtGeom.mjGEOM_BOX,
                                pos=[x, y, 0.01], size=[s / 2, s / 2, 0.01], rgba=_GOAL_RGBA)

    # -- task ----------------------------------------------------------
    def _observation_dim(self) -> int:
        return 2 + super()._observation_dim()

    def _make_observation(self, qpos, qvel):
        xy = qpos[:, self._ant_qpos[:2]]
        return np.concatenate([xy, self._ant_observation(qpos, qvel)], axis=1)

    def at_goal(self, qpos: np.ndarray) -> np.ndarray:
        """``[num_envs]`` bool: the torso is inside the goal cell."""
        offset = np.abs(self.torso_xy(qpos) - self.goal_center)
        return (offset <= self.maze_scaling / 2).all(axis=1)

    def _compute_reward(self, prev_qpos, qpos, qvel, action):
        return self.goal_reward * self.at_goal(qpos)

    def _compute_terminated(self, qpos, qvel):
        fell = super()._compute_terminated(qpos, qvel)
        return self.at_goal(qpos) | fell if self.terminate_at_goal else fell


class AntPushEnv(AntMazeEnv):
    """Ant in HIRO's Ant-Push: shove the block aside to reach the goal (see the module docstring).

    Args:
        block_mass: mass of the block (2e-4, HIRO's value).
        **kwargs: :class:`AntMazeEnv` arguments (scaling defaults to 8, height to 0.5).

    Example:
        >>> from torchrl_oirl.envs.ant_maze import AntPushEnv
        >>> env = AntPushEnv(num_envs=1, seed=0)
        >>> env.observation_spec["observation"].shape, env.goal_center.tolist()
        (torch.Size([1, 109]), [0.0, 19.0])
    """

    STRUCTURE = PUSH_MAZE
    DEFAULT_SCALING = 8.0
    DEFAULT_HEIGHT = 0.5
    #: HIRO's goal (0, 19) and success radius 5, in cells of scaling 8.
    GOAL_CELLS = (0.0, 19.0 / 8.0)
    RADIUS_CELLS = 5.0 / 8.0

    def __init__(self, *, block_mass: float = 2e-4, **kwargs) -> None:
        if not (isinstance(block_mass, (int, float)) and math.isfinite(block_mass) and block_mass > 0):
            raise ValueError(f"block_mass must be a positive number, got {block_mass!r}.")
        self.block_mass = float(block_mass)
        super().__init__(**kwargs)

    @property
    def goal_center(self) -> np.ndarray:
        return np.asarray(self.GOAL_CELLS) * self.maze_scaling

    @property
    def success_radius(self) -> float:
        return self.RADIUS_CELLS * self.maze_scaling

    def _add_task_objects(self, spec: mujoco.MjSpec) -> None:
        x, y = self.goal_center
        spec.worldbody.add_site(name="goal", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                                pos=[x, y, 0.01], size=[self.success_radius, 0.01, 0],
                                rgba=_GOAL_RGBA)
        (bi, bj), = _cells(self.STRUCTURE, "B")
        s, h = self.maze_scaling, self.maze_height * self.maze_scaling
        bx, by = self.cell_center(bi, bj)
        block = spec.worldbody.add_body(name="block", pos=[bx, by, h / 2])
        for axis, name in (([1, 0, 0], "block_x"), ([0, 1, 0], "block_y")):
            # Explicit values: new joints would inherit ant.xml's defaults
            # (limited, damping 1, armature 1).
            block.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=axis,
                            limited=mujoco.mjtLimited.mjLIMITED_FALSE, damping=0.0,
                            armature=0.0)
        # Slightly smaller than a cell so it does not rub on the walls it slides past.
        block.add_geom(name="block_geom", type=mujoco.mjtGeom.mjGEOM_BOX,
                       size=[0.495 * s, 0.495 * s, h / 2], mass=self.block_mass,
                       contype=1, conaffinity=1, rgba=_BLOCK_RGBA)
        self._block_start = np.array([bx, by])

    def _setup_model(self) -> None:
        super()._setup_model()
        m = self.model
        self._block_qpos = np.array([
            m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)]
            for name in ("block_x", "block_y")
        ])

    def block_xy(self, qpos: np.ndarray) -> np.ndarray:
        """World (x, y) of the block, ``[num_envs, 2]``."""
        return self._block_start + qpos[:, self._block_qpos]

    def _observation_dim(self) -> int:
        return super()._observation_dim() + 2

    def _make_observation(self, qpos, qvel):
        return np.concatenate([super()._make_observation(qpos, qvel), self.block_xy(qpos)], axis=1)

    def at_goal(self, qpos: np.ndarray) -> np.ndarray:
        distance = np.linalg.norm(self.torso_xy(qpos) - self.goal_center, axis=1)
        return distance <= self.success_radius
