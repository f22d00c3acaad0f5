"""ROS1 and ROS2 bags: fixtures, round trips, the fast path against rosbags, and damaged files."""

from __future__ import annotations

import importlib.util
import json
import math
import shutil
import sqlite3
import struct
import warnings
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import sonarlab as sl
from sonarlab.angles import apply_mounting, to_rad, wrap
from sonarlab.io import sniff_format
from sonarlab.io.messages import MessageDecoder, adapter_for, make_typestore
from sonarlab.io.rosbag import (
    CUSTOM_DATA_PREFIX,
    METADATA_TOPIC,
    Rosbag1Log,
    Rosbag2Log,
    write_rosbag1,
    write_rosbag2,
)
from tests.conftest import ROOT, failing_on_call, make_batch, read_pings

FIXTURES = ROOT / "data_fixtures"
GOLDEN: dict[str, dict[str, Any]] = json.loads((FIXTURES / "rosbag-golden.json").read_text())
MOUNTING = sl.Mounting(zero=200.0, direction=1, unit="grad")


def _load_generator() -> ModuleType:
    spec = importlib.util.spec_from_file_location("gen_rosbag", FIXTURES / "gen_rosbag.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


GEN = _load_generator()
CUSTOM_MAPPING: dict[str, object] = GEN.CUSTOM_MAPPING
SONARECHO1 = FIXTURES / "rosbag1-sonarecho.bag"
IMAGE1_LZ4 = FIXTURES / "rosbag1-rawsonarimage-lz4.bag"
BINS1 = FIXTURES / "rosbag1-custom-bins.bag"
SONARECHO2 = FIXTURES / "rosbag2-sonarecho-sqlite3"
IMAGE2_MCAP = FIXTURES / "rosbag2-rawsonarimage-mcap"
DB3 = SONARECHO2 / "rosbag2-sonarecho-sqlite3.db3"


def mapping_for(path: Path) -> dict[str, object] | None:
    return CUSTOM_MAPPING if "custom" in path.name else None


def assert_same_pings(got: sl.PingBatch, want: sl.PingBatch) -> None:
    """Every column equal, NaN where NaN (the decoded pings of two reads of the same data)."""
    assert len(got) == len(want)
    if not len(want):
        return  # no values to compare (an empty batch's width is arbitrary)
    for name in (
        "t_ns",
        "raw_angle",
        "angle_rad",
        "range_start_m",
        "range_step_m",
        "n_samples",
        "log_time_ns",
    ):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
    np.testing.assert_array_equal(got.intensities, want.intensities)
    for name in ("gain", "frequency_hz"):
        a, b = getattr(got, name), getattr(want, name)
        assert (a is None) == (b is None), name
        if a is not None:
            np.testing.assert_array_equal(a, b, err_msg=name)
    assert got.raw_angle_unit == want.raw_angle_unit


def read_damaged(path: Path, **kwargs: Any) -> tuple[sl.Log, sl.PingBatch, list[str]]:
    """Read a damaged log, returning it, its pings and the DataWarnings it raised."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", sl.DataWarning)
        log = sl.open_log(path, **kwargs)
        batch = read_pings(log)
    texts = [str(w.message) for w in caught if issubclass(w.category, sl.DataWarning)]
    assert len(texts) == len(log.problems), "every problem is also a warning"
    return log, batch, texts


def try_read(path: Path, **kwargs: Any) -> tuple[sl.Log, sl.PingBatch, list[str]] | sl.LogFormatError:
    """:func:`read_damaged`, or the LogFormatError for a file with nothing to salvage."""
    try:
        return read_damaged(path, **kwargs)
    except sl.LogFormatError as err:
        return err


def kinds(log: sl.Log) -> list[str]:
    return [p.kind for p in log.problems]


def message_ends(path: Path, topic: str) -> list[int]:
    """File offsets where each message of ``topic`` of an uncompressed bag ends (from rosbags)."""
    from rosbags.rosbag1 import Reader

    data = path.read_bytes()
    ends = []
    with Reader(path) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        for _, _, raw in reader.messages(connections=conns):
            at = data.find(raw)
            assert at > 0 and data.find(raw, at + 1) < 0, "each message is unique in the file"
            ends.append(at + len(raw))
    return ends


def chunk_layout(path: Path) -> list[tuple[int, int, int, list[int]]]:
    """(chunk offset, data offset, data size, log times of its sonar messages) from rosbags."""
    from rosbags.rosbag1 import Reader

    with Reader(path) as reader:
        sonar = {c.id for c in reader.connections if c.topic != METADATA_TOPIC}
        times: dict[int, list[int]] = {info.pos: [] for info in reader.chunk_infos}
        for conn_id in sonar:
            for entry in reader.indexes[conn_id]:
                times[entry.chunk_pos].append(entry.time)
        return [
            (
                info.pos,
                reader.chunks[info.pos].datapos,
                reader.chunks[info.pos].datasize,
                sorted(times[info.pos]),
            )
            for info in reader.chunk_infos
        ]


def index_pos(data: bytes) -> int:
    """The bag header's index_pos field."""
    at = data.find(b"index_pos=", 13)
    assert at > 0
    return int(struct.unpack_from("<Q", data, at + len("index_pos="))[0])


def sonar_batch(n: int = 30, width: int = 16, *, seed: int = 0) -> sl.PingBatch:
    """Pings in gradians (device angles around 200) with 8-bit samples and varying counts."""
    b = make_batch(n, width, seed=seed)
    raw = np.asarray(160.0 + (np.arange(n) * 7.0) % 80.0, dtype=np.float64)
    return sl.PingBatch(
        t_ns=b.t_ns,
        raw_angle=raw,
        angle_rad=apply_mounting(raw, "grad", MOUNTING),
        range_start_m=np.zeros(n, np.float32),
        range_step_m=np.full(n, 0.05, np.float32),
        n_samples=b.n_samples,
        intensities=b.intensities,
        raw_angle_unit="grad",
        gain=np.ones(n, np.float32),
        frequency_hz=np.full(n, 750_000.0, np.float32),
    )


CONTAINERS = ["ros1", "ros1-lz4", "ros1-bz2", "ros2-sqlite3", "ros2-mcap"]


def write(container: str, path: Path, pings: list[sl.PingBatch], **kwargs: Any) -> Path:
    """Write ``pings`` to ``path`` (a .bag file or a ROS2 folder) in ``container``."""
    if container.startswith("ros1"):
        target = path.with_suffix(".bag")
        compression = container.split("-")[1] if "-" in container else None
        write_rosbag1(target, pings, compression=compression, chunk_bytes=2048, **kwargs)  # type: ignore[arg-type]
        return target
    write_rosbag2(path, pings, storage=container.split("-")[1], **kwargs)  # type: ignore[arg-type]
    return path


# -- fixtures --------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_fixture_matches_its_golden_facts(name: str) -> None:
    facts = GOLDEN[name]
    path = ROOT / name
    log = sl.open_log(path, mapping=mapping_for(path))
    info = log.info()
    assert info.format == ("rosbag1" if "rosbag1" in name else "rosbag2")
    assert info.n_pings == facts["n_pings"]
    assert info.t_start_ns == facts["t_start_ns"]
    assert info.t_end_ns == facts["t_end_ns"]
    assert info.n_samples_max == facts["n_samples"]
    assert info.raw_angle_unit == facts["raw_angle_unit"]
    assert math.degrees(info.angle_min_rad) == pytest.approx(facts["angle_min_deg"], abs=1e-4)
    assert math.degrees(info.angle_max_rad) == pytest.approx(facts["angle_max_deg"], abs=1e-4)
    assert info.time_source == "header"
    assert info.problems == ()
    assert info.metadata["topic"] == facts["topic"]
    assert info.metadata["message_type"] == facts["message_type"]
    batch = read_pings(log)
    assert float(np.nansum(batch.intensities, dtype=np.float64)) == facts["intensity_sum"]
    # header stamps and log times agree in these bags
    assert batch.log_time_ns is not None
    np.testing.assert_array_equal(batch.t_ns, batch.log_time_ns)


def test_fixtures_are_not_stale(tmp_path: Path) -> None:
    golden = GEN.generate(tmp_path)
    assert golden == GOLDEN, "rosbag-golden.json is stale: run python data_fixtures/gen_rosbag.py"
    # Bag bytes differ between library versions (and SQLite files between runs): compare pings.
    for name in GOLDEN:
        fresh, committed = tmp_path / name, ROOT / name
        mapping = mapping_for(committed)
        assert_same_pings(
            read_pings(sl.open_log(fresh, mapping=mapping)),
            read_pings(sl.open_log(committed, mapping=mapping)),
        )


def test_sonarlab_bags_store_their_metadata() -> None:
    for path in (SONARECHO1, IMAGE1_LZ4, SONARECHO2, IMAGE2_MCAP):
        log = sl.open_log(path)
        meta = log.info().metadata
        assert meta["mounting"] == "zero=200,direction=1,unit=grad", path
        assert meta["generator"] == "data_fixtures/gen_rosbag.py"
        assert meta["sonarlab_version"] == sl.__version__
        assert meta["source_raw_angle_unit"] == "grad"
        assert log.mounting == MOUNTING


def test_topics_are_listed_with_counts_and_times() -> None:
    info = sl.open_log(SONARECHO1).info()
    facts = GOLDEN["data_fixtures/rosbag1-sonarecho.bag"]
    topics = {t.name: t for t in info.topics}
    assert set(topics) == {"/sonar", METADATA_TOPIC}
    sonar = topics["/sonar"]
    assert sonar.message_type == "ping360_sonar/msg/SonarEcho"
    assert (sonar.message_count, sonar.t_start_ns, sonar.t_end_ns) == (
        facts["n_pings"],
        facts["t_start_ns"],
        facts["t_end_ns"],
    )
    assert sonar.adapter is not None and "Ping360" in sonar.adapter
    assert topics[METADATA_TOPIC].message_count == 1
    assert topics[METADATA_TOPIC].adapter is None
    info2 = sl.open_log(SONARECHO2).info()
    facts2 = GOLDEN["data_fixtures/rosbag2-sonarecho-sqlite3"]
    (only,) = info2.topics
    assert (only.name, only.message_count, only.t_start_ns, only.t_end_ns) == (
        "/sonar",
        facts2["n_pings"],
        facts2["t_start_ns"],
        facts2["t_end_ns"],
    )


def test_custom_bag_lists_every_topic_and_reads_through_the_mapping() -> None:
    info = sl.open_log(BINS1, mapping=CUSTOM_MAPPING).info()
    topics = {t.name: t for t in info.topics}
    assert topics["/lab/depth"].message_type == "std_msgs/msg/Float32"
    assert topics["/lab/depth"].message_count == 17
    assert topics["/lab/depth"].adapter is None
    adapter = topics[GEN.CUSTOM_TOPIC].adapter
    assert adapter is not None and "mapping" in adapter
    assert info.range_step_m == pytest.approx(0.06)


# -- writers and readers ---------------------------------------------------------------------


@pytest.mark.parametrize("container", CONTAINERS)
@pytest.mark.parametrize("message", ["raw_sonar_image", "sonar_echo"])
def test_round_trip(tmp_path: Path, container: str, message: str) -> None:
    want = sonar_batch(40, 12)
    path = write(
        container,
        tmp_path / "bag",
        [want.take(slice(0, 25)), want.take(slice(25, None))],
        message=message,
        mounting=MOUNTING,
        metadata={"source_sha256": "ab" * 32},
    )
    log = sl.open_log(path)
    assert isinstance(log, Rosbag1Log if container.startswith("ros1") else Rosbag2Log)
    got = read_pings(log)
    assert len(got) == 40
    np.testing.assert_array_equal(got.t_ns, want.t_ns)
    np.testing.assert_array_equal(got.n_samples, want.n_samples)
    np.testing.assert_array_equal(got.intensities, want.intensities)  # NaN past each ping's samples
    # The stored mounting is applied; the raw angle is in the message's own unit.
    assert log.mounting == MOUNTING
    in_grad = message == "sonar_echo" and container.startswith("ros1")
    assert got.raw_angle_unit == ("grad" if in_grad else "rad")
    expected_raw = want.raw_angle if in_grad else wrap(to_rad(want.raw_angle, "grad"))
    np.testing.assert_allclose(
        wrap(to_rad(got.raw_angle, got.raw_angle_unit)),
        wrap(to_rad(expected_raw, got.raw_angle_unit)),
        atol=1e-6,
    )
    np.testing.assert_allclose(got.angle_rad, want.angle_rad, atol=1e-6)
    assert got.frequency_hz is not None
    np.testing.assert_array_equal(got.frequency_hz, 750_000.0)
    if message == "raw_sonar_image":
        np.testing.assert_allclose(got.range_step_m, 0.05, rtol=1e-6)
        np.testing.assert_array_equal(got.range_start_m, 0.0)
    info = log.info()
    assert info.time_source == "header"
    assert info.problems == ()
    assert info.metadata["source_sha256"] == "ab" * 32
    assert info.metadata["message"] == message


@pytest.mark.parametrize("container", CONTAINERS)
@pytest.mark.parametrize(
    "kind",
    ["uint16", "int16", "float32"],
)
def test_raw_sonar_image_keeps_every_sample_type_exactly(tmp_path: Path, container: str, kind: str) -> None:
    rng = np.random.default_rng(7)
    want = sonar_batch(20, 30, seed=3)
    if kind == "uint16":
        values = rng.integers(0, 65536, want.intensities.shape).astype(np.float32)
    elif kind == "int16":
        values = rng.integers(-32768, 32768, want.intensities.shape).astype(np.float32)
    else:
        values = rng.normal(0, 1e4, want.intensities.shape).astype(np.float32)
    values[np.isnan(want.intensities)] = np.nan
    want = sl.PingBatch(
        t_ns=want.t_ns,
        raw_angle=want.raw_angle,
        angle_rad=want.angle_rad,
        range_start_m=want.range_start_m,
        range_step_m=want.range_step_m,
        n_samples=want.n_samples,
        intensities=values,
        raw_angle_unit="grad",
    )
    path = write(container, tmp_path / "bag", [want])
    got = read_pings(sl.open_log(path))
    np.testing.assert_array_equal(got.intensities, want.intensities)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    values=hnp.arrays(np.float32, (5, 7), elements=st.floats(width=32)),  # NaN and inf too
    counts=hnp.arrays(np.int32, 5, elements=st.integers(0, 7)),
    ros1=st.booleans(),
)
def test_any_float32_samples_survive_a_bag(
    tmp_path_factory: pytest.TempPathFactory,
    values: npt.NDArray[np.float32],
    counts: npt.NDArray[np.int32],
    ros1: bool,
) -> None:
    n = values.shape[0]
    counts[0] = 7
    values = values.copy()
    values[np.arange(7)[None, :] >= counts[:, None]] = np.nan
    want = sl.PingBatch(
        t_ns=1_780_308_000_123_456_789 + np.arange(n) * 1000,
        raw_angle=np.linspace(-1, 1, n),
        angle_rad=np.zeros(n),
        range_start_m=np.zeros(n, np.float32),
        range_step_m=np.full(n, 0.1, np.float32),
        n_samples=counts,
        intensities=values,
        raw_angle_unit="rad",
    )
    folder = tmp_path_factory.mktemp("h")
    path = write("ros1" if ros1 else "ros2-sqlite3", folder / "bag", [want])
    got = read_pings(sl.open_log(path))
    np.testing.assert_array_equal(got.n_samples, counts)
    np.testing.assert_array_equal(got.intensities, want.intensities)
    np.testing.assert_array_equal(got.t_ns, want.t_ns)


@pytest.mark.parametrize("container", ["ros1", "ros2-sqlite3"])
def test_the_callers_mounting_and_speed_of_sound_win(tmp_path: Path, container: str) -> None:
    want = sonar_batch(10, 8)
    path = write(
        container, tmp_path / "bag", [want], message="sonar_echo", mounting=MOUNTING, speed_of_sound=1480.0
    )
    stored = sl.open_log(path)
    assert stored.speed_of_sound == 1480.0
    assert stored.info().metadata["speed_of_sound"] == "1480"
    mine = sl.Mounting(zero=180.0, direction=-1, unit="grad")
    log = sl.open_log(path, mounting=mine, speed_of_sound=1510.0)
    assert log.mounting == mine
    assert log.speed_of_sound == 1510.0
    got = read_pings(log)
    np.testing.assert_allclose(got.angle_rad, apply_mounting(want.raw_angle, "grad", mine), atol=1e-6)


def test_a_mounting_without_unit_is_stored_in_the_pings_unit(tmp_path: Path) -> None:
    want = sonar_batch(10, 8)
    path = write("ros2-mcap", tmp_path / "bag", [want], mounting=sl.Mounting(zero=200.0, direction=1))
    log = sl.open_log(path)
    assert log.mounting == MOUNTING  # the zero is in gradians although the messages hold radians
    np.testing.assert_allclose(read_pings(log).angle_rad, want.angle_rad, atol=1e-6)


@pytest.mark.parametrize("container", CONTAINERS)
def test_an_empty_ping_stream_makes_a_readable_bag(tmp_path: Path, container: str) -> None:
    path = write(container, tmp_path / "bag", [], mounting=MOUNTING)
    log = sl.open_log(path)
    info = log.info()
    assert info.n_pings == 0
    assert info.problems == ()
    assert log.mounting == MOUNTING


def test_writers_refuse_to_overwrite_and_bad_options(tmp_path: Path) -> None:
    batch = sonar_batch(3, 4)
    bag = tmp_path / "x.bag"
    bag.write_bytes(b"keep me")
    with pytest.raises(FileExistsError, match="does not overwrite"):
        write_rosbag1(bag, [batch])
    assert bag.read_bytes() == b"keep me"
    with pytest.raises(FileExistsError, match="does not overwrite"):
        write_rosbag2(tmp_path, [batch])
    with pytest.raises(ValueError, match="message must be"):
        write_rosbag1(tmp_path / "y.bag", [batch], message="echo")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="compression must be"):
        write_rosbag1(tmp_path / "y.bag", [batch], compression="zstd")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="storage must be"):
        write_rosbag2(tmp_path / "z", [batch], storage="parquet")  # type: ignore[arg-type]
    assert not (tmp_path / "y.bag").exists()
    assert not (tmp_path / "z").exists()


def test_a_failed_write_leaves_no_partial_bag(tmp_path: Path) -> None:
    wide = sonar_batch(4, 4)
    wide.intensities[0, 0] = 1000.0  # SonarEcho holds 8-bit samples
    with pytest.raises(ValueError, match="8-bit"):
        write_rosbag1(tmp_path / "a.bag", [sonar_batch(3, 4), wide], message="sonar_echo")
    with pytest.raises(ValueError, match="8-bit"):
        write_rosbag2(tmp_path / "b", [sonar_batch(3, 4), wide], message="sonar_echo")
    assert list(tmp_path.iterdir()) == []


# -- the fast path against rosbags' own reading and deserialization ---------------------------


def rosbags_pings(path: Path, log: sl.Log) -> sl.PingBatch:
    """The log's topic read by rosbags' reader, each message deserialized by rosbags."""
    from rosbags.rosbag1 import Reader as Reader1
    from rosbags.rosbag2 import Reader as Reader2

    ros1 = isinstance(log, Rosbag1Log)
    reader: Any = Reader1(path) if ros1 else Reader2(path)
    with reader:
        conns = [c for c in reader.connections if c.topic == log.chosen_topic]  # type: ignore[attr-defined]
        definitions = {c.msgtype: c.msgdef.data for c in reader.connections if c.msgdef.data}
        store = make_typestore("ros1" if ros1 else "ros2", definitions)
        msgtype = conns[0].msgtype
        adapter = adapter_for(msgtype, store, log.mapping)
        assert adapter is not None
        decoder = MessageDecoder(
            msgtype,
            store,
            encoding="ros1" if ros1 else "cdr",
            adapter=adapter,
            mounting=log.mounting,
            speed_of_sound=log.speed_of_sound,
        )
        decoder.fast = False  # deserialize message by message with rosbags
        raw, times = [], []
        for _, stamp, data in reader.messages(connections=conns):
            raw.append(data)
            times.append(stamp)
    batch, reasons = decoder.decode(raw, np.asarray(times, np.int64))
    assert reasons == {}
    assert decoder.fast is False
    return batch


@pytest.mark.parametrize(
    "path", [SONARECHO1, IMAGE1_LZ4, BINS1, SONARECHO2, IMAGE2_MCAP], ids=lambda p: p.name
)
def test_fast_path_gives_the_pings_rosbags_gives(path: Path) -> None:
    log = sl.open_log(path, mapping=mapping_for(path))
    assert_same_pings(read_pings(log), rosbags_pings(path, log))


@pytest.mark.parametrize("batch_messages", [1, 7, 1000])
def test_batch_size_does_not_change_the_pings(batch_messages: int) -> None:
    want = read_pings(sl.open_log(IMAGE1_LZ4))
    assert_same_pings(read_pings(Rosbag1Log(IMAGE1_LZ4, batch_messages=batch_messages)), want)
    want2 = read_pings(sl.open_log(SONARECHO2))
    assert_same_pings(read_pings(Rosbag2Log(SONARECHO2, batch_messages=batch_messages)), want2)


# -- opening ---------------------------------------------------------------------------------


def test_a_bag_renamed_dat_is_still_a_bag(tmp_path: Path) -> None:
    renamed = tmp_path / "dive.dat"
    shutil.copy(SONARECHO1, renamed)
    assert sniff_format(renamed) == "rosbag1"
    assert_same_pings(read_pings(sl.open_log(renamed)), read_pings(sl.open_log(SONARECHO1)))


def test_a_ros2_folder_and_its_db3_are_one_log(tmp_path: Path) -> None:
    assert sniff_format(SONARECHO2) == "rosbag2"
    assert sniff_format(DB3) == "rosbag2"
    folder, db3 = sl.open_log(SONARECHO2), sl.open_log(DB3)
    assert isinstance(db3, Rosbag2Log)
    assert_same_pings(read_pings(db3), read_pings(folder))
    assert db3.mounting == MOUNTING  # from the metadata the database keeps
    assert folder.info().sha256 == db3.info().sha256 == sl.io.file_sha256(DB3)
    assert folder.info().size_bytes == DB3.stat().st_size


@pytest.mark.parametrize("folder", [SONARECHO2, IMAGE2_MCAP], ids=lambda p: p.name)
def test_a_ros2_folder_without_metadata_yaml_is_read_from_its_storage(tmp_path: Path, folder: Path) -> None:
    bare = tmp_path / "bare"
    bare.mkdir()
    for f in folder.iterdir():
        if f.name != "metadata.yaml":
            shutil.copy(f, bare / f.name)
    assert sniff_format(bare) == "rosbag2"
    log = sl.open_log(bare)
    assert log.mounting == MOUNTING  # custom data kept inside the storage file
    assert_same_pings(read_pings(log), read_pings(sl.open_log(folder)))
    assert log.info().problems == ()


def test_a_zstd_compressed_ros2_bag_is_read_through_rosbags(tmp_path: Path) -> None:
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, Writer

    from sonarlab.io.messages import encode_pings

    want = sonar_batch(12, 10)
    store = make_typestore("ros2")
    name, msgs = encode_pings(want, store, dialect="ros2")
    writer = Writer(tmp_path / "z", version=8)
    writer.set_compression(CompressionMode.MESSAGE, CompressionFormat.ZSTD)
    with writer:
        conn = writer.add_connection("/sonar", name, typestore=store)
        for t, m in zip(want.t_ns.tolist(), msgs, strict=True):
            writer.write(conn, t, m)
        writer.set_custom_data(CUSTOM_DATA_PREFIX + "mounting", MOUNTING.describe())
    log = sl.open_log(tmp_path / "z")
    got = read_pings(log)
    np.testing.assert_array_equal(got.intensities, want.intensities)
    np.testing.assert_allclose(got.angle_rad, want.angle_rad, atol=1e-6)


def test_a_split_ros2_bag_is_read_file_after_file(tmp_path: Path) -> None:
    first, second = sonar_batch(10, 8, seed=1), sonar_batch(10, 8, seed=2)
    shifted = sl.PingBatch(
        t_ns=second.t_ns + 10**9,
        raw_angle=second.raw_angle,
        angle_rad=second.angle_rad,
        range_start_m=second.range_start_m,
        range_step_m=second.range_step_m,
        n_samples=second.n_samples,
        intensities=second.intensities,
        raw_angle_unit="grad",
    )
    write_rosbag2(tmp_path / "a", [first])
    write_rosbag2(tmp_path / "b", [shifted])
    split = tmp_path / "split"
    split.mkdir()
    shutil.copy(tmp_path / "a" / "a.db3", split / "split_0.db3")
    shutil.copy(tmp_path / "b" / "b.db3", split / "split_1.db3")
    got = read_pings(sl.open_log(split))
    np.testing.assert_array_equal(got.t_ns, np.concatenate([first.t_ns, shifted.t_ns]))


def test_not_a_bag(tmp_path: Path) -> None:
    labels = tmp_path / "labels.sqlite"
    con = sqlite3.connect(labels)
    con.execute("CREATE TABLE label(id INTEGER PRIMARY KEY, t_ns INTEGER)")
    con.commit()
    con.close()
    with pytest.raises(
        sl.UnsupportedFormatError, match=r"labels\.sqlite: this SQLite database is no ROS2 bag"
    ):
        sl.open_log(labels)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(sl.UnsupportedFormatError, match="this folder is no ROS2 bag"):
        sl.open_log(empty)
    fake = tmp_path / "fake.bag"
    fake.write_bytes(b"#ROSBAG V1.2\n" + bytes(100))
    with pytest.raises(
        sl.UnsupportedFormatError, match=r"fake\.bag@0: this is not a ROS1 bag of format 2\.0"
    ):
        Rosbag1Log(fake)


def test_unknown_type_without_mapping_names_the_topics_and_a_map_example() -> None:
    with pytest.raises(sl.UnsupportedMessageError) as caught:
        sl.open_log(BINS1)
    text = str(caught.value)
    assert text.startswith(f"{BINS1}: no topic holds a sonar message type sonarlab knows")
    assert "/lab/sonar_bins (lab_sonar/msg/BinnedEcho)" in text
    assert "/lab/depth (std_msgs/msg/Float32)" in text
    assert "--map type=lab_sonar/msg/BinnedEcho" in text


def test_a_ros2_custom_type_is_read_from_its_embedded_definition(tmp_path: Path) -> None:
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import get_types_from_msg

    store = make_typestore("ros2")
    types: dict[str, Any] = {}
    for name, text in {
        "lab_sonar/msg/Bin": "float32 distance\nuint8 intensity\n",
        "lab_sonar/msg/BinnedEcho": (
            "std_msgs/Header header\nfloat32 angle\nfloat32 bin_distance_step\nBin[] bins\n"
        ),
    }.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    echo_t, bin_t = store.types["lab_sonar/msg/BinnedEcho"], store.types["lab_sonar/msg/Bin"]
    header_t, time_t = store.types["std_msgs/msg/Header"], store.types["builtin_interfaces/msg/Time"]
    with Writer(tmp_path / "lab", version=8) as writer:
        conn = writer.add_connection("/lab/bins", "lab_sonar/msg/BinnedEcho", typestore=store)
        for i in range(6):
            t = 1_780_308_000_000_000_000 + i * 10**8
            msg = echo_t(
                header=header_t(stamp=time_t(sec=t // 10**9, nanosec=t % 10**9), frame_id="s"),
                angle=np.float32(i - 3),
                bin_distance_step=np.float32(0.1),
                bins=[bin_t(distance=np.float32(k), intensity=10 * i + k) for k in range(i + 1)],
            )
            writer.write(conn, t, bytes(store.serialize_cdr(msg, "lab_sonar/msg/BinnedEcho")))
    with pytest.raises(sl.UnsupportedMessageError, match=r"/lab/bins \(lab_sonar/msg/BinnedEcho\).*--map"):
        sl.open_log(tmp_path / "lab")
    got = read_pings(sl.open_log(tmp_path / "lab", mapping=CUSTOM_MAPPING))
    np.testing.assert_array_equal(got.n_samples, np.arange(1, 7))
    np.testing.assert_array_equal(got.intensities[5], 50 + np.arange(6))
    np.testing.assert_array_equal(got.raw_angle, np.arange(6) - 3.0)
    assert got.raw_angle_unit == "deg"


def test_a_typeless_mapping_never_reads_the_metadata_topic() -> None:
    mapping = {"angle": "angle", "angle_unit": "grad", "intensities": "intensities"}
    log = sl.open_log(SONARECHO1, mapping=mapping)
    assert log.info().metadata["topic"] == "/sonar"
    assert log.info().n_pings == GOLDEN["data_fixtures/rosbag1-sonarecho.bag"]["n_pings"]


def test_a_topic_that_is_not_in_the_bag(tmp_path: Path) -> None:
    with pytest.raises(
        sl.ConfigError, match=r"topic '/sonar2' is not in the log; its topics are: .*/sonar \("
    ):
        sl.open_log(SONARECHO1, topic="/sonar2")
    with pytest.raises(sl.ConfigError, match="topic '/nope' is not in the log"):
        sl.open_log(SONARECHO2, topic="/nope")


# -- ROS1 damage ----------------------------------------------------------------------------


def cut(tmp_path: Path, source: Path, at: int, name: str = "cut.bag") -> Path:
    out = tmp_path / name
    out.write_bytes(source.read_bytes()[:at])
    return out


def test_truncation_sweep_returns_every_complete_message(tmp_path: Path) -> None:
    data = SONARECHO1.read_bytes()
    full = read_pings(sl.open_log(SONARECHO1))
    ends = np.asarray(message_ends(SONARECHO1, "/sonar"))
    (meta_end,) = message_ends(SONARECHO1, METADATA_TOPIC)
    stop = index_pos(data)
    offsets = sorted({*range(13, stop, 53), *(ends - 1).tolist(), *ends.tolist(), stop})
    seen_pings = seen_errors = 0
    for at in offsets:
        path = cut(tmp_path, SONARECHO1, at)
        if at < meta_end:
            with pytest.raises(
                sl.LogFormatError,
                match=rf"cut\.bag@\d+: the file ends at byte {at}.*before its first complete message",
            ):
                sl.open_log(path)
            seen_errors += 1
            continue
        log, got, texts = read_damaged(path)
        expected = int((ends <= at).sum())
        assert len(got) == expected, at
        assert_same_pings(got, full.take(slice(0, expected)))
        assert log.mounting == MOUNTING
        (problem,) = log.problems
        assert problem.kind == "truncated", (at, problem)
        assert problem.offset is not None and 13 <= problem.offset <= at
        assert texts == [f"{path}@{problem.offset}: {problem.message}"]
        seen_pings += expected > 0
    assert seen_errors > 3 and seen_pings > 100


@pytest.mark.parametrize("compression", ["lz4", "bz2"])
def test_a_cut_compressed_chunk_yields_its_recoverable_prefix(tmp_path: Path, compression: str) -> None:
    # Chunks larger than one codec block (lz4 frames: 64 KiB blocks; bz2 at level 9: 900 kB).
    want = sonar_batch(2400 if compression == "bz2" else 300, 1000, seed=5)
    source = tmp_path / "big.bag"
    write_rosbag1(source, [want], compression=compression, chunk_bytes=3 << 20)  # type: ignore[arg-type]
    (pos, data_pos, size, times), *_ = chunk_layout(source)
    counts: list[int] = []
    for at in (data_pos + size * k // 8 for k in range(1, 8)):
        result = try_read(cut(tmp_path, source, at))
        if isinstance(result, sl.LogFormatError):
            # Nothing recoverable yet: the cut is inside the chunk's first codec block.
            assert "before its first complete message" in str(result)
            assert not any(counts)
            counts.append(0)
            continue
        log, got, _ = result
        np.testing.assert_array_equal(got.t_ns, want.t_ns[: len(got)])
        np.testing.assert_array_equal(got.intensities, want.intensities[: len(got)])
        (problem,) = log.problems
        assert problem.kind == "truncated"
        assert problem.offset == pos
        # the pings and the one /sonarlab/metadata message before them
        assert f"{len(got) + 1} complete message(s), of every topic, were recovered" in problem.message
        counts.append(len(got))
    assert counts == sorted(counts), "a longer file never gives fewer pings"
    assert 0 < counts[-1] < len(times), "a prefix of the cut chunk is recovered"


def test_a_lz4_bag_cut_anywhere_gives_a_prefix(tmp_path: Path) -> None:
    full = read_pings(sl.open_log(IMAGE1_LZ4))
    data = IMAGE1_LZ4.read_bytes()
    counts: list[int] = []
    for at in range(4200, index_pos(data) + 1, 97):
        result = try_read(cut(tmp_path, IMAGE1_LZ4, at))
        if isinstance(result, sl.LogFormatError):
            assert "before its first complete message" in str(result)
            counts.append(0)
            continue
        log, got, _ = result
        assert_same_pings(got, full.take(slice(0, len(got))))
        assert [p.kind for p in log.problems] == ["truncated"]
        counts.append(len(got))
    assert counts == sorted(counts)
    assert counts[-1] == len(full)
    assert len(set(counts)) >= 4  # whole chunks come back as the cut moves on


def test_a_bag_cut_before_its_first_message_is_an_error(tmp_path: Path) -> None:
    for at, where in ((5, "inside the bag's magic line"), (100, "inside the bag header"), (4200, "")):
        path = cut(tmp_path, IMAGE1_LZ4, at)
        with pytest.raises(
            sl.LogFormatError,
            match=rf"the file ends at byte {at}, {where}.*before its first complete message",
        ) as caught:
            sl.open_log(path)
        assert str(caught.value).startswith(f"{path}@")
        assert "copy the bag again" in str(caught.value)


@pytest.mark.parametrize("compression", ["bz2", "lz4"])
def test_a_corrupt_compressed_chunk_is_skipped_and_the_rest_read(tmp_path: Path, compression: str) -> None:
    want = sonar_batch(60, 40)
    path = tmp_path / "c.bag"
    write_rosbag1(path, [want], compression=compression, chunk_bytes=1500)  # type: ignore[arg-type]
    layout = chunk_layout(path)
    assert len(layout) >= 4
    pos, data_pos, size, lost = layout[2]
    data = bytearray(path.read_bytes())
    # bz2: flip bytes in the middle (its CRC catches them); lz4: break its frame header.
    at = data_pos + size // 2 if compression == "bz2" else data_pos + 4
    data[at : at + 8] = bytes(b ^ 0xA5 for b in data[at : at + 8])
    path.write_bytes(bytes(data))
    log, got, _ = read_damaged(path)
    keep = ~np.isin(want.t_ns, lost)
    np.testing.assert_array_equal(got.t_ns, want.t_ns[keep])
    np.testing.assert_array_equal(got.intensities, want.intensities[keep])
    (problem,) = log.problems
    assert problem.kind == "corrupt"
    assert problem.offset == pos
    assert problem.count == len(lost)
    assert f"the chunk at offset {pos} is skipped" in problem.message


def test_a_dropped_index_is_read_record_by_record(tmp_path: Path) -> None:
    data = IMAGE1_LZ4.read_bytes()
    full = read_pings(sl.open_log(IMAGE1_LZ4))
    path = cut(tmp_path, IMAGE1_LZ4, index_pos(data))
    log, got, _ = read_damaged(path)
    assert_same_pings(got, full)
    (problem,) = log.problems
    assert problem.kind == "truncated"
    assert problem.offset == path.stat().st_size
    assert "the bag has no index" in problem.message
    # An unclosed recording: index_pos 0, index section never written.
    at = data.find(b"index_pos=") + len("index_pos=")
    unclosed = bytearray(data[: index_pos(data)])
    unclosed[at : at + 8] = bytes(8)
    (tmp_path / "unclosed.bag").write_bytes(bytes(unclosed))
    log, got, _ = read_damaged(tmp_path / "unclosed.bag")
    assert_same_pings(got, full)
    assert [p.kind for p in log.problems] == ["truncated"]
    assert "index_pos=0" in log.problems[0].message
    assert log.mounting == MOUNTING


def test_a_damaged_index_falls_back_to_the_records(tmp_path: Path) -> None:
    data = bytearray(SONARECHO1.read_bytes())
    start = index_pos(bytes(data))
    data[start : start + 40] = bytes(range(40))
    (tmp_path / "d.bag").write_bytes(bytes(data))
    log, got, _ = read_damaged(tmp_path / "d.bag")
    assert_same_pings(got, read_pings(sl.open_log(SONARECHO1)))
    assert kinds(log)[0] == "corrupt"
    assert log.problems[0].offset == start
    assert "the bag's index at offset" in log.problems[0].message


def test_a_zero_length_record_is_skipped(tmp_path: Path) -> None:
    data = SONARECHO1.read_bytes()
    layout = chunk_layout(SONARECHO1)
    at = layout[1][0]  # just before the second chunk
    damaged = data[:at] + bytes(8) + data[at:]  # header length 0, data length 0
    (tmp_path / "z.bag").write_bytes(damaged)
    log, got, _ = read_damaged(tmp_path / "z.bag")
    assert_same_pings(got, read_pings(sl.open_log(SONARECHO1)))
    skipped = [p for p in log.problems if p.offset == at]
    assert len(skipped) == 1
    assert skipped[0].kind == "corrupt"
    assert "no op field (8 bytes)" in skipped[0].message


def test_a_zero_length_message_is_reported_and_skipped(tmp_path: Path) -> None:
    from rosbags.rosbag1 import Reader, Writer

    from sonarlab.io.messages import encode_pings

    want = sonar_batch(8, 6)
    store = make_typestore("ros1")
    name, msgs = encode_pings(want, store, dialect="ros1", message="sonar_echo")
    msgs[3] = b""
    with Writer(tmp_path / "e.bag") as writer:
        conn = writer.add_connection("/sonar", name, typestore=store)
        for t, m in zip(want.t_ns.tolist(), msgs, strict=True):
            writer.write(conn, t, m)
    log, got, texts = read_damaged(tmp_path / "e.bag")
    np.testing.assert_array_equal(got.t_ns, np.delete(want.t_ns, 3))
    with Reader(tmp_path / "e.bag") as reader:
        entry = reader.indexes[next(c.id for c in reader.connections if c.topic == "/sonar")][3]
        record_at = reader.chunks[entry.chunk_pos].datapos + entry.offset
    (problem,) = log.problems
    assert problem.kind == "corrupt"
    assert problem.offset == record_at  # the message record's own file offset (a plain chunk)
    assert problem.topic == "/sonar"
    assert problem.count == 1
    assert "1 message(s) on /sonar do not decode as ping360_sonar/msg/SonarEcho" in texts[0]


@pytest.mark.parametrize("indexed", [True, False])
@pytest.mark.parametrize("field", ["data", "header"])
def test_a_huge_length_field_costs_one_chunk_not_memory(tmp_path: Path, indexed: bool, field: str) -> None:
    data = bytearray(SONARECHO1.read_bytes())
    if not indexed:
        data = data[: index_pos(bytes(data))]
    layout = chunk_layout(SONARECHO1)
    pos, data_pos, _, lost = layout[2]
    where = data_pos - 4 if field == "data" else pos
    data[where : where + 4] = struct.pack("<I", 0xFFFFFFF0)
    (tmp_path / "h.bag").write_bytes(bytes(data))
    log, got, _ = read_damaged(tmp_path / "h.bag")
    full = read_pings(sl.open_log(SONARECHO1))
    keep = ~np.isin(full.t_ns, lost)
    assert_same_pings(got, full.take(keep))
    corrupt = [p for p in log.problems if p.kind == "corrupt"]
    assert len(corrupt) == 1
    assert corrupt[0].offset == pos
    assert kinds(log).count("truncated") == (0 if indexed else 1)  # the missing index


def test_a_corrupt_message_length_inside_a_plain_chunk(tmp_path: Path) -> None:
    from rosbags.rosbag1 import Reader

    data = bytearray(SONARECHO1.read_bytes())
    full = read_pings(sl.open_log(SONARECHO1))
    ends = message_ends(SONARECHO1, "/sonar")
    layout = chunk_layout(SONARECHO1)
    first_chunk_end = layout[0][1] + layout[0][2]
    k = max(i for i, e in enumerate(ends) if e <= first_chunk_end)  # the first chunk's last message
    with Reader(SONARECHO1) as reader:
        conn = next(c for c in reader.connections if c.topic == "/sonar")
        raws = [m for _, _, m in reader.messages(connections=[conn])]
    start = ends[k] - len(raws[k])
    data[start - 4 : start] = struct.pack("<I", 10**6)  # its data length now runs past the chunk
    (tmp_path / "m.bag").write_bytes(bytes(data))
    log, got, _ = read_damaged(tmp_path / "m.bag")
    np.testing.assert_array_equal(got.t_ns, np.delete(full.t_ns, k))
    (problem,) = log.problems
    assert problem.kind == "corrupt"
    assert problem.offset == layout[0][0]
    assert "runs past the end of the chunk" in problem.message


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    source=st.sampled_from([SONARECHO1, IMAGE1_LZ4, BINS1, DB3]),
    flips=st.lists(st.tuples(st.integers(0, 2**31), st.integers(1, 255)), min_size=1, max_size=6),
    length=st.floats(0.05, 1.0),
)
def test_random_damage_never_escapes_as_another_error(
    tmp_path_factory: pytest.TempPathFactory, source: Path, flips: list[tuple[int, int]], length: float
) -> None:
    data = bytearray(source.read_bytes())
    data = data[: max(14, int(len(data) * length))]
    for at, mask in flips:
        data[at % len(data)] ^= mask
    path = tmp_path_factory.mktemp("r") / f"r{source.suffix}"
    path.write_bytes(bytes(data))
    limit = GOLDEN[f"data_fixtures/{(source if source != DB3 else SONARECHO2).name}"]["n_pings"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", sl.DataWarning)
        try:
            log = sl.open_log(path, mapping=mapping_for(source))
            n = sum(len(b) for b in log.pings())
        except sl.SonarlabError:
            return
    assert n <= limit


def test_a_log_defined_driver_variant_wins_over_the_built_in_definition(tmp_path: Path) -> None:
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    name = "ping360_sonar/msg/SonarEcho"
    variant = (
        "Header header\nfloat32 angle\nuint8 gain\nuint16 number_of_samples\nuint16 transmit_frequency\n"
        "uint16 speed_of_sound\nuint8 range\nuint8[] intensities\nfloat32 water_temperature\n"
    )
    store = get_typestore(Stores.ROS1_NOETIC)
    store.register(get_types_from_msg(variant, name))
    echo_t, header_t = store.types[name], store.types["std_msgs/msg/Header"]
    time_t = store.types["builtin_interfaces/msg/Time"]
    with Writer(tmp_path / "v.bag") as writer:
        conn = writer.add_connection("/ping360", name, typestore=store)
        for i in range(5):
            msg = echo_t(
                header=header_t(seq=i, stamp=time_t(sec=1_780_308_000 + i, nanosec=0), frame_id="s"),
                angle=np.float32(190 + i),
                gain=1,
                number_of_samples=4,
                transmit_frequency=750,
                speed_of_sound=1500,
                range=2,
                intensities=np.arange(4, dtype=np.uint8) + i,
                water_temperature=np.float32(12.5),
            )
            writer.write(conn, (1_780_308_000 + i) * 10**9, bytes(store.serialize_ros1(msg, name)))
    got = read_pings(sl.open_log(tmp_path / "v.bag"))
    np.testing.assert_array_equal(got.raw_angle, 190.0 + np.arange(5))
    np.testing.assert_array_equal(got.intensities, np.arange(4)[None, :] + np.arange(5)[:, None])
    np.testing.assert_allclose(got.range_step_m, 0.5)


@pytest.mark.parametrize("batch_messages", [1, 2000])
def test_a_message_the_fast_decoder_cannot_walk_is_still_checked(tmp_path: Path, batch_messages: int) -> None:
    """A type with a sequence of strings takes rosbags' per-message path; a bad message is reported."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import get_types_from_msg

    name = "lab_sonar/msg/NotedEcho"
    store = make_typestore("ros1")
    store.register(
        get_types_from_msg("Header header\nfloat32 angle\nstring[] notes\nuint8[] intensities\n", name)
    )
    echo_t, header_t = store.types[name], store.types["std_msgs/msg/Header"]
    time_t = store.types["builtin_interfaces/msg/Time"]
    writer = Writer(tmp_path / "n.bag")
    writer.chunk_threshold = 1  # one message per chunk: with batch_messages=1, a batch of one bad message
    with writer:
        conn = writer.add_connection("/noted", name, typestore=store)
        for i in range(4):
            msg = echo_t(
                header=header_t(seq=i, stamp=time_t(sec=1_780_308_000 + i, nanosec=0), frame_id="s"),
                angle=np.float32(i),
                notes=["gain 1", "ok"],
                intensities=np.full(3, i, np.uint8),
            )
            raw = bytes(store.serialize_ros1(msg, name))
            writer.write(conn, (1_780_308_000 + i) * 10**9, raw[:5] if i == 2 else raw)
    mapping = {"type": name, "angle": "angle", "angle_unit": "deg", "intensities": "intensities"}
    log = Rosbag1Log(tmp_path / "n.bag", mapping=sl.FieldMapping(**mapping), batch_messages=batch_messages)  # type: ignore[arg-type]
    with pytest.warns(sl.DataWarning, match="do not decode as lab_sonar/msg/NotedEcho"):
        got = read_pings(log)
    np.testing.assert_array_equal(got.raw_angle, [0.0, 1.0, 3.0])
    assert kinds(log) == ["corrupt"]


# -- ROS2 damage ----------------------------------------------------------------------------


def copy_folder(tmp_path: Path, folder: Path = SONARECHO2) -> tuple[Path, Path]:
    out = tmp_path / folder.name
    shutil.copytree(folder, out)
    return out, out / DB3.name


def nth_row_id(db: Path, n: int) -> int:
    con = sqlite3.connect(db)
    (rid,) = con.execute("SELECT id FROM messages ORDER BY id LIMIT 1 OFFSET ?", (n,)).fetchone()
    con.close()
    return int(rid)


def test_a_row_with_corrupt_cdr_costs_that_ping(tmp_path: Path) -> None:
    folder, db = copy_folder(tmp_path)
    rid = nth_row_id(db, 5)
    con = sqlite3.connect(db)
    con.execute("UPDATE messages SET data = substr(data, 1, 30) WHERE id = ?", (rid,))
    con.commit()
    con.close()
    full = read_pings(sl.open_log(SONARECHO2))
    log, got, _ = read_damaged(folder)
    assert_same_pings(got, full.take(np.delete(np.arange(len(full)), 5)))
    (problem,) = log.problems
    assert problem.kind == "corrupt"
    assert problem.topic == "/sonar"
    assert f"in row id {rid} of {db.name}" in problem.message


def test_a_row_that_is_not_a_blob_is_reported(tmp_path: Path) -> None:
    folder, db = copy_folder(tmp_path)
    rid, rid2 = nth_row_id(db, 2), nth_row_id(db, 9)
    con = sqlite3.connect(db)
    con.execute("UPDATE messages SET data = 'not a message' WHERE id = ?", (rid,))
    con.execute("UPDATE messages SET timestamp = 'soon' WHERE id = ?", (rid2,))
    con.commit()
    con.close()
    full = read_pings(sl.open_log(SONARECHO2))
    log, got, _ = read_damaged(folder)
    assert_same_pings(got, full.take(np.delete(np.arange(len(full)), [2, 9])))
    assert kinds(log) == ["corrupt", "corrupt"]
    assert (
        f"row id {rid} of" in log.problems[0].message
        and "its data is str, not a BLOB" in log.problems[0].message
    )
    assert (
        f"row id {rid2} of" in log.problems[1].message
        and "its timestamp is 'soon'" in log.problems[1].message
    )


def test_a_truncated_database_yields_what_sqlite_can_read(tmp_path: Path) -> None:
    data = DB3.read_bytes()
    full = read_pings(sl.open_log(DB3))
    page = 4096
    results: dict[int, int] = {}
    for at in [*range(page, len(data), page), len(data) - 1000, 50]:
        path = tmp_path / f"cut-{at}.db3"
        path.write_bytes(data[:at])
        result = try_read(path)
        if isinstance(result, sl.LogFormatError):
            assert "before its first complete message" in str(result)
            assert str(result).startswith(f"{path}@{at}: ")
            results[at] = -1
            continue
        log, got, _ = result
        # In order, and each one a ping of the whole file.
        assert len(got) < len(full)
        keep = np.flatnonzero(np.isin(full.t_ns, got.t_ns))
        assert_same_pings(got, full.take(keep))
        truncated = [p for p in log.problems if p.kind == "truncated"]
        assert truncated, at
        results[at] = len(got)
    assert results[50] == -1
    readable = [n for n in results.values() if n > 0]
    assert len(readable) >= 4
    assert results[len(data) - 1000] > max(n for at, n in results.items() if at < len(data) - page)


def test_a_truncated_database_in_its_folder_is_cross_checked(tmp_path: Path) -> None:
    folder, db = copy_folder(tmp_path)
    db.write_bytes(db.read_bytes()[:-1000])
    log, got, _ = read_damaged(folder)
    assert 0 < len(got) < GOLDEN["data_fixtures/rosbag2-sonarecho-sqlite3"]["n_pings"]
    assert kinds(log) == ["truncated"]
    assert log.problems[0].offset == db.stat().st_size


def test_missing_or_damaged_metadata_yaml(tmp_path: Path) -> None:
    folder, _ = copy_folder(tmp_path)
    (folder / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n")
    with pytest.raises(
        sl.LogFormatError,
        match=r"metadata\.yaml:2: metadata\.yaml cannot be read \(expected ',' or '\]'.*move it away",
    ):
        sl.open_log(folder)
    folder2, db2 = copy_folder(tmp_path / "two")
    db2.rename(db2.with_name("renamed.db3"))
    with pytest.raises(
        sl.LogFormatError, match=r"none of the storage files that metadata\.yaml lists exists"
    ):
        sl.open_log(folder2)


def test_a_missing_split_file_is_skipped(tmp_path: Path) -> None:
    folder, _ = copy_folder(tmp_path)
    meta = folder / "metadata.yaml"
    text = meta.read_text()
    meta.write_text(
        text.replace("- rosbag2-sonarecho-sqlite3.db3", "- rosbag2-sonarecho-sqlite3.db3\n  - part_1.db3")
    )
    log, got, _ = read_damaged(folder)
    assert len(got) == GOLDEN["data_fixtures/rosbag2-sonarecho-sqlite3"]["n_pings"]
    (problem,) = log.problems
    assert problem.kind == "skipped"
    assert "part_1.db3" in problem.message


def test_fewer_rows_than_metadata_yaml_counts_is_reported(tmp_path: Path) -> None:
    folder, db = copy_folder(tmp_path)
    con = sqlite3.connect(db)
    con.execute("DELETE FROM messages WHERE id IN (SELECT id FROM messages ORDER BY id LIMIT 3)")
    con.commit()
    con.close()
    log, got, _ = read_damaged(folder)
    n = GOLDEN["data_fixtures/rosbag2-sonarecho-sqlite3"]["n_pings"]
    assert len(got) == n - 3
    (problem,) = log.problems
    assert problem.count == 3
    assert f"counts {n} message(s) on /sonar" in problem.message


def test_damaged_pages_in_the_middle_are_read_around(tmp_path: Path) -> None:
    folder, db = copy_folder(tmp_path)
    data = bytearray(db.read_bytes())
    page = 4096
    # A leaf page of the messages table in the middle: zeroed, as a bad sector would read.
    con = sqlite3.connect(db)
    pages = [
        r[0] for r in con.execute("SELECT pageno FROM dbstat WHERE name = 'messages' AND pagetype = 'leaf'")
    ]
    con.close()
    victim = pages[len(pages) // 2]
    data[(victim - 1) * page : victim * page] = bytes(page)
    db.write_bytes(bytes(data))
    full = read_pings(sl.open_log(SONARECHO2))
    log, got, _ = read_damaged(folder)
    assert 0 < len(got) < len(full)
    keep = np.flatnonzero(np.isin(full.t_ns, got.t_ns))
    assert_same_pings(got, full.take(keep))
    assert got.t_ns[-1] == full.t_ns[-1], "rows after the damage are read"
    assert kinds(log)[0] == "corrupt"


def test_time_filter_on_a_bag() -> None:
    facts = GOLDEN["data_fixtures/rosbag1-sonarecho.bag"]
    start = facts["t_start_ns"] + 10 * 50_000_000
    for path in (SONARECHO1, SONARECHO2):
        got = sl.PingBatch.concat(list(sl.open_log(path).pings(start, start + 5 * 50_000_000)))
        np.testing.assert_array_equal(got.t_ns, start + np.arange(5) * 50_000_000)


def test_an_older_ros2_bag_without_definitions_uses_the_built_in_ones(tmp_path: Path) -> None:
    folder, db = copy_folder(tmp_path)
    con = sqlite3.connect(db)
    con.execute("DROP TABLE message_definitions")  # as ROS 2 Humble's sqlite3 bags have none
    con.commit()
    con.close()
    log = sl.open_log(folder)
    assert_same_pings(read_pings(log), read_pings(sl.open_log(SONARECHO2)))
    assert log.info().problems == ()


def test_an_index_that_does_not_match_its_chunk_is_not_trusted(tmp_path: Path) -> None:
    from rosbags.rosbag1 import Reader

    data = bytearray(SONARECHO1.read_bytes())
    with Reader(SONARECHO1) as reader:
        sonar = next(c.id for c in reader.connections if c.topic == "/sonar")
        first = reader.chunk_infos[0].pos
    # The index data records of the first chunk follow it; point the first /sonar entry at
    # offset 0 of the chunk, where a connection record lies.
    chunk_end = chunk_layout(SONARECHO1)[0][1] + chunk_layout(SONARECHO1)[0][2]
    marker = b"conn=" + struct.pack("<I", sonar)
    at = data.find(marker, chunk_end)
    assert at > 0
    entries = data.find(b"count=", at) + len("count=") + 4 + 4  # past the count and the data length
    struct.pack_into("<I", data, entries + 8, 0)  # the offset of the first entry
    (tmp_path / "i.bag").write_bytes(bytes(data))
    log, got, _ = read_damaged(tmp_path / "i.bag")
    assert_same_pings(got, read_pings(sl.open_log(SONARECHO1)))
    (problem,) = log.problems
    assert problem.kind == "corrupt"
    assert problem.offset == first
    assert "does not match its records" in problem.message


def test_a_database_cut_in_its_free_pages_is_still_reported(tmp_path: Path) -> None:
    folder, db = copy_folder(tmp_path)
    con = sqlite3.connect(db)
    con.execute("CREATE TABLE scratch(x BLOB)")
    con.execute("INSERT INTO scratch VALUES (zeroblob(40000))")
    con.commit()
    con.execute("DROP TABLE scratch")  # its pages stay in the file, free, at its end
    con.commit()
    con.close()
    db.write_bytes(db.read_bytes()[:-6000])
    log, got, _ = read_damaged(folder)
    assert_same_pings(got, read_pings(sl.open_log(SONARECHO2)))  # no row was in the lost pages
    (problem,) = log.problems
    assert problem.kind == "truncated"
    assert problem.offset == db.stat().st_size


# -- the page reader of sqlite3 storage --------------------------------------------------------


def _damage(kind: str, db: Path) -> None:
    data = bytearray(db.read_bytes())
    con = sqlite3.connect(db)
    leaves = [
        r[0]
        for r in con.execute(
            "SELECT pageno FROM dbstat WHERE name = 'messages' AND pagetype = 'leaf' ORDER BY pageno"
        )
    ]
    (page,) = con.execute("PRAGMA page_size").fetchone()
    con.close()
    victim = leaves[2 * len(leaves) // 3]
    at = (victim - 1) * page
    if kind == "zeroed page":
        data[at : at + page] = bytes(page)
    elif kind == "flipped cell count":
        data[at + 4] ^= 0x40
    elif kind == "flipped record":
        ptr = int.from_bytes(data[at + 8 : at + 10], "big")
        data[at + ptr + 4] ^= 0x7F  # inside the record header of the page's first cell
    db.write_bytes(bytes(data))


@pytest.mark.parametrize("damage", ["none", "zeroed page", "flipped cell count", "flipped record"])
@pytest.mark.parametrize("batch_messages", [1, 5, 2000])
def test_the_page_reader_reads_what_sqlite_reads(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, damage: str, batch_messages: int
) -> None:
    """Pings and problems are the same whether the rows come from the pages or from sqlite3,
    also when the pages are damaged part way through (the page reader stops, sqlite3 goes on)."""
    import sonarlab.io.rosbag as rosbag_module
    from sonarlab.io import sqlitefile

    pings = [sonar_batch(40, 1000, seed=s) for s in range(3)]  # about 3 messages a page
    folder = write("ros2-sqlite3", tmp_path / "bag", pings)
    (db,) = folder.glob("*.db3")
    if damage != "none":
        _damage(damage, db)
    blocks = []
    real = sqlitefile.SqliteFile.messages

    def spy(self: Any, *args: Any, **kwargs: Any) -> Any:
        for block in real(self, *args, **kwargs):
            blocks.append(block.ids.size)
            yield block

    def read() -> tuple[sl.Log, sl.PingBatch]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", sl.DataWarning)
            log = Rosbag2Log(folder, batch_messages=batch_messages)
            return log, read_pings(log)

    monkeypatch.setattr(sqlitefile.SqliteFile, "messages", spy)
    log, got = read()
    assert sum(blocks) > 0, "the page reader was used"
    monkeypatch.setattr(rosbag_module, "_page_reader", lambda con, db: None)
    plain_log, plain = read()
    assert_same_pings(got, plain)
    assert [(p.kind, p.message, p.count) for p in log.problems] == [
        (p.kind, p.message, p.count) for p in plain_log.problems
    ]
    if damage == "none":
        written = sl.PingBatch.concat(pings)
        np.testing.assert_array_equal(got.t_ns, written.t_ns)
        np.testing.assert_array_equal(got.intensities, written.intensities)
        assert log.problems == ()
        assert sum(blocks) == 120
    else:
        assert 0 < sum(blocks) < 120, "the pages before the damage were read by the page reader"


def test_the_page_reader_is_not_used_beside_a_write_ahead_log(tmp_path: Path) -> None:
    _, db = copy_folder(tmp_path)
    con = sqlite3.connect(db)
    con.execute("PRAGMA journal_mode = wal")
    con.execute("DELETE FROM messages WHERE id IN (SELECT id FROM messages ORDER BY id LIMIT 4)")
    con.commit()
    # keep the write-ahead log: the main file alone still holds the deleted rows
    shutil.copy(db.with_name(db.name + "-wal"), tmp_path / "wal")
    con.close()
    shutil.copy(tmp_path / "wal", db.with_name(db.name + "-wal"))
    got = read_pings(sl.open_log(db))
    full = read_pings(sl.open_log(SONARECHO2))
    assert_same_pings(got, full.take(np.arange(4, len(full))))


def test_the_page_reader_stopping_after_the_largest_row_id(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The page reader stops after a block whose last row id is 2**63 - 1 (rows in the wrong
    order between leaf pages, say): no row can follow it, and sqlite3 has nothing to resume."""
    from sonarlab.io import sqlitefile

    _, db = copy_folder(tmp_path)
    con = sqlite3.connect(db)
    (last,) = con.execute("SELECT max(id) FROM messages").fetchone()
    con.execute("UPDATE messages SET id = ? WHERE id = ?", (2**63 - 1, last))
    con.commit()
    con.close()
    real = sqlitefile.SqliteFile.messages

    def stops(self: Any, *args: Any, **kwargs: Any) -> Any:
        yield from real(self, *args, **kwargs)
        raise sqlitefile.PageFormatError("row ids out of order between leaf pages")

    monkeypatch.setattr(sqlitefile.SqliteFile, "messages", stops)
    got = read_pings(sl.open_log(db))
    assert_same_pings(got, read_pings(sl.open_log(SONARECHO2)))


def test_blocks_of_the_page_reader_are_not_joined_past_the_batch_bytes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Messages of about 1.8 kB: the page reader's blocks hold just under 6 MiB, fewer than a
    batch of messages; two of them joined made a copy of 12 MiB for every batch."""
    import sonarlab.io.rosbag as rosbag_module

    pings = [sonar_batch(4000, 1700, seed=s) for s in range(4)]
    folder = write("ros2-sqlite3", tmp_path / "bag", pings)
    joined: list[tuple[int, int]] = []
    real = rosbag_module._sqlite_batch

    def spy(blocks: list[Any], db: Path) -> Any:
        joined.append((len(blocks), sum(b.buf.size for b in blocks)))
        return real(blocks, db)

    monkeypatch.setattr(rosbag_module, "_sqlite_batch", spy)
    got = read_pings(Rosbag2Log(folder))
    assert len(got) == 16000
    assert len(joined) > 2
    assert all(n == 1 or size <= rosbag_module._BATCH_BYTES for n, size in joined), joined


def test_a_flaw_of_the_page_reader_costs_speed_not_rows(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Any numpy error in the page reader (a bug, not damage) hands over to sqlite3 at the next row."""
    from sonarlab.io import sqlitefile

    pings = [sonar_batch(40, 1000, seed=s) for s in range(3)]
    folder = write("ros2-sqlite3", tmp_path / "bag", pings)
    flawed = failing_on_call(
        sqlitefile.SqliteFile._rows, 2, IndexError("index 4096 is out of bounds for axis 0 with size 4096")
    )
    monkeypatch.setattr(sqlitefile.SqliteFile, "_rows", flawed)
    log = Rosbag2Log(folder, batch_messages=5)
    got = read_pings(log)
    written = sl.PingBatch.concat(pings)
    np.testing.assert_array_equal(got.t_ns, written.t_ns)
    np.testing.assert_array_equal(got.intensities, written.intensities)
    assert log.problems == ()
    assert flawed.calls >= 2
