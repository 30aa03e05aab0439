"""Where on a maze each option is used: the option maps (MiniGrid) and option paths (Ant-Maze / Ant-Push)
of :func:`torchrl_oirl.runs.oirl.evaluate_on`."""
from __future__ import annotations

from pathlib import Path

__all__ = ["plot_option_maps", "plot_option_paths"]


def _panels(plt, n: int, width: float):
    """A figure of ``n`` panels, at most 4 a row (the unused ones hidden); returns ``(fig, the n axes)``."""
    cols = min(n, 4)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(width * cols, 3.4 * rows), squeeze=False)
    for ax in axes.flat[n:]:
        ax.axis("off")
    return fig, list(axes.flat[:n])


def plot_option_maps(path: str | Path, option_maps: dict[str, dict], title: str) -> None:
    """One panel per entry: every visited cell coloured by the option used most there, its opacity the
    share of that option's steps in the cell (a cell used half by each option is faint); the number is the
    cell's visits; the sub-task boundary (``option_map["landmark"]``) is outlined, with the share of
    switches near it against random switching in the panel's title."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.patches import Rectangle

    maps = {name: m for name, m in option_maps.items() if m}
    if not maps:
        return
    fig, axes = _panels(plt, len(maps), width=3.2)
    for ax, (name, m) in zip(axes, maps.items()):
        counts = np.asarray(m["cell_counts"], dtype=float)  # [K, H, W]
        k, height, width = counts.shape
        visits = counts.sum(0)
        cmap = plt.get_cmap("tab10")  # its own 10 colours (resampled to k, k = 2 gave two blues)
        rgba = np.ones((height, width, 4))
        for y in range(height):
            for x in range(width):
                if visits[y, x] > 0:
                    top = int(counts[:, y, x].argmax())
                    rgba[y, x] = (*cmap(top)[:3], counts[top, y, x] / visits[y, x])
                    ax.text(x, y, f"{int(visits[y, x])}", ha="center", va="center", fontsize=5)
        ax.imshow(rgba, interpolation="nearest")
        lx, ly = m["landmark"]
        ax.add_patch(Rectangle((lx - 0.5, ly - 0.5), 1, 1, fill=False, lw=2, ec="k"))
        prox = m["switch_proximity"]
        near = "–" if prox["switches"] == 0 else f"{prox['near_fraction']:.2f}"
        ax.set_title(f"{name}\n{prox['switches']} switches, near boundary {near} "
                     f"(random {prox['uniform_fraction']:.2f})", fontsize=7)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_option_paths(path: str | Path, option_paths: dict[str, list[dict]], title: str,
                      proximity: dict[str, dict] | None = None, walls: dict[str, list] | None = None) -> None:
    """One panel per entry: the torso's path of each traced episode, each segment coloured by the option
    in use, a cross at each switch — whether switches line up with the sub-goals (the maze's corners,
    the block) is read off the picture. ``proximity[name]`` (``evaluate_on``'s ``switch_proximity``, optional)
    draws the sub-goals with their radius and puts the share of switches near them in the title; ``walls[name]``
    (:meth:`~torchrl_oirl.experts.waypoint.WaypointPlanner.walls`, optional) the maze's wall cells."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.patches import Circle, Rectangle

    panels = {name: eps for name, eps in option_paths.items() if eps}
    if not panels:
        return
    k = 1 + max(max(ep["option"]) for eps in panels.values() for ep in eps if ep["option"])
    cmap = plt.get_cmap("tab10")  # its own 10 colours (resampled to k, k = 2 gave two blues)
    fig, axes = _panels(plt, len(panels), width=3.4)
    for ax, (name, episodes) in zip(axes, panels.items()):
        for x0, y0, x1, y1 in (walls or {}).get(name, ()):
            ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color="0.85", lw=0))
        switches = 0
        for ep in episodes:
            xy, opt = np.asarray(ep["xy"], dtype=float), np.asarray(ep["option"])
            for t in range(len(xy) - 1):
                ax.plot(xy[t:t + 2, 0], xy[t:t + 2, 1], color=cmap(int(opt[t])), lw=1)
            at = np.flatnonzero(np.diff(opt) != 0) + 1
            switches += len(at)
            ax.scatter(xy[at, 0], xy[at, 1], marker="x", s=12, color="k", lw=0.8)
            ax.scatter(xy[:1, 0], xy[:1, 1], marker="o", s=10, color="k")
        ax.set_aspect("equal")
        label = f"{name}\n{len(episodes)} episodes, {switches} switches (every 5th step)"
        prox = (proximity or {}).get(name)
        if prox:
            for x, y in prox["landmarks"]:
                ax.add_patch(Circle((x, y), prox["radius"], fill=False, lw=0.8, ls="--", ec="0.4"))
            near = "–" if prox["switches"] == 0 else f"{prox['near_fraction']:.2f}"
            label += (f"\nall episodes: {prox['switches']} switches, {near} at sub-goals "
                      f"(random {prox['uniform_fraction']:.2f})")
        ax.set_title(label, fontsize=7)
        ax.tick_params(labelsize=6)
    handles = [plt.Line2D([], [], color=cmap(i), label=f"option {i}") for i in range(k)]
    fig.legend(handles=handles, loc="lower center", ncol=k, fontsize=7)
    fig.suptitle(title, fontsize=9, wrap=True)  # one panel is narrower than the title
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
