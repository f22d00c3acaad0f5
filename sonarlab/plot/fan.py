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
from typing import TYPE_CHECKING, Any, Final

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.collections import QuadMesh

    from sonarlab.types import Scan

__all__ = ["FanGeometry", "draw_fan", "draw_rectified", "fan_geometry", "fan_limits"]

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
        angle_edges_rad: float64 ``(rows + 1,)`` the rows' angular edges (scan convention), the
            same for both views.
        range_edges_m: float64 ``(samples + 1,)`` the samples' range edges (metres, or samples).
    """

    x: FloatArray
    y: FloatArray
    values: npt.NDArray[np.float32]
    in_metres: bool
    angle_edges_rad: FloatArray
    range_edges_m: FloatArray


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
    return FanGeometry(x, y, values, in_metres, np.asarray(edges, np.float64), r_edges)


def draw_fan(
    ax: Axes,
    scan: Scan,
    *,
    vmin: float | None = None,
    vmax: float | None = None,
    cmap: str = "viridis",
    axis_line: bool = True,
    pipe_angle_rad: float | None = None,
    geometry: FanGeometry | None = None,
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
        vmin: Bottom of the colour scale; None for the scan's smallest finite intensity.
        vmax: Top of the colour scale; None for the scan's largest finite intensity.
        cmap: A matplotlib colormap name.
        axis_line: Draw the sonar axis as a red line.
        pipe_angle_rad: The pipe centre's angle (scan convention: + = starboard), or None.
        geometry: The scan's :func:`fan_geometry`, when the caller has it already.

    Returns:
        The :class:`~matplotlib.collections.QuadMesh` of intensities, for ``fig.colorbar``.

    Raises:
        ValueError: if the scan has no pings.

    Example:
        >>> fig, ax = plt.subplots()  # doctest: +SKIP
        >>> fig.colorbar(draw_fan(ax, scan, pipe_angle_rad=0.1), ax=ax, label="intensity")
    """
    fan, masked, vmax = _cells(scan, geometry, vmax)
    x, y, in_metres = fan.x, fan.y, fan.in_metres
    mesh = ax.pcolormesh(x, y, masked, cmap=cmap, vmin=vmin, vmax=vmax, shading="flat", rasterized=True)
    reach = float(np.hypot(x, y).max())
    if axis_line:
        ax.plot([0.0, 0.0], [0.0, reach], color="red", linewidth=1.5, label="sonar axis")
    if pipe_angle_rad is not None and math.isfinite(pipe_angle_rad):
        ax.plot(
            [0.0, reach * math.sin(pipe_angle_rad)],
            [0.0, reach * math.cos(pipe_angle_rad)],
            label="pipe centre",
            **_PIPE_STYLE,
            path_effects=_pipe_edge(),
        )
    unit = "m" if in_metres else "samples"
    ax.set_xlabel(f"across-track ({unit}), starboard →")
    ax.set_ylabel(f"depth below sonar ({unit})")
    ax.set_aspect("equal")
    if not ax.yaxis_inverted():
        ax.invert_yaxis()
    return mesh


def _cells(
    scan: Scan, geometry: FanGeometry | None, vmax: float | None
) -> tuple[FanGeometry, np.ma.MaskedArray[Any, np.dtype[np.float32]], float | None]:
    """The scan's geometry, its intensities with NaN masked, and the top of the colour scale."""
    fan = fan_geometry(scan) if geometry is None else geometry
    masked = np.ma.masked_invalid(fan.values)
    if vmax is None and masked.count():
        vmax = float(masked.max())
    return fan, masked, vmax


_PIPE_STYLE: Final[dict[str, Any]] = {"color": "white", "linestyle": "--", "linewidth": 1.5}


def _pipe_edge() -> list[Any]:
    """A dark edge that keeps the white pipe line visible on bright echoes and in a (white) legend."""
    from matplotlib import patheffects  # noqa: PLC0415

    return [patheffects.withStroke(linewidth=3.0, foreground="black")]


def draw_rectified(
    ax: Axes,
    scan: Scan,
    *,
    vmin: float | None = None,
    vmax: float | None = None,
    cmap: str = "viridis",
    axis_line: bool = True,
    pipe_angle_rad: float | None = None,
    geometry: FanGeometry | None = None,
) -> QuadMesh:
    """Draw one scan rectified: head angle across (degrees, starboard right), range down.

    The same cells as :func:`draw_fan` (the same angular edges, gaps left blank), on a grid of
    angle against range, so a pipe is as wide as the pings that see it wherever it lies in the
    fan. The sonar axis is a red vertical line at 0; ``pipe_angle_rad`` a dashed one.

    Args:
        ax: Axes to draw on; its labels and y direction (range grows downward) are set.
        scan: The scan to draw (at least one ping).
        vmin: Bottom of the colour scale; None for the scan's smallest finite intensity.
        vmax: Top of the colour scale; None for the scan's largest.
        cmap: A matplotlib colormap name.
        axis_line: Draw the sonar axis as a red line.
        pipe_angle_rad: The pipe centre's angle (scan convention), or None.
        geometry: The scan's :func:`fan_geometry`, when the caller has it already.

    Returns:
        The :class:`~matplotlib.collections.QuadMesh` of intensities.

    Raises:
        ValueError: if the scan has no pings.
    """
    fan, masked, vmax = _cells(scan, geometry, vmax)
    degrees = np.degrees(fan.angle_edges_rad)
    mesh = ax.pcolormesh(
        degrees, fan.range_edges_m, masked.T, cmap=cmap, vmin=vmin, vmax=vmax, shading="flat", rasterized=True
    )
    if axis_line:
        ax.axvline(0.0, color="red", linewidth=1.5, label="sonar axis")
    if pipe_angle_rad is not None and math.isfinite(pipe_angle_rad):
        ax.axvline(
            math.degrees(pipe_angle_rad), label="pipe centre", **_PIPE_STYLE, path_effects=_pipe_edge()
        )
    unit = "m" if fan.in_metres else "samples"
    ax.set_xlabel("head angle (°), starboard →")
    ax.set_ylabel(f"range ({unit})")
    ax.set_xlim(float(degrees[0]), float(degrees[-1]))
    ax.set_ylim(float(fan.range_edges_m[-1]), float(fan.range_edges_m[0]))
    return mesh


def fan_limits(
    geometry: FanGeometry, top_m: float | None = None, bottom_m: float | None = None
) -> tuple[float, float, float, float]:
    """The part of a fan between two depths: ``(x_min, x_max, depth_top, depth_bottom)``.

    Across track, the extent of the fan's cells that reach into the depth band; with no band
    (None), the whole fan.

    Args:
        geometry: The scan's :func:`fan_geometry`.
        top_m: Shallowest depth shown (metres, or samples), or None for the sonar.
        bottom_m: Deepest depth shown, or None for the fan's deepest point.
    """
    x, y = geometry.x, geometry.y
    top = float(y.min()) if top_m is None else float(top_m)
    bottom = float(y.max()) if bottom_m is None else float(bottom_m)
    # Cell corners in the band, and the points where the fan's radial edges cross its depths.
    inside = (y >= top) & (y <= bottom)
    xs = [x[inside]]
    for row in (0, -1):
        angle = float(geometry.angle_edges_rad[row])
        if abs(angle) < math.pi / 2:
            reach = float(geometry.range_edges_m[-1])
            for depth in (top, bottom):
                r = depth / max(math.cos(angle), 1e-9)
                if r <= reach:
                    xs.append(np.array([r * math.sin(angle)]))
    across = np.concatenate(xs)
    if not across.size:
        return float(x.min()), float(x.max()), top, bottom
    return float(across.min()), float(across.max()), top, bottom
