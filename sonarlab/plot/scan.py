"""Figures of one scan: the fan image, example profiles, and the symbol histograms.

:func:`scan` is the view of the paper's Figs. 2 and 17; :func:`profiles` that of Figs. 3 and 4
(returns from the pipe and from the seabed); :func:`hist` shows the half-scan histograms ``v+``
and ``v-`` beside the bottom distribution ``p1`` that eq. 6 compares them with.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from sonarlab.errors import ConfigError

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

    from sonarlab.criterion import BottomModel, CriterionOptions, ScanResult
    from sonarlab.types import Scan

__all__ = ["hist", "profiles", "scan"]

INTENSITY_LABEL = "intensity (raw device units)"


def _field(obj: object, name: str) -> Any:
    if obj is None:
        return None
    if isinstance(obj, Mapping):
        return obj.get(name)
    getter = getattr(obj, "get", None)  # a pandas row
    if callable(getter) and not hasattr(obj, name):
        return getter(name)
    return getattr(obj, name, None)


def _float(value: object) -> float:
    try:
        out = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return math.nan
    return out


def _side_word(sign: float) -> str:
    return "starboard" if sign > 0 else ("port" if sign < 0 else "on the axis")


def scan(
    scan: Scan,
    *,
    result: ScanResult | Mapping[str, Any] | pd.Series[Any] | None = None,
    label: float | Mapping[str, Any] | Any | None = None,
    vmax: float | None = None,
    cmap: str = "viridis",
    figsize: tuple[float, float] = (6.4, 5.2),
    eps_unit: str | None = None,
) -> Figure:
    """One scan as a fan image with the sonar axis, the marked pipe centre and eps (Figs. 2, 17).

    Args:
        scan: The scan (at least one ping).
        result: Its criterion result: a :class:`~sonarlab.criterion.ScanResult` or a row of
            :func:`sonarlab.replay`'s frame (anything with ``eps``); eps goes in the title.
        label: The pipe centre: an angle in radians (+ = starboard), or a label row with
            ``pipe_angle_rad``, ``side`` and ``kind`` (as from ``LabelStore.labels``).
        vmax: Top of the colour scale (raw intensity units); None: the scan's maximum.
        cmap: A matplotlib colormap name.
        figsize: Figure size in inches.
        eps_unit: Unit of eps in the title (``nats`` for the KL divergence; see
            :data:`sonarlab.plot.evaluation.EPS_UNITS`); None or ``dimensionless``: none shown.

    Returns:
        A figure with the fan (across-track and depth in metres, or samples when the log gives no
        range step), the sonar axis in red, the pipe centre dashed, a colour bar of intensity, and
        a title with the scan index, eps and the labelled side; ``wrong sign`` is added when eps
        disagrees with the label.
    """
    from matplotlib.figure import Figure  # noqa: PLC0415 - matplotlib is loaded only for figures

    from sonarlab.plot.fan import draw_fan  # noqa: PLC0415

    if isinstance(label, (int, float, np.integer, np.floating)):  # numpy scalars too
        angle, side, kind = float(label), None, "pipe_angle"
    else:
        angle = _float(_field(label, "pipe_angle_rad"))
        side, kind = _field(label, "side"), _field(label, "kind")
    fig = Figure(figsize=figsize, layout="constrained")
    ax = fig.add_subplot()
    mesh = draw_fan(ax, scan, vmax=vmax, cmap=cmap, pipe_angle_rad=angle if math.isfinite(angle) else None)
    fig.colorbar(mesh, ax=ax, label=INTENSITY_LABEL, shrink=0.8)
    parts = [f"scan {scan.index}"]
    eps = _float(_field(result, "eps")) if result is not None else math.nan
    if result is not None:
        unit = "" if eps_unit in (None, "dimensionless") else f" {eps_unit}"
        parts.append(f"ε = {eps:+.3f}{unit}" if math.isfinite(eps) else "ε undefined")
    label_sign = 0.0
    if math.isfinite(angle):
        label_sign = math.copysign(1.0, angle) if angle != 0 else 0.0
        parts.append(f"pipe at {math.degrees(angle):+.1f}° ({_side_word(label_sign)})")
    elif side in ("left", "right", "center"):
        label_sign = {"left": -1.0, "right": 1.0, "center": 0.0}[str(side)]
        parts.append(f"pipe to the {side}")
    elif kind in ("absent", "unusable"):
        parts.append(f"label: {kind}")
    if math.isfinite(eps) and eps != 0 and label_sign != 0 and math.copysign(1.0, eps) != label_sign:
        parts.append("wrong sign")
    # Two lines: the scan and its eps, then the label; on one line the title outgrows the figure.
    title = " · ".join(parts[:2]) + ("\n" + " · ".join(parts[2:]) if len(parts) > 2 else "")
    ax.set_title(title)
    ax.legend(loc="lower right", fontsize="x-small")
    return fig


def _ranges(scan: Scan) -> tuple[np.ndarray[Any, np.dtype[np.float64]], str]:
    pings = scan.pings
    steps = pings.range_step_m[np.isfinite(pings.range_step_m)]
    n = pings.max_samples
    if not steps.size:
        return np.arange(n, dtype=np.float64), "range (samples)"
    starts = pings.range_start_m[np.isfinite(pings.range_start_m)]
    start = float(np.median(starts)) if starts.size else 0.0
    return start + np.arange(n, dtype=np.float64) * float(np.median(steps)), "range (m)"


def profiles(
    scan: Scan,
    pipe_angle_rad: float,
    *,
    n: int = 3,
    pipe_width_rad: float = math.radians(3.0),
    figsize: tuple[float, float] = (9.0, 3.8),
) -> Figure:
    """Example profiles from the pipe and from the seabed (paper Figs. 3 and 4).

    The pings nearest the pipe centre's angle stand for pipe returns; the ``n`` pings farthest
    from it in angle (at least ``pipe_width_rad`` away) stand for seabed returns.

    Args:
        scan: The scan.
        pipe_angle_rad: Angle of the pipe centre (radians, + = starboard), e.g. from a label.
        n: How many profiles in each panel (>= 1).
        pipe_width_rad: Pings within this angle of the pipe centre count as pipe returns; seabed
            examples are taken outside it (radians).
        figsize: Figure size in inches.

    Returns:
        A figure with two panels sharing the intensity axis: ``pipe`` and ``seabed`` profiles,
        intensity (raw units) against range (m, or samples when the log gives no range step),
        each line labelled with its ping angle in degrees.

    Raises:
        ConfigError: ``n`` < 1, the angle is not finite or the scan has no pings.
    """
    from matplotlib.figure import Figure  # noqa: PLC0415

    if n < 1 or not math.isfinite(pipe_angle_rad) or scan.n_pings == 0:
        raise ConfigError(
            f"profiles need n >= 1, a finite pipe angle and a scan with pings; got n={n}, "
            f"angle={pipe_angle_rad!r} rad, {scan.n_pings} pings in scan {scan.index}",
            hint="pass n >= 1 and the pipe centre's angle in radians (e.g. from the scan's label)",
        )
    pings = scan.pings
    off = np.abs(pings.angle_rad - pipe_angle_rad)
    order = np.argsort(off, kind="stable")
    near = order[:n]
    far_pool = order[off[order] > pipe_width_rad]
    far = far_pool[::-1][:n]
    r, r_label = _ranges(scan)
    fig = Figure(figsize=figsize, layout="constrained")
    ax_pipe, ax_bed = fig.subplots(1, 2, sharey=True)
    for ax, chosen, name in ((ax_pipe, near, "pipe"), (ax_bed, far, "seabed")):
        for i in chosen:
            ax.plot(r, pings.intensities[i], linewidth=1.0, label=f"{math.degrees(pings.angle_rad[i]):+.1f}°")
        ax.set_xlabel(r_label)
        ax.set_title(f"{name} returns (scan {scan.index})")
        ax.grid(True, alpha=0.3)
        if len(chosen):
            ax.legend(title="ping angle", fontsize="x-small", title_fontsize="x-small")
        else:
            ax.text(0.5, 0.5, "no ping this far from the pipe", ha="center", transform=ax.transAxes)
    ax_pipe.set_ylabel(INTENSITY_LABEL)
    ax_bed.set_ylabel(INTENSITY_LABEL)
    ax_bed.yaxis.label.set_visible(False)
    fig.suptitle(f"profiles near the pipe centre ({math.degrees(pipe_angle_rad):+.1f}°) and far from it")
    return fig


def hist(
    model: BottomModel,
    scan: Scan,
    *,
    options: CriterionOptions | None = None,
    figsize: tuple[float, float] = (7.5, 4.2),
) -> Figure:
    """The symbol histograms of a scan's halves, ``v+`` and ``v-``, beside ``p̂1`` (eq. 2, 6).

    Args:
        model: The bottom model (features, quantizer, ``p1``).
        scan: The scan.
        options: Criterion options (the axis margin decides the halves); None: the model's.
        figsize: Figure size in inches.

    Returns:
        A figure of grouped bars over the ``L`` symbols: ``v+`` (starboard half), ``v-`` (port
        half) and ``p̂1``, probability against symbol index; the title gives both divergences and
        eps in nats (for the KL divergence).
    """
    from matplotlib.figure import Figure  # noqa: PLC0415

    v_pos, v_neg = model.histograms(scan, options)
    result = model.evaluate_scan(scan, options)
    n_sym = model.n_symbols
    x = np.arange(n_sym)
    width = 0.27
    fig = Figure(figsize=figsize, layout="constrained")
    ax = fig.add_subplot()
    ax.bar(
        x - width,
        np.nan_to_num(v_pos),
        width,
        color="tab:orange",
        label=f"v+ starboard ({result.n_pos} pings)",
    )
    ax.bar(x, np.nan_to_num(v_neg), width, color="tab:purple", label=f"v- port ({result.n_neg} pings)")
    ax.bar(x + width, model.p1, width, color="0.55", label="p̂1 seabed")
    ax.set_xticks(x)
    ax.set_xlabel("symbol a_j (index)")
    ax.set_ylabel("probability (fraction of pings)")
    div = (options or model.options).divergence
    if math.isfinite(result.eps):
        ax.set_title(
            f"scan {scan.index}: D(v+‖p̂1) = {result.d_pos:.3f}, D(v-‖p̂1) = {result.d_neg:.3f}, "
            f"ε = {result.eps:+.3f} ({div})"
        )
    else:
        ax.set_title(f"scan {scan.index}: no eps ({result.reason})")
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return fig
