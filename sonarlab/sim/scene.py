"""The simulated world: a seabed plane, a pipe along a polyline, seabed texture regions.

Frame: ``x`` north, ``y`` east, ``z`` up, in metres (a right-handed horizontal frame seen from
above with yaw measured from north towards east, as a compass does). The seabed is the plane
``z = gx * x + gy * y`` (flat when the slope is 0). The pipe is a cylinder of diameter
``pipe_diameter_m`` whose axis follows the polyline ``pipe_xy`` at a constant height above the
seabed, so that a fraction ``burial`` of its diameter lies below the seabed (0: proud, 1: fully
buried).

Seabed reflectivity comes in regions: the base seabed everywhere, and optionally a *change*
region on one side of the pipe only, from a given distance along it (Barat & Rendas, Fig. 14).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt

__all__ = [
    "PATHS",
    "Material",
    "PathName",
    "Scene",
    "pipe_path",
    "project_on_polyline",
]

FloatArray = npt.NDArray[np.float64]
PathName = Literal["straight", "right-angle", "s-curve", "none"]
PATHS: tuple[PathName, ...] = ("straight", "right-angle", "s-curve", "none")
Side = Literal["left", "right"]
_PROJECT_BUDGET = 1 << 20  # points x segments per block of project_on_polyline


@dataclass(frozen=True, slots=True)
class Material:
    """How a surface echoes (the shape of its return around the first strong range).

    Attributes:
        reflectivity: Mean echo amplitude at normal incidence, in 8-bit intensity units.
        rise_m: Standard deviation of the Gaussian leading edge of the echo, in metres.
        decay_m: Length of the exponential trailing edge (penetration, volume scattering), in m.
        roughness: Standard deviation of the natural log of the ping-to-ping amplitude factor
            (texture), dimensionless (0: uniform).
        incidence_exponent: Amplitude goes as ``cos(incidence) ** incidence_exponent``.
    """

    reflectivity: float
    rise_m: float
    decay_m: float
    roughness: float
    incidence_exponent: float


@dataclass(frozen=True, slots=True, eq=False)
class Scene:
    """Seabed, pipe and texture regions.

    Attributes:
        pipe_xy: float64[n, 2] pipe axis polyline (x north, y east), metres; empty: no pipe.
        pipe_diameter_m: Pipe diameter in metres.
        burial: Fraction of the diameter below the seabed, in [0, 1).
        slope_gx: Seabed gradient dz/dx (dimensionless).
        slope_gy: Seabed gradient dz/dy (dimensionless).
        pipe: The pipe's material.
        seabed: The base seabed's material.
        change: Material of the one-sided change region, or None.
        change_side: Side of the pipe holding the change region, looking along the polyline.
        change_start_m: Distance along the pipe (from its first vertex) where the region begins.
    """

    pipe_xy: FloatArray
    pipe_diameter_m: float
    burial: float
    slope_gx: float
    slope_gy: float
    pipe: Material
    seabed: Material
    change: Material | None = None
    change_side: Side = "right"
    change_start_m: float = math.inf
    _seg: tuple[FloatArray, FloatArray, FloatArray, FloatArray] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        xy = np.asarray(self.pipe_xy, dtype=np.float64).reshape(-1, 2)
        object.__setattr__(self, "pipe_xy", xy)
        object.__setattr__(self, "_seg", _segments(xy))

    @property
    def has_pipe(self) -> bool:
        """Whether the scene holds a pipe (a polyline of at least two vertices)."""
        return bool(self.pipe_xy.shape[0] >= 2)

    @property
    def radius_m(self) -> float:
        """Pipe radius in metres."""
        return 0.5 * self.pipe_diameter_m

    def seabed_z(self, x: npt.ArrayLike, y: npt.ArrayLike) -> FloatArray:
        """Seabed height (m) at horizontal positions ``x``, ``y`` (m)."""
        return np.asarray(self.slope_gx * np.asarray(x) + self.slope_gy * np.asarray(y), dtype=np.float64)

    @property
    def seabed_normal(self) -> FloatArray:
        """Unit upward normal of the seabed plane, float64[3]."""
        n = np.array([-self.slope_gx, -self.slope_gy, 1.0])
        return np.asarray(n / np.linalg.norm(n), dtype=np.float64)

    @property
    def axis_height_m(self) -> float:
        """Height of the pipe axis above the seabed, in metres (negative when mostly buried)."""
        return self.radius_m * (1.0 - 2.0 * self.burial)

    def pipe_axis_3d(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The pipe axis as 3-D segments: starts float64[K, 3], unit directions [K, 3], lengths [K].

        The segments are extended by one radius at inner joints, so that a turn leaves no gap.
        """
        xy = self.pipe_xy
        z = self.seabed_z(xy[:, 0], xy[:, 1]) + self.axis_height_m
        pts = np.column_stack([xy, z])
        start, stop = pts[:-1].copy(), pts[1:].copy()
        vec = stop - start
        length = np.linalg.norm(vec, axis=1)
        unit = vec / length[:, None]
        a = self.radius_m
        k = len(length)
        ext_start = np.where(np.arange(k) > 0, a, 0.0)
        ext_stop = np.where(np.arange(k) < k - 1, a, 0.0)
        start -= unit * ext_start[:, None]
        return start, unit, length + ext_start + ext_stop

    def region_params(self, x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Seabed reflectivity, decay length (m) and roughness at points ``x``, ``y`` (m).

        Returns arrays of the points' shape; the change region (if any) overrides the base
        seabed on its side of the pipe from ``change_start_m`` along it.
        """
        shape = np.shape(x)
        refl = np.full(shape, self.seabed.reflectivity)
        decay = np.full(shape, self.seabed.decay_m)
        rough = np.full(shape, self.seabed.roughness)
        if self.change is None or not self.has_pipe or not math.isfinite(self.change_start_m):
            return refl, decay, rough
        s, lateral = project_on_polyline(self.pipe_xy, np.ravel(x), np.ravel(y))
        right = lateral > 0
        on_side = right if self.change_side == "right" else ~right
        inside = (on_side & (s >= self.change_start_m)).reshape(shape)
        refl[inside] = self.change.reflectivity
        decay[inside] = self.change.decay_m
        rough[inside] = self.change.roughness
        return refl, decay, rough

    def distance_to_pipe(self, x: npt.ArrayLike, y: npt.ArrayLike) -> FloatArray:
        """Horizontal distance (m) from points to the pipe axis polyline (NaN without a pipe)."""
        xa, ya = np.ravel(np.asarray(x, dtype=np.float64)), np.ravel(np.asarray(y, dtype=np.float64))
        if not self.has_pipe:
            return np.full(np.shape(x), np.nan)
        _, lateral = project_on_polyline(self.pipe_xy, xa, ya)
        return np.abs(lateral).reshape(np.shape(x))

    def crossing(
        self, px: FloatArray, py: FloatArray, ux: FloatArray, uy: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Where the horizontal lines ``p + s u`` cross the pipe axis (vectorized over lines).

        Args:
            px: float64[m] x of each line's origin (m).
            py: float64[m] y of each line's origin (m).
            ux: float64[m] x of each line's unit direction.
            uy: float64[m] y of each line's unit direction.

        Returns:
            ``(s, cx, cy)``: the signed distance along each line to the crossing nearest its
            origin (m), and the crossing point (m); NaN where a line crosses no segment.
        """
        m = px.shape[0]
        if not self.has_pipe:
            nan = np.full(m, np.nan)
            return nan, nan.copy(), nan.copy()
        a, _, seg, _ = self._seg
        # Solve p + s u = a_k + t seg_k for (s, t), for every line and segment.
        det = ux[:, None] * (-seg[None, :, 1]) - uy[:, None] * (-seg[None, :, 0])
        rx = a[None, :, 0] - px[:, None]
        ry = a[None, :, 1] - py[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (rx * (-seg[None, :, 1]) - ry * (-seg[None, :, 0])) / det
            t = (ux[:, None] * ry - uy[:, None] * rx) / det
        ok = (np.abs(det) > 1e-12) & (t >= 0.0) & (t <= 1.0)
        score = np.where(ok, np.abs(s), np.inf)
        k = np.argmin(score, axis=1)
        rows = np.arange(m)
        best = s[rows, k]
        found = np.isfinite(score[rows, k])
        best = np.where(found, best, np.nan)
        return best, px + best * ux, py + best * uy


def _segments(xy: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Segment starts, ends, vectors and cumulative start distances of a polyline."""
    if xy.shape[0] < 2:
        empty = np.zeros((0, 2))
        return empty, empty, empty, np.zeros(0)
    a, b = xy[:-1], xy[1:]
    seg = b - a
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(seg, axis=1))[:-1]])
    return a, b, seg, cum


def project_on_polyline(xy: FloatArray, x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Along-track distance and signed lateral offset of points relative to a polyline.

    Args:
        xy: float64[n, 2] polyline vertices (m), n >= 2.
        x: float64[m] point x (m).
        y: float64[m] point y (m).

    Returns:
        ``(s, lateral)``: distance (m) along the polyline from its first vertex to the nearest
        point, and the signed distance (m) to it, positive when the point lies to the right of
        the polyline looking along it (east of a pipe running north).
    """
    a, _, seg, cum = _segments(xy)
    # In blocks of points, so that the [points, segments] temporaries stay small (a 10-minute
    # track against a 600-segment s-curve would otherwise need several 60 MB arrays).
    block = max(1, _PROJECT_BUDGET // max(1, seg.shape[0]))
    if x.shape[0] > block:
        parts = [
            project_on_polyline(xy, x[i : i + block], y[i : i + block]) for i in range(0, x.shape[0], block)
        ]
        return np.concatenate([q[0] for q in parts]), np.concatenate([q[1] for q in parts])
    seg_len2 = np.maximum((seg**2).sum(axis=1), 1e-300)
    qx = x[:, None] - a[None, :, 0]
    qy = y[:, None] - a[None, :, 1]
    t = np.clip((qx * seg[None, :, 0] + qy * seg[None, :, 1]) / seg_len2[None, :], 0.0, 1.0)
    dx = qx - t * seg[None, :, 0]
    dy = qy - t * seg[None, :, 1]
    dist2 = dx**2 + dy**2
    k = np.argmin(dist2, axis=1)
    rows = np.arange(x.shape[0])
    tk = t[rows, k]
    seg_len = np.sqrt(seg_len2[k])
    s = cum[k] + tk * seg_len
    cross = seg[k, 0] * qy[rows, k] - seg[k, 1] * qx[rows, k]
    # Right of the path (clockwise from its direction, seen from above with x north, y east).
    lateral = np.sqrt(dist2[rows, k]) * np.where(cross >= 0, 1.0, -1.0)
    return s, lateral


def pipe_path(
    name: PathName,
    *,
    length_m: float,
    turn_at_m: float = 20.0,
    turn_direction: int = 1,
    turn_radius_m: float = 0.0,
    curve_amplitude_m: float = 1.0,
    curve_wavelength_m: float = 20.0,
    start_x_m: float = -5.0,
) -> FloatArray:
    """The pipe axis polyline for a named path, starting at ``(start_x_m, 0)`` heading north.

    Args:
        name: ``straight`` (along x), ``right-angle`` (along x to ``turn_at_m``, then a 90 degree
            turn to starboard for ``turn_direction = 1``, to port for -1), ``s-curve``
            (``y = A sin(2 pi x / wavelength)``), ``none`` (no pipe: empty).
        length_m: Total length in metres (from ``start_x_m``).
        turn_at_m: x (m) of the right-angle turn.
        turn_direction: +1 turn towards east (starboard of a vehicle going north), -1 west.
        turn_radius_m: Radius of the turn's arc in metres (0: a sharp corner); the arc is tangent
            to both legs, which would meet at ``(turn_at_m, 0)``.
        curve_amplitude_m: S-curve amplitude in metres.
        curve_wavelength_m: S-curve wavelength in metres.
        start_x_m: x (m) of the first vertex.

    Returns:
        float64[n, 2] vertices (m).
    """
    if name == "none":
        return np.zeros((0, 2))
    end = start_x_m + length_m
    if name == "straight":
        return np.array([[start_x_m, 0.0], [end, 0.0]])
    if name == "right-angle":
        rest = max(end - turn_at_m, 1.0)
        r = min(max(turn_radius_m, 0.0), turn_at_m - start_x_m, rest)
        phi = np.linspace(0.0, 0.5 * math.pi, max(2, int(r / 0.1)) + 1) if r > 0 else np.zeros(1)
        arc = np.column_stack([turn_at_m - r + r * np.sin(phi), turn_direction * r * (1.0 - np.cos(phi))])
        return np.vstack([[start_x_m, 0.0], arc, [turn_at_m, turn_direction * rest]])
    xs = np.linspace(start_x_m, end, max(int(length_m / 0.1), 2) + 1)
    return np.column_stack([xs, curve_amplitude_m * np.sin(2 * math.pi * xs / curve_wavelength_m)])
