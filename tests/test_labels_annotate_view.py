"""The annotator for a thousand scans: the echo band, the snap, the scan index, orders, the layout."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib as mpl
import numpy as np
import pandas as pd
import pytest

mpl.use("Agg")

from matplotlib.backend_bases import KeyEvent, MouseButton, MouseEvent
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.transforms import Bbox

from sonarlab.criterion import BottomModel
from sonarlab.errors import ConfigError
from sonarlab.io import open_log
from sonarlab.labels import LabelStore
from sonarlab.labels.annotate import Annotator
from sonarlab.labels.echo import colour_limits, echo_band, snap
from sonarlab.labels.order import read_queue, scan_order
from sonarlab.labels.scanindex import ScanIndex
from sonarlab.labels.window import AnnotatorWindow, annotate
from sonarlab.scans import assemble_scans
from sonarlab.sim import SimRun, simulate
from sonarlab.types import PingBatch, Scan
from tests.conftest import DEMO


@pytest.fixture(scope="module")
def survey(tmp_path_factory: pytest.TempPathFactory) -> tuple[SimRun, Path]:
    """The demo's survey pass, shortened to 40 s (20 scans), written as MCAP."""
    run = simulate("survey", seed=1, duration_s=40.0)
    path = tmp_path_factory.mktemp("survey") / "survey.mcap"
    run.write(path)
    return run, path


@pytest.fixture(scope="module")
def survey_scans(survey: tuple[SimRun, Path]) -> list[Scan]:
    return list(assemble_scans(open_log(survey[1]).pings()))


@pytest.fixture
def store(tmp_path: Path) -> Any:
    with LabelStore(tmp_path / "labels.db") as s:
        yield s


def pipe_top_range(run: SimRun, row: Any) -> float:
    """Range from the sonar to the top of the pipe at the scan's middle (flat seabed, m)."""
    radius = float(run.params["pipe_diameter_m"]) / 2
    axis_height = radius * (1 - 2 * float(run.params["burial"]))
    middle = (int(row["t_start_ns"]) + int(row["t_end_ns"])) // 2
    track = run.track
    altitude = float(track["altitude_m"].iloc[int(np.searchsorted(track["t_ns"], middle))])
    return math.hypot(float(row["lateral_offset_m"]), altitude - axis_height) - radius


def make_scan(values: np.ndarray[Any, Any], angles_deg: np.ndarray[Any, Any], step: float = 0.01) -> Scan:
    n, width = values.shape
    pings = PingBatch(
        t_ns=np.arange(n, dtype=np.int64) * 1000,
        raw_angle=np.radians(angles_deg),
        angle_rad=np.radians(angles_deg),
        range_start_m=np.zeros(n, np.float32),
        range_step_m=np.full(n, step, np.float32),
        n_samples=np.full(n, width, np.int32),
        intensities=values.astype(np.float32),
    )
    return Scan(index=0, t_start_ns=0, t_end_ns=(n - 1) * 1000, pings=pings, direction=1, complete=True)


# -- the echo band and the colour scale ------------------------------------------------------------


def test_the_echo_band_holds_the_pipe_and_the_seabed_and_little_water(
    survey: tuple[SimRun, Path], survey_scans: list[Scan]
) -> None:
    run, _ = survey
    truth = run.truth
    altitude = run.track["altitude_m"].to_numpy()
    for scan, (_, row) in zip(survey_scans, truth.iterrows(), strict=True):
        band = echo_band(scan)
        assert band.found
        # The sonar sees the seabed below it at its altitude; the band reaches past it...
        nadir = altitude[int(np.searchsorted(run.track["t_ns"], scan.t_start_ns))]
        assert band.top_m < nadir - 0.1 < band.bottom_m
        if row["pipe_visible"]:
            assert band.near_m < pipe_top_range(run, row) < band.far_m
        # ... and shows less than a fifth of the 7 m the pings cover.
        assert band.far_m - band.near_m < 0.2 * 7.0
        assert band.bottom_m - band.top_m < 0.2 * 7.0


def test_a_scan_of_water_only_has_no_band() -> None:
    rng = np.random.default_rng(0)
    scan = make_scan(rng.rayleigh(2.0, (30, 200)).round(), np.linspace(-15, 15, 30))
    band = echo_band(scan)
    assert not band.found
    assert band.near_m == 0.0
    assert band.far_m == pytest.approx(1.99)


def test_the_colour_scale_is_stretched_to_the_echoes(survey_scans: list[Scan]) -> None:
    scan = survey_scans[3]
    lo, hi = colour_limits(scan, echo_band(scan))
    whole_lo, whole_hi = colour_limits(scan)
    values = scan.pings.intensities
    assert lo == whole_lo == float(np.nanpercentile(values, 1.0))
    # Over the whole scan (mostly water) the top would sit far below the echoes' top.
    assert hi > whole_hi
    assert hi <= float(np.nanmax(values))
    assert colour_limits(make_scan(np.full((3, 4), 7.0), np.array([0.0, 1.0, 2.0]))) == (7.0, 8.0)


# -- the snap ---------------------------------------------------------------------------------------


def test_a_click_near_a_pipe_snaps_to_its_centre() -> None:
    angles = np.arange(-20.0, 20.5, 1.0)
    values = np.full((angles.size, 300), 2.0)
    # A pipe at +4.3 deg: its top at 1.50 m, its echo strongest and nearest at its centre.
    for i, a in enumerate(angles):
        off = a - 4.3
        if abs(off) <= 2.5:
            values[i, 150 + round(off**2)] = 200.0 * math.exp(-(off**2) / 2)
    scan = make_scan(values, angles)
    for click in (2.8, 4.3, 5.8):
        snapped = snap(scan, math.radians(click), 1.55)
        assert snapped is not None
        assert abs(math.degrees(snapped.angle_rad) - 4.3) < 0.35
        assert snapped.range_m == pytest.approx(1.50)
    assert snap(scan, math.radians(-12.0), 1.5) is None  # water: placed as clicked


def test_clicks_off_the_true_pipe_centre_snap_within_a_step_on_the_survey(
    survey: tuple[SimRun, Path], survey_scans: list[Scan]
) -> None:
    """The figure of benchmarks/bench_annotate.py, on 40 s of the demo survey."""
    run, _ = survey
    hits, n = 0, 0
    for scan, (_, row) in zip(survey_scans, run.truth.iterrows(), strict=True):
        if not row["pipe_visible"]:
            continue
        true = float(row["pipe_angle_rad"])
        for off in (-1.5, -0.75, 0.75, 1.5):
            snapped = snap(scan, true + math.radians(off), pipe_top_range(run, row))
            n += 1
            hits += snapped is not None and abs(snapped.angle_rad - true) <= math.radians(1.0)
    assert n >= 60
    assert hits / n >= 0.8


def test_the_annotator_snaps_unless_told_to_place_exactly(
    store: LabelStore, survey: tuple[SimRun, Path], survey_scans: list[Scan]
) -> None:
    run, path = survey
    row = run.truth.iloc[4]
    assert row["pipe_visible"]
    sha = open_log(path).sha256()
    ann = Annotator(store, survey_scans, sha, annotator="ann")
    ann.position = 4
    off = float(row["pipe_angle_rad"]) + math.radians(1.5)
    r = pipe_top_range(run, row)
    ann.mark_at(off, r)
    snapped = ann.label(4)
    assert snapped is not None and "snapped from" in ann.status
    assert abs(snapped["pipe_angle_rad"] - row["pipe_angle_rad"]) < math.radians(1.0)
    ann.position = 4
    ann.mark_at(off, r, exact=True)
    exact = ann.label(4)
    assert exact is not None and exact["pipe_angle_rad"] == pytest.approx(off)


# -- the scan index --------------------------------------------------------------------------------


def test_the_index_reads_back_every_scan_exactly_and_removes_its_file(
    survey: tuple[SimRun, Path], survey_scans: list[Scan]
) -> None:
    _, path = survey
    with ScanIndex.build(open_log(path)) as index:
        spill = index.spill_path
        assert spill is not None and spill.exists()
        # 8-bit intensities are spilled as bytes: the file is a quarter of the float32 pings.
        floats = sum(s.pings.intensities.nbytes for s in survey_scans)
        assert spill.stat().st_size < 0.35 * floats
        assert len(index) == len(survey_scans)
        for k in (7, 0, 19, 7):
            got, want = index[k], survey_scans[k]
            assert (got.index, got.t_start_ns, got.t_end_ns, got.direction, got.complete) == (
                want.index,
                want.t_start_ns,
                want.t_end_ns,
                want.direction,
                want.complete,
            )
            for name in ("t_ns", "raw_angle", "angle_rad", "range_start_m", "range_step_m", "n_samples"):
                np.testing.assert_array_equal(getattr(got.pings, name), getattr(want.pings, name))
            np.testing.assert_array_equal(got.pings.intensities, want.pings.intensities)
        assert index[-1].index == survey_scans[-1].index
        assert len(index._cache) <= 4
        assert index.position_of(survey_scans[5].t_start_ns + 1) == 5
        assert index.position_of(survey_scans[0].t_start_ns - 1) is None
    assert not spill.exists()
    with pytest.raises(ValueError, match="closed"):
        index[3]


def test_the_index_keeps_fractional_and_ragged_intensities_exactly(tmp_path: Path) -> None:
    from sonarlab.io.writers import write_pings

    values = np.array([[0.5, 1.25, 3.0], [2.0, np.nan, np.nan], [1.0, 2.0, 300.5]], np.float32)
    pings = PingBatch(
        t_ns=1_780_000_000_000_000_000 + np.arange(3, dtype=np.int64) * 50_000_000,
        raw_angle=np.radians([-1.0, 0.0, 1.0]),
        angle_rad=np.radians([-1.0, 0.0, 1.0]),
        range_start_m=np.zeros(3, np.float32),
        range_step_m=np.full(3, 0.01, np.float32),
        n_samples=np.array([3, 1, 3], np.int32),
        intensities=values,
    )
    path = tmp_path / "frac.mcap"
    write_pings(path, [pings])
    log = open_log(path)
    want = list(assemble_scans(log.pings()))
    with ScanIndex.build(log) as index:
        np.testing.assert_array_equal(index[0].pings.intensities, want[0].pings.intensities)
        assert index[0].pings.n_samples.tolist() == [3, 1, 3]


# -- orders, the queue, resuming, the counter ------------------------------------------------------


def write_queue(path: Path, rows: list[dict[str, object]]) -> Path:
    pd.DataFrame(rows).to_csv(path, index=False)
    return path


def test_orders_by_time_seeded_random_and_queue(tmp_path: Path, survey_scans: list[Scan]) -> None:
    index = ScanIndex.of(survey_scans)
    sha = "ab" * 32
    assert scan_order(index).positions == tuple(range(20))
    shuffled = scan_order(index, "random", seed=3).positions
    assert sorted(shuffled) == list(range(20)) and shuffled != tuple(range(20))
    assert scan_order(index, "random", seed=3).positions == shuffled
    assert scan_order(index, "random", seed=4).positions != shuffled
    mid = [s.t_start_ns + (s.t_end_ns - s.t_start_ns) // 3 for s in survey_scans]
    queue = write_queue(
        tmp_path / "queue.csv",
        [
            {"rank": 1, "log_sha256": sha, "t_ns": mid[12], "scan_index": 12, "purpose": "x", "score": 0.9},
            {
                "rank": 2,
                "log_sha256": "cd" * 32,
                "t_ns": mid[1],
                "scan_index": 1,
                "purpose": "x",
                "score": 0.8,
            },
            {
                "rank": 3,
                "log_sha256": sha.upper(),
                "t_ns": mid[3],
                "scan_index": 3,
                "purpose": "y",
                "score": 0.7,
            },
            {"rank": 4, "log_sha256": sha, "t_ns": 5, "scan_index": 0, "purpose": "y", "score": 0.6},
            {
                "rank": 5,
                "log_sha256": sha,
                "t_ns": mid[12] + 1,
                "scan_index": 12,
                "purpose": "y",
                "score": 0.5,
            },
            {"rank": 6, "log_sha256": sha, "t_ns": mid[0], "scan_index": 0, "purpose": "y", "score": 0.4},
        ],
    )
    order = scan_order(index, "queue", queue=queue, log_sha256=sha)
    assert order.positions == (12, 3, 0)
    assert order.other_logs == 1
    assert [s.split(": ", 1)[0] for s in order.skipped] == [f"{queue}:5", f"{queue}:6"]
    assert "lies in no scan" in order.skipped[0] and "queued twice" in order.skipped[1]
    with pytest.raises(ConfigError, match="needs a queue file"):
        scan_order(index, "queue")


def test_bad_queue_files_are_one_line_errors(tmp_path: Path, survey_scans: list[Scan]) -> None:
    index = ScanIndex.of(survey_scans)
    sha = "ab" * 32
    no_time = write_queue(tmp_path / "a.csv", [{"log_sha256": sha, "scan_index": 1}])
    with pytest.raises(ConfigError, match=r"a\.csv:1: no t_ns column; a queue CSV has the columns"):
        read_queue(no_time, sha, index)
    bad = write_queue(tmp_path / "b.csv", [{"log_sha256": sha, "t_ns": survey_scans[0].t_start_ns}] * 2)
    bad.write_text(bad.read_text() + f"{sha},soon\n")
    with pytest.raises(ConfigError, match=r"b\.csv:4: t_ns 'soon' is not an integer"):
        read_queue(bad, sha, index)
    other = write_queue(tmp_path / "c.csv", [{"log_sha256": "cd" * 32, "t_ns": 1}])
    with pytest.raises(
        ConfigError, match=r"c\.csv: no row names a scan of log abababababab \(1 rows of other"
    ):
        read_queue(other, sha, index)


def test_the_session_resumes_at_the_first_unlabelled_scan_of_its_order(
    store: LabelStore, survey_scans: list[Scan]
) -> None:
    sha = "ab" * 32
    ann = Annotator(store, survey_scans, sha, annotator="ann", order=[5, 2, 9, 0])
    for _ in range(2):
        ann.key("a")
    assert [ann.order[i] for i in range(2)] == [5, 2]
    again = Annotator(store, survey_scans, sha, annotator="ann", order=[5, 2, 9, 0])
    assert again.resume() == 2 and again.scan.index == 9
    in_time = Annotator(store, survey_scans, sha)
    assert in_time.resume() == 0
    in_time.position = 2
    in_time.key("u")
    assert Annotator(store, survey_scans, sha).resume() == 0
    everything = Annotator(store, survey_scans, sha, order=[2, 5])
    assert everything.resume() == 1 and "every scan of the order is labelled" in everything.status


def test_the_counter_counts_done_left_and_marks_per_minute(
    store: LabelStore, survey_scans: list[Scan]
) -> None:
    now = [100.0]
    ann = Annotator(store, survey_scans, "ab" * 32, clock=lambda: now[0], order=range(10))
    assert ann.progress().describe() == "0 done, 10 left · 0 marks, 0.0 per minute"
    ann.key("a")
    ann.key("u")
    ann.key("a")
    now[0] += 30.0
    p = ann.progress()
    assert (p.done, p.left, p.marks) == (3, 7, 3)
    assert p.per_minute == pytest.approx(6.0)
    ann.key("z")  # an undone mark is no mark
    assert ann.progress().marks == 2 and ann.progress().done == 2


def test_eps_is_shown_after_the_mark_never_before(
    tmp_path: Path, store: LabelStore, survey_scans: list[Scan]
) -> None:
    model = BottomModel.fit(survey_scans[:6])
    ann = Annotator(store, survey_scans, "ab" * 32, model=model)
    fig = Figure(figsize=(14, 10), dpi=100)
    FigureCanvasAgg(fig)
    window = AnnotatorWindow(ann, figure=fig)
    assert ann.criterion() is None
    assert "eps" not in window.subheader.get_text() and "eps" not in ann.status
    ann.mark_angle(0.05)
    assert "criterion: eps" in ann.status and ("agrees" in ann.status or "undefined" in ann.status)
    window.redraw()
    assert "eps" not in window.subheader.get_text()  # the next scan is not marked yet
    ann.previous()
    window.redraw()
    result = ann.criterion()
    assert result is not None and result.scan_index == survey_scans[0].index
    assert "criterion: eps" in window.subheader.get_text()


def test_the_previous_scans_mark_is_the_guide(store: LabelStore, survey_scans: list[Scan]) -> None:
    ann = Annotator(store, survey_scans, "ab" * 32)
    ann.position = 3
    assert ann.guide() is None
    ann.mark_angle(0.1)
    assert ann.position == 4 and ann.guide() == pytest.approx(0.1)
    ann.key("a")
    assert ann.guide() is None  # scan 4 is absent: no angle to draw


# -- the window --------------------------------------------------------------------------------------


def window_of(store: LabelStore, scans: list[Scan], **kw: Any) -> tuple[Figure, AnnotatorWindow]:
    fig = Figure(figsize=(14, 10), dpi=100)  # the 1400 x 1000 window
    FigureCanvasAgg(fig)
    window = AnnotatorWindow(Annotator(store, scans, "ab" * 32, **kw), figure=fig)
    fig.canvas.draw()
    return fig, window


def overlap(a: Bbox, b: Bbox) -> bool:
    return bool(a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1)


@pytest.mark.parametrize("full", [False, True], ids=["echo-band", "full-fan"])
def test_the_window_layout_at_1400_by_1000(store: LabelStore, survey_scans: list[Scan], full: bool) -> None:
    fig, window = window_of(store, survey_scans)
    if full:
        fig.canvas.callbacks.process("key_press_event", KeyEvent("key_press_event", fig.canvas, "f"))
        fig.canvas.draw()
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    axes = {
        "fan": window.fan_ax,
        "rectified": window.rect_ax,
        "profile": window.profile_ax,
        "colour bar": window.colourbar_ax,
    }
    boxes = {name: ax.get_tightbbox(renderer) for name, ax in axes.items()}  # with labels and titles
    window_box = Bbox.from_bounds(0, 0, 1400, 1000)
    texts = [window.header, window.subheader, window.status_text, window.help_text]
    for name, box in boxes.items():
        assert box is not None
        assert window_box.contains(box.x0, box.y0) and window_box.contains(box.x1, box.y1), name
        for other, other_box in boxes.items():
            if other != name:
                assert other_box is not None and not overlap(box, other_box), (name, other)
        for text in texts:
            assert not overlap(box, text.get_window_extent(renderer)), (name, text.get_text())
    # The views fill the window: together they take most of its width, the fan a good share.
    fan = window.fan_ax.get_window_extent(renderer)
    rect = window.rect_ax.get_window_extent(renderer)
    assert fan.width + rect.width > 0.75 * 1400
    assert fan.height > 0.3 * 1000
    if not full:
        band = window.annotator.summary.band
        top, bottom = (window.fan_ax.transData.transform((0.0, d))[1] for d in (band.top_m, band.bottom_m))
        assert abs(top - bottom) >= 0.5 * fan.height
        near, far = (window.rect_ax.transData.transform((0.0, r))[1] for r in (band.near_m, band.far_m))
        assert abs(near - far) >= 0.95 * rect.height


def test_the_cursor_is_shown_in_both_views_with_its_pings_profile(
    store: LabelStore, survey_scans: list[Scan]
) -> None:
    fig, window = window_of(store, survey_scans)
    band = window.annotator.summary.band
    r, angle = 0.5 * (band.near_m + band.far_m), math.radians(6.0)
    px, py = window.fan_ax.transData.transform((r * math.sin(angle), r * math.cos(angle)))
    fig.canvas.callbacks.process("motion_notify_event", MouseEvent("motion_notify_event", fig.canvas, px, py))
    readout = "+6.0°, " + f"{r:.2f} m"
    assert window._fan_readout.get_text() == readout
    assert window._rect_readout.get_text() == readout
    cross = window._rect_cross.get_data()
    assert float(np.asarray(cross[0])[0]) == pytest.approx(6.0)
    assert float(np.asarray(cross[1])[0]) == pytest.approx(r)
    scan = window.annotator.scan
    ping = int(np.argmin(np.abs(scan.pings.angle_rad - angle)))
    shown = np.asarray(window._profile_line.get_ydata(), float)
    np.testing.assert_array_equal(shown, scan.pings.intensities[ping])
    assert "under the cursor: +6.0°" in window.profile_ax.get_title()
    # A click in the rectified view marks too (Shift: exactly there).
    qx, qy = window.rect_ax.transData.transform((-4.0, r))
    event = MouseEvent("button_press_event", fig.canvas, qx, qy, button=MouseButton.LEFT, key="shift")
    fig.canvas.callbacks.process("button_press_event", event)
    label = window.annotator.label(0)
    assert label is not None and math.degrees(label["pipe_angle_rad"]) == pytest.approx(-4.0, abs=0.05)


def test_the_colour_scale_key_switches_to_the_sessions(store: LabelStore, survey_scans: list[Scan]) -> None:
    fig, window = window_of(store, survey_scans)
    own = window.limits
    fig.canvas.callbacks.process("key_press_event", KeyEvent("key_press_event", fig.canvas, "c"))
    assert window.session_scale and window.limits == window.session_limits != own
    vmins = [s.vmin for s in window.annotator.scans.summaries]
    assert window.session_limits[0] == pytest.approx(float(np.median(vmins)))


def test_annotate_opens_a_session_on_a_log_and_closes_what_it_opened(tmp_path: Path) -> None:
    store_path = tmp_path / "labels.db"
    window = annotate(DEMO, store_path, label_set="nb")
    index = window.annotator.scans
    spill = index.spill_path
    assert spill is not None and spill.exists()
    assert window.figure.get_size_inches().tolist() == [14.0, 10.0]  # Agg here: a still figure
    window.annotator.key("a")
    window.close()
    assert not spill.exists()
    with LabelStore(store_path) as store:
        assert store.labels(None, "nb")["kind"].tolist() == ["absent"]
    again = annotate(DEMO, store_path, label_set="nb")
    assert again.annotator.position == 1  # resumed after the scan marked before
    again.close()


# -- the command -------------------------------------------------------------------------------------


def test_the_command_takes_an_order_and_a_queue(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from tests.conftest import run_cli

    seen: list[tuple[int, ...]] = []

    def fake_show(window: AnnotatorWindow) -> None:
        seen.append(tuple(window.annotator.scans.summaries[k].index for k in window.annotator.order))
        window.annotator.key("a")
        window.close()

    monkeypatch.setattr(mpl, "get_backend", lambda: "QtAgg")
    monkeypatch.setattr(AnnotatorWindow, "show", fake_show)
    store = str(tmp_path / "labels.db")
    base = ["label", "annotate", str(DEMO), "--store", store]
    out = run_cli(*base, "--order", "queue", ok=False)
    assert "--order queue needs --queue FILE" in out
    scans = list(assemble_scans(open_log(DEMO).pings()))
    sha = open_log(DEMO).sha256()
    queue = write_queue(
        tmp_path / "q.csv",
        [{"log_sha256": sha, "t_ns": scans[k].t_start_ns, "rank": r} for r, k in enumerate((4, 1, 7))],
    )
    out = run_cli(*base, "--queue", str(queue))
    assert seen[-1] == (4, 1, 7)
    assert "1 of 3 scans of" in out and "1 marks this session" in out
    run_cli(*base, "--queue", str(queue))
    assert seen[-1] == (4, 1, 7)  # the same order, resumed at scan 1
    with LabelStore(store) as s:
        assert sorted(s.labels(sha)["scan_index"].tolist()) == [1, 4]
    run_cli(*base, "--order", "random", "--seed", "5")
    assert sorted(seen[-1]) == list(range(len(scans))) and seen[-1] != tuple(range(len(scans)))
    bad = write_queue(tmp_path / "bad.csv", [{"log_sha256": sha, "scan": 1}])
    out = run_cli(*base, "--queue", str(bad), ok=False)
    assert "bad.csv:1: no t_ns column" in out
    out = run_cli(*base, "--start-scan", "99", ok=False)
    assert "no scan 99 in this order" in out


def test_a_scan_left_behind_is_freed(store: LabelStore, survey_scans: list[Scan]) -> None:
    """A session shows a thousand scans: what a redraw replaces must not stay alive."""
    import gc
    import weakref

    _, window = window_of(store, survey_scans)
    meshes = [weakref.ref(ax.collections[0]) for ax in (window.fan_ax, window.rect_ax)]
    for _ in range(3):
        window.annotator.next()
        window.redraw()
    gc.collect()
    assert [m() for m in meshes] == [None, None]
