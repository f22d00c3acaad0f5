"""Figures: each returns a Figure with the expected content and labelled axes."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

import sonarlab.plot as slp
from sonarlab.criterion import BottomModel
from sonarlab.errors import ConfigError
from sonarlab.evaluate import Evaluation
from sonarlab.evaluate import evaluate as sl_evaluate
from sonarlab.types import Scan
from tests.conftest import ROOT, run_cli
from tests.test_criterion import scans_of, seabed_scans, sector_log
from tests.test_evaluate import Campaign, at, labels, make_campaign, results


def lines_with(ax: Axes, marker: str) -> list[Line2D]:
    return [ln for ln in ax.get_lines() if ln.get_marker() == marker]


def n_points(lines: list[Line2D]) -> int:
    return sum(len(np.asarray(ln.get_xdata())) for ln in lines)


def assert_labelled(fig: Figure) -> None:
    """Every axes that shows data names its quantity and unit on both axes (colour bars: one)."""
    for ax in fig.axes:
        if hasattr(ax, "_colorbar"):
            assert "(" in ax.get_ylabel() + ax.get_xlabel()
            continue
        if not ax.get_visible() or not ax.has_data():
            continue
        xlabel = ax.get_xlabel() or next(
            (a.get_xlabel() for a in ax.get_shared_x_axes().get_siblings(ax) if a.get_xlabel()), ""
        )
        for text in (xlabel, ax.get_ylabel()):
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
    assert ax.get_xlabel() == "east, y (m)"
    assert ax.get_ylabel() == "north, x (m)"
    drawn = [ln.get_label() for ln in ax.get_lines()]
    assert drawn[:2] == ["pipe", "vehicle trajectory"]
    np.testing.assert_allclose(
        np.asarray(ax.get_lines()[1].get_xydata(), dtype=np.float64), tr[["y_m", "x_m"]].to_numpy()
    )
    fig.savefig(tmp_path / "track.png")
    assert (tmp_path / "track.png").stat().st_size > 1000


def test_a_turn_to_starboard_is_clockwise_on_the_map() -> None:
    # Heading north (x), then turning to starboard: east (y) grows. Seen from above on a chart
    # (east right, north up) that is a clockwise turn, as a helmsman sees it.
    phi = np.linspace(0.0, math.pi / 2, 50)
    north = np.concatenate([np.linspace(-10.0, 0.0, 20), 5.0 * np.sin(phi)])
    east = np.concatenate([np.zeros(20), 5.0 * (1.0 - np.cos(phi))])
    tr = pd.DataFrame({"t_ns": np.arange(70, dtype=np.int64), "x_m": north, "y_m": east})
    line = slp.track(tr, np.zeros((0, 2))).axes[0].get_lines()[0]
    xy = np.asarray(line.get_xydata(), dtype=np.float64)
    d1, d2 = xy[10] - xy[0], xy[-1] - xy[-10]
    assert d1[0] * d2[1] - d1[1] * d2[0] < 0  # negative cross product: clockwise on the figure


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


# -- evaluation figures -----------------------------------------------------------------------


def evaluation_with_misses() -> Evaluation:
    angles_deg = [1.0, -1.5, 3.0, -4.0, 8.0, -12.0, 30.0, 0.2]
    eps = [-0.1, 0.2, 0.1, -0.3, 0.5, -0.8, 1.2, 0.05]  # two misses; the last is in the dead band
    lab = labels([(at(k), "pipe_angle", a, None) for k, a in enumerate(angles_deg)])
    lab = pd.concat(
        [lab, labels([(at(8), "side_only", math.nan, "right"), (at(9), "absent", math.nan, None)])]
    )
    return sl_evaluate(results([*eps, 0.3, math.nan]), lab, dead_band_rad=math.radians(0.5))


def test_eps_angle_draws_one_plus_per_miss() -> None:
    ev = evaluation_with_misses()
    assert ev.n_evaluated - ev.n_correct == 2
    fig = slp.eps_angle(ev)
    ax = fig.axes[0]
    assert_labelled(fig)
    assert "deg" in ax.get_xlabel()
    pluses = lines_with(ax, "+")
    assert n_points(pluses) == 2
    dots = lines_with(ax, "o")
    assert n_points(dots) == 5  # 5 placed + side-only not
    xs = np.sort(np.concatenate([np.asarray(ln.get_xdata(), dtype=np.float64) for ln in pluses]))
    np.testing.assert_allclose(xs, [-1.5, 1.0])
    assert ax.get_title() == ev.headline()
    texts = [t.get_text() for t in ax.get_legend().get_texts()]  # type: ignore[union-attr]
    assert "side-only labels, not shown (1)" in texts
    # the joined frame alone works too
    again = slp.eps_angle(ev.joined).axes[0]
    assert n_points(lines_with(again, "+")) == 2


def test_eps_angle_wants_joined_columns() -> None:
    with pytest.raises(
        ConfigError,
        match=r"the frame lacks pipe_angle_rad, evaluable, correct; "
        r"pass sonarlab\.evaluate\(results, labels\)",
    ):
        slp.eps_angle(pd.DataFrame({"eps": [0.1]}))


def test_series_wants_replay_results() -> None:
    with pytest.raises(
        ConfigError,
        match=r"series needs per-scan replay results; the frame lacks t_start_ns, t_end_ns; "
        r"pass sonarlab\.replay\(log, model\)",
    ):
        slp.series(pd.DataFrame({"eps": [0.1]}))


def test_series_over_time_with_labels() -> None:
    ev = evaluation_with_misses()
    res = results([-0.1, 0.2, 0.1, -0.3, 0.5, -0.8, 1.2, 0.05, 0.3, math.nan])
    lab = pd.concat(
        [
            labels(
                [
                    (at(k), "pipe_angle", a, None)
                    for k, a in enumerate([1.0, -1.5, 3.0, -4.0, 8.0, -12.0, 30.0])
                ]
            ),
            labels([(at(8), "side_only", math.nan, "right"), (at(9), "absent", math.nan, None)]),
        ]
    )
    fig = slp.series(res, lab)
    assert len(fig.axes) == 2
    assert_labelled(fig)
    ax_eps, ax_lab = fig.axes
    eps_line = ax_eps.get_lines()[1]
    t = np.asarray(eps_line.get_xdata(), dtype=np.float64)
    assert t[0] == pytest.approx(0.45)  # mid-scan, seconds since the first scan starts
    assert t[-1] == pytest.approx(9.45)
    assert n_points(lines_with(ax_eps, "+")) == ev.n_wrong
    assert n_points(lines_with(ax_lab, "^")) == 1
    assert n_points(lines_with(ax_lab, "x")) == 1
    alone = slp.series(res)
    assert len(alone.axes) == 1
    assert_labelled(alone)


# -- scan figures -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def model_and_scans() -> tuple[BottomModel, list[Scan]]:
    model = BottomModel.fit(seabed_scans())
    return model, scans_of(sector_log([0.5, -0.4], seed=5))


def test_scan_fan_with_eps_and_pipe_centre(model_and_scans: tuple[BottomModel, list[Scan]]) -> None:
    model, scans = model_and_scans
    s = scans[0]
    result = model.evaluate_scan(s)
    angle = math.atan2(0.5, 2.0)
    fig = slp.scan(s, result=result, label={"pipe_angle_rad": angle, "side": "right", "kind": "pipe_angle"})
    ax = fig.axes[0]
    assert_labelled(fig)
    title = ax.get_title()
    assert f"ε = {result.eps:+.3f}" in title
    assert f"pipe at {math.degrees(angle):+.1f}° (starboard)" in title
    with_unit = slp.scan(s, result=result, eps_unit="nats").axes[0].get_title()
    assert f"ε = {result.eps:+.3f} nats" in with_unit
    # the longest title (eps, unit, label, wrong sign) fits inside the figure, even over the narrow
    # fan of a small sector
    from tests.test_labels_fan import make_scan

    narrow = replace(make_scan([-20.0, -10.0, 0.0, 10.0, 20.0], width=40), index=12345)
    full = slp.scan(narrow, result={"eps": -12.951}, label=math.radians(16.9), eps_unit="nats")
    FigureCanvasAgg(full).draw()  # type: ignore[no-untyped-call]
    box = full.axes[0].title.get_window_extent()
    assert "wrong sign" in full.axes[0].get_title()
    assert full.bbox.x0 <= box.x0 and box.x1 <= full.bbox.x1
    assert "wrong sign" not in title
    names = [ln.get_label() for ln in ax.get_lines()]
    assert "sonar axis" in names
    assert "pipe centre" in names
    assert fig.axes[1].get_ylabel() == "intensity (raw device units)"  # the colour bar
    wrong = slp.scan(s, result=result, label=-angle).axes[0].get_title()
    assert "wrong sign" in wrong
    # an angle as a numpy scalar (e.g. taken from a frame) is an angle too
    as_numpy = slp.scan(s, result=result, label=np.float32(-angle)).axes[0]
    assert "wrong sign" in as_numpy.get_title()
    assert "pipe centre" in [ln.get_label() for ln in as_numpy.get_lines()]
    row = pd.Series({"eps": float("nan")})
    assert "ε undefined" in slp.scan(s, result=row).axes[0].get_title()


def test_profiles_from_pipe_and_seabed(model_and_scans: tuple[BottomModel, list[Scan]]) -> None:
    _, scans = model_and_scans
    s = scans[0]
    angle = math.atan2(0.5, 2.0)
    fig = slp.profiles(s, angle, n=3)
    ax_pipe, ax_bed = fig.axes
    assert ax_pipe.get_xlabel() == "range (m)"
    assert ax_pipe.get_ylabel() == "intensity (raw device units)"
    assert len(ax_pipe.get_lines()) == 3
    assert len(ax_bed.get_lines()) == 3
    pipe_angles = [float(str(ln.get_label()).rstrip("°")) for ln in ax_pipe.get_lines()]
    bed_angles = [float(str(ln.get_label()).rstrip("°")) for ln in ax_bed.get_lines()]
    assert all(abs(a - math.degrees(angle)) < 2.0 for a in pipe_angles)
    assert all(abs(a - math.degrees(angle)) > 20.0 for a in bed_angles)
    # the pipe echo is earlier and sharper: its peak comes at a shorter range than the seabed's
    r = np.asarray(ax_pipe.get_lines()[0].get_xdata(), dtype=np.float64)
    peak_pipe = r[np.argmax(np.asarray(ax_pipe.get_lines()[0].get_ydata(), dtype=np.float64))]
    peak_bed = r[np.argmax(np.asarray(ax_bed.get_lines()[0].get_ydata(), dtype=np.float64))]
    assert peak_pipe < peak_bed
    with pytest.raises(
        ConfigError, match=r"finite pipe angle.*; pass n >= 1 and the pipe centre's angle in radians"
    ):
        slp.profiles(s, math.nan)


def test_hist_of_a_scan(model_and_scans: tuple[BottomModel, list[Scan]]) -> None:
    model, scans = model_and_scans
    s = scans[1]
    fig = slp.hist(model, s)
    ax = fig.axes[0]
    assert_labelled(fig)
    bars = ax.containers
    assert len(bars) == 3
    v_pos, v_neg = model.histograms(s)
    heights = [np.array([p.get_height() for p in c]) for c in bars]
    np.testing.assert_allclose(heights[0], v_pos)
    np.testing.assert_allclose(heights[1], v_neg)
    np.testing.assert_allclose(heights[2], model.p1)
    result = model.evaluate_scan(s)
    assert f"ε = {result.eps:+.3f}" in ax.get_title()
    assert result.eps < 0  # pipe to port in this scan


# -- the plot commands ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> Campaign:
    return make_campaign(tmp_path_factory.mktemp("plot-campaign"))


def test_plot_commands_write_figures(campaign: Campaign, tmp_path: Path) -> None:
    survey, labels_db, model = str(campaign.surveys[0]), str(campaign.labels), str(campaign.model)
    common = ["--half-angle", "30"]
    made = {
        "eps-angle.png": ["eps-angle", survey, "--labels", labels_db, "--bottom", model, *common],
        "scan.svg": ["scan", survey, "--scan", "3", "--bottom", model, "--labels", labels_db, *common],
        "profiles.pdf": ["profiles", survey, "--scan", "3", "--labels", labels_db, *common],
        "hist.png": ["hist", survey, "--scan", "3", "--bottom", model, *common],
        "series.png": ["series", survey, "--bottom", model, "--labels", labels_db, *common],
    }
    for name, args in made.items():
        out = run_cli("plot", *args, "-o", str(tmp_path / name))
        assert f"wrote {tmp_path / name}" in out
        assert (tmp_path / name).stat().st_size > 1000
    assert (tmp_path / "scan.svg").read_text().lstrip().startswith("<?xml")
    assert (tmp_path / "profiles.pdf").read_bytes().startswith(b"%PDF")


def test_plot_command_errors(campaign: Campaign, tmp_path: Path) -> None:
    survey, model = str(campaign.surveys[0]), str(campaign.model)
    out = run_cli(
        "plot", "hist", survey, "--scan", "99", "--bottom", model, "-o", str(tmp_path / "h.png"), ok=False
    )
    assert "no scan 99" in out
    out = run_cli(
        "plot", "hist", survey, "--scan", "1", "--bottom", model, "-o", str(tmp_path / "h.jpg"), ok=False
    )
    assert ".png, .svg or .pdf" in out
    out = run_cli("plot", "profiles", survey, "--scan", "1", "-o", str(tmp_path / "p.png"), ok=False)
    assert "--pipe-angle" in out
    out = run_cli(
        "plot",
        "profiles",
        survey,
        "--scan",
        "1",
        "--pipe-angle",
        "3",
        "-n",
        "0",
        "-o",
        str(tmp_path / "p.png"),
        ok=False,
    )
    assert "Invalid value for '-n': 0 is not in the range x>=1" in out


def test_plot_scan_with_two_label_sets_in_the_scan(campaign: Campaign, tmp_path: Path) -> None:
    import sonarlab as sl
    from sonarlab.labels import LabelStore
    from tests.test_criterion import HALF

    log = sl.open_log(campaign.surveys[0])
    scan = next(s for s in sl.assemble_scans(log.pings(), HALF) if s.index == 1)
    store_path = tmp_path / "two-sets.db"
    with LabelStore(store_path) as store:
        store.add(log.sha256(), scan.t_start_ns, pipe_angle_rad=0.1, label_set="alice")
        store.add(log.sha256(), scan.t_end_ns, pipe_angle_rad=0.2, label_set="bob")
    args = ["plot", "scan", str(campaign.surveys[0]), "--scan", "1", "--half-angle", str(math.degrees(HALF))]
    out = run_cli(*args, "--labels", str(store_path), "-o", str(tmp_path / "s.png"), ok=False)
    assert f"{store_path}: scan 1 of {campaign.surveys[0]} has labels in 2 sets (alice, bob)" in out
    assert "choose one with --label-set" in out
    run_cli(*args, "--labels", str(store_path), "--label-set", "bob", "-o", str(tmp_path / "s.png"))


def test_plot_track_of_a_simulated_log(tmp_path: Path) -> None:
    from sonarlab.io.writers import write_pings

    tr = sim_track(50)
    log = tmp_path / "run.csv"
    records: list[tuple[int, dict[str, float | int]]] = [
        (int(t), {"t_ns": int(t), "x_m": float(x), "y_m": float(y), "e_traj_m": float(e)})
        for t, x, y, e in zip(tr["t_ns"], tr["x_m"], tr["y_m"], tr["e_traj_m"], strict=True)
    ]
    write_pings(log, [sector_log([0.3], seed=2)], extra={"/sonarlab/track": records})
    pipe = tmp_path / "pipe.csv"
    pd.DataFrame({"x_m": [0.0, 30.0], "y_m": [0.0, 0.0]}).to_csv(pipe, index=False)
    run_cli("plot", "track", str(log), "--pipe", str(pipe), "-o", str(tmp_path / "track.png"))
    run_cli("plot", "track", str(log), "--error", "-o", str(tmp_path / "error.png"))
    bad = tmp_path / "bad-pipe.csv"
    bad.write_text("east,north\n0,0\n", encoding="utf-8")
    out = run_cli("plot", "track", str(log), "--pipe", str(bad), "-o", str(tmp_path / "t.png"), ok=False)
    assert "bad-pipe.csv:1: the pipe CSV lacks column(s) x_m, y_m; it has east, north" in out
    bad.write_text("x_m,y_m\n0,zero\n", encoding="utf-8")
    out = run_cli("plot", "track", str(log), "--pipe", str(bad), "-o", str(tmp_path / "t.png"), ok=False)
    assert "x_m and y_m must be numbers" in out
    assert (tmp_path / "track.png").stat().st_size > 1000
    assert (tmp_path / "error.png").stat().st_size > 1000


def test_plot_track_takes_the_pipe_from_a_simulated_log(tmp_path: Path) -> None:
    from sonarlab.cli.plot import _pipe_stream
    from sonarlab.io import read_extra
    from sonarlab.sim import PIPE_TOPIC, simulate

    run = simulate("straight", 0, duration_s=20.0, fit_duration_s=60.0)
    log = tmp_path / "run.mcap"
    run.write(log)
    ((_, record),) = read_extra(log, PIPE_TOPIC)
    np.testing.assert_allclose(np.column_stack([record["x_m"], record["y_m"]]), run.pipe_xy)
    np.testing.assert_allclose(_pipe_stream(log), run.pipe_xy)
    run_cli("plot", "track", str(log), "-o", str(tmp_path / "track.png"))
    assert (tmp_path / "track.png").stat().st_size > 1000
    # A log without the stream still plots the track alone.
    assert _pipe_stream(ROOT / "data_fixtures" / "mcap-ros2-sonarecho.mcap").shape == (0, 2)
