"""Registers the MiniGrid transfer mazes with :func:`~torchrl_oirl.envs.make_env`.

=================  ============================================  =====================
name               layout                                        params (default)
=================  ============================================  =====================
``LavaCrossing-M``  lava row, opening in the middle (train)      ``size`` (9), ``max_steps``
``LavaCrossing-R``  lava row, opening at the right end (transfer) ``size`` (9), ``max_steps``
``FlowerMaze-R``    hub + petals, right petal blocked (train)    ``size`` (11), ``blockade``
                                                                 (``"lava"``), ``max_steps``
``FlowerMaze-T``    hub + petals, top petal blocked (transfer)   same
=================  ============================================  =====================

``max_steps`` defaults to ``4 * size**2``. Layout pictures: :mod:`.minigrid_layouts`;
keys and the save/restore contract: :mod:`.minigrid_env`.

Example:
    >>> from torchrl_oirl.envs import make_env
    >>> import torchrl_oirl.envs.minigrid_registry  # registers the names
    >>> env = make_env("FlowerMaze-R", num_envs=4, seed=0)
    >>> env.batch_size, env.max_steps
    (torch.Size([4]), 484)
    >>> make_env("LavaCrossing-M", size=3)
    Traceback (most recent call last):
    ...
    ValueError: LavaCrossing size=3 is too small: the smallest grid (walls included) that fits the layout is 5x5.
"""
from __future__ import annotations

from functools import partial

import torch

from torchrl_oirl.envs.minigrid_env import MiniGridMazeEnv
from torchrl_oirl.envs.minigrid_layouts import FlowerMazeEnv, LavaCrossingEnv
from torchrl_oirl.envs.registry import register_env

__all__ = ["make_minigrid_maze", "MINIGRID_LAYOUTS"]

MINIGRID_LAYOUTS = {"LavaCrossing": LavaCrossingEnv, "FlowerMaze": FlowerMazeEnv}
"""Layout family name -> minigrid env class."""

_PARAMS = {"LavaCrossing": ("size", "max_steps"), "FlowerMaze": ("size", "blockade", "max_steps")}


def make_minigrid_maze(
    *,
    layout: str,
    variant: str,
    num_envs: int = 1,
    seed: int | None = None,
    device: str | torch.device | None = "cpu",
    **params,
) -> MiniGridMazeEnv:
    """Build a batched :class:`MiniGridMazeEnv` of ``layout`` (``"LavaCrossing"`` or
    ``"FlowerMaze"``) in ``variant``; ``params`` go to the layout class.

    Raises:
        ValueError: unknown layout, variant, parameter or a bad value (too small
            a size, an even FlowerMaze size, an unknown blockade); the message
            names the problem and the allowed values.
    """
    if layout not in MINIGRID_LAYOUTS:
        raise ValueError(f"Unknown MiniGrid layout {layout!r}; expected one of {sorted(MINIGRID_LAYOUTS)}.")
    unknown = sorted(set(params) - set(_PARAMS[layout]))
    if unknown:
        raise ValueError(
            f"Unknown parameter(s) {unknown} for {layout}; accepted: {list(_PARAMS[layout])}."
        )
    make_layout = partial(MINIGRID_LAYOUTS[layout], variant, **params)
    make_layout()  # validate the arguments once, before building the batch
    return MiniGridMazeEnv(make_layout, num_envs=num_envs, seed=seed, device=device)


_DESCRIPTIONS = {
    ("LavaCrossing", "M"): "MiniGrid room crossed by a lava row with its opening in the middle (train).",
    ("LavaCrossing", "R"): "MiniGrid room crossed by a lava row with its opening at the right end (transfer).",
    ("FlowerMaze", "R"): "MiniGrid flower maze (hub + 4 petals) with the right petal blocked (train).",
    ("FlowerMaze", "T"): "MiniGrid flower maze (hub + 4 petals) with the top petal blocked (transfer).",
}

for (_layout, _variant), _description in _DESCRIPTIONS.items():
    register_env(
        f"{_layout}-{_variant}",
        make_minigrid_maze,
        family="minigrid",
        description=_description,
        layout=_layout,
        variant=_variant,
    )
