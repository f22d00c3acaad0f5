"""Figures of the criterion against the labels: eps against the pipe angle, eps over time.

:func:`eps_angle` is the paper's Fig. 16 (Section V): eps of each scan against the angular position
of the pipe centre marked by hand, with wrong left/right indications drawn as ``+``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from sonarlab.errors import ConfigError

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from sonarlab.evaluate import Evaluation

__all__ = ["EPS_LABEL", "EPS_UNITS", "eps_angle", "eps_label_for", "series"]

EPS_LABEL = r"$\varepsilon = D(v_+\|\hat{p}_1) - D(v_-\|\hat{p}_1)$ (nats)"
"""Axis label of eps; the unit is that of the divergence (nats for ``kl``, the paper's)."""

EPS_UNITS: Final[dict[str, str]] = {
    "kl": "nats",
    "symmetric_kl": "nats",
    "js": "nats",
    "hellinger": "dimensionless",
    "chi2": "dimensionless",
}
"""Unit of eps for each divergence of :data:`sonarlab.criterion.DIVERGENCES`."""


def eps_label_for(divergence: str) -> str:
    """The eps axis label for a divergence: :data:`EPS_LABEL` for ``kl``, else D named, with its unit.

    Raises:
        ConfigError: the divergence is unknown.
    """
    if divergence == "kl":
        return EPS_LABEL
    unit = EPS_UNITS.get(divergence)
    if unit is None:
        raise ConfigError(f"unknown divergence {divergence!r}", hint=f"choose from {', '.join(EPS_UNITS)}")
    return rf"$\varepsilon = D(v_+\|\hat{{p}}_1) - D(v_-\|\hat{{p}}_1)$, D = {divergence} ({unit})"


_JOINED = ("eps", "pipe_angle_rad", "evaluable", "correct")
_RESULTS = ("t_start_ns", "t_end_ns", "eps")


def _need(frame: pd.DataFrame, columns: tuple[str, ...], what: str, hint: str) -> None:
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise ConfigError(f"{what}; the frame lacks {', '.join(missing)}", hint=hint)


def _joined(data: Evaluation | pd.DataFrame) -> pd.DataFrame:
    import pandas as pd  # noqa: PLC0415

    frame = data if isinstance(data, pd.DataFrame) else data.joined
    _need(
        frame,
        _JOINED,
        "eps_angle needs an Evaluation or its joined frame",
        "pass sonarlab.evaluate(results, labels)",
    )
    return frame


def _plot_misses(ax: Axes, x: np.ndarray[Any, Any], eps: np.ndarray[Any, Any]) -> None:
    """The wrong signs as red ``+``, one marker per miss (the paper's Fig. 16 style)."""
    ax.plot(
        x,
        eps,
        linestyle="none",
        marker="+",
        markersize=10,
        markeredgewidth=1.8,
        color="tab:red",
        label=f"wrong sign ({len(x)})",
    )


def _mid_s(scans: pd.DataFrame, t0_ns: int) -> np.ndarray[Any, np.dtype[np.float64]]:
    """Mid-times of the scans (rows with ``t_start_ns``, ``t_end_ns``) in seconds since ``t0_ns``."""
    start = scans["t_start_ns"].to_numpy(np.int64) - t0_ns
    end = scans["t_end_ns"].to_numpy(np.int64) - t0_ns
    return np.asarray((start + end) / 2e9, dtype=np.float64)


def eps_angle(
    data: Evaluation | pd.DataFrame,
    *,
    eps_label: str = EPS_LABEL,
    title: str | None = None,
    figsize: tuple[float, float] = (7.0, 4.8),
) -> Figure:
    """The error signal eps against the labelled pipe angle, wrong signs as ``+`` (paper Fig. 16).

    Args:
        data: An :class:`~sonarlab.evaluate.Evaluation`, or its ``joined`` frame (columns
            ``eps``, ``pipe_angle_rad`` in radians, ``evaluable``, ``correct``).
        eps_label: Label of the eps axis (change the unit for a divergence other than KL).
        title: Figure title; default: the evaluation's headline when ``data`` is an Evaluation.
        figsize: Figure size in inches.

    Returns:
        A figure with one axes: correct signs as blue dots, wrong signs as red ``+`` (one marker
        per miss), scans not evaluated (dead band, centre) as grey ``x``; angles in degrees, + =
        starboard. Scans without an angle (side-only labels) cannot be placed and are counted
        in the legend.
    """
    from matplotlib.figure import Figure  # noqa: PLC0415 - matplotlib is loaded only for figures

    frame = _joined(data)
    deg = np.degrees(frame["pipe_angle_rad"].to_numpy(np.float64))
    eps = frame["eps"].to_numpy(np.float64)
    evaluable = frame["evaluable"].to_numpy(bool)
    correct = frame["correct"].to_numpy(bool)
    placed = np.isfinite(deg) & np.isfinite(eps)
    good = placed & evaluable & correct
    bad = placed & evaluable & ~correct
    other = placed & ~evaluable
    fig = Figure(figsize=figsize, layout="constrained")
    ax = fig.add_subplot()
    ax.axhline(0.0, color="0.5", linewidth=0.8)
    ax.axvline(0.0, color="0.5", linewidth=0.8)
    ax.plot(
        deg[good],
        eps[good],
        linestyle="none",
        marker="o",
        markersize=4,
        color="tab:blue",
        label=f"correct sign ({int(good.sum())})",
    )
    _plot_misses(ax, deg[bad], eps[bad])
    if other.any():
        ax.plot(
            deg[other],
            eps[other],
            linestyle="none",
            marker="x",
            markersize=4,
            color="0.6",
            label=f"not evaluated ({int(other.sum())})",
        )
    unplaced = int((evaluable & ~np.isfinite(deg)).sum())
    if unplaced:
        ax.plot([], [], linestyle="none", label=f"side-only labels, not shown ({unplaced})")
    ax.set_xlabel("pipe centre angle θ_pipe (deg, + = starboard)")
    ax.set_ylabel(eps_label)
    headline = getattr(data, "headline", None)
    ax.set_title(title or (headline() if callable(headline) else "eps against the pipe angle"))
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return fig


def series(
    results: pd.DataFrame,
    labels: pd.DataFrame | None = None,
    *,
    eps_label: str = EPS_LABEL,
    title: str | None = None,
    figsize: tuple[float, float] = (9.0, 5.5),
    **evaluate_options: Any,
) -> Figure:
    """The error signal eps of every scan over time, with the labels below it on the same time axis.

    Args:
        results: Per-scan results of :func:`sonarlab.replay`.
        labels: Labels (as from ``LabelStore.labels``), or None for eps alone.
        eps_label: Label of the eps axis.
        title: Figure title.
        figsize: Figure size in inches.
        **evaluate_options: Passed to :func:`sonarlab.evaluate` to mark the misses
            (``label_set``, ``dead_band_rad``).

    Returns:
        A figure with eps (top; misses as red ``+``, the bootstrap interval shaded when the
        results have one) and, with labels, the labelled pipe angle in degrees (bottom;
        side-only labels as triangles at ±1°, absent and unusable as grey ``x`` on 0); times in
        seconds since the first scan starts.

    Raises:
        ConfigError: ``results`` lack ``t_start_ns``, ``t_end_ns`` or ``eps``.
    """
    from matplotlib.figure import Figure  # noqa: PLC0415

    from sonarlab.evaluate import evaluate  # noqa: PLC0415

    _need(results, _RESULTS, "series needs per-scan replay results", "pass sonarlab.replay(log, model)")
    t0 = int(results["t_start_ns"].min()) if len(results) else 0
    mid = _mid_s(results, t0)
    eps = results["eps"].to_numpy(np.float64)
    fig = Figure(figsize=figsize, layout="constrained")
    if labels is None:
        ax_eps = fig.add_subplot()
        ax_lab: Axes | None = None
    else:
        ax_eps, ax_lab = fig.subplots(2, 1, sharex=True, height_ratios=[3, 2])
    ax_eps.axhline(0.0, color="0.5", linewidth=0.8)
    ax_eps.plot(mid, eps, color="tab:blue", linewidth=1.0, marker=".", markersize=4, label="eps per scan")
    if "eps_low" in results.columns and np.isfinite(results["eps_low"].to_numpy(np.float64)).any():
        ax_eps.fill_between(
            mid,
            results["eps_low"].to_numpy(np.float64),
            results["eps_high"].to_numpy(np.float64),
            color="tab:blue",
            alpha=0.15,
            label="bootstrap interval",
        )
    ax_eps.set_ylabel(eps_label)
    ax_eps.grid(True, alpha=0.3)
    if ax_lab is not None and labels is not None:
        ev = evaluate(results, labels, **evaluate_options)
        _plot_misses(ax_eps, _mid_s(ev.misses, t0), ev.misses["eps"].to_numpy(np.float64))
        lab = labels if ev.label_set is None else labels[labels["label_set"] == ev.label_set]
        t_lab = (lab["t_ns"].to_numpy(np.int64) - t0) / 1e9
        kind = lab["kind"].to_numpy(object)
        angle = np.degrees(lab["pipe_angle_rad"].to_numpy(np.float64))
        side = lab["side"].to_numpy(object)
        has_angle = (kind == "pipe_angle") & np.isfinite(angle)
        ax_lab.axhline(0.0, color="0.5", linewidth=0.8)
        ax_lab.plot(
            t_lab[has_angle],
            angle[has_angle],
            linestyle="none",
            marker="o",
            markersize=4,
            color="tab:green",
            label="pipe angle",
        )
        right = (kind == "side_only") & (side == "right")
        left = (kind == "side_only") & (side == "left")
        none = np.isin(kind, ["absent", "unusable"])
        for mask, y, marker, color, name in (
            (right, 1.0, "^", "tab:green", "side only: right"),
            (left, -1.0, "v", "tab:olive", "side only: left"),
            (none, 0.0, "x", "0.5", "absent / unusable"),
        ):
            if mask.any():
                ax_lab.plot(
                    t_lab[mask],
                    np.full(int(mask.sum()), y),
                    linestyle="none",
                    marker=marker,
                    color=color,
                    label=name,
                )
        if ev.dead_band_rad > 0:
            band = math.degrees(ev.dead_band_rad)
            ax_lab.axhspan(-band, band, color="0.85", label="dead band")
        ax_lab.set_ylabel("label: pipe angle (deg)")
        ax_lab.set_xlabel("time since first scan (s)")
        ax_lab.grid(True, alpha=0.3)
        ax_lab.legend(loc="best", fontsize="x-small")
        ax_eps.set_title(title or f"eps over time; {ev.headline()}")
    else:
        ax_eps.set_xlabel("time since first scan (s)")
        ax_eps.set_title(title or "eps over time")
    ax_eps.legend(loc="best", fontsize="x-small")
    return fig
