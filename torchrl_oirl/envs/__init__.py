"""Environments: MuJoCo Ant family, locomotion benchmarks, MiniGrid transfer mazes.

Every env is built with :func:`make_env` and supports ``reset(td, set_state=True)``. The
body transforms (:class:`BigAnt`, :class:`AmputatedAnt`, :class:`MorphologyTransform`,
:class:`RandomMorphology`) change the body of a MuJoCo env inside a TorchRL pipeline;
:func:`make_option_env` prepares an env for an option actor, :class:`EnvLookahead` steps stored
states forward in a separate env and :class:`LearnedRewardTransform` swaps in a learned reward.
"""
from torchrl_oirl.envs.registry import make_env, register_env, registered_envs

# Env families register their names on import (one line per family module).
import torchrl_oirl.envs.mujoco_envs  # noqa: F401
import torchrl_oirl.envs.minigrid_registry  # noqa: F401
import torchrl_oirl.envs.gridworld  # noqa: F401
import torchrl_oirl.envs.ant_goal  # noqa: F401
from torchrl_oirl.envs.lookahead import EnvLookahead
from torchrl_oirl.envs.morphology import LowerLegDistribution
from torchrl_oirl.envs.morphology_transforms import AmputatedAnt, BigAnt, MorphologyTransform, RandomMorphology
from torchrl_oirl.envs.option_carry import OptionCarry, make_option_env
from torchrl_oirl.envs.unwrap import innermost_env

__all__ = ["make_env", "register_env", "registered_envs", "MorphologyTransform", "BigAnt", "AmputatedAnt",
           "RandomMorphology", "LowerLegDistribution", "make_option_env", "OptionCarry", "EnvLookahead",
           "LearnedRewardTransform", "innermost_env"]


def __getattr__(name: str):
    # LearnedRewardTransform wraps a trained discriminator (torchrl_oirl.modules): imported on first use,
    # so that importing the envs imports nothing above them
    if name == "LearnedRewardTransform":
        from torchrl_oirl.envs.learned_reward import LearnedRewardTransform

        return LearnedRewardTransform
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
