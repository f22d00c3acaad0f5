from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import sonarlab as sl
from sonarlab.angles import apply_mounting
from sonarlab.io.writers import write_parquet
from tests.conftest import DEMO, make_batch


def _same(a: sl.PingBatch, b: sl.PingBatch) -> None:
    np.testing.assert_array_equal(a.t_ns, b.t_ns)
    np.testing.assert_array_equal(a.raw_angle, b.raw_angle)
    np.testing.assert_array_equal(a.n_samples, b.n_samples)
    np.testing.assert_array_equal(a.range_step_m, b.range_step_m)
    width = int(a.n_samples.max())
    np.testing.assert_array_equal(a.intensities[:, :width], b.intensities[:, :width])


def test_a_parquet_table_reads_back_ping_for_ping(tmp_path: Path) -> None:
    batches = [make_batch(40, 9, seed=1), make_batch(25, 9, seed=2, t0=1_780_308_100_000_000_000)]
    out = tmp_path / "p.parquet"
    mounting = sl.Mounting(zero=200.0, direction=-1, unit="grad")
    assert write_parquet(out, batches, mounting=mounting, metadata={"source_sha256": "ab" * 32}) == 65
    log = sl.open_log(out)
    info = log.info()
    assert info.format == "parquet"
    assert info.n_pings == 65
    assert log.mounting == mounting  # the stored mounting applies
    got = sl.PingBatch.concat(list(log.pings()))
    _same(got, sl.PingBatch.concat(batches))
    expected = apply_mounting(got.raw_angle, "grad", mounting)
    np.testing.assert_allclose(got.angle_rad, expected, atol=1e-12)
    assert np.abs(got.angle_rad).max() > 0.1
    assert info.metadata["source_sha256"] == "ab" * 32


def test_convert_to_parquet_and_back_keeps_the_scans(tmp_path: Path) -> None:
    src = sl.open_log(DEMO)
    out = tmp_path / "demo.parquet"
    sl.convert(src, out)
    back = sl.open_log(out)
    assert sl.scan_table(sl.assemble_scans(back.pings())).equals(
        sl.scan_table(sl.assemble_scans(src.pings()))
    )


def test_a_cut_parquet_file_is_a_clear_error(tmp_path: Path) -> None:
    out = tmp_path / "cut.parquet"
    write_parquet(out, [make_batch(30, 8)])
    data = out.read_bytes()
    out.write_bytes(data[: len(data) // 2])
    with pytest.raises(sl.LogFormatError, match=r"cut\.parquet: not a readable Parquet file .*cut short"):
        sl.open_log(out)


def test_a_damaged_row_group_is_skipped_and_reported(tmp_path: Path) -> None:
    out = tmp_path / "groups.parquet"
    batches = [make_batch(20, 8, seed=s, t0=1_780_308_000_000_000_000 + s * 10**10) for s in range(3)]
    write_parquet(out, batches)
    meta = pq.ParquetFile(out).metadata
    assert meta.num_row_groups == 3
    # Overwrite the middle row group's data pages with garbage, leaving the footer intact.
    col = meta.row_group(1).column(0)
    start = col.data_page_offset
    data = bytearray(out.read_bytes())
    end = meta.row_group(2).column(0).data_page_offset
    data[start : start + (end - start) // 2] = b"\xff" * ((end - start) // 2)
    out.write_bytes(bytes(data))
    log = sl.open_log(out)
    with pytest.warns(sl.DataWarning, match="row group 1 .20 pings, from ping 20. cannot be decoded"):
        problems = log.info().problems
    with pytest.warns(sl.DataWarning, match="row group 1"):
        got = sl.PingBatch.concat(list(log.pings()))
    assert len(got) == 40
    np.testing.assert_array_equal(got.t_ns, np.concatenate([batches[0].t_ns, batches[2].t_ns]))
    assert [(p.kind, p.count) for p in problems] == [("corrupt", 20)]


def test_a_foreign_parquet_table_says_what_it_lacks(tmp_path: Path) -> None:
    out = tmp_path / "other.parquet"
    pq.write_table(pa.table({"time": [1, 2], "value": [0.5, 0.7]}), out)
    with pytest.raises(sl.LogFormatError, match=r"no column 't_ns', 'raw_angle'.*it has time, value"):
        sl.open_log(out)


@pytest.mark.parametrize("name", ["t_ns", "raw_angle", "n_samples"])
def test_a_ping_with_an_empty_time_angle_or_count_is_skipped_and_reported(tmp_path: Path, name: str) -> None:
    good = tmp_path / "good.parquet"
    batch = make_batch(6, 5)
    write_parquet(good, [batch])
    table = pq.read_table(good)
    values = table.column(name).to_pylist()
    values[2] = None
    field = table.schema.field(name)
    holed = table.set_column(table.schema.get_field_index(name), field, pa.array(values, field.type))
    out = tmp_path / "holed.parquet"
    pq.write_table(holed, out)
    log = sl.open_log(out)
    with pytest.warns(
        sl.DataWarning, match=rf"1 ping\(s\) of row group 0 have an empty {name} .the first is ping 2"
    ):
        got = sl.PingBatch.concat(list(log.pings()))
    assert [(p.kind, p.count) for p in log.problems] == [("corrupt", 1)]
    keep = np.arange(6) != 2
    np.testing.assert_array_equal(got.t_ns, batch.t_ns[keep])
    np.testing.assert_array_equal(got.n_samples, batch.n_samples[keep])


def test_the_stored_time_source_is_kept_and_a_bad_angle_unit_is_a_clear_error(tmp_path: Path) -> None:
    out = tmp_path / "p.parquet"
    write_parquet(out, [make_batch(5, 4)], time_source="header")
    assert sl.open_log(out).time_source == "header"
    table = pq.read_table(out)
    meta = dict(table.schema.metadata)
    pq.write_table(table.replace_schema_metadata({**meta, b"time_source": b"clock"}), out)
    assert sl.open_log(out).time_source == "log"  # a value sonarlab does not know: the log time
    pq.write_table(table.replace_schema_metadata({**meta, b"raw_angle_unit": b"turns"}), out)
    with pytest.raises(
        sl.LogFormatError,
        match=r"p\.parquet: the table's raw_angle_unit 'turns' is not one of rad, deg, grad, tritech"
        r".*write the table again",
    ):
        sl.open_log(out)


@pytest.mark.parametrize("stated", [3, 5])
def test_a_ping_whose_intensities_do_not_match_n_samples_is_skipped(tmp_path: Path, stated: int) -> None:
    good = tmp_path / "good.parquet"
    batch = make_batch(6, 5)
    write_parquet(good, [batch])
    table = pq.read_table(good)
    counts = table.column("n_samples").to_pylist()
    lists = table.column("intensities").to_pylist()
    counts[1], lists[1] = stated, [1.0, 2.0, 3.0, 4.0]  # 4 values: neither 3 nor 5
    field = table.schema.field("n_samples")
    table = table.set_column(table.schema.get_field_index("n_samples"), field, pa.array(counts, field.type))
    field = table.schema.field("intensities")
    table = table.set_column(table.schema.get_field_index("intensities"), field, pa.array(lists, field.type))
    out = tmp_path / "wrong.parquet"
    pq.write_table(table, out)
    log = sl.open_log(out)
    with pytest.warns(
        sl.DataWarning, match=rf"the first, ping 1, says {stated} and holds 4\); they are skipped"
    ):
        got = sl.PingBatch.concat(list(log.pings()))
    keep = np.arange(6) != 1
    np.testing.assert_array_equal(got.t_ns, batch.t_ns[keep])
    np.testing.assert_array_equal(got.n_samples, batch.n_samples[keep])
    assert [(p.kind, p.count) for p in log.problems] == [("corrupt", 1)]


def test_progress_shows_a_bar_over_the_pings(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import tqdm

    import sonarlab.io.parquet as parquet_module

    bars: list[tuple[bool, tqdm.tqdm[Any]]] = []

    def recording(**kwargs: Any) -> tqdm.tqdm[Any]:
        bars.append((kwargs["disable"], tqdm.tqdm(**{**kwargs, "delay": 0.0})))
        return bars[-1][1]

    monkeypatch.setattr(parquet_module, "tqdm", recording)
    out = tmp_path / "p.parquet"
    write_parquet(out, [make_batch(30, 4, seed=s) for s in range(3)])
    for progress in (False, True):
        assert sum(len(b) for b in sl.open_log(out, progress=progress).pings()) == 90
    assert [(disable, b.total, b.n) for disable, b in bars] == [(True, 90, 0), (False, 90, 90)]
