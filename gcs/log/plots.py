"""Figures of a run: the arena, obstacles in black, the vehicles' tracks dotted, goals numbered
(the view of the paper's Fig. 2/3). Drawing only: the data come from the caller."""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from vehicles.scenario import Scenario  # noqa: E402

VEHICLE_COLOURS = {"uav": "magenta", "ugv": "tab:blue"}


def draw_arena(ax, scenario: Scenario, obstacle_zorder: int = 3) -> None:
    """The true obstacles filled black and the goals as numbered stars."""
    for ob in scenario.obstacles:
        xs, ys = ob.polygon().exterior.xy
        ax.fill(xs, ys, color="black", zorder=obstacle_zorder)
    for i, g in enumerate(scenario.goals, start=1):
        ax.plot(*g.position_m, marker="*", color="gold", markersize=14, markeredgecolor="k",
                zorder=6)
        ax.annotate(str(i), g.position_m, textcoords="offset points", xytext=(6, 6))


def finish_axes(ax, scenario: Scenario, title: str) -> None:
    """The arena's extent, equal axes in metres, the title, a legend if anything is labelled."""
    w, h = scenario.world.size_m
    ax.set_xlim(0, w)
    ax.set_ylim(0, h)
    ax.set_aspect("equal")
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.set_title(title)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize=7, framealpha=0.8)
    ax.grid(alpha=0.3)


def plot_run(scenario: Scenario, tracks_m: Mapping[str, np.ndarray], path: Path,
             waypoints_m: Sequence[tuple[float, float]] = (), title: str = "") -> Path:
    """Write a PNG of the arena with ``tracks_m`` (name -> (N, 2) array of x, y)."""
    fig, ax = plt.subplots(figsize=(6, 6), dpi=110)
    draw_arena(ax, scenario)
    if waypoints_m:
        wp = np.asarray(waypoints_m)
        ax.plot(wp[:, 0], wp[:, 1], "x", color="grey", label="waypoints")
    for name, track in tracks_m.items():
        track = np.asarray(track).reshape(-1, 2)
        if len(track):
            ax.plot(track[:, 0], track[:, 1], ":", color=VEHICLE_COLOURS.get(name, None),
                    linewidth=2, label=name)
    finish_axes(ax, scenario, title or scenario.name)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
