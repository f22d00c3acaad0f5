"""Angle units and the mounting transform (pure numpy).

Device units: ``rad``, ``deg``, ``grad`` (400 per turn: the Ping360's head angle), ``tritech``
(6400 steps per turn: Tritech heads). The scan convention is that of Barat & Rendas: 0 on the
sonar axis, positive to starboard, wrapped into [-pi, pi).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from sonarlab.types import AngleUnit, Mounting

__all__ = ["PER_TURN", "apply_mounting", "from_rad", "to_rad", "wrap"]

PER_TURN: dict[AngleUnit, float] = {
    "rad": 2 * math.pi,
    "deg": 360.0,
    "grad": 400.0,
    "tritech": 6400.0,
}
"""One full turn in each device unit."""

TWO_PI = 2 * math.pi


def to_rad(value: npt.ArrayLike, unit: AngleUnit) -> npt.NDArray[np.float64]:
    """Convert angles from ``unit`` to radians (no wrapping)."""
    return np.asarray(value, dtype=np.float64) * (TWO_PI / PER_TURN[unit])


def from_rad(value: npt.ArrayLike, unit: AngleUnit) -> npt.NDArray[np.float64]:
    """Convert radians to ``unit`` (no wrapping)."""
    return np.asarray(value, dtype=np.float64) * (PER_TURN[unit] / TWO_PI)


def wrap(angle_rad: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Wrap radians into [-pi, pi)."""
    a = np.asarray(angle_rad, dtype=np.float64)
    out = np.mod(a + math.pi, TWO_PI) - math.pi
    # mod can round up to exactly 2*pi for tiny negative inputs; keep the half-open interval.
    return np.where(out >= math.pi, out - TWO_PI, out)


def apply_mounting(raw: npt.ArrayLike, raw_unit: AngleUnit, mounting: Mounting) -> npt.NDArray[np.float64]:
    """Device angles to the scan convention.

    ``angle_rad = wrap(direction * (to_rad(raw, raw_unit) - to_rad(zero, mounting.unit)))``, where a
    mounting without a unit has its zero in ``raw_unit``.
    """
    zero_unit = raw_unit if mounting.unit is None else mounting.unit
    zero = float(to_rad(mounting.zero, zero_unit))
    return wrap(mounting.direction * (to_rad(raw, raw_unit) - zero))
