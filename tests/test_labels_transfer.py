from __future__ import annotations

import json
import math
import tempfile
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sonarlab.errors import LabelStoreError
from sonarlab.io import Log, open_log
from sonarlab.labels import LabelStore
from sonarlab.labels.transfer import EXPORT_COLUMNS, scan_bounds
from tests.conftest import DEMO

T0 = 1_780_308_000_000_000_000
"""First ping of the demo log; its scan 1 spans T0 + 2.80 s .. T0 + 6.75 s, within about +-36 deg."""
S = 1_000_000_000


@pytest.fixture(scope="module")
def demo() -> Log:
    return open_log(DEMO, progress=False)


@pytest.fixture
def store(tmp_path: Path) -> Any:
    with LabelStore(tmp_path / "labels.db") as s:
        yield s


def write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def test_import_checks_angles_against_the_sector_of_the_half_angle(
    store: LabelStore, demo: Log, tmp_path: Path
) -> None:
    csv_file = write(tmp_path / "marks.csv", "scan_index,pipe_angle_deg\n1,30\n")
    with pytest.raises(
        LabelStoreError, match=r"marks\.csv:2: pipe angle 30\.00 deg lies outside scan 1's sector"
    ):
        store.import_csv(csv_file, log=demo, half_angle_rad=math.radians(20))
    assert store.labels(demo.sha256()).empty
    assert store.import_csv(csv_file, log=demo).imported == 1


def test_import_resolves_rows_against_the_log(store: LabelStore, demo: Log, tmp_path: Path) -> None:
    bounds = scan_bounds(demo)
    csv_file = write(
        tmp_path / "marks.csv",
        "scan_index,t_ns,pipe_angle_deg,side,kind,confidence,note,label_set,annotator\n"
        "1,,10,,,0.9,clear,,\n"
        f",{T0 + 7 * S},-5.5,,,,,,\n"
        f"3,,,left,,,,pass2,bob\n"
        f",{T0 + 12 * S},,,unusable,,,,\n",
    )
    report = store.import_csv(csv_file, log=demo, annotator="ann")
    assert report.imported == 4
    assert report.bad == ()
    frame = store.labels(demo.sha256())
    records: Any = frame[frame["label_set"] == "default"].to_dict("records")
    by_scan = {int(r["scan_index"]): r for r in records}
    assert set(by_scan) == {1, 2, 3}
    one = by_scan[1]
    # A row given by scan index is stored at the middle of the scan, with its bounds.
    assert one["t_ns"] == bounds[1].middle_ns
    assert (one["t_start_ns"], one["t_end_ns"]) == (bounds[1].t_start_ns, bounds[1].t_end_ns)
    assert math.isclose(one["pipe_angle_rad"], math.radians(10))
    assert tuple(one[k] for k in ("side", "confidence", "note", "source", "annotator")) == (
        "right",
        0.9,
        "clear",
        "import",
        "ann",
    )
    assert by_scan[2]["kind"] == "pipe_angle"
    assert by_scan[2]["side"] == "left"
    assert by_scan[3]["kind"] == "unusable"
    # A label_set or annotator cell wins over the defaults.
    three = frame[frame["label_set"] == "pass2"].iloc[0]
    assert (three["annotator"], three["kind"], three["scan_index"]) == ("bob", "side_only", 3)
    assert store.logs()["sha256"].tolist() == [demo.sha256()]


def test_reimporting_the_same_file_adds_nothing(store: LabelStore, demo: Log, tmp_path: Path) -> None:
    csv_file = write(tmp_path / "marks.csv", "scan_index,pipe_angle_rad\n1,0.1\n2,-0.2\n")
    assert store.import_csv(csv_file, log=demo).imported == 2
    again = store.import_csv(csv_file, log=demo)
    assert (again.imported, again.unchanged) == (0, 2)
    assert len(store.revisions()) == 2


BAD_ROWS = [
    (f",{T0 + 2_775_000_000},0.1,", "falls in no scan: it lies between scans 0 and 1"),
    (f",{T0 - S},0.1,", "falls in no scan: it lies before the first scan"),
    ("1,,1.2,", r"outside scan 1's sector \[-36\.00, 35\.10\] deg"),
    ("1,,abc,", "pipe_angle_rad 'abc' is not a number"),
    ("99,,0.1,", "scan_index 99 is not a scan of the log"),
    ("1,,,up", "side must be one of"),
    ("1,,0.1,left", "contradicts"),
    (f"1,{T0},0.1,", "is not inside scan 1"),
    (",12x,0.1,", "t_ns '12x' is not an integer"),
    (",,0.1,", "neither t_ns nor scan_index"),
]


@pytest.mark.parametrize(("row", "match"), BAD_ROWS)
def test_a_bad_row_refuses_the_whole_file_with_its_line(
    store: LabelStore, demo: Log, tmp_path: Path, row: str, match: str
) -> None:
    csv_file = write(tmp_path / "marks.csv", f"scan_index,t_ns,pipe_angle_rad,side\n2,,0.1,\n{row}\n")
    with pytest.raises(LabelStoreError, match=rf"marks\.csv:3: .*{match}.*nothing was imported"):
        store.import_csv(csv_file, log=demo)
    assert store.labels(None).empty
    assert store.logs().empty  # a refused file leaves no trace, not even the log's metadata


def test_duplicates_and_skip_bad(store: LabelStore, demo: Log, tmp_path: Path) -> None:
    csv_file = write(
        tmp_path / "marks.csv",
        "scan_index,t_ns,pipe_angle_rad\n"
        "1,,0.1\n"
        f",{bounds_mid(demo, 1)},0.2\n"  # scan 1 again, by time: a duplicate
        "2,,nan?\n"
        "3,,0.3\n",
    )
    with pytest.raises(LabelStoreError, match=r"marks\.csv:3: duplicate of line 2") as info:
        store.import_csv(csv_file, log=demo)
    assert "marks.csv:4: pipe_angle_rad 'nan?' is not a number" in str(info.value)
    assert store.labels(None).empty
    report = store.import_csv(csv_file, log=demo, skip_bad=True)
    assert report.imported == 2
    assert [(b.line, b.reason.split(":")[0]) for b in report.bad] == [
        (3, "duplicate of line 2"),
        (4, "pipe_angle_rad 'nan?' is not a number"),
    ]
    assert sorted(store.labels(demo.sha256())["scan_index"].tolist()) == [1, 3]


def bounds_mid(log: Log, index: int) -> int:
    return scan_bounds(log)[index].middle_ns


def test_without_a_log_rows_need_a_known_log_and_a_time(store: LabelStore, tmp_path: Path) -> None:
    known, unknown = "ab" * 32, "cd" * 32
    store.add(known, 5, kind="absent")
    csv_file = write(
        tmp_path / "marks.csv",
        f"log_sha256,t_ns,scan_index,side\n{known},10,,left\n{unknown},10,,left\n{known},,4,left\n",
    )
    report = store.import_csv(csv_file, skip_bad=True)
    assert report.imported == 1
    assert [b.line for b in report.bad] == [3, 4]
    assert "unknown log" in report.bad[0].reason
    assert "needs the log" in report.bad[1].reason
    no_sha = write(tmp_path / "nosha.csv", "t_ns,side\n10,left\n")
    with pytest.raises(LabelStoreError, match=r"nosha\.csv:1: the file has no log_sha256 column.*--log"):
        store.import_csv(no_sha)


@pytest.mark.parametrize(
    ("header", "match"),
    [
        ("t_ns,pipe_angel_deg", "unknown column 'pipe_angel_deg'"),
        ("t_ns,note", "none of the columns pipe_angle_deg"),
        ("note,side", "neither a t_ns nor a scan_index column"),
    ],
)
def test_bad_headers(store: LabelStore, demo: Log, tmp_path: Path, header: str, match: str) -> None:
    csv_file = write(tmp_path / "marks.csv", f"{header}\n1,2\n")
    with pytest.raises(LabelStoreError, match=rf"marks\.csv:1: .*{match}"):
        store.import_csv(csv_file, log=demo)


def test_a_row_for_another_log_is_bad(store: LabelStore, demo: Log, tmp_path: Path) -> None:
    csv_file = write(tmp_path / "marks.csv", f"log_sha256,scan_index,side\n{'ef' * 32},1,left\n")
    with pytest.raises(LabelStoreError, match="not for the given log"):
        store.import_csv(csv_file, log=demo)


def test_export_then_import_keeps_labels_and_history(store: LabelStore, demo: Log, tmp_path: Path) -> None:
    sha = store.register_log(demo)
    store.add(
        sha, T0 + 3 * S, pipe_angle_rad=0.1, t_start_ns=T0, t_end_ns=T0 + 4 * S, note='say "hi",\nthere'
    )
    store.add(sha, T0 + 3 * S, pipe_angle_rad=-0.123456789012345678, confidence=1 / 3)
    store.retract(sha, T0 + 3 * S)
    store.add(sha, T0 + 9 * S, kind="unusable", reason="bubbles", label_set="ß pass")
    store.add(sha, T0 + 20 * S, side="left", annotator="carriage\rreturn", note="a\r\nb\rc")
    for suffix in ("csv", "json"):
        out = tmp_path / f"labels.{suffix}"
        (store.export_csv if suffix == "csv" else store.export_json)(out)
        with LabelStore(tmp_path / f"copy-{suffix}.db") as copy:
            (copy.import_csv if suffix == "csv" else copy.import_json)(out)
            assert_same_store(store, copy)
            assert copy.logs().equals(store.logs())
    header = (tmp_path / "labels.csv").read_text().splitlines()[0]
    assert header.split(",") == list(EXPORT_COLUMNS)
    doc = json.loads((tmp_path / "labels.json").read_text())
    assert doc["format"] == "sonarlab-labels"
    assert [r["retracted"] for r in doc["revisions"]] == [False, False, True, False, False]


def test_importing_a_history_twice_adds_nothing(store: LabelStore, tmp_path: Path) -> None:
    store.add("ab" * 32, 1, side="left")
    store.add("ab" * 32, 1, side="right")
    store.export_json(tmp_path / "h.json")
    report = store.import_json(tmp_path / "h.json")
    assert (report.imported, report.unchanged) == (0, 2)
    assert len(store.revisions()) == 2


def test_a_history_with_a_dangling_link_is_refused(store: LabelStore, tmp_path: Path) -> None:
    store.add("ab" * 32, 1, side="left")
    store.export_csv(tmp_path / "h.csv")
    lines = (tmp_path / "h.csv").read_text().splitlines()
    lines[1] = lines[1].replace("1,,0,", "1,7,0,", 1)
    write(tmp_path / "bad.csv", "\n".join(lines) + "\n")
    with (
        LabelStore(tmp_path / "other.db") as other,
        pytest.raises(LabelStoreError, match=r"bad\.csv:2: revision 1 supersedes 7"),
    ):
        other.import_csv(tmp_path / "bad.csv")


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("{", "not JSON"),
        ('{"format": "x"}', "not a sonarlab-labels document"),
        ('{"format": "sonarlab-labels", "format_version": 9}', "newer"),
    ],
)
def test_bad_json(store: LabelStore, tmp_path: Path, text: str, match: str) -> None:
    with pytest.raises(LabelStoreError, match=match):
        store.import_json(write(tmp_path / "x.json", text))


def comparable(frame: pd.DataFrame, ids: dict[int, int]) -> list[tuple[Any, ...]]:
    out = []
    for row in frame.to_dict("records"):
        row["revision"] = ids[int(row["revision"])]
        if "supersedes" in row and not pd.isna(row["supersedes"]):
            row["supersedes"] = ids[int(row["supersedes"])]
        out.append(
            tuple("<NA>" if v is None or (not isinstance(v, str) and pd.isna(v)) else v for v in row.values())
        )
    return out


def assert_same_store(a: LabelStore, b: LabelStore) -> None:
    """Same revisions in the same order with the same links; ids may be renumbered."""
    ra, rb = a.revisions(), b.revisions()
    assert len(ra) == len(rb)
    ids_a = {int(r["id"]): i for i, r in enumerate(ra)}
    ids_b = {int(r["id"]): i for i, r in enumerate(rb)}
    for row_a, row_b in zip(ra, rb, strict=True):
        x, y = dict(row_a), dict(row_b)
        for r, ids in ((x, ids_a), (y, ids_b)):
            r["id"] = ids[int(r["id"])]
            r["supersedes"] = None if r["supersedes"] is None else ids[int(r["supersedes"])]
        assert x == y
    assert comparable(a.labels(None), ids_a) == comparable(b.labels(None), ids_b)


text = st.text(st.characters(exclude_categories=["Cs"], exclude_characters="\x00"), max_size=12)
op = st.one_of(
    st.tuples(
        st.just("add"),
        st.sampled_from(["ab" * 32, "cd" * 32]),
        st.integers(0, 6),
        st.sampled_from(["default", "b", "c,d"]),
        st.one_of(
            st.fixed_dictionaries({"pipe_angle_rad": st.floats(-math.pi, math.pi, allow_nan=False)}),
            st.fixed_dictionaries({"side": st.sampled_from(["left", "right", "center"])}),
            st.fixed_dictionaries({"kind": st.sampled_from(["absent", "unusable"]), "reason": text}),
        ),
        st.fixed_dictionaries(
            {},
            optional={
                "confidence": st.floats(0, 1),
                "note": text,
                "annotator": text.filter(lambda s: bool(s.strip())),
                "source": st.sampled_from(["manual", "import", "simulator", "model"]),
                "bounded": st.booleans(),
            },
        ),
    ),
    st.tuples(
        st.just("retract"),
        st.sampled_from(["ab" * 32, "cd" * 32]),
        st.integers(0, 6),
        st.sampled_from(["default", "b"]),
    ),
)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ops=st.lists(op, max_size=25), as_json=st.booleans())
def test_export_import_round_trip(ops: list[tuple[Any, ...]], as_json: bool) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        with LabelStore(folder / "a.db") as a:
            for item in ops:
                if item[0] == "add":
                    _, sha, scan, label_set, label, extra = item
                    extra = dict(extra)
                    t = scan * 1000 + 10
                    if extra.pop("bounded", False):
                        extra.update(t_start_ns=scan * 1000, t_end_ns=scan * 1000 + 999, scan_index=scan)
                    a.add(sha, t, label_set=label_set, **label, **extra)
                else:
                    _, sha, scan, label_set = item
                    if not a.labels(sha, label_set)["t_ns"].isin([scan * 1000 + 10]).any():
                        continue
                    a.retract(sha, scan * 1000 + 10, label_set=label_set)
            out = folder / ("h.json" if as_json else "h.csv")
            (a.export_json if as_json else a.export_csv)(out)
            with LabelStore(folder / "b.db") as b:
                (b.import_json if as_json else b.import_csv)(out)
                assert_same_store(a, b)
                for sha in ("ab" * 32, "cd" * 32):
                    for scan in range(7):
                        ha = a.history(sha, scan * 1000 + 10)
                        hb = b.history(sha, scan * 1000 + 10)
                        assert len(ha) == len(hb)
                        assert ha.drop(columns=["revision", "supersedes"]).equals(
                            hb.drop(columns=["revision", "supersedes"])
                        )


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"sha256": "abc"}, r"x\.json:1: logs entry 1: sha256 must be 64 hexadecimal digits, got 'abc'"),
        ({"size_bytes": "huge"}, r"x\.json:1: logs entry 1: size_bytes must be a whole number"),
        ({"size_bytes": -5}, "size_bytes must be a whole number"),
        ({"format": 7}, "format must be text"),
    ],
)
def test_bad_log_metadata_in_json_is_refused_not_stored(
    store: LabelStore, tmp_path: Path, change: dict[str, object], match: str
) -> None:
    store.add("ab" * 32, 1, side="left")
    store.export_json(tmp_path / "h.json")
    doc = json.loads((tmp_path / "h.json").read_text())
    doc["logs"][0].update(change)
    write(tmp_path / "x.json", json.dumps(doc))
    with LabelStore(tmp_path / "other.db") as other:
        with pytest.raises(LabelStoreError, match=match):
            other.import_json(tmp_path / "x.json")
        assert other.revisions() == []
        # with skip_bad the revisions come in, the bad metadata does not, and the store stays readable
        report = other.import_json(tmp_path / "x.json", skip_bad=True)
        assert report.imported == 1
        assert [b.line for b in report.bad] == [1]
        assert other.logs()["size_bytes"].isna().all()


def test_a_logs_entry_that_is_not_an_object_is_reported(store: LabelStore, tmp_path: Path) -> None:
    doc = {"format": "sonarlab-labels", "format_version": 1, "logs": ["x"], "revisions": []}
    with pytest.raises(LabelStoreError, match="logs entry 1 is not an object"):
        store.import_json(write(tmp_path / "x.json", json.dumps(doc)))


def test_export_into_a_missing_folder_names_the_output(store: LabelStore, tmp_path: Path) -> None:
    store.add("ab" * 32, 1, side="left")
    out = tmp_path / "nowhere" / "labels.csv"
    with pytest.raises(LabelStoreError, match=r"labels\.csv: cannot write the export: the folder .*nowhere"):
        store.export_csv(out)
    assert not out.parent.exists()


def test_exports_are_readable_by_others_as_usual_files(store: LabelStore, tmp_path: Path) -> None:
    import os

    store.add("ab" * 32, 1, side="left")
    old = os.umask(0o022)
    try:
        store.export_json(tmp_path / "h.json")
        store.export_csv(tmp_path / "h.csv")
    finally:
        os.umask(old)
    for name in ("h.json", "h.csv"):
        assert (tmp_path / name).stat().st_mode & 0o777 == 0o644
    (tmp_path / "h.csv").chmod(0o640)
    store.export_csv(tmp_path / "h.csv")
    assert (tmp_path / "h.csv").stat().st_mode & 0o777 == 0o640


def test_a_csv_saved_by_a_spreadsheet_with_a_byte_order_mark_imports(
    store: LabelStore, demo: Log, tmp_path: Path
) -> None:
    path = tmp_path / "excel.csv"
    path.write_bytes(b"\xef\xbb\xbfscan_index,pipe_angle_deg\r\n1,5\r\n")
    assert store.import_csv(path, log=demo).imported == 1


def test_a_csv_that_is_not_utf8_is_refused_with_its_line(
    store: LabelStore, demo: Log, tmp_path: Path
) -> None:
    path = tmp_path / "latin1.csv"
    path.write_bytes(b"scan_index,pipe_angle_deg,note\n1,5,ok\n2,6,caf\xe9\n")
    with pytest.raises(LabelStoreError, match=r"latin1\.csv:3: the file is not UTF-8 text \(byte 0xe9"):
        store.import_csv(path, log=demo)
    assert store.labels(None).empty


def test_a_listing_of_current_labels_imports_back_as_labels(store: LabelStore, tmp_path: Path) -> None:
    sha = "ab" * 32
    store.add(sha, 10, pipe_angle_rad=0.2, label_set="alice", annotator="alice", note="n")
    store.add(sha, 20, kind="unusable", reason="bubbles", label_set="alice", annotator="alice")
    listing = tmp_path / "listing.csv"
    store.labels(sha).to_csv(listing, index=False)  # what `sonarlab label list --format csv` writes
    with LabelStore(tmp_path / "other.db") as other:
        other.add(sha, 1, side="left")  # the log is known there
        report = other.import_csv(listing)
        assert report.imported == 2
        got = other.labels(sha, "alice")
        assert got["pipe_angle_rad"].tolist()[0] == 0.2
        assert got["kind"].tolist() == ["pipe_angle", "unusable"]
        assert got["reason"].tolist()[1] == "bubbles"
