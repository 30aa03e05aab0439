"""The env at the bottom of a wrapper chain."""
from __future__ import annotations

from torchrl.envs import EnvBase


def innermost_env(env: EnvBase) -> EnvBase:
    """The env that ``env`` wraps, through every ``base_env`` (``TransformedEnv`` and the like): where a body's
    own settings (``healthy_reward``, ``model``, ``terminate_when_unhealthy``) live.

    Examples:
        >>> from torchrl.envs import StepCounter, TransformedEnv
        >>> from torchrl_oirl.envs import make_env
        >>> env = make_env("Ant")
        >>> innermost_env(TransformedEnv(env, StepCounter())) is env
        True
    """
    while getattr(env, "base_env", None) not in (None, env):
        env = env.base_env
    return env
