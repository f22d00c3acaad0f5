"""Figures: each returns a Figure with the expected content and labelled axes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

import sonarlab.plot as slp
from sonarlab.errors import ConfigError


def lines_with(ax: Axes, marker: str) -> list[Line2D]:
    return [ln for ln in ax.get_lines() if ln.get_marker() == marker]


def assert_labelled(fig: Figure) -> None:
    """Every axes that shows data names its quantity and unit on both axes."""
    for ax in fig.axes:
        if not ax.get_visible() or not ax.has_data():
            continue
        for text in (ax.get_xlabel(), ax.get_ylabel()):
            assert text, f"unlabelled axis in {ax.get_title()!r}"
            assert "(" in text and ")" in text, f"no unit in axis label {text!r}"


def sim_track(n: int = 200) -> pd.DataFrame:
    t = np.arange(n) * 0.5
    y = 2.0 * np.exp(-t / 30.0) * np.cos(t / 5.0)
    return pd.DataFrame(
        {
            "t_ns": (1_780_308_000_000_000_000 + t * 1e9).astype(np.int64),
            "x_m": t * 0.5,
            "y_m": y,
            "yaw_rad": np.zeros(n),
            "e_traj_m": y,
        }
    )


def test_track_against_the_pipe(tmp_path: Path) -> None:
    tr = sim_track()
    pipe = np.array([[0.0, 0.0], [100.0, 0.0]])
    fig = slp.track(tr, pipe)
    ax = fig.axes[0]
    assert ax.get_aspect() == 1.0
    assert ax.get_xlabel() == "x (m)"
    assert ax.get_ylabel() == "y (m)"
    drawn = [ln.get_label() for ln in ax.get_lines()]
    assert drawn[:2] == ["pipe", "vehicle trajectory"]
    np.testing.assert_allclose(
        np.asarray(ax.get_lines()[1].get_xydata(), dtype=np.float64), tr[["x_m", "y_m"]].to_numpy()
    )
    fig.savefig(tmp_path / "track.png")
    assert (tmp_path / "track.png").stat().st_size > 1000


def test_tracking_error_over_time() -> None:
    tr = sim_track()
    fig = slp.tracking_error(tr)
    assert_labelled(fig)
    line = fig.axes[0].get_lines()[-1]
    x = np.asarray(line.get_xdata(), dtype=np.float64)
    assert x[0] == 0.0
    assert x[-1] == pytest.approx(99.5)
    np.testing.assert_allclose(np.asarray(line.get_ydata(), dtype=np.float64), tr["e_traj_m"])


def test_sim_plots_name_missing_columns() -> None:
    with pytest.raises(ConfigError, match=r"lacks column.*e_traj_m"):
        slp.tracking_error(sim_track().drop(columns=["e_traj_m"]))
    with pytest.raises(ConfigError, match=r"shape \(n, 2\)"):
        slp.track(sim_track(), np.zeros(4))
