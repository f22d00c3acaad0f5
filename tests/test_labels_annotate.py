from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import matplotlib as mpl
import pytest

mpl.use("Agg")

from matplotlib.backend_bases import KeyEvent, MouseButton, MouseEvent
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from sonarlab.io import open_log
from sonarlab.labels import LabelStore
from sonarlab.labels.annotate import Annotator, describe_label
from sonarlab.labels.window import AnnotatorWindow
from sonarlab.scans import assemble_scans
from sonarlab.types import Scan
from tests.conftest import DEMO


@pytest.fixture(scope="module")
def scans() -> list[Scan]:
    return list(assemble_scans(open_log(DEMO, progress=False).pings()))


@pytest.fixture(scope="module")
def sha() -> str:
    return open_log(DEMO, progress=False).sha256()


@pytest.fixture
def store(tmp_path: Path) -> Any:
    with LabelStore(tmp_path / "labels.db") as s:
        yield s


def test_a_click_marks_the_angle_seen_from_the_sonar(store: LabelStore, scans: list[Scan], sha: str) -> None:
    ann = Annotator(store, scans, sha, annotator="ann")
    ann.position = 2
    rev = ann.click(1.0, math.sqrt(3.0))  # 30 deg to starboard
    assert rev is not None
    assert ann.position == 3  # moved on
    row = store.labels(sha).iloc[0]
    assert math.isclose(row["pipe_angle_rad"], math.radians(30))
    assert row["side"] == "right"
    assert (row["scan_index"], row["t_start_ns"], row["t_end_ns"]) == (
        2,
        scans[2].t_start_ns,
        scans[2].t_end_ns,
    )
    assert scans[2].contains(int(row["t_ns"]))
    assert row["annotator"] == "ann"
    label = ann.label(2)
    assert label is not None
    assert describe_label(label) == "pipe at +30.0 deg (right), by ann"


def test_clicks_outside_the_sector_or_off_the_fan_mark_nothing(
    store: LabelStore, scans: list[Scan], sha: str
) -> None:
    ann = Annotator(store, scans, sha)
    assert ann.click(5.0, 1.0) is None  # about 79 deg, the sector is +-36
    assert "outside the scanned sector" in ann.status
    assert ann.click(None, None) is None
    assert ann.click(0.0, 0.0) is None
    assert store.labels(sha).empty
    assert ann.position == 0


def test_keys_navigate_mark_and_undo(store: LabelStore, scans: list[Scan], sha: str) -> None:
    ann = Annotator(store, scans, sha, annotator="ann")
    assert ann.key("p") and ann.position == 0 and "first scan" in ann.status
    assert ann.key("n") and ann.position == 1
    assert ann.key("s") and ann.position == 2 and "skipped scan 1" in ann.status
    assert not ann.key("x")
    assert ann.key("a") and ann.position == 3
    assert ann.key("u") and ann.position == 4
    labels = store.labels(sha)
    assert labels["kind"].tolist() == ["absent", "unusable"]
    assert labels["scan_index"].tolist() == [2, 3]
    # Relabel scan 2 with an angle, then undo: the absent label comes back as a new revision.
    ann.position = 2
    ann.mark_angle(-0.2)
    assert ann.label(2) is not None and ann.label(2)["kind"] == "pipe_angle"  # type: ignore[index]
    assert ann.key("z")
    assert ann.position == 2
    back = ann.label(2)
    assert back is not None and back["kind"] == "absent"
    assert len(store.history(sha, int(back["t_ns"]))) == 3
    # Undo the unusable mark: scan 3 had no label before, so it is retracted.
    assert ann.key("z")
    assert ann.position == 3
    assert ann.label(3) is None
    assert ann.key("z") and ann.label(2) is None
    assert ann.undo() is None and ann.status == "nothing to undo"
    assert store.labels(sha).empty
    assert len(store.revisions()) == 6  # nothing was deleted
    assert ann.key("q") and ann.done


def test_last_scan_stays_last(store: LabelStore, scans: list[Scan], sha: str) -> None:
    ann = Annotator(store, scans, sha)
    ann.position = len(scans) - 1
    ann.key("a")
    assert ann.position == len(scans) - 1
    ann.key("n")
    assert "last scan" in ann.status


def test_the_label_shown_compares_times_as_integers(store: LabelStore, scans: list[Scan], sha: str) -> None:
    # Times near 1.8e18 ns are 256 ns apart as float64: middle and middle + 1 would compare equal.
    middle = scans[1].t_start_ns // 512 * 512
    scan = replace(scans[1], t_start_ns=middle - 1000, t_end_ns=middle + 1000)
    store.add(sha, middle + 2000, kind="absent", t_start_ns=middle + 1, t_end_ns=middle + 3000)
    assert Annotator(store, [scan], sha).label() is None
    store.add(sha, middle + 2000, kind="unusable", t_start_ns=middle, t_end_ns=middle + 3000)
    shown = Annotator(store, [scan], sha).label()
    assert shown is not None and shown["kind"] == "unusable"


def test_no_scans_is_an_error(store: LabelStore, sha: str) -> None:
    with pytest.raises(ValueError, match="no scans"):
        Annotator(store, [], sha)


def press(fig: Figure, key: str) -> None:
    fig.canvas.callbacks.process("key_press_event", KeyEvent("key_press_event", fig.canvas, key))


def click(
    fig: Figure, ax: Any, x: float, y: float, button: MouseButton = MouseButton.LEFT, key: str | None = None
) -> None:
    px, py = ax.transData.transform((x, y))
    event = MouseEvent("button_press_event", fig.canvas, px, py, button=button, key=key)
    fig.canvas.callbacks.process("button_press_event", event)


def test_window_driven_by_synthetic_events(tmp_path: Path, scans: list[Scan], sha: str) -> None:
    path = tmp_path / "labels.db"
    with LabelStore(path) as store:
        ann = Annotator(store, scans, sha, annotator="ann")
        fig = Figure()
        FigureCanvasAgg(fig)
        window = AnnotatorWindow(ann, figure=fig)
        fig.canvas.draw()
        assert "unlabelled" in window.header.get_text()
        assert fig.axes[1].get_ylabel() == "intensity (raw device units)"  # the colour bar, with its unit
        press(fig, "f")  # the full fan: (1, 3) lies outside the echo band the window opens on
        assert window.full
        click(fig, window.main_ax, 1.0, 3.0, key="shift")  # about +18.4 deg: starboard, placed exactly
        assert ann.position == 1
        fig.canvas.draw()
        click(fig, window.main_ax, 1.0, 3.0, MouseButton.RIGHT)  # not the left button: ignored
        assert ann.position == 1
        press(fig, "a")
        press(fig, "p")
        fig.canvas.draw()
        assert "absent" in window.header.get_text()
        press(fig, "p")
        fig.canvas.draw()
        assert "pipe at +18.4 deg (right)" in window.header.get_text()
        # The marked pipe centre is drawn on the fan.
        assert any(line.get_label() == "pipe centre" for line in window.main_ax.get_lines())
        # Every mark is committed at once: another connection sees it while the window is open.
        with LabelStore(path) as other:
            assert other.labels(sha)["kind"].tolist() == ["pipe_angle", "absent"]
        press(fig, "q")
        assert ann.done


def test_a_mark_the_store_refuses_is_shown_not_lost_silently(
    tmp_path: Path, scans: list[Scan], sha: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    from sonarlab.errors import LabelStoreError

    with LabelStore(tmp_path / "labels.db") as store:
        ann = Annotator(store, scans, sha, annotator="ann")
        fig = Figure()
        FigureCanvasAgg(fig)
        window = AnnotatorWindow(ann, figure=fig)
        fig.canvas.draw()

        def busy(*args: object, **kwargs: object) -> int:
            raise LabelStoreError("the label store refused the operation (database is locked)")

        monkeypatch.setattr(store, "add", busy)
        band = ann.summary.band
        # A point of the echo band, in view; headless, a raising callback would fail the test.
        click(fig, window.main_ax, 0.1, 0.5 * (band.top_m + band.bottom_m))
        assert ann.status.startswith("NOT SAVED: the label store refused")
        assert ann.position == 0  # still on the scan that is not labelled
        press(fig, "a")
        assert ann.status.startswith("NOT SAVED")
        assert any("NOT SAVED" in t.get_text() for t in fig.texts)
        monkeypatch.undo()
        assert store.labels(sha).empty
