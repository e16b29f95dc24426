"""Figures of a run: the arena, obstacles in black, the vehicles' tracks dotted, goals numbered
(the view of the paper's Fig. 2/3), and with targets their true paths and the fused tracks with
their 2-sigma ellipses. Drawing only: the data come from the caller."""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.collections import PathCollection  # noqa: E402
import numpy as np  # noqa: E402

from vehicles.geometry import FieldOfView  # noqa: E402
from vehicles.scenario import Scenario, VehicleKind  # noqa: E402

#: the figures' size (inches): the arena square, the legend beside it
FIGURE_SIZE_IN = (8.5, 6.0)
VEHICLE_COLOURS = {"uav": "magenta", "ugv": "tab:blue"}
#: the targets' true paths; the fused tracks, by track id (cycled)
TARGET_COLOUR = "tab:red"
TRACK_COLOURS = ("tab:orange", "tab:brown", "tab:purple", "tab:olive", "tab:cyan", "tab:pink")


def draw_arena(ax, scenario: Scenario, obstacle_zorder: int = 3, goals: bool = True) -> None:
    """The true obstacles filled black and (``goals``) the goals as numbered stars."""
    for ob in scenario.obstacles:
        xs, ys = ob.polygon().exterior.xy
        ax.fill(xs, ys, color="black", zorder=obstacle_zorder)
    if goals:
        draw_numbered(ax, [g.position_m for g in scenario.goals], "goals, numbered in order",
                      marker="*", color="gold", markersize=14)


def draw_numbered(ax, points_m: Sequence[Sequence[float]], label: str, marker: str,
                  color: str, markersize: float) -> None:
    """Points ((x, y) each) drawn with ``marker`` and numbered from 1, one legend entry."""
    for i, xy in enumerate(points_m, start=1):
        ax.plot(*xy, marker=marker, color=color, markersize=markersize, markeredgecolor="k",
                zorder=6, linestyle="none", label=label if i == 1 else None)
        ax.annotate(str(i), xy, textcoords="offset points", xytext=(6, 6))


def track_colour(track_id: int) -> str:
    """The colour of a fused track in the figures (by its id)."""
    return TRACK_COLOURS[int(track_id) % len(TRACK_COLOURS)]


def draw_targets(ax, truth_paths_m: Sequence[np.ndarray],
                 track_positions_m: Mapping[int, np.ndarray],
                 ellipses_m: Mapping[int, np.ndarray],
                 numbers: Sequence[int] = ()) -> None:
    """The targets' true paths (each (K, 2), a thin red line from a hollow circle at its
    start, ``T<number>`` written there: ``numbers[k]``, else k + 1), each fused track's
    positions ((N, 2) per track id, dots in the track's colour, ``#<id>`` written at the last)
    and outlines ((M, 2) per track id: 2-sigma ellipses, in the same colours; the caller
    leaves out those of tracks that no longer know where their target is)."""
    for k, path in enumerate(truth_paths_m):
        path = np.asarray(path, dtype=float).reshape(-1, 2)
        if not len(path):
            continue
        label = "targets' true paths (o: start, Tn: target n)" if k == 0 else None
        ax.plot(path[:, 0], path[:, 1], "-", color=TARGET_COLOUR, linewidth=0.8, zorder=5,
                label=label)
        ax.plot(*path[0], "o", markerfacecolor="none", markeredgecolor=TARGET_COLOUR,
                markersize=6, zorder=5)
        number = numbers[k] if k < len(numbers) else k + 1
        ax.annotate(f"T{number}", path[0], textcoords="offset points", xytext=(-14, 4),
                    fontsize=7, color=TARGET_COLOUR)
    for k, (track_id, xy) in enumerate(sorted(track_positions_m.items())):
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        if not len(xy):
            continue
        colour = track_colour(track_id)
        ax.scatter(xy[:, 0], xy[:, 1], s=6, color=colour, linewidths=0, zorder=6,
                   label="fused target tracks (#n: track n)" if k == 0 else None)
        ax.annotate(f"#{track_id}", xy[-1], textcoords="offset points", xytext=(4, -8),
                    fontsize=7, color=colour)
    for k, (track_id, outline) in enumerate(sorted(ellipses_m.items())):
        outline = np.asarray(outline, dtype=float).reshape(-1, 2)
        ax.plot(outline[:, 0], outline[:, 1], "-", color=track_colour(track_id),
                linewidth=0.8, zorder=6, label="a track's 2-sigma ellipse" if k == 0 else None)


def draw_stall(ax, xy_m: Sequence[float]) -> None:
    """Where the rover stalled (the mission ended on it): a red cross."""
    ax.plot(*xy_m, "X", color="red", markersize=11, markeredgecolor="k", zorder=7,
            linestyle="none", label="stalled here (the mission ended)")


def draw_sensor_views(ax, scenario: Scenario,
                      poses: Mapping[str, tuple[float, float, float]],
                      colours: Mapping[str, str]) -> None:
    """Each vehicle at its pose (x, y, yaw_rad) with what its sensor covers there: the rover's
    forward wedge, the copter's footprint disc."""
    for vehicle, (x, y, yaw) in poses.items():
        spec = scenario.vehicles.get(vehicle)
        if spec is None:
            continue
        colour = colours[vehicle]
        if spec.kind is VehicleKind.ROVER:
            wedge = FieldOfView.from_sensor(spec.sensor).polygon(x, y, yaw)
            ax.fill(*wedge.exterior.xy, color=colour, alpha=0.25, linewidth=0, zorder=3,
                    label=f"{vehicle}'s sensor view")
        else:
            ax.add_patch(plt.Circle((x, y), spec.sensor.range_m, color=colour, alpha=0.12,
                                    linewidth=0, zorder=3,
                                    label=f"{vehicle}'s sensor footprint"))
        ax.plot(x, y, "o", color=colour, markersize=5, zorder=5, linestyle="none",
                label=f"{vehicle} at the figure's time")


def finish_axes(ax, scenario: Scenario, title: str) -> None:
    """The arena's extent, equal axes in metres, the title, a legend if anything is labelled."""
    w, h = scenario.world.size_m
    ax.set_xlim(0, w)
    ax.set_ylim(0, h)
    ax.set_aspect("equal")
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.set_title(title)
    if ax.get_legend_handles_labels()[0]:  # beside the arena, where it hides nothing
        legend = ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7,
                           framealpha=0.8)
        for handle in legend.legend_handles:  # faint, tiny points made readable in the key
            if isinstance(handle, PathCollection):
                handle.set_sizes([12.0])
                handle.set_alpha(1.0)
    ax.grid(alpha=0.3)


def draw_route(ax, scenario: Scenario, tracks_m: Mapping[str, np.ndarray],
               waypoints_m: Sequence[tuple[float, float]] = ()) -> None:
    """The arena with ``tracks_m`` (name -> (N, 2) array of x, y) and, where given, the
    waypoints they flew in place of the scenario's goals (which such a flight does not fly)."""
    draw_arena(ax, scenario, goals=not waypoints_m)
    if waypoints_m:
        draw_numbered(ax, waypoints_m, "waypoints, numbered in order", marker="X",
                      color="lightgrey", markersize=9)
    for name, track in tracks_m.items():
        track = np.asarray(track).reshape(-1, 2)
        if len(track):
            ax.plot(track[:, 0], track[:, 1], ":", color=VEHICLE_COLOURS.get(name, None),
                    linewidth=2, label=f"{name}'s path")


def plot_run(scenario: Scenario, tracks_m: Mapping[str, np.ndarray], path: Path,
             waypoints_m: Sequence[tuple[float, float]] = (), title: str = "") -> Path:
    """Write a PNG of :func:`draw_route` to ``path`` and return it."""
    fig, ax = plt.subplots(figsize=FIGURE_SIZE_IN, dpi=110)
    try:
        draw_route(ax, scenario, tracks_m, waypoints_m)
        finish_axes(ax, scenario, title or scenario.name)
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, bbox_inches="tight")
    finally:
        plt.close(fig)
    return path
