"""A vectorised, exactly restorable TorchRL env over one MuJoCo model.

:class:`MujocoBatchEnv` simulates ``num_envs`` copies of one compiled
``mujoco.MjModel`` in a single process (one ``MjData`` each). It is the base of
every MuJoCo task in this library (Ant and its morphologies, HalfCheetah,
Walker2d, Ant-Maze, Ant-Push).

Stepping (``stepper=``): by default one ``mujoco.batch.Batch.step`` call advances all
rows in C, on ``sim_threads`` threads, directly on the ``"sim_state"`` rows (the
Batch's state *is* ``mjSTATE_INTEGRATION``); ``stepper="loop"`` is the Python loop of
``mj_step`` over the rows' ``MjData``. Both give bit-identical results. (``mujoco.rollout``
does not fit: its states exclude the solver warm start, so neither ``"sim_state"`` nor
bit-exact continuation could be kept.) Derived quantities that observations need
(``needs_forward``, e.g. the Ant's contact forces, which ``Batch`` cannot compute) are
recomputed per row in its ``MjData``, as the loop does.

State contract (other components rely on these exact names):

* ``"sim_state"``: float64 ``[num_envs, D]``, the MuJoCo integration state
  ``mj_getState(model, data, mjSTATE_INTEGRATION)`` (time, qpos, qvel, act,
  actuator history, solver warm start, ctrl, applied forces, mocap, userdata,
  plugin state), read after every step and reset: at the root after
  ``reset()``, under ``"next"`` after ``step()``.
* ``"step_count"``: int64 ``[num_envs, 1]``, steps since the episode began;
  episodes truncate when it reaches ``max_episode_steps``.
* ``env.state_keys == ("sim_state", "step_count")``; both keys are in the
  observation spec *and* the state spec, so ``TransformedEnv`` carries them.
* ``env.reset(td, set_state=True)`` with both keys in ``td`` puts every env (or
  the ones selected by ``td["_reset"]``) back into that state
  (``mj_setState`` + ``mj_forward``) and restores its step counter. The next
  ``step`` with the same action then reproduces the original transition
  bit for bit (observation, reward, done flags, sim_state).

Why this is exact: the integration state holds everything ``mj_step`` reads
that is not recomputed from scratch, solver warm start included (restoring
only qpos/qvel is *not* exact: the solver warm start differs). Observations
and rewards are computed only from the state and from quantities that
``mj_forward`` recomputes from it, never from values cached by an earlier step.

Example:
    >>> from torchrl_oirl.envs import make_env
    >>> env = make_env("Ant", num_envs=2, seed=0)
    >>> td = env.reset()
    >>> snapshot = td.select(*env.state_keys).clone()
    >>> action = env.action_spec.rand()
    >>> first = env.step(td.clone().set("action", action))["next"]
    >>> _ = env.reset(snapshot, set_state=True)
    >>> again = env.step(snapshot.clone().set("action", action))["next"]
    >>> bool((first["observation"] == again["observation"]).all())
    True
"""
from __future__ import annotations

import abc
from collections.abc import Sequence

import mujoco
import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Bounded, Composite, Unbounded
from torchrl.envs import EnvBase

try:  # many simulations stepped in C on a thread pool (in mujoco 4.1.0)
    from mujoco import batch as _mj_batch
except ImportError:  # pragma: no cover - older mujoco
    _mj_batch = None

__all__ = ["MujocoBatchEnv", "RenderingUnavailableError", "STATE_SIGNATURE", "STEPPERS"]

#: Ways :class:`MujocoBatchEnv` can advance its rows (the ``stepper`` argument).
STEPPERS = ("batch", "loop")

#: The MuJoCo state signature behind ``"sim_state"``.
STATE_SIGNATURE = mujoco.mjtState.mjSTATE_INTEGRATION


class RenderingUnavailableError(RuntimeError):
    """No OpenGL context (EGL, OSMesa or GLFW) could be created for rendering."""


# First failure to create a GL context in this process (see MujocoBatchEnv.render).
_GL_FAILURE: str | None = None


_SIZE_FIELDS: tuple[str, ...] = ()


def _layout(model: mujoco.MjModel) -> tuple[int, ...]:
    """Every size of ``model`` (``nq``, ``nbody``, ``nbuffer``, ...): equal layouts have
    interchangeable ``MjData``."""
    global _SIZE_FIELDS
    if not _SIZE_FIELDS:
        _SIZE_FIELDS = tuple(n for n in dir(model) if n.startswith("n") and isinstance(getattr(model, n), int))
    return tuple(getattr(model, n) for n in _SIZE_FIELDS)


def _incompatibility(reference: mujoco.MjModel, model: mujoco.MjModel) -> str:
    """Why ``model`` cannot stand in for ``reference`` in some rows ('' if it can)."""
    if model is reference:
        return ""
    if _layout(model) != _layout(reference):
        diff = [n for n, a, b in zip(_SIZE_FIELDS, _layout(reference), _layout(model)) if a != b]
        return f"its sizes differ ({', '.join(diff[:6])})"
    # qpos0 may differ: a row starts from its own body's qpos0 (a longer-legged body starts higher)
    for name in ("body_parentid", "jnt_type", "jnt_qposadr", "jnt_dofadr", "actuator_trnid",
                 "actuator_ctrlrange", "actuator_ctrllimited"):
        if not np.array_equal(getattr(model, name), getattr(reference, name)):
            return f"its {name} differs"
    if model.opt.timestep != reference.opt.timestep:
        return f"its timestep differs ({model.opt.timestep} vs {reference.opt.timestep})"
    return ""


def _check_stepper(stepper: str | None, sim_threads: int) -> str:
    """The validated ``stepper`` (``None``: ``"batch"`` where mujoco has it, else ``"loop"``)."""
    if stepper is None:
        stepper = "loop" if _mj_batch is None else "batch"
    if stepper not in STEPPERS:
        raise ValueError(f"stepper must be one of {STEPPERS}, got {stepper!r}.")
    if stepper == "batch" and _mj_batch is None:
        raise ValueError(
            f"stepper='batch' needs mujoco.batch, which the installed mujoco {mujoco.__version__} "
            "lacks (4.1.0 has it): upgrade mujoco or pass stepper='loop'."
        )
    if not isinstance(sim_threads, int) or isinstance(sim_threads, bool) or sim_threads < 0:
        raise ValueError(f"sim_threads must be an integer >= 0 (0: one per CPU), got {sim_threads!r}.")
    if stepper == "loop" and sim_threads != 1:
        raise ValueError(f"sim_threads={sim_threads} needs stepper='batch' (the loop stepper runs on one thread).")
    return stepper


def _state_offset(model: mujoco.MjModel, component: mujoco.mjtState) -> int:
    # mj_getState writes the components in increasing bit order, so a
    # component starts after all lower-bit components of the signature.
    lower = int(STATE_SIGNATURE) & (int(component) - 1)
    return mujoco.mj_stateSize(model, lower)


class MujocoBatchEnv(EnvBase):
    """Base class: ``num_envs`` copies of one MuJoCo model, stepped in one process.

    Subclasses describe the task with a few vectorised NumPy hooks:
    :meth:`_observation_dim`, :meth:`_make_observation`,
    :meth:`_compute_reward`, :meth:`_compute_terminated` and optionally
    :meth:`_sample_initial_qpos_qvel`, :meth:`_read_derived`,
    :meth:`_setup_model`. ``qpos``/``qvel`` given to the hooks are float64
    views ``[num_envs, nq]``/``[num_envs, nv]`` into the current sim state.

    Args:
        model: the compiled model, shared by all envs (never modified; :meth:`set_model`
            swaps it, for all rows or for some, and :meth:`set_morphology` recompiles it
            from :meth:`build_spec` with body edits: what the morphology transforms use).
        num_envs: batch size; the env's ``batch_size`` is ``[num_envs]``.
        frame_skip: ``mj_step`` substeps per env step.
        max_episode_steps: truncation horizon (``step_count`` reaching it sets
            ``truncated``).
        seed: seed of the NumPy generator that draws reset noise.
        device: torch device of the returned tensors (simulation is on CPU).
        render_height, render_width: default size of :meth:`render` images.
        camera: default camera name or id for :meth:`render` (``-1`` is the
            free camera; a missing name falls back to it).
        stepper: how the rows are advanced. ``"batch"`` (default where the installed
            mujoco has ``mujoco.batch``, as 4.1.0 does): one ``mujoco.batch.Batch.step`` call
            runs every row's ``frame_skip`` substeps in C, on ``sim_threads`` threads,
            straight on the ``"sim_state"`` rows. ``"loop"``: a Python loop of
            ``mj_step`` over one ``MjData`` per row. Both give bit-identical
            observations, rewards and states (``test/test_stepper_equivalence.py``).
        sim_threads: threads of the ``"batch"`` stepper, the caller's included
            (``0``: one per CPU). Keep 1 when several env processes share the CPUs.

    Keys: ``"observation"`` float32 ``[num_envs, obs_dim]``, ``"action"``
    float32 bounded by the actuators' ``ctrlrange``, ``"reward"`` float32,
    ``"done"``/``"terminated"``/``"truncated"`` bool ``[num_envs, 1]``,
    ``"step_count"`` int64 ``[num_envs, 1]``, ``"sim_state"`` float64
    ``[num_envs, D]``. The action is written to ``ctrl`` unchanged; MuJoCo
    clamps it to ``ctrlrange`` while the task's control cost sees it as given.

    Example:
        >>> from torchrl_oirl.envs.locomotion import AntEnv
        >>> env = AntEnv(num_envs=4, seed=0)
        >>> env.rollout(3).batch_size
        torch.Size([4, 3])
    """

    #: Names of the entries that fully describe the state of each env.
    state_keys = ("sim_state", "step_count")
    _supports_set_state = True
    # frame_skip is done by mj_step(nstep=...); stops EnvBase from adding a FrameSkipTransform.
    _has_frame_skip = True
    metadata = {"render_modes": ["rgb_array"]}

    #: Run ``mj_forward`` after every step so derived quantities (``xpos``,
    #: contacts, ...) match the new state. Needed when observations read them.
    needs_forward: bool = False
    #: Also run ``mj_rnePostConstraint`` (fills ``cfrc_ext``, which plain
    #: ``mj_step``/``mj_forward`` leave at zero).
    needs_contact_forces: bool = False
    #: Body edits the model was built with (:meth:`build_spec`, :meth:`set_morphology`).
    morphology: tuple = ()
    # Callables run at the start of every reset (add_reset_hook).
    _reset_hooks: tuple = ()

    def __init__(
        self,
        model: mujoco.MjModel,
        *,
        num_envs: int = 1,
        frame_skip: int = 1,
        max_episode_steps: int = 1000,
        seed: int | None = None,
        device: str | torch.device | None = "cpu",
        render_height: int = 240,
        render_width: int = 320,
        camera: str | int = "track",
        stepper: str | None = None,
        sim_threads: int = 1,
    ) -> None:
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}.")
        if not isinstance(frame_skip, int) or frame_skip < 1:
            raise ValueError(f"frame_skip must be a positive integer, got {frame_skip!r}.")
        if not isinstance(max_episode_steps, int) or max_episode_steps < 1:
            raise ValueError(
                f"max_episode_steps must be a positive integer, got {max_episode_steps!r}."
            )
        self.stepper = _check_stepper(stepper, sim_threads)
        self.sim_threads = sim_threads
        super().__init__(device=device if device is not None else "cpu",
                         batch_size=torch.Size([num_envs]))
        self.num_envs = num_envs
        self.frame_skip = frame_skip
        self.max_episode_steps = max_episode_steps
        self.render_height = int(render_height)
        self.render_width = int(render_width)
        self.camera = camera
        self._rng = np.random.default_rng(seed)
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        self._install_model(model, [mujoco.MjData(model) for _ in range(num_envs)])

    def _install_model(self, model: mujoco.MjModel, datas: list[mujoco.MjData]) -> None:
        """Make ``model`` the model of every row (``datas``: one fresh or reset MjData each),
        then rebuild what depends on it: state buffers, task indices, specs, initial state."""
        num_envs = self.num_envs
        self.model = model
        self._datas = datas
        # The model each row simulates: `model` for all, until set_model(model, rows=...).
        self._models = [model] * num_envs
        self._state_dim = mujoco.mj_stateSize(model, STATE_SIGNATURE)
        self._make_state_buffers(np.zeros((num_envs, self._state_dim), dtype=np.float64))
        self._step_count = np.zeros(num_envs, dtype=np.int64)
        self._setup_model()
        self._make_specs()
        # A valid initial state before the first reset (e.g. for render()).
        for i in range(num_envs):
            self._sync(i)
        self._obs = self._make_observation(self._qpos, self._qvel)

    def _make_state_buffers(self, state: np.ndarray) -> None:
        """Hold ``state`` (``[num_envs, D]``) as the current state, with its qpos/qvel/ctrl views.

        With the batch stepper the buffer *is* the ``Batch``'s state rows, which it steps in
        place; ``_state`` is then only ever written in place, never rebound.
        """
        model = self.model
        if self.stepper == "batch":
            self._batch = _mj_batch.Batch(model, self.num_envs, self.sim_threads)
            self._sync_batch_models()
            self._batch.state[:] = state
            state = self._batch.state
        else:
            self._batch = None
        self._state = state
        qpos_at = _state_offset(model, mujoco.mjtState.mjSTATE_QPOS)
        qvel_at = _state_offset(model, mujoco.mjtState.mjSTATE_QVEL)
        ctrl_at = _state_offset(model, mujoco.mjtState.mjSTATE_CTRL)
        self._qpos = state[:, qpos_at : qpos_at + model.nq]
        self._qvel = state[:, qvel_at : qvel_at + model.nv]
        self._ctrl = state[:, ctrl_at : ctrl_at + model.nu]
        # The MjData lag the state rows after a batch step that skipped mj_forward.
        self._datas_stale = False

    def _sync_batch_models(self) -> None:
        """Tell the batch which model each row simulates (set_model(rows=...))."""
        if self._batch is None:
            return
        models = getattr(self, "_models", None)
        if models is None or all(m is self.model for m in models):
            self._batch.set_models(None)
        else:
            self._batch.set_models(list(models))

    def __getstate__(self) -> dict:
        # A mujoco.batch.Batch does not pickle, and the qpos/qvel/ctrl views would come
        # back as copies: drop them and rebuild them from a copy of the state.
        state = super().__getstate__()
        for key in ("_batch", "_qpos", "_qvel", "_ctrl"):
            state.pop(key, None)
        state["_state"] = np.array(self._state)
        return state

    def __setstate__(self, state: dict) -> None:
        super().__setstate__(state)
        self._make_state_buffers(state["_state"])
        self._datas_stale = True  # the MjData came back as pickled; reload them on use

    # ------------------------------------------------------------------
    # Task hooks
    # ------------------------------------------------------------------
    def _setup_model(self) -> None:
        """Precompute model indices the task needs (called once, before specs)."""

    @abc.abstractmethod
    def _observation_dim(self) -> int:
        """Size of ``"observation"``."""

    @abc.abstractmethod
    def _make_observation(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """``[num_envs, obs_dim]`` observation of the current state."""

    @abc.abstractmethod
    def _compute_reward(
        self, prev_qpos: np.ndarray, qpos: np.ndarray, qvel: np.ndarray, action: np.ndarray
    ) -> np.ndarray:
        """``[num_envs]`` reward of the transition ``prev_qpos -> qpos`` under ``action``."""

    @abc.abstractmethod
    def _compute_terminated(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """``[num_envs]`` bool, True where the new state ends the episode."""

    def _sample_initial_qpos_qvel(
        self, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """Initial ``(qpos, qvel)`` of one env; default: the model's ``qpos0``, zero velocity."""
        return self.model.qpos0.copy(), np.zeros(self.model.nv)

    def _read_derived(self, i: int, data: mujoco.MjData) -> None:
        """Copy derived quantities of env ``i`` (e.g. contact forces) into buffers."""

    # ------------------------------------------------------------------
    # Specs
    # ------------------------------------------------------------------
    @property
    def obs_dim(self) -> int:
        return self._observation_dim()

    @property
    def state_dim(self) -> int:
        """Size ``D`` of ``"sim_state"``."""
        return self._state_dim

    @property
    def dt(self) -> float:
        """Simulated seconds per env step."""
        return self.model.opt.timestep * self.frame_skip

    @property
    def datas(self) -> Sequence[mujoco.MjData]:
        """The per-env ``MjData`` at the current state (read them; write state only through
        reset). With the batch stepper they are brought up to date (``mj_forward``) here."""
        self._refresh_datas()
        return tuple(self._datas)

    def _refresh_datas(self) -> None:
        """Load the current state rows into the MjData if a batch step left them behind."""
        if not self._datas_stale:
            return
        for i, (model, data) in enumerate(zip(self._models, self._datas)):
            mujoco.mj_setState(model, data, self._state[i], STATE_SIGNATURE)
            mujoco.mj_forward(model, data)
        self._datas_stale = False

    def _state_specs(self) -> dict:
        n = self.num_envs
        return {
            "sim_state": Unbounded(
                shape=(n, self._state_dim), dtype=torch.float64, device=self.device
            ),
            "step_count": Bounded(
                low=0, high=self.max_episode_steps, shape=(n, 1),
                dtype=torch.int64, device=self.device,
            ),
        }

    def _make_specs(self) -> None:
        n = self.num_envs
        self.observation_spec = Composite(
            observation=Unbounded(
                shape=(n, self._observation_dim()), dtype=torch.float32, device=self.device
            ),
            **self._state_specs(),
            shape=(n,),
            device=self.device,
        )
        self.state_spec = Composite(**self._state_specs(), shape=(n,), device=self.device)
        lo, hi = self.model.actuator_ctrlrange.T.astype(np.float32)
        limited = self.model.actuator_ctrllimited.astype(bool)
        if not limited.all():
            raise ValueError(
                "Every actuator needs a ctrlrange to bound the action spec; "
                f"unlimited actuators: {np.flatnonzero(~limited).tolist()}."
            )
        self.action_spec = Bounded(
            low=torch.as_tensor(lo).expand(n, -1).clone(),
            high=torch.as_tensor(hi).expand(n, -1).clone(),
            shape=(n, self.model.nu),
            dtype=torch.float32,
            device=self.device,
        )
        self.reward_spec = Unbounded(shape=(n, 1), dtype=torch.float32, device=self.device)
        self.full_done_spec = Composite(
            done=Binary(n=1, shape=(n, 1), dtype=torch.bool, device=self.device),
            terminated=Binary(n=1, shape=(n, 1), dtype=torch.bool, device=self.device),
            truncated=Binary(n=1, shape=(n, 1), dtype=torch.bool, device=self.device),
            shape=(n,),
            device=self.device,
        )

    # ------------------------------------------------------------------
    # Model swapping (morphology transforms)
    # ------------------------------------------------------------------
    @property
    def models(self) -> Sequence[mujoco.MjModel]:
        """The model each row simulates: :attr:`model` everywhere unless
        ``set_model(model, rows=...)`` gave some rows their own body."""
        return tuple(self._models)

    def build_spec(self, morphology: Sequence = ()) -> mujoco.MjSpec:
        """A fresh, editable ``MjSpec`` of this env's world with the body edits ``morphology``.

        Subclasses that are built from an ``MjSpec`` override it (``AntEnv``, ``AntMazeEnv``,
        ``HalfCheetahEnv``, ...); it is what :meth:`set_morphology` and the morphology
        transforms recompile.
        """
        raise NotImplementedError(
            f"{type(self).__name__} was built from a compiled model and cannot rebuild its MjSpec, "
            "so its body cannot be edited. Override build_spec(morphology) to return a fresh "
            "mujoco.MjSpec of the env's world with the edits applied (see AntEnv.build_spec)."
        )

    def set_morphology(self, morphology: Sequence, rows=None) -> mujoco.MjModel:
        """Recompile the world with the body edits ``morphology`` (replacing the current ones,
        not added to them) and :meth:`set_model` it; returns the compiled model."""
        morphology = tuple(morphology)
        model = self.build_spec(morphology).compile()
        self.set_model(model, rows)
        if rows is None:
            self.morphology = morphology
        return model

    def set_model(self, model: mujoco.MjModel, rows=None) -> None:
        """Swap the compiled model, of every row (``rows=None``) or of some rows.

        ``rows=None``: ``model`` becomes :attr:`model`; the per-env ``MjData``, state buffers,
        task indices (:meth:`_setup_model`) and specs are rebuilt, every row is put at the
        model's ``qpos0`` with ``step_count`` 0 (reset before stepping). A ``TransformedEnv``
        holding this env must drop its cached specs (``empty_cache()``) if they change.

        ``rows`` (indices or a bool mask): only those rows simulate ``model`` from now on,
        keeping their current state until their next reset or restore. ``model`` must have the
        layout of :attr:`model` (same sizes, tree, timestep and actuator ranges: an
        edit of geometry, masses or start pose), which the specs and the task's indices come from; the
        rows' ``MjData`` are reused (same sizes, the same results as fresh ones). A row resets to its own
        model's ``qpos0`` (plus the env's reset noise).
        """
        if not isinstance(model, mujoco.MjModel):
            raise TypeError(f"model must be a compiled mujoco.MjModel, got {type(model).__name__}.")
        if rows is None:
            if _layout(model) == _layout(self.model):
                datas = self._datas  # same sizes: reuse the MjData (building one per row is costly)
                for data in datas:
                    mujoco.mj_resetData(model, data)
            else:
                datas = [mujoco.MjData(model) for _ in range(self.num_envs)]
            for renderer in self._renderers.values():  # they hold the old model
                renderer.close()
            self._renderers.clear()
            self._install_model(model, datas)
            return
        problem = _incompatibility(self.model, model)
        if problem:
            raise ValueError(
                f"set_model(model, rows=...) needs a model with the layout of env.model, but {problem}. "
                "A row may only change the body's geometry, masses or start pose; to change the structure, swap "
                "the model of every row with set_model(model)."
            )
        rows = np.asarray(rows).reshape(-1)
        if rows.dtype == bool:
            if rows.shape != (self.num_envs,):
                raise ValueError(f"a rows mask must have {self.num_envs} entries, got {rows.shape[0]}.")
            rows = np.flatnonzero(rows)
        if rows.size and (rows.dtype.kind not in "iu" or rows.min() < 0 or rows.max() >= self.num_envs):
            raise ValueError(f"rows must be indices in [0, {self.num_envs}) or a bool mask, got {rows.tolist()}.")
        for i in rows.tolist():
            self._models[i] = model
        self._sync_batch_models()

    def add_reset_hook(self, hook) -> None:
        """Run ``hook(env, tensordict, mask, set_state=..., rng=...)`` at the start of every reset.

        ``mask`` (bool ``[num_envs]``) marks the rows about to be reset (``set_state=False``)
        or restored from ``tensordict`` (``set_state=True``); ``rng`` is the env's seeded
        generator. It is how a transform that gives rows their own body
        (``RandomMorphology``) swaps their models: ``Transform._reset_env_preprocess`` is not
        told whether a reset restores a state.
        """
        self._reset_hooks = (*self._reset_hooks, hook)

    # ------------------------------------------------------------------
    # Simulation
    # ------------------------------------------------------------------
    def _sync(self, i: int) -> None:
        """Recompute derived quantities of env ``i`` and read back its state."""
        data, model = self._datas[i], self._models[i]
        mujoco.mj_forward(model, data)
        if self.needs_contact_forces:
            mujoco.mj_rnePostConstraint(model, data)
        mujoco.mj_getState(model, data, self._state[i], STATE_SIGNATURE)
        self._read_derived(i, data)

    def _output(self, reward=None, terminated=None, truncated=None) -> TensorDict:
        """The current observation, state and flags as a fresh TensorDict (no aliasing)."""
        n = self.num_envs
        if terminated is None:
            terminated = np.zeros(n, dtype=bool)
            truncated = np.zeros(n, dtype=bool)
        from_numpy = torch.from_numpy
        out = {
            "observation": from_numpy(self._obs.astype(np.float32)),
            "sim_state": from_numpy(self._state.copy()),
            "step_count": from_numpy(self._step_count.reshape(n, 1).copy()),
            "terminated": from_numpy(terminated.reshape(n, 1)),
            "truncated": from_numpy(truncated.reshape(n, 1)),
            "done": from_numpy((terminated | truncated).reshape(n, 1)),
        }
        if reward is not None:
            out["reward"] = from_numpy(reward.astype(np.float32).reshape(n, 1))
        if self.device.type != "cpu":
            return TensorDict(out, batch_size=self.batch_size).to(self.device)
        # Shapes and dtypes are right by construction: skip the checks.
        return TensorDict._new_unsafe(out, batch_size=self.batch_size, device=self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action").detach()
        if action.shape != (self.num_envs, self.model.nu):
            raise ValueError(
                f"action must have shape {(self.num_envs, self.model.nu)}, "
                f"got {tuple(action.shape)}."
            )
        action = action.to("cpu", torch.float64).numpy()
        prev_qpos = self._qpos.copy()
        if self._batch is not None:
            self._step_batch(action)
        else:
            self._step_loop(action)
        self._step_count += 1
        reward = self._compute_reward(prev_qpos, self._qpos, self._qvel, action)
        terminated = np.asarray(self._compute_terminated(self._qpos, self._qvel), dtype=bool)
        truncated = self._step_count >= self.max_episode_steps
        self._obs = self._make_observation(self._qpos, self._qvel)
        return self._output(reward, terminated, truncated)

    def _step_loop(self, action: np.ndarray) -> None:
        state, nstep = self._state, self.frame_skip
        forward, rne = self.needs_forward, self.needs_contact_forces
        read_derived = self._read_derived
        for i, (model, data) in enumerate(zip(self._models, self._datas)):
            data.ctrl[:] = action[i]
            mujoco.mj_step(model, data, nstep)
            if forward:
                # mj_step leaves derived quantities of an intermediate stage;
                # recompute them from the new state (does not alter the state).
                mujoco.mj_forward(model, data)
                if rne:
                    mujoco.mj_rnePostConstraint(model, data)
                read_derived(i, data)
            mujoco.mj_getState(model, data, state[i], STATE_SIGNATURE)

    def _step_batch(self, action: np.ndarray) -> None:
        # ctrl is part of the state rows: writing it there is data.ctrl[:] = action.
        self._ctrl[:] = action
        # The same mj_step calls as the loop, on the state rows in place (bit-identical).
        self._batch.step(nstep=self.frame_skip)
        if not self.needs_forward:
            self._datas_stale = True
            return
        # Derived quantities at the new state: the Batch cannot run mj_rnePostConstraint
        # (cfrc_ext), so recompute them in the rows' own MjData, as the loop does.
        for i, (model, data) in enumerate(zip(self._models, self._datas)):
            mujoco.mj_setState(model, data, self._state[i], STATE_SIGNATURE)
            self._sync(i)
        self._datas_stale = False

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        set_state = bool(kwargs.get("set_state", False))
        mask = np.ones(self.num_envs, dtype=bool)
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(self.num_envs).cpu().numpy().astype(bool)
        for hook in self._reset_hooks:
            hook(self, tensordict, mask, set_state=set_state, rng=self._rng)
        if set_state:
            self._restore(tensordict, mask)
        else:
            for i in np.flatnonzero(mask):
                data = self._datas[i]
                mujoco.mj_resetData(self._models[i], data)
                qpos, qvel = self._sample_initial_qpos_qvel(self._rng)
                if self._models[i] is not self.model:  # a row with its own body starts from its own qpos0
                    qpos = qpos + (self._models[i].qpos0 - self.model.qpos0)
                data.qpos[:] = qpos
                data.qvel[:] = qvel
                self._sync(i)
            self._step_count[mask] = 0
        self._obs = self._make_observation(self._qpos, self._qvel)
        return self._output()

    def _restore(self, tensordict: TensorDictBase | None, mask: np.ndarray) -> None:
        if tensordict is None:
            raise ValueError(
                "reset(set_state=True) needs a tensordict holding 'sim_state' and 'step_count'."
            )
        missing = [k for k in self.state_keys if k not in tensordict.keys()]
        if missing:
            raise KeyError(
                f"reset(set_state=True) needs {self.state_keys} in the tensordict; "
                f"missing: {missing}."
            )
        sim_state = tensordict.get("sim_state")
        step_count = tensordict.get("step_count")
        if sim_state.dtype != torch.float64:
            raise TypeError(
                f"'sim_state' must be float64 to restore exactly, got {sim_state.dtype}."
            )
        if sim_state.shape != (self.num_envs, self._state_dim):
            raise ValueError(
                f"'sim_state' must have shape {(self.num_envs, self._state_dim)}, "
                f"got {tuple(sim_state.shape)}."
            )
        sim_state = sim_state.detach().cpu().numpy()
        step_count = step_count.detach().reshape(self.num_envs).cpu().numpy().astype(np.int64)
        if (step_count[mask] < 0).any():
            raise ValueError(f"'step_count' must be >= 0, got {step_count[mask].tolist()}.")
        if self._batch is not None and not self.needs_forward:
            # Observations read only the state rows and the batch steps from them: copy the
            # rows in, no MjData round trip (what the lookahead does at every level).
            self._state[mask] = sim_state[mask]
            self._datas_stale = True
        else:
            for i in np.flatnonzero(mask):
                mujoco.mj_setState(self._models[i], self._datas[i], sim_state[i], STATE_SIGNATURE)
                self._sync(i)
        self._step_count[mask] = step_count[mask]

    def _set_seed(self, seed: int | None) -> None:
        if seed is not None:
            self._rng = np.random.default_rng(seed)

    def rng_state(self) -> dict:
        """State of the reset-noise generator (NumPy's ``bit_generator.state``: a dict of ints
        and strings), so a checkpoint can resume the exact sequence of initial states."""
        return self._rng.bit_generator.state

    def set_rng_state(self, state: dict) -> None:
        """Restore a state from :meth:`rng_state`: the next resets draw what they would have."""
        self._rng.bit_generator.state = state

    # ------------------------------------------------------------------
    # Rendering
    # ------------------------------------------------------------------
    def _camera_id(self, camera: str | int | None) -> int:
        camera = self.camera if camera is None else camera
        if isinstance(camera, str):
            return mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        return int(camera)

    def render(
        self,
        camera: str | int | None = None,
        height: int | None = None,
        width: int | None = None,
    ) -> torch.Tensor:
        """RGB images of every env, uint8 ``[num_envs, H, W, 3]``.

        Raises:
            RenderingUnavailableError: no OpenGL context can be created (set
                ``MUJOCO_GL=egl`` or ``osmesa`` before ``mujoco`` is imported on
                a headless machine).
        """
        global _GL_FAILURE
        size = (int(height or self.render_height), int(width or self.render_width))
        renderer = self._renderers.get(size)
        if renderer is None:
            if _GL_FAILURE is not None:
                # A second attempt after a failed GL context aborts the process
                # (mujoco 4), so fail fast with the first error.
                raise RenderingUnavailableError(_GL_FAILURE)
            try:
                renderer = mujoco.Renderer(self.model, height=size[0], width=size[1])
            except Exception as err:  # GL backends fail with many exception types
                _GL_FAILURE = (
                    f"Cannot create a MuJoCo OpenGL context ({type(err).__name__}: {err}). "
                    "On a headless machine set MUJOCO_GL=egl (or osmesa) before mujoco "
                    "is imported."
                )
                raise RenderingUnavailableError(_GL_FAILURE) from err
            self._renderers[size] = renderer
        cam = self._camera_id(camera)
        self._refresh_datas()
        frames = np.empty((self.num_envs, *size, 3), dtype=np.uint8)
        for i, (model, data) in enumerate(zip(self._models, self._datas)):
            # Derived positions may lag the state (mj_step); refresh them.
            mujoco.mj_forward(model, data)
            if model is not self.model and hasattr(renderer, "_model"):
                # A row with its own body (set_model(rows=...)): draw its geometry. Its
                # assets are the env model's (checked by set_model), so the GL context fits.
                renderer._model = model
            try:
                renderer.update_scene(data, camera=cam)
            finally:
                if hasattr(renderer, "_model"):
                    renderer._model = self.model
            frames[i] = renderer.render()
        frames = torch.from_numpy(frames)
        return frames if self.device.type == "cpu" else frames.to(self.device)

    def close(self, *, raise_if_closed: bool = True) -> None:
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()
        super().close(raise_if_closed=raise_if_closed)
