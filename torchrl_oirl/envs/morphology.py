"""Morphology transforms: edit the Ant's body through ``mujoco.MjSpec`` before compiling.

A transform is a callable that edits an ``MjSpec`` in place. A list of transforms
is applied in order (:func:`apply_morphology`), so they compose:
``[ScaleLowerLegs(2.0), ShortenLeg("right_back", 0.5)]`` doubles every lower leg and
then halves the right-back one again. Masses and inertias follow from the geoms'
density (gymnasium's ant.xml uses ``inertiafromgeom``), MuJoCo recomputes them on
compile.

The paper's transfer bodies ("Transfer Environments for MuJoCo", shapechanger):

* :data:`BIG_ANT` = ``[ScaleLowerLegs(2.0)]``: the four ankle capsules'
  ``fromto`` ``0.4 0.4`` → ``0.8 0.8``; hips and thighs unchanged, no new joints.
* :data:`AMPUTATED_ANT` = ``[ShortenLeg("right_back", 0.25)]``: only the right-back
  ankle (``fourth_ankle_geom``) ``0.4`` → ``0.1``.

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
    "MorphologyTransform",
    "ScaleLowerLegs",
    "ShortenLeg",
    "apply_morphology",
    "resolve_leg",
    "BIG_ANT",
    "AMPUTATED_ANT",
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
            f"The model has no geom named {geom_name!r}: morphology transforms expect "
            "gymnasium's ant.xml."
        )
    fromto = np.asarray(geom.fromto, dtype=np.float64)
    if geom.type != mujoco.mjtGeom.mjGEOM_CAPSULE or not np.isfinite(fromto).all():
        raise ValueError(f"Geom {geom_name!r} is not a capsule defined by 'fromto'.")
    start, end = fromto[:3], fromto[3:]
    # Keep the attachment point (start) fixed, move the free end.
    geom.fromto = np.concatenate([start, start + factor * (end - start)])


class MorphologyTransform(abc.ABC):
    """Edits an Ant ``MjSpec`` in place; subclasses are small frozen dataclasses."""

    @abc.abstractmethod
    def __call__(self, spec: mujoco.MjSpec) -> None:
        """Apply the edit to ``spec``."""


@dataclass(frozen=True)
class ScaleLowerLegs(MorphologyTransform):
    """Scale the length of the lower legs (ankle capsules) by ``scale``.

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
        for leg in self.legs:
            _scale_capsule(spec, LEGS[leg].ankle_geom, self.scale)


@dataclass(frozen=True)
class ShortenLeg(MorphologyTransform):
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
    transforms: MorphologyTransform | Iterable[MorphologyTransform] | None,
) -> mujoco.MjSpec:
    """Apply ``transforms`` to ``spec`` in order (in place) and return ``spec``."""
    if transforms is None:
        return spec
    if isinstance(transforms, MorphologyTransform):
        transforms = [transforms]
    for transform in transforms:
        if not isinstance(transform, MorphologyTransform):
            raise TypeError(
                f"morphology entries must be MorphologyTransform instances "
                f"(e.g. ScaleLowerLegs(2.0)), got {transform!r}."
            )
        transform(spec)
    return spec


#: The paper's BigAnt: all four lower legs doubled.
BIG_ANT: tuple[MorphologyTransform, ...] = (ScaleLowerLegs(2.0),)
#: The paper's amputated Ant: right-back lower leg at a quarter of its length.
AMPUTATED_ANT: tuple[MorphologyTransform, ...] = (ShortenLeg("right_back", 0.25),)
