"""Ant-Goal: the Ant in open space walking to a goal point (the locomotion skill of the waypoint experts).

:class:`AntGoalEnv` is :class:`~torchrl_oirl.envs.locomotion.AntEnv` (same ant.xml, same bodies, same
healthy rule) with a goal point on the floor. It trains the goal-reaching locomotion policy that the
Ant-Maze / Ant-Push experts of :mod:`torchrl_oirl.experts.waypoint` steer with waypoints.

Goal: at every reset a point at distance ``U(goal_distance)`` (1–5 m) in a uniformly random direction
from the torso's start. It is kept in the simulator state (the position of a mocap body ``"goal"``,
drawn as a green disc of the success radius), so ``"sim_state"`` restores it exactly, like everything
else of a :class:`~torchrl_oirl.envs.mujoco_base.MujocoBatchEnv`.

Observation (107 float32): the 105-dim Ant observation of :class:`~torchrl_oirl.envs.locomotion.AntEnv`
(torso z, quaternion, hinge angles, velocities, clipped contact forces; no x/y), then the goal in the
torso's heading frame, :func:`egocentric_goal` ``(dx, dy)``: the world offset ``goal − torso_xy``
rotated by minus the torso's yaw, its length clipped to ``goal_observation_clip`` (5 m). It depends on
the goal *relative* to the torso only, so it is invariant to translating the Ant and the goal together
(and to rotating both about the vertical axis, up to the quaternion entries). The same function builds
this observation from an Ant-Maze / Ant-Push observation and a waypoint
(:func:`goal_observation_from_ant`), which is how the locomotion policy is driven inside the mazes.

Reward (the project's Ant reward with "forward" replaced by "toward the goal")::

    r = (d_{t-1} − d_t) / dt − 0.005·‖a‖² − 5·10⁻⁴·‖clip(F_contact, −1, 1)‖² + 0.05·healthy
        + success_reward · reached

``d`` is the torso's planar distance to the goal (so the first term is the speed toward the goal,
m/s, as ``v_x`` is in the Ant's reward), the cost and healthy terms are :class:`AntEnv`'s (same weights,
overridable the same way), and ``reached`` (torso within ``success_radius`` = 0.5 m of the goal, while
healthy) pays ``success_reward`` (10: the episode ends there, and the bonus outweighs the healthy bonus
forgone by ending it, at most 0.05 / (1 − 0.99) = 5).

Episode end: terminated when the goal is reached (success) or the torso is unhealthy (fall; the Ant's
rule, ``healthy_z_range``, and with ``healthy_upright=True`` upside down), truncated after ``max_episode_steps`` (400). With ``goals_per_episode=n > 1``
a reached goal is replaced by a new one drawn around the torso and the episode goes on until the
``n``-th is reached (so the policy also learns to turn towards a new goal while moving, which the
waypoint experts ask of it). The number of goals reached in the episode is in the state too
(``userdata[0]``); :meth:`AntGoalEnv.success` reads it from a ``"sim_state"``.

Registered (``make_env``): ``AntGoal``, ``BigAntGoal`` and ``AmputatedAntGoal`` (the bodies and healthy
ranges of :data:`~torchrl_oirl.envs.morphology.ANT_BODIES`; appending the
:class:`~torchrl_oirl.envs.morphology_transforms.BigAnt` / ``AmputatedAnt`` transform to ``AntGoal``
gives the same env).

Example:
    >>> from torchrl_oirl.envs import make_env
    >>> env = make_env("AntGoal", num_envs=2, seed=0)
    >>> td = env.reset()
    >>> td["observation"].shape
    torch.Size([2, 107])
    >>> d = td["observation"][:, 105:].norm(dim=-1)          # the goal is 1-5 m away
    >>> bool(((d >= 0.9) & (d <= 5.1)).all())
    True
"""
from __future__ import annotations

import math
from functools import partial

import mujoco
import numpy as np
import torch

from torchrl_oirl.envs.locomotion import ANT_OBS_DIM, AntEnv
from torchrl_oirl.envs.mujoco_base import _state_offset

__all__ = ["AntGoalEnv", "egocentric_goal", "torso_yaw", "goal_observation_from_ant", "GOAL_OBS_DIM",
           "QUAT_SLICE", "GOAL_OBSERVATION_CLIP", "ANT_GOAL_ENV_NAMES"]

#: Size of the goal policy's observation: the Ant's 105 entries + the egocentric goal (dx, dy).
GOAL_OBS_DIM = ANT_OBS_DIM + 2
#: Where the torso quaternion (w, x, y, z) sits in the 105-dim Ant observation (``qpos[3:7]``).
QUAT_SLICE = slice(1, 5)
#: Default cap (metres) on the length of the egocentric goal in the observation.
GOAL_OBSERVATION_CLIP = 5.0

_GOAL_RGBA = (0.1, 0.9, 0.1, 0.5)


def torso_yaw(quat: torch.Tensor) -> torch.Tensor:
    """Heading (rad) of the torso from its quaternion ``(w, x, y, z)`` (``[..., 4]``; need not be
    normalised): the angle of the torso's x axis projected on the floor."""
    w, x, y, z = quat.unbind(-1)
    return torch.atan2(2 * (w * z + x * y), w * w + x * x - y * y - z * z)


def egocentric_goal(quat: torch.Tensor, torso_xy: torch.Tensor, goal_xy: torch.Tensor,
                    clip: float | None = None) -> torch.Tensor:
    """``goal_xy − torso_xy`` in the torso's heading frame (rotated by minus :func:`torso_yaw`),
    ``[..., 2]``; with ``clip`` its length is capped at ``clip`` (direction kept).

    The one definition of the goal features: :class:`AntGoalEnv` builds its observation with it, and so
    does :func:`goal_observation_from_ant` for the waypoint experts.

    Example:
        >>> import torch
        >>> facing_y = torch.tensor([math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)])  # yaw 90°
        >>> (egocentric_goal(facing_y, torch.tensor([1.0, 1.0]), torch.tensor([1.0, 3.0])).round(decimals=4) + 0.0).tolist()
        [2.0, 0.0]
        >>> (egocentric_goal(facing_y, torch.zeros(2), torch.tensor([0.0, 30.0]), clip=5.0).round(decimals=4) + 0.0).tolist()
        [5.0, 0.0]
    """
    yaw = torso_yaw(quat)
    c, s = torch.cos(yaw), torch.sin(yaw)
    d = goal_xy - torso_xy
    dx, dy = d[..., 0], d[..., 1]
    ego = torch.stack([c * dx + s * dy, -s * dx + c * dy], dim=-1)
    if clip is not None:
        norm = ego.norm(dim=-1, keepdim=True)
        ego = ego * torch.clamp(clip / norm.clamp_min(1e-12), max=1.0)
    return ego


def goal_observation_from_ant(ant_obs: torch.Tensor, torso_xy: torch.Tensor, goal_xy: torch.Tensor,
                              clip: float | None = GOAL_OBSERVATION_CLIP) -> torch.Tensor:
    """The :class:`AntGoalEnv` observation (``[..., 107]``) of an Ant whose 105-dim observation is
    ``ant_obs`` (as in every Ant env of the library), at ``torso_xy``, with the goal at ``goal_xy``.

    Example:
        >>> import torch
        >>> from torchrl_oirl.envs import make_env
        >>> env = make_env("AntGoal", num_envs=1, seed=0)
        >>> td = env.reset()
        >>> obs = td["observation"]
        >>> again = goal_observation_from_ant(obs[:, :105], torch.as_tensor(env.torso_xy()),
        ...                                   torch.as_tensor(env.goal_xy()), clip=env.goal_observation_clip)
        >>> torch.allclose(again.float(), obs, atol=1e-5)
        True
    """
    quat = ant_obs[..., QUAT_SLICE]
    ego = egocentric_goal(quat.to(torso_xy.dtype), torso_xy, goal_xy.to(torso_xy.dtype), clip)
    return torch.cat([ant_obs, ego.to(ant_obs.dtype)], dim=-1)


class AntGoalEnv(AntEnv):
    """The Ant walking to a random goal point with a dense progress reward (see the module docstring).

    Args:
        goal_distance: ``(low, high)`` metres from the torso's start at which goals are drawn (1, 5).
        success_radius: the goal counts as reached within this planar distance of the torso (0.5 m).
        success_reward: bonus paid on reaching a goal (10).
        goals_per_episode: goals to reach before the episode terminates with success (1).
        goal_observation_clip: the egocentric goal's length in the observation is capped here (5 m;
            ``None``: no cap).
        max_episode_steps: truncation horizon (400 steps of 0.05 s).
        **ant_kwargs: :class:`~torchrl_oirl.envs.locomotion.AntEnv` arguments (``morphology``,
            ``healthy_z_range``, ``healthy_reward``, ``ctrl_cost_weight``, ``seed``, ...).

    Example:
        >>> from torchrl_oirl.envs.ant_goal import AntGoalEnv
        >>> env = AntGoalEnv(num_envs=3, seed=0, goal_distance=(2.0, 2.0))
        >>> _ = env.reset()
        >>> import numpy as np
        >>> np.linalg.norm(env.goal_xy() - env.torso_xy(), axis=1).round(6).tolist()
        [2.0, 2.0, 2.0]
    """

    def __init__(
        self,
        *,
        goal_distance: tuple[float, float] = (1.0, 5.0),
        success_radius: float = 0.5,
        success_reward: float = 10.0,
        goals_per_episode: int = 1,
        goal_observation_clip: float | None = GOAL_OBSERVATION_CLIP,
        max_episode_steps: int = 400,
        **ant_kwargs,
    ) -> None:
        self.goal_distance = _distance_range(goal_distance)
        self.success_radius = _positive("success_radius", success_radius)
        self.success_reward = float(success_reward)
        if not math.isfinite(self.success_reward):
            raise ValueError(f"success_reward must be finite, got {success_reward!r}.")
        if not isinstance(goals_per_episode, int) or isinstance(goals_per_episode, bool) or goals_per_episode < 1:
            raise ValueError(f"goals_per_episode must be an integer >= 1, got {goals_per_episode!r}.")
        self.goals_per_episode = goals_per_episode
        self.goal_observation_clip = (None if goal_observation_clip is None
                                      else _positive("goal_observation_clip", goal_observation_clip))
        super().__init__(max_episode_steps=max_episode_steps, **ant_kwargs)

    # -- model ---------------------------------------------------------
    def _edit_spec(self, spec: mujoco.MjSpec) -> None:
        # A mocap body: its position is part of the integration state (exact restore) and it never
        # collides (a site has no contacts), so the Ant's dynamics are the plain Ant's.
        goal = spec.worldbody.add_body(name="goal", mocap=True, pos=[0.0, 0.0, 0.0])
        goal.add_site(name="goal_site", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                      size=[self.success_radius, 0.01, 0.0], pos=[0.0, 0.0, 0.01], rgba=_GOAL_RGBA)
        spec.nuserdata = max(spec.nuserdata, 1)  # userdata[0]: goals reached in this episode

    def _setup_model(self) -> None:
        super()._setup_model()
        m = self.model
        body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "goal")
        self._goal_mocap = int(m.body_mocapid[body])
        self._goal_at = _state_offset(m, mujoco.mjtState.mjSTATE_MOCAP_POS) + 3 * self._goal_mocap
        self._count_at = _state_offset(m, mujoco.mjtState.mjSTATE_USERDATA)

    # -- goal state ----------------------------------------------------
    def goal_xy(self) -> np.ndarray:
        """Current goal (x, y) of every env, float64 ``[num_envs, 2]``."""
        return self._state[:, self._goal_at:self._goal_at + 2].copy()

    def goals_reached(self) -> np.ndarray:
        """Goals reached so far in each env's episode, int64 ``[num_envs]``."""
        return self._state[:, self._count_at].astype(np.int64)

    def success(self, sim_state: torch.Tensor) -> torch.Tensor:
        """bool ``[...]``: the episode at ``sim_state`` (``[..., D]``, e.g. ``("next", "sim_state")``
        of its last step) has reached all its ``goals_per_episode`` goals."""
        return sim_state[..., self._count_at] >= self.goals_per_episode

    def _write_goals(self, rows: np.ndarray, goals: np.ndarray, counts: np.ndarray) -> None:
        """Set the goal and the goal counter of ``rows`` in the state rows *and* their ``MjData``
        (the loop stepper steps the ``MjData`` and reads the state back from them)."""
        self._state[rows, self._goal_at:self._goal_at + 2] = goals
        self._state[rows, self._count_at] = counts
        for j, i in enumerate(rows.tolist()):
            data = self._datas[i]
            data.mocap_pos[self._goal_mocap, :2] = goals[j]
            data.userdata[0] = counts[j]

    def _draw_goals(self, rows: np.ndarray) -> np.ndarray:
        low, high = self.goal_distance
        angle = self._rng.uniform(0.0, 2 * math.pi, size=len(rows))
        dist = self._rng.uniform(low, high, size=len(rows))
        start = self._qpos[rows][:, self._ant_qpos[:2]]
        return start + dist[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)

    def _reset(self, tensordict=None, **kwargs):
        out = super()._reset(tensordict, **kwargs)
        if kwargs.get("set_state", False):
            return out  # the goal and its counter came back with "sim_state"
        mask = np.ones(self.num_envs, dtype=bool)
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(self.num_envs).cpu().numpy().astype(bool)
        rows = np.flatnonzero(mask)
        if rows.size == 0:
            return out
        self._write_goals(rows, self._draw_goals(rows), np.zeros(len(rows)))
        self._obs = self._make_observation(self._qpos, self._qvel)
        return self._output()

    # -- task ----------------------------------------------------------
    def _observation_dim(self) -> int:
        return GOAL_OBS_DIM

    def _make_observation(self, qpos, qvel):
        ant = self._ant_observation(qpos, qvel)
        ego = egocentric_goal(torch.from_numpy(qpos[:, self._ant_qpos[3:7]]),
                              torch.from_numpy(qpos[:, self._ant_qpos[:2]]),
                              torch.from_numpy(self._state[:, self._goal_at:self._goal_at + 2]),
                              self.goal_observation_clip).numpy()
        return np.concatenate([ant, ego], axis=1)

    def _distance(self, qpos: np.ndarray) -> np.ndarray:
        return np.linalg.norm(qpos[:, self._ant_qpos[:2]] - self._state[:, self._goal_at:self._goal_at + 2], axis=1)

    def _reached(self, qpos, qvel) -> np.ndarray:
        return (self._distance(qpos) <= self.success_radius) & self.is_healthy(qpos, qvel)

    def _compute_reward(self, prev_qpos, qpos, qvel, action):
        # called before _compute_terminated: the goal is still the one this step walked towards
        progress = (self._distance(prev_qpos) - self._distance(qpos)) / self.dt
        ctrl_cost = self.ctrl_cost_weight * np.square(action).sum(axis=1)
        contact = np.clip(self._cfrc, *self.contact_force_range)
        contact_cost = self.contact_cost_weight * np.square(contact).sum(axis=(1, 2))
        healthy = self.healthy_reward * self.is_healthy(qpos, qvel)
        return progress - ctrl_cost - contact_cost + healthy + self.success_reward * self._reached(qpos, qvel)

    def _compute_terminated(self, qpos, qvel):
        fell = super()._compute_terminated(qpos, qvel)
        reached = self._reached(qpos, qvel)
        rows = np.flatnonzero(reached)
        if rows.size == 0:
            return fell
        counts = self._state[rows, self._count_at] + 1
        done = counts >= self.goals_per_episode
        # the episode goes on: a new goal around the torso, seen by this step's observation
        # (built after this hook); the reward above was for the goal just reached
        goals = self._state[rows, self._goal_at:self._goal_at + 2].copy()
        if (~done).any():
            goals[~done] = self._draw_goals(rows[~done])
        self._write_goals(rows, goals, counts)
        finished = np.zeros(self.num_envs, dtype=bool)
        finished[rows[done]] = True
        return fell | finished


def _distance_range(value) -> tuple[float, float]:
    try:
        low, high = (float(v) for v in value)
    except (TypeError, ValueError):
        low = high = float("nan")
    if not (math.isfinite(low) and math.isfinite(high) and 0 <= low <= high):
        raise ValueError(f"goal_distance must be a pair (low, high) of metres with 0 <= low <= high, got {value!r}.")
    return low, high


def _positive(name: str, value) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive number, got {value!r}.") from None
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive number, got {value!r}.")
    return value


# -- registration (family "mujoco", the bodies of ANT_BODIES) -----------------------------------------
def _register() -> list[str]:
    from torchrl_oirl.envs.mujoco_envs import _BODIES, _BODY_TEXT, FAMILY, MUJOCO_ENV_NAMES, _build
    from torchrl_oirl.envs.registry import register_env

    names = []
    for body, defaults in _BODIES.items():
        name = f"{body}AntGoal"
        register_env(name, partial(_build, AntGoalEnv, name), family=FAMILY,
                     description=f"{_BODY_TEXT[body]}: walk to a random goal 1-5 m away, dense progress reward, "
                                 f"success within 0.5 m, 400 steps", **defaults)
        MUJOCO_ENV_NAMES.append(name)
        names.append(name)
    return names


#: The registered names: ``AntGoal``, ``BigAntGoal``, ``AmputatedAntGoal``.
ANT_GOAL_ENV_NAMES: list[str] = _register()
