from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import pytest

from sonarlab.io import open_log
from sonarlab.labels import LabelStore
from tests.conftest import DEMO, run_cli

run = run_cli


@pytest.fixture
def marks(tmp_path: Path) -> Path:
    path = tmp_path / "marks.csv"
    path.write_text(
        "scan_index,pipe_angle_deg,side,label_set,annotator\n"
        "1,10,,alice,alice\n2,-5,,alice,alice\n3,20,,alice,alice\n"
        "1,12,,bob,bob\n2,,right,bob,bob\n3,16,,bob,bob\n"
    )
    return path


def test_import_list_history_stats_export(tmp_path: Path, marks: Path) -> None:
    store = str(tmp_path / "labels.db")
    out = run("label", "import", str(marks), "--log", str(DEMO), "--store", store)
    assert "imported 6 of 6 rows" in out
    assert "already there" in run("label", "import", str(marks), "--log", str(DEMO), "--store", store)
    listed = run("label", "list", str(DEMO), "--store", store, "--label-set", "alice")
    assert "3 labels of log" in listed
    assert "10.0" in listed and "-5.0" in listed
    sha = open_log(DEMO, progress=False).sha256()
    as_json = json.loads(run("label", "list", sha, "--store", store, "--format", "json"))
    assert len(as_json) == 6
    t_ns = next(r["t_ns"] for r in as_json if r["scan_index"] == 1 and r["label_set"] == "alice")
    history = run("label", "history", str(DEMO), "--t-ns", str(t_ns), "--store", store)
    assert "alice" in history and "bob" in history
    stats = run("label", "stats", "--store", store, "--compare", "alice", "bob")
    assert "demo-ping360.csv" in stats
    assert "alice vs bob: 3 scans labelled in both" in stats
    assert "sign agreement    66.7% (2 of 3)" in stats
    assert "RMS angle diff    3.16 deg (2 scans)" in stats  # sqrt((2^2 + 4^2) / 2)
    for suffix in ("csv", "json"):
        exported = tmp_path / f"labels.{suffix}"
        assert "wrote 6 revisions" in run("label", "export", "-o", str(exported), "--store", store)
        copy = str(tmp_path / f"copy-{suffix}.db")
        run("label", "import", str(exported), "--store", copy)
        assert run("label", "list", sha, "--store", copy) == run("label", "list", sha, "--store", store)


def test_bad_rows_are_reported_with_their_lines(tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("t_ns,pipe_angle_deg\n1780308004000000000,10\n1780308004000000000,11\n1,0\n")
    store = str(tmp_path / "labels.db")
    out = run("label", "import", str(bad), "--log", str(DEMO), "--store", store, ok=False)
    assert "bad.csv:3: duplicate of line 2" in out
    assert "bad.csv:4: t_ns 1 falls in no scan" in out
    assert "nothing was imported (2 bad rows)" in out
    assert "no labels" in run("label", "list", str(DEMO), "--store", store)
    out = run("label", "import", str(bad), "--log", str(DEMO), "--store", store, "--skip-bad")
    assert "imported 1 of 3 rows" in out
    assert "skipped" in out and "bad.csv:4" in out


def test_the_readme_csv_example_imports(tmp_path: Path) -> None:
    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    section = readme.split("### `sonarlab label`", 1)[1].split("\n### ", 1)[0]
    example = next(block for block in section.split("```")[1::2] if block.startswith("\nscan_index,"))
    marks = tmp_path / "example.csv"
    marks.write_text(example.lstrip("\n"))
    store = str(tmp_path / "labels.db")
    out = run("label", "import", str(marks), "--log", str(DEMO), "--store", store)
    assert "imported 3 of 3 rows" in out
    with LabelStore(store) as opened:
        assert list(opened.labels(None)["kind"]) == ["pipe_angle", "absent", "pipe_angle"]


def test_import_half_angle_narrows_the_sector(tmp_path: Path) -> None:
    marks = tmp_path / "wide.csv"
    marks.write_text("scan_index,pipe_angle_deg\n1,30\n")
    store = str(tmp_path / "labels.db")
    args = ("label", "import", str(marks), "--log", str(DEMO), "--store", store)
    out = run(*args, "--half-angle", "20", ok=False)
    assert "wide.csv:2: pipe angle 30.00 deg lies outside scan 1's sector" in out
    assert "imported 1 of 1 rows" in run(*args)


def test_annotate_needs_a_window(tmp_path: Path) -> None:
    out = run("label", "annotate", str(DEMO), "--store", str(tmp_path / "labels.db"), ok=False)
    assert "cannot open a window" in out


def test_errors_are_one_line(tmp_path: Path) -> None:
    store = tmp_path / "labels.db"
    assert "export to a .csv or a .json" in run("label", "export", "-o", str(tmp_path / "x.txt"), ok=False)
    with LabelStore(store) as s:
        s.add("ab" * 32, 1, side="left")
    out = run("label", "stats", "--store", str(store), "--compare", "default", "nope", ok=False)
    assert "no current labels in label set 'nope'; compare two of default" in out
    conn = sqlite3.connect(store)
    conn.execute("INSERT INTO schema_migrations VALUES (99, 'future', 'x', 'x')")
    conn.commit()
    conn.close()
    out = run("label", "list", "ab" * 32, "--store", str(store), ok=False)
    assert "schema version 99, newer than" in out


def test_reading_commands_do_not_create_a_store(tmp_path: Path) -> None:
    missing = tmp_path / "typo.db"
    for args in (
        ["label", "list", "ab" * 32],
        ["label", "history", "ab" * 32, "--t-ns", "1"],
        ["label", "stats"],
        ["label", "export", "-o", str(tmp_path / "x.csv")],
    ):
        out = run(*args, "--store", str(missing), ok=False)
        assert "typo.db: no label store here" in out
    assert not missing.exists()


def test_annotate_wires_the_window_to_the_store(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import matplotlib as mpl

    from sonarlab.labels.window import AnnotatorWindow

    def fake_show(window: AnnotatorWindow) -> None:
        ann = window.annotator
        assert ann.position == 2  # --start-scan
        assert ann.label_set == "pass1"
        ann.key("a")
        ann.mark_angle(0.1)
        ann.key("q")

    monkeypatch.setattr(mpl, "get_backend", lambda: "QtAgg")
    monkeypatch.setattr(AnnotatorWindow, "show", fake_show)
    store = tmp_path / "labels.db"
    args = ["label", "annotate", str(DEMO), "--store", str(store), "--label-set", "pass1"]
    out = run(*args, "--start-scan", "2", "--annotator", "me")
    assert "2 of 11 scans of" in out and "label set 'pass1'" in out
    with LabelStore(store) as s:
        labels = s.labels(None)
        assert labels["scan_index"].tolist() == [2, 3]
        assert labels["kind"].tolist() == ["absent", "pipe_angle"]
        assert set(labels["annotator"]) == {"me"}
        assert s.logs()["format"].tolist() == ["csv"]


def test_a_label_set_the_log_does_not_have_is_an_error_not_an_empty_list(tmp_path: Path, marks: Path) -> None:
    store = str(tmp_path / "labels.db")
    run("label", "import", str(marks), "--log", str(DEMO), "--store", store)
    out = run("label", "list", str(DEMO), "--store", store, "--label-set", "alcie", ok=False)
    assert "has no label set 'alcie'; its label sets are alice, bob" in out
    out = run("label", "history", str(DEMO), "--t-ns", "1", "--store", store, "--label-set", "x", ok=False)
    assert "has no label set 'x'" in out
    # a set whose labels were all retracted exists: it lists nothing, without an error
    sha = open_log(DEMO, progress=False).sha256()
    with LabelStore(store) as s:
        for t in s.labels(sha, "bob")["t_ns"]:
            s.retract(sha, int(t), label_set="bob")
    assert "no labels for log" in run("label", "list", str(DEMO), "--store", store, "--label-set", "bob")


def test_reading_commands_leave_an_older_store_as_it_is(tmp_path: Path) -> None:
    from tests.test_labels_store import SHA, _v1_store

    path = tmp_path / "v1.db"
    _v1_store(path)
    before = path.read_bytes()
    assert "1 labels of log" in run("label", "list", SHA, "--store", str(path))
    run("label", "stats", "--store", str(path))
    run("label", "export", "-o", str(tmp_path / "h.csv"), "--store", str(path))
    assert path.read_bytes() == before  # a colleague's older sonarlab can still open it
