"""Figures of simulated runs: the vehicle's trajectory against the pipe and the tracking error.

These reproduce the paper's Figs. 10-15 (Section IV): a plan view of the trajectory with the pipe,
and the distance between the trajectory and the pipe's axis over time.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from sonarlab.errors import ConfigError

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

__all__ = ["track", "tracking_error"]

_TRACK_COLUMNS = ("t_ns", "x_m", "y_m")


def _need(track: pd.DataFrame, columns: tuple[str, ...]) -> None:
    missing = [c for c in columns if c not in track.columns]
    if missing:
        raise ConfigError(
            f"the track lacks column(s) {', '.join(missing)}",
            hint="pass the track of a simulated run (columns t_ns, x_m, y_m, yaw_rad, e_traj_m)",
        )


def track(
    track: pd.DataFrame,
    pipe_xy: npt.ArrayLike,
    *,
    title: str | None = None,
    figsize: tuple[float, float] = (6.4, 6.4),
) -> Figure:
    """Plan view of a simulated run: the trajectory against the pipe (paper Figs. 10, 12, 14).

    The simulator's frame has ``x`` north and ``y`` east (yaw from north towards east), so the
    map is drawn as a chart is: east to the right, north up. A turn to starboard is then a
    clockwise turn on the figure (drawing ``x`` to the right and ``y`` up would mirror it).

    Args:
        track: The vehicle's track, one row per time step: ``t_ns`` (ns), ``x_m`` (north),
            ``y_m`` (east), in metres in the scene's frame.
        pipe_xy: The pipe's axis as a polyline, float[n, 2] of (x north, y east) in metres.
        title: Figure title (default: ``trajectory against the pipe``).
        figsize: Figure size in inches.

    Returns:
        A figure with one axes in metres at equal aspect, east (``y_m``) across and north
        (``x_m``) up: the pipe (thick grey; left out when ``pipe_xy`` is empty), the trajectory
        (blue) and its start (a circle) and end (a square).

    Raises:
        ConfigError: a column is missing or ``pipe_xy`` is not (n, 2).
    """
    from matplotlib.figure import Figure  # noqa: PLC0415 - matplotlib is loaded only for figures

    _need(track, _TRACK_COLUMNS)
    pipe = np.asarray(pipe_xy, dtype=np.float64)
    if pipe.ndim != 2 or pipe.shape[1] != 2:
        raise ConfigError(f"pipe_xy must have shape (n, 2) in metres, got {pipe.shape}")
    north = track["x_m"].to_numpy(np.float64)
    east = track["y_m"].to_numpy(np.float64)
    fig = Figure(figsize=figsize, layout="constrained")
    ax = fig.add_subplot()
    if len(pipe):
        ax.plot(
            pipe[:, 1], pipe[:, 0], color="0.45", linewidth=6, alpha=0.6, solid_capstyle="round", label="pipe"
        )
    ax.plot(east, north, color="tab:blue", linewidth=1.5, label="vehicle trajectory")
    if len(north):
        ax.plot(east[:1], north[:1], "o", color="tab:blue", markersize=7, label="start")
        ax.plot(east[-1:], north[-1:], "s", color="tab:blue", markersize=6, label="end")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east, y (m)")
    ax.set_ylabel("north, x (m)")
    ax.set_title(title or "trajectory against the pipe")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return fig


def tracking_error(
    track: pd.DataFrame, *, title: str | None = None, figsize: tuple[float, float] = (7.0, 3.6)
) -> Figure:
    """Tracking error over time (paper Figs. 11, 13, 15).

    Args:
        track: The vehicle's track with ``t_ns`` (ns since the epoch) and ``e_traj_m``, the signed
            distance from the vehicle to the pipe's axis in metres.
        title: Figure title (default: ``tracking error``).
        figsize: Figure size in inches.

    Returns:
        A figure of ``e_traj_m`` (m; positive with the vehicle to the right of the pipe, looking
        along it) against the time since the first row (s), with the zero line.

    Raises:
        ConfigError: a column is missing.
    """
    from matplotlib.figure import Figure  # noqa: PLC0415

    _need(track, ("t_ns", "e_traj_m"))
    t_ns = track["t_ns"].to_numpy(np.int64)
    t_s = (t_ns - t_ns[0]) / 1e9 if len(t_ns) else np.zeros(0)
    err = track["e_traj_m"].to_numpy(np.float64)
    fig = Figure(figsize=figsize, layout="constrained")
    ax = fig.add_subplot()
    ax.axhline(0.0, color="0.5", linewidth=0.8)
    ax.plot(t_s, err, color="tab:red", linewidth=1.2)
    ax.set_xlabel("time since start (s)")
    ax.set_ylabel("tracking error e_traj (m, + = right of the pipe)")
    ax.set_title(title or "tracking error")
    ax.grid(True, alpha=0.3)
    return fig
