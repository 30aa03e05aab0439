"""Body edits: change the Ant's body through ``mujoco.MjSpec`` before compiling.

A :class:`MorphologyEdit` is a callable that edits an ``MjSpec`` in place (not a
TorchRL transform: to change the body of an env in a TorchRL pipeline, append
:class:`~torchrl_oirl.envs.morphology_transforms.MorphologyTransform`,
:class:`~torchrl_oirl.envs.morphology_transforms.BigAnt` or
:class:`~torchrl_oirl.envs.morphology_transforms.AmputatedAnt`, which apply these edits).
A list of edits is applied in order (:func:`apply_morphology`), so they compose:
``[ScaleLowerLegs(2.0), ShortenLeg("right_back", 0.5)]`` doubles every lower leg and
then halves the right-back one again. Masses and inertias follow from the geoms'
density (gymnasium's ant.xml uses ``inertiafromgeom``), MuJoCo recomputes them on
compile.

The paper's transfer bodies ("Transfer Environments for MuJoCo", shapechanger):

* :data:`BIG_ANT` = ``[ScaleLowerLegs(2.0)]``: the four ankle capsules'
  ``fromto`` ``0.4 0.4`` → ``0.8 0.8``; hips and thighs unchanged, no new joints.
* :data:`AMPUTATED_ANT` = ``[ShortenLeg("right_back", 0.25)]``: only the right-back
  ankle (``fourth_ankle_geom``) ``0.4`` → ``0.1``.

:data:`ANT_BODIES` pairs each with the healthy torso heights shapechanger uses for it;
the registered envs (``make_env("BigAnt")``, ``"AmputatedAntMaze"``, ...) and the
TorchRL transforms both read it, so they cannot drift apart.

Random bodies (:class:`BodyDistribution`, :class:`LowerLegDistribution`) describe a
body by a few numbers (``params``) and turn them into edits; ``RandomMorphology``
samples them at every reset.

Leg names follow the bodies of gymnasium's ant.xml (``<name>_leg``), which are not
consistent with the direction the Ant is rewarded for (+x):

============  ==================  =================  ===================  ===============
leg           body                hip / ankle joint  ankle geom           hip position
============  ==================  =================  ===================  ===============
front_left    ``front_left_leg``  hip_1 / ankle_1    ``left_ankle_geom``  (+0.2, +0.2)
front_right   ``front_right_leg`` hip_2 / ankle_2    ``right_ankle_geom`` (−0.2, +0.2)
back          ``back_leg``        hip_3 / ankle_3    ``third_ankle_geom`` (−0.2, −0.2)
right_back    ``right_back_leg``  hip_4 / ankle_4    ``fourth_ankle_geom`` (+0.2, −0.2)
============  ==================  =================  ===================  ===============

So the leg called "right_back" (the one shapechanger amputates, driven by the first
two actuators, hip_4/ankle_4) sits at +x, −y: front-right relative to the +x
heading. We keep the XML's names so they match the paper's and shapechanger's.
Legs may also be given by number 1-4 (the suffix of their joints).

Example:
    >>> import mujoco
    >>> from torchrl_oirl.envs.locomotion import ant_spec
    >>> from torchrl_oirl.envs.morphology import ScaleLowerLegs, ShortenLeg, apply_morphology
    >>> spec = apply_morphology(ant_spec(), [ScaleLowerLegs(2.0), ShortenLeg("right_back", 0.5)])
    >>> model = spec.compile()
    >>> gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "fourth_ankle_geom")
    >>> round(float(2 * model.geom_size[gid, 1]), 4)  # capsule length: 0.4*sqrt(2)*2*0.5
    0.5657
"""
from __future__ import annotations

import abc
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

__all__ = [
    "LEGS",
    "MorphologyEdit",
    "ScaleLowerLegs",
    "ShortenLeg",
    "apply_morphology",
    "resolve_leg",
    "BIG_ANT",
    "AMPUTATED_ANT",
    "AntBody",
    "ANT_BODIES",
    "BodyDistribution",
    "LowerLegDistribution",
]


@dataclass(frozen=True)
class LegParts:
    """Names of one Ant leg's parts in gymnasium's ant.xml."""

    body: str
    hip_joint: str
    ankle_joint: str
    hip_geom: str
    thigh_geom: str
    ankle_geom: str


LEGS: dict[str, LegParts] = {
    "front_left": LegParts("front_left_leg", "hip_1", "ankle_1", "aux_1_geom",
                           "left_leg_geom", "left_ankle_geom"),
    "front_right": LegParts("front_right_leg", "hip_2", "ankle_2", "aux_2_geom",
                            "right_leg_geom", "right_ankle_geom"),
    "back": LegParts("back_leg", "hip_3", "ankle_3", "aux_3_geom",
                     "back_leg_geom", "third_ankle_geom"),
    "right_back": LegParts("right_back_leg", "hip_4", "ankle_4", "aux_4_geom",
                           "rightback_leg_geom", "fourth_ankle_geom"),
}
_LEG_BY_NUMBER = dict(zip((1, 2, 3, 4), LEGS))


def resolve_leg(leg: str | int) -> str:
    """Canonical leg name of ``leg`` (a name of :data:`LEGS` or a number 1-4)."""
    if isinstance(leg, (int, np.integer)) and not isinstance(leg, bool):
        if int(leg) in _LEG_BY_NUMBER:
            return _LEG_BY_NUMBER[int(leg)]
    elif isinstance(leg, str):
        name = leg.lower().removesuffix("_leg")
        if name in LEGS:
            return name
    raise ValueError(f"Unknown leg {leg!r}; expected one of {sorted(LEGS)} or a number 1-4.")


def _check_scale(name: str, value: float, *, upper: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise TypeError(f"{name} must be a number, got {value!r}.")
    value = float(value)
    if not math.isfinite(value) or value <= 0 or (upper is not None and value > upper):
        bound = f"in (0, {upper}]" if upper is not None else "positive and finite"
        raise ValueError(f"{name} must be {bound}, got {value!r}.")
    return value


def _scale_capsule(spec: mujoco.MjSpec, geom_name: str, factor: float) -> None:
    geom = spec.geom(geom_name)
    if geom is None:
        raise ValueError(
            f"The model has no geom named {geom_name!r}: the leg edits (ScaleLowerLegs, "
            "ShortenLeg, BigAnt, AmputatedAnt) expect gymnasium's ant.xml (the Ant, AntMaze and "
            "AntPush envs)."
        )
    fromto = np.asarray(geom.fromto, dtype=np.float64)
    if geom.type != mujoco.mjtGeom.mjGEOM_CAPSULE or not np.isfinite(fromto).all():
        raise ValueError(f"Geom {geom_name!r} is not a capsule defined by 'fromto'.")
    start, end = fromto[:3], fromto[3:]
    # Keep the attachment point (start) fixed, move the free end.
    geom.fromto = np.concatenate([start, start + factor * (end - start)])


def _capsule_length(spec: mujoco.MjSpec, geom_name: str) -> float:
    geom = spec.geom(geom_name)
    if geom is None:
        return 0.0  # _scale_capsule reports the missing geom
    fromto = np.asarray(geom.fromto, dtype=np.float64)
    return float(np.linalg.norm(fromto[3:] - fromto[:3]))


def _joint_limit_sine(spec: mujoco.MjSpec, joint_name: str) -> float:
    """sin of the smallest bend the joint's range forces (0 for an unlimited or a 0-including range)."""
    joint = spec.joint(joint_name)
    if joint is None:
        return 0.0
    low, high = (np.deg2rad(v) if spec.compiler.degree else v for v in np.asarray(joint.range, dtype=np.float64))
    if low <= 0.0 <= high or low == high == 0.0:
        return 0.0
    return float(np.sin(min(abs(low), abs(high))))


class MorphologyEdit(abc.ABC):
    """Edits an Ant ``MjSpec`` in place; subclasses are small frozen (hashable) dataclasses.

    (This was called ``MorphologyTransform`` before the TorchRL transform of that name
    existed: :class:`~torchrl_oirl.envs.morphology_transforms.MorphologyTransform`.)
    """

    @abc.abstractmethod
    def __call__(self, spec: mujoco.MjSpec) -> None:
        """Apply the edit to ``spec``."""


@dataclass(frozen=True)
class ScaleLowerLegs(MorphologyEdit):
    """Scale the length of the lower legs (ankle capsules) by ``scale``.

    A longer lower leg also lifts the torso's start by the leg's extra vertical reach at its ankle's joint
    limit: ant.xml starts every ankle at 0°, outside its 30–70° range, so the limit bends the legs down in
    the first steps, and a doubled leg would start ~0.28 below the floor and throw the body up (measured
    for BigAnt: torso 0.75 → 3.5 with zero actions, out of its healthy range, every episode over after
    7–10 steps). With the lift the feet keep the Ant's clearance.

    Args:
        scale: length factor, positive (2.0 gives the paper's BigAnt).
        legs: ``"all"`` or one leg / a sequence of legs (names of :data:`LEGS`
            or numbers 1-4).
    """

    scale: float = 2.0
    legs: str | int | Sequence[str | int] = "all"

    def __post_init__(self) -> None:
        object.__setattr__(self, "scale", _check_scale("scale", self.scale))
        legs = self.legs
        if isinstance(legs, str) and legs == "all":
            names = tuple(LEGS)
        elif isinstance(legs, (str, int)):
            names = (resolve_leg(legs),)
        else:
            names = tuple(dict.fromkeys(resolve_leg(leg) for leg in legs))
            if not names:
                raise ValueError("legs must name at least one leg (or be 'all').")
        object.__setattr__(self, "legs", names)

    def __call__(self, spec: mujoco.MjSpec) -> None:
        lift = 0.0
        for leg in self.legs:
            parts = LEGS[leg]
            extra = (self.scale - 1.0) * _capsule_length(spec, parts.ankle_geom)
            _scale_capsule(spec, parts.ankle_geom, self.scale)
            lift = max(lift, extra * _joint_limit_sine(spec, parts.ankle_joint))
        if lift > 0:
            torso = spec.body("torso")
            torso.pos = np.asarray(torso.pos, dtype=np.float64) + np.array([0.0, 0.0, lift])


@dataclass(frozen=True)
class ShortenLeg(MorphologyEdit):
    """Shorten one lower leg to ``fraction`` of its length (0.25 gives the paper's amputation).

    Args:
        leg: a name of :data:`LEGS` or a number 1-4.
        fraction: new length / old length, in (0, 1].
    """

    leg: str | int = "right_back"
    fraction: float = 0.25

    def __post_init__(self) -> None:
        object.__setattr__(self, "leg", resolve_leg(self.leg))
        object.__setattr__(self, "fraction", _check_scale("fraction", self.fraction, upper=1.0))

    def __call__(self, spec: mujoco.MjSpec) -> None:
        _scale_capsule(spec, LEGS[self.leg].ankle_geom, self.fraction)


def apply_morphology(
    spec: mujoco.MjSpec,
    edits: MorphologyEdit | Iterable[MorphologyEdit] | None,
) -> mujoco.MjSpec:
    """Apply ``edits`` to ``spec`` in order (in place) and return ``spec``."""
    if edits is None:
        return spec
    if isinstance(edits, MorphologyEdit):
        edits = [edits]
    for edit in edits:
        if not isinstance(edit, MorphologyEdit):
            hint = ""
            if _is_torchrl_transform(edit):
                hint = (f" {type(edit).__name__} is a TorchRL transform: append it to the env "
                        f"instead, TransformedEnv(make_env('Ant'), {type(edit).__name__}()).")
            raise TypeError(
                "morphology entries must be MorphologyEdit instances "
                f"(e.g. ScaleLowerLegs(2.0)), got {edit!r}.{hint}"
            )
        edit(spec)
    return spec


def _is_torchrl_transform(obj) -> bool:
    try:
        from torchrl.envs import Transform
    except ImportError:  # pragma: no cover - torchrl is a dependency
        return False
    return isinstance(obj, Transform)


#: The paper's BigAnt: all four lower legs doubled.
BIG_ANT: tuple[MorphologyEdit, ...] = (ScaleLowerLegs(2.0),)
#: The paper's amputated Ant: right-back lower leg at a quarter of its length.
AMPUTATED_ANT: tuple[MorphologyEdit, ...] = (ShortenLeg("right_back", 0.25),)


@dataclass(frozen=True)
class AntBody:
    """One of the paper's Ant bodies: its edits and the healthy torso heights that go with it."""

    edits: tuple[MorphologyEdit, ...]
    healthy_z_range: tuple[float, float]


#: The paper's bodies (shapechanger's healthy ranges): the single source of the registered
#: ``*Ant*`` envs (:mod:`torchrl_oirl.envs.mujoco_envs`) and of the ``BigAnt`` /
#: ``AmputatedAnt`` transforms.
ANT_BODIES: dict[str, AntBody] = {
    "Ant": AntBody((), (0.2, 1.0)),
    "BigAnt": AntBody(BIG_ANT, (0.6, 2.0)),
    "AmputatedAnt": AntBody(AMPUTATED_ANT, (0.3, 1.0)),
}


# ----------------------------------------------------------------------------
# Random bodies
# ----------------------------------------------------------------------------
class BodyDistribution(abc.ABC):
    """A distribution over bodies, each described by ``len(param_names)`` numbers.

    ``sample(rng)`` draws the numbers of one body (float64 values exactly representable in
    float32, so that a body recorded in a float32 tensordict entry is rebuilt bit for bit),
    ``edits(params)`` turns them into :class:`MorphologyEdit` s, ``identity()`` are the numbers
    of the unedited body and ``bounds()`` the ``(low, high)`` of every number.
    ``healthy_z_range(params)`` may give the body its own healthy torso heights (``None``: the
    env's).
    """

    #: Name of each number of ``params``.
    param_names: tuple[str, ...] = ()

    @abc.abstractmethod
    def sample(self, rng: np.random.Generator) -> np.ndarray:
        """Numbers of one random body, float64 ``[len(param_names)]``."""

    @abc.abstractmethod
    def edits(self, params: np.ndarray) -> tuple[MorphologyEdit, ...]:
        """The edits that build the body ``params``."""

    @abc.abstractmethod
    def identity(self) -> np.ndarray:
        """Numbers of the unedited body."""

    @abc.abstractmethod
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(low, high)``: the range of every number."""

    def healthy_z_range(self, params: np.ndarray) -> tuple[float, float] | None:
        """Healthy torso heights of the body ``params``; ``None`` (default): the env's."""
        return None


def _check_interval(name: str, value, *, upper: float | None = None) -> tuple[float, float]:
    try:
        low, high = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (low, high) of numbers, got {value!r}.") from None
    _check_scale(f"{name}[0]", low, upper=upper)
    _check_scale(f"{name}[1]", high, upper=upper)
    if low > high:
        raise ValueError(f"{name} must have low <= high, got {value!r}.")
    return low, high


@dataclass(frozen=True)
class LowerLegDistribution(BodyDistribution):
    """Random lower legs: a common length factor for the four, then maybe one leg shortened.

    ``params`` are the four lower legs' length factors (ankle capsule length / ant.xml's), in
    the order of :data:`LEGS` (front_left, front_right, back, right_back). A body is drawn as

    * ``s ~ log-uniform(scale_range)`` for all four legs (log-uniform: shrinking by 2 and
      growing by 2 are equally likely; the median body is gymnasium's Ant);
    * with probability ``shorten_probability``, one leg drawn uniformly is multiplied by
      ``f ~ U(shorten_range)`` (an amputation).

    Every draw takes the same four numbers from ``rng`` (a fixed stream layout), so a seed gives
    the same bodies whatever the parameters.

    Healthy torso heights (:meth:`healthy_z_range`) grow with the longest lower leg ``ℓ``
    (at least 1), linearly through the registered bodies' (:data:`ANT_BODIES`): the Ant's
    (0.2, 1.0) at ``ℓ = 1`` and the BigAnt's (0.6, 2.0) at ``ℓ = 2``. Without it, legs longer
    than ×1.2 end most episodes at once: ant.xml drops every body from torso height 0.75, and
    longer legs, starting inside the floor, bounce it above the Ant's 1.0. (The amputated Ant
    gets the Ant's (0.2, 1.0), where shapechanger uses (0.3, 1.0).) ``low == high`` is allowed (a fixed value):
    ``LowerLegDistribution((2.0, 2.0), 0.0)`` is always the BigAnt.
    The paper's bodies: Ant ``(1, 1, 1, 1)``, BigAnt ``(2, 2, 2, 2)``,
    AmputatedAnt ``(1, 1, 1, 0.25)``.

    Example:
        >>> import numpy as np
        >>> from torchrl_oirl.envs.morphology import LowerLegDistribution
        >>> dist = LowerLegDistribution(scale_range=(0.5, 2.0), shorten_probability=0.5)
        >>> params = dist.sample(np.random.default_rng(0))
        >>> params.shape, bool(((params >= 0.125) & (params <= 2.0)).all())
        ((4,), True)
        >>> dist.edits(np.array([2.0, 2.0, 2.0, 2.0]))
        (ScaleLowerLegs(scale=2.0, legs=('front_left', 'front_right', 'back', 'right_back')),)
    """

    scale_range: tuple[float, float] = (0.5, 2.0)
    shorten_probability: float = 0.5
    shorten_range: tuple[float, float] = (0.25, 1.0)

    param_names = tuple(LEGS)

    def __post_init__(self) -> None:
        object.__setattr__(self, "scale_range", _check_interval("scale_range", self.scale_range))
        object.__setattr__(self, "shorten_range",
                           _check_interval("shorten_range", self.shorten_range, upper=1.0))
        p = self.shorten_probability
        if isinstance(p, bool) or not isinstance(p, (int, float, np.floating)) or not 0.0 <= p <= 1.0:
            raise ValueError(f"shorten_probability must be a number in [0, 1], got {p!r}.")
        object.__setattr__(self, "shorten_probability", float(p))

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        lo, hi = np.log(self.scale_range)
        u = rng.random(4)  # scale, whether to shorten, which leg, how much
        params = np.full(4, np.exp(lo + (hi - lo) * u[0]))
        if u[1] < self.shorten_probability:
            f_lo, f_hi = self.shorten_range
            params[min(int(u[2] * 4), 3)] *= f_lo + (f_hi - f_lo) * u[3]
        # float32 values: the body recorded in the tensordict is the body simulated
        low, high = self.bounds()
        return np.clip(params.astype(np.float32), low, high).astype(np.float64)

    def edits(self, params: np.ndarray) -> tuple[MorphologyEdit, ...]:
        params = np.asarray(params, dtype=np.float64)
        if params.shape != (4,) or not np.isfinite(params).all() or (params <= 0).any():
            raise ValueError(f"params must be 4 positive lower-leg length factors, got {params!r}.")
        # one ScaleLowerLegs per distinct factor; legs at 1 are left untouched
        groups: dict[float, list[str]] = {}
        for leg, factor in zip(LEGS, params.tolist()):
            if factor != 1.0:
                groups.setdefault(factor, []).append(leg)
        return tuple(ScaleLowerLegs(factor, legs=tuple(legs)) for factor, legs in groups.items())

    def identity(self) -> np.ndarray:
        return np.ones(4)

    def healthy_z_range(self, params: np.ndarray) -> tuple[float, float]:
        ant, big = ANT_BODIES["Ant"].healthy_z_range, ANT_BODIES["BigAnt"].healthy_z_range
        big_scale = ANT_BODIES["BigAnt"].edits[0].scale
        t = (max(1.0, float(np.max(params))) - 1.0) / (big_scale - 1.0)
        # (1 - t)·a + t·b: exactly the registered ranges at t = 0 and t = 1
        return ((1 - t) * ant[0] + t * big[0], (1 - t) * ant[1] + t * big[1])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        s_lo, s_hi = self.scale_range
        f_lo = self.shorten_range[0] if self.shorten_probability > 0 else 1.0
        low = np.float32(s_lo * f_lo)
        return np.full(4, low, dtype=np.float32), np.full(4, np.float32(s_hi), dtype=np.float32)
