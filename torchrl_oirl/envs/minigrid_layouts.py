"""The paper's MiniGrid transfer mazes as plain ``minigrid`` environments.

Two layout families, each in two variants that differ in exactly one place, so a
policy trained on one variant must change its route on the other:

* :class:`LavaCrossingEnv` (``LavaCrossing-M`` / ``LavaCrossing-R``): one full row of
  lava across the room with a single opening in the middle (M) or at the right
  end (R).
* :class:`FlowerMazeEnv` (``FlowerMaze-R`` / ``FlowerMaze-T``): a central hub with
  four petal-shaped loop corridors; the goal is reachable through the top petal or
  through the right petal, and a blockade closes the right petal (R) or the top
  petal (T).

Both are fully deterministic: the agent start, its heading, the goal and the
obstacles are fixed, so the seed changes nothing in them (it is still forwarded to
minigrid's RNG so that random layouts added later stay reproducible).

Every layout is written as an ASCII map (one string per row, ``y`` growing down,
``x`` growing right) with this legend, which :meth:`AsciiLayoutEnv.ascii_map`
returns and the docstrings show:

=====  ===========================================
``#``  wall
``.``  empty floor
``~``  lava (stepping in ends the episode with 0)
``G``  goal (stepping in ends it with the reward)
``>``  agent start, facing east (``v`` south, ``<`` west, ``^`` north)
=====  ===========================================

Example:
    >>> from torchrl_oirl.envs.minigrid_layouts import LavaCrossingEnv
    >>> env = LavaCrossingEnv(variant="M", size=7)
    >>> obs, _ = env.reset(seed=0)
    >>> print(env.ascii_map())
    #######
    #>....#
    #.....#
    #~~.~~#
    #.....#
    #....G#
    #######
    >>> obs["image"].shape, env.max_steps
    ((7, 7, 3), 196)
"""
from __future__ import annotations

from minigrid.core.grid import Grid
from minigrid.core.mission import MissionSpace
from minigrid.core.world_object import Goal, Lava, Wall
from minigrid.minigrid_env import MiniGridEnv

__all__ = [
    "AsciiLayoutEnv",
    "LavaCrossingEnv",
    "FlowerMazeEnv",
    "lava_crossing_map",
    "flower_maze_map",
]

# minigrid's heading ids: 0 east, 1 south, 2 west, 3 north.
_AGENT_CHARS = {">": 0, "v": 1, "<": 2, "^": 3}
_CELL_OBJECTS = {"#": Wall, "~": Lava, "G": Goal}


def _check_choice(what: str, value, choices) -> None:
    if value not in choices:
        raise ValueError(f"Unknown {what} {value!r}; expected one of {sorted(choices)}.")


def _check_size(layout: str, size, minimum: int, odd: bool = False) -> None:
    if isinstance(size, bool) or not isinstance(size, int):
        raise TypeError(f"{layout} size must be an int, got {type(size).__name__} {size!r}.")
    if size < minimum:
        raise ValueError(
            f"{layout} size={size} is too small: the smallest grid (walls included) "
            f"that fits the layout is {minimum}x{minimum}."
        )
    if odd and size % 2 == 0:
        raise ValueError(f"{layout} size={size} must be odd (the layout is symmetric about its centre).")


class AsciiLayoutEnv(MiniGridEnv):
    """A fixed-layout :class:`~minigrid.minigrid_env.MiniGridEnv` drawn from an ASCII map.

    Subclasses implement :meth:`layout_rows`; the grid, the goal and the agent start
    are parsed from it on every reset. ``max_steps`` defaults to ``4 * size**2``
    (MiniGrid's crossing rule) and the reward is minigrid's own
    ``1 - 0.9 * n / max_steps`` on reaching the goal (``n`` = steps taken), 0
    otherwise; lava ends the episode with 0.
    """

    def __init__(self, size: int, max_steps: int | None = None, **kwargs):
        if max_steps is None:
            max_steps = 4 * size * size
        if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1:
            raise ValueError(f"max_steps must be a positive int, got {max_steps!r}.")
        self.size = size
        rows = self.layout_rows()
        if len(rows) != size or any(len(r) != size for r in rows):  # guards subclass bugs
            raise AssertionError(f"{type(self).__name__}.layout_rows() is not {size}x{size}.")
        super().__init__(
            mission_space=MissionSpace(mission_func=self._mission),
            width=size,
            height=size,
            max_steps=max_steps,
            see_through_walls=False,
            **kwargs,
        )

    @staticmethod
    def _mission() -> str:
        # Static (minigrid wants a zero-argument function) and not a lambda, so the
        # env pickles for multi-process collectors.
        return "get to the green goal square"

    def layout_rows(self) -> list[str]:  # pragma: no cover - abstract
        """The map, one string per row (``rows[y][x]``), legend in the module docstring."""
        raise NotImplementedError

    def ascii_map(self) -> str:
        """The layout as a multi-line string (the agent shown at its start)."""
        return "\n".join(self.layout_rows())

    def _gen_grid(self, width: int, height: int) -> None:
        self.grid = Grid(width, height)
        for y, row in enumerate(self.layout_rows()):
            for x, char in enumerate(row):
                if char in _AGENT_CHARS:
                    self.agent_pos = (x, y)
                    self.agent_dir = _AGENT_CHARS[char]
                elif char in _CELL_OBJECTS:
                    self.put_obj(_CELL_OBJECTS[char](), x, y)
                    if char == "G":
                        self.goal_pos = (x, y)
                elif char != ".":
                    raise ValueError(f"Unknown map character {char!r} at ({x}, {y}).")
        self.mission = self._mission()


# --------------------------------------------------------------------------- LavaCrossing


def lava_crossing_map(variant: str = "M", size: int = 9) -> list[str]:
    """ASCII map of :class:`LavaCrossingEnv` (see there for the layout rules)."""
    _check_choice("LavaCrossing variant", variant, LavaCrossingEnv.VARIANTS)
    _check_size("LavaCrossing", size, LavaCrossingEnv.MIN_SIZE)
    grid = [["#"] * size] + [["#"] + ["."] * (size - 2) + ["#"] for _ in range(size - 2)] + [["#"] * size]
    lava_row = size // 2
    opening_x = size // 2 if variant == "M" else size - 2
    for x in range(1, size - 1):
        if x != opening_x:
            grid[lava_row][x] = "~"
    grid[1][1] = ">"
    grid[size - 2][size - 2] = "G"
    return ["".join(r) for r in grid]


class LavaCrossingEnv(AsciiLayoutEnv):
    """A room split by one row of lava with a single opening.

    The lava fills row ``size // 2`` from wall to wall except for one opening: at
    ``x = size // 2`` (variant ``"M"``, middle) or at ``x = size - 2`` (variant
    ``"R"``, right end). The agent starts at ``(1, 1)`` facing east, above the lava;
    the goal is at ``(size - 2, size - 2)``, below it, so every successful route
    goes through the opening. A policy that learned to cross in the middle walks
    into lava on ``R``. Default ``size=9`` (walls included)::

        LavaCrossing-M       LavaCrossing-R
        #########            #########
        #>......#            #>......#
        #.......#            #.......#
        #.......#            #.......#
        #~~~.~~~#            #~~~~~~.#
        #.......#            #.......#
        #.......#            #.......#
        #......G#            #......G#
        #########            #########

    (The lava is a horizontal band so that "R" is literally the right end of the
    room, as in the paper; for even ``size`` the "middle" is the cell right of
    centre.)

    Args:
        variant: ``"M"`` or ``"R"``.
        size: grid side including the outer walls, at least 5.
        max_steps: episode limit, ``4 * size**2`` by default.

    Example:
        >>> env = LavaCrossingEnv("R", size=5)
        >>> _ = env.reset()
        >>> env.opening_pos, env.goal_pos, env.max_steps
        ((3, 2), (3, 3), 100)
    """

    VARIANTS = ("M", "R")
    MIN_SIZE = 5

    @staticmethod
    def _mission() -> str:
        return "avoid the lava and get to the green goal square"

    def __init__(self, variant: str = "M", size: int = 9, max_steps: int | None = None, **kwargs):
        _check_choice("LavaCrossing variant", variant, self.VARIANTS)
        _check_size("LavaCrossing", size, self.MIN_SIZE)
        self.variant = variant
        self.lava_row = size // 2
        self.opening_pos = (size // 2 if variant == "M" else size - 2, self.lava_row)
        # the boundary between the two sub-tasks (reach the opening, then the goal), for option analyses
        self.subtask_pos = self.opening_pos
        super().__init__(size=size, max_steps=max_steps, **kwargs)

    def layout_rows(self) -> list[str]:
        return lava_crossing_map(self.variant, self.size)


# --------------------------------------------------------------------------- FlowerMaze


def _flower_cells(size: int) -> tuple[set, int]:
    """Floor cells of the flower (hub, four petals, goal pocket) and the centre."""
    c = size // 2
    cells = {(x, y) for x in range(c - 1, c + 2) for y in range(c - 1, c + 2)}  # hub
    # Top petal relative to the centre: two arms (dx = -1, +1) up to row 1 and the
    # bridge on row 1; the other petals are its 90-degree rotations.
    top = {(dx, dy) for dx in (-1, 1) for dy in range(-(c - 1), -1)}
    top |= {(dx, -(c - 1)) for dx in (-1, 0, 1)}
    for _ in range(4):
        cells |= {(c + dx, c + dy) for dx, dy in top}
        top = {(-dy, dx) for dx, dy in top}  # rotate clockwise (y points down)
    # Goal pocket: an L corridor in the top-right corner joining the top petal's
    # right tip (c+1, 1) to the right petal's top tip (size-2, c-1).
    cells |= {(x, 1) for x in range(c + 2, size - 1)}
    cells |= {(size - 2, y) for y in range(1, c - 1)}
    return cells, c


def flower_maze_map(variant: str = "R", size: int = 11, blockade: str = "lava") -> list[str]:
    """ASCII map of :class:`FlowerMazeEnv` (see there for the layout rules)."""
    _check_choice("FlowerMaze variant", variant, FlowerMazeEnv.VARIANTS)
    _check_choice("FlowerMaze blockade", blockade, FlowerMazeEnv.BLOCKADES)
    _check_size("FlowerMaze", size, FlowerMazeEnv.MIN_SIZE, odd=True)
    cells, c = _flower_cells(size)
    grid = [["." if (x, y) in cells else "#" for x in range(size)] for y in range(size)]
    bx, by = FlowerMazeEnv.blockade_cell(variant, size)
    grid[by][bx] = "~" if blockade == "lava" else "#"
    grid[c][c] = "^"
    grid[1][size - 2] = "G"
    return ["".join(r) for r in grid]


class FlowerMazeEnv(AsciiLayoutEnv):
    """A hub with four petal-shaped loops; a blockade closes the right or top petal.

    The paper only says "changing a blockade in a maze"; no public FlowerMaze
    exists, so this is our design. A 3x3 hub sits in the centre, the agent starts
    in its middle facing north. Each side of the hub opens onto a petal: a loop
    corridor two arms wide that reaches the outer wall and comes back. The left and
    bottom petals are dead ends. The goal ``G`` sits in the top-right corner at the
    end of an L-shaped pocket that touches only two cells: the top petal's right tip
    ``(c+1, 1)`` and the right petal's top tip ``(size-2, c-1)`` (``c = size // 2``).
    The blockade (lava by default, or a wall) fills the right petal's tip in variant
    ``"R"`` and the top petal's tip in variant ``"T"``, so the only route to the goal
    goes through the top petal on R and through the right petal on T. The two
    variants differ in these two cells only, and the maze is symmetric about the
    anti-diagonal, so both open routes take the same number of moves (only the
    number of turns differs, because the agent starts facing north). Default
    ``size=11``::

        FlowerMaze-R         FlowerMaze-T
        ###########          ###########
        ####.....G#          ####..~..G#
        ####.#.##.#          ####.#.##.#
        ####.#.##.#          ####.#.##.#
        #........~#          #.........#
        #.##.^.##.#          #.##.^.##.#
        #.........#          #.........#
        ####.#.####          ####.#.####
        ####.#.####          ####.#.####
        ####...####          ####...####
        ###########          ###########

    Shortest episodes at ``size=11``: 11 actions on R, 10 on T (8 moves each).

    Args:
        variant: ``"R"`` (right petal blocked) or ``"T"`` (top petal blocked).
        size: odd grid side including the outer walls, at least 9.
        blockade: ``"lava"`` (stepping in ends the episode with 0) or ``"wall"``.
        max_steps: episode limit, ``4 * size**2`` by default.

    Example:
        >>> env = FlowerMazeEnv("T")
        >>> _ = env.reset()
        >>> env.blockade_pos, env.goal_pos, env.agent_pos, env.agent_dir
        ((6, 1), (9, 1), (5, 5), 3)
    """

    VARIANTS = ("R", "T")
    BLOCKADES = ("lava", "wall")
    MIN_SIZE = 9

    def __init__(
        self,
        variant: str = "R",
        size: int = 11,
        blockade: str = "lava",
        max_steps: int | None = None,
        **kwargs,
    ):
        _check_choice("FlowerMaze variant", variant, self.VARIANTS)
        _check_choice("FlowerMaze blockade", blockade, self.BLOCKADES)
        _check_size("FlowerMaze", size, self.MIN_SIZE, odd=True)
        self.variant = variant
        self.blockade = blockade
        self.blockade_pos = self.blockade_cell(variant, size)
        # the boundary between the two sub-tasks: the open petal's tip, where the route turns into the goal
        # pocket (the cell the other variant blocks), for option analyses
        self.subtask_pos = self.blockade_cell("T" if variant == "R" else "R", size)
        super().__init__(size=size, max_steps=max_steps, **kwargs)

    @staticmethod
    def blockade_cell(variant: str, size: int) -> tuple[int, int]:
        """``(x, y)`` of the blockade: the right petal's top tip (R) or the top petal's right tip (T)."""
        c = size // 2
        return (size - 2, c - 1) if variant == "R" else (c + 1, 1)

    def layout_rows(self) -> list[str]:
        return flower_maze_map(self.variant, self.size, self.blockade)
