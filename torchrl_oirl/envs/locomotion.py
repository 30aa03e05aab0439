"""Locomotion tasks on gymnasium's MuJoCo models: Ant (any morphology), HalfCheetah, Walker2d.

All three are :class:`~torchrl_oirl.envs.mujoco_base.MujocoBatchEnv` subclasses,
so they are batched, seeded and exactly restorable through ``"sim_state"`` /
``"step_count"``. The XML files are read from the installed gymnasium package
and edited with ``mujoco.MjSpec`` (never as strings).

Example:
    >>> from torchrl_oirl.envs.locomotion import AntEnv
    >>> from torchrl_oirl.envs.morphology import ScaleLowerLegs
    >>> env = AntEnv(num_envs=2, seed=0, morphology=[ScaleLowerLegs(1.5)],
    ...              healthy_z_range=(0.3, 1.5))
    >>> env.observation_spec["observation"].shape
    torch.Size([2, 105])
"""
from __future__ import annotations

import math
import os
import warnings
from collections.abc import Iterable

import gymnasium
import mujoco
import numpy as np

from torchrl_oirl.envs.morphology import MorphologyEdit, apply_morphology
from torchrl_oirl.envs.mujoco_base import MujocoBatchEnv

__all__ = [
    "gymnasium_asset",
    "ant_spec",
    "AntEnv",
    "HalfCheetahEnv",
    "Walker2dEnv",
    "check_range",
    "torso_up_z",
]

#: Size of the observation shared by every Ant variant (see :class:`AntEnv`).
ANT_OBS_DIM = 105


def gymnasium_asset(filename: str) -> str:
    """Path of ``filename`` among gymnasium's MuJoCo assets (e.g. ``"ant.xml"``)."""
    path = os.path.join(os.path.dirname(gymnasium.__file__), "envs", "mujoco", "assets", filename)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"gymnasium ships no MuJoCo asset {filename!r} (looked at {path}).")
    return path


def ant_spec() -> mujoco.MjSpec:
    """A fresh, editable spec of gymnasium's ant.xml."""
    return mujoco.MjSpec.from_file(gymnasium_asset("ant.xml"))


def torso_up_z(quat):
    """``[...]`` the world-z component of the torso's z-axis from its unit quaternion ``(w, x, y, z)`` (``[..., 4]``,
    numpy or torch): ``1 − 2(x² + y²)``; 1 upright, below 0 upside down."""
    return 1 - 2 * (quat[..., 1] ** 2 + quat[..., 2] ** 2)


def check_range(name: str, value, *, lower: float | None = None) -> tuple[float, float]:
    """Validate a ``(low, high)`` pair of finite numbers with ``low < high``."""
    try:
        low, high = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (low, high) of numbers, got {value!r}.") from None
    if not (math.isfinite(low) and math.isfinite(high)) or low >= high:
        raise ValueError(f"{name} must be finite with low < high, got {value!r}.")
    if lower is not None and low < lower:
        raise ValueError(f"{name} must have low >= {lower}, got {value!r}.")
    return low, high


def _check_nonnegative(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value) or value < 0:
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}.")
    return value


class _EndsWhenUnhealthy:
    """Termination of the bodies that can fall: ``terminate_when_unhealthy`` and not :meth:`is_healthy`."""

    def _compute_terminated(self, qpos, qvel):
        if not self.terminate_when_unhealthy:
            return np.zeros(self.num_envs, dtype=bool)
        return ~self.is_healthy(qpos, qvel)


class AntEnv(_EndsWhenUnhealthy, MujocoBatchEnv):
    """gymnasium's Ant (ant.xml, frame_skip 5, dt 0.05) with the paper's reward and any morphology.

    Reward (the paper's appendix, which is rllab's AntEnv)::

        r = v_x − 0.005·‖a‖² − 5·10⁻⁴·‖clip(F_contact, −1, 1)‖² + 0.05·healthy

    * ``v_x`` = (torso x after − torso x before) / dt (torso x is the free joint's
      ``qpos[0]``, so it is a function of the states only);
    * ``F_contact`` = ``cfrc_ext`` of the Ant's 13 bodies (world excluded),
      computed by ``mj_rnePostConstraint`` from the new state;
    * clip range: the appendix' printed formula is ambiguous (it reads as clip to
      [0, 1]); we follow the code the paper's experiments ran on (rllab's
      ``AntEnv`` and gymnasium's ``contact_force_range``): **[−1, 1]**. Pass
      ``contact_force_range=(0.0, 1.0)`` for the literal reading;
    * the 0.05 bonus is paid only while healthy (gymnasium v5 convention; rllab
      also paid it on the terminal step).

    Termination when the torso height leaves the closed ``healthy_z_range``
    (paper: 0.2 ≤ z ≤ 1.0) or the state is not finite; with ``healthy_upright=True`` also when the
    torso turns upside down (:func:`torso_up_z` below 0: on its back an Ant can stay inside the height
    range until the time limit, unable to right itself).

    Observation (105 float32, the same layout for every Ant variant so that a
    policy transfers between bodies)::

        [0:13)   qpos[2:]   torso z, torso quaternion (w,x,y,z), 8 hinge angles
        [13:27)  qvel       torso linear (3) and angular (3) velocity, 8 hinge speeds
        [27:105) clip(cfrc_ext[1:14], −1, 1) flattened, 13 bodies × (torque 3, force 3)

    This is gymnasium's Ant-v5 observation element for element, except that the
    contact forces are computed from the new state (``mj_forward`` then
    ``mj_rnePostConstraint``), where gymnasium reads them from the last RK4 stage.

    Hinge order (qpos/qvel): hip_1, ankle_1, hip_2, ankle_2, hip_3, ankle_3,
    hip_4, ankle_4; action order (actuators): hip_4, ankle_4, hip_1, ankle_1,
    hip_2, ankle_2, hip_3, ankle_3.

    Reset: ``qpos0`` + U(−0.1, 0.1) on every Ant coordinate, qvel ~ 0.1·N(0, 1)
    (gymnasium's Ant-v5).

    Args:
        num_envs, seed, device, max_episode_steps (1000), frame_skip (5), and as keywords
            stepper, sim_threads and the render options: see
            :class:`~torchrl_oirl.envs.mujoco_base.MujocoBatchEnv`.
        morphology: body edits of :mod:`torchrl_oirl.envs.morphology`, applied in order
            (to change the body of a built env, append a
            :class:`~torchrl_oirl.envs.morphology_transforms.MorphologyTransform`).
        healthy_z_range: healthy torso heights (closed interval).
        healthy_upright: healthy also needs the torso's z-axis pointing up (False: the paper's rule).
        terminate_when_unhealthy: end the episode when unhealthy.
        ctrl_cost_weight, contact_cost_weight, healthy_reward, contact_force_range:
            reward terms above.
        reset_noise_scale: scale of the reset noise.

    Example:
        >>> from torchrl_oirl.envs.locomotion import AntEnv
        >>> env = AntEnv(num_envs=3, seed=1)
        >>> td = env.rollout(5)
        >>> td["next", "observation"].shape
        torch.Size([3, 5, 105])
    """

    needs_forward = True
    needs_contact_forces = True
    # [num_envs, 2] healthy torso heights per row (set_healthy_z_range(rows=...)); None: all rows
    # use healthy_z_range.
    _row_healthy_z: np.ndarray | None = None

    def __init__(
        self,
        *,
        num_envs: int = 1,
        seed: int | None = None,
        device=None,
        morphology: Iterable[MorphologyEdit] | MorphologyEdit | None = None,
        healthy_z_range: tuple[float, float] = (0.2, 1.0),
        healthy_upright: bool = False,
        terminate_when_unhealthy: bool = True,
        ctrl_cost_weight: float = 0.005,
        contact_cost_weight: float = 5e-4,
        contact_force_range: tuple[float, float] = (-1.0, 1.0),
        healthy_reward: float = 0.05,
        reset_noise_scale: float = 0.1,
        frame_skip: int = 5,
        max_episode_steps: int = 1000,
        **render_kwargs,
    ) -> None:
        self.healthy_z_range = check_range("healthy_z_range", healthy_z_range, lower=0.0)
        self.contact_force_range = check_range("contact_force_range", contact_force_range)
        if not isinstance(healthy_upright, bool):
            raise TypeError(f"healthy_upright must be True or False, got {healthy_upright!r}.")
        self.healthy_upright = healthy_upright
        self.terminate_when_unhealthy = bool(terminate_when_unhealthy)
        self.ctrl_cost_weight = float(ctrl_cost_weight)
        self.contact_cost_weight = float(contact_cost_weight)
        self.healthy_reward = float(healthy_reward)
        self.reset_noise_scale = _check_nonnegative("reset_noise_scale", reset_noise_scale)
        self.morphology = tuple(
            [morphology] if isinstance(morphology, MorphologyEdit) else (morphology or ())
        )
        super().__init__(
            self.build_spec(self.morphology).compile(),
            num_envs=num_envs,
            frame_skip=frame_skip,
            max_episode_steps=max_episode_steps,
            seed=seed,
            device=device,
            **render_kwargs,
        )

    # -- model ---------------------------------------------------------
    def build_spec(self, morphology: Iterable[MorphologyEdit] = ()) -> mujoco.MjSpec:
        """A fresh ``MjSpec`` of this env's world with the body edits ``morphology``:
        ant.xml, then the edits, then the task's objects (:meth:`_edit_spec`), the order the
        constructor uses, so ``set_morphology`` gives the model a constructor would build."""
        spec = apply_morphology(ant_spec(), tuple(morphology))
        self._edit_spec(spec)
        return spec

    def _edit_spec(self, spec: mujoco.MjSpec) -> None:
        """Hook for subclasses adding objects to the world (mazes, blocks)."""

    def _setup_model(self) -> None:
        m = self.model
        torso = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "torso")
        if torso < 0:
            raise ValueError("The Ant model has no body named 'torso'.")
        bodies = np.flatnonzero(m.body_rootid == torso)
        if not np.array_equal(bodies, np.arange(bodies[0], bodies[0] + len(bodies))):
            raise ValueError("The Ant's bodies must be contiguous in the model.")
        self._ant_bodies = slice(int(bodies[0]), int(bodies[-1]) + 1)
        qpos_idx, qvel_idx = [], []
        for j in range(m.njnt):
            if m.jnt_bodyid[j] in bodies:
                nq = {0: 7, 1: 4}.get(int(m.jnt_type[j]), 1)  # free, ball, slide/hinge
                nv = {0: 6, 1: 3}.get(int(m.jnt_type[j]), 1)
                qpos_idx += range(m.jnt_qposadr[j], m.jnt_qposadr[j] + nq)
                qvel_idx += range(m.jnt_dofadr[j], m.jnt_dofadr[j] + nv)
        self._ant_qpos = np.asarray(qpos_idx)
        self._ant_qvel = np.asarray(qvel_idx)
        if len(self._ant_qpos) != 15 or len(self._ant_qvel) != 14 or len(bodies) != 13:
            raise ValueError(
                "Expected the Ant's 15 qpos / 14 qvel / 13 bodies, got "
                f"{len(self._ant_qpos)} / {len(self._ant_qvel)} / {len(bodies)}: "
                "morphology transforms must not add or remove joints or bodies."
            )
        self._cfrc = np.zeros((self.num_envs, len(bodies), 6))

    def _read_derived(self, i: int, data: mujoco.MjData) -> None:
        self._cfrc[i] = data.cfrc_ext[self._ant_bodies]

    # -- task ----------------------------------------------------------
    def _observation_dim(self) -> int:
        return ANT_OBS_DIM

    def _ant_observation(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        # The observation always clips to [-1, 1] (gymnasium's layout), whatever
        # range the contact cost uses.
        forces = np.clip(self._cfrc, -1.0, 1.0).reshape(self.num_envs, -1)
        return np.concatenate(
            [qpos[:, self._ant_qpos[2:]], qvel[:, self._ant_qvel], forces], axis=1
        )

    def _make_observation(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        return self._ant_observation(qpos, qvel)

    def torso_xy(self, qpos: np.ndarray | None = None) -> np.ndarray:
        """Torso (x, y), float64 ``[num_envs, 2]``: of every env now, or at the positions ``qpos`` (``[n, nq]``)."""
        return (self._qpos if qpos is None else qpos)[:, self._ant_qpos[:2]].copy()

    def set_healthy_z_range(self, healthy_z_range: tuple[float, float], rows=None) -> None:
        """Healthy torso heights (closed) of every row (``rows=None``: the env's
        :attr:`healthy_z_range`) or of some rows (indices or a bool mask), e.g. one per body
        when rows have their own bodies (``RandomMorphology``)."""
        value = check_range("healthy_z_range", healthy_z_range, lower=0.0)
        if rows is None:
            self.healthy_z_range, self._row_healthy_z = value, None
            return
        if self._row_healthy_z is None:
            self._row_healthy_z = np.tile(np.asarray(self.healthy_z_range, dtype=np.float64), (self.num_envs, 1))
        self._row_healthy_z[np.asarray(rows)] = value

    def is_healthy(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """``[num_envs]`` bool: finite state and torso z inside ``healthy_z_range`` (or the
        row's own range, :meth:`set_healthy_z_range`), and with ``healthy_upright`` the torso not
        upside down."""
        z = qpos[:, self._ant_qpos[2]]
        finite = np.isfinite(qpos).all(axis=1) & np.isfinite(qvel).all(axis=1)
        rows = self._row_healthy_z
        low, high = self.healthy_z_range if rows is None else (rows[:, 0], rows[:, 1])
        healthy = finite & (z >= low) & (z <= high)
        if self.healthy_upright:
            healthy &= torso_up_z(qpos[:, self._ant_qpos[3:7]]) >= 0
        return healthy

    def _compute_reward(self, prev_qpos, qpos, qvel, action):
        x = self._ant_qpos[0]
        forward = (qpos[:, x] - prev_qpos[:, x]) / self.dt
        ctrl_cost = self.ctrl_cost_weight * np.square(action).sum(axis=1)
        contact = np.clip(self._cfrc, *self.contact_force_range)
        contact_cost = self.contact_cost_weight * np.square(contact).sum(axis=(1, 2))
        healthy = self.healthy_reward * self.is_healthy(qpos, qvel)
        return forward - ctrl_cost - contact_cost + healthy

    def _sample_initial_qpos_qvel(self, rng):
        s = self.reset_noise_scale
        qpos = self.model.qpos0.copy()
        qvel = np.zeros(self.model.nv)
        qpos[self._ant_qpos] += rng.uniform(-s, s, size=len(self._ant_qpos))
        qvel[self._ant_qvel] += s * rng.standard_normal(len(self._ant_qvel))
        return qpos, qvel


class _PlanarRunner(MujocoBatchEnv):
    """Shared code of HalfCheetah and Walker2d: planar bodies whose qpos[0] is x."""

    XML: str = ""
    VEL_CLIP: float | None = None

    def __init__(self, *, num_envs=1, seed=None, device=None, ctrl_cost_weight=0.005,
                 reset_noise_scale=0.1, frame_skip=5, max_episode_steps=1000,
                 **render_kwargs) -> None:
        self.ctrl_cost_weight = float(ctrl_cost_weight)
        self.reset_noise_scale = _check_nonnegative("reset_noise_scale", reset_noise_scale)
        with warnings.catch_warnings():
            # half_cheetah.xml uses the deprecated 'settotalmass' (harmless).
            warnings.filterwarnings("ignore", message=".*settotalmass.*")
            model = self.build_spec().compile()
        super().__init__(model, num_envs=num_envs, frame_skip=frame_skip,
                         max_episode_steps=max_episode_steps, seed=seed, device=device,
                         **render_kwargs)

    def build_spec(self, morphology: Iterable[MorphologyEdit] = ()) -> mujoco.MjSpec:
        """A fresh ``MjSpec`` of gymnasium's XML with the body edits ``morphology`` (edits
        written for the Ant's legs fail here with the name of the geom they miss)."""
        spec = mujoco.MjSpec.from_file(gymnasium_asset(self.XML))
        return apply_morphology(spec, tuple(morphology))

    def _observation_dim(self) -> int:
        return self.model.nq - 1 + self.model.nv

    def _make_observation(self, qpos, qvel):
        if self.VEL_CLIP is not None:
            qvel = np.clip(qvel, -self.VEL_CLIP, self.VEL_CLIP)
        return np.concatenate([qpos[:, 1:], qvel], axis=1)

    def _forward_reward(self, prev_qpos, qpos, action):
        forward = (qpos[:, 0] - prev_qpos[:, 0]) / self.dt
        return forward - self.ctrl_cost_weight * np.square(action).sum(axis=1)


class HalfCheetahEnv(_PlanarRunner):
    """gymnasium's HalfCheetah (half_cheetah.xml, frame_skip 5, dt 0.05), never terminates.

    Reward ``r = v_x − 0.005·‖a‖²`` (``v_x`` from ``qpos[0]`` before/after).
    Observation (17): ``qpos[1:]`` (8) + ``qvel`` (9), as gymnasium's v5.
    Reset: qpos0 + U(−0.1, 0.1), qvel ~ 0.1·N(0, 1) (gymnasium's v5).

    Example:
        >>> from torchrl_oirl.envs.locomotion import HalfCheetahEnv
        >>> HalfCheetahEnv(num_envs=2, seed=0).rollout(4)["next", "reward"].shape
        torch.Size([2, 4, 1])
    """

    XML = "half_cheetah.xml"

    def _compute_reward(self, prev_qpos, qpos, qvel, action):
        return self._forward_reward(prev_qpos, qpos, action)

    def _compute_terminated(self, qpos, qvel):
        return np.zeros(self.num_envs, dtype=bool)

    def _sample_initial_qpos_qvel(self, rng):
        s = self.reset_noise_scale
        qpos = self.model.qpos0 + rng.uniform(-s, s, size=self.model.nq)
        qvel = s * rng.standard_normal(self.model.nv)
        return qpos, qvel


class Walker2dEnv(_EndsWhenUnhealthy, _PlanarRunner):
    """gymnasium's Walker2d (walker2d_v5.xml, frame_skip 4, dt 0.008).

    Reward ``r = v_x − 0.005·‖a‖² + healthy_reward·healthy`` (``healthy_reward``
    defaults to 0, the paper's formula; gymnasium uses 1).
    Terminates when the torso height ``qpos[1]`` leaves ``healthy_z_range``
    (0.8, 2.0) or the torso angle ``qpos[2]`` leaves ``healthy_angle_range``
    (−1, 1), both closed (i.e. terminate when z < 0.8, z > 2 or |θ| > 1).
    Observation (17): ``qpos[1:]`` (8) + ``clip(qvel, −10, 10)`` (9), as gymnasium's v5.
    Reset: qpos0 + U(−5e-3, 5e-3), qvel ~ U(−5e-3, 5e-3) (gymnasium's v5).

    Example:
        >>> from torchrl_oirl.envs.locomotion import Walker2dEnv
        >>> Walker2dEnv(num_envs=2, seed=0).observation_spec["observation"].shape
        torch.Size([2, 17])
    """

    XML = "walker2d_v5.xml"
    VEL_CLIP = 10.0

    def __init__(self, *, healthy_z_range=(0.8, 2.0), healthy_angle_range=(-1.0, 1.0),
                 healthy_reward: float = 0.0, terminate_when_unhealthy: bool = True,
                 reset_noise_scale: float = 5e-3, frame_skip: int = 4, **kwargs) -> None:
        self.healthy_z_range = check_range("healthy_z_range", healthy_z_range, lower=0.0)
        self.healthy_angle_range = check_range("healthy_angle_range", healthy_angle_range)
        self.healthy_reward = float(healthy_reward)
        self.terminate_when_unhealthy = bool(terminate_when_unhealthy)
        super().__init__(reset_noise_scale=reset_noise_scale, frame_skip=frame_skip, **kwargs)

    def is_healthy(self, qpos, qvel):
        z, angle = qpos[:, 1], qpos[:, 2]
        (zl, zh), (al, ah) = self.healthy_z_range, self.healthy_angle_range
        finite = np.isfinite(qpos).all(axis=1) & np.isfinite(qvel).all(axis=1)
        return finite & (z >= zl) & (z <= zh) & (angle >= al) & (angle <= ah)

    def _compute_reward(self, prev_qpos, qpos, qvel, action):
        healthy = self.healthy_reward * self.is_healthy(qpos, qvel)
        return self._forward_reward(prev_qpos, qpos, action) + healthy

    def _sample_initial_qpos_qvel(self, rng):
        s = self.reset_noise_scale
        qpos = self.model.qpos0 + rng.uniform(-s, s, size=self.model.nq)
        qvel = rng.uniform(-s, s, size=self.model.nv)
        return qpos, qvel
