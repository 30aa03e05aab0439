"""Environments: MuJoCo Ant family, locomotion benchmarks, MiniGrid transfer mazes.

Every env is built with :func:`make_env` and supports ``reset(td, set_state=True)``.
"""
from torchrl_oirl.envs.registry import make_env, register_env, registered_envs

# Env families register their names on import (one line per family module).
import torchrl_oirl.envs.mujoco_envs  # noqa: F401
import torchrl_oirl.envs.minigrid_envs  # noqa: F401
import torchrl_oirl.envs.gridworld  # noqa: F401

__all__ = ["make_env", "register_env", "registered_envs"]
