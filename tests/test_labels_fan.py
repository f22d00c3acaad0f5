from __future__ import annotations

import math

import matplotlib as mpl
import numpy as np
import pytest

mpl.use("Agg")

import matplotlib.pyplot as plt
from matplotlib.colors import to_rgba

from sonarlab.plot.fan import draw_fan, fan_geometry
from sonarlab.types import PingBatch, Scan


def make_scan(angles_deg: list[float], *, width: int = 4, step: float = 0.5, start: float = 1.0) -> Scan:
    n = len(angles_deg)
    inten = np.arange(n * width, dtype=np.float32).reshape(n, width)
    n_samples = np.full(n, width, np.int32)
    n_samples[0] = width - 1
    inten[0, -1] = np.nan
    pings = PingBatch(
        t_ns=np.arange(n, dtype=np.int64) * 1000,
        raw_angle=np.array(angles_deg, float),
        angle_rad=np.radians(angles_deg),
        range_start_m=np.full(n, start, np.float32),
        range_step_m=np.full(n, step, np.float32),
        n_samples=n_samples,
        intensities=inten,
        raw_angle_unit="deg",
    )
    return Scan(index=3, t_start_ns=0, t_end_ns=(n - 1) * 1000, pings=pings, direction=1, complete=True)


def test_geometry_puts_starboard_right_and_depth_down() -> None:
    fan = fan_geometry(make_scan([-10.0, 0.0, 10.0]))
    x, y, values, in_metres = fan.x, fan.y, fan.values, fan.in_metres
    assert in_metres
    assert x.shape == (4, 5) and values.shape == (3, 4)
    # Cell centres of the starboard ping (the last row once sorted) have x > 0, all y > 0.
    assert (x[2:, 1:] > 0).all()
    assert (x[:2, 1:] < 0).all()
    assert (y[:, 1:] > 0).all()
    # Range edges: start 1.0, step 0.5, so edges at 0.75, 1.25, ... along angle 0 -> x=0 row absent;
    # the radius of corners is exactly the range edges.
    np.testing.assert_allclose(np.hypot(x[0], y[0]), [0.75, 1.25, 1.75, 2.25, 2.75])


def test_geometry_sorts_by_angle_for_a_port_going_sweep() -> None:
    scan = make_scan([10.0, 0.0, -10.0])
    values = fan_geometry(scan).values
    # The -10 deg ping (last logged) is drawn first; the first logged ping (NaN last sample) is last.
    np.testing.assert_array_equal(values[0], scan.pings.intensities[2])
    assert np.isnan(values[2, -1])


def test_geometry_leaves_angular_gaps_blank() -> None:
    fan = fan_geometry(make_scan([-20.0, -19.0, -18.0, 18.0, 19.0, 20.0]))
    x, values = fan.x, fan.values
    assert values.shape[0] == 7
    assert np.isnan(values[3]).all()
    assert not np.isnan(values[4]).all()
    angles = np.degrees(np.arctan2(x[:, 1], 1.0))  # sign only matters
    assert (np.sign(angles[:4]) < 0).all() and (np.sign(angles[-3:]) > 0).all()


def test_geometry_without_a_range_step_counts_samples() -> None:
    scan = make_scan([0.0, 1.0], step=float("nan"))
    fan = fan_geometry(scan)
    x, y, in_metres = fan.x, fan.y, fan.in_metres
    assert not in_metres
    assert math.isclose(float(np.hypot(x, y).max()), 3.5)  # four samples, edges at -0.5 .. 3.5


def test_geometry_rejects_an_empty_scan() -> None:
    empty = Scan(
        index=0, t_start_ns=0, t_end_ns=0, pings=PingBatch.empty("deg", 3), direction=1, complete=False
    )
    with pytest.raises(ValueError, match="scan 0 has no pings"):
        fan_geometry(empty)


def test_draw_fan_draws_axis_pipe_and_a_colourbar_mappable() -> None:
    fig, ax = plt.subplots()
    mesh = draw_fan(ax, make_scan([-10.0, -5.0, 0.0, 5.0, 10.0]), pipe_angle_rad=math.radians(5), vmax=10.0)
    fig.colorbar(mesh, ax=ax)
    assert mesh.get_clim()[1] == 10.0
    shown = mesh.get_array()
    assert isinstance(shown, np.ma.MaskedArray)
    assert int(np.asarray(shown.mask).sum()) == 1
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    axis = lines["sonar axis"]
    assert to_rgba(axis.get_color()) == to_rgba("red")
    np.testing.assert_allclose(np.asarray(axis.get_xdata(), float), np.zeros(2))
    pipe = lines["pipe centre"]
    end = np.asarray(pipe.get_xdata(), float)[1], np.asarray(pipe.get_ydata(), float)[1]
    assert end[0] > 0 and end[1] > 0
    assert pipe.get_path_effects()  # white with a dark edge: visible on echoes and in the legend
    assert ax.yaxis_inverted()
    assert "(m)" in ax.get_xlabel() and "starboard" in ax.get_xlabel()
    assert "depth" in ax.get_ylabel()
    plt.close(fig)


def test_draw_fan_without_axis_line() -> None:
    fig, ax = plt.subplots()
    draw_fan(ax, make_scan([-1.0, 1.0]), axis_line=False)
    assert not ax.get_lines()
    plt.close(fig)
