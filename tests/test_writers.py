from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

import sonarlab as sl
from sonarlab.io.writers import write_pings
from tests.conftest import make_batch


def test_parquet_holds_each_ping_and_its_samples(tmp_path: Path) -> None:
    want = make_batch(12, 5, seed=4)
    path = tmp_path / "p.parquet"
    assert (
        write_pings(
            path,
            [want.take(slice(0, 7)), want.take(slice(7, 12))],
            mounting=sl.Mounting(200, 1, "grad"),
        )
        == 12
    )
    table = pq.read_table(path)
    assert table.num_rows == 12
    meta = table.schema.metadata
    assert meta[b"raw_angle_unit"] == b"grad"
    assert meta[b"mounting"] == b"zero=200,direction=1,unit=grad"
    rows = table.column("intensities").to_pylist()
    for i, row in enumerate(rows):
        n = int(want.n_samples[i])
        assert len(row) == n
        np.testing.assert_array_equal(np.asarray(row, np.float32), want.intensities[i, :n])
    np.testing.assert_array_equal(table.column("t_ns").to_numpy(), want.t_ns)


def test_csv_through_write_pings_reads_back(tmp_path: Path) -> None:
    want = make_batch(5, 3)
    path = tmp_path / "p.csv"
    write_pings(path, [want], max_samples=4)
    got = sl.PingBatch.concat(list(sl.open_log(path).pings()))
    np.testing.assert_array_equal(got.intensities[:, :3], want.intensities)
    assert np.isnan(got.intensities[:, 3]).all()


def test_unknown_suffix_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(
        sl.ConfigError,
        match=r"out\.xlsx: cannot tell the output format .*name the file \.csv, \.parquet, \.mcap or \.bag",
    ):
        write_pings(tmp_path / "out.xlsx", [make_batch(2)])


def test_csv_writer_refuses_a_batch_wider_than_announced(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="more than max_samples=2"):
        write_pings(tmp_path / "w.csv", [make_batch(3, 6)], max_samples=2)
