from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sonarlab.angles import PER_TURN, apply_mounting, from_rad, to_rad, wrap
from sonarlab.types import ANGLE_UNITS, AngleUnit, Mounting

finite = st.floats(-1e6, 1e6, allow_nan=False)
units = st.sampled_from(ANGLE_UNITS)


@given(finite)
def test_wrap_lands_in_half_open_interval(a: float) -> None:
    w = float(wrap(a))
    assert -math.pi <= w < math.pi
    # Same direction: differs by whole turns.
    turns = (a - w) / (2 * math.pi)
    assert abs(turns - round(turns)) < 1e-6 * max(1.0, abs(a))


def test_wrap_edges() -> None:
    assert float(wrap(math.pi)) == -math.pi
    assert float(wrap(-math.pi)) == -math.pi
    assert float(wrap(-1e-300)) < math.pi


@given(finite, units)
def test_to_from_rad_are_inverse(a: float, unit: AngleUnit) -> None:
    assert float(from_rad(to_rad(a, unit), unit)) == pytest.approx(a, rel=1e-12, abs=1e-9)


@pytest.mark.parametrize(
    ("unit", "quarter"), [("rad", math.pi / 2), ("deg", 90), ("grad", 100), ("tritech", 1600)]
)
def test_units_per_turn(unit: AngleUnit, quarter: float) -> None:
    assert PER_TURN[unit] == pytest.approx(4 * quarter)
    assert float(to_rad(quarter, unit)) == pytest.approx(math.pi / 2)


def test_ping360_mounting_puts_the_axis_at_zero() -> None:
    # Ping360 head pointing down at device angle 200 grad; device angles growing to starboard.
    m = Mounting(zero=200, direction=1, unit="grad")
    got = apply_mounting(np.array([200.0, 250.0, 150.0, 0.0, 399.0]), "grad", m)
    np.testing.assert_allclose(got, [0, math.pi / 4, -math.pi / 4, -math.pi, math.pi - 2 * math.pi / 400])


def test_direction_flips_port_and_starboard() -> None:
    plus = apply_mounting(np.array([10.0, -20.0]), "deg", Mounting(direction=1))
    minus = apply_mounting(np.array([10.0, -20.0]), "deg", Mounting(direction=-1))
    np.testing.assert_allclose(plus, -minus)


@given(finite, finite, units, units, st.sampled_from([1, -1]))
def test_mounting_zero_maps_to_the_axis(
    raw: float, zero: float, raw_unit: AngleUnit, zero_unit: AngleUnit, direction: int
) -> None:
    m = Mounting(zero=zero, direction=direction, unit=zero_unit)  # type: ignore[arg-type]
    zero_in_raw = float(from_rad(to_rad(zero, zero_unit), raw_unit))
    assert abs(float(apply_mounting(zero_in_raw, raw_unit, m))) < 1e-6
    # Moving the device by +x moves the scan angle by direction * x (modulo a turn).
    step = float(to_rad(raw % 50 + 1, raw_unit) % (math.pi / 2))
    moved = float(apply_mounting(zero_in_raw + float(from_rad(step, raw_unit)), raw_unit, m))
    assert moved == pytest.approx(direction * step, abs=1e-6)


def test_mounting_checks_its_fields() -> None:
    with pytest.raises(ValueError, match="direction must be 1 or -1"):
        Mounting(direction=2)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="unit must be one of"):
        Mounting(unit="gon")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="finite"):
        Mounting(zero=math.inf)
