"""Tests of sweep segmentation (sonarlab.scans.assemble_scans).

Synthetic pings with known geometry, a per-ping reference implementation of the rules, and
hypothesis properties: batch-split invariance and independence of the mounting.
"""

from __future__ import annotations

import itertools
import json
import math
import re
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import sonarlab.scans as scans_mod
from sonarlab import open_log
from sonarlab.angles import wrap
from sonarlab.errors import ConfigError, LogFormatError
from sonarlab.scans import assemble_scans, scan_spans, scan_table
from sonarlab.scantable import angle_span_deg
from sonarlab.types import PingBatch, Scan
from tests.conftest import EXPORT, ROOT, run_cli

if TYPE_CHECKING:
    from collections.abc import Iterator, Sequence

T0 = 1_700_000_000_000_000_000
DT = 50_000_000  # 20 Hz
WIDTH = 4
JITTER = math.radians(2.0)

FloatArray = npt.NDArray[np.float64]


def make_pings(
    deg: npt.ArrayLike,
    *,
    t_ns: npt.ArrayLike | None = None,
    n_samples: npt.ArrayLike | None = None,
    range_step_m: npt.ArrayLike | None = None,
    angle_rad: npt.ArrayLike | None = None,
    width: int = WIDTH,
) -> PingBatch:
    """Pings at the given head angles (degrees), 20 Hz unless ``t_ns`` is given."""
    raw = np.asarray(deg, dtype=np.float64)
    n = raw.shape[0]
    ns = np.full(n, width, np.int32) if n_samples is None else np.asarray(n_samples, np.int32)
    inten = (np.arange(n, dtype=np.float32)[:, None] * 10 + np.arange(width)).astype(np.float32)
    inten[np.arange(width)[None, :] >= ns[:, None]] = np.nan
    return PingBatch(
        t_ns=T0 + DT * np.arange(n, dtype=np.int64) if t_ns is None else np.asarray(t_ns),
        raw_angle=raw,
        angle_rad=wrap(np.radians(raw)) if angle_rad is None else np.asarray(angle_rad),
        range_start_m=np.zeros(n, np.float32),
        range_step_m=np.full(n, 0.1, np.float32)
        if range_step_m is None
        else np.asarray(range_step_m, np.float32),
        n_samples=ns,
        intensities=inten,
        raw_angle_unit="deg",
    )


def ping_index(t_ns: int) -> int:
    """Position of a ping in a 20 Hz sequence without gaps."""
    return (t_ns - T0) // DT


def sweeps(start: int, *ends: int, step: int = 1) -> FloatArray:
    """Integer-degree angles from ``start`` through each of ``ends`` in turn, without repeats."""
    out = [float(start)]
    for end in ends:
        sign = 1 if end > out[-1] else -1
        out.extend(float(x) for x in range(int(out[-1]) + sign * step, end + sign, sign * step))
    return np.array(out)


def summary(scans: Sequence[Scan]) -> list[tuple[int, int, int, int, int, bool, str, str]]:
    return [
        (
            s.index,
            s.t_start_ns,
            s.t_end_ns,
            s.n_pings,
            s.direction,
            s.complete,
            s.start_reason,
            s.end_reason,
        )
        for s in scans
    ]


def assert_same_scans(got: Sequence[Scan], want: Sequence[Scan]) -> None:
    """Same scans: fields, and the very same pings (intensity blocks included)."""
    assert summary(got) == summary(want)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_array_equal(g.pings.t_ns, w.pings.t_ns)
        np.testing.assert_array_equal(g.pings.angle_rad, w.pings.angle_rad)
        np.testing.assert_array_equal(g.pings.n_samples, w.pings.n_samples)
        np.testing.assert_array_equal(g.pings.range_step_m, w.pings.range_step_m)
        np.testing.assert_array_equal(g.pings.intensities, w.pings.intensities)


# --------------------------------------------------------------------------------------------
# Sector scanning


def test_sector_reversals_end_scans_at_the_extremes() -> None:
    deg = sweeps(0, 30, -30, 30, -30, 10)  # starts mid-sweep, ends mid-sweep
    scans = list(assemble_scans([make_pings(deg)]))
    assert len(scans) == 5
    assert [s.index for s in scans] == [0, 1, 2, 3, 4]
    assert [s.direction for s in scans] == [1, -1, 1, -1, 1]
    assert [s.complete for s in scans] == [False, True, True, True, False]
    assert [s.start_reason for s in scans] == [
        "log",
        "reversal",
        "reversal",
        "reversal",
        "reversal",
    ]
    assert [s.end_reason for s in scans] == ["reversal", "reversal", "reversal", "reversal", "log"]
    # Each boundary ping is the extreme, last ping of the ending scan; the next scan follows it.
    last_deg = [float(np.degrees(s.pings.angle_rad[-1])) for s in scans[:-1]]
    np.testing.assert_allclose(last_deg, [30, -30, 30, -30])
    first_deg = [float(np.degrees(s.pings.angle_rad[0])) for s in scans[1:]]
    np.testing.assert_allclose(first_deg, [29, -29, 29, -29])
    for before, after in itertools.pairwise(scans):
        assert after.t_start_ns == before.t_end_ns + DT
    assert [s.n_pings for s in scans] == [31, 60, 60, 60, 40]
    assert sum(s.n_pings for s in scans) == deg.shape[0]
    # The scans hold exactly the input pings, in order.
    joined = PingBatch.concat([s.pings for s in scans])
    np.testing.assert_array_equal(joined.t_ns, make_pings(deg).t_ns)
    np.testing.assert_array_equal(joined.intensities, make_pings(deg).intensities)


def test_repeated_angles_at_the_ends_stay_with_the_ending_sweep() -> None:
    up = [*range(-20, 30), 30, 30, 30]
    down = [*range(29, -20, -1), -20, -20]
    deg = np.array([*up, *down, *range(-19, 5)], dtype=np.float64)
    scans = list(assemble_scans([make_pings(deg)]))
    assert len(scans) == 3
    assert [s.n_pings for s in scans] == [len(up), len(down), 24]
    top = np.degrees(scans[0].pings.angle_rad)
    assert np.count_nonzero(np.isclose(top, 30)) == 3
    assert np.isclose(np.degrees(scans[1].pings.angle_rad[0]), 29)
    assert np.count_nonzero(np.isclose(np.degrees(scans[1].pings.angle_rad), -20)) == 2
    assert np.isclose(np.degrees(scans[2].pings.angle_rad[0]), -19)


def jittery_sweep() -> FloatArray:
    """Up from -30 to 30 and back, 1 degree steps with a 1.5 degree back-step every 5 pings."""
    up: list[float] = []
    x = -30.0
    while x < 30:
        up.append(x)
        x += -1.5 if len(up) % 5 == 0 else 1.0
    up.append(30.0)
    return np.array(up + up[::-1][1:])  # and back down, stepping back up now and then


def test_jitter_smaller_than_the_threshold_does_not_split() -> None:
    deg = jittery_sweep()
    assert np.min(np.diff(deg)) < 0 < np.max(np.diff(deg))  # the data does step back
    scans = list(assemble_scans([make_pings(deg)], jitter_rad=JITTER))
    assert len(scans) == 2
    assert scans[0].end_reason == "reversal"
    assert np.isclose(np.degrees(scans[0].pings.angle_rad[-1]), deg.max())
    assert [s.direction for s in scans] == [1, -1]
    # With a threshold below the back-steps, every back-step is a reversal.
    finer = list(assemble_scans([make_pings(deg)], jitter_rad=math.radians(1.0)))
    assert len(finer) > 10


def test_jitter_at_the_extreme_gives_one_reversal_at_the_last_peak() -> None:
    deg = np.array([*range(20, 30), 30, 29, 30, 29.5, 28, *range(27, 15, -1)], dtype=np.float64)
    scans = list(assemble_scans([make_pings(deg)]))
    assert len(scans) == 2
    assert scans[0].n_pings == 13  # 20..29, 30, 29, 30
    assert np.isclose(np.degrees(scans[0].pings.angle_rad[-1]), 30)


def test_half_angle_crop_and_coverage_in_sector_mode() -> None:
    deg = sweeps(0, 40, -40, 40, -10)
    theta = math.radians(30)
    scans = list(assemble_scans([make_pings(deg)], theta))
    assert len(scans) == 4
    for s in scans:
        assert np.all(np.abs(s.pings.angle_rad) <= theta + 1e-9)
    assert [s.complete for s in scans] == [False, True, True, False]
    assert [s.n_pings for s in scans] == [31, 61, 61, 41]
    assert scans[1].t_start_ns == T0 + DT * (40 + 10)  # first kept ping: 30 degrees going down


# --------------------------------------------------------------------------------------------
# Continuous scanning


def test_continuous_rotation_wraps_once_per_turn() -> None:
    deg = np.arange(0.0, 2 * 360 + 10 + 1)  # from 0 through two turns to 10 degrees
    scans = list(assemble_scans([make_pings(deg)]))
    assert len(scans) == 3
    assert [(s.start_reason, s.end_reason) for s in scans] == [
        ("log", "wrap"),
        ("wrap", "wrap"),
        ("wrap", "log"),
    ]
    assert [s.complete for s in scans] == [False, True, False]
    assert [s.direction for s in scans] == [1, 1, 1]
    assert [s.n_pings for s in scans] == [180, 360, 191]
    for before, after in itertools.pairwise(scans):
        assert np.isclose(before.pings.angle_rad[-1], math.radians(179))
        assert np.isclose(after.pings.angle_rad[0], -math.pi)


def test_continuous_rotation_to_port_wraps_too() -> None:
    deg = np.arange(100.0, 100 - 3 * 360, -1.5)
    scans = list(assemble_scans([make_pings(deg)]))
    assert len(scans) == 4  # crossings at -180, -540, -900
    assert all(s.direction == -1 for s in scans)
    assert [s.complete for s in scans] == [False, True, True, False]
    for s in scans[1:]:
        assert np.isclose(abs(s.pings.angle_rad[0]), math.pi, atol=math.radians(1.5))


def test_jitter_at_the_crossing_gives_one_boundary_per_turn() -> None:
    rng = np.random.default_rng(7)
    deg = np.arange(0.0, 3 * 360, 0.9) + rng.uniform(-1.0, 1.0, 1200)
    scans = list(assemble_scans([make_pings(deg)]))
    assert len(scans) == 4
    for s in scans[1:3]:
        assert abs(s.n_pings - 400) <= 3  # 360 / 0.9, give or take the noise at the crossings
    for s in scans[1:]:
        assert abs(s.pings.angle_rad[0]) > math.radians(177)


def test_continuous_rotation_cropped_to_the_sector() -> None:
    deg = np.arange(0.0, 2 * 360 + 10 + 1)
    theta = math.radians(30)
    scans = list(assemble_scans([make_pings(deg)], theta))
    assert [s.index for s in scans] == [0, 1, 2]
    assert [s.n_pings for s in scans] == [31, 61, 41]
    assert [s.complete for s in scans] == [False, True, False]
    full = scans[1]
    np.testing.assert_allclose(np.degrees(full.pings.angle_rad[[0, -1]]), [-30, 30])
    assert full.t_start_ns == T0 + DT * (360 - 30)
    assert full.t_end_ns == T0 + DT * (360 + 30)


def test_scans_left_empty_by_the_crop_are_dropped() -> None:
    deg = np.arange(90.0, 90 + 2 * 360)  # the first and last partial turns miss +-30 degrees
    scans = list(assemble_scans([make_pings(deg)], math.radians(30)))
    assert [s.index for s in scans] == [0, 1]
    assert all(s.complete and s.n_pings == 61 for s in scans)


def test_a_sector_behind_the_axis_is_not_cut_at_the_wrap() -> None:
    deg = sweeps(150, 210, 150, 210)  # crosses +-180 degrees back and forth
    scans = list(assemble_scans([make_pings(deg)]))
    assert [s.end_reason for s in scans] == ["reversal", "reversal", "log"]


def test_a_rotation_that_starts_with_a_reversal_near_the_wrap_still_wraps_there() -> None:
    # Up through 180 to 181 degrees (a short sweep: no wrap), back down (reversal at 181),
    # then on down for more than a turn: the down-going segment wraps where it recrosses
    # 180 degrees, one ping after the reversal, and again at -180.
    up = np.arange(170.0, 182.0)
    down = 180.5 - np.arange(401.0)
    scans = list(assemble_scans([make_pings(np.concatenate([up, down]))]))
    assert [(s.start_reason, s.end_reason) for s in scans] == [
        ("log", "reversal"),
        ("reversal", "wrap"),
        ("wrap", "wrap"),
        ("wrap", "log"),
    ]
    assert [s.n_pings for s in scans] == [12, 1, 360, 40]
    assert [s.direction for s in scans] == [1, -1, -1, -1]
    np.testing.assert_allclose(np.degrees(scans[2].pings.angle_rad[[0, -1]]), [179.5, -179.5])


# --------------------------------------------------------------------------------------------
# Gaps, settings, incomplete scans


def test_a_time_gap_ends_a_scan() -> None:
    deg = sweeps(-30, 30, -30)
    t = T0 + DT * np.arange(deg.shape[0])
    t[70:] += 5_000_000_000  # the head stops for 5 s in the middle of the down-sweep
    scans = list(assemble_scans([make_pings(deg, t_ns=t)]))
    assert [(s.start_reason, s.end_reason) for s in scans] == [
        ("log", "reversal"),
        ("reversal", "gap"),
        ("gap", "log"),
    ]
    assert [s.n_pings for s in scans] == [61, 9, 51]
    assert scans[2].t_start_ns == int(t[70])
    assert not any(s.complete for s in scans)


def test_the_default_gap_is_at_least_one_second() -> None:
    deg = sweeps(-30, 30)
    for pause_ns, n_scans in ((800_000_000, 1), (1_500_000_000, 2)):
        t = T0 + DT * np.arange(deg.shape[0])
        t[30:] += pause_ns
        assert len(list(assemble_scans([make_pings(deg, t_ns=t)]))) == n_scans
    t = T0 + DT * np.arange(deg.shape[0])
    t[30:] += 300_000_000
    assert len(list(assemble_scans([make_pings(deg, t_ns=t)], max_gap_ns=200_000_000))) == 2


def test_the_default_gap_scales_with_a_slow_ping_rate() -> None:
    deg = sweeps(-30, 30)
    slow = 400_000_000  # 2.5 Hz: the default gap is 10 x 0.4 s = 4 s
    t = T0 + slow * np.arange(deg.shape[0])
    t[30:] += 3_000_000_000
    assert len(list(assemble_scans([make_pings(deg, t_ns=t)]))) == 1
    t[30:] += 2_000_000_000
    assert len(list(assemble_scans([make_pings(deg, t_ns=t)]))) == 2


def test_a_single_short_ping_does_not_split_a_scan() -> None:
    deg = sweeps(-30, 30, -30)
    ns = np.full(deg.shape[0], WIDTH)
    ns[20] = 2
    ns[90:92] = 3  # two pings: still shorter than settings_min_pings=3
    scans = list(assemble_scans([make_pings(deg, n_samples=ns)]))
    assert [s.n_pings for s in scans] == [61, 60]
    assert [s.end_reason for s in scans] == ["reversal", "log"]
    # With settings_min_pings=2 the two-ping run is a lasting change (there and back).
    split = list(assemble_scans([make_pings(deg, n_samples=ns)], settings_min_pings=2))
    assert [s.n_pings for s in split] == [61, 29, 2, 29]
    assert [s.end_reason for s in split] == ["reversal", "settings", "settings", "log"]


def test_a_lasting_settings_change_splits_a_scan() -> None:
    deg = sweeps(-30, 30, -30)
    ns = np.full(deg.shape[0], WIDTH)
    ns[80:] = 3
    scans = list(assemble_scans([make_pings(deg, n_samples=ns)]))
    assert [(s.start_reason, s.end_reason) for s in scans] == [
        ("log", "reversal"),
        ("reversal", "settings"),
        ("settings", "log"),
    ]
    assert scans[2].t_start_ns == T0 + 80 * DT
    assert [s.complete for s in scans] == [False, False, False]
    assert scans[2].pings.max_samples == 3  # padding of the wider batch is not carried along


def test_a_range_step_change_splits_and_nan_equals_nan() -> None:
    deg = sweeps(-30, 30)
    rs = np.full(deg.shape[0], np.nan, np.float32)
    assert len(list(assemble_scans([make_pings(deg, range_step_m=rs)]))) == 1
    rs[40:] = 0.05
    scans = list(assemble_scans([make_pings(deg, range_step_m=rs)]))
    assert [s.end_reason for s in scans] == ["settings", "log"]
    assert scans[1].t_start_ns == T0 + 40 * DT


def test_a_settings_change_at_a_reversal_keeps_the_reversal_reason() -> None:
    deg = sweeps(-30, 30, -30)
    ns = np.full(deg.shape[0], WIDTH)
    ns[61:] = 3  # changes on the first ping of the down-sweep
    scans = list(assemble_scans([make_pings(deg, n_samples=ns)]))
    assert [(s.start_reason, s.end_reason) for s in scans] == [
        ("log", "reversal"),
        ("reversal", "log"),
    ]


def test_a_settings_change_while_dwelling_at_the_end_waits_for_the_reversal() -> None:
    # The head dwells within the jitter of its extreme while the settings change; the reversal
    # (settled only when the head moves back) comes first, whenever the pings arrive.
    deg = np.array([*range(-30, 31), *[29.0] * 10, *range(28, -31, -1)], dtype=np.float64)
    ns = np.full(deg.shape[0], WIDTH)
    ns[64:] = 3
    pings = make_pings(deg, n_samples=ns)
    want = [(61, "log", "reversal"), (3, "reversal", "settings"), (66, "settings", "log")]
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(scans_mod, "_STEP_PINGS", 1)
        for batches in ([pings], split(pings, range(1, len(pings)))):
            scans = list(assemble_scans(batches, max_gap_ns=10**9))
            assert [(s.n_pings, s.start_reason, s.end_reason) for s in scans] == want


def test_mid_sweep_start_makes_the_first_scan_incomplete() -> None:
    deg = sweeps(10, 30, -30, 30)
    theta = math.radians(30)
    scans = list(assemble_scans([make_pings(deg)], theta))
    assert [s.complete for s in scans] == [False, True, True]
    assert np.isclose(np.degrees(scans[0].pings.angle_rad[0]), 10)
    # The same sweeps started at the edge are complete from the first.
    whole = list(assemble_scans([make_pings(sweeps(-30, 30, -30, 30))], theta))
    assert [s.complete for s in whole] == [True, True, True]


def test_a_single_ping_makes_one_incomplete_scan() -> None:
    (scan,) = assemble_scans([make_pings([12.0])])
    assert (scan.index, scan.n_pings, scan.direction, scan.complete) == (0, 1, 1, False)
    assert (scan.start_reason, scan.end_reason) == ("log", "log")
    assert scan.t_start_ns == scan.t_end_ns == T0


def test_a_single_ping_scan_takes_the_direction_of_its_sweep() -> None:
    deg = sweeps(30, -30)
    t = T0 + DT * np.arange(deg.shape[0])
    t[40:] += 5_000_000_000
    t[41:] += 5_000_000_000  # ping 40 is alone between two gaps: its own piece, no direction
    ns = np.full(deg.shape[0], WIDTH)
    ns[20:] = 3
    scans = list(assemble_scans([make_pings(deg, t_ns=t, n_samples=ns)], settings_min_pings=1))
    assert [s.n_pings for s in scans] == [20, 20, 1, 20]
    assert [s.direction for s in scans] == [-1, -1, 1, -1]
    # A one-ping scan in an established sweep takes its direction: cut pings 20 and 21 apart.
    ns[21:] = 2
    scans = list(assemble_scans([make_pings(deg, t_ns=t, n_samples=ns)], settings_min_pings=1))
    assert [s.n_pings for s in scans][:2] == [20, 1]
    assert scans[1].direction == -1


def test_empty_input_yields_nothing() -> None:
    assert list(assemble_scans([])) == []
    assert list(assemble_scans([PingBatch.empty(), PingBatch.empty("deg", 4)])) == []


def test_scan_table_has_one_row_per_scan() -> None:
    scans = list(assemble_scans([make_pings(sweeps(0, 30, -30, 10))]))
    table = scan_table(scans)
    assert list(table.columns) == [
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
    ]
    assert table["index"].tolist() == [0, 1, 2]
    assert table["t_start_ns"].tolist() == [s.t_start_ns for s in scans]
    assert table["t_end_ns"].dtype == np.int64
    assert table["n_pings"].tolist() == [31, 60, 40]
    np.testing.assert_allclose(table["angle_min_deg"], [0, -30, -29])
    np.testing.assert_allclose(table["angle_max_deg"], [30, 29, 10])
    np.testing.assert_allclose(table["angle_start_deg"], [0, -30, -29])  # away from the seam: the same
    np.testing.assert_allclose(table["angle_end_deg"], [30, 29, 10])
    np.testing.assert_allclose(table["angle_width_deg"], [30, 59, 39])
    assert table["direction"].tolist() == [1, -1, 1]
    assert table["complete"].tolist() == [False, True, False]
    assert table["end_reason"].tolist() == ["reversal", "reversal", "log"]
    empty = scan_table([])
    assert empty.empty
    assert list(empty.columns) == list(table.columns)


# --------------------------------------------------------------------------------------------
# Real sweeps: re-commanded sectors, short scans, the +-180 degree seam


def grad_pings(grad: npt.ArrayLike) -> PingBatch:
    """Ping360 pings at raw angles in gradians, mounted with the sonar axis at 200."""
    raw = np.asarray(grad, np.float64)
    return make_pings(raw, angle_rad=wrap(np.radians((raw - 200.0) * 0.9)))


def test_a_re_commanded_sector_ends_the_scan_with_a_jump() -> None:
    """The operator moves the sector mid-log: the head goes from 285 straight to 200 gradians."""
    first = sweeps(240, 285, 240, 285, step=3)
    second = sweeps(200, 260, 200, 230, step=3)
    scans = list(assemble_scans([grad_pings(np.concatenate([first, second]))]))
    got = [(s.n_pings, s.start_reason, s.end_reason, s.complete) for s in scans]
    assert got == [
        (16, "log", "reversal", False),
        (15, "reversal", "reversal", True),
        (15, "reversal", "jump", False),  # it may have been cut short: not known to be whole
        (21, "jump", "reversal", False),  # starts where the operator put the head
        (20, "reversal", "reversal", True),
        (10, "reversal", "log", False),
    ]
    assert scans[2].pings.raw_angle[-1] == 285
    assert scans[3].pings.raw_angle[0] == 200


def test_a_jump_within_a_sweep_is_a_jump_too() -> None:
    deg = np.concatenate([np.arange(-30.0, 10.0), np.arange(40.0, 60.0)])  # 9 -> 40: a jump forward
    scans = list(assemble_scans([make_pings(deg)]))
    assert [(s.n_pings, s.start_reason, s.end_reason) for s in scans] == [
        (40, "log", "jump"),
        (20, "jump", "log"),
    ]


@pytest.mark.parametrize(
    ("deg", "noise"),
    [
        (np.arange(0.0, 60.0, 0.9), 0.9),  # noise up to the jitter on each step
        (np.repeat(np.arange(0.0, 90.0, 4.5), 3), 0.0),  # each angle pinged three times
        (np.concatenate([np.arange(0.0, 20.0, 1.0), np.arange(20.0, 80.0, 3.0)]), 0.0),  # a faster step
        (np.concatenate([np.arange(0.0, 30.0, 1.0), np.arange(32.0, 60.0, 1.0)]), 0.0),  # one ping missed
    ],
)
def test_steps_jitter_dwell_and_missed_pings_are_no_jumps(deg: FloatArray, noise: float) -> None:
    rng = np.random.default_rng(3)
    noisy = deg + noise * rng.uniform(-1, 1, deg.shape[0])
    (scan,) = assemble_scans([make_pings(noisy)])
    assert scan.n_pings == deg.shape[0]


def test_a_scan_of_one_or_two_pings_is_never_complete() -> None:
    # Up to 30, back 3 and 6 degrees (two pings), up again: a two-ping scan between reversals.
    deg = np.concatenate(
        [np.arange(0.0, 31.0), [27.0, 24.0], np.arange(27.0, 60.0, 3.0), np.arange(57.0, 20.0, -3.0)]
    )
    scans = list(assemble_scans([make_pings(deg)]))
    short = [s for s in scans if s.n_pings <= 2]
    assert [(s.n_pings, s.start_reason, s.end_reason) for s in short] == [(2, "reversal", "reversal")]
    assert not short[0].complete
    assert [s.complete for s in scans] == [False, False, True, False]
    # Cropped to the sector, a scan left with two pings is no sweep either.
    cropped = list(assemble_scans([make_pings(deg)], math.radians(25.5)))
    assert all(not s.complete for s in cropped if s.n_pings <= 2)


def seam_sweeps(n_sweeps: int) -> FloatArray:
    """Sweeps of 35 pings across the +-180 degree seam: 163.8 .. 180 .. -165.6 degrees, 0.9 apart."""
    one = 163.8 + 0.9 * np.arange(35)
    out = [one if k % 2 == 0 else one[::-1] for k in range(n_sweeps)]
    return np.concatenate([out[0], *(o[1:] for o in out[1:])])


def test_a_sector_across_the_seam_is_one_scan_per_sweep_spanning_the_seam() -> None:
    deg = seam_sweeps(4)
    scans = list(assemble_scans([make_pings(deg)]))  # make_pings wraps the angles into [-180, 180)
    assert [s.n_pings for s in scans] == [35, 34, 34, 34]
    assert [s.end_reason for s in scans] == ["reversal", "reversal", "reversal", "log"]
    table = scan_table(scans)
    np.testing.assert_allclose(table["angle_start_deg"], [163.8, 163.8, 164.7, 163.8], atol=1e-9)
    np.testing.assert_allclose(table["angle_end_deg"], [-165.6, -166.5, -165.6, -166.5], atol=1e-9)
    np.testing.assert_allclose(table["angle_width_deg"], [30.6, 29.7, 29.7, 29.7], atol=1e-9)
    # The wrapped extremes alone would span nearly the whole circle.
    assert table["angle_min_deg"].tolist()[0] == pytest.approx(-180.0, abs=0.01)


@settings(max_examples=100, deadline=None)
@given(
    centre=st.floats(-180, 180),
    width=st.floats(0.0, 300.0),
    n=st.integers(1, 80),
    backwards=st.booleans(),
)
def test_the_span_of_a_sweep_is_where_it_went(centre: float, width: float, n: int, backwards: bool) -> None:
    """Any sweep, anywhere on the circle: start + width reaches end, all angles on the way."""
    assume(n == 1 or width / (n - 1) < 179.0)  # consecutive pings less than half a turn apart
    unwrapped = centre - width / 2 + width * np.linspace(0.0, 1.0, n)
    if backwards:
        unwrapped = unwrapped[::-1]
    start, end, span = angle_span_deg(np.radians(unwrapped))
    assert span == pytest.approx(width if n > 1 else 0.0, abs=1e-7)
    assert -180.0 <= start < 180.0
    assert -180.0 <= end < 180.0
    assert math.remainder(start + span - end, 360.0) == pytest.approx(0.0, abs=1e-7)
    on_the_way = (unwrapped - start) % 360.0  # from start towards starboard
    assert ((on_the_way <= span + 1e-7) | (on_the_way >= 360.0 - 1e-7)).all()


# --------------------------------------------------------------------------------------------
# The same traits in a Ping Viewer log (data_fixtures/gen_pingviewer.py), and sonarlab scans

RESECTORED = ROOT / "data_fixtures" / "pingviewer-resectored-20260614-091500000.bin"
RESECTORED_FACTS = json.loads(
    (ROOT / "data_fixtures" / "pingviewer-golden.json").read_text(encoding="utf-8")
)["data_fixtures/pingviewer-resectored-20260614-091500000.bin"]


def test_a_log_whose_sector_is_re_commanded_splits_at_the_jumps_and_spans_the_seam() -> None:
    log = open_log(RESECTORED, mounting=RESECTORED_FACTS["mounting"])
    scans = list(assemble_scans(log.pings()))
    raw = np.concatenate([s.pings.raw_angle for s in scans])
    assert raw.tolist() == RESECTORED_FACTS["raw_angle"]
    starts = np.cumsum([0] + [s.n_pings for s in scans])[:-1].tolist()
    jumps = RESECTORED_FACTS["jumps_at_ping"]
    assert [starts[i] for i, s in enumerate(scans) if s.start_reason == "jump"] == jumps
    assert [s.end_reason for s in scans].count("jump") == len(jumps)
    assert all(not s.complete for s in scans if s.n_pings <= 2 or "jump" in (s.start_reason, s.end_reason))
    assert min(s.n_pings for s in scans) >= 15  # no one-ping scan at the jumps
    seam = scan_table(scans).iloc[-4:]  # the sector behind the head: raw 383..417 (0..17) gradians
    assert seam["n_pings"].tolist() == [35, 34, 34, 34]
    assert seam["angle_start_deg"].round(6).tolist() == [164.7, 164.7, 165.6, 164.7]
    assert seam["angle_end_deg"].round(6).tolist() == [-164.7, -165.6, -164.7, -165.6]
    assert seam["angle_width_deg"].round(6).tolist() == [30.6, 29.7, 29.7, 29.7]


def test_sonarlab_scans_prints_the_span_and_the_jumps() -> None:
    out = run_cli("scans", str(RESECTORED), "--mounting", RESECTORED_FACTS["mounting"])
    rows = [ln.split() for ln in out.splitlines()[1:-1]]
    assert [r[-1] for r in rows].count("jump") == 2
    seam = [ln for ln in out.splitlines() if "164.70 .." in ln]
    assert "164.70 .. -164.70     30.60" in seam[0]
    assert "-180.00" not in out


def angle_cells(out: str, fmt: str) -> list[dict[str, str]]:
    """The angle columns of ``sonarlab scans`` output, as the text written for each row."""
    if fmt == "csv":
        lines = out.splitlines()
        header = lines[0].split(",")
        rows = [dict(zip(header, line.split(","), strict=True)) for line in lines[1:]]
    else:
        # The numbers as written: json.loads would round them to floats first.
        rows = [dict(re.findall(r'"(angle_\w+)":(-?[0-9.eE+-]+)', chunk)) for chunk in out.split("}")[:-1]]
    return [{k: v for k, v in r.items() if k.startswith("angle_")} for r in rows]


@pytest.mark.parametrize("fmt", ["csv", "json"])
def test_sonarlab_scans_writes_angles_to_a_millionth_of_a_degree(fmt: str) -> None:
    mapping = [
        "--map",
        "angle=Angle (gradian)",
        "--map",
        "intensities=Intensity Value *",
        "--map",
        "ping_rate_hz=25",
    ]
    export = run_cli(
        "scans", str(EXPORT), *mapping, "--mounting", "zero=200,direction=1,unit=grad", "--format", fmt
    )
    assert angle_cells(export, fmt)[-1]["angle_end_deg"] == "-3.6"  # (396 - 200) * 0.9 - 180
    # A ROS2 Ping360 bag: angles in float32 radians, in degrees a long tail of float noise.
    bag = run_cli("scans", str(ROOT / "data_fixtures" / "rosbag2-sonarecho-sqlite3"), "--format", fmt)
    for out in (export, bag):
        cells = [v for row in angle_cells(out, fmt) for v in row.values()]
        assert len(cells) >= 10
        assert all(len(v.partition(".")[2]) <= 6 for v in cells), cells


# --------------------------------------------------------------------------------------------
# Streaming and the look-ahead bound


def test_a_head_at_rest_is_cut_at_the_lookahead_bound() -> None:
    deg = np.full(170, 5.0)
    scans = list(assemble_scans([make_pings(deg)], max_lookahead_pings=50))
    assert [s.n_pings for s in scans] == [50, 50, 50, 20]
    assert all((s.start_reason, s.end_reason) == ("log", "log") for s in scans)
    assert [s.index for s in scans] == [0, 1, 2, 3]
    (whole,) = assemble_scans([make_pings(deg)])
    assert whole.n_pings == 170


def test_the_lookahead_bound_does_not_touch_shorter_scans() -> None:
    deg = sweeps(0, 30, -30, 30, -30, 10)
    pings = make_pings(deg)
    bounded = list(assemble_scans([pings], max_lookahead_pings=70))
    assert_same_scans(bounded, list(assemble_scans([pings])))


def one_ping_batches(pings: PingBatch, consumed: list[int]) -> Iterator[PingBatch]:
    for i in range(len(pings)):
        consumed[0] = i + 1
        yield pings.take(np.array([i]))


def test_scans_stream_out_with_bounded_lookahead() -> None:
    deg = sweeps(-30, *([30, -30] * 10))
    pings = make_pings(deg)
    consumed = [0]
    lags = []
    for scan in assemble_scans(one_ping_batches(pings, consumed), max_gap_ns=10**9):
        lags.append(consumed[0] - (ping_index(scan.t_end_ns) + 1))
    assert len(lags) == 20
    # A reversal is settled 3 pings after the extreme (3 degrees > 2); the detectors run every
    # 64 new pings: no scan waits for more than that.
    assert max(lags[:-1]) <= scans_mod._STEP_PINGS + 3
    assert lags[-1] == 0


def test_the_default_gap_looks_ahead_for_the_first_1000_pings() -> None:
    deg = sweeps(-30, *([30, -30] * 10))
    consumed = [0]
    first = next(assemble_scans(one_ping_batches(make_pings(deg), consumed)))
    assert first.n_pings == 61
    assert consumed[0] >= 1000


def test_memory_stays_bounded_while_the_head_dwells_near_an_extreme() -> None:
    # One sweep up to 30 degrees, then 20,000 pings hovering within the jitter below it: the
    # reversal is never confirmed, so only the look-ahead bound can cut.
    n, size, lookahead = 20_000, 100, 500
    deg = np.concatenate([np.arange(-30.0, 31.0), 29.0 + (np.arange(n) % 2)])
    pings = make_pings(deg)
    assembler = scans_mod._Assembler(
        half_angle_rad=None,
        jitter_rad=JITTER,
        max_gap_ns=10**9,
        settings_min_pings=3,
        max_lookahead_pings=lookahead,
    )
    held: list[int] = []

    def batches() -> Iterator[PingBatch]:
        for lo in range(0, len(pings), size):
            held.append(len(assembler._cols) + sum(len(b) for _, b in assembler._batches))
            yield pings.take(slice(lo, lo + size))

    scans = list(assembler.run(batches()))
    assert sum(s.n_pings for s in scans) == len(pings)
    assert [s.n_pings for s in scans[:-1]] == [lookahead] * (len(scans) - 1)
    assert all((s.start_reason, s.end_reason) == ("log", "log") for s in scans)
    assert max(held) <= 2 * (lookahead + scans_mod._STEP_PINGS + size) + 256


# --------------------------------------------------------------------------------------------
# Bad input and bad options


def test_time_going_backwards_within_a_batch_is_refused() -> None:
    t = T0 + DT * np.arange(10)
    t[6] = t[4]
    with pytest.raises(LogFormatError, match=r"ping times go backwards at t_ns=") as info:
        list(assemble_scans([make_pings(np.zeros(10), t_ns=t)]))
    text = str(info.value)
    assert f"t_ns={t[4]} (ping 6 of the stream), after t_ns={t[5]}" in text
    assert "sort the log first" in text


def test_time_going_backwards_across_batches_is_refused() -> None:
    first = make_pings(np.zeros(5))
    second = make_pings(np.zeros(5), t_ns=T0 + np.arange(5))
    with pytest.raises(LogFormatError, match=rf"at t_ns={T0} \(ping 5 of the stream\)"):
        list(assemble_scans([first, second]))


def test_equal_times_are_accepted() -> None:
    t = T0 + DT * np.arange(10)
    t[5] = t[4]
    assert len(list(assemble_scans([make_pings(np.zeros(10), t_ns=t)]))) == 1


def test_a_non_finite_angle_is_refused() -> None:
    deg = np.zeros(6)
    angle = np.zeros(6)
    angle[3] = np.nan
    with pytest.raises(LogFormatError, match=r"ping 3 of the stream .* has angle_rad=nan"):
        list(assemble_scans([make_pings(deg, angle_rad=angle)]))


def test_a_change_of_raw_angle_unit_is_refused() -> None:
    a = make_pings(np.zeros(3))
    b = make_pings(np.zeros(3), t_ns=T0 + DT * (3 + np.arange(3)))
    b = PingBatch(
        b.t_ns,
        b.raw_angle,
        b.angle_rad,
        b.range_start_m,
        b.range_step_m,
        b.n_samples,
        b.intensities,
        raw_angle_unit="grad",
    )
    with pytest.raises(LogFormatError, match=r"raw angle unit changes from 'deg' to 'grad'"):
        list(assemble_scans([a, b]))


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"half_angle_rad": 0.0}, r"half_angle_rad must lie in \(0, pi\], got 0.0"),
        ({"half_angle_rad": 4.0}, r"half_angle_rad must lie in \(0, pi\], got 4.0"),
        ({"half_angle_rad": math.nan}, r"half_angle_rad must lie in \(0, pi\], got nan"),
        ({"jitter_rad": -0.1}, r"jitter_rad must lie in \[0, pi\), got -0.1"),
        ({"jitter_rad": 3.5}, r"jitter_rad must lie in \[0, pi\), got 3.5"),
        ({"max_gap_ns": 0}, r"max_gap_ns must be a positive number of nanoseconds, got 0"),
        ({"settings_min_pings": 0}, r"settings_min_pings must be at least 1, got 0"),
        ({"max_lookahead_pings": 0}, r"max_lookahead_pings must be at least 1, got 0"),
    ],
)
def test_bad_options_are_refused_at_the_call(options: dict[str, float], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        assemble_scans([], **options)  # type: ignore[arg-type]


# --------------------------------------------------------------------------------------------
# A per-ping reference implementation of the rules (no look-ahead bound, Theta = None)

_RANK = {"gap": 5, "jump": 4, "reversal": 3, "wrap": 2, "settings": 1}


def reference(
    pings: PingBatch, *, jitter_rad: float, max_gap_ns: int | None, settings_min_pings: int
) -> list[tuple[int, int, int, int, bool, str, str]]:
    """Scans as (t_start, t_end, n_pings, direction, complete, start, end), ping by ping."""
    n = len(pings)
    t = [int(x) for x in pings.t_ns]
    a = [float(x) for x in wrap(pings.angle_rad)]
    k = [0] * n
    for i in range(1, n):
        d = a[i] - a[i - 1]
        k[i] = k[i - 1] + (1 if d < -math.pi else -1 if d > math.pi else 0)
    u = [a[i] + 2 * math.pi * k[i] for i in range(n)]
    if max_gap_ns is None:
        head = np.asarray(t[:1000], dtype=np.int64)
        med = float(np.median(np.diff(head))) if n > 1 else 0.0
        max_gap_ns = max(10**9, int(10 * med))
    cuts: dict[int, str] = {}

    def cut(i: int, why: str) -> None:
        if i not in cuts or _RANK[why] > _RANK[cuts[i]]:
            cuts[i] = why

    # segments: [stats start, first member, last member, direction, direction known from]
    segments: list[list[int]] = []
    gaps = {i for i in range(1, n) if t[i] - t[i - 1] > max_gap_ns}
    steps = [abs(u[i] - u[i - 1]) for i in range(1, n)]  # steps[i - 1]: into ping i
    jumps = {
        i
        for i in range(2, n)
        if (before := max(steps[max(0, i - 9) : i - 1])) > 0  # the 8 before
        and steps[i - 1] > 2 * jitter_rad + 4 * before
    }
    starts = [0, *sorted(gaps | jumps)]
    for p0, p1 in zip(starts, [*starts[1:], n], strict=True):
        if p0 in gaps:
            cut(p0, "gap")
        if p0 in jumps:
            cut(p0, "jump")
        seg = [p0, p0, p1 - 1, 0, p1]
        segments.append(seg)
        direction, hi, lo, ext, ext_at = 0, u[p0], u[p0], u[p0], p0
        for i in range(p0 + 1, p1):
            x = u[i]
            if direction == 0:
                hi, lo = max(hi, x), min(lo, x)
                if hi - lo > jitter_rad:
                    direction = 1 if x == hi else -1
                    ext, ext_at = x, i
                    seg[3], seg[4] = direction, i
            elif (x - ext) * direction >= 0:
                ext, ext_at = x, i
            elif (ext - x) * direction > jitter_rad:
                cut(ext_at + 1, "reversal")
                seg[2] = ext_at
                seg = [ext_at, ext_at + 1, p1 - 1, -direction, ext_at + 1]
                segments.append(seg)
                direction, ext, ext_at = -direction, x, i
    for s0, _, s1, direction, _ in segments:
        span = u[s0 : s1 + 1]
        if max(span) - min(span) < 2 * math.pi:
            continue
        turn = k[s0]
        for i in range(s0 + 1, s1 + 1):
            new = max(turn, k[i]) if direction > 0 else min(turn, k[i])
            if new != turn:
                cut(i, "wrap")
            turn = new
    last: tuple[int, float] | None = None
    run_start = 0
    for i in range(1, n + 1):
        same = i < n and (
            pings.n_samples[i] == pings.n_samples[i - 1]
            and (
                pings.range_step_m[i] == pings.range_step_m[i - 1]
                or (np.isnan(pings.range_step_m[i]) and np.isnan(pings.range_step_m[i - 1]))
            )
        )
        if same:
            continue
        if i - run_start >= settings_min_pings:
            setting = (int(pings.n_samples[run_start]), float(pings.range_step_m[run_start]))
            if last is not None and not (
                last[0] == setting[0]
                and (last[1] == setting[1] or (math.isnan(last[1]) and math.isnan(setting[1])))
            ):
                cut(run_start, "settings")
            last = setting
        run_start = i

    def direction_of(i: int) -> int:
        for _, first, _, direction, known in reversed(segments):
            if first <= i:
                return direction if direction != 0 and known <= i else 1
        raise AssertionError

    out = []
    bounds = [0, *sorted(cuts), n]
    whys = ["log", *(cuts[i] for i in sorted(cuts)), "log"]
    for j in range(len(bounds) - 1):
        f, e = bounds[j], bounds[j + 1] - 1
        d = direction_of(f) if f == e else (1 if u[e] - u[f] >= 0 else -1)
        sweep = {"reversal", "wrap"}
        complete = whys[j] in sweep and whys[j + 1] in sweep and e - f + 1 >= 3
        out.append((t[f], t[e], e - f + 1, d, complete, whys[j], whys[j + 1]))
    return out


# --------------------------------------------------------------------------------------------
# Random logs for the properties

SETTINGS: list[tuple[int, float]] = [
    (4, 0.1),
    (4, 0.1),
    (4, 0.1),
    (6, 0.1),
    (4, math.nan),
    (3, 0.2),
]


@st.composite
def random_logs(draw: st.DrawFn) -> PingBatch:
    """Legs of motion at various speeds and noise, with gaps and settings runs of any length."""
    legs = draw(
        st.lists(
            st.tuples(
                st.sampled_from([1, -1]),  # direction
                st.integers(1, 90),  # pings
                st.sampled_from([0.0, 0.3, 1.0, 2.5, 12.0, 45.0]),  # step, degrees
                st.sampled_from([0.0, 0.0, 0.7, 3.0]),  # noise, degrees
                st.sampled_from([False] * 6 + [True]),  # a 3 s gap before the leg
                st.lists(st.sampled_from(range(len(SETTINGS))), min_size=1, max_size=4),
            ),
            min_size=1,
            max_size=10,
        )
    )
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    angle = float(rng.uniform(-180, 180))
    t = T0
    deg, times, ns, rs = [], [], [], []
    for direction, count, step, noise, gap, setting_ids in legs:
        if gap:
            t += 3_000_000_000
        for i in range(count):
            angle += direction * step + noise * float(rng.uniform(-1, 1))
            deg.append(angle)
            times.append(t)
            t += DT
            setting = SETTINGS[setting_ids[i * len(setting_ids) // count]]
            ns.append(setting[0])
            rs.append(setting[1])
    return make_pings(
        np.array(deg),
        t_ns=np.array(times, dtype=np.int64),
        n_samples=np.array(ns),
        range_step_m=np.array(rs, dtype=np.float32),
        width=6,
    )


def split(pings: PingBatch, cuts: Sequence[int]) -> list[PingBatch]:
    """Batches between sorted cut points (repeats make empty batches), each trimmed to its width."""
    out = []
    for lo, hi in zip([0, *cuts], [*cuts, len(pings)], strict=True):
        part = pings.take(np.arange(lo, hi))
        width = int(part.n_samples.max()) if len(part) else 0
        out.append(
            PingBatch(
                part.t_ns,
                part.raw_angle,
                part.angle_rad,
                part.range_start_m,
                part.range_step_m,
                part.n_samples,
                part.intensities[:, :width],
                raw_angle_unit=part.raw_angle_unit,
            )
        )
    return out


@settings(max_examples=150, deadline=None)
@given(
    pings=random_logs(),
    jitter_deg=st.sampled_from([0.0, 1.0, 2.0, 5.0]),
    max_gap_ns=st.sampled_from([None, 1_000_000_000, 120_000_000]),
    settings_min_pings=st.sampled_from([1, 2, 3]),
)
def test_assembly_matches_the_per_ping_reference(
    pings: PingBatch, jitter_deg: float, max_gap_ns: int | None, settings_min_pings: int
) -> None:
    jitter = math.radians(jitter_deg)
    got = list(
        assemble_scans(
            [pings],
            jitter_rad=jitter,
            max_gap_ns=max_gap_ns,
            settings_min_pings=settings_min_pings,
        )
    )
    want = reference(pings, jitter_rad=jitter, max_gap_ns=max_gap_ns, settings_min_pings=settings_min_pings)
    assert [(s.t_start_ns, s.t_end_ns, s.n_pings, s.direction, s.complete, s.start_reason,
             s.end_reason) for s in got] == want  # fmt: skip
    assert [s.index for s in got] == list(range(len(want)))


@settings(max_examples=150, deadline=None)
@given(
    data=st.data(),
    pings=random_logs(),
    half_angle_deg=st.sampled_from([None, 30.0, 90.0]),
    max_gap_ns=st.sampled_from([None, 1_000_000_000]),
    lookahead=st.sampled_from([100_000, 40, 7]),
    step=st.sampled_from([1, 5, 64]),
)
def test_results_do_not_depend_on_the_batch_split(
    *,
    data: st.DataObject,
    pings: PingBatch,
    half_angle_deg: float | None,
    max_gap_ns: int | None,
    lookahead: int,
    step: int,
) -> None:
    cuts = sorted(data.draw(st.lists(st.integers(0, len(pings)), max_size=30)))
    half = None if half_angle_deg is None else math.radians(half_angle_deg)
    whole = list(assemble_scans([pings], half, max_gap_ns=max_gap_ns, max_lookahead_pings=lookahead))
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(scans_mod, "_STEP_PINGS", step)
        parts = list(
            assemble_scans(split(pings, cuts), half, max_gap_ns=max_gap_ns, max_lookahead_pings=lookahead)
        )
        singles = list(
            assemble_scans(
                split(pings, range(1, len(pings))),
                half,
                max_gap_ns=max_gap_ns,
                max_lookahead_pings=lookahead,
            )
        )
    assert_same_scans(parts, whole)
    assert_same_scans(singles, whole)
    if half is None:
        assert sum(s.n_pings for s in whole) == len(pings)
        if lookahead < len(pings):
            assert max(s.n_pings for s in whole) <= lookahead


@settings(max_examples=80, deadline=None)
@given(
    data=st.data(),
    pings=random_logs(),
    half_angle_deg=st.sampled_from([None, 30.0]),
    lookahead=st.sampled_from([100_000, 7]),
)
def test_spans_are_the_scans_without_their_pings(
    data: st.DataObject, pings: PingBatch, half_angle_deg: float | None, lookahead: int
) -> None:
    # Replay relies on it: the positions of each span pick out exactly the pings of its scan.
    cuts = sorted(data.draw(st.lists(st.integers(0, len(pings)), max_size=10)))
    half = None if half_angle_deg is None else math.radians(half_angle_deg)
    scans = list(assemble_scans([pings], half, max_lookahead_pings=lookahead))
    spans = list(scan_spans(split(pings, cuts), half, max_lookahead_pings=lookahead))
    assert len(spans) == len(scans)
    for span, scan in zip(spans, scans, strict=True):
        for name in ("index", "t_start_ns", "t_end_ns", "n_pings", "direction", "complete"):
            assert getattr(span, name) == getattr(scan, name), name
        assert (span.start_reason, span.end_reason) == (scan.start_reason, scan.end_reason)
        at = np.arange(span.first, span.last + 1) if span.keep is None else span.keep
        np.testing.assert_array_equal(pings.t_ns[at], scan.pings.t_ns)
        np.testing.assert_array_equal(pings.angle_rad[at], scan.pings.angle_rad)


def sector_log(seed: int) -> FloatArray:
    """Sector sweeps of +-40 degrees at 0.9 degrees with jitter and dwell at the ends."""
    rng = np.random.default_rng(seed)
    sweep = np.arange(-40.0, 40.0, 0.9)
    deg = np.concatenate([sweep[25:], [sweep[-1]] * 2, sweep[::-1], sweep[1:], sweep[::-1][:50]])
    jitter: FloatArray = rng.choice([0.0, 0.0, 0.0, -1.2], deg.shape[0])
    return deg + jitter


@settings(max_examples=60, deadline=None)
@given(
    offset_rad=st.floats(0.0, 2 * math.pi),
    sign=st.sampled_from([1, -1]),
    seed=st.integers(0, 1000),
)
def test_sector_boundaries_do_not_depend_on_the_mounting(offset_rad: float, sign: int, seed: int) -> None:
    deg = sector_log(seed)
    base = list(assemble_scans([make_pings(deg)]))
    moved_angle = wrap(sign * (np.radians(deg) - offset_rad))
    moved = list(assemble_scans([make_pings(deg, angle_rad=moved_angle)]))
    assert len(base) == 4
    assert [
        (s.t_start_ns, s.t_end_ns, s.n_pings, s.complete, s.start_reason, s.end_reason) for s in moved
    ] == [(s.t_start_ns, s.t_end_ns, s.n_pings, s.complete, s.start_reason, s.end_reason) for s in base]
    assert [s.direction for s in moved] == [sign * s.direction for s in base]


def test_a_lookahead_cut_waits_to_know_whether_the_stream_ends() -> None:
    """Look-ahead exhausted exactly at the last ping of a batch, with a gap pending behind a
    settings change: streamed one ping at a time, the scans are those of the one batch (the gap
    ends a scan; the look-ahead does not swallow it)."""
    n = np.array([4] * 7 + [6] * 6 + [4], np.int32)
    t = T0 + np.arange(14, dtype=np.int64) * 50_000_000
    t[13] += 3_000_000_000
    inten = np.full((14, 6), np.nan, np.float32)
    for i in range(14):
        inten[i, : n[i]] = np.arange(n[i]) + 10 * i
    pings = PingBatch(
        t_ns=t,
        raw_angle=np.full(14, 49.3),
        angle_rad=np.full(14, 0.86),
        range_start_m=np.zeros(14, np.float32),
        range_step_m=np.full(14, 0.1, np.float32),
        n_samples=n,
        intensities=inten,
        raw_angle_unit="deg",
    )
    whole = list(assemble_scans([pings], None, max_gap_ns=10**9, max_lookahead_pings=7))
    assert [(s.n_pings, s.start_reason, s.end_reason) for s in whole] == [
        (7, "log", "log"),
        (6, "log", "gap"),
        (1, "gap", "log"),
    ]
    for step in (1, 5):
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(scans_mod, "_STEP_PINGS", step)
            for parts in ([pings], split(pings, range(1, 14)), split(pings, [13])):
                got = list(assemble_scans(parts, None, max_gap_ns=10**9, max_lookahead_pings=7))
                assert_same_scans(got, whole)
