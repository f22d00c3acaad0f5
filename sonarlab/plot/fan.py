"""One scan drawn as a fan in the scan plane (the view of Barat & Rendas, Fig. 2).

The scan plane is seen from behind the vehicle: ``x`` is the across-track distance in metres,
starboard (positive angles) to the right; ``y`` is the depth below the sonar in metres, growing
downward. Sample ``k`` of a ping at angle ``theta`` lies at range ``r = range_start_m + k *
range_step_m``, at ``x = r sin(theta)``, ``y = r cos(theta)``: angle 0, the sonar axis, points
straight down.

matplotlib is imported only when a fan is drawn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Final

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.collections import QuadMesh

    from sonarlab.types import Scan

__all__ = ["FanGeometry", "draw_fan", "fan_geometry"]

_DEFAULT_WIDTH_RAD: Final = math.radians(1.0)
"""Angular width of a ping's cell when the scan's spacing cannot be measured (one ping)."""
_GAP_FACTOR: Final = 3.0
"""An angular step this many times the median step is a gap, left blank rather than smeared."""

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True, eq=False)
class FanGeometry:
    """A scan's fan as cells for :func:`matplotlib.axes.Axes.pcolormesh`.

    Attributes:
        x: float64 ``(rows + 1, samples + 1)`` cell corners across track, metres (starboard +).
        y: Likewise, depth below the sonar, metres (positive downward).
        values: float32 ``(rows, samples)`` intensities, NaN past each ping's ``n_samples`` and in
            gap rows.
        in_metres: False when the log gives no range step: the range unit is then one sample.
    """

    x: FloatArray
    y: FloatArray
    values: npt.NDArray[np.float32]
    in_metres: bool


def fan_geometry(scan: Scan) -> FanGeometry:
    """Cell edges of a scan's fan, for :func:`matplotlib.axes.Axes.pcolormesh`.

    Pings are sorted by angle. A ping's cell reaches halfway to its neighbours; at the sector's
    ends, and across angular gaps wider than three median steps, it reaches half a median step and
    a blank (NaN) row fills the gap. The range grid is the scan's median ``range_start_m`` and
    ``range_step_m`` (a scan ends at a change of range settings, so these are the scan's own).

    Args:
        scan: The scan to draw; it must hold at least one ping.

    Returns:
        The cell corners, the intensities and the range unit (see :class:`FanGeometry`).

    Raises:
        ValueError: if the scan has no pings.
    """
    pings = scan.pings
    if len(pings) == 0:
        raise ValueError(f"scan {scan.index} has no pings to draw")
    order = np.argsort(pings.angle_rad, kind="stable")
    angles = pings.angle_rad[order]
    values = pings.intensities[order]
    if values.shape[1] == 0:
        values = np.full((len(angles), 1), np.nan, np.float32)

    steps = np.diff(angles)
    positive = steps[steps > 0]
    spacing = float(np.median(positive)) if positive.size else _DEFAULT_WIDTH_RAD
    big = np.flatnonzero(steps > _GAP_FACTOR * spacing)
    rights = np.empty_like(angles)
    rights[:-1] = 0.5 * (angles[:-1] + angles[1:])
    rights[-1] = angles[-1] + 0.5 * spacing
    rights[big] = angles[big] + 0.5 * spacing
    edges = np.concatenate([[angles[0] - 0.5 * spacing], rights])
    # After a gap at j: a blank cell from R_j to L_{j+1}, then ping j + 1 from L_{j+1}.
    edges = np.insert(edges, big + 2, angles[big + 1] - 0.5 * spacing)
    values = np.insert(values, big + 1, np.float32(np.nan), axis=0)

    step_all = pings.range_step_m[np.isfinite(pings.range_step_m)]
    in_metres = bool(step_all.size)
    step = float(np.median(step_all)) if in_metres else 1.0
    start_all = pings.range_start_m[np.isfinite(pings.range_start_m)]
    start = float(np.median(start_all)) if start_all.size and in_metres else 0.0
    n_samples = values.shape[1]
    r_edges = np.maximum(start + (np.arange(n_samples + 1) - 0.5) * step, 0.0)

    x = np.sin(edges)[:, None] * r_edges[None, :]
    y = np.cos(edges)[:, None] * r_edges[None, :]
    return FanGeometry(x, y, values, in_metres)


def draw_fan(
    ax: Axes,
    scan: Scan,
    *,
    vmax: float | None = None,
    cmap: str = "viridis",
    axis_line: bool = True,
    pipe_angle_rad: float | None = None,
) -> QuadMesh:
    """Draw one scan as a fan of intensities in the scan plane.

    ``x`` is across-track (metres, starboard positive, to the right); ``y`` is depth below the
    sonar (metres, the axis grows downward). The sonar axis (angle 0) is a red line, as in the
    paper's Fig. 2; ``pipe_angle_rad`` adds a dashed line from the sonar along the pipe centre's
    angle. Samples past a ping's ``n_samples`` are NaN and left transparent. When the log gives no
    range step, ranges are in samples and the axes say so.

    Args:
        ax: Axes to draw on; its labels, aspect (equal) and y direction (down) are set.
        scan: The scan to draw (at least one ping).
        vmax: Top of the colour scale; None for the scan's largest finite intensity.
        cmap: A matplotlib colormap name.
        axis_line: Draw the sonar axis as a red line.
        pipe_angle_rad: The pipe centre's angle (scan convention: + = starboard), or None.

    Returns:
        The :class:`~matplotlib.collections.QuadMesh` of intensities, for ``fig.colorbar``.

    Raises:
        ValueError: if the scan has no pings.

    Example:
        >>> fig, ax = plt.subplots()  # doctest: +SKIP
        >>> fig.colorbar(draw_fan(ax, scan, pipe_angle_rad=0.1), ax=ax, label="intensity")
    """
    fan = fan_geometry(scan)
    x, y, values, in_metres = fan.x, fan.y, fan.values, fan.in_metres
    masked = np.ma.masked_invalid(values)
    if vmax is None and masked.count():
        vmax = float(masked.max())
    mesh = ax.pcolormesh(x, y, masked, cmap=cmap, vmax=vmax, shading="flat", rasterized=True)
    reach = float(np.hypot(x, y).max())
    if axis_line:
        ax.plot([0.0, 0.0], [0.0, reach], color="red", linewidth=1.5, label="sonar axis")
    if pipe_angle_rad is not None and math.isfinite(pipe_angle_rad):
        from matplotlib import patheffects  # noqa: PLC0415

        ax.plot(
            [0.0, reach * math.sin(pipe_angle_rad)],
            [0.0, reach * math.cos(pipe_angle_rad)],
            color="white",
            linestyle="--",
            linewidth=1.5,
            label="pipe centre",
            # A dark edge keeps the white line visible on bright echoes and in the (white) legend.
            path_effects=[patheffects.withStroke(linewidth=3.0, foreground="black")],
        )
    unit = "m" if in_metres else "samples"
    ax.set_xlabel(f"across-track ({unit}), starboard →")
    ax.set_ylabel(f"depth below sonar ({unit})")
    ax.set_aspect("equal")
    if not ax.yaxis_inverted():
        ax.invert_yaxis()
    return mesh
