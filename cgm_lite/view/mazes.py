"""Mazes from above (notebook 09): the walls, the test's start and goal, stored paths, labels as colour.

``maze`` is gymnasium-robotics' Maze object (``env.unwrapped.maze`` of a maze test env): its ``maze_map``
(1 = wall), ``maze_size_scaling`` (metres per cell) and ``cell_rowcol_to_xy``.
"""
from __future__ import annotations

import numpy as np
from matplotlib.patches import Circle, Rectangle


def draw_maze(ax, maze, start_cell=None, goal_xy=None, radius: float | None = None) -> None:
    """Walls as grey squares; the test start cell (green outline) and goal (a red disc of ``radius``)."""
    s = maze.maze_size_scaling
    for r, row in enumerate(maze.maze_map):
        for c, v in enumerate(row):
            if v == 1:
                x, y = maze.cell_rowcol_to_xy(np.array((r, c)))
                ax.add_patch(Rectangle((x - s / 2, y - s / 2), s, s, color="0.45", zorder=0))
    if start_cell is not None:
        x, y = maze.cell_rowcol_to_xy(np.array(start_cell))
        ax.add_patch(Rectangle((x - s / 2, y - s / 2), s, s, fill=False, ec="green", lw=2.5, zorder=3))
        ax.annotate("start", (x, y), color="green", ha="center", va="center", fontsize=9, zorder=4)
    if goal_xy is not None:
        ax.add_patch(Circle(tuple(goal_xy), radius or 0.1 * s, color="red", alpha=0.6, zorder=3))
        ax.annotate("goal", (goal_xy[0], goal_xy[1] + 0.3 * s), color="red", ha="center", fontsize=9, zorder=4)
    h, w = len(maze.maze_map) * s / 2, len(maze.maze_map[0]) * s / 2
    ax.set(xlim=(-w, w), ylim=(-h, h), aspect="equal", xticks=[], yticks=[])


def draw_paths(ax, xy_list, colours=None, lw: float = 0.8, alpha: float = 0.8) -> None:
    """One line per path ((T, 2) arrays of x, y), each in its own colour (or ``colours``)."""
    for k, xy in enumerate(xy_list):
        ax.plot(xy[:, 0], xy[:, 1], lw=lw, alpha=alpha, color=None if colours is None else colours[k], zorder=1)


def draw_labels(ax, xy, values, title: str, cmap: str = "viridis", vmin=None, vmax=None, s: float = 2.0):
    """Positions coloured by a label (RTG, AE, V(s)); returns the scatter for a colour bar."""
    sc = ax.scatter(xy[:, 0], xy[:, 1], c=values, s=s, cmap=cmap, vmin=vmin, vmax=vmax, zorder=1, linewidths=0)
    ax.set_title(title, fontsize=10)
    return sc
