"""The scans of a log as a table: one row per scan, for listing and export.

A scan's angles are reported as the span it sweeps, not as the smallest and largest of its
wrapped angles: a sector across the +-180 degree seam (a sonar looking up, or a mounting whose
zero is behind the head) runs from ``177.3`` to ``-177.0`` degrees, 5.7 degrees wide, where the
extremes of the wrapped angles would say ``-180 .. 177.3``. The span is read off the scan's
unwrapped angles (consecutive angles more than half a turn apart are a crossing of the seam, as
scan assembly counts turns), so it also holds for a continuous scan that turns a full circle.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Literal

import numpy as np

from sonarlab.angles import wrap

if TYPE_CHECKING:
    from collections.abc import Iterable

    import numpy.typing as npt
    import pandas as pd

    from sonarlab.types import Scan

__all__ = ["ANGLE_DECIMALS", "angle_span_deg", "scan_table", "scanning_mode"]

ANGLE_DECIMALS = 6
"""Decimals of a degree that tables of angles are written with: 1e-6 degree, far finer than any
sonar's angle step, so that float noise (``0.8999999999999949``) stays out of CSV and JSON."""

COLUMNS = (
    "index",
    "t_start_ns",
    "t_end_ns",
    "n_pings",
    "angle_start_deg",
    "angle_end_deg",
    "angle_width_deg",
    "angle_min_deg",
    "angle_max_deg",
    "direction",
    "complete",
    "start_reason",
    "end_reason",
)


def angle_span_deg(angle_rad: npt.ArrayLike) -> tuple[float, float, float]:
    """The span that a sequence of angles sweeps: ``(start, end, width)`` in degrees.

    Args:
        angle_rad: Angles in radians in the scan convention, in sweep (time) order.

    Returns:
        ``start`` and ``end`` in [-180, 180): going from ``start`` towards positive angles (to
        starboard) by ``width`` degrees reaches ``end``, and every angle lies on the way.
        ``width`` is at least 0 and may reach or pass 360 for a scan that turns a full circle
        or more. NaN for no angles.
    """
    a = np.asarray(angle_rad, np.float64)
    if a.size == 0:
        return math.nan, math.nan, math.nan
    u = np.unwrap(wrap(a))  # the turn count steps where consecutive angles jump by over pi
    lo, hi = float(u.min()), float(u.max())
    start = math.degrees(float(wrap(lo)))
    end = math.degrees(float(wrap(hi)))
    return start, end, math.degrees(hi - lo)


def scan_table(scans: Iterable[Scan]) -> pd.DataFrame:
    """One row per scan, for listing and export (the ``sonarlab scans`` table).

    Args:
        scans: Scans, as from :func:`sonarlab.assemble_scans`; consumed.

    Returns:
        A frame with columns ``index``, ``t_start_ns``, ``t_end_ns`` (int64, ns since the Unix
        epoch), ``n_pings``; ``angle_start_deg``, ``angle_end_deg`` and ``angle_width_deg``, the
        span the scan sweeps (see :func:`angle_span_deg`: across the +-180 degree seam the start
        is the larger number); ``angle_min_deg`` and ``angle_max_deg`` (the extremes of the scan's
        wrapped ``angle_rad``, in degrees); ``direction`` (+1/-1), ``complete``,
        ``start_reason`` and ``end_reason``; no rows when there are no scans.
    """
    import pandas as pd  # noqa: PLC0415 - pandas is loaded only for tables

    rows = [
        (
            s.index,
            s.t_start_ns,
            s.t_end_ns,
            s.n_pings,
            *angle_span_deg(s.pings.angle_rad),
            math.degrees(float(s.pings.angle_rad.min())),
            math.degrees(float(s.pings.angle_rad.max())),
            s.direction,
            s.complete,
            s.start_reason,
            s.end_reason,
        )
        for s in scans
    ]
    table = pd.DataFrame(rows, columns=list(COLUMNS))
    types: dict[str, type] = {name: np.float64 for name in COLUMNS if name.startswith("angle_")}
    types.update(
        {
            "index": np.int64,
            "t_start_ns": np.int64,
            "t_end_ns": np.int64,
            "n_pings": np.int64,
            "direction": np.int64,
            "complete": bool,
            "start_reason": str,
            "end_reason": str,
        }
    )
    return table.astype(types)


def scanning_mode(table: pd.DataFrame) -> Literal["sector", "continuous", "unknown"]:
    """How the head moved, from a :func:`scan_table`.

    ``continuous`` if any scan ended at a wrap (360 degrees one way), else ``sector`` if any
    ended at a reversal, else ``unknown`` (less than a sweep).
    """
    reasons = set(table["end_reason"]) | set(table["start_reason"]) if len(table) else set()
    if "wrap" in reasons:
        return "continuous"
    if "reversal" in reasons:
        return "sector"
    return "unknown"
