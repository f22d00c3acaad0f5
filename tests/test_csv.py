from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import sonarlab as sl
from sonarlab.angles import apply_mounting
from sonarlab.io.csv import CsvLog, write_csv
from tests.conftest import EXPORT, make_batch, read_pings

PING360_MAPPING = {
    "angle": "Angle (gradian)",
    "angle_unit": "grad",
    "intensities": "Intensity Value *",
    "ping_rate_hz": 25.0,
}


def assert_same_pings(got: sl.PingBatch, want: sl.PingBatch) -> None:
    np.testing.assert_array_equal(got.t_ns, want.t_ns)
    np.testing.assert_array_equal(got.raw_angle, want.raw_angle)
    np.testing.assert_array_equal(got.n_samples, want.n_samples)
    np.testing.assert_array_equal(got.range_start_m, want.range_start_m)
    np.testing.assert_array_equal(got.range_step_m, want.range_step_m)
    width = want.max_samples
    np.testing.assert_array_equal(got.intensities[:, :width], want.intensities)
    assert got.raw_angle_unit == want.raw_angle_unit


# -- sonarlab's own CSV ---------------------------------------------------------------------


def test_round_trip_keeps_every_value(tmp_path: Path) -> None:
    want = make_batch(40, 9)
    path = tmp_path / "own.csv"
    assert write_csv(path, [want.take(slice(0, 15)), want.take(slice(15, 40))]) == 40
    log = sl.open_log(path)
    got = read_pings(log)
    assert_same_pings(got, want)
    assert got.gain is not None and got.frequency_hz is not None
    np.testing.assert_array_equal(got.frequency_hz, want.frequency_hz)
    # NaN past each ping's n_samples, values before it: never invented, never dropped.
    valid = np.arange(9)[None, :] < got.n_samples[:, None]
    assert np.isfinite(got.intensities[valid]).all()
    assert np.isnan(got.intensities[~valid]).all()


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    values=hnp.arrays(np.float32, (7, 5), elements=st.floats(-1e6, 1e6, width=32, allow_subnormal=False)),
    angles=hnp.arrays(np.float64, 7, elements=st.floats(-1e4, 1e4, allow_nan=False)),
    chunk=st.integers(1, 400),
)
def test_round_trip_is_exact_for_any_float32(
    tmp_path: Path, values: np.ndarray, angles: np.ndarray, chunk: int
) -> None:
    n = values.shape[0]
    want = sl.PingBatch(
        t_ns=1_780_308_000_123_456_789 + np.arange(n),
        raw_angle=angles,
        angle_rad=np.zeros(n),
        range_start_m=np.zeros(n, np.float32),
        range_step_m=np.full(n, 0.1, np.float32),
        n_samples=np.full(n, 5, np.int32),
        intensities=values,
        raw_angle_unit="deg",
    )
    path = tmp_path / "h.csv"
    write_csv(path, [want])
    got = read_pings(CsvLog(path, chunk_bytes=chunk))
    assert_same_pings(got, want)


def test_chunk_size_does_not_change_the_result(tmp_path: Path) -> None:
    want = make_batch(60, 7, seed=3)
    path = tmp_path / "own.csv"
    write_csv(path, [want])
    big = read_pings(CsvLog(path))
    for chunk in (1, 13, 256, 4096):
        log = CsvLog(path, chunk_bytes=chunk)
        batches = list(log.pings())
        if chunk < 100:
            assert len(batches) > 1  # really streamed in pieces
        assert_same_pings(sl.PingBatch.concat(batches), big)


def test_stored_mounting_is_applied_unless_overridden(tmp_path: Path) -> None:
    want = make_batch(5)
    path = tmp_path / "own.csv"
    mounting = sl.Mounting(zero=200, direction=-1, unit="grad")
    write_csv(path, [want], mounting=mounting)
    got = read_pings(sl.open_log(path))
    np.testing.assert_allclose(got.angle_rad, apply_mounting(want.raw_angle, "grad", mounting))
    other = read_pings(sl.open_log(path, mounting="zero=0,direction=1"))
    np.testing.assert_allclose(other.angle_rad, apply_mounting(want.raw_angle, "grad", sl.Mounting()))


def test_time_source_and_metadata_survive(tmp_path: Path) -> None:
    path = tmp_path / "own.csv"
    write_csv(path, [make_batch(3)], time_source="header", metadata={"source_sha256": "ab" * 32})
    info = sl.open_log(path).info()
    assert info.time_source == "header"
    assert info.metadata["source_sha256"] == "ab" * 32
    assert info.n_pings == 3
    assert info.raw_angle_unit == "grad"


def test_sniffing_uses_content_not_suffix(tmp_path: Path) -> None:
    path = tmp_path / "pings.dat"
    write_csv(path, [make_batch(3)])
    assert sl.open_log(path).format == "csv"


def test_newer_own_format_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "new.csv"
    path.write_text("# sonarlab-csv 99\nt_ns,angle_deg,s0\n1,2,3\n")
    with pytest.raises(sl.LogFormatError, match=r"new\.csv:1: .*version 99 is newer.*upgrade sonarlab"):
        sl.open_log(path)


# -- third-party CSV through a mapping ------------------------------------------------------


def test_ping360_export_reads_with_the_documented_mapping() -> None:
    log = sl.open_log(EXPORT, mapping=PING360_MAPPING)
    batch = read_pings(log)
    assert len(batch) == 250
    assert batch.max_samples == 120
    assert (batch.n_samples == 120).all()
    # No time column: times synthesized from 0 at 25 Hz, and the log says so.
    np.testing.assert_array_equal(batch.t_ns, np.arange(250) * 40_000_000)
    info = log.info()
    assert info.time_source == "synthesized"
    assert info.raw_angle_unit == "grad"
    assert np.isnan(batch.range_step_m).all()  # the export does not say


def test_intensity_glob_takes_columns_in_natural_order(tmp_path: Path) -> None:
    path = tmp_path / "x.csv"
    path.write_text("s10,angle,s2,s1,time\n10,0.5,2,1,1000\n")
    batch = read_pings(
        sl.open_log(
            path,
            mapping={
                "angle": "angle",
                "angle_unit": "rad",
                "intensities": "s*",
                "time": "time",
                "time_unit": "ms",
            },
        )
    )
    np.testing.assert_array_equal(batch.intensities[0], [1, 2, 10])
    assert batch.t_ns[0] == 1_000_000_000


@pytest.mark.parametrize(
    ("text", "time_unit", "expected_ns"),
    [
        ("1780308000123456789", "ns", 1_780_308_000_123_456_789),
        ("1780308000123456", "us", 1_780_308_000_123_456_000),
        ("1780308000123", "ms", 1_780_308_000_123_000_000),
        ("1780308000.5", "s", 1_780_308_000_500_000_000),
        ("2026-06-01T10:00:00.25Z", "iso", 1_780_308_000_250_000_000),
    ],
)
def test_time_units(tmp_path: Path, text: str, time_unit: str, expected_ns: int) -> None:
    path = tmp_path / "t.csv"
    path.write_text(f"time,angle,v1,v2\n{text},10,1,2\n")
    mapping = {
        "time": "time",
        "time_unit": time_unit,
        "angle": "angle",
        "angle_unit": "deg",
        "intensities": "v*",
    }
    batch = read_pings(sl.open_log(path, mapping=mapping))
    assert int(batch.t_ns[0]) == expected_ns
    assert sl.open_log(path, mapping=mapping).info().time_source == "log"


def test_semicolons_with_decimal_commas(tmp_path: Path) -> None:
    path = tmp_path / "eu.csv"
    path.write_text("Zeit (s);Winkel (deg);A1;A2\n10,5;-12,25;3;4\n11,0;12,5;5,5;6\n", encoding="utf-8")
    batch = read_pings(
        sl.open_log(
            path,
            mapping={
                "time": "Zeit (s)",
                "angle": "Winkel (deg)",
                "intensities": "A*",
                "range_step_m": 0.05,
            },
        )
    )
    np.testing.assert_array_equal(batch.raw_angle, [-12.25, 12.5])
    np.testing.assert_array_equal(batch.t_ns, [10_500_000_000, 11_000_000_000])
    np.testing.assert_array_equal(batch.intensities, [[3, 4], [5.5, 6]])
    assert batch.raw_angle_unit == "deg"  # inferred from the column name
    np.testing.assert_allclose(batch.range_step_m, 0.05)


def test_tabs_and_range_columns(tmp_path: Path) -> None:
    path = tmp_path / "tab.tsv"
    path.write_text("t\tangle\tstep\tstart\tb0\tb1\tb2\n5\t100\t0.02\t0.5\t1\t2\t\n")
    batch = read_pings(
        sl.open_log(
            path,
            mapping={
                "time": "t",
                "time_unit": "s",
                "angle": "angle",
                "angle_unit": "tritech",
                "intensities": "b*",
                "range_step_m": "step",
                "range_start_m": "start",
            },
        )
    )
    assert batch.n_samples.tolist() == [2]  # a trailing empty field ends the ping
    np.testing.assert_allclose(batch.range_step_m, 0.02)
    np.testing.assert_allclose(batch.range_start_m, 0.5)
    np.testing.assert_allclose(batch.angle_rad, 100 * 2 * np.pi / 6400)


def test_truncated_last_line_yields_the_rest_and_reports(tmp_path: Path) -> None:
    path = tmp_path / "cut.csv"
    path.write_text("time,angle,v1,v2,v3\n1,10,1,2,3\n2,11,4,5,6\n3,12,7")
    mapping = {
        "time": "time",
        "time_unit": "s",
        "angle": "angle",
        "angle_unit": "deg",
        "intensities": "v*",
    }
    log = sl.open_log(path, mapping=mapping)
    with pytest.warns(sl.DataWarning, match=r"cut\.csv:4: the last line is incomplete"):
        info = log.info()
    assert info.n_pings == 2
    assert [(p.kind, p.line) for p in info.problems] == [("truncated", 4)]


def test_skip_policy_reports_bad_rows(tmp_path: Path) -> None:
    path = tmp_path / "bad.csv"
    path.write_text("time,angle,v1,v2\n1,10,1,2\n2,11,x,5\n3,12,7,8,9\n4,13,1,1\n")
    mapping = {
        "time": "time",
        "time_unit": "s",
        "angle": "angle",
        "angle_unit": "deg",
        "intensities": "v*",
        "on_bad_rows": "skip",
    }
    log = sl.open_log(path, mapping=mapping)
    with pytest.warns(sl.DataWarning):
        batch = read_pings(log)
    np.testing.assert_array_equal(batch.t_ns, [1_000_000_000, 4_000_000_000])
    assert sorted(p.line for p in log.problems if p.line is not None) == [3, 4]
    assert all(p.kind == "corrupt" for p in log.problems)


def test_blank_lines_are_skipped_without_shifting_line_numbers(tmp_path: Path) -> None:
    path = tmp_path / "blank.csv"
    path.write_text("time,angle,v1\n1,10,1\n\n2,11,x\n")
    mapping = {
        "time": "time",
        "time_unit": "s",
        "angle": "angle",
        "angle_unit": "deg",
        "intensities": "v*",
    }
    with pytest.raises(sl.LogFormatError, match=r"blank\.csv:4: "):
        read_pings(sl.open_log(path, mapping=mapping))


# -- malformed files: each a SonarlabError at path:line with a fix ----------------------------

GOOD_MAP = {
    "time": "time",
    "time_unit": "s",
    "angle": "angle",
    "angle_unit": "deg",
    "intensities": "v*",
}

MALFORMED = [
    pytest.param(
        "time,angle,v1,v2\n1,10,1,2\n",
        {**GOOD_MAP, "angle": "Angle (gradian)"},
        r"m\.csv:1: mapped column angle='Angle \(gradian\)' is not in the header; the columns are .*'angle'",
        id="missing-mapped-column",
    ),
    pytest.param(
        "time,angle,v1,v2\n1,10,1,2\n2,11,3,4\n3,12,oops,4\n",
        GOOD_MAP,
        r"m\.csv:4: column 'v1' holds 'oops', which is not a number; fix or delete that line",
        id="non-numeric-sample",
    ),
    pytest.param(
        "time,angle,v1,v2\n1,10,1,2\n2,11,3,4,5\n3,12,1,2\n",
        GOOD_MAP,
        r"m\.csv:3: the row has 5 fields but the header has 4; fix or delete that line",
        id="ragged-long",
    ),
    pytest.param(
        "time,angle,v1,v2\n1,10,1\n2,11,3,4\n",
        GOOD_MAP,
        r"m\.csv:2: the row has 3 fields but the header has 4; fix or delete",
        id="ragged-short",
    ),
    pytest.param(
        "",
        GOOD_MAP,
        r"m\.csv: the file is empty \(0 bytes\); check that the recording or export finished",
        id="empty",
    ),
    pytest.param(
        "time,angle,v1\n1,10,1\n",
        {**GOOD_MAP, "angle_unit": "gradians"},
        r"unknown angle unit 'gradians' in the mapping; use one of rad, deg, grad, tritech",
        id="unknown-angle-unit",
    ),
    pytest.param(
        "time,angle,v1\n1,10,1\n",
        {**GOOD_MAP, "intensities": "Intensity Value *"},
        r"m\.csv:1: intensities='Intensity Value \*' matches no column; the columns are",
        id="glob-matches-nothing",
    ),
    pytest.param(
        "angle,v1\n10,1\n",
        {"angle": "angle", "angle_unit": "deg", "intensities": "v*"},
        r"m\.csv:1: the mapping gives neither a time column nor a ping rate; add time=",
        id="no-time",
    ),
    pytest.param(
        "time,angle,v1\n1,10,1\n",
        None,
        r"m\.csv:1: this CSV is not in sonarlab's own format and no mapping describes it .*give a mapping",
        id="no-mapping",
    ),
    pytest.param(
        "time,angle,v1,v2,v3\n1,10,1,,3\n",
        GOOD_MAP,
        r"m\.csv:2: sample column 'v2' is empty before later samples",
        id="hole-in-samples",
    ),
    pytest.param(
        "time,angle,v1\n1,,1\n",
        GOOD_MAP,
        r"m\.csv:2: column 'angle' is empty",
        id="empty-angle",
    ),
    pytest.param(
        "time,deg,v1\n1,10,1\n",
        {
            "time": "time",
            "time_unit": "s",
            "angle": "deg",
            "angle_unit": "deg",
            "intensities": "v*",
            "colour": "red",
        },
        r"unknown mapping key 'colour'; the keys are type, time, ",
        id="unknown-key",
    ),
    pytest.param(
        "# sonarlab-csv 1\nt_ns,angle_deg,range_start_m,range_step_m,n_samples,s0,s1\n1,2,0,0.1,2,5,\n",
        None,
        r"m\.csv:3: n_samples says 2 but the row holds 1 samples",
        id="own-n-samples-mismatch",
    ),
]


@pytest.mark.parametrize(("text", "mapping", "pattern"), MALFORMED)
def test_malformed_csv(tmp_path: Path, text: str, mapping: dict[str, object] | None, pattern: str) -> None:
    path = tmp_path / "m.csv"
    path.write_text(text)
    with pytest.raises(sl.SonarlabError, match=pattern) as caught:
        read_pings(sl.open_log(path, mapping=mapping))
    message = str(caught.value)
    if "line" in pattern or re.match(r".*m\\\.csv:\d", pattern):
        assert message.startswith(f"{path}:")
    assert "; " in message  # every error says how to fix it


def test_unreadable_binary_is_a_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "x.csv"
    path.write_bytes(b"\x7fELF\x02\x01" + bytes(64))
    with pytest.raises(
        sl.UnsupportedFormatError,
        match=r"x\.csv@0: not a sonar log sonarlab recognises \(it starts with b'\\x7fELF"
        r".*; supported formats: mcap",
    ):
        sl.open_log(path)


def test_missing_file_is_file_not_found(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        sl.open_log(tmp_path / "nope.csv")


def test_time_filter_is_half_open(tmp_path: Path) -> None:
    want = make_batch(10)
    path = tmp_path / "own.csv"
    write_csv(path, [want])
    log = sl.open_log(path)
    got = sl.PingBatch.concat(list(log.pings(int(want.t_ns[2]), int(want.t_ns[5]))))
    np.testing.assert_array_equal(got.t_ns, want.t_ns[2:5])


def test_ping_table_has_one_row_per_ping(tmp_path: Path) -> None:
    want = make_batch(8, 4)
    path = tmp_path / "own.csv"
    write_csv(path, [want])
    table = sl.open_log(path).ping_table()
    assert len(table) == 8
    assert list(table.columns[:9]) == [
        "t_ns",
        "raw_angle",
        "angle_rad",
        "angle_deg",
        "range_start_m",
        "range_step_m",
        "n_samples",
        "gain",
        "frequency_hz",
    ]
    np.testing.assert_array_equal(table[["s0", "s1", "s2", "s3"]].to_numpy(), want.intensities)
    assert "s0" not in sl.open_log(path).ping_table(samples=False).columns


def test_sha256_hashes_without_reading_pings(tmp_path: Path) -> None:
    path = tmp_path / "own.csv"
    write_csv(path, [make_batch(4)])
    log = sl.open_log(path)
    digest = log.sha256()
    assert log._info is None  # no pass over the pings was needed
    assert digest == log.info().sha256
    renamed = tmp_path / "other-name.csv"
    renamed.write_bytes(path.read_bytes())
    assert sl.open_log(renamed).sha256() == digest  # a log is its bytes, not its name


def test_a_malformed_stored_mounting_is_a_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "own.csv"
    write_csv(path, [make_batch(3)], mounting=sl.Mounting(200, 1, "grad"))
    text = path.read_text().replace(
        "# mounting: zero=200,direction=1,unit=grad", "# mounting: zero=200,direction=7"
    )
    path.write_text(text)
    with pytest.raises(
        sl.LogFormatError,
        match=r"own\.csv: the mounting the log stores, 'zero=200,direction=7', "
        r"does not parse .*give the mounting yourself",
    ):
        sl.open_log(path)
    assert sl.open_log(path, mounting="zero=0").mounting == sl.Mounting(0.0, 1, None)  # the caller's wins


# -- damaged own CSV: a byte that is not UTF-8, a time beyond int64 (issue 15) ------------------


def _own_csv_with(
    tmp_path: Path, row: int, column: int | str, edit: Callable[[bytes], bytes]
) -> tuple[Path, int, str]:
    """Sonarlab's own CSV of 20 pings with one cell of data row ``row`` edited.

    ``column`` is an index or ``"sample"`` (the first sample column); ``edit`` maps the cell's
    bytes to new ones. Returns the file, the edited line's number and the column's name.
    """
    path = tmp_path / "own.csv"
    write_csv(path, [make_batch(20, 6)])
    lines = path.read_bytes().split(b"\n")
    header_at = next(i for i, line in enumerate(lines) if not line.startswith(b"#"))
    header = lines[header_at].split(b",")
    col = next(j for j, n in enumerate(header) if n.startswith(b"s")) if column == "sample" else int(column)
    i = header_at + 1 + row
    cells = lines[i].split(b",")
    cells[col] = edit(cells[col])
    lines[i] = b",".join(cells)
    path.write_bytes(b"\n".join(lines))
    return path, i + 1, header[col].decode()


def test_a_byte_that_is_not_utf8_names_file_line_and_column(tmp_path: Path) -> None:
    path, line, name = _own_csv_with(tmp_path, 4, "sample", lambda _: b"1\xff2")
    with pytest.raises(
        sl.LogFormatError, match=rf"own\.csv:{line}: column '{name}' holds .*not UTF-8 text; "
    ):
        read_pings(sl.open_log(path))


def test_a_byte_that_is_not_utf8_is_one_line_on_the_command_line(tmp_path: Path) -> None:
    from click.testing import CliRunner

    from sonarlab.cli import main

    path, line, _ = _own_csv_with(tmp_path, 2, 1, lambda cell: cell + b"\xfe")  # in the angle
    result = CliRunner().invoke(main, ["info", str(path)])
    assert result.exit_code == 1
    assert result.stderr.startswith(f"Error: {path}:{line}: column ")
    assert result.stderr.count("\n") == 1


@pytest.mark.parametrize("value", [str(2**70), str(2**64 - 1), str(2**63), "-" + str(2**63 + 1)])
def test_a_time_beyond_int64_is_an_error_at_its_line(tmp_path: Path, value: str) -> None:
    path, line, _ = _own_csv_with(tmp_path, 7, 0, lambda _: value.encode())
    with pytest.raises(
        sl.LogFormatError, match=rf"own\.csv:{line}: column 't_ns' holds '{value}', a time beyond"
    ):
        read_pings(sl.open_log(path))


def test_the_largest_int64_time_still_reads(tmp_path: Path) -> None:
    path, _, _ = _own_csv_with(tmp_path, 19, 0, lambda _: str(2**63 - 1).encode())
    assert read_pings(sl.open_log(path)).t_ns[-1] == 2**63 - 1


def test_a_mapped_time_in_seconds_beyond_int64_is_an_error_at_its_line(tmp_path: Path) -> None:
    path = tmp_path / "m.csv"
    path.write_text("time,angle,v1,v2\n1,10,1,2\n1e300,11,3,4\n3,12,5,4\n")
    with pytest.raises(sl.LogFormatError, match=r"m\.csv:3: column 'time' holds 1e\+300 s, a time beyond"):
        read_pings(sl.open_log(path, mapping=GOOD_MAP))


def test_skipping_bad_rows_skips_a_row_that_is_not_utf8(tmp_path: Path) -> None:
    path = tmp_path / "m.csv"
    path.write_bytes(b"time,angle,v1,v2\n1,10,1,2\n2,11,\xe93,4\n3,12,5,4\n")
    log = sl.open_log(path, mapping={**GOOD_MAP, "on_bad_rows": "skip"})
    with pytest.warns(sl.DataWarning, match="not UTF-8"):
        batch = read_pings(log)
    np.testing.assert_array_equal(batch.t_ns, [1_000_000_000, 3_000_000_000])
    assert [p.line for p in log.problems] == [3]
