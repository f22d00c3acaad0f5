from __future__ import annotations

import math
from pathlib import Path
from typing import Literal

import numpy as np
import pytest

import sonarlab as sl
from sonarlab.errors import ConfigError, LogFormatError
from sonarlab.io.extra import extra_topics, read_extra, sidecar_path
from sonarlab.io.writers import convert, write_pings
from tests.conftest import make_batch

T0 = 1_780_308_000_000_000_000
TRUTH = [
    (T0 + i * 1_000_000, {"scan_index": i, "pipe_angle_rad": 0.1 * i - 0.2, "side": "right"})
    for i in range(5)
]
TRACK = [(T0 + i * 100_000_000, {"x_m": float(i), "y_m": -0.5 * i}) for i in range(3)]

OUTPUTS = {
    "csv": "run.csv",
    "parquet": "run.parquet",
    "mcap": "run.mcap",
    "rosbag1": "run.bag",
    "rosbag2-sqlite3": "run2",
    "rosbag2-mcap": "run3",
}


@pytest.mark.parametrize("kind", sorted(OUTPUTS))
def test_extra_streams_round_trip_in_every_format(tmp_path: Path, kind: str) -> None:
    out = tmp_path / OUTPUTS[kind]
    batch = make_batch(12, 8, unit="rad")
    storage: Literal["mcap", "sqlite3"] = "mcap" if kind == "rosbag2-mcap" else "sqlite3"
    write_pings(out, [batch], storage=storage, extra={"/sonarlab/truth": TRUTH, "/sonarlab/track": TRACK})
    assert extra_topics(out) == ["/sonarlab/track", "/sonarlab/truth"]
    assert read_extra(out, "/sonarlab/truth") == [(t, dict(r)) for t, r in TRUTH]
    assert read_extra(out, "/sonarlab/track") == [(t, dict(r)) for t, r in TRACK]
    # The pings are untouched by the streams beside them.
    log = sl.open_log(out)
    got = sl.PingBatch.concat(list(log.pings()))
    assert np.array_equal(got.t_ns, batch.t_ns)
    assert log.info().n_pings == len(batch)


def test_nan_becomes_null_and_a_missing_stream_lists_the_others(tmp_path: Path) -> None:
    out = tmp_path / "run.mcap"
    write_pings(out, [make_batch(3, 4, unit="rad")], extra={"/truth": [(T0, {"angle": math.nan, "n": 1})]})
    assert read_extra(out, "/truth") == [(T0, {"angle": None, "n": 1})]
    with pytest.raises(ConfigError, match=r"no extra stream '/nope'.*its extra streams are: /truth"):
        read_extra(out, "/nope")


def test_numpy_values_in_a_record_become_json_numbers_and_lists(tmp_path: Path) -> None:
    out = tmp_path / "run.csv"
    record = {"angle": np.float32(0.5), "n": np.int64(3), "profile": np.array([1.0, np.nan, 2.5])}
    write_pings(out, [make_batch(3, 4)], extra={"/truth": [(T0, record)]})
    assert read_extra(out, "/truth") == [(T0, {"angle": 0.5, "n": 3, "profile": [1.0, None, 2.5]})]


def test_an_extra_stream_may_not_take_the_pings_topic(tmp_path: Path) -> None:
    for name in ("a.csv", "a.mcap", "a.bag"):
        with pytest.raises(ValueError, match="has the pings' topic"):
            write_pings(tmp_path / name, [make_batch(3, 4)], extra={"/sonar": TRUTH})


def test_a_damaged_sidecar_names_its_line(tmp_path: Path) -> None:
    out = tmp_path / "run.csv"
    write_pings(out, [make_batch(3, 4)], extra={"/truth": TRUTH})
    side = sidecar_path(out)
    lines = side.read_text().splitlines()
    lines[2] = lines[2][:20]
    side.write_text("\n".join(lines) + "\n")
    with pytest.raises(LogFormatError, match=r"run\.csv\.extra\.jsonl:3: not a record"):
        read_extra(out, "/truth")


def test_writing_without_streams_removes_a_stale_sidecar(tmp_path: Path) -> None:
    out = tmp_path / "run.csv"
    write_pings(out, [make_batch(3, 4)], extra={"/truth": TRUTH})
    write_pings(out, [make_batch(3, 4)])
    assert not sidecar_path(out).exists()
    assert extra_topics(out) == []


def test_convert_carries_the_streams_along(tmp_path: Path) -> None:
    src = tmp_path / "run.mcap"
    write_pings(src, [make_batch(6, 5, unit="rad")], extra={"/sonarlab/truth": TRUTH})
    for name in ("copy.bag", "copy.csv", "copy2"):
        convert(sl.open_log(src), tmp_path / name)
        assert read_extra(tmp_path / name, "/sonarlab/truth") == [(t, dict(r)) for t, r in TRUTH]


@pytest.mark.parametrize("name", ["cut.mcap", "cut.bag"])
def test_a_cut_log_still_converts_with_what_its_streams_kept(tmp_path: Path, name: str) -> None:
    src = tmp_path / name
    write_pings(src, [make_batch(200, 8, unit="rad")], extra={"/sonarlab/truth": TRUTH})
    data = src.read_bytes()
    src.write_bytes(data[: len(data) * 7 // 10])
    with pytest.warns(sl.DataWarning, match=r"cut\.(mcap|bag): the (file|bag) is damaged"):
        streams = sl.io.extra.read_all(src)
    kept = streams.get("/sonarlab/truth", [])
    assert kept == [(t, dict(r)) for t, r in TRUTH][: len(kept)]  # what is kept is a true prefix
    out = tmp_path / "copy.csv"
    log = sl.open_log(src)
    with pytest.warns(sl.DataWarning):
        salvaged = log.info().n_pings
    with pytest.warns(sl.DataWarning):
        n = convert(log, out)
    assert n == salvaged > 0  # every ping its reader salvages
    assert sl.io.extra.read_all(out) == streams


def test_a_bag_string_topic_of_another_program_is_no_extra_stream(tmp_path: Path) -> None:
    import sqlite3

    from rosbags.typesys import Stores, get_typestore

    out = tmp_path / "run2"
    write_pings(out, [make_batch(4, 4, unit="rad")], extra={"/sonarlab/truth": TRUTH, "/chatter": TRACK})
    store = get_typestore(Stores.ROS2_HUMBLE)
    string = store.types["std_msgs/msg/String"]
    text = bytes(store.serialize_cdr(string(data="hello, not JSON"), "std_msgs/msg/String"))
    (db,) = out.glob("*.db3")
    with sqlite3.connect(db) as con:
        con.execute(
            "UPDATE messages SET data = ? WHERE topic_id = (SELECT id FROM topics WHERE name = '/chatter')",
            (text,),
        )
    con.close()
    assert extra_topics(out) == ["/sonarlab/truth"]
    assert read_extra(out, "/sonarlab/truth") == [(t, dict(r)) for t, r in TRUTH]
