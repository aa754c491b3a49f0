"""Drawing the trash world: the rooms, the cans and the Dump, and robots' paths on them.

``draw_policy`` draws a learned policy as the paper's Figure 2 does: the map, and the route
each robot takes, which shows which robot serves which can. It lives beside the world, not in
it (the world draws nothing), and takes the plain data a run writes (``policy_episode`` in
``summary.json``), so the report needs nothing but the run files.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from testbeds.trash import FIGURE_1, TrashLayout

if TYPE_CHECKING:
    from matplotlib.axes import Axes

ROBOT_COLOURS = ("#1f77b4", "#d62728")
"""A1 blue, A2 red."""


def draw_map(ax: Axes, layout: TrashLayout = FIGURE_1) -> None:
    """The rooms and the corridor as cells, their doors, T1, T2 and the Dump."""
    from matplotlib.patches import Circle, Rectangle

    for room in layout.rooms:
        ax.add_patch(
            Rectangle(
                (room.x0 - 0.5, room.y0 - 0.5),
                room.x1 - room.x0 + 1,
                room.y1 - room.y0 + 1,
                facecolor="#f4f4f4",
                edgecolor="#333333",
                linewidth=1.6,
            )
        )
        label = {"room1": "Room 1", "room2": "Room 2", "room3": "Room 3"}[room.name]
        ax.text(
            (room.x0 + room.x1) / 2,
            room.y1 + 0.35 if room.name != "room3" else room.y0 - 0.35,
            label,
            ha="center",
            va="center",
            fontsize=8,
            color="#555555",
        )
    low, high = layout.corridor_y
    ax.add_patch(
        Rectangle(
            (layout.corridor_x - 0.5, low - 0.5),
            1,
            high - low + 1,
            facecolor="#fbfbfb",
            edgecolor="#333333",
            linewidth=1.6,
        )
    )
    for room, cell in zip(layout.rooms, layout.door_cells(), strict=True):
        # The doorway: a gap in both walls, drawn as a light bar across them.
        x0 = min(room.door[0], cell[0])
        ax.add_patch(
            Rectangle(
                (x0 + 0.3, cell[1] - 0.3),
                abs(room.door[0] - cell[0]) + 0.4,
                0.6,
                facecolor="#fbfbfb",
                edgecolor="none",
                zorder=2,
            )
        )
    for name, (x, y) in (("T1", layout.cans[0]), ("T2", layout.cans[1])):
        ax.add_patch(Circle((x, y), 0.42, facecolor="#ffe9a8", edgecolor="#8a6d00", zorder=3))
        ax.text(x, y, name, ha="center", va="center", fontsize=7, zorder=4)
    x, y = layout.dump
    ax.add_patch(Circle((x, y), 0.46, facecolor="#d9ead3", edgecolor="#38761d", zorder=3))
    ax.text(x, y, "Dump", ha="center", va="center", fontsize=6, zorder=4)
    ax.set_xlim(-1, max(room.x1 for room in layout.rooms) + 1)
    ax.set_ylim(max(room.y1 for room in layout.rooms) + 1, -1)  # y grows southwards
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def draw_paths(
    ax: Axes,
    paths: Sequence[Sequence[Sequence[int]]],
    *,
    labels: Sequence[str] | None = None,
) -> None:
    """Each robot's path of cells as a line with arrows, offset a little per robot so that
    shared stretches stay visible; its start marked with a disc."""
    n = len(paths)
    for k, path in enumerate(paths):
        if not path:
            continue
        shift = (k - (n - 1) / 2) * 0.18
        xs = [cell[0] + shift for cell in path]
        ys = [cell[1] + shift for cell in path]
        colour = ROBOT_COLOURS[k % len(ROBOT_COLOURS)]
        label = labels[k] if labels is not None else f"A{k + 1}"
        ax.plot(xs, ys, color=colour, linewidth=1.8, alpha=0.85, label=label, zorder=5)
        for i in range(len(xs) - 1):
            ax.annotate(
                "",
                xy=((xs[i] + xs[i + 1]) / 2, (ys[i] + ys[i + 1]) / 2),
                xytext=(xs[i], ys[i]),
                arrowprops={"arrowstyle": "->", "color": colour, "lw": 1.2},
                zorder=6,
            )
        ax.plot(xs[0], ys[0], "o", color=colour, markersize=7, zorder=7)
        ax.text(xs[0] + 0.35, ys[0], f"A{k + 1}", color=colour, fontsize=7, va="center", zorder=7)


def served_labels(served: Sequence[int], robots: int) -> list[str]:
    """Per robot, which cans it served: ``"A1: T2"``, ``"A2: T1"``, ``"A1: T1, T2"``."""
    labels = []
    for robot in range(1, robots + 1):
        cans = [f"T{k + 1}" for k, who in enumerate(served) if who == robot]
        labels.append(f"A{robot}: {', '.join(cans) if cans else 'nothing'}")
    return labels


def draw_policy(
    ax: Axes, paths: Sequence[Sequence[Sequence[int]]], served: Sequence[int], *, title: str = ""
) -> None:
    """The map, every robot's route and which cans it served (the paper's Figure 2)."""
    draw_map(ax)
    draw_paths(ax, paths, labels=served_labels(served, len(paths)))
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.02), ncol=2, fontsize=7, frameon=False)
    if title:
        ax.set_title(title, fontsize=9)
