"""What the annotator reads from a scan's echoes: the band that holds them, a colour scale, a snap.

Pure numpy over one :class:`~sonarlab.types.Scan` (no I/O, no matplotlib), so the annotator's
view and its help are tested and measured without a window.

- :func:`echo_band`: the ranges (and depths) that hold the returns, from a little above the
  first strong return to a little below the seabed, across the sector; the annotator opens
  zoomed on it.
- :func:`colour_limits`: the scan's own intensity percentiles, for a colour scale that shows the
  echo rather than the scan's brightest speckle.
- :func:`snap`: the pipe centre's angle near a click, from the echo under it (see the function
  for the rule and ``benchmarks/bench_annotate.py`` for how close it comes to the truth).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Final

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from sonarlab.types import Scan

__all__ = [
    "SNAP_RADIUS_M",
    "SNAP_RADIUS_RAD",
    "EchoBand",
    "Snap",
    "colour_limits",
    "echo_band",
    "ping_ranges",
    "snap",
]

FloatArray = npt.NDArray[np.float64]

STRONG_FRACTION: Final = 0.3
"""A strong return rises this fraction of the way from the scan's noise (median) to its peak
(99.5th percentile)."""
BAND_MARGIN: Final = 0.1
"""The band reaches this fraction of its own height beyond the returns, above and below."""
SNAP_RADIUS_RAD: Final = math.radians(2.5)
"""How far in angle from a click the snap looks (either way)."""
SNAP_RADIUS_M: Final = 0.15
"""How far in range from a click the snap looks (either way), metres (in samples: 10)."""
_SNAP_EDGE: Final = 0.2
"""The pipe's leading edge: the first sample above this fraction of the strongest return near
the click."""
_SNAP_CONTRAST: Final = 5.0
"""The strongest return near a click must exceed this many times the scan's noise (median + 1)
for the click to snap; else the click is placed where it is."""
_SNAP_PINGS: Final = 2
"""Pings either side of the leading edge's apex that the snap's energy-weighted angle averages."""


@dataclass(frozen=True, slots=True)
class EchoBand:
    """Where a scan's returns lie: in range (the rectified view) and in depth (the fan).

    Attributes:
        near_m: Nearest range of the band (metres, or samples without a range step).
        far_m: Farthest range of the band.
        top_m: Shallowest depth of the band below the sonar (``range * cos(angle)``).
        bottom_m: Deepest depth of the band.
        found: False when the scan holds no strong return: the band is then the whole range.
    """

    near_m: float
    far_m: float
    top_m: float
    bottom_m: float
    found: bool


@dataclass(frozen=True, slots=True)
class Snap:
    """Where a click snapped to.

    Attributes:
        angle_rad: The pipe centre's angle (scan convention, + = starboard).
        range_m: Range of the echo's leading edge at its apex (metres, or samples).
    """

    angle_rad: float
    range_m: float


def ping_ranges(scan: Scan) -> tuple[FloatArray, bool]:
    """Range of each sample column of a scan, and whether it is in metres (else in samples).

    The scan's median ``range_start_m`` and ``range_step_m`` (a scan ends at a change of range
    settings, so they are the scan's own), as :func:`sonarlab.plot.fan.fan_geometry` uses.
    """
    pings = scan.pings
    steps = pings.range_step_m[np.isfinite(pings.range_step_m)]
    n = pings.intensities.shape[1]
    if not steps.size:
        return np.arange(n, dtype=np.float64), False
    starts = pings.range_start_m[np.isfinite(pings.range_start_m)]
    start = float(np.median(starts)) if starts.size else 0.0
    return start + np.arange(n, dtype=np.float64) * float(np.median(steps)), True


def _noise_and_peak(values: npt.NDArray[np.float32]) -> tuple[float, float]:
    finite = values[np.isfinite(values)]
    if not finite.size:
        return 0.0, 0.0
    noise, peak = np.percentile(finite, [50.0, 99.5])
    return float(noise), float(peak)


def _smooth_rows(values: npt.NDArray[np.float32], width: int) -> FloatArray:
    """Running mean along each row over ``width`` samples (NaN as 0), same shape."""
    filled = np.nan_to_num(values.astype(np.float64), nan=0.0)
    c = np.zeros((filled.shape[0], filled.shape[1] + 1))
    np.cumsum(filled, axis=1, out=c[:, 1:])
    half = width // 2
    k = np.arange(filled.shape[1])
    hi = np.minimum(k + half + 1, filled.shape[1])
    lo = np.maximum(k - half, 0)
    return np.asarray((c[:, hi] - c[:, lo]) / (hi - lo)[None, :], dtype=np.float64)


def echo_band(scan: Scan) -> EchoBand:
    """The band of ranges that holds a scan's returns, and the depths it spans in the fan.

    A strong return is a sample whose running mean over three samples rises
    :data:`STRONG_FRACTION` of the way from the scan's median (its water) to its 99.5th
    percentile, and the scan has one only when that percentile stands out of the water at all
    (:data:`_SNAP_CONTRAST` times its median). For each ping, its first and last strong
    samples bound its returns (the top of a pipe or the seabed, and the seabed's tail); the band
    runs from the nearest first one to the
    farthest last one, widened by :data:`BAND_MARGIN` of its height on both sides, and clipped to
    the ranges the pings cover. Its depths are those of the same samples, ``range * cos(angle)``.

    Args:
        scan: The scan (at least one ping).

    Returns:
        The band; the whole range (``found`` False) when nothing stands out of the noise.
    """
    ranges, _ = ping_ranges(scan)
    values = scan.pings.intensities
    angles = scan.pings.angle_rad
    lo_r, hi_r = float(ranges[0]) if ranges.size else 0.0, float(ranges[-1]) if ranges.size else 1.0
    cos_all = np.cos(angles)
    whole = EchoBand(
        lo_r,
        hi_r,
        float(lo_r * max(cos_all.min(initial=1.0), 0.0)),
        float(hi_r * max(cos_all.max(initial=1.0), 0.0)),
        False,
    )
    noise, peak = _noise_and_peak(values)
    if not ranges.size or peak < _SNAP_CONTRAST * (noise + 1.0):
        return whole  # nothing stands out of the water
    threshold = noise + STRONG_FRACTION * (peak - noise)
    strong = _smooth_rows(values, 3) >= threshold
    has = strong.any(axis=1)
    if not has.any():
        return whole
    first = np.argmax(strong[has], axis=1)
    last = strong.shape[1] - 1 - np.argmax(strong[has][:, ::-1], axis=1)
    near, far = ranges[first], ranges[last]
    cos_has = np.cos(angles[has])
    top, bottom = near * cos_has, far * cos_has
    r0, r1 = float(near.min()), float(far.max())
    d0, d1 = float(top.min()), float(bottom.max())
    step = float(ranges[1] - ranges[0]) if ranges.size > 1 else 1.0
    pad_r = max(BAND_MARGIN * (r1 - r0), 3 * step)
    pad_d = max(BAND_MARGIN * (d1 - d0), 3 * step)
    return EchoBand(
        max(r0 - pad_r, lo_r),
        min(r1 + pad_r, hi_r),
        max(d0 - pad_d, 0.0),
        d1 + pad_d,
        True,
    )


def colour_limits(
    scan: Scan, band: EchoBand | None = None, percentiles: tuple[float, float] = (1.0, 99.5)
) -> tuple[float, float]:
    """A colour scale stretched to a scan's own intensities: two percentiles of its samples.

    The low end is a percentile of all the scan's samples (its water), the high end one of the
    samples within ``band`` when given (its echoes: over the whole scan, mostly water, the high
    percentile would saturate every echo alike and hide a pipe among the seabed).

    Args:
        scan: The scan.
        band: Its :func:`echo_band`, or None for all its samples.
        percentiles: Lower and upper percentile, in [0, 100].

    Returns:
        ``(vmin, vmax)`` in raw intensity units, ``vmax > vmin`` (``(0, 1)`` for a scan without
        a finite sample).
    """
    values = scan.pings.intensities
    finite = values[np.isfinite(values)]
    if not finite.size:
        return 0.0, 1.0
    lo = float(np.percentile(finite, percentiles[0]))
    upper = finite
    if band is not None and band.found:
        ranges, _ = ping_ranges(scan)
        inside = (ranges >= band.near_m) & (ranges <= band.far_m)
        echoes = values[:, inside]
        echoes = echoes[np.isfinite(echoes)]
        upper = echoes if echoes.size else finite
    hi = float(np.percentile(upper, percentiles[1]))
    if not hi > lo:
        hi = lo + 1.0
    return lo, hi


def snap(
    scan: Scan,
    angle_rad: float,
    range_m: float,
    *,
    radius_rad: float = SNAP_RADIUS_RAD,
    radius_m: float = SNAP_RADIUS_M,
) -> Snap | None:
    """The pipe centre near a click, from the strongest return around it.

    Within ``radius_rad`` and ``radius_m`` of the click, the strongest return sets a level (a
    fifth of it); the pipe's top faces the sonar, so its echo's leading edge (the first sample
    above that level, ping by ping) comes nearest the sonar at the pipe's centre. The angle is
    the mean of the angles of the pings within two steps of that apex, weighted by their echo
    energy over the edge (from one sample before it to two after): a single ping's brightness
    is speckle (fully developed speckle varies by a factor of ten between neighbouring pings),
    the energy spread over the pings that see the pipe is not.

    Args:
        scan: The scan clicked on.
        angle_rad: The click's angle (scan convention).
        range_m: The click's range (metres, or samples when the log gives no range step).
        radius_rad: How far in angle to look, either way.
        radius_m: How far in range to look, either way (at least three samples; ten samples
            without a range step).

    Returns:
        Where to place the mark, or None when nothing near the click stands out of the scan's
        noise (:data:`_SNAP_CONTRAST` times its median): the click is then placed as it is.
    """
    pings = scan.pings
    if len(pings) == 0 or not (math.isfinite(angle_rad) and math.isfinite(range_m)):
        return None
    ranges, in_metres = ping_ranges(scan)
    if not ranges.size:
        return None
    step = float(ranges[1] - ranges[0]) if ranges.size > 1 else 1.0
    reach = max(radius_m, 3 * step) if in_metres else max(10.0, 3 * step)
    order = np.argsort(pings.angle_rad, kind="stable")
    angles = pings.angle_rad[order]
    values = np.nan_to_num(pings.intensities[order].astype(np.float64), nan=0.0)
    near_a = np.abs(angles - angle_rad) <= radius_rad
    near_r = np.abs(ranges - range_m) <= reach
    if not near_a.any() or not near_r.any():
        return None
    window = np.where(near_a[:, None] & near_r[None, :], values, 0.0)
    strongest = float(window.max())
    noise, _ = _noise_and_peak(pings.intensities)
    if strongest < _SNAP_CONTRAST * (noise + 1.0):
        return None
    above = window > _SNAP_EDGE * strongest
    has = above.any(axis=1)
    first = np.where(has, np.argmax(above, axis=1), above.shape[1])
    apex = int(np.argmin(first))
    j = int(first[apex])
    lo, hi = max(0, apex - _SNAP_PINGS), min(len(angles), apex + _SNAP_PINGS + 1)
    energy = window[lo:hi, max(0, j - 1) : j + 3].sum(axis=1)
    total = float(energy.sum())
    centre = float((angles[lo:hi] * energy).sum() / total) if total > 0 else float(angles[apex])
    return Snap(centre, float(ranges[j]))
